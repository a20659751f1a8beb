#!/usr/bin/env bash
# docs/results/mocap.md, "--preset quick": two seeds of the quick S-RNN and the residual GRU of the same recipe,
# S11 held out, then the 14-action table against zero-velocity. About 10 CPU minutes per S-RNN seed.
set -euo pipefail
: "${SRNN_H36M_ROOT:?set SRNN_H36M_ROOT to your Human3.6M exp-map copy}"
RUNS="${RUNS:-runs/h36m}"
for seed in 0 1; do
  srnn train --task mocap --preset quick --data-root "$SRNN_H36M_ROOT" --subject S11 --seed "$seed" --out "$RUNS/quick-$seed" --resume
done
srnn train --task mocap --preset quick --model rgru --iterations 2400 --data-root "$SRNN_H36M_ROOT" --subject S11 --out "$RUNS/quick-rgru" --resume
srnn evaluate --task mocap --data-root "$SRNN_H36M_ROOT" --subject S11 --skip-missing --actions all --predictor zero-velocity --predictor "srnn=$RUNS/quick-0" --predictor "srnn=$RUNS/quick-1" --predictor "rgru=$RUNS/quick-rgru" --json
