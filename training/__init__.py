"""Training, evaluation and the hpsp command line."""
