"""`srnn ... --task brain4cars`: data check, train and the paper's maneuver-anticipation table.

``srnn data check --task brain4cars --data-root R [--json]``
    sequences per class, steps, feature ranges (and the released split when R has ``rnn_splits``).
``srnn train --task brain4cars [--data-root R] [--model srnn] [--fold F] --out DIR``
    trains one predictor on a fold's training split, picks its threshold on the validation part, writes
    ``DIR/checkpoint.pt`` (S-RNN weights + config + threshold) and ``DIR/metrics.jsonl``, reports the test fold.
``srnn evaluate --task brain4cars [--data-root R] [--split stratified|released] [--folds 0 1 ...] --predictor srnn ...``
    cross-validation: for every setting (Lane change, Turns, All) and fold, each predictor is trained on the
    fold's training split less a stratified validation part (or loaded from ``NAME=CHECKPOINT``), its threshold is
    chosen on that validation part (training folds only), and it plays the test fold through
    ``srnn/ManeuverAnticipation-v0``; the table gives precision, recall and time-to-maneuver (mean over folds, std
    in parentheses) beside the published rows, and the last line is one JSON object. ``--out DIR`` also writes the
    threshold sweep plot and results.json.

The protocol, its predictors and its table: :mod:`srnn_models.maneuver` (adding a predictor is told there).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from srnn_envs.driving.metrics import PUBLISHED_PROTOCOL, THRESHOLD_ON, THRESHOLD_RULES, score_fold
from srnn_envs.driving.protocol import setting_maneuvers

from .. import maneuver
from ..commands import add_synthetic_argument, set_threads
from ..evaluation import EvaluateCommand, Evaluation, Resolved, add_device_arguments, add_folds_argument, add_training_arguments
from ..evaluation import folds_of, stderr_log
from ..evaluation import number as _number
from ..evaluation import rate as _rate
from ..registry import FitContext, PredictorEntry
from ..registry import register as register_predictor

__all__ = ["register"]


_MANEUVER_TASKS = ("brain4cars", "highway")
for _e in (
    PredictorEntry("srnn", maneuver.TITLES["srnn"], True, maneuver.build_srnn, lambda ctx, ck: maneuver.load_srnn("srnn", ctx, ck),
                   tasks=_MANEUVER_TASKS, description="driver/inside/outside st-graph, the authors' decay loss"),
    PredictorEntry("srnn-noedge", maneuver.TITLES["srnn-noedge"], True, maneuver.build_srnn_noedge,
                   lambda ctx, ck: maneuver.load_srnn("srnn-noedge", ctx, ck), tasks=_MANEUVER_TASKS),
    PredictorEntry("linear", maneuver.TITLES["linear"], True, maneuver.build_linear, tasks=_MANEUVER_TASKS,
                   description="softmax regression on the last 7 steps' features"),
    PredictorEntry("ppo", maneuver.TITLES["ppo"], True, "srnn_models.sb3_predictor:build_maneuver_ppo", tasks=_MANEUVER_TASKS,
                   description="stable-baselines3 PPO (the sb3 extra)"),
):
    register_predictor(_e)


# ------------------------------------------------------------------------------------------ commands
def _add_common(p: argparse.ArgumentParser, common: bool = True) -> None:
    if common:
        p.add_argument("--data-root", default=None, help="Brain4Cars folder (features/*.mat); default $SRNN_BRAIN4CARS_ROOT, else synthetic")
        add_synthetic_argument(p)
        p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    p.add_argument("--synthetic-sequences", type=_number(int), default=200, help="size of the synthetic source (no data root)")


def _add_data_check(p: argparse.ArgumentParser) -> None:
    _add_common(p)


def _run_data_check(args: argparse.Namespace) -> int:
    from srnn_envs.driving.data import ManeuverDataError, released_split, resolve_root
    from srnn_envs.driving.env import load_source

    try:
        ds = load_source(args.data_root, {"sequences": args.synthetic_sequences})
    except ManeuverDataError as err:
        print(f"srnn data check: {err}", file=sys.stderr)
        return 2
    s = ds.summary()
    print(f"source: {s['source']}")
    print(f"sequences: {s['sequences']}   features: {s['features']} ({s['inside_features']} inside, {s['outside_features']} outside)   step: {s['step_seconds']} s")
    print(f"steps per sequence: min {s['steps']['min']}, max {s['steps']['max']}, histogram {s['steps']['histogram']}")
    print("sequences per class:")
    for c, n in s["class_counts"].items():
        print(f"  {c:12s} {n:5d}")
    print("feature ranges:")
    for name, (lo, hi) in s["feature_ranges"].items():
        print(f"  {name:14s} [{lo:9.4f}, {hi:9.4f}]")
    out = {k: v for k, v in s.items() if k != "class_counts"}
    out["steps"] = {**s["steps"], "histogram": {str(k): v for k, v in s["steps"]["histogram"].items()}}
    root = resolve_root(args.data_root)  # the folder load_source read (argument or $SRNN_BRAIN4CARS_ROOT)
    if root is not None and (root / "rnn_splits").is_dir():
        try:
            rs = released_split(ds, root).summary()
            print(f"released split (rnn_splits/all/fold_1): {rs['train']} train, {rs['test']} test, {rs['unused']} unused sequences "
                  f"({rs['train_columns_matched']}/{rs['train_columns']} augmented training columns matched)")
            out["released_split"] = rs
        except ManeuverDataError as err:
            print(f"released split: {err}", file=sys.stderr)
            return 2
    out["class_counts"] = s["class_counts"]  # last key, as documented
    if args.json:
        print(json.dumps(out))
    return 0


def _add_cv_args(p: argparse.ArgumentParser, common: bool = True) -> None:
    p.add_argument("--split", choices=("stratified", "released"), default="stratified",
                   help="stratified k-fold split (seeded) or the authors' released split (one shared test set)")
    p.add_argument("--k", type=_number(int), default=5, help="number of stratified folds")
    p.add_argument("--fold-seed", type=int, default=0, help="seed of the stratified folds")
    add_training_arguments(p, "brain4cars", "paper", 600)
    p.add_argument("--augment", type=_number(float, zero_ok=True), default=maneuver.AUGMENT,
                   help=f"probability of replacing an S-RNN training sequence by an augmented sub-sequence (default {maneuver.AUGMENT}, "
                        "chosen on validation; 0.8: the authors' 4 extra samples per sequence; 0 disables)")
    p.add_argument("--threshold-on", choices=THRESHOLD_ON, default="val",
                   help="where each fold's threshold is chosen: val (the validation part of the training folds, the "
                        "default) or test (the test fold itself, as the authors did: printed as 'published protocol', "
                        "optimistic; use it with --split released to compare with the published rows)")
    p.add_argument("--threshold-rule", choices=THRESHOLD_RULES, default="balanced",
                   help="how the validation sweep picks the threshold: balanced (the best min(precision, recall), the "
                        "default) or f1 (the best F1)")
    p.add_argument("--select", choices=maneuver.SELECT_SCORES, default=maneuver.SRNN_RECIPE["select"],
                   help="S-RNN early stopping on the validation part: f1 (the best F1 of the threshold sweep, the "
                        "default) or nll (the last step's NLL)")
    p.add_argument("--class-weight", type=_number(float, zero_ok=True), default=maneuver.SRNN_RECIPE["class_weight"],
                   help="S-RNN loss weight of a class: (N / (C * n_c)) ** this (1: inverse frequency, the default; 0: "
                        "unweighted)")
    p.add_argument("--lr", type=_number(float), default=maneuver.SRNN_RECIPE["lr"],
                   help=f"S-RNN Adam step size (default {maneuver.SRNN_RECIPE['lr']})")
    p.add_argument("--weight-decay", type=_number(float, zero_ok=True), default=maneuver.SRNN_RECIPE["weight_decay"],
                   help=f"S-RNN Adam weight decay (default {maneuver.SRNN_RECIPE['weight_decay']})")
    p.add_argument("--dropout", type=_rate, default=maneuver.SRNN_RECIPE["dropout"],
                   help=f"S-RNN dropout before the softmax, training only (default {maneuver.SRNN_RECIPE['dropout']})")
    p.add_argument("--edge-dropout", type=_rate, default=maneuver.SRNN_RECIPE["edge_dropout"],
                   help=f"S-RNN dropout on the edgeRNN outputs, training only (default {maneuver.SRNN_RECIPE['edge_dropout']})")
    p.add_argument("--edge-skip", action=argparse.BooleanOptionalAction, default=maneuver.SRNN_RECIPE["edge_skip"],
                   help="the S-RNN's driver nodeRNN also reads each edge's features beside its edgeRNN's output "
                        f"(default {'on' if maneuver.SRNN_RECIPE['edge_skip'] else 'off'})")
    if common:
        p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")


def _recipe(args: argparse.Namespace) -> dict[str, Any]:
    """The :data:`maneuver.SRNN_RECIPE` keys of the command line."""
    return {"select": args.select, "class_weight": args.class_weight, "lr": args.lr, "weight_decay": args.weight_decay,
            "dropout": args.dropout, "edge_dropout": args.edge_dropout, "edge_skip": args.edge_skip}


def _add_train(p: argparse.ArgumentParser) -> None:
    _add_common(p)
    _add_cv_args(p)
    p.add_argument("--model", default="srnn", help="a trainable predictor of the registry (srnn evaluate --task brain4cars --list-predictors)")
    p.add_argument("--fold", type=int, default=0, help="0-based fold")
    p.add_argument("--setting", choices=maneuver.SETTING_ORDER, default="all")
    p.add_argument("--out", default=None, help="folder for checkpoint.pt, metrics.jsonl, results.json")
    add_device_arguments(p)


def _run_train(args: argparse.Namespace) -> int:
    from srnn_envs.driving.data import ManeuverDataError
    from srnn_envs.driving.env import load_source
    from srnn_envs.driving.env import make_env

    from ..outputs import atomic_write
    from ..registry import RegistryError, get
    from ..train import atomic_save

    set_threads()
    try:
        entry = get("brain4cars", args.model)
        if not entry.trainable:
            raise RegistryError(f"predictor {args.model!r} is training-free; nothing to train")
        dataset = load_source(args.data_root, {"sequences": args.synthetic_sequences})
        env_kw = dict(dataset=dataset, data_root=args.data_root, fold=args.fold, folds=args.split, k=args.k, seed=args.fold_seed, setting=args.setting)
        test_env = make_env(split="test", **env_kw)
        log = stderr_log(args)
        ctx = FitContext(task="brain4cars", make_env=lambda split, **kw: make_env(split=split, **{**env_kw, **kw}),
                         size=args.size, iterations=args.iterations, seed=args.seed, fold=args.fold,
                         progress=not args.no_progress, log=log, device=args.device,
                         options={"setting": args.setting, "augment": args.augment, **_recipe(args)})
        pred = entry.builder()(ctx)
    except (ManeuverDataError, ValueError) as err:
        print(f"srnn train: {err}", file=sys.stderr)
        return 2
    maneuvers = setting_maneuvers(dataset, args.setting)
    if not maneuvers:
        print(f"srnn train: the data set holds no maneuver of setting {args.setting!r}", file=sys.stderr)
        return 2
    vp, vy = maneuver.collect_probabilities(ctx.make_env("val"), pred)
    tp, ty = maneuver.collect_probabilities(test_env, pred)
    sc, _ = score_fold(vp, vy, tp, ty, maneuvers, dataset.step_seconds, args.threshold_on, args.threshold_rule)
    th = sc.threshold
    where = "validation part of the training folds" if args.threshold_on == "val" else PUBLISHED_PROTOCOL.replace("folds", "fold")
    print(f"{args.model} fold {args.fold} ({args.split}, {args.setting}): threshold {th:.2f} ({where})")
    print(f"test: precision {100 * sc.precision:.1f}%  recall {100 * sc.recall:.1f}%  time-to-maneuver {sc.time_to_maneuver:.2f} s  "
          f"FPR {100 * sc.false_positive_rate:.1f}%  ({sc.sequences} sequences)")
    row = {"task": "brain4cars", "model": args.model, "fold": args.fold, "split": args.split, "setting": args.setting,
           "source": dataset.source, "threshold_on": args.threshold_on, **sc.to_dict()}
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        model = getattr(pred, "model", None)
        if model is not None:
            cfg = getattr(pred, "model_config", None)
            atomic_save({"model": model.state_dict(), "predictor": args.model, "threshold": th,
                         "model_config": cfg.to_dict() if cfg is not None else None,
                         "graph": test_env.unwrapped.stgraph.to_dict(), "stats": [s.tolist() for s in test_env.unwrapped.task.stats or ()]},
                        out / "checkpoint.pt")
        atomic_write(out / "metrics.jsonl", lambda tmp: tmp.write_text("".join(json.dumps(r) + "\n" for r in ctx.train_log)),
                     "the metrics log")
        atomic_write(out / "results.json", lambda tmp: tmp.write_text(json.dumps(row, indent=1)), "the results file")
        row["out"] = str(out)
    if args.json:
        print(json.dumps(row))
    return 0


def _settings(text: str) -> list[str]:
    settings = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in settings if s not in maneuver.SETTING_ORDER]
    if bad or not settings:
        raise argparse.ArgumentTypeError(f"unknown setting(s) {bad or text!r}; choose from {list(maneuver.SETTING_ORDER)}")
    return settings


def _fold_indices(args: argparse.Namespace) -> list[int] | None:
    folds = folds_of(args)
    if folds is None:
        return None
    try:
        return [int(f) for f in folds]
    except ValueError:
        raise ValueError(f"--folds: expected 0-based fold indices, got {folds}") from None


def _add_evaluate(p: argparse.ArgumentParser) -> None:
    _add_common(p, common=False)
    _add_cv_args(p, common=False)
    add_folds_argument(p, "0-based fold indices of --split")
    p.add_argument("--settings", type=_settings, default=list(maneuver.SETTING_ORDER), help="comma-separated from lane, turns, all")
    p.add_argument("--out", default=None, help="folder for threshold_sweep.png and results.json")


def _run_evaluate(args: argparse.Namespace, resolved: Resolved) -> Evaluation:
    set_threads()
    requests = [r for r, _ in resolved]
    labels = [r.label for r in requests]
    res = maneuver.run_cross_validation(
        args.data_root, args.split, args.k, args.fold_seed, requests, args.settings, args.iterations, args.size,
        args.seed, _fold_indices(args), {"sequences": args.synthetic_sequences}, progress=False,
        log=stderr_log(args), augment=args.augment, device=args.device, threshold_on=args.threshold_on,
        threshold_rule=args.threshold_rule, recipe=_recipe(args),
    )
    from ..outputs import atomic_write

    where = "thresholds chosen on the training folds" if args.threshold_on == "val" else PUBLISHED_PROTOCOL
    lines = [f"Maneuver anticipation on {res['source']} ({res['folds']} folds: {res['k']}; {where})",
             maneuver.format_table(res, labels, args.settings)]
    extra: dict[str, Any] = {"iterations": args.iterations, "size": args.size, "augment": args.augment,
                             "threshold_on": args.threshold_on, "threshold_rule": args.threshold_rule, **_recipe(args),
                             "protocol": "ours" if args.threshold_on == "val" else "published"}
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        extra["plot"] = maneuver.plot_sweeps(res, out / "threshold_sweep.png")
        full = maneuver.json_summary(res, labels, args.settings, extra)
        full["per_fold"] = {k: [s.to_dict() for s in v] for k, v in res["scores"].items()}
        atomic_write(out / "results.json", lambda tmp: tmp.write_text(json.dumps(full, indent=1)), "the results file")
        lines.append(f"wrote {out / 'results.json'} and {extra['plot']}")
    summary = maneuver.json_summary(res, labels, args.settings, extra)
    return Evaluation("brain4cars", summary.pop("results"), "\n".join(lines), {k: v for k, v in summary.items() if k != "task"})


EVALUATE = EvaluateCommand(
    _add_evaluate, _run_evaluate, default_predictors=("srnn", "srnn-noedge", "linear"),
    data_root_help="Brain4Cars folder (features/*.mat); default $SRNN_BRAIN4CARS_ROOT, else synthetic",
)


def register(registry: dict[str, dict[str, Any]]) -> None:
    registry["data check"]["brain4cars"] = (_add_data_check, _run_data_check)
    registry["train"]["brain4cars"] = (_add_train, _run_train)
    registry["evaluate"]["brain4cars"] = EVALUATE
