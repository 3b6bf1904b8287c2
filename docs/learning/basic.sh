#!/bin/bash
# The learning test's run (tests/training/test_learning.py) over several training seeds: train on
# the basic scenario with the defaults, then compare the trained policy (greedy) against random
# play in the same slot on 100 paired evaluation seeds. Writes runs/learning/. Usage:
#   bash docs/learning/basic.sh [SEED ...]    (default 0 1 2 3 4)
set -euo pipefail
HPSP=${HPSP:-.venv/bin/hpsp}
for seed in "${@:-0 1 2 3 4}"; do
  for s in $seed; do
    run=runs/learning/basic-s$s
    [ -f "$run/latest.pt" ] || "$HPSP" train --scenario basic --workers 2 --frames 300000 \
      --eval-episodes 0 --seed "$s" --out "$run" --no-progress
    "$HPSP" compare basic --in blue_0 --a random --b "ckpt:$run/latest.pt" --trials 200 \
      --seed 900000 --workers 2 --out "runs/learning/compare-s$s" --no-progress
  done
done
