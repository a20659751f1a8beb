"""`srnn data check|train|evaluate --task cad120`: CAD-120 activity detection and anticipation (the paper's Table 2).

Variants (all on the human-object st-graph of :func:`srnn_envs.activity.graph.activity_graph`):

- ``srnn``: S-RNN, one model per task (detection; anticipation), edgeRNNs LSTM(128), nodeRNNs LSTM(256) and a
  softmax per nodeRNN (``--size paper``; ``SRNNConfig.paper_activity``);
- ``multitask``: one S-RNN for both tasks: each nodeRNN gets a second softmax. Built here, in the task glue, by
  giving every nodeRNN's output layer 2C outputs instead of C: the first C logits are the detection softmax, the
  last C the anticipation softmax (two independent linear maps of the same hidden state, i.e. two heads); the
  loss is the sum of the two masked cross-entropies;
- ``no-edge``: S-RNN without edgeRNNs (``use_edge_rnns=False``), one model per task.

Protocol: leave-one-subject-out over the subjects of the source (``subjects.tsv`` for the real data): train on
the other subjects' videos, test on the held-out subject's; macro F1 over classes both ways
(:mod:`srnn_envs.activity.metrics`), per fold and averaged over folds. Training: the house
:class:`~srnn_models.train.Trainer` with :func:`~srnn_models.train.masked_loss` (targets < 0 ignored), Adam,
mini-batches of whole videos padded to the longest (``time_mask``), no truncation of BPTT.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch
from torch import nn

from srnn_envs.activity.env import load_videos, select_fold
from srnn_envs.activity.graph import NEXT_SUFFIX, activity_graph, pad_batch, video_to_sequence
from srnn_envs.activity.data import AFFORDANCES, SUB_ACTIVITIES, CAD120Data, CAD120FormatError, load_cad120, resolve_root
from srnn_envs.activity.metrics import (
    ANTICIPATION_LAST_SEGMENT,
    average_folds,
    confusion_matrix,
    macro_scores,
    plot_confusion,
)
from srnn_envs.activity.synthetic import generate_videos
from srnn_envs.stgraph import STGraph, STSequence
from srnn_models.srnn import SRNNConfig, StructuralRNN, to_batch
from srnn_models.train import TrainConfig, Trainer, masked_loss

__all__ = [
    "VARIANTS",
    "SIZES",
    "PUBLISHED",
    "build_model",
    "train_model",
    "predict",
    "evaluate_folds",
    "register",
]

VARIANTS = ("srnn", "multitask", "no-edge")
TASKS = ("detection", "anticipation")
LABELS = (("sub_activity", "human", SUB_ACTIVITIES), ("affordance", "object", AFFORDANCES))
#: the result keys "<task>/<label>", in the column order of the paper's Table 2
_COLUMNS = tuple(f"{t}/{lab}" for t in TASKS for lab, _, _ in LABELS)
SIZES = ("paper", "small", "tiny")

#: the paper's Table 2 (Jain et al. CVPR 2016): F1 (%) detection sub-activity, detection affordance,
#: anticipation sub-activity, anticipation affordance
PUBLISHED: dict[str, tuple[float, float, float, float]] = {
    "Koppula et al.": (80.4, 81.5, 37.9, 36.7),
    "S-RNN": (83.2, 88.7, 62.3, 80.7),
    "S-RNN multi-task": (82.4, 91.1, 65.6, 80.9),
}
_OURS_NAME = {"no-edge": "S-RNN w/o edgeRNNs", "srnn": "S-RNN", "multitask": "S-RNN multi-task"}
_PUBLISHED_OF = {"srnn": "S-RNN", "multitask": "S-RNN multi-task"}


# ---------------------------------------------------------------------------------------------------- models
def size_config(size: str, use_edge_rnns: bool = True) -> SRNNConfig:
    """``paper``: LSTM(128) edgeRNNs, LSTM(256) nodeRNNs; ``small``: 64 / 128; ``tiny``: 16 / 32."""
    if size == "paper":
        return SRNNConfig.paper_activity(use_edge_rnns=use_edge_rnns)
    if size == "small":
        return SRNNConfig(edge_layers=("lstm:64",), node_layers=("lstm:128",), use_edge_rnns=use_edge_rnns)
    if size == "tiny":
        return SRNNConfig.tiny(use_edge_rnns=use_edge_rnns)
    raise ValueError(f"size must be one of {SIZES}, got {size!r}")


def build_model(variant: str, graph: STGraph, size: str = "paper") -> StructuralRNN:
    """The S-RNN of a variant (module docstring). The multi-task model's heads give 2C logits per node."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    model = StructuralRNN.from_stgraph(graph, size_config(size, use_edge_rnns=variant != "no-edge"))
    if variant == "multitask":
        for key, head in list(model.heads.items()):
            model.heads[key] = nn.Linear(head.in_features, 2 * head.out_features)
    return model


