"""Throughput of ``srnn/MocapForecast-v0``: the native vector env against B single envs, window-steps per second.

For each batch size B the native vector env (:class:`srnn_envs.mocap.env.MocapForecastVectorEnv`, B windows in one
numpy operation per step) and B single envs stepped one after the other play zero-velocity actions (the action is
the observed frame, no model cost) for ``--steps`` steps on the synthetic source (the paper's 54-dimension graph).
Reported: window-steps per second (B x steps / wall time) and the speed-up of the vector env. The vector env's
autoreset steps are included (as a training loop would see them). One process, one thread; prints a table, then
one JSON line (last).

    .venv/bin/python benchmarks/mocap_env.py
    .venv/bin/python benchmarks/mocap_env.py --batches 1,32 --steps 100   # a quick look
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

from srnn_envs.mocap.env import MocapForecastEnv, MocapForecastTask, MocapForecastVectorEnv  # noqa: E402


def zero_velocity(obs):
    return {k: v for k, v in obs.items() if k.startswith("node:")}


def time_vector(task: MocapForecastTask, B: int, steps: int) -> float:
    env = MocapForecastVectorEnv(task, B)
    obs, _ = env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        obs, *_ = env.step(zero_velocity(obs))
    return time.perf_counter() - t0


def time_singles(task: MocapForecastTask, B: int, steps: int) -> float:
    # B single envs played one after the other (sharing one task: the data is loaded once, as for the vector env);
    # each plays `steps` steps of its own episodes, reset when they end
    env = MocapForecastEnv(task)
    t0 = time.perf_counter()
    for b in range(B):
        obs, _ = env.reset(seed=b)
        for _ in range(steps):
            obs, _, done, _, _ = env.step(zero_velocity(obs))
            if done:
                obs, _ = env.reset()
    return time.perf_counter() - t0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--batches", default="1,8,32,128", help="comma-separated batch sizes B")
    p.add_argument("--steps", type=int, default=300, help="steps per measurement (2 episodes of 149 steps)")
    p.add_argument("--actions", default="walking,eating,smoking,discussion")
    args = p.parse_args()
    batches = [int(b) for b in args.batches.split(",")]
    task = MocapForecastTask(actions=args.actions.split(","))
    rows = []
    for B in batches:
        tv = time_vector(task, B, args.steps)
        ts = time_singles(task, B, args.steps)
        rows.append({
            "B": B,
            "vector_window_steps_per_s": B * args.steps / tv,
            "single_window_steps_per_s": B * args.steps / ts,
            "speedup": ts / tv,
        })
    print(f"{'B':>5} | {'vector steps/s':>15} | {'single steps/s':>15} | {'speed-up':>8}")
    for r in rows:
        print(f"{r['B']:>5} | {r['vector_window_steps_per_s']:>15.0f} | {r['single_window_steps_per_s']:>15.0f} | {r['speedup']:>7.1f}x")
    print(json.dumps({
        "benchmark": "mocap_env", "steps": args.steps, "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(), "rows": rows,
    }))


if __name__ == "__main__":
    main()
