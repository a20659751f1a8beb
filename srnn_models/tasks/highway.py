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


# ------------------------------------------------------------------------------------------ S-RNN on the highway st-graph
def episodes_batch(eps: list, graph: Any) -> dict[str, Any]:
    """Equal-length episodes -> the house batch layout (:func:`srnn_envs.stgraph.batch_sequences`, numpy) of their
    :func:`~srnn_envs.driving.highway.episode_sequences`: nodes / edges (T, B, N, F), masks (B, N),
    ``targets["ego"]`` (T, B, 1), an all-true ``time_mask``."""
    from srnn_envs.driving.highway import episode_sequences
    from srnn_envs.stgraph import batch_sequences

    return batch_sequences(episode_sequences(eps, graph), pad=False)


def graph_probabilities(model: Any, graph: Any, eps: list) -> list:
    """Per-episode (T, 5) maneuver probabilities of the ego from one forward over the episodes' batch (training's
    validation only; the evaluation plays the recorded-scenes env, :func:`evaluate_graph_srnn`)."""
    import torch

    from ..srnn import to_batch

    model.eval()
    with torch.no_grad():
        device = next(model.parameters()).device
        out = model(to_batch(episodes_batch(eps, graph), device))[0]
        p = torch.softmax(out["ego"][:, :, 0, :], dim=-1).cpu().numpy()
    return [p[:, i] for i in range(len(eps))]


def graph_srnn_predictor(model: Any, graph: Any) -> Any:
    """The ``srnn-graph`` predictor: a :class:`~srnn_models.predictor.ModelPredictor` of the S-RNN of the highway
    st-graph whose action is the ego nodeRNN's softmax (5,) (B, 5 from a vector env), the maneuver action of the
    recorded-scenes env (:mod:`srnn_envs.driving.highway.recorded`) and of ``srnn/HighwayManeuver-v0``."""
    import numpy as np
    import torch
    from gymnasium import spaces

    from srnn_envs.driving.data import MANEUVERS

    from ..predictor import ModelPredictor

    def to_action(outputs: Any, single: bool) -> Any:
        p = torch.softmax(outputs["ego"][:, 0, :], dim=-1).cpu().numpy().astype(np.float32)
        return p[0] if single else p

    space = spaces.Box(0.0, 1.0, (len(MANEUVERS),), np.float32)
    pred = ModelPredictor(model.eval(), graph, space, to_action=to_action, name="srnn-graph")
    pred.model_config = model.config  # type: ignore[attr-defined]
    return pred


def train_graph_srnn(fit: list, val: list, graph: Any, iterations: int, size: str, seed: int,
                     progress: bool = False, train_log: list | None = None, device: str = "cpu") -> Any:
    """S-RNN (sizes of :mod:`srnn_models.sizes`, task highway) on the ego label with the house
    :class:`~srnn_models.train.Trainer`: the authors' decay-weighted cross-entropy
    (:func:`~srnn_models.tasks.brain4cars.decay_loss`: step t of T weighs exp(-(T - 1 - t))), Adam, gradient-norm
    clipping; the weights of the best validation NLL (last step) are kept."""
    import numpy as np
    import torch

    from srnn_envs.driving.highway import episode_sequences
    from srnn_envs.stgraph import batch_sequences

    from ..sizes import srnn_config
    from ..srnn import StructuralRNN
    from ..train import TrainConfig, Trainer
    from .brain4cars import decay_loss, decay_weights

    torch.manual_seed(seed)
    model = StructuralRNN.from_stgraph(graph, srnn_config("highway", size))
    seqs = episode_sequences(fit, graph)
    n = len(fit)
    batch_size = min(32, n)

    def sample(rng: np.random.Generator, noise: float) -> dict[str, Any]:
        batch = batch_sequences([seqs[i] for i in rng.choice(n, size=batch_size, replace=False)], pad=False)
        batch["step_weight"] = decay_weights(batch["time_mask"])
        return batch

    vy = torch.as_tensor([ep.label for ep in val], dtype=torch.long)

    def validate(m: Any) -> float:
        p = np.stack([q[-1] for q in graph_probabilities(m, graph, val)])  # [V, 5]
        return float(torch.nn.functional.nll_loss(torch.log(torch.as_tensor(p).clamp_min(1e-12)), vy))

    cfg = TrainConfig(iterations=iterations, batch_size=batch_size, optimizer="adam", lr=3e-3, clip_norm=5.0,
                      clip_value=0.0, bptt=0, validate_every=25 if val else 0, seed=seed, progress=progress,
                      device=device)
    trainer = Trainer(model, cfg, sample, loss_fn=decay_loss("ego"), validate=validate if val else None)
    hist = trainer.fit()
    if train_log is not None:
        train_log.extend(hist)
    trainer.restore_best()  # the weights of the best validation NLL (the Trainer's best-weights mechanism)
    return model.eval()


def build_graph_srnn(ctx: Any) -> Any:
    """The ``srnn-graph`` predictor of one (setting, fold): trained on the fold's fit scenes
    (``ctx.options["episodes"]`` and the fold's ``"fit"`` / ``"val"`` index lists)."""
    eps = ctx.options["episodes"]
    model = train_graph_srnn([eps[i] for i in ctx.options["fit"]], [eps[i] for i in ctx.options["val"]], ctx.graph,
                             ctx.iterations, ctx.size, ctx.seed, ctx.progress, ctx.train_log, ctx.device)
    return graph_srnn_predictor(model, ctx.graph)