def _split_outputs(graph: STGraph, outputs: Mapping[str, torch.Tensor]) -> tuple[dict, dict]:
    """Multi-task outputs {type: (T, B, N, 2C)} -> (detection {type: (..., C)}, anticipation {type: (..., C)})."""
    det, ant = {}, {}
    for t in graph.node_types:
        if t.name in outputs:
            c = t.classes
            det[t.name], ant[t.name] = outputs[t.name][..., :c], outputs[t.name][..., c:]
    return det, ant


def multitask_loss(graph: STGraph):
    """Sum of :func:`masked_loss` on the detection heads (targets ``type``) and on the anticipation heads
    (targets ``type:next``)."""
    base = masked_loss(graph)

    def loss_fn(model: nn.Module, batch: Mapping[str, Any], state: Any):
        outputs, state = model(batch, state)
        det, ant = _split_outputs(graph, outputs)
        l_det, m_det, _ = base(lambda b, s: (det, state), batch, state)
        nxt = {**batch, "targets": {t.name: batch["targets"][t.name + NEXT_SUFFIX] for t in graph.node_types}}
        l_ant, m_ant, _ = base(lambda b, s: (ant, state), nxt, state)
        metrics = {f"det:{k}": v for k, v in m_det.items()} | {f"ant:{k}": v for k, v in m_ant.items()}
        return l_det + l_ant, metrics, state

    return loss_fn


def train_model(
    variant: str,
    mode: str,
    train_seqs: Sequence[STSequence],
    graph: STGraph,
    config: TrainConfig,
    size: str = "paper",
) -> tuple[StructuralRNN, list[dict[str, Any]]]:
    """Train one model on ``train_seqs`` (targets of ``mode``; ``multitask`` for the multi-task variant)."""
    torch.manual_seed(config.seed)
    model = build_model(variant, graph, size)
    bs = min(config.batch_size, len(train_seqs))

    def sample(rng: np.random.Generator, noise: float):
        idx = rng.choice(len(train_seqs), size=bs, replace=False)
        return pad_batch([train_seqs[i] for i in idx])

    loss = multitask_loss(graph) if variant == "multitask" else masked_loss(graph)
    history = Trainer(model, config, sample, loss_fn=loss, extra={"variant": variant, "mode": mode, "size": size}).fit()
    return model, history


@torch.no_grad()
def predict(model: StructuralRNN, mode: str, seqs: Sequence[STSequence], graph: STGraph, batch_size: int = 32
            ) -> dict[str, dict[str, dict[str, np.ndarray]]]:
    """Labels of a model trained for ``mode`` on ``seqs`` (which carry the multitask targets).

    Returns ``{"pred": {task: {type: (S, N)}}, "true": {...}}`` over the S valid segments of ``seqs``, for
    task = ``mode`` (detection or anticipation) or both tasks for a multi-task model. Entries with true label -1
    (padding, the last segment in anticipation) are kept and ignored by the metrics.
    """
    model.eval()
    preds: dict[str, dict[str, list]] = {}
    trues: dict[str, dict[str, list]] = {}
    for a in range(0, len(seqs), batch_size):
        chunk = list(seqs[a : a + batch_size])
        b = pad_batch(chunk)
        tm = np.asarray(b["time_mask"])
        outputs, _ = model(to_batch({k: v for k, v in b.items() if k != "time_mask" and k != "targets"}))
        if mode == "multitask":
            det, ant = _split_outputs(graph, outputs)
            by_task = {"detection": det, "anticipation": ant}
        else:
            by_task = {mode: outputs}
        for task, outs in by_task.items():
            for t in ("human", "object"):
                key = t if task == "detection" else t + NEXT_SUFFIX
                p = outs[t].argmax(-1).numpy()  # [T, B, N]
                y = np.asarray(b["targets"][key])
                preds.setdefault(task, {}).setdefault(t, []).append(p[tm])
                trues.setdefault(task, {}).setdefault(t, []).append(y[tm])
    return {
        "pred": {k: {t: np.concatenate(v) for t, v in d.items()} for k, d in preds.items()},
        "true": {k: {t: np.concatenate(v) for t, v in d.items()} for k, d in trues.items()},
    }


