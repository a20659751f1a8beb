"""`srnn generate highway` and `srnn evaluate --task highway`: highway-env maneuver data sets and their table.

``srnn generate highway --episodes N --out DIR [--scenario highway|intersection|both] [--vehicles K] [--seed S]``
    simulates N verified maneuver episodes (classes in turn, so balanced) and writes them in the Brain4Cars layout
    (``DIR/features/{class}_f_{F}_ww_20_df_20.mat``, the flattening of :mod:`srnn_envs.driving.highway`), which
    ``srnn data check --task brain4cars --data-root DIR`` and ``srnn evaluate --task brain4cars --data-root DIR``
    read. ``both`` writes N highway and N intersection episodes into one data set (all five classes).
``srnn evaluate --task highway [--episodes N] [--scenario ...] [--predictors srnn,linear,ppo] [--data-root DIR]``
    generates such a data set (or reads DIR) and runs the Brain4Cars protocol on it: stratified folds, threshold
    chosen on the training folds, precision / recall / time-to-maneuver per setting (highway: Lane change,
    intersection: Turns, both: all three), the table, then one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from typing import Any

SCENARIO_SETTINGS = {"highway": ("lane",), "intersection": ("turns",), "both": ("lane", "turns", "all")}


def _add_scene_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--episodes", type=int, default=60, help="episodes per scenario (classes in turn)")
    p.add_argument("--scenario", choices=("highway", "intersection", "both"), default="highway")
    p.add_argument("--vehicles", type=int, default=5, help="K, the nearest vehicles observed")
    p.add_argument("--horizon", type=float, default=5.6, help="seconds observed before the maneuver (7 steps of 0.8 s)")
    p.add_argument("--traffic", type=int, default=None, help="other vehicles in the scene (default: highway-env's)")
    p.add_argument("--seed", type=int, default=0)


def _add_generate(p: argparse.ArgumentParser) -> None:
    p.description = "simulate highway-env maneuver episodes and write them in the Brain4Cars .mat layout"
    _add_scene_args(p)
    p.add_argument("--out", required=True, help="output folder (features/*.mat are written under it)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")


def generate(out: str, episodes: int, scenario: str, vehicles: int, horizon: float, traffic: int | None, seed: int,
             progress: bool) -> dict[str, Any]:
    """Write the data set; ``scenario="both"`` concatenates a highway and an intersection run per class."""
    import numpy as np

    from srnn_envs.driving.brain4cars import MANEUVERS, load_maneuver_dataset, save_maneuver_dataset
    from srnn_envs.driving.highway import flat_feature_names, generate_dataset

    kw = {"horizon": horizon, "traffic": traffic}
    if scenario != "both":
        return generate_dataset(out, episodes, scenario, vehicles, seed, progress, **kw)
    parts = []
    by_class: dict[str, list[np.ndarray]] = {m: [] for m in MANEUVERS}
    with tempfile.TemporaryDirectory() as tmp:
        for i, scen in enumerate(("highway", "intersection")):
            d = f"{tmp}/{scen}"
            parts.append(generate_dataset(d, episodes, scen, vehicles, seed + i, progress, **kw))
            ds = load_maneuver_dataset(d)
            for x, y in zip(ds.features, ds.labels):
                by_class[MANEUVERS[int(y)]].append(x)
    names, n_outside = flat_feature_names(vehicles)
    paths = save_maneuver_dataset(out, by_class, names, n_outside, step_seconds=parts[0]["step_seconds"])
    return {
        "out": out, "scenario": "both", "episodes": 2 * episodes, "vehicles": vehicles, "seed": seed,
        "class_counts": {m: len(v) for m, v in by_class.items()}, "features": len(names), "outside_features": n_outside,
        "retries": sum(p["retries"] for p in parts), "seconds": round(sum(p["seconds"] for p in parts), 3),
        "files": [str(p) for p in paths],
    }


def _run_generate(args: argparse.Namespace) -> int:
    from srnn_envs.driving.highway import ManeuverGenerationError

    if args.episodes < 1:
        print("srnn generate highway: --episodes must be >= 1", file=sys.stderr)
        return 2
    try:
        s = generate(args.out, args.episodes, args.scenario, args.vehicles, args.horizon, args.traffic, args.seed,
                     not args.no_progress)
    except (ManeuverGenerationError, ValueError, TypeError) as err:
        print(f"srnn generate highway: {err}", file=sys.stderr)
        return 2
    except ImportError as err:
        print(f"srnn generate highway: {err}", file=sys.stderr)
        return 2
    print(f"wrote {s['episodes']} episodes to {s['out']}/features ({s['features']} features per step, "
          f"{s['outside_features']} outside; {s['retries']} scene redraws; {s['seconds']} s)")
    for c, n in s["class_counts"].items():
        print(f"  {c:12s} {n:5d}")
    if args.json:
        print(json.dumps({k: v for k, v in s.items() if k != "config"}))
    return 0


def _add_evaluate(p: argparse.ArgumentParser) -> None:
    from . import brain4cars

    _add_scene_args(p)
    p.add_argument("--data-root", default=None, help="a folder written by `srnn generate highway` (default: generate now)")
    p.add_argument("--predictors", default="srnn,linear,ppo", help=f"comma-separated, from {sorted(brain4cars.PREDICTOR_BUILDERS)}")
    p.add_argument("--k", type=int, default=3, help="stratified folds")
    p.add_argument("--iterations", type=int, default=300, help="training iterations per S-RNN (PPO: 16x as many steps)")
    p.add_argument("--size", choices=("paper", "small"), default="small")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")


def _run_evaluate(args: argparse.Namespace) -> int:
    import torch

    from srnn_envs.driving.brain4cars import ManeuverDataError
    from srnn_envs.driving.highway import ManeuverGenerationError

    from . import brain4cars

    torch.set_num_threads(1)
    predictors = [s.strip() for s in args.predictors.split(",") if s.strip()]
    settings = SCENARIO_SETTINGS[args.scenario]
    log = (lambda s: None) if args.no_progress else (lambda s: print(s, file=sys.stderr, flush=True))
    with tempfile.TemporaryDirectory() as tmp:
        root = args.data_root
        gen = None
        try:
            if root is None:
                root = tmp
                gen = generate(tmp, args.episodes, args.scenario, args.vehicles, args.horizon, args.traffic, args.seed,
                               not args.no_progress)
            res = brain4cars.run_cross_validation(
                root, "stratified", args.k, args.seed, predictors, settings, args.iterations, args.size, args.seed,
                log=log,
            )
        except (ManeuverDataError, ManeuverGenerationError, ValueError) as err:
            print(f"srnn evaluate --task highway: {err}", file=sys.stderr)
            return 2
    source = args.data_root or f"generated highway-env scenes ({args.scenario}, {gen['episodes']} episodes, K={args.vehicles})"
    print(f"Maneuver anticipation on {source} ({res['k']} stratified folds; thresholds chosen on the training folds)")
    print(brain4cars.format_table(res, predictors, settings))
    summary = brain4cars._json_summary(res, predictors, settings, {"iterations": args.iterations, "size": args.size})
    summary["source"] = source
    if gen is not None:
        summary["generated"] = {k: v for k, v in gen.items() if k not in ("config", "files", "out")}
    if args.json:
        print(json.dumps(summary))
    return 0


def register(registry: dict[str, dict[str, Any]]) -> None:
    registry["generate"]["highway"] = (_add_generate, _run_generate)
    registry["evaluate"]["highway"] = (_add_evaluate, _run_evaluate)
