"""A user's own st-graph (the ``graph`` task), the torch side behind `srnn train|evaluate --task graph`: the
normalisation of a folder's features, its predictors (S-RNN, S-RNN without edgeRNNs, the residual GRU, last value),
their training on the train split and the evaluation on the test windows. The command line is
:mod:`srnn_models.tasks.graph`; the folder format, env, splits and metrics are :mod:`srnn_envs.graph`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import torch
from torch import nn

from srnn_envs.graph.data import GraphData
from srnn_envs.graph.env import DEFAULT_HORIZON, DEFAULT_SEED_FRAMES, GraphSequenceTask, file_to_sequence, make_env, make_vector_env
from srnn_envs.graph.graph import classification_types, regression_types
from srnn_envs.graph.metrics import format_table, score_rollout
from srnn_envs.graph.protocol import play_windows
from srnn_envs.stgraph import STGraph, obs_key
from srnn_envs.batches import batch_sequences

from .baselines import FrameRNN, FrameRNNConfig, model_from_spec, model_spec
from .commands import CommandError
from .evaluation import Evaluation, Resolved, run_protocol
from .predictor import ModelPredictor, Predictor
from .registry import FitContext
from .sizes import srnn_config
from .srnn import SRNNConfig, StructuralRNN
from .train import TrainConfig, Trainer, checkpoint_file, load_checkpoint, resolve_device

__all__ = ["TRAINABLE", "Normalizer", "GraphModelPredictor", "LastValuePredictor", "build_model", "train_predictor",
           "load_predictor", "evaluate", "majority_labels"]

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
    resume: bool = False,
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
                      progress=progress, device=device, resume=resume)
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
    def score(split: str, ctx: FitContext, predictor: Predictor) -> dict[str, Any]:
        t0 = time.perf_counter()
        metrics = _play(data, split, predictor, seed_frames, horizon)
        return {"metrics": metrics, "play_seconds": time.perf_counter() - t0}

    per = run_protocol(resolved, ["test"], lambda split: ctx, score)
    results = [{"predictor": r.label, "metrics": per[r.label][0].metrics["metrics"]} for r, _ in resolved]
    seconds = {r.label: round(per[r.label][0].seconds + per[r.label][0].metrics["play_seconds"], 2) for r, _ in resolved}
    windows = results[0]["metrics"]["windows"] if results else 0
    table = (f"graph evaluate: {data.root}, test split ({len(data.splits['test'])} sequences, {windows} windows of "
             f"{seed_frames} seed + {horizon} forecast frames)\n" + format_table(results))
    extra = {"data": str(data.root), "split": "test", "seed_frames": seed_frames, "horizon": horizon,
             "split_source": data.split_source, "seconds": seconds}
    return Evaluation(TASK, results, table, extra)