def _confusions(out: Mapping[str, Mapping[str, Mapping[str, np.ndarray]]]) -> dict[str, np.ndarray]:
    """:func:`predict`'s output -> ``{"<task>/<label>": confusion matrix}`` for every task it holds."""
    return {
        f"{task}/{label}": confusion_matrix(out["true"][task][t], out["pred"][task][t], len(names))
        for task in out["pred"]
        for label, t, names in LABELS
    }


# ---------------------------------------------------------------------------------------------------- evaluate
def evaluate_folds(
    videos: Sequence,
    folds: Sequence[str],
    variants: Sequence[str],
    config: TrainConfig,
    size: str,
    max_objects: int = 5,
    log=print,
) -> dict[str, Any]:
    """Train and test every variant on every fold; confusion matrices pooled over folds and per-fold scores."""
    graph = activity_graph(max_objects)
    result: dict[str, Any] = {v: {"folds": [], "confusion": {}} for v in variants}
    train_seconds = train_cpu = 0.0
    for fold in folds:
        train_v = select_fold(videos, fold, "train")
        test_v = select_fold(videos, fold, "test")
        test_seqs = [video_to_sequence(v, graph, "multitask") for v in test_v]
        train_seqs: dict[str, list[STSequence]] = {}  # by mode, shared by the variants of the fold
        for variant in variants:
            modes = ["multitask"] if variant == "multitask" else list(TASKS)
            fold_row: dict[str, Any] = {"subject": fold, "train_videos": len(train_v), "test_videos": len(test_v)}
            seconds = cpu = 0.0
            for mode in modes:
                if mode not in train_seqs:
                    train_seqs[mode] = [video_to_sequence(v, graph, mode) for v in train_v]
                tr = train_seqs[mode]
                log(f"fold {fold}: training {variant} ({mode}) on {len(train_v)} videos, {config.iterations} iterations")
                t0, c0 = time.perf_counter(), time.process_time()
                model, hist = train_model(variant, mode, tr, graph, config, size)
                seconds += time.perf_counter() - t0
                cpu += time.process_time() - c0
                for key, cm in _confusions(predict(model, mode, test_seqs, graph)).items():
                    fold_row[key] = macro_scores(cm)
                    pooled = result[variant]["confusion"].setdefault(key, np.zeros_like(cm))
                    pooled += cm
                fold_row[f"final_train_loss/{mode}"] = float(np.mean([r["train_loss"] for r in hist[-10:]]))
            fold_row["train_seconds"] = round(seconds, 2)
            fold_row["train_cpu_seconds"] = round(cpu, 2)
            train_seconds += seconds
            train_cpu += cpu
            log(f"fold {fold}: {variant} F1 (mean of per-class, %): " + ", ".join(
                f"{k} {100 * fold_row[k]['f1_mean']:.1f}" for k in fold_row if "/" in k and isinstance(fold_row[k], dict)
            ) + f"; trained in {seconds:.1f} s")
            result[variant]["folds"].append(fold_row)
    for variant in variants:
        result[variant]["mean"] = {key: average_folds([f[key] for f in result[variant]["folds"]]) for key in _COLUMNS}
        result[variant]["train_seconds"] = round(sum(f["train_seconds"] for f in result[variant]["folds"]), 2)
        result[variant]["train_cpu_seconds"] = round(sum(f["train_cpu_seconds"] for f in result[variant]["folds"]), 2)
    result["train_seconds"] = round(train_seconds, 2)
    result["train_cpu_seconds"] = round(train_cpu, 2)
    return result


def _cell(score: Mapping[str, float]) -> str:
    """An :func:`average_folds` entry ``{"mean", "std"}`` as 'mean±std' in %."""
    return f"{100 * score['mean']:5.1f}±{100 * score['std']:4.1f}"


def format_table(result: Mapping[str, Any], variants: Sequence[str], way: str) -> str:
    head = f"{'method':<34} {'det. sub-act':>12} {'det. afford':>12} {'ant. sub-act':>12} {'ant. afford':>12}"
    lines = [head, "-" * len(head)]
    lines.append(f"{'Koppula et al. (published)':<34} " + " ".join(f"{x:>12.1f}" for x in PUBLISHED["Koppula et al."]))
    for v in ("no-edge", "srnn", "multitask"):
        if v in _PUBLISHED_OF:
            lines.append(f"{_OURS_NAME[v] + ' (published)':<34} " + " ".join(f"{x:>12.1f}" for x in PUBLISHED[_PUBLISHED_OF[v]]))
        if v in variants:
            mean = result[v]["mean"]
            lines.append(f"{_OURS_NAME[v] + ' (ours)':<34} " + " ".join(f"{_cell(mean[c][way]):>12}" for c in _COLUMNS))
    return "\n".join(lines)


