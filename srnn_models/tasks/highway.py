"""`srnn generate highway` and `srnn evaluate --task highway`: highway-env maneuver data sets and their table.

``srnn generate highway --episodes N --out DIR [--scenario highway|intersection|both] [--vehicles K] [--seed S]``
    simulates N verified maneuver episodes (classes in turn, so balanced) and writes them in the Brain4Cars layout
    (``DIR/features/{class}_f_{F}_ww_20_df_20.mat``, the flattening of :mod:`srnn_envs.driving.highway`), which
    ``srnn data check --task brain4cars --data-root DIR`` and ``srnn evaluate --task brain4cars --data-root DIR``
    read. ``both`` writes N highway and N intersection episodes into one data set (all five classes).
``srnn evaluate --task highway [--episodes N] [--scenario ...] [--predictors srnn-graph,srnn,linear,ppo] [--data-root DIR]``
    generates such a data set (or reads DIR) and runs the Brain4Cars protocol on it: stratified folds, threshold
    chosen on the training folds, precision / recall / time-to-maneuver per setting (highway: Lane change,
    intersection: Turns, both: all three), the table, then one JSON line. ``srnn``, ``srnn-noedge``, ``linear``
    and ``ppo`` are the Brain4Cars predictors on the flattened features (the driver / inside / outside st-graph);
    ``srnn-graph`` is the S-RNN on the highway st-graph itself (ego, K vehicle slots, road; ego-vehicle,
    vehicle-vehicle, ego-road and temporal edges), trained here on the same folds (the same
    :func:`~srnn_envs.driving.folds.fold_splits` of the same sequence order, the same validation holdout and
    threshold rule), so the rows compare.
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


# ------------------------------------------------------------------------------------------ S-RNN on the highway st-graph
def episodes_batch(eps: list, graph: Any) -> dict[str, dict[str, Any]]:
    """Equal-length episodes -> the house data shape (numpy): nodes / edges (T, B, N, F), masks (B, N).

    A vehicle slot's mask is "present at some step": absent steps already carry zero features and zero edges, and
    the ego's prediction does not read the vehicles' nodeRNN outputs, so for the ego this equals the env's
    per-step masks (what streaming ``StructuralRNN.step`` sees)."""
    import numpy as np

    from srnn_envs.stgraph import obs_key

    out: dict[str, dict[str, Any]] = {"nodes": {}, "edges": {}, "node_mask": {}, "edge_mask": {}}
    for part, names in (("node", graph.node_type_names), ("edge", [e.name for e in graph.edge_types])):
        for n in names:
            x = np.stack([np.stack([f[obs_key(part, n)] for f in ep.frames]) for ep in eps], axis=1)  # [T, B, N, F]
            m = np.stack([np.stack([f[obs_key(part + "_mask", n)] for f in ep.frames]).any(axis=0) for ep in eps])
            out[part + "s"][n] = x
            out[part + "_mask"][n] = m
    return out


def train_graph_srnn(fit: list, val: list, graph: Any, iterations: int, size: str, seed: int) -> Any:
    """S-RNN (Brain4Cars sizes, or 16-wide for ``size="small"``) on the ego label, the authors' decay-weighted
    cross-entropy (step t of T weighs exp(-(T - 1 - t))), Adam, gradient-norm clipping; the weights of the best
    validation NLL (last step) are kept."""
    import copy

    import numpy as np
    import torch

    from ..srnn import SRNNConfig, StructuralRNN, to_batch

    torch.manual_seed(seed)
    cfg = SRNNConfig.paper_driving() if size == "paper" else SRNNConfig(edge_layers=("lstm:16",), node_layers=("rnn:16",))
    model = StructuralRNN.from_stgraph(graph, cfg)
    data = to_batch(episodes_batch(fit, graph))
    y = torch.as_tensor([ep.label for ep in fit], dtype=torch.long)
    vdata = to_batch(episodes_batch(val, graph)) if val else None
    vy = torch.as_tensor([ep.label for ep in val], dtype=torch.long)
    T = next(iter(data["nodes"].values())).shape[0]
    w = torch.exp(-torch.arange(T - 1, -1, -1, dtype=torch.float32))[:, None]  # [T, 1]
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    rng = np.random.default_rng(seed)
    n = len(fit)
    best = (float("inf"), copy.deepcopy(model.state_dict()))
    for it in range(iterations):
        idx = torch.as_tensor(rng.choice(n, size=min(32, n), replace=False))
        batch = {part: {k: (v[:, idx] if part in ("nodes", "edges") else v[idx]) for k, v in d.items()}
                 for part, d in data.items()}
        logits = model(batch)[0]["ego"][:, :, 0, :]  # [T, B, C]
        ce = torch.nn.functional.cross_entropy(logits.reshape(-1, logits.shape[-1]), y[idx].repeat(T), reduction="none")
        loss = (ce.reshape(T, -1) * w).sum(0).mean()
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        opt.step()
        if vdata is not None and ((it + 1) % 25 == 0 or it + 1 == iterations):
            with torch.no_grad():
                vl = torch.nn.functional.cross_entropy(model(vdata)[0]["ego"][-1, :, 0, :], vy).item()
            if vl < best[0]:
                best = (vl, copy.deepcopy(model.state_dict()))
    if vdata is not None:
        model.load_state_dict(best[1])
    return model.eval()


def graph_probabilities(model: Any, eps: list, graph: Any) -> list:
    """Per-episode (T, 5) maneuver probabilities of the ego."""
    import torch

    from ..srnn import to_batch

    with torch.no_grad():
        p = torch.softmax(model(to_batch(episodes_batch(eps, graph)))[0]["ego"][:, :, 0, :], dim=-1).numpy()
    return [p[:, i] for i in range(len(eps))]


def evaluate_graph_srnn(eps: list, k: int, seed: int, settings: tuple, iterations: int, size: str,
                        log: Any = lambda s: None) -> dict[str, list]:
    """The Brain4Cars protocol for the S-RNN on the highway st-graph: per setting and fold, train on the fold's
    fit split, choose the threshold on its validation split, score the test split (:func:`brain4cars.score_fold`).
    Returns key -> fold scores."""
    import numpy as np

    from srnn_envs.driving.data import MANEUVERS, STEP_SECONDS
    from srnn_envs.driving.env import SETTINGS
    from srnn_envs.driving.protocol import fold_splits, stratified_holdout
    from srnn_envs.driving.highway import highway_graph

    from .brain4cars import score_fold

    graph = highway_graph(eps[0].frames[0]["node_mask:vehicle"].shape[0])
    labels = np.array([ep.label for ep in eps])
    scores: dict[str, list] = {}
    for setting in settings:
        keep = np.isin(labels, [MANEUVERS.index(c) for c in SETTINGS[setting]])
        maneuvers = [MANEUVERS.index(c) for c in SETTINGS[setting] if c != MANEUVERS[0]]
        for fold, (train, test) in enumerate(fold_splits(labels, k, seed)):
            train, test = train[keep[train]], test[keep[test]]
            fit, val = stratified_holdout(train, labels, 0.2, seed)
            model = train_graph_srnn([eps[i] for i in fit], [eps[i] for i in val], graph, iterations, size, seed + fold)
            vp = graph_probabilities(model, [eps[i] for i in val], graph)
            tp = graph_probabilities(model, [eps[i] for i in test], graph)
            sc, _ = score_fold(vp, labels[val], tp, labels[test], maneuvers, STEP_SECONDS)
            scores.setdefault(f"srnn-graph/{setting}", []).append(sc)
            log(f"{setting:5s} fold {fold} srnn-graph   th={sc.threshold:.2f} Pr={100 * sc.precision:5.1f} Re={100 * sc.recall:5.1f} "
                f"TTM={sc.time_to_maneuver:.2f}s FPR={100 * sc.false_positive_rate:5.1f} ({len(test)} test seq)")
    return scores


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
    from . import brain4cars

    _add_scene_args(p)
    p.add_argument("--data-root", default=None, help="a folder written by `srnn generate highway` (default: generate now)")
    p.add_argument("--predictors", default="srnn-graph,srnn,linear,ppo",
                   help=f"comma-separated, from srnn-graph (the S-RNN on the highway st-graph) and {sorted(brain4cars.PREDICTOR_BUILDERS)}")
    p.add_argument("--k", type=int, default=3, help="stratified folds")
    p.add_argument("--iterations", type=int, default=300, help="training iterations per S-RNN (PPO: 16x as many steps)")
    p.add_argument("--size", choices=("paper", "small"), default="small")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")


def _run_evaluate(args: argparse.Namespace) -> int:
    import torch

    from srnn_envs.driving.data import ManeuverDataError
    from srnn_envs.driving.highway import ManeuverGenerationError, write_dataset
    from srnn_envs.driving.metrics import fold_summary

    from . import brain4cars

    torch.set_num_threads(1)
    predictors = [s.strip() for s in args.predictors.split(",") if s.strip()]
    settings = SCENARIO_SETTINGS[args.scenario]
    log = (lambda s: None) if args.no_progress else (lambda s: print(s, file=sys.stderr, flush=True))
    if "srnn-graph" in predictors and args.data_root is not None:
        print("srnn evaluate --task highway: srnn-graph needs the scenes (the flattened files hold no st-graph); "
              "leave out --data-root or the predictor", file=sys.stderr)
        return 2
    flat = [p for p in predictors if p != "srnn-graph"]
    gen = None
    with tempfile.TemporaryDirectory() as tmp:
        root = args.data_root
        try:
            if root is None:
                root = tmp
                eps, gen = generate_all(args.episodes, args.scenario, args.vehicles, args.horizon, args.traffic,
                                        args.seed, not args.no_progress)
                write_dataset(tmp, eps, args.vehicles, gen["step_seconds"])
            res: dict[str, Any] = {"scores": {}, "summary": {}, "k": args.k}
            if flat:
                res = brain4cars.run_cross_validation(
                    root, "stratified", args.k, args.seed, flat, settings, args.iterations, args.size, args.seed, log=log,
                )
            if "srnn-graph" in predictors:
                graph_scores = evaluate_graph_srnn(eps, args.k, args.seed, settings, args.iterations, args.size, log)
                res["scores"].update(graph_scores)
                res["summary"].update({key: fold_summary(v) for key, v in graph_scores.items()})
        except (ManeuverDataError, ManeuverGenerationError, ValueError) as err:
            print(f"srnn evaluate --task highway: {err}", file=sys.stderr)
            return 2
    source = args.data_root or f"generated highway-env scenes ({args.scenario}, {gen['episodes']} episodes, K={args.vehicles})"
    print(f"Maneuver anticipation on {source} ({res['k']} stratified folds; thresholds chosen on the training folds)")
    print(brain4cars.format_table(res, predictors, settings))
    summary = brain4cars._json_summary(res, predictors, settings, {"iterations": args.iterations, "size": args.size})
    summary["source"] = source
    if gen is not None:
        summary["generated"] = gen
    if args.json:
        print(json.dumps(summary))
    return 0


def register(registry: dict[str, dict[str, Any]]) -> None:
    registry["generate"]["highway"] = (_add_generate, _run_generate)
    registry["evaluate"]["highway"] = (_add_evaluate, _run_evaluate)
