"""`srnn data check|train|evaluate --task cad120`: the command line of CAD-120 activity detection and anticipation.

The predictors, their training and scoring are in :mod:`srnn_models.activity`; the env, data, folds and metrics in
:mod:`srnn_envs.activity`. ``srnn evaluate --task cad120 --predictor srnn=CHECKPOINT`` tests a model of ``srnn train
--task cad120`` on every ``--folds`` subject's videos (its own task only).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from srnn_envs.activity.data import CAD120Data, CAD120FormatError, load_cad120, resolve_root
from srnn_envs.activity.env import make_env
from srnn_envs.activity.graph import activity_graph
from srnn_envs.activity.data import AFFORDANCES, SUB_ACTIVITIES
from srnn_envs.activity.metrics import ANTICIPATION_LAST_SEGMENT, average_folds, macro_scores, plot_confusion
from srnn_envs.activity.protocol import VALIDATION, select_fold
from srnn_envs.activity.synthetic import generate_videos

from ..activity import (
    COLUMNS, ITERATIONS, MODELS, PUBLISHED, RECIPE, RECIPE_FIELDS, TASKS, TITLES, WEIGHT_DECAY, LabelPredictor, Recipe, fit_predictor, format_folds, format_table, load_predictor, play_confusions, recipe_of, train_config, train_model,
)
from ..commands import add_synthetic_argument, add_recipe_arguments, set_threads
from ..evaluation import EvaluateCommand, Evaluation, Resolved, add_device_arguments, add_folds_argument
from ..evaluation import add_training_arguments, folds_of, number, run_protocol, stderr_log
from ..outputs import atomic_write
from ..predictor import Predictor
from ..registry import FitContext, PredictorEntry
from ..registry import register as register_predictor
from ..train import resolve_device

__all__ = ["register"]


def _entry(name: str, description: str) -> PredictorEntry:
    return PredictorEntry(
        name, TITLES[name], trainable=True, tasks=("cad120",), description=description,
        build=lambda ctx: fit_predictor(name, ctx), load=lambda ctx, ck: load_predictor(name, ctx, ck),
    )


# ---------------------------------------------------------------------------------------------------- CLI
def _source(args: argparse.Namespace) -> tuple[str, list]:
    root = resolve_root(args.data_root)
    if root is None:
        return "synthetic", generate_videos(seed=args.synthetic_seed)
    return root, load_cad120(root, include_unlisted=args.include_unlisted, progress=not args.no_progress).videos


def _add_source(p: argparse.ArgumentParser, common: bool = True) -> None:
    """The source options; ``common``: also --data-root, --json and --no-progress (the evaluate front end adds
    those itself)."""
    if common:
        p.add_argument("--data-root", default=None,
                       help="CAD-120 folder (segments_svm_format/, features_binary_svm_format/, subjects.tsv); "
                            "default: $SRNN_CAD120_ROOT, else the synthetic source")
        add_synthetic_argument(p)
        p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
        p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--include-unlisted", action="store_true",
                   help="also use the release's segment files beyond each list's end (quirk unlisted_segments)")
    p.add_argument("--synthetic-seed", type=int, default=0, help="seed of the synthetic source")


def _add_training(p: argparse.ArgumentParser, iterations: int) -> None:
    add_training_arguments(p, "cad120", "paper", iterations)
    p.add_argument("--batch-size", type=number(int), default=16, help="videos per mini-batch")
    p.add_argument("--lr", type=number(float), default=1e-3, help="Adam step size")
    p.add_argument("--weight-decay", type=number(float, zero_ok=True), default=WEIGHT_DECAY, help=f"Adam weight decay (default {WEIGHT_DECAY})")
    add_recipe_arguments(p, RECIPE)  # one flag per Recipe field (srnn_models.activity.Recipe)
    p.add_argument("--validation", choices=VALIDATION, default="videos",
                   help="the videos that select the kept weights: a seeded 15%% of the training videos (videos, the "
                        "default) or every video of the first training subject, the others train (subject)")
    p.add_argument("--max-objects", type=number(int), default=5, help="object slots of the st-graph")
    p.add_argument("--out", default=None, help="output folder (confusion plots, results.json, checkpoints)")


def _fold_list(videos: Sequence, wanted: Sequence[str] | None) -> list[str]:
    subjects = sorted({v.subject for v in videos if v.subject is not None})
    if not subjects:
        raise ValueError("no subject ids in the source: leave-one-subject-out needs subjects.tsv")
    if not wanted:
        return subjects
    out = []
    for f in wanted:
        if f in subjects:
            out.append(f)
        elif f.isdigit() and int(f) < len(subjects):
            out.append(subjects[int(f)])
        else:
            raise ValueError(f"--folds: {f!r} is not a subject (or index) of the source; subjects: {subjects}")
    return out


def _context(args: argparse.Namespace, videos: Sequence, fold: str | None, log: Any = lambda s: None,
             out_dir: str | None = None) -> FitContext:
    """The :class:`FitContext` of one fold (``fold`` None: every video is training data)."""
    kw: dict[str, Any] = dict(videos=videos, fold=fold, max_objects=args.max_objects)

    def env(split: str, mode: str = "multitask", **extra: Any):
        return make_env(split="all" if fold is None else split, mode=mode, **kw, **extra)

    return FitContext(
        task="cad120", make_env=env, graph=activity_graph(args.max_objects), size=args.size,
        iterations=args.iterations, seed=args.seed, fold=fold, progress=not args.no_progress, out_dir=out_dir,
        options={"batch_size": args.batch_size, "lr": args.lr, "weight_decay": args.weight_decay,
                 **asdict(_args_recipe(args)), "validation": args.validation},
        log=log, device=args.device,
    )


def _score(fold: str, ctx: FitContext, predictor: Predictor) -> dict[str, Any]:
    """Play the fold's test videos (the env mode the predictor answers) and score them."""
    env = ctx.make_env("test", mode=getattr(predictor, "env_mode", "multitask"))
    confusion = play_confusions(env, predictor)
    return {"subject": fold, "test_videos": len(env.unwrapped.task.sequences),
            **{k: macro_scores(cm) for k, cm in confusion.items()}, "confusion": confusion}