def format_folds(result: Mapping[str, Any], variants: Sequence[str], way: str) -> str:
    lines = [f"{'method':<22} {'fold':<8} {'det. sub-act':>12} {'det. afford':>12} {'ant. sub-act':>12} {'ant. afford':>12}"]
    for v in variants:
        for f in result[v]["folds"]:
            lines.append(f"{_OURS_NAME[v]:<22} {f['subject']:<8} " + " ".join(f"{100 * f[c][way]:>12.1f}" for c in _COLUMNS))
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------- CLI
def _source(args: argparse.Namespace) -> tuple[str, list]:
    root = resolve_root(args.data_root)
    if root is None:
        return "synthetic", generate_videos(seed=args.synthetic_seed)
    return root, load_cad120(root, include_unlisted=args.include_unlisted, progress=not args.no_progress).videos


def _add_source(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data-root", default=None,
                   help="CAD-120 folder (segments_svm_format/, features_binary_svm_format/, subjects.tsv); "
                        "default: $SRNN_CAD120_ROOT, else the synthetic source")
    p.add_argument("--include-unlisted", action="store_true",
                   help="also use the release's segment files beyond each list's end (quirk unlisted_segments)")
    p.add_argument("--synthetic-seed", type=int, default=0, help="seed of the synthetic source")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def _add_training(p: argparse.ArgumentParser, iterations: int) -> None:
    p.add_argument("--size", choices=SIZES, default="paper",
                   help="paper: edgeRNNs LSTM(128), nodeRNNs LSTM(256); small: 64/128; tiny: 16/32")
    p.add_argument("--iterations", type=int, default=iterations, help="optimiser steps per model")
    p.add_argument("--batch-size", type=int, default=16, help="videos per mini-batch")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam step size")
    p.add_argument("--seed", type=int, default=0, help="seed of initialisation and batch order")
    p.add_argument("--max-objects", type=int, default=5, help="object slots of the st-graph")
    p.add_argument("--out", default=None, help="output folder (confusion plots, results.json, checkpoints)")


def _train_config(args: argparse.Namespace, out_dir: str | None = None) -> TrainConfig:
    return TrainConfig(
        iterations=args.iterations, batch_size=args.batch_size, optimizer="adam", lr=args.lr, bptt=0,
        seed=args.seed, progress=not args.no_progress, out_dir=out_dir,
    )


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


def _run_data_check(args: argparse.Namespace) -> int:
    root = resolve_root(args.data_root)
    try:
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
        print("quirks of the release met (handled, see srnn_envs.activity.loader):")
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
        name, videos = _source(args)
        graph = activity_graph(args.max_objects)
        if args.fold is not None:
            fold = _fold_list(videos, [args.fold])[0]
            train_v, test_v = select_fold(videos, fold, "train"), select_fold(videos, fold, "test")
        else:
            fold, train_v, test_v = None, list(videos), []
        mode = "multitask" if args.variant == "multitask" else args.mode
        seqs = [video_to_sequence(v, graph, mode) for v in train_v]
    except (CAD120FormatError, ValueError) as err:
        print(f"srnn train: {err}", file=sys.stderr)
        return 2
    out = args.out or os.path.join("runs", f"cad120-{args.variant}-{mode}")
    cfg = _train_config(args, out)
    t0 = time.perf_counter()
    model, hist = train_model(args.variant, mode, seqs, graph, cfg, args.size)
    seconds = time.perf_counter() - t0
    row: dict[str, Any] = {
        "task": "cad120", "source": name, "variant": args.variant, "mode": mode, "fold": fold, "size": args.size,
        "iterations": args.iterations, "train_videos": len(train_v), "train_seconds": round(seconds, 2),
        "final_train_loss": float(np.mean([r["train_loss"] for r in hist[-10:]])),
        "checkpoint": os.path.join(out, "checkpoint.pt"), "parameters": model.num_parameters(),
    }
    print(f"trained {args.variant} ({mode}) on {len(train_v)} videos in {seconds:.1f} s; checkpoint {row['checkpoint']}")
    if test_v:
        pred = predict(model, mode, [video_to_sequence(v, graph, "multitask") for v in test_v], graph)
        for key, cm in _confusions(pred).items():
            sc = row[key] = macro_scores(cm)
            task, label = key.split("/")
            print(f"held-out {fold} {task} {label}: F1 (mean of per-class) {100 * sc['f1_mean']:.1f}, "
                  f"F1 (of macro P, R) {100 * sc['f1_of_means']:.1f}, accuracy {100 * sc['accuracy']:.1f}")
    if args.json:
        print(json.dumps(row))
    return 0


