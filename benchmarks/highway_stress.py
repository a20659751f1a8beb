"""Stress test of the highway-env st-graph extraction: graphs per second, memory, overhead, S-RNN streaming, leaks.

For each vehicle count K (default 5, 10, 20, 50) a highway scene (``highway-fast-v0``'s ``HighwayEnvFast``, 4
frames of 0.2 s per 0.8 s step) holds K other vehicles and the st-graph observes all of them (K vehicle slots,
K (K - 1) / 2 vehicle-vehicle edges). Measured per K, in one process, one thread:

* ``highway-env step``: highway-env's own ``env.step(IDLE)`` (its MDP ego, its Kinematics observation and reward)
  on the same scene settings: the reference rate;
* ``scene step``: our :meth:`HighwayScene.advance` (the same 4 highway-env frames with the IDM ego);
* ``extract``: our :meth:`HighwayScene.observe` (one st-graph: slots, features, masks, temporal edges);
  ``graphs/s`` = 1 / extract, and ``overhead`` = extract / highway-env step, the ratio measured in this run;
* ``S-RNN step``: :meth:`StructuralRNN.step` on that graph's observation (Brain4Cars sizes: LSTM(64) edgeRNNs,
  RNN(64) nodeRNN), the streaming inference a deployed predictor runs each step, with the state carried over;
* ``peak KiB``: tracemalloc peak of one extraction (a separate pass, so timing runs without tracemalloc), and the
  bytes of one observation.

Then one long episode (``--long-steps`` steps, K = ``--long-vehicles``, the scene reset when the 10 km road ends)
with extraction every step: graphs/s over the first and the last tenth and the RSS slope; and the same run again
under tracemalloc (``--leak-steps``) for the traced-bytes slope. Slopes are least-squares fits over the second half
of samples taken every ``--sample-every`` steps (the first half covers warm-up: the bounded lane history filling,
allocator pools). Prints a table, then one JSON line (last).

    .venv/bin/python benchmarks/highway_stress.py                  # K = 5, 10, 20, 50; 100 steps each; 2000 long
    .venv/bin/python benchmarks/highway_stress.py --quick          # K = 5, 20; 30 steps; 400 long
"""

from __future__ import annotations

import gc
import json
import os
import platform
import resource
import sys
import time
import tracemalloc
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from _args import parse_dataclass_args  # noqa: E402  (benchmarks/, the script's folder, is on sys.path)
from srnn_envs.driving.highway import HighwayConfig, HighwayScene  # noqa: E402


@dataclass
class Args:
    vehicles: str = "5,10,20,50"
    """comma-separated vehicle counts K (scene traffic = K, st-graph slots = K)"""
    steps: int = 100
    """timed steps per K (after 3 warm-up steps)"""
    long_steps: int = 2000
    """steps of the long episode (leak check)"""
    long_vehicles: int = 10
    """K of the long episode"""
    leak_steps: int = 0
    """steps of the traced (tracemalloc) leak pass; 0: as many as long_steps"""
    sample_every: int = 50
    """memory sampling period of the long episode, in steps"""
    srnn: bool = True
    """time S-RNN streaming inference per step (needs torch)"""
    seed: int = 0
    """scene seed"""
    quick: bool = False
    """a quick look: K = 5, 20; 30 steps; a 400-step long episode"""


def parse() -> Args:
    a, _ = parse_dataclass_args(Args, __doc__.split("\n\n")[0])
    if a.quick:  # only the settings left at their defaults
        quick = {"vehicles": "5,20", "steps": 30, "long_steps": 400}
        for name, value in quick.items():
            if getattr(a, name) == Args.__dataclass_fields__[name].default:
                setattr(a, name, value)
    return a