def _run_data_check(args: argparse.Namespace) -> int:
    try:
        root = resolve_root(args.data_root)  # a named folder that is missing is a CAD120FormatError too
        if root is None:
            videos = generate_videos(seed=args.synthetic_seed)
            data = CAD120Data("synthetic", videos, {}, tuple(sorted({v.subject for v in videos})))
        else:
            data = load_cad120(root, include_unlisted=args.include_unlisted, progress=not args.no_progress)
    except CAD120FormatError as err:
        print(f"srnn data check: {err}", file=sys.stderr)
        return 2
    s = data.summary()
    print(f"CAD-120 source: {s['root']}")
    print(f"videos: {s['videos']}   segments: {s['segments']}   segments per video: "
          f"{s['segments_per_video']['min']}..{s['segments_per_video']['max']} (mean {s['segments_per_video']['mean']:.2f})")
    print("objects per video: " + ", ".join(f"{k}: {v}" for k, v in s["objects_histogram"].items()))
    print("videos per subject: " + ", ".join(f"{k}: {v}" for k, v in s["videos_per_subject"].items()))
    print("sub-activity segments: " + ", ".join(f"{k} {v}" for k, v in s["sub_activity_counts"].items()))
    print("affordance labels (object x segment): " + ", ".join(f"{k} {v}" for k, v in s["affordance_counts"].items()))
    if data.quirks:
        print("quirks of the release met (handled, see srnn_envs.activity.data):")
        for k, items in data.quirks.items():
            shown = ", ".join(items[:6]) + (", ..." if len(items) > 6 else "")
            print(f"  {k}: {len(items)}" + (f"  ({shown})" if items else ""))
        if data.quirks.get("unlisted_segments") and not args.include_unlisted:
            print("  unlisted segments are not used (the list defines a video); --include-unlisted appends them")
    else:
        print("quirks: none (synthetic source)")
    if args.json:
        s["include_unlisted"] = bool(args.include_unlisted)
        print(json.dumps(s))
    return 0


def _run_train(args: argparse.Namespace) -> int:
    try:
        resolve_device(args.device)  # a --device the machine lacks is an error before any work
        name, videos = _source(args)
        fold = _fold_list(videos, [args.fold])[0] if args.fold is not None else None
    except (CAD120FormatError, ValueError) as err:
        print(f"srnn train: {err}", file=sys.stderr)
        return 2
    mode = "multitask" if args.model == "multitask" else args.mode
    out = args.out or os.path.join("runs", f"cad120-{args.model}-{mode}")
    ctx = _context(args, videos, fold, out_dir=out)
    train_v = ctx.make_env("train", mode=mode).unwrapped.task.sequences
    t0 = time.perf_counter()
    model, hist = train_model(args.model, mode, train_v, ctx.graph, train_config(ctx), args.size, args.max_objects,
                              recipe=recipe_of(ctx), validation=args.validation)
    seconds = time.perf_counter() - t0
    row: dict[str, Any] = {
        "task": "cad120", "source": name, "model": args.model, "mode": mode, "fold": fold, "size": args.size,
        "iterations": args.iterations, "train_videos": len(train_v), "train_seconds": round(seconds, 2),
        "final_train_loss": float(np.mean([r["train_loss"] for r in hist[-10:]])),
        "checkpoint": os.path.join(out, "checkpoint.pt"), "parameters": model.num_parameters(),
    }
    print(f"trained {args.model} ({mode}) on {len(train_v)} videos in {seconds:.1f} s; checkpoint {row['checkpoint']}")
    if fold is not None:
        predictor = LabelPredictor({mode: model.eval()}, ctx.graph, args.model)
        for key, cm in play_confusions(ctx.make_env("test", mode=mode), predictor).items():
            sc = row[key] = macro_scores(cm)
            task, label = key.split("/")
            print(f"held-out {fold} {task} {label}: F1 (mean of per-class) {100 * sc['f1_mean']:.1f}, "
                  f"F1 (of macro P, R) {100 * sc['f1_of_means']:.1f}, accuracy {100 * sc['accuracy']:.1f}")
    if args.json:
        print(json.dumps(row))
    return 0