def _run_evaluate(args: argparse.Namespace) -> int:
    torch.set_num_threads(args.threads)
    try:
        name, videos = _source(args)
        folds = _fold_list(videos, args.folds)
    except (CAD120FormatError, ValueError) as err:
        print(f"srnn evaluate: {err}", file=sys.stderr)
        return 2
    variants = list(dict.fromkeys(args.variants))
    out = Path(args.out or os.path.join("runs", "cad120-evaluate"))
    out.mkdir(parents=True, exist_ok=True)
    cfg = _train_config(args)
    def log(*a: Any) -> None:  # progress lines go to stderr, so that stdout ends with the JSON line
        print(*a, file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    result = evaluate_folds(videos, folds, variants, cfg, args.size, args.max_objects, log=log)
    wall = time.perf_counter() - t0
    plots = []
    for v in variants:
        for key, cm in result[v]["confusion"].items():
            task, label = key.split("/")
            names = SUB_ACTIVITIES if label == "sub_activity" else AFFORDANCES
            sc = macro_scores(cm)
            path = out / f"confusion_{v}_{task}_{label}.png"
            plot_confusion(cm, names, path, f"{_OURS_NAME[v]}: {task} {label.replace('_', '-')} (pooled over "
                                            f"{len(folds)} fold{'s' if len(folds) > 1 else ''}), F1 {100 * sc['f1_mean']:.1f}")
            plots.append(str(path))
    print(f"CAD-120 (source: {name}), leave-one-subject-out over {len(folds)} folds {folds}; "
          f"size {args.size}, {args.iterations} iterations of batch {args.batch_size} per model")
    print(ANTICIPATION_LAST_SEGMENT)
    for way, title in (("f1_mean", "mean of per-class F1"), ("f1_of_means", "F1 of macro precision and recall")):
        print(f"\nTable 2 layout: macro F1 (%) = {title}; ours: mean±std over folds")
        print(format_table(result, variants, way))
        print(f"\nper fold ({title}):")
        print(format_folds(result, variants, way))
    per = ", ".join(f"{_OURS_NAME[v]} {result[v]['train_seconds']:.1f} s" for v in variants)
    print(f"\ntraining time (wall clock): {result['train_seconds']:.1f} s in all ({per}); CPU time of training "
          f"{result['train_cpu_seconds']:.1f} s; whole command {wall:.1f} s wall, {args.threads} torch thread(s)")
    print("confusion plots: " + ", ".join(plots))
    summary = {
        "task": "cad120", "source": name, "folds": folds, "size": args.size, "iterations": args.iterations,
        "batch_size": args.batch_size, "train_seconds": result["train_seconds"],
        "train_cpu_seconds": result["train_cpu_seconds"], "wall_seconds": round(wall, 2),
        "anticipation_last_segment": ANTICIPATION_LAST_SEGMENT,
        "published": {k: dict(zip(_COLUMNS, v)) for k, v in PUBLISHED.items()},
        "results": {
            v: {
                "mean": result[v]["mean"],
                "train_seconds": result[v]["train_seconds"],
                "train_cpu_seconds": result[v]["train_cpu_seconds"],
                "folds": result[v]["folds"],
                "confusion": {k: cm.tolist() for k, cm in result[v]["confusion"].items()},
            }
            for v in variants
        },
        "plots": plots,
    }
    with open(out / "results.json", "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=1)
    if args.json:
        print(json.dumps(summary))
    return 0


def _add_data_check(p: argparse.ArgumentParser) -> None:
    _add_source(p)


def _add_train(p: argparse.ArgumentParser) -> None:
    _add_source(p)
    _add_training(p, iterations=300)
    p.add_argument("--variant", choices=VARIANTS, default="srnn")
    p.add_argument("--mode", choices=TASKS, default="detection", help="the task (ignored by --variant multitask)")
    p.add_argument("--fold", default=None, help="held-out subject (name or index); default: train on every video")


def _add_evaluate(p: argparse.ArgumentParser) -> None:
    _add_source(p)
    _add_training(p, iterations=300)
    p.add_argument("--folds", nargs="+", default=None, help="held-out subjects (names or indices); default: all")
    p.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads")


def register(registry: dict[str, dict[str, Any]]) -> None:
    registry["data check"]["cad120"] = (_add_data_check, _run_data_check)
    registry["train"]["cad120"] = (_add_train, _run_train)
    registry["evaluate"]["cad120"] = (_add_evaluate, _run_evaluate)