def rss_bytes() -> int:
    """Resident set size now (Linux /proc), else the peak from getrusage."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def obs_bytes(obs: dict) -> int:
    return int(sum(v.nbytes for v in obs.values()))


def scene_for(k: int, seed: int) -> HighwayScene:
    # every vehicle of the scene in the graph: K slots, traffic K, no perception cut-off
    cfg = HighwayConfig(scenario="highway", vehicles=k, traffic=k, perception_distance=1e6)
    scene = HighwayScene(cfg)
    scene.reset(seed, initial_lane=1)
    return scene


def highway_env_rate(k: int, steps: int, seed: int) -> float:
    """Seconds per highway-env ``env.step`` with its own ego and observation, same frames per step."""
    from highway_env.envs.highway_env import HighwayEnvFast

    env = HighwayEnvFast(config={"vehicles_count": k, "lanes_count": 3, "simulation_frequency": 5,
                                 "policy_frequency": 1.25, "duration": 10_000})
    env.reset(seed=seed)
    for _ in range(3):
        env.step(1)
    t = 0.0
    for _ in range(steps):
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(1)  # IDLE
        t += time.perf_counter() - t0
        if term or trunc:
            env.reset(seed=seed + 1)
    return t / steps


def main() -> int:
    args = parse()
    ks = [int(x) for x in args.vehicles.split(",") if x.strip()]
    torch = model_for = None
    if args.srnn:
        import torch  # noqa: F811

        from srnn_models.sizes import srnn_config
        from srnn_models.srnn import StructuralRNN, observation_to_batch

        torch.set_num_threads(1)
        torch.manual_seed(0)

        def model_for(graph):  # noqa: F811
            return StructuralRNN.from_stgraph(graph, srnn_config("brain4cars", "paper")).eval()

    rows = []
    for k in ks:
        scene = scene_for(k, args.seed)
        scene.observe()
        for _ in range(3):  # warm-up
            scene.advance()
            scene.observe()
        adv = ext = 0.0
        frames = []
        for _ in range(args.steps):
            t0 = time.perf_counter()
            scene.advance()
            t1 = time.perf_counter()
            obs = scene.observe()
            t2 = time.perf_counter()
            adv += t1 - t0
            ext += t2 - t1
            frames.append(obs)
            if scene.crashed:
                scene.reset(args.seed + 1, initial_lane=1)
        adv /= args.steps
        ext /= args.steps
        observed = float(np.mean([f["node_mask:vehicle"].sum() for f in frames]))
        # memory of one extraction (separate pass: tracemalloc slows the code it traces)
        gc.collect()
        tracemalloc.start()
        peaks = []
        for _ in range(10):
            scene.advance()
            tracemalloc.reset_peak()
            base = tracemalloc.get_traced_memory()[0]
            obs = scene.observe()
            peaks.append(tracemalloc.get_traced_memory()[1] - base)
        tracemalloc.stop()
        hw = highway_env_rate(k, args.steps, args.seed)
        srnn_s = float("nan")
        if model_for is not None:
            model = model_for(scene.graph)
            state = None
            with torch.no_grad():
                for f in frames[:3]:
                    _, state = model.step(observation_to_batch(scene.graph, f), state)
                t0 = time.perf_counter()
                for f in frames:
                    _, state = model.step(observation_to_batch(scene.graph, f), state)
                srnn_s = (time.perf_counter() - t0) / len(frames)
        rows.append({
            "vehicles": k, "observed": round(observed, 2), "highway_env_step_ms": 1e3 * hw, "scene_step_ms": 1e3 * adv,
            "extract_ms": 1e3 * ext, "graphs_per_s": 1.0 / ext, "overhead_ratio": ext / hw,
            "srnn_step_ms": 1e3 * srnn_s, "extract_peak_kib": max(peaks) / 1024, "obs_kib": obs_bytes(obs) / 1024,
        })
        print(f"K={k:3d} done", file=sys.stderr, flush=True)

    del scene, frames  # the sweep's last scene: only the long run's scene may hold vehicles below
    # ---------------------------------------------------------------- the long episode: rate and memory slope
    # pass 1, untraced: extraction time per step and RSS; pass 2, traced: tracemalloc's current bytes. The
    # bookkeeping arrays are allocated up front so the measurement itself does not grow.
    def long_run(steps: int, traced: bool) -> tuple[np.ndarray, np.ndarray, int, float]:
        scene = scene_for(args.long_vehicles, args.seed)
        scene.observe()
        times = np.zeros(steps)
        samples = np.zeros((steps // args.sample_every + 1, 2))
        resets, crashes, n = 0, 0, 0
        gc.collect()
        if traced:
            tracemalloc.start()
        t_start = time.perf_counter()
        for i in range(steps):
            t0 = time.perf_counter()
            scene.observe()
            times[i] = time.perf_counter() - t0
            scene.advance()
            if scene.crashed or scene.ego.position[0] > 9_500:  # the straight road is 10 km long
                crashes += int(scene.crashed)
                scene.reset(args.seed + 1 + resets, initial_lane=1)
                resets += 1
            if i % args.sample_every == 0:
                gc.collect()
                samples[n] = (i, tracemalloc.get_traced_memory()[0] if traced else rss_bytes())
                n += 1
        seconds = time.perf_counter() - t_start
        if traced:
            tracemalloc.stop()
        alive.append(live_vehicles())
        return times, samples[:n], (resets, crashes), seconds

    from highway_env.vehicle.kinematics import Vehicle

    def live_vehicles() -> int:
        """highway-env vehicles still alive (the scene holds traffic + 1; more would be a leak across resets)."""
        gc.collect()
        with warnings.catch_warnings():  # isinstance on every live object touches deprecated torch attributes
            warnings.simplefilter("ignore")
            return sum(isinstance(o, Vehicle) for o in gc.get_objects())

    alive: list[int] = []

    def slope(samples: np.ndarray) -> float:
        half = samples[len(samples) // 2:]
        return float(np.polyfit(half[:, 0], half[:, 1], 1)[0]) if len(half) >= 2 else float("nan")

    times, rss, (resets, crashes), long_s = long_run(args.long_steps, traced=False)
    _, traced, _, _ = long_run(args.leak_steps or args.long_steps, traced=True)
    tenth = max(1, len(times) // 10)
    long_row = {
        "steps": args.long_steps, "vehicles": args.long_vehicles, "scene_resets": resets, "ego_crashes": crashes, "seconds": round(long_s, 2),
        "graphs_per_s_first_tenth": tenth / times[:tenth].sum(), "graphs_per_s_last_tenth": tenth / times[-tenth:].sum(),
        "rss_slope_bytes_per_step": slope(rss), "rss_mib_start": rss[0, 1] / 2**20, "rss_mib_end": rss[-1, 1] / 2**20,
        "traced_steps": int(args.leak_steps or args.long_steps), "traced_slope_bytes_per_step": slope(traced),
        "traced_bytes_start": int(traced[0, 1]), "traced_bytes_end": int(traced[-1, 1]),
        "vehicles_alive_after_run": max(alive), "vehicles_in_scene": args.long_vehicles + 1,
    }

    # ---------------------------------------------------------------- table, then the JSON line
    head = (f"{'K':>4} {'observed':>8} {'hw-env step ms':>14} {'scene step ms':>13} {'extract ms':>10} {'graphs/s':>9} "
            f"{'overhead':>8} {'S-RNN step ms':>13} {'peak KiB':>8} {'obs KiB':>8}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['vehicles']:>4} {r['observed']:>8.1f} {r['highway_env_step_ms']:>14.2f} {r['scene_step_ms']:>13.2f} "
              f"{r['extract_ms']:>10.3f} {r['graphs_per_s']:>9.0f} {r['overhead_ratio']:>8.3f} {r['srnn_step_ms']:>13.2f} "
              f"{r['extract_peak_kib']:>8.1f} {r['obs_kib']:>8.1f}")
    lr = long_row
    print(f"\nlong episode: {lr['steps']} steps, K={lr['vehicles']}, {lr['scene_resets']} scene resets "
          f"({lr['ego_crashes']} after an ego crash, the others at the road's end), {lr['seconds']} s; "
          f"graphs/s first tenth {lr['graphs_per_s_first_tenth']:.0f}, last tenth {lr['graphs_per_s_last_tenth']:.0f}")
    print(f"memory slope over the second half: RSS {lr['rss_slope_bytes_per_step']:.1f} B/step "
          f"({lr['rss_mib_start']:.1f} -> {lr['rss_mib_end']:.1f} MiB); tracemalloc ({lr['traced_steps']} steps) "
          f"{lr['traced_slope_bytes_per_step']:.2f} B/step ({lr['traced_bytes_start'] / 1024:.1f} -> "
          f"{lr['traced_bytes_end'] / 1024:.1f} KiB traced); highway-env vehicles alive after the run "
          f"{lr['vehicles_alive_after_run']} (the scene holds {lr['vehicles_in_scene']})")
    out = {
        "benchmark": "highway_stress", "machine": f"{platform.machine()} {os.cpu_count()} cpu, {platform.python_version()}",
        "args": vars(args), "per_vehicles": rows, "long": long_row,
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
