#!/usr/bin/env bash
# docs/results/brain4cars.md, "Five stratified folds, twenty seeds" (and the per-setting table: seed 0 with every
# setting). About 1 CPU minute per seed. Prints one JSON line per seed.
set -euo pipefail
: "${SRNN_BRAIN4CARS_ROOT:?set SRNN_BRAIN4CARS_ROOT to your Brain4Cars features}"
srnn evaluate --task brain4cars --data-root "$SRNN_BRAIN4CARS_ROOT" --iterations 600 --seed 0 --json
for seed in $(seq 0 19); do
  srnn evaluate --task brain4cars --data-root "$SRNN_BRAIN4CARS_ROOT" --iterations 600 --settings all --seed "$seed" --json
done
