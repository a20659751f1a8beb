#!/usr/bin/env bash
# docs/results/brain4cars.md, "The released split": our protocol, then the authors' (threshold chosen on the test set).
set -euo pipefail
: "${SRNN_BRAIN4CARS_ROOT:?set SRNN_BRAIN4CARS_ROOT to your Brain4Cars features}"
srnn evaluate --task brain4cars --data-root "$SRNN_BRAIN4CARS_ROOT" --split released --iterations 600 --json
srnn evaluate --task brain4cars --data-root "$SRNN_BRAIN4CARS_ROOT" --split released --threshold-on test --iterations 600 --json