def _summarise(request: Any, folds: Sequence[Any], videos: Sequence) -> dict[str, Any]:
    """One predictor's fold results -> its ``metrics``: mean±std over folds, per-fold rows, pooled confusions."""
    rows, pooled = [], {}
    for fr in folds:
        row = {"subject": fr.fold, "train_videos": len(select_fold(videos, fr.fold, "train")),
               "test_videos": fr.metrics["test_videos"]}
        row.update({k: v for k, v in fr.metrics.items() if k in COLUMNS})
        for mode in sorted({r["mode"] for r in fr.train_log}):
            losses = [r["train_loss"] for r in fr.train_log if r["mode"] == mode]
            row[f"final_train_loss/{mode}"] = float(np.mean(losses[-10:]))
            last = [r for r in fr.train_log if r["mode"] == mode][-1]
            if "best_val_f1" in last:  # the validation videos' scores of the kept weights (model selection)
                row[f"validation/{mode}"] = {k: last[k] for k in ("best_iteration", "best_val_f1", "best_val_loss")}
        row["train_seconds"], row["train_cpu_seconds"] = fr.seconds, fr.cpu_seconds
        rows.append(row)
        for key, cm in fr.metrics["confusion"].items():
            pooled[key] = pooled.get(key, 0) + cm
    keys = [c for c in COLUMNS if c in pooled]
    return {
        "mean": {key: average_folds([r[key] for r in rows]) for key in keys},
        "train_seconds": round(sum(r["train_seconds"] for r in rows), 2),
        "train_cpu_seconds": round(sum(r["train_cpu_seconds"] for r in rows), 2),
        "folds": rows,
        "confusion": {k: pooled[k] for k in keys},
    }


