"""`srnn data check|train|evaluate --task graph`: a user's own st-graph and data (a graph-task folder,
:mod:`srnn_envs.graph.data`), with no library code.

``srnn data check --task graph --data DIR [--seed-frames S --horizon H] [--json]``
    Reads every file and reports the sequences, their lengths, the node and edge types, the splits and every problem
    (exit status 2 when there is one; a sequence shorter than S + H is a problem).

``srnn train --task graph --data DIR --out OUT [--model srnn|srnn-noedge|rgru] [--size paper|small|tiny]
[--iterations N] [--seed-frames S --horizon H]``
    Trains on the train split with the house :class:`~srnn_models.train.Trainer` (Adam, whole windows of S + H
    frames, no truncation of BPTT): every step predicts the next frame of the regression nodes (residual output)
    and the labels of the classification nodes (:func:`~srnn_models.train.masked_loss`), on features normalised
    with the train split's mean and std per node type and edge type. Validation plays the val split's windows
    closed loop through the env. ``OUT/checkpoint.pt`` (the mocap checkpoint format: weights, ``model_spec``, and
    the normalisation in ``extra``) and ``OUT/metrics.jsonl``.

``srnn evaluate --task graph --data DIR [--seed-frames S --horizon H] --predictor last-value
--predictor srnn=OUT/checkpoint.pt [--json]``
    Every predictor plays the test split's windows (:func:`srnn_envs.graph.protocol.play_windows`, the native vector
    env, closed loop after the seed) through the Predictor interface and is scored by
    :func:`srnn_envs.graph.metrics.score_rollout`: RMSE per forecast step 1..H in the data's units, accuracy and
    macro F1 per classification node type. A trainable predictor without a checkpoint is trained on the train split
    first (``--size``, ``--iterations``).

Predictors (registered in :mod:`srnn_models.registry` for task ``graph``): ``srnn``, ``srnn-noedge`` (S-RNN
without edgeRNNs), ``rgru`` (Martinez et al.'s residual GRU on the frame of the regression nodes; it has no
classification output, so it answers the train split's majority label) and ``last-value`` (training-free: the next
frame is the current one; labels are the train split's majority label per classification node type).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable

from srnn_envs.graph.data import GraphData, load_folder, scan_folder
from srnn_envs.graph.env import DEFAULT_HORIZON, DEFAULT_SEED_FRAMES
from srnn_envs.graph.protocol import protocol_windows

from .. import registry
from ..commands import add_synthetic_argument, guard, set_threads
from ..evaluation import EvaluateCommand, Evaluation, Resolved, add_device_arguments, number
from ..graph_task import TASK, TRAINABLE, LastValuePredictor, evaluate, load_predictor, majority_labels, train_predictor
from ..predictor import Predictor
from ..registry import FitContext, PredictorEntry
from ..sizes import SIZES
from ..srnn import EDGE_POOLS, SRNNConfig

__all__ = ["register"]


def _context_data(ctx: FitContext) -> GraphData:
    return ctx.options["data"]


def _trainer_of(name: str) -> Callable[[FitContext], Predictor]:
    def build(ctx: FitContext) -> Predictor:
        o = ctx.options
        out = None if ctx.out_dir is None else Path(ctx.out_dir) / name
        predictor, history = train_predictor(
            name, _context_data(ctx), out, size=ctx.size, iterations=ctx.iterations, seed_frames=o["seed_frames"],
            horizon=o["horizon"], batch_size=o.get("batch_size", 32), lr=o.get("lr", 3e-3), seed=ctx.seed,
            progress=ctx.progress, log=ctx.log, device=ctx.device, edge_pool=o.get("edge_pool", SRNNConfig.edge_pool),
            split_edge_rnns=o.get("split_edge_rnns", SRNNConfig.split_edge_rnns),
        )
        ctx.train_log.extend(history)
        return predictor

    build.__name__ = f"train_{name.replace('-', '_')}"
    return build


def _loader_of(name: str) -> Callable[[FitContext, str], Predictor]:
    def load(ctx: FitContext, checkpoint: str) -> Predictor:
        return load_predictor(name, checkpoint, _context_data(ctx), ctx.device)

    load.__name__ = f"load_{name.replace('-', '_')}"
    return load


def _build_last_value(ctx: FitContext) -> Predictor:
    data = _context_data(ctx)
    return LastValuePredictor(data.graph, majority_labels(data))


_TITLES = {"srnn": "S-RNN", "srnn-noedge": "S-RNN without edgeRNNs", "rgru": "residual GRU (Martinez et al. 2017)"}


# ---------------------------------------------------------------------------------------------------- commands
def _add_data(p: argparse.ArgumentParser, data_root_given: bool = False) -> None:
    # --data is the graph task's name for the data folder; with the common --data-root (evaluate) both set data_root
    flags = ("--data",) if data_root_given else ("--data", "--data-root")
    p.add_argument(*flags, dest="data_root", default=None,
                   help="the graph-task folder (DIR/graph.json, DIR/sequences/NAME.npz, optional DIR/splits.json); "
                        "default: the example shipped in srnn_envs/graph/examples/oscillators")
    if not data_root_given:
        add_synthetic_argument(p, "the shipped example")
    p.add_argument("--split-seed", type=int, default=0, help="seed of the 80/10/10 split when DIR has no splits.json")
    p.add_argument("--seed-frames", type=number(int), default=DEFAULT_SEED_FRAMES,
                   help=f"ground-truth frames before the closed loop (default {DEFAULT_SEED_FRAMES})")
    p.add_argument("--horizon", type=number(int), default=DEFAULT_HORIZON,
                   help=f"forecast frames per window (default {DEFAULT_HORIZON})")


def _add_training(p: argparse.ArgumentParser) -> None:
    p.add_argument("--size", choices=SIZES, default="small", help="model size (srnn_models.sizes; default small)")
    p.add_argument("--iterations", type=number(int), default=300, help="optimiser steps (default 300)")
    p.add_argument("--batch-size", type=number(int), default=32, help="windows per batch (default 32)")
    p.add_argument("--lr", type=number(float), default=3e-3, help="Adam step size (default 3e-3)")
    p.add_argument("--seed", type=int, default=0, help="seed of initialisation and batch order")
    p.add_argument("--edge-pool", choices=EDGE_POOLS, default=SRNNConfig.edge_pool,
                   help="how the S-RNNs pool a node's incident edges of one type: sum (the paper's, the default) or "
                        "mean over the edges present (nodes of one type with different numbers of neighbours)")
    p.add_argument("--split-edge-rnns", action=argparse.BooleanOptionalAction, default=SRNNConfig.split_edge_rnns,
                   help="srnn: an edge type between two node types gets one edgeRNN for each (the paper shares one)")


def _guard(command: str, fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    return guard(f"srnn {command} --task graph", fn)


def _add_data_check(p: argparse.ArgumentParser) -> None:
    p.description = "Read a graph-task folder and report its sequences, node types, splits and every problem."
    _add_data(p)
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")


def _run_data_check(args: argparse.Namespace) -> int:
    data, problems = scan_folder(args.data_root, args.split_seed)
    report: dict[str, Any] = {"root": str(args.data_root) if args.data_root else "example"}
    if data is not None:
        report = data.summary()
        L = args.seed_frames + args.horizon
        for s in data.sequences.values():
            if s.length < L:
                problems.append(f"{s.path}: {s.length} frames, fewer than a window of --seed-frames "
                                f"{args.seed_frames} + --horizon {args.horizon} = {L}")
        report["windows"] = {split: len(protocol_windows([data.sequences[n].length for n in names], names, L))
                             for split, names in data.splits.items()}
        print(f"graph source: {report['root']}")
        print(f"sequences: {report['sequences']}   frames per sequence: {report['length_range'][0]}..{report['length_range'][1]}")
        for t in report["node_types"]:
            extra = f", {t['classes']} classes" if "classes" in t else ""
            print(f"  node type {t['name']:12s} {t['kind']:14s} {len(t['nodes'])} node(s), {t['features']} features{extra}")
        for e in report["edge_types"]:
            print(f"  edge type {e['name']:20s} {e['kind']:8s} {e['edges']} edge(s), {e['features']} features ({e['source']})")
        for t, counts in report["label_counts"].items():
            print(f"  labels of {t}: " + ", ".join(f"{c}: {n}" for c, n in enumerate(counts)))
        print(f"splits ({report['split_source']}): " + ", ".join(f"{k} {len(v)}" for k, v in report["splits"].items()))
        print(f"windows of {L} frames: " + ", ".join(f"{k} {v}" for k, v in report["windows"].items()))
    report["seed_frames"], report["horizon"] = args.seed_frames, args.horizon
    report["problems"] = problems
    if problems:
        print(f"problems ({len(problems)}):")
        for msg in problems:
            print(f"  {msg}")
    else:
        print("problems: none")
    if args.json:
        print(json.dumps(report))
    return 2 if problems else 0


def _add_train(p: argparse.ArgumentParser) -> None:
    p.description = "Train a predictor on a graph-task folder's train split."
    _add_data(p)
    p.add_argument("--model", choices=TRAINABLE, default="srnn", help="predictor to train (default srnn)")
    _add_training(p)
    p.add_argument("--out", required=True, help="output folder: checkpoint.pt, best.pt, metrics.jsonl")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt when it exists")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON object (the run's summary) on the last line")
    add_device_arguments(p)


def _run_train(args: argparse.Namespace) -> int:
    set_threads()
    data = load_folder(args.data_root, args.split_seed)
    t0 = time.perf_counter()
    _, history = train_predictor(
        args.model, data, args.out, size=args.size, iterations=args.iterations, seed_frames=args.seed_frames,
        horizon=args.horizon, batch_size=args.batch_size, lr=args.lr, seed=args.seed, progress=not args.no_progress,
        log=lambda s: print(s, file=sys.stderr), device=args.device, edge_pool=args.edge_pool,
        split_edge_rnns=args.split_edge_rnns, resume=args.resume,
    )
    wall = time.perf_counter() - t0
    vals = [r["val_loss"] for r in history if "val_loss" in r]
    ck = Path(args.out) / "checkpoint.pt"
    print(f"graph train: {len(history)} iterations in {wall:.1f} s, checkpoint {ck}")
    if args.json:
        print(json.dumps({"model": args.model, "size": args.size, "iterations": len(history), "wall_s": round(wall, 2),
                          "train_loss": history[-1]["train_loss"], "val": vals[-1] if vals else None,
                          "checkpoint": str(ck), "metrics": str(Path(args.out) / "metrics.jsonl")}))
    return 0


def _add_evaluate(p: argparse.ArgumentParser) -> None:
    p.description = "Compare predictors on a graph-task folder's test split (RMSE per forecast step, label scores)."
    _add_data(p, data_root_given=True)
    _add_training(p)
    p.add_argument("--out", default=None, help="where predictors trained here keep their run folders (OUT/NAME)")


def _run_evaluate(args: argparse.Namespace, resolved: Resolved) -> Evaluation:
    set_threads()
    data = load_folder(args.data_root, args.split_seed)
    return evaluate(data, resolved, args.seed_frames, args.horizon, size=args.size, iterations=args.iterations,
                    seed=args.seed, progress=not args.no_progress, out_dir=args.out, batch_size=args.batch_size,
                    device=args.device, edge_pool=args.edge_pool, split_edge_rnns=args.split_edge_rnns,
                    lr=args.lr, log=(lambda s: None) if args.no_progress else (lambda s: print(s, file=sys.stderr)))


def register(reg: dict) -> None:
    reg["data check"][TASK] = (_add_data_check, _guard("data check", _run_data_check))
    reg["train"][TASK] = (_add_train, _guard("train", _run_train))
    reg["evaluate"][TASK] = EvaluateCommand(
        _add_evaluate, _run_evaluate, default_predictors=("last-value",),
        data_root_help="the graph-task folder (the same as --data); default: the shipped example",
    )


for _name in TRAINABLE:
    registry.register(PredictorEntry(_name, _TITLES[_name], True, _trainer_of(_name), _loader_of(_name), tasks=(TASK,),
                                     description="trained on the train split, or NAME=CHECKPOINT"))
registry.register(PredictorEntry("last-value", "last value", False, _build_last_value, tasks=(TASK,),
                                 description="next frame = current frame; labels: the train split's majority"))
