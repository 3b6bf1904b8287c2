#!/bin/bash
# The learning test's run (tests/training/test_learning.py) over several training seeds: train on
# the basic scenario with the defaults (A3C), then probe the trained policy on 200 unseen seeds, greedy
# and sampled: its kills as it is and with its image held at one fixed frame. Writes
# runs/learning/. Usage:
#   bash docs/learning/basic.sh [SEED ...]    (default 0 1 2)
set -euo pipefail
HPSP=${HPSP:-.venv/bin/hpsp}
FRAMES=${FRAMES:-600000}
for s in ${@:-0 1 2}; do
  run=runs/learning/basic-s$s
  [ -f "$run/latest.pt" ] || "$HPSP" train basic --algo a3c --workers 2 --frames "$FRAMES" \
    --eval-episodes 0 --seed "$s" --out "$run" --no-progress
  for mode in greedy sample; do
    "$HPSP" probe "$run/latest.pt" basic --mode "$mode" --inputs rgb --trials 200 \
      --seed 900000 --workers 2 --out "runs/learning/probe-s$s-$mode" --no-progress
  done
done
