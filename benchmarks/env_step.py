"""env.step against the floor: every registered env beside a trivial env with the same spaces, in the same run.

For every id of ``srnn_envs.ENV_IDS`` (or ``--envs``), on the synthetic sources (the data-root variables are
cleared) and the registered defaults:

* ``single``: steps per second of the env made by ``gymnasium.make`` (the wrappers a user gets), episodes reset
  when they end, a fixed action (one sample of the action space) every step;
* ``vector``: window-steps per second (B x steps / s) of the native vector env
  (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``) at each B of ``--batches``, a fixed
  batched action, NEXT_STEP autoresets included.

Each figure sits beside the steps per second of a *trivial* env with the same observation and action spaces,
also made by ``gymnasium.make``, that returns one preallocated observation and ends its episodes after as many steps
as the real env's first episode. The two are timed interleaved (``--repeats`` blocks of about ``--seconds`` each,
alternating), and the median of each is reported with ``ratio`` = env / trivial (for a vector row: window-steps/s
of the vector env / steps/s of the trivial single env). Targets (issue 12): single sequence-backed envs >= 0.05,
the mocap env (an Euler-angle error every step) >= 0.02, vector envs at B = 128 >= 0.25.

At the largest B the vector env is also timed against its memory floor (interleaved again): one ``np.take`` per
step of B rows as wide as one slot's observation (all keys' bytes) from a 4096-row table into a new block, what
any vector env handing out fresh observations must read and write. The row then has ``gather_floor_steps_per_s``
(window-steps/s) and ``share_of_gather_floor`` (env / floor).

``--sample-actions`` adds a second ``single`` row per env (``"sampled_actions": true``) where both loops draw a new
``env.action_space.sample()`` every step, timed with the step: the loop most users write.

The highway env (``srnn/HighwayManeuver-v0``, a live simulation: its reset simulates and labels the whole episode,
its steps replay it) gets a ``single`` row and its own note: highway-env's own frames per second
(``benchmarks/highway_stress.py:highway_env_rate``, its ``env.step`` on a scene with the same traffic) against the
frames per second of our episode generation (simulation with the IDM ego + st-graph extraction + labelling), with
the share of extraction; and episodes per second including resets, one env and gymnasium's ``AsyncVectorEnv`` with
2 workers.

One process, one thread. Prints a table (unless ``--json``), then one JSON line (last):
``{"rows": [{"env", "mode", "batch", "steps_per_s", "trivial_steps_per_s", "ratio"}, ...], "highway": {...}}``.
Run it against another checkout with ``PYTHONPATH=<checkout>`` (the path wins over this script's repository).

    .venv/bin/python benchmarks/env_step.py
    .venv/bin/python benchmarks/env_step.py --envs srnn/ActivityAnticipation-v0 --batches 1,128 --seconds 0.2
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
for _var in ("SRNN_H36M_ROOT", "SRNN_CAD120_ROOT", "SRNN_BRAIN4CARS_ROOT"):
    os.environ.pop(_var, None)  # the synthetic sources: the same figures on every machine, offline

REPO = Path(__file__).resolve().parents[1]
sys.path.append(str(REPO))  # appended: a PYTHONPATH checkout is measured instead when given

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium.vector.utils import concatenate, create_empty_array  # noqa: E402

import srnn_envs  # noqa: E402

from _args import parse_dataclass_args  # noqa: E402  (benchmarks/, the script's folder, is on sys.path)

HIGHWAY_ID = "srnn/HighwayManeuver-v0"
TRIVIAL_ID = "srnn-bench/Trivial-v0"


@dataclass
class Args:
    envs: str = ""
    """comma-separated env ids (default: every registered id)"""
    batches: str = "1,8,32,128"
    """comma-separated batch sizes B of the native vector envs"""
    seconds: float = 0.5
    """wall seconds of one timed block (one env or its trivial twin)"""
    repeats: int = 5
    """timed blocks per env and per trivial twin, alternating; the median is reported"""
    highway_episodes: int = 6
    """episodes per timed block of the highway note (its resets simulate the whole episode)"""
    json: bool = False
    """print only the JSON line"""
    seed: int = 0
    """reset seed and action-sample seed"""
    sample_actions: bool = False
    """single rows: a new ``env.action_space.sample()`` every step, in the env's loop and in the trivial env's
    (the loop most users write) instead of one fixed action"""


class TrivialEnv(gymnasium.Env):
    """The floor: the given spaces, one preallocated observation, reward 0, episodes of ``episode_length`` steps."""

    def __init__(self, observation_space: gymnasium.Space, action_space: gymnasium.Space, episode_length: int) -> None:
        self.observation_space = observation_space
        self.action_space = action_space
        self._obs = observation_space.sample()
        self._length = int(episode_length)
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._t = 0
        return self._obs, {}

    def step(self, action: Any):
        self._t += 1
        return self._obs, 0.0, self._t >= self._length, False, {}


gymnasium.register(id=TRIVIAL_ID, entry_point=TrivialEnv)
# the trivial env returns its one observation on purpose: the passive checker of gymnasium.make says so once
warnings.filterwarnings("ignore", message=r".*share an object", module=r"gymnasium\.utils\.passive_env_checker")


# ---------------------------------------------------------------------------------------------- stepping loops
def single_stepper(env: gymnasium.Env, action: Any, seed: int, sample: bool = False) -> Callable[[int], float]:
    """A function ``n -> seconds`` that plays n steps of ``env`` (reset when an episode ends); ``sample``: a new
    ``env.action_space.sample()`` every step (timed with the step) instead of ``action``."""
    env.reset(seed=seed)
    env.action_space.seed(seed)

    def run(n: int) -> float:
        step, reset, draw = env.step, env.reset, env.action_space.sample
        t0 = time.perf_counter()
        if sample:
            for _ in range(n):
                _, _, terminated, truncated, _ = step(draw())
                if terminated or truncated:
                    reset()
        else:
            for _ in range(n):
                _, _, terminated, truncated, _ = step(action)
                if terminated or truncated:
                    reset()
        return time.perf_counter() - t0

    return run


def vector_stepper(venv: gymnasium.vector.VectorEnv, actions: Any, seed: int) -> Callable[[int], float]:
    venv.reset(seed=seed)

    def run(n: int) -> float:
        step = venv.step
        t0 = time.perf_counter()
        for _ in range(n):
            step(actions)
        return time.perf_counter() - t0

    return run


def gather_floor_stepper(space: gymnasium.spaces.Dict, batch: int, seed: int, rows: int = 4096) -> Callable[[int], float]:
    """The memory floor of a vector step: per step one gather of ``batch`` rows, each as many bytes as one slot's
    observation (every key of ``space``), from a table of ``rows`` rows into a new block (what a vector env that
    hands out fresh observations must at least read and write)."""
    width = sum(int(np.prod(sp.shape)) * sp.dtype.itemsize for sp in space.spaces.values())
    table = np.random.default_rng(seed).integers(0, 255, size=(rows, width), dtype=np.uint8)
    index = np.random.default_rng(seed).integers(0, rows, size=batch)

    def run(n: int) -> float:
        idx = index
        t0 = time.perf_counter()
        for _ in range(n):
            np.take(table, idx, axis=0)
            idx = idx + 1
            idx[idx >= rows] = 0
        return time.perf_counter() - t0

    return run


def calibrate(run: Callable[[int], float], seconds: float, multiple: int = 1) -> int:
    """Steps that take about ``seconds`` (from a short warm-up run), rounded up to a multiple of ``multiple`` (an
    episode length: every block then holds the same number of resets). The first step is run apart first: it may
    compile a kernel (numba, seconds on a machine without its cache), which would make every block one step long."""
    run(1)
    n, dt = 1, run(1)
    while dt < 0.05:
        n *= 4
        dt = run(n)
    n = max(1, int(n * seconds / dt))
    return -(-n // multiple) * multiple


def interleaved(a: Callable[[int], float], b: Callable[[int], float], args: Args, episode: int = 1) -> tuple[float, float]:
    """Median steps/s of ``a`` and of ``b``, timed in alternating blocks (``episode``: see :func:`calibrate`)."""
    na, nb = calibrate(a, args.seconds, episode), calibrate(b, args.seconds, episode)
    ra, rb = [], []
    for _ in range(args.repeats):
        ra.append(na / a(na))
        rb.append(nb / b(nb))
    return statistics.median(ra), statistics.median(rb)


def first_episode_length(env: gymnasium.Env, action: Any, seed: int) -> int:
    env.reset(seed=seed)
    n = 0
    while True:
        n += 1
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            return n


def trivial_twin(env: gymnasium.Env, length: int) -> gymnasium.Env:
    return gymnasium.make(TRIVIAL_ID, observation_space=env.observation_space, action_space=env.action_space,
                          episode_length=length)


def row(env_id: str, mode: str, batch: int, rate: float, trivial: float) -> dict[str, Any]:
    return {"env": env_id, "mode": mode, "batch": batch, "steps_per_s": rate, "trivial_steps_per_s": trivial,
            "ratio": rate / trivial}


# ---------------------------------------------------------------------------------------------- measurements
def measure_env(env_id: str, batches: list[int], args: Args) -> list[dict[str, Any]]:
    env = gymnasium.make(env_id)
    env.action_space.seed(args.seed)
    action = env.action_space.sample()
    length = first_episode_length(env, action, args.seed)
    trivial = trivial_twin(env, length)
    real_run = single_stepper(env, action, args.seed)
    trivial_run = single_stepper(trivial, action, args.seed)
    rate, floor = interleaved(real_run, trivial_run, args, episode=length)
    rows = [row(env_id, "single", 1, rate, floor)]
    if args.sample_actions:
        rate, sampled_floor = interleaved(single_stepper(env, action, args.seed, sample=True),
                                          single_stepper(trivial, action, args.seed, sample=True), args, episode=length)
        rows.append({**row(env_id, "single", 1, rate, sampled_floor), "sampled_actions": True})
        log(f"{env_id} single, sampled actions: {rate:.0f} steps/s, trivial {sampled_floor:.0f}")
    log(f"{env_id} single: {rate:.0f} steps/s, trivial {floor:.0f}")
    if gymnasium.spec(env_id).vector_entry_point is None:
        return rows
    for B in batches:
        venv = gymnasium.make_vec(env_id, num_envs=B, vectorization_mode="vector_entry_point")
        venv.action_space.seed(args.seed)
        actions = concatenate(env.action_space, [env.action_space.sample() for _ in range(B)],
                              create_empty_array(env.action_space, B))
        stepper = vector_stepper(venv, actions, args.seed)
        rate, floor = interleaved(stepper, trivial_run, args)
        rows.append(row(env_id, "vector", B, B * rate, floor))
        log(f"{env_id} vector B={B}: {B * rate:.0f} window-steps/s, trivial single {floor:.0f}")
        if B == max(batches):  # the memory floor: one fresh gather of B observations' bytes per step
            again, gather = interleaved(stepper, gather_floor_stepper(env.observation_space, B, args.seed), args)
            rows[-1]["gather_floor_steps_per_s"] = B * gather
            rows[-1]["share_of_gather_floor"] = again / gather
            log(f"{env_id} vector B={B}: {100 * again / gather:.1f}% of the gather floor ({B * gather:.0f} window-steps/s)")
        venv.close()
    return rows


def highway_note(args: Args) -> dict[str, Any]:
    """highway-env's frames/s against our episode generation's, and episodes/s with resets (1 env, 2 workers)."""
    from highway_stress import highway_env_rate  # benchmarks/highway_stress.py: highway-env's own step

    from srnn_envs.driving.highway import HighwayScene

    env = gymnasium.make(HIGHWAY_ID)
    cfg = env.unwrapped.config
    # time the scene's simulation and extraction inside the env's resets (instance attributes shadow the methods)
    scene: HighwayScene = env.unwrapped.scene
    spent = {"advance": 0.0, "observe": 0.0, "frames": 0}

    def timed(name: str, fn: Callable[[], Any], frames: int) -> Callable[[], Any]:
        def wrapper():
            t0 = time.perf_counter()
            out = fn()
            spent[name] += time.perf_counter() - t0
            spent["frames"] += frames
            return out
        return wrapper

    scene.advance = timed("advance", scene.advance, cfg.frames_per_step)  # type: ignore[method-assign]
    scene.observe = timed("observe", scene.observe, 0)  # type: ignore[method-assign]
    action = np.full(env.action_space.shape, 0.2, dtype=np.float32)
    env.reset(seed=args.seed)
    spent.update(advance=0.0, observe=0.0, frames=0)
    episodes, reset_s, step_s = 0, 0.0, 0.0
    for _ in range(args.highway_episodes):
        t0 = time.perf_counter()
        env.reset()
        t1 = time.perf_counter()
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
        step_s += time.perf_counter() - t1
        reset_s += t1 - t0
        episodes += 1
    highway_env_step_s = highway_env_rate(int(cfg.traffic), 30, args.seed)
    note: dict[str, Any] = {
        "traffic": int(cfg.traffic), "vehicles": int(cfg.vehicles), "steps_per_episode": int(cfg.steps),
        "highway_env_frames_per_s": cfg.frames_per_step / highway_env_step_s,
        "generation_frames_per_s": spent["frames"] / reset_s,
        "simulated_frames_per_episode": spent["frames"] / episodes,
        "simulation_share_of_reset": spent["advance"] / reset_s,
        "extraction_share_of_reset": spent["observe"] / reset_s,
        "reset_ms": 1e3 * reset_s / episodes,
        "episode_steps_ms": 1e3 * step_s / episodes,
        "episodes_per_s": episodes / (reset_s + step_s),
    }
    env.close()
    log(f"highway: {note['episodes_per_s']:.2f} episodes/s single")
    # gymnasium's AsyncVectorEnv, 2 worker processes (NEXT_STEP autoreset: an ended slot resets on its next step)
    venv = gymnasium.make_vec(HIGHWAY_ID, num_envs=2, vectorization_mode="async")
    actions = np.stack([action, action])
    venv.reset(seed=args.seed)
    ended, t0 = 0, time.perf_counter()
    while ended < 2 * args.highway_episodes:
        _, _, terminated, truncated, _ = venv.step(actions)
        ended += int(np.sum(terminated | truncated))
    note["async2_episodes_per_s"] = ended / (time.perf_counter() - t0)
    venv.close()
    note["async2_speedup"] = note["async2_episodes_per_s"] / note["episodes_per_s"]
    log(f"highway: {note['async2_episodes_per_s']:.2f} episodes/s with 2 async workers")
    return note


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def main() -> int:
    args, parser = parse_dataclass_args(Args, __doc__.split("\n\n")[0])
    ids = [e.strip() for e in args.envs.split(",") if e.strip()] or list(srnn_envs.ENV_IDS)
    unknown = [e for e in ids if e not in srnn_envs.ENV_IDS]
    if unknown:
        parser.error(f"--envs: unknown id(s) {unknown}; registered: {list(srnn_envs.ENV_IDS)}")
    batches = [int(b) for b in args.batches.split(",") if b.strip()]
    rows: list[dict[str, Any]] = []
    for env_id in ids:
        rows += measure_env(env_id, batches, args)
    note = highway_note(args) if HIGHWAY_ID in ids else None

    if not args.json:
        head = f"{'env':<30} {'mode':<7} {'B':>4} {'steps/s':>10} {'trivial steps/s':>16} {'ratio':>8}"
        print(head)
        print("-" * len(head))
        for r in rows:
            floor = f"   {100 * r['share_of_gather_floor']:.0f}% of the gather floor" if "share_of_gather_floor" in r else ""
            floor += "   (sampled actions)" if r.get("sampled_actions") else ""
            print(f"{r['env']:<30} {r['mode']:<7} {r['batch']:>4} {r['steps_per_s']:>10,.0f} "
                  f"{r['trivial_steps_per_s']:>16,.0f} {100 * r['ratio']:>7.2f}%{floor}")
        if note is not None:
            print(f"\nhighway ({note['traffic']} vehicles in the scene, {note['vehicles']} slots, "
                  f"{note['steps_per_episode']} steps per episode): highway-env {note['highway_env_frames_per_s']:,.0f} "
                  f"frames/s; our generation {note['generation_frames_per_s']:,.0f} frames/s "
                  f"({note['simulated_frames_per_episode']:.0f} frames per episode; simulation "
                  f"{100 * note['simulation_share_of_reset']:.0f}%, extraction {100 * note['extraction_share_of_reset']:.0f}% "
                  f"of a reset); reset {note['reset_ms']:.0f} ms, its steps {note['episode_steps_ms']:.2f} ms; "
                  f"{note['episodes_per_s']:.2f} episodes/s, {note['async2_episodes_per_s']:.2f} with AsyncVectorEnv x2 "
                  f"({note['async2_speedup']:.2f}x)")
    print(json.dumps({
        "benchmark": "env_step", "machine": f"{platform.machine()} {os.cpu_count()} cpu, {platform.python_version()}",
        "load_average": os.getloadavg()[0], "args": vars(args), "rows": rows, "highway": note,
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
