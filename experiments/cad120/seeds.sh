#!/usr/bin/env bash
# docs/results/cad120.md, "The default recipe at paper size, five seeds": three predictors, seeds 0-4, 3 folds.
# About 35 CPU minutes per seed (the S-RNN alone about 17).
set -euo pipefail
: "${SRNN_CAD120_ROOT:?set SRNN_CAD120_ROOT to your CAD-120 features}"
for seed in 0 1 2 3 4; do
  for predictor in srnn srnn-noedge multitask; do
    srnn evaluate --task cad120 --data-root "$SRNN_CAD120_ROOT" --predictor "$predictor" --size paper --seed "$seed" --json
  done
done
