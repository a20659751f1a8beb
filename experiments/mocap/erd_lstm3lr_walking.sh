#!/usr/bin/env bash
# docs/results/mocap.md, "ERD and LSTM-3LR, walking only": small sizes, seed 0. About 30 CPU minutes.
set -euo pipefail
: "${SRNN_H36M_ROOT:?set SRNN_H36M_ROOT to your Human3.6M exp-map copy}"
RUNS="${RUNS:-runs/h36m}"
srnn train --task mocap --data-root "$SRNN_H36M_ROOT" --subject S11 --actions walking --size small --optimizer adam --lr 1e-3 --batch-size 32 --seq-length 50 --bptt 50 --validate-every 100 --checkpoint-every 100 --model erd --iterations 8000 --out "$RUNS/erd-walking" --resume
srnn train --task mocap --data-root "$SRNN_H36M_ROOT" --subject S11 --actions walking --size small --optimizer adam --lr 1e-3 --batch-size 32 --seq-length 50 --bptt 50 --validate-every 100 --checkpoint-every 100 --model lstm3lr --iterations 4000 --out "$RUNS/lstm3lr-walking" --resume
srnn evaluate --task mocap --data-root "$SRNN_H36M_ROOT" --subject S11 --actions walking --predictor zero-velocity --predictor "erd=$RUNS/erd-walking" --predictor "lstm3lr=$RUNS/lstm3lr-walking" --json
