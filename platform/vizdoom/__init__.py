"""ViZDoom behind hpsp's observation and action contract (optional extra: ``hpsp[vizdoom]``)."""
