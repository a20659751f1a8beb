"""`srnn generate highway` and `srnn evaluate --task highway`: highway-env maneuver data sets and their table.

``srnn generate highway --episodes N --out DIR [--scenario highway|intersection|both] [--vehicles K] [--seed S]``
    simulates N verified maneuver episodes (classes in turn, so balanced) and writes them in the Brain4Cars layout
    (``DIR/features/{class}_f_{F}_ww_20_df_20.mat``, the flattening of :mod:`srnn_envs.driving.highway`), which
    ``srnn data check --task brain4cars --data-root DIR`` and ``srnn evaluate --task brain4cars --data-root DIR``
    read. ``both`` writes N highway and N intersection episodes into one data set (all five classes).
``srnn evaluate --task highway [--episodes N] [--scenario ...] [--predictor srnn-graph --predictor srnn ...] [--data-root DIR]``
    generates such a data set (or reads DIR) and runs the Brain4Cars protocol on it: stratified folds, threshold
    chosen on the training folds, precision / recall / time-to-maneuver per setting (highway: Lane change,
    intersection: Turns, both: all three), the table, then one JSON line. ``srnn``, ``srnn-noedge``, ``linear``
    and ``ppo`` are the Brain4Cars predictors on the flattened features (the driver / inside / outside st-graph);
    ``srnn-graph`` is the S-RNN on the highway st-graph itself (ego, K vehicle slots, road; ego-vehicle,
    vehicle-vehicle, ego-road and temporal edges), trained by the house :class:`~srnn_models.train.Trainer` on the
    same folds (the same :func:`~srnn_envs.driving.protocol.fold_splits` of the same sequence order, the same
    validation holdout and threshold rule), so the rows compare; it is scored, like every predictor, by playing an
    env: the recorded scenes in the native vector env of :mod:`srnn_envs.driving.highway.recorded`. ``--folds``
    picks fold indices, ``--size`` / ``--iterations`` / ``--seed`` the budget, as in every task.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from typing import Any

from ..evaluation import EvaluateCommand, Evaluation, Resolved, add_folds_argument, add_training_arguments, folds_of, stderr_log
from ..commands import set_threads
from ..evaluation import number
from .. import maneuver
from ..registry import PredictorEntry
from ..registry import register as register_predictor

SCENARIO_SETTINGS = {"highway": ("lane",), "intersection": ("turns",), "both": ("lane", "turns", "all")}


def _add_scene_args(p: argparse.ArgumentParser, seed: bool = True) -> None:
    p.add_argument("--episodes", type=int, default=60, help="episodes per scenario (classes in turn)")
    p.add_argument("--scenario", choices=("highway", "intersection", "both"), default="highway")
    p.add_argument("--vehicles", type=number(int), default=5, help="K, the nearest vehicles observed")
    p.add_argument("--horizon", type=float, default=5.6, help="seconds observed before the maneuver (7 steps of 0.8 s)")
    p.add_argument("--traffic", type=number(int, zero_ok=True), default=None, help="other vehicles in the scene (default: highway-env's)")
    if seed:  # evaluate's --seed (add_training_arguments) seeds the scenes, the folds and the training alike
        p.add_argument("--seed", type=int, default=0)


def _add_generate(p: argparse.ArgumentParser) -> None:
    p.description = "simulate highway-env maneuver episodes and write them in the Brain4Cars .mat layout"
    _add_scene_args(p)
    p.add_argument("--out", required=True, help="output folder (features/*.mat are written under it)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")


def generate_all(episodes: int, scenario: str, vehicles: int, horizon: float, traffic: int | None, seed: int,
                 progress: bool) -> tuple[list, dict[str, Any]]:
    """Episodes of one scenario (or both: a highway and an intersection run) in data-set order, and a summary."""
    import time

    from srnn_envs.driving.highway import HighwayConfig, dataset_order, dataset_summary, generate_episodes

    t0 = time.perf_counter()
    scenarios = ("highway", "intersection") if scenario == "both" else (scenario,)
    eps: list = []
    cfg = None
    for i, scen in enumerate(scenarios):
        cfg = HighwayConfig.from_kwargs(scenario=scen, vehicles=vehicles, horizon=horizon, traffic=traffic)
        eps += generate_episodes(cfg, episodes, seed + i, progress)
    eps = [eps[i] for i in dataset_order(eps)]
    summary = {
        "scenario": scenario, "episodes": len(eps), "vehicles": vehicles, "seed": seed,
        **dataset_summary(eps, cfg), "seconds": round(time.perf_counter() - t0, 3),
    }
    return eps, summary


def generate(out: str, episodes: int, scenario: str, vehicles: int, horizon: float, traffic: int | None, seed: int,
             progress: bool) -> dict[str, Any]:
    """Write the data set; ``scenario="both"`` writes a highway and an intersection run (all five classes)."""
    from srnn_envs.driving.highway import write_dataset

    eps, summary = generate_all(episodes, scenario, vehicles, horizon, traffic, seed, progress)
    paths = write_dataset(out, eps, vehicles, summary["step_seconds"])
    return {"out": str(out), **summary, "files": [str(p) for p in paths]}


register_predictor(PredictorEntry(
    "srnn-graph", "S-RNN, highway st-graph", True, maneuver.build_graph_srnn, tasks=("highway",),
    description="S-RNN on the scene's own st-graph (ego, vehicle slots, road); needs generated scenes",
))


def _run_generate(args: argparse.Namespace) -> int:
    from srnn_envs.driving.highway import ManeuverGenerationError

    if args.episodes < 1:
        print("srnn generate highway: --episodes must be >= 1", file=sys.stderr)
        return 2
    try:
        s = generate(args.out, args.episodes, args.scenario, args.vehicles, args.horizon, args.traffic, args.seed,
                     not args.no_progress)
    except (ManeuverGenerationError, ValueError, TypeError, ImportError) as err:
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
    _add_scene_args(p, seed=False)
    p.add_argument("--k", type=number(int), default=3, help="stratified folds")
    add_folds_argument(p, "0-based fold indices of the stratified split")
    add_training_arguments(p, "highway", "small", 300)


def _run_evaluate(args: argparse.Namespace, resolved: Resolved) -> Evaluation:
    from srnn_envs.driving.highway import write_dataset
    from srnn_envs.driving.metrics import fold_summary

    set_threads()
    labels = [r.label for r, _ in resolved]
    settings = SCENARIO_SETTINGS[args.scenario]
    log = stderr_log(args)
    folds = folds_of(args)
    folds = None if folds is None else [int(f) for f in folds]
    scene = [(r, e) for r, e in resolved if r.name == "srnn-graph"]
    flat = [(r, e) for r, e in resolved if r.name != "srnn-graph"]
    if scene and args.data_root is not None:
        raise ValueError("srnn-graph needs the scenes (the flattened files hold no st-graph); leave out --data-root "
                         "or the predictor")
    gen = None
    with tempfile.TemporaryDirectory() as tmp:
        root = args.data_root
        if root is None:
            root = tmp
            eps, gen = generate_all(args.episodes, args.scenario, args.vehicles, args.horizon, args.traffic,
                                    args.seed, not args.no_progress)
            write_dataset(tmp, eps, args.vehicles, gen["step_seconds"])
        res: dict[str, Any] = {"scores": {}, "summary": {}, "k": args.k, "source": root, "folds": "stratified", "seconds": 0.0}
        if flat:
            try:
                res = maneuver.run_cross_validation(
                    root, "stratified", args.k, args.seed, [r for r, _ in flat], settings, args.iterations,
                    args.size, args.seed, folds, log=log, task="highway", device=args.device,
                )
            except ValueError as err:
                if root != tmp:
                    raise
                # the user named no folder: name what they asked for, never the temporary one
                raise ValueError(str(err).replace(str(tmp), f"the {args.episodes} generated episodes") +
                                 f" (--episodes {args.episodes} is too few for {args.k} stratified folds; generate "
                                 "more)") from None
        if scene:
            graph_scores = maneuver.evaluate_graph_srnn(eps, scene, args.k, args.seed, settings, args.iterations, args.size,
                                               folds, log, args.device)
            res["scores"].update(graph_scores)
            res["summary"].update({key: fold_summary(v) for key, v in graph_scores.items()})
    source = args.data_root or f"generated highway-env scenes ({args.scenario}, {gen['episodes']} episodes, K={args.vehicles})"
    table = (f"Maneuver anticipation on {source} ({res['k']} stratified folds; thresholds chosen on the training folds)\n"
             + maneuver.format_table(res, labels, settings))
    summary = maneuver.json_summary(res, labels, settings, {"iterations": args.iterations, "size": args.size}, task="highway")
    summary["source"] = source
    if gen is not None:
        summary["generated"] = gen
    results = summary.pop("results")
    summary.pop("task")
    return Evaluation("highway", results, table, summary)


EVALUATE = EvaluateCommand(
    _add_evaluate, _run_evaluate, default_predictors=("srnn-graph", "srnn", "linear", "ppo"),
    data_root_help="a folder written by `srnn generate highway` (default: generate now)", synthetic_root=None,
    errors=(ValueError, FileNotFoundError, KeyError, RuntimeError, ImportError),
)


def register(registry: dict[str, dict[str, Any]]) -> None:
    registry["generate"]["highway"] = (_add_generate, _run_generate)
    registry["evaluate"]["highway"] = EVALUATE
