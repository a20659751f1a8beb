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
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch
from torch import nn

from srnn_envs.graph.data import GraphData, load_folder, scan_folder
from srnn_envs.graph.env import DEFAULT_HORIZON, DEFAULT_SEED_FRAMES, GraphSequenceTask, file_to_sequence, make_env, make_vector_env
from srnn_envs.graph.graph import classification_types, regression_types
from srnn_envs.graph.metrics import format_table, score_rollout
from srnn_envs.graph.protocol import play_windows, protocol_windows
from srnn_envs.stgraph import STGraph, batch_sequences, obs_key

from .. import registry
from ..baselines import FrameRNN, FrameRNNConfig, model_from_spec, model_spec
from ..commands import CommandError, guard, positive_int, set_threads
from ..evaluation import EvaluateCommand, Evaluation, Resolved, add_device_arguments, number, obtain
from ..predictor import ModelPredictor, Predictor
from ..registry import FitContext, PredictorEntry
from ..sizes import SIZES, srnn_config
from ..srnn import EDGE_POOLS, SRNNConfig, StructuralRNN
from ..train import TrainConfig, Trainer, checkpoint_file, load_checkpoint, resolve_device

__all__ = ["TRAINABLE", "Normalizer", "GraphModelPredictor", "LastValuePredictor", "build_model", "train_predictor",
           "load_predictor", "evaluate", "register"]

TRAINABLE = ("srnn", "srnn-noedge", "rgru")
TASK = "graph"