def evaluate_graph_srnn(eps: list, resolved: Any, k: int, seed: int, settings: tuple, iterations: int, size: str,
                        folds: Any = None, log: Any = lambda s: None, device: str = "cpu") -> dict[str, list]:
    """The Brain4Cars protocol for the S-RNN on the highway st-graph, through
    :func:`~srnn_models.evaluation.run_protocol`: per setting and fold, train on the fold's fit split, choose the
    threshold on its validation split, score the test split (:func:`brain4cars.score_fold`). The predictor plays
    the recorded scenes of each split in the native vector env of :mod:`srnn_envs.driving.highway.recorded`
    (:func:`brain4cars.collect_probabilities`: :func:`~srnn_models.predictor.rollout_sequences_vector`, one wave).
    Returns "<label>/<setting>" -> fold scores."""
    import numpy as np

    from srnn_envs.driving.data import MANEUVERS, STEP_SECONDS
    from srnn_envs.driving.protocol import SETTINGS
    from srnn_envs.driving.protocol import fold_splits, stratified_holdout
    from srnn_envs.driving.highway import highway_graph, make_recorded_vector_env

    from ..evaluation import run_protocol
    from ..registry import FitContext
    from .brain4cars import collect_probabilities, score_fold

    graph = highway_graph(eps[0].frames[0]["node_mask:vehicle"].shape[0])
    labels = np.array([ep.label for ep in eps])
    splits = list(enumerate(fold_splits(labels, k, seed)))
    if folds is not None:
        bad = [f for f in folds if not 0 <= f < k]
        if bad:
            raise ValueError(f"--folds {bad}: the stratified split has folds {list(range(k))}")
        splits = [sp for sp in splits if sp[0] in set(folds)]
    runs, parts = [], {}
    for setting in settings:
        keep = np.isin(labels, [MANEUVERS.index(c) for c in SETTINGS[setting]])
        for fold, (train, test) in splits:
            train, test = train[keep[train]], test[keep[test]]
            fit, val = stratified_holdout(train, labels, 0.2, seed)
            runs.append((setting, fold))
            parts[(setting, fold)] = {"fit": fit, "val": val, "test": test}

    def context(run: tuple) -> FitContext:
        return FitContext(task="highway", make_env=None, graph=graph, size=size, iterations=iterations,
                          seed=seed + run[1], fold=run[1], device=device, options={"episodes": eps, **parts[run]})

    def score(run: tuple, ctx: FitContext, pred: Any) -> dict[str, Any]:
        setting, fold = run
        maneuvers = [MANEUVERS.index(c) for c in SETTINGS[setting] if c != MANEUVERS[0]]
        val, test = ctx.options["val"], ctx.options["test"]
        vp, vy = collect_probabilities(make_recorded_vector_env([eps[i] for i in val], len(val)), pred)
        tp, ty = collect_probabilities(make_recorded_vector_env([eps[i] for i in test], len(test)), pred)
        sc, _ = score_fold(vp, vy, tp, ty, maneuvers, STEP_SECONDS)
        log(f"{setting:5s} fold {fold} srnn-graph   th={sc.threshold:.2f} Pr={100 * sc.precision:5.1f} Re={100 * sc.recall:5.1f} "
            f"TTM={sc.time_to_maneuver:.2f}s FPR={100 * sc.false_positive_rate:5.1f} ({len(test)} test seq)")
        return {"scores": sc}

    scores: dict[str, list] = {}
    for label, frs in run_protocol(resolved, runs, context, score).items():
        for fr in frs:
            scores.setdefault(f"{label}/{fr.fold[0]}", []).append(fr.metrics["scores"])
    return scores


register_predictor(PredictorEntry(
    "srnn-graph", "S-RNN, highway st-graph", True, build_graph_srnn, tasks=("highway",),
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

    from . import brain4cars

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
            res = brain4cars.run_cross_validation(
                root, "stratified", args.k, args.seed, [r for r, _ in flat], settings, args.iterations, args.size,
                args.seed, folds, log=log, task="highway", device=args.device,
            )
        if scene:
            graph_scores = evaluate_graph_srnn(eps, scene, args.k, args.seed, settings, args.iterations, args.size,
                                               folds, log, args.device)
            res["scores"].update(graph_scores)
            res["summary"].update({key: fold_summary(v) for key, v in graph_scores.items()})
    source = args.data_root or f"generated highway-env scenes ({args.scenario}, {gen['episodes']} episodes, K={args.vehicles})"
    table = (f"Maneuver anticipation on {source} ({res['k']} stratified folds; thresholds chosen on the training folds)\n"
             + brain4cars.format_table(res, labels, settings))
    summary = brain4cars._json_summary(res, labels, settings, {"iterations": args.iterations, "size": args.size}, task="highway")
    summary["source"] = source
    if gen is not None:
        summary["generated"] = gen
    results = summary.pop("results")
    summary.pop("task")
    return Evaluation("highway", results, table, summary)


EVALUATE = EvaluateCommand(
    _add_evaluate, _run_evaluate, default_predictors=("srnn-graph", "srnn", "linear", "ppo"),
    data_root_help="a folder written by `srnn generate highway` (default: generate now)",
    errors=(ValueError, FileNotFoundError, KeyError, RuntimeError, ImportError),
)


def register(registry: dict[str, dict[str, Any]]) -> None:
    registry["generate"]["highway"] = (_add_generate, _run_generate)
    registry["evaluate"]["highway"] = EVALUATE