def _run_evaluate(args: argparse.Namespace, resolved: Resolved) -> Evaluation:
    set_threads(args.threads)
    name, videos = _source(args)
    folds = _fold_list(videos, folds_of(args))
    out = Path(args.out or os.path.join("runs", "cad120-evaluate"))
    out.mkdir(parents=True, exist_ok=True)
    log = stderr_log(args)
    t0 = time.perf_counter()
    per = run_protocol(resolved, folds, lambda fold: _context(args, videos, fold, log), _score, log=log)
    wall = time.perf_counter() - t0
    summaries = {r.label: _summarise(r, per[r.label], videos) for r, _ in resolved}
    for r, _ in resolved:
        s = summaries[r.label]
        for fr in s["folds"]:
            log(f"fold {fr['subject']}: {r.label} F1 (mean of per-class, %): " + ", ".join(
                f"{k} {100 * fr[k]['f1_mean']:.1f}" for k in COLUMNS if k in fr) + f"; trained in {fr['train_seconds']:.1f} s")
    plots = []
    for r, _ in resolved:
        for key, cm in summaries[r.label]["confusion"].items():
            task, label = key.split("/")
            names = SUB_ACTIVITIES if label == "sub_activity" else AFFORDANCES
            sc = macro_scores(cm)
            path = out / f"confusion_{r.label.replace('=', '_').replace('/', '_')}_{task}_{label}.png"
            plot_confusion(cm, names, path, f"{TITLES.get(r.name, r.name)}: {task} {label.replace('_', '-')} (pooled over "
                                            f"{len(folds)} fold{'s' if len(folds) > 1 else ''}), F1 {100 * sc['f1_mean']:.1f}")
            plots.append(str(path))
    train_seconds = round(sum(s["train_seconds"] for s in summaries.values()), 2)
    train_cpu = round(sum(s["train_cpu_seconds"] for s in summaries.values()), 2)
    lines = [f"CAD-120 (source: {name}), leave-one-subject-out over {len(folds)} folds {folds}; "
             f"size {args.size}, {args.iterations} iterations of batch {args.batch_size} per model; Adam step {args.lr}, "
             f"weight decay {args.weight_decay}, dropout {args.dropout}, input dropout {args.input_dropout}, "
             f"edge dropout {args.edge_dropout}, edge skip {'on' if args.edge_skip else 'off'}, "
             f"edge pool {args.edge_pool}, split edgeRNNs {'on' if args.split_edge_rnns else 'off'}, "
             f"weights of the best validation {args.select} (validation {args.validation})", ANTICIPATION_LAST_SEGMENT]
    for way, title in (("f1_mean", "mean of per-class F1"), ("f1_of_means", "F1 of macro precision and recall")):
        lines.append(f"\nTable 2 layout: macro F1 (%) = {title}; ours: mean±std over folds")
        lines.append(format_table([(r, summaries[r.label]["mean"]) for r, _ in resolved], way))
        lines.append(f"\nper fold ({title}):")
        lines.append(format_folds([(r, summaries[r.label]["folds"]) for r, _ in resolved], way))
    each = ", ".join(f"{r.label} {summaries[r.label]['train_seconds']:.1f} s" for r, _ in resolved)
    lines.append(f"\ntraining time (wall clock): {train_seconds:.1f} s in all ({each}); CPU time of training "
                 f"{train_cpu:.1f} s; whole command {wall:.1f} s wall, {args.threads} torch thread(s)")
    lines.append("confusion plots: " + ", ".join(plots))
    results = [{"predictor": r.label, "metrics": {**s, "confusion": {k: cm.tolist() for k, cm in s["confusion"].items()}}}
               for r, s in ((r, summaries[r.label]) for r, _ in resolved)]
    extra = {
        "source": name, "folds": folds, "size": args.size, "iterations": args.iterations,
        "batch_size": args.batch_size, "lr": args.lr, "weight_decay": args.weight_decay, "validation": args.validation,
        "recipe": asdict(_args_recipe(args)),
        "train_seconds": train_seconds, "train_cpu_seconds": train_cpu,
        "wall_seconds": round(wall, 2), "anticipation_last_segment": ANTICIPATION_LAST_SEGMENT,
        "published": {k: dict(zip(COLUMNS, v)) for k, v in PUBLISHED.items()}, "plots": plots,
    }
    evaluation = Evaluation("cad120", results, "\n".join(lines), extra)
    atomic_write(out / "results.json", lambda tmp: tmp.write_text(json.dumps(evaluation.to_json(), indent=1)),
                 "the results file")
    return evaluation


def _add_data_check(p: argparse.ArgumentParser) -> None:
    _add_source(p)


def _add_train(p: argparse.ArgumentParser) -> None:
    _add_source(p)
    _add_training(p, iterations=ITERATIONS)
    p.add_argument("--model", choices=MODELS, default="srnn", help="the predictor to train (default srnn)")
    p.add_argument("--mode", choices=TASKS, default="detection", help="the task (ignored by --model multitask)")
    p.add_argument("--fold", default=None, help="held-out subject (name or index); default: train on every video")
    add_device_arguments(p)


def _add_evaluate(p: argparse.ArgumentParser) -> None:
    _add_source(p, common=False)
    _add_training(p, iterations=ITERATIONS)
    add_folds_argument(p, "held-out subjects (names or indices)")
    p.add_argument("--threads", type=number(int), default=1, help="torch intra-op threads")


EVALUATE = EvaluateCommand(
    _add_evaluate, _run_evaluate, default_predictors=("srnn-noedge", "srnn", "multitask"),
    data_root_help="CAD-120 folder (segments_svm_format/, features_binary_svm_format/, subjects.tsv); "
                   "default: $SRNN_CAD120_ROOT, else the synthetic source",
)


def register(registry: dict[str, dict[str, Any]]) -> None:
    registry["data check"]["cad120"] = (_add_data_check, _run_data_check)
    registry["train"]["cad120"] = (_add_train, _run_train)
    registry["evaluate"]["cad120"] = EVALUATE


def _args_recipe(args: argparse.Namespace) -> Recipe:
    """The recipe of the command line (every :class:`Recipe` field is a flag of :func:`_add_training`)."""
    return replace(RECIPE, **{k: getattr(args, k) for k in RECIPE_FIELDS})


for _e in (
    _entry("srnn-noedge", "S-RNN without edgeRNNs, one model per task"),
    _entry("srnn", "one S-RNN per task (detection; anticipation)"),
    _entry("multitask", "one S-RNN, two softmax heads per nodeRNN"),
):
    register_predictor(_e)