# ---------------------------------------------------------------------------------------------------- normalisation
@dataclass
class Normalizer:
    """Mean and std per node type and per edge type (arrays (F,)), fitted on the train split's frames; models
    read normalised features, the env and the metrics the data's units. A std below 1e-6 (a constant feature)
    counts as 1."""

    node_mean: dict[str, np.ndarray]
    node_std: dict[str, np.ndarray]
    edge_mean: dict[str, np.ndarray]
    edge_std: dict[str, np.ndarray]

    @classmethod
    def fit(cls, data: GraphData, split: str = "train") -> "Normalizer":
        files = data.split(split)

        def stats(arrays: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
            x = np.concatenate([a.reshape(-1, a.shape[-1]) for a in arrays]).astype(np.float64)
            std = x.std(axis=0)
            return x.mean(axis=0).astype(np.float32), np.where(std < 1e-6, 1.0, std).astype(np.float32)

        nodes = {t: stats([f.nodes[t] for f in files]) for t in data.graph.node_type_names}
        edges = {e.name: stats([f.edges[e.name] for f in files]) for e in data.graph.edge_types}
        return cls({k: v[0] for k, v in nodes.items()}, {k: v[1] for k, v in nodes.items()},
                   {k: v[0] for k, v in edges.items()}, {k: v[1] for k, v in edges.items()})

    def to_dict(self) -> dict[str, Any]:
        return {part: {k: v.tolist() for k, v in getattr(self, part).items()}
                for part in ("node_mean", "node_std", "edge_mean", "edge_std")}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Normalizer":
        return cls(**{part: {k: np.asarray(v, np.float32) for k, v in d[part].items()}
                      for part in ("node_mean", "node_std", "edge_mean", "edge_std")})

    def batch(self, batch: Mapping[str, Any], regression: Sequence[str]) -> dict[str, Any]:
        """A data-shape batch (numpy, any leading axes) with nodes, edges and regression targets normalised."""
        out = dict(batch)
        out["nodes"] = {k: (v - self.node_mean[k]) / self.node_std[k] for k, v in batch["nodes"].items()}
        out["edges"] = {k: (v - self.edge_mean[k]) / self.edge_std[k] for k, v in batch["edges"].items()}
        if "targets" in batch:
            out["targets"] = {k: ((v - self.node_mean[k]) / self.node_std[k] if k in regression else v)
                              for k, v in batch["targets"].items()}
        return out

    def observation(self, obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """An env observation (single or batched) with node and edge features normalised; masks unchanged."""
        out = dict(obs)
        for k, v in obs.items():
            part, _, name = k.partition(":")
            if part == "node":
                out[k] = ((v - self.node_mean[name]) / self.node_std[name]).astype(np.float32)
            elif part == "edge":
                out[k] = ((v - self.edge_mean[name]) / self.edge_std[name]).astype(np.float32)
        return out

    def unnormalize(self, node_type: str, x: np.ndarray) -> np.ndarray:
        return x * self.node_std[node_type] + self.node_mean[node_type]


def majority_labels(data: GraphData, split: str = "train") -> dict[str, int]:
    """The most frequent label of each classification node type over the split's frames (the lowest on ties)."""
    out = {}
    for t in classification_types(data.graph):
        counts = np.bincount(np.concatenate([f.labels[t].reshape(-1) for f in data.split(split)]),
                             minlength=data.graph.node_type(t).classes)
        out[t] = int(np.argmax(counts))
    return out


# ---------------------------------------------------------------------------------------------------- predictors
class GraphModelPredictor(ModelPredictor):
    """A trained model playing ``srnn/GraphSequence-v0``: observations normalised with the model's
    :class:`Normalizer`, regression outputs mapped back to the data's units, classification outputs argmax'ed; a
    classification type the model does not output gets ``fallback_labels[type]`` (rgru)."""

    def __init__(self, model: nn.Module, graph: STGraph, action_space: Any, norm: Normalizer,
                 fallback_labels: Mapping[str, int], name: str) -> None:
        super().__init__(model, graph, action_space, to_action=self._to_action, name=name)
        self.norm = norm
        self.fallback_labels = dict(fallback_labels)

    def act(self, observation: Mapping[str, np.ndarray]) -> Any:
        return super().act(self.norm.observation(observation))

    def _to_action(self, outputs: Mapping[str, torch.Tensor], single: bool) -> dict[str, np.ndarray]:
        action = {}
        batch = None
        for key in self.action_space.spaces:
            t = key.split(":", 1)[1]
            if t in outputs:
                y = outputs[t].detach().cpu().numpy()  # [B, N, out]
                batch = y.shape[0]
                if self.graph.node_type(t).is_classification:
                    a = y.argmax(-1).astype(np.int64)
                else:
                    a = self.norm.unnormalize(t, y).astype(np.float32)
                action[key] = a[0] if single else a
        for key in self.action_space.spaces:
            t = key.split(":", 1)[1]
            if key not in action:
                n = len(self.graph.nodes_of_type(t))
                a = np.full((batch or 1, n), self.fallback_labels[t], dtype=np.int64)
                action[key] = a[0] if single else a
        return action


class LastValuePredictor(Predictor):
    """Training-free: the next frame of a regression node is its current observed frame (in closed loop, its own
    last prediction: the forecast stays constant); a classification node gets its type's majority label."""

    name = "last-value"

    def __init__(self, graph: STGraph, labels: Mapping[str, int]) -> None:
        self.graph = graph
        self.labels = dict(labels)
        self.regression = regression_types(graph)

    def act(self, observation: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        action = {obs_key("node", t): np.asarray(observation[obs_key("node", t)], np.float32).copy()
                  for t in self.regression}
        for t, label in self.labels.items():
            shape = np.asarray(observation[obs_key("node_mask", t)]).shape
            action[obs_key("node", t)] = np.full(shape, label, dtype=np.int64)
        return action


# ---------------------------------------------------------------------------------------------------- models
def regression_graph(graph: STGraph) -> STGraph:
    """The st-graph of the regression node types alone (their nodes and the edges among them): the frame that a
    frame-level baseline (rgru) forecasts."""
    keep = set(regression_types(graph))
    if not keep:
        raise CommandError("rgru forecasts regression node types; the graph has none (use srnn or srnn-noedge)")
    nodes = [(n, t) for n, t in graph.nodes if t in keep]
    names = {n for n, _ in nodes}
    spatial = [e for e in graph.spatial_edges if set(e) <= names]
    temporal = [e for e in graph.temporal_edges if set(e) <= names]
    return STGraph([t for t in graph.node_types if t.name in keep], nodes, spatial, temporal)


def build_model(name: str, graph: STGraph, size: str = "small", residual: bool = True,
                edge_pool: str = SRNNConfig.edge_pool, split_edge_rnns: bool = SRNNConfig.split_edge_rnns) -> nn.Module:
    """An untrained ``srnn``, ``srnn-noedge`` or ``rgru`` for the graph at a size of :mod:`srnn_models.sizes`;
    ``edge_pool`` (``sum`` or ``mean``, :attr:`~srnn_models.srnn.SRNNConfig.edge_pool`) is how the S-RNNs pool a
    node's incident edges of one type (rgru reads the whole frame: it has no edges to pool), ``split_edge_rnns``
    one edgeRNN per node type an edge type feeds (:attr:`~srnn_models.srnn.SRNNConfig.split_edge_rnns`; srnn only)."""
    if name in ("srnn", "srnn-noedge"):
        return StructuralRNN.from_stgraph(graph, srnn_config(TASK, size, use_edge_rnns=(name == "srnn"), residual=residual,
                                                             edge_pool=edge_pool, split_edge_rnns=split_edge_rnns))
    if name == "rgru":
        return FrameRNN(regression_graph(graph), FrameRNNConfig.rgru(size, residual=residual))
    raise CommandError(f"unknown model {name!r}; choose from {list(TRAINABLE)}")


class WindowSampler:
    """``sample_batch(rng, noise_std)`` for the Trainer: ``batch_size`` random windows of ``steps`` steps of the
    train split (inputs frames s..s+steps-1, targets the next frames and the labels), normalised. The noise
    curriculum is not used (noise_std is ignored: the default TrainConfig has none)."""

    def __init__(self, task: GraphSequenceTask, norm: Normalizer, batch_size: int) -> None:
        self.sequences = [file_to_sequence(f, task.regression) for f in task.files]
        self.steps = task.episode_length
        self.batch_size = batch_size
        self.norm = norm
        self.regression = task.regression
        counts = np.array([s.length - self.steps + 1 for s in self.sequences], dtype=np.float64)
        self.weights = counts / counts.sum()  # every window equally likely

    def __call__(self, rng: np.random.Generator, noise_std: float = 0.0) -> dict[str, Any]:
        idx = rng.choice(len(self.sequences), size=self.batch_size, p=self.weights)
        windows = []
        for i in idx:
            s = self.sequences[i]
            start = int(rng.integers(s.length - self.steps + 1))
            windows.append(s.slice(start, start + self.steps))
        return self.norm.batch(batch_sequences(windows, pad=False), self.regression)


def _play(data: GraphData, split: str, predictor: Predictor, seed_frames: int, horizon: int) -> dict[str, Any]:
    task = GraphSequenceTask(data, split, seed_frames, horizon)
    if not task.windows:
        raise CommandError(f"{data.root}: split {split!r} has no window of {seed_frames + horizon} frames")
    env = make_vector_env(num_envs=len(task.windows), data=data, split=split, seed_frames=seed_frames, horizon=horizon)
    rollout = play_windows(env, predictor)
    env.close()
    return score_rollout(data.graph, rollout)


def _validation_value(metrics: Mapping[str, Any]) -> float:
    """Lower is better: the mean forecast RMSE (normalised units do not matter for a plateau) plus the error
    rate of every classification type."""
    return float(metrics.get("rmse_mean", 0.0) + sum(1.0 - a for a in metrics.get("accuracy", {}).values()))


def train_predictor(
    name: str, data: GraphData, out_dir: str | os.PathLike | None, size: str = "small", iterations: int = 300,
    seed_frames: int = DEFAULT_SEED_FRAMES, horizon: int = DEFAULT_HORIZON, batch_size: int = 32, lr: float = 3e-3,
    seed: int = 0, residual: bool = True, progress: bool = False, log: Callable[[str], None] = lambda s: None,
    device: str = "cpu", edge_pool: str = SRNNConfig.edge_pool, split_edge_rnns: bool = SRNNConfig.split_edge_rnns,
) -> tuple[GraphModelPredictor, list[dict[str, Any]]]:
    """Train ``name`` on ``data``'s train split (validation: the val split's windows played closed loop, when it
    has any) and return it as a predictor with the Trainer's history. With ``out_dir``: ``checkpoint.pt`` and
    ``metrics.jsonl`` there."""
    train_task = GraphSequenceTask(data, "train", seed_frames, horizon)
    graph = data.graph
    norm = Normalizer.fit(data)
    labels = majority_labels(data)
    torch.manual_seed(seed)
    model = build_model(name, graph, size, residual, edge_pool, split_edge_rnns)
    spec = model_spec(model)
    validate = None
    validate_every = 0
    if data.splits["val"]:
        val_task = GraphSequenceTask(data, "val", seed_frames, horizon)  # the val sequences must fit a window too
        if val_task.windows:
            action_space = val_task.action_space

            def validate(m: nn.Module) -> float:
                return _validation_value(_play(data, "val", GraphModelPredictor(m, graph, action_space, norm, labels, name),
                                               seed_frames, horizon))

            validate_every = max(1, iterations // 5)
    cfg = TrainConfig(iterations=iterations, batch_size=batch_size, optimizer="adam", lr=lr, bptt=0,
                      validate_every=validate_every, out_dir=None if out_dir is None else str(out_dir), seed=seed,
                      progress=progress, device=device)
    extra = {"task": TASK, "model": name, "spec": spec, "graph": graph.to_dict(), "norm": norm.to_dict(),
             "majority_labels": labels, "size": size, "seed_frames": seed_frames, "horizon": horizon,
             "data": str(data.root), "train": list(data.splits["train"])}
    log(f"graph train: {name} ({size}), {sum(p.numel() for p in model.parameters())} parameters; "
        f"{len(train_task.files)} training sequences of {data.root}, windows of {seed_frames + horizon} frames, "
        f"batch {batch_size}, adam lr {lr}, {iterations} iterations")
    trainer = Trainer(model, cfg, WindowSampler(train_task, norm, batch_size), validate=validate, extra=extra)
    history = trainer.fit()
    trainer.restore_best()  # the best validation weights (OUT/best.pt), when validation ran
    model.eval()
    return GraphModelPredictor(model, graph, train_task.action_space, norm, labels, name), history


def load_predictor(name: str, checkpoint: str | os.PathLike, data: GraphData, device: str = "cpu") -> GraphModelPredictor:
    """The trained ``name`` from a checkpoint of ``srnn train --task graph`` (a file, or a run folder holding
    best.pt, else checkpoint.pt); its st-graph must be ``data``'s."""
    path = checkpoint_file(checkpoint)
    ck = load_checkpoint(path)
    extra = ck.get("extra") or {}
    if extra.get("task") != TASK or "spec" not in extra or "norm" not in extra:
        raise CommandError(f"{path}: not a checkpoint of `srnn train --task graph` (no graph-task model spec)")
    if extra.get("model") != name:
        raise CommandError(f"{path}: holds a {extra.get('model')!r} model, not {name!r}")
    trained_on = STGraph.from_dict(extra["graph"], source=f"{path} graph")
    if trained_on != data.graph:
        raise CommandError(f"{path}: the model was trained on another st-graph than {data.root / 'graph.json'} "
                            f"(trained on {trained_on!r}, the folder has {data.graph!r})")
    model = model_from_spec(extra["spec"])
    model.load_state_dict(ck["model"])
    model.to(resolve_device(device)).eval()
    space = GraphSequenceTask(data, "all", 1, 1).action_space
    return GraphModelPredictor(model, data.graph, space, Normalizer.from_dict(extra["norm"]),
                               {k: int(v) for k, v in extra["majority_labels"].items()}, name)


# ---------------------------------------------------------------------------------------------------- registry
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
for _name in TRAINABLE:
    registry.register(PredictorEntry(_name, _TITLES[_name], True, _trainer_of(_name), _loader_of(_name), tasks=(TASK,),
                                     description="trained on the train split, or NAME=CHECKPOINT"))
registry.register(PredictorEntry("last-value", "last value", False, _build_last_value, tasks=(TASK,),
                                 description="next frame = current frame; labels: the train split's majority"))


# ---------------------------------------------------------------------------------------------------- commands
def _add_data(p: argparse.ArgumentParser, data_root_given: bool = False) -> None:
    # --data is the graph task's name for the data folder; with the common --data-root (evaluate) both set data_root
    flags = ("--data",) if data_root_given else ("--data", "--data-root")
    p.add_argument(*flags, dest="data_root", default=None,
                   help="the graph-task folder (DIR/graph.json, DIR/sequences/NAME.npz, optional DIR/splits.json); "
                        "default: the example shipped in srnn_envs/graph/examples/oscillators")
    p.add_argument("--split-seed", type=int, default=0, help="seed of the 80/10/10 split when DIR has no splits.json")
    p.add_argument("--seed-frames", type=positive_int, default=DEFAULT_SEED_FRAMES,
                   help=f"ground-truth frames before the closed loop (default {DEFAULT_SEED_FRAMES})")
    p.add_argument("--horizon", type=positive_int, default=DEFAULT_HORIZON,
                   help=f"forecast frames per window (default {DEFAULT_HORIZON})")


def _add_training(p: argparse.ArgumentParser) -> None:
    p.add_argument("--size", choices=SIZES, default="small", help="model size (srnn_models.sizes; default small)")
    p.add_argument("--iterations", type=positive_int, default=300, help="optimiser steps (default 300)")
    p.add_argument("--batch-size", type=positive_int, default=32, help="windows per batch (default 32)")
    p.add_argument("--lr", type=number(float), default=3e-3, help="Adam step size (default 3e-3)")
    p.add_argument("--seed", type=int, default=0, help="seed of initialisation and batch order")
    p.add_argument("--edge-pool", choices=EDGE_POOLS, default=SRNNConfig.edge_pool,
                   help="how the S-RNNs pool a node's incident edges of one type: sum (the paper's, the default) or "
                        "mean over the edges present (nodes of one type with different numbers of neighbours)")
    p.add_argument("--split-edge-rnns", action=argparse.BooleanOptionalAction, default=SRNNConfig.split_edge_rnns,
                   help="srnn: an edge type between two node types gets one edgeRNN for each (the paper shares one)")


def _guard(command: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    return guard(f"srnn {command} --task graph", fn, evaluate=command == "evaluate")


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
        split_edge_rnns=args.split_edge_rnns,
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


def evaluate(data: GraphData, resolved: Resolved, seed_frames: int, horizon: int, **fit: Any) -> Evaluation:
    """Play the test windows with every requested predictor (trained on the train split first when it is trainable
    and has no checkpoint) and score them. ``fit``: FitContext fields (size, iterations, seed, progress, out_dir,
    log) and ``batch_size`` / ``lr`` / ``edge_pool`` / ``split_edge_rnns``."""
    options = {"data": data, "seed_frames": seed_frames, "horizon": horizon,
               **{k: fit.pop(k) for k in ("batch_size", "lr", "edge_pool", "split_edge_rnns") if k in fit}}
    ctx = FitContext(
        TASK, make_env=lambda split, **kw: make_env(data=data, split=split, seed_frames=seed_frames, horizon=horizon, **kw),
        graph=data.graph, options=options,
        make_vector_env=lambda split, num_envs, **kw: make_vector_env(num_envs, data=data, split=split,
                                                                       seed_frames=seed_frames, horizon=horizon, **kw),
        **fit,
    )
    results, seconds = [], {}
    for request, entry in resolved:
        t0 = time.perf_counter()
        predictor = obtain(request, entry, ctx)
        results.append({"predictor": request.label, "metrics": _play(data, "test", predictor, seed_frames, horizon)})
        seconds[request.label] = round(time.perf_counter() - t0, 2)
    windows = results[0]["metrics"]["windows"] if results else 0
    table = (f"graph evaluate: {data.root}, test split ({len(data.splits['test'])} sequences, {windows} windows of "
             f"{seed_frames} seed + {horizon} forecast frames)\n" + format_table(results))
    extra = {"data": str(data.root), "split": "test", "seed_frames": seed_frames, "horizon": horizon,
             "split_source": data.split_source, "seconds": seconds}
    return Evaluation(TASK, results, table, extra)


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
        _add_evaluate, _guard("evaluate", _run_evaluate), default_predictors=("last-value",),
        data_root_help="the graph-task folder (the same as --data); default: the shipped example",
    )
