#!/usr/bin/env bash
# docs/results/graph.md: the shipped oscillators example (no download). About 1 CPU minute.
set -euo pipefail
RUNS="${RUNS:-runs/graph}"
DATA=srnn_envs/graph/examples/oscillators
for model in srnn srnn-noedge rgru; do
  srnn train --task graph --data "$DATA" --model "$model" --out "$RUNS/$model" --iterations 300
done
srnn evaluate --task graph --data "$DATA" --predictor last-value --predictor "srnn=$RUNS/srnn" --predictor "srnn-noedge=$RUNS/srnn-noedge" --predictor "rgru=$RUNS/rgru" --json
