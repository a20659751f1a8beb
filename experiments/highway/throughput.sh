#!/usr/bin/env bash
# docs/results/highway.md: episodes per second and the st-graph extraction. About 2 minutes.
set -euo pipefail
PY="${PY:-python}"
"$PY" benchmarks/env_step.py --envs srnn/HighwayManeuver-v0 --highway-episodes 8
"$PY" benchmarks/highway_stress.py
