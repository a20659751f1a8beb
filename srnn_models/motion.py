"""Training pieces for motion forecasting that need torch but no task module: edge features from predicted frames,
a window sampler for the generic :class:`~srnn_models.train.Trainer`, and the closed-loop (own-prediction) loss.

Everything works on any st-graph whose regression node types predict their own next features (the Human3.6M
graph, or a user's); the mocap CLI glue (:mod:`srnn_models.tasks.mocap`) feeds it the normalised frames.

Data layout: a *motion sequence* is ``{node type: (T, N_type, F_type)}`` float32 (one frame per step, nodes in the
graph's order). A window of ``length + 1`` frames gives inputs ``x[0:length]`` (plus the curriculum's Gaussian
noise) and targets ``x[1:length+1]`` (clean): the next frame at every step.
"""

from __future__ import annotations

from collections import Counter
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
import torch
from torch import Tensor, nn

from srnn_envs.stgraph import STGraph, STGraphError, obs_key
from srnn_envs.batches import STSequence, batch_sequences

from .predictor import Predictor
from .srnn import to_batch

if TYPE_CHECKING:
    from srnn_envs.mocap.guard import BranchGuard

__all__ = [
    "EdgeFeatureBuilder", "MotionWindows", "closed_loop_loss", "forecast", "tail_validator", "guard_feedback",
    "BranchGuardPredictor", "VAL_SEED_FRAMES", "VAL_WINDOWS",
]


class EdgeFeatureBuilder:
    """The torch counterpart of :meth:`STGraph.default_edge_features` (concatenation features), differentiable.

    ``builder(nodes, previous=None)``: ``nodes[type]`` is (T, B, N, F) (or any leading shape with the node axis
    second to last); temporal edges use ``previous`` (the previous step's features, shaped like ``nodes``) when
    given, else ``nodes`` shifted by one step along axis 0 with x(-1) = x(0). Returns
    ``{edge type: (T, B, E, F_edge)}``, one gather per edge end from the graph's :class:`EdgePlan` index arrays.
    """

    def __init__(self, graph: STGraph) -> None:
        self.graph = graph
        self.plan: list[tuple[str, str, str, str, Tensor, Tensor]] = []
        for et in graph.edge_types:
            default = sum(graph.node_type(t).features for t in et.node_types)
            if et.features != default:
                raise STGraphError(
                    f"edge type {et.name!r} declares {et.features} features, not the concatenation ({default}); "
                    "edge features of predicted frames can only be built for concatenation edges"
                )
            first, second = graph.edge_plan.ends[et.name]
            ta, tb = et.node_types
            self.plan.append((et.name, et.kind, ta, tb, torch.from_numpy(first.copy()), torch.from_numpy(second.copy())))

    def __call__(self, nodes: Mapping[str, Tensor], previous: Mapping[str, Tensor] | None = None) -> dict[str, Tensor]:
        out: dict[str, Tensor] = {}
        for name, kind, ta, tb, first, second in self.plan:
            xb = nodes[tb].index_select(-2, second.to(nodes[tb].device))  # [..., E, F_b]
            src = nodes[ta] if kind == "spatial" or previous is None else previous[ta]
            xa = src.index_select(-2, first.to(src.device))  # [..., E, F_a]
            if kind == "temporal" and previous is None:
                xa = torch.cat([xa[:1], xa[:-1]], dim=0)
            out[name] = torch.cat([xa, xb], dim=-1)
        return out


class MotionWindows:
    """Random training windows of motion sequences, as ``sample_batch(rng, noise_std)`` for the Trainer.

    Args:
        graph: the st-graph (regression node types predicting their own features).
        sequences: motion sequences ``{type: (T_i, N, F)}`` (normalised); each needs at least ``length + 1`` frames.
        length: steps per window (inputs ``x[s:s+length]``, targets ``x[s+1:s+length+1]``).
        batch_size: windows per batch.
        source: names the data in errors.
        noise_fraction: the share of input frames that get noise (default 1/2).
        groups: optional label per sequence (e.g. its action): each group is drawn equally often, and within a
            group a sequence in proportion to its number of windows (default: every window equally likely, so
            long sequences dominate).

    Noise of std ``noise_std`` is added to the input node features only (the paper's curriculum); the edge
    features are the concatenation features of the noisy nodes; targets stay clean. As in the authors' code
    (RNNexp ``processdata.addNoise`` / ``addNoiseMalik``), each input frame (one step of one window, every node at
    once) is perturbed with probability ``noise_fraction`` and left clean otherwise, so the model always sees clean
    frames among the noisy ones; 1.0 perturbs every frame.
    """

    def __init__(
        self, graph: STGraph, sequences: Sequence[Mapping[str, np.ndarray]], length: int, batch_size: int,
        source: str = "motion data", noise_fraction: float = 0.5, groups: Sequence[Any] | None = None,
    ) -> None:
        if not 0.0 < noise_fraction <= 1.0:
            raise ValueError(f"MotionWindows: noise_fraction must be in (0, 1], got {noise_fraction}")
        self.noise_fraction = float(noise_fraction)
        if length < 1:
            raise ValueError(f"MotionWindows: length must be >= 1, got {length}")
        if batch_size < 1:
            raise ValueError(f"MotionWindows: batch_size must be >= 1, got {batch_size}")
        if not sequences:
            raise ValueError(f"{source}: no training sequence")
        self.graph = graph
        self.length = int(length)
        self.batch_size = int(batch_size)
        self.sequences = []
        for i, s in enumerate(sequences):
            T = None
            for t in graph.node_types:
                if t.name not in s:
                    raise STGraphError(f"{source}: sequence {i} has no node type {t.name!r}")
                a = np.asarray(s[t.name], dtype=np.float32)
                n = len(graph.nodes_of_type(t.name))
                if a.ndim != 3 or a.shape[1:] != (n, t.features):
                    raise STGraphError(f"{source}: sequence {i}[{t.name!r}]: expected shape (T, {n}, {t.features}), got {a.shape}")
                if T is not None and a.shape[0] != T:
                    raise STGraphError(f"{source}: sequence {i}: node types have different lengths")
                T = a.shape[0]
            if T < length + 1:
                raise ValueError(f"{source}: sequence {i} has {T} frames; a window of {length} steps needs {length + 1}")
            self.sequences.append({t: np.asarray(s[t], dtype=np.float32) for t in graph.node_type_names})
        # sample sequences in proportion to their number of windows (within each group, groups equally often)
        counts = np.array([next(iter(s.values())).shape[0] - length for s in self.sequences], dtype=np.float64)
        self.groups = None if groups is None else list(groups)
        if groups is not None:
            if len(groups) != len(self.sequences):
                raise ValueError(f"{source}: {len(groups)} group labels for {len(self.sequences)} sequences")
            labels = list(groups)
            total = {g: counts[[i for i, h in enumerate(labels) if h == g]].sum() for g in set(labels)}
            counts = np.array([c / total[g] for c, g in zip(counts, labels)]) / len(total)
        self.weights = counts / counts.sum()
        self._nm, self._em = graph.empty_masks()

    def __call__(self, rng: np.random.Generator, noise_std: float = 0.0) -> dict[str, Any]:
        """A batch in the house layout (:func:`srnn_envs.batches.batch_sequences`): T = ``length``, B = ``batch_size``."""
        L, B = self.length, self.batch_size
        seq_idx = rng.choice(len(self.sequences), size=B, p=self.weights)
        windows = []
        for i in seq_idx:
            s = self.sequences[i]
            T = next(iter(s.values())).shape[0]
            start = int(rng.integers(0, T - L))
            # edges are built after batching, from the noisy inputs
            windows.append(STSequence(
                {t: x[start : start + L] for t, x in s.items()}, {}, self._nm, self._em,
                {t: x[start + 1 : start + L + 1] for t, x in s.items() if self.graph.node_type(t).output_size},
            ))
        batch = batch_sequences(windows, pad=False)
        if noise_std > 0:
            hit = (rng.random((L, B)) < self.noise_fraction).astype(np.float32)[:, :, None, None]  # frames perturbed
            for t, x in batch["nodes"].items():
                x += rng.normal(0.0, noise_std, size=x.shape).astype(np.float32) * hit
        batch["edges"] = self.graph.default_edge_features(batch["nodes"])
        return batch


def _frame_loss(graph: STGraph, outputs: Mapping[str, Tensor], targets: Mapping[str, Tensor], node_mask: Mapping[str, Tensor],
                weights: Mapping[str, Tensor] | None = None) -> tuple[Tensor, dict[str, float]]:
    """Squared error summed over features (each times ``weights[type]`` (N, F) when given), averaged over valid
    (t, b, node), summed over node types."""
    total = None
    metrics: dict[str, float] = {}
    for t in graph.node_types:
        if not t.output_size:
            continue
        out = outputs[t.name]  # [T, B, N, F]
        valid = node_mask[t.name].to(out.dtype)[None, :, :].expand(out.shape[:3])
        sq = (out - targets[t.name]) ** 2
        per = (sq if weights is None else sq * weights[t.name].to(sq)).sum(-1)
        lt = (per * valid).sum() / valid.sum().clamp_min(1)
        metrics[f"loss:{t.name}"] = float(lt.detach())
        total = lt if total is None else total + lt
    assert total is not None, "the graph has no regression node type"
    return total, metrics


def forecast(
    model: nn.Module,
    seed_nodes: Mapping[str, Tensor],
    node_mask: Mapping[str, Tensor],
    steps: int,
    builder: EdgeFeatureBuilder | None = None,
    state: Any = None,
    feedback: Any = None,
) -> tuple[dict[str, Tensor], dict[str, Tensor], Any]:
    """Run the seed frames teacher-forced, then ``steps - 1`` further steps on the model's own predictions.

    Args:
        model: a StructuralRNN or baseline (``forward`` / ``step``).
        seed_nodes: ``{type: (S, B, N, F)}`` seed inputs.
        node_mask: ``{type: (B, N)}``.
        steps: number of predicted frames H >= 1 (the first comes from the last seed step).
        feedback: ``feedback(prediction, previous) -> prediction`` (``{type: (B, N, F)}`` each, ``previous`` the
            frame the model was given): applied to every forecast frame before it is kept and fed back (a decoding
            rule such as :class:`srnn_envs.mocap.guard.BranchGuard`); None keeps the model's outputs.

    Returns ``(seed_outputs {type: (S, B, N, F)}, predictions {type: (H, B, N, F)}, state)``. Gradients flow through
    the fed-back predictions (the model learns from its own errors, as in Martinez et al. 2017).
    """
    if steps < 1:
        raise ValueError(f"forecast: steps must be >= 1, got {steps}")
    g = model.graph
    builder = builder or EdgeFeatureBuilder(g)
    dev = next(iter(node_mask.values())).device
    edge_mask = {k: torch.as_tensor(v, device=dev)
                 for k, v in g.edge_mask_from_nodes({t: m.detach().cpu().numpy() for t, m in node_mask.items()}).items()}
    seed_batch = {"nodes": dict(seed_nodes), "edges": builder(seed_nodes), "node_mask": node_mask, "edge_mask": edge_mask}
    seed_out, state = model(seed_batch, state)
    previous = {t: v[-1] for t, v in seed_nodes.items()}
    first = {t: v[-1] for t, v in seed_out.items()}  # [B, N, F] each
    preds = [first if feedback is None else feedback(first, previous)]
    for _ in range(steps - 1):
        cur = {t: preds[-1].get(t, previous[t]) for t in previous}
        edges = builder({t: v[None] for t, v in cur.items()}, {t: v[None] for t, v in previous.items()})
        step_batch = {"nodes": cur, "edges": {k: v[0] for k, v in edges.items()}, "node_mask": node_mask, "edge_mask": edge_mask}
        out, state = model.step(step_batch, state)
        preds.append(out if feedback is None else feedback(out, cur))
        previous = cur
    predictions = {t: torch.stack([p[t] for p in preds], dim=0) for t in preds[0]}
    return seed_out, predictions, state


def closed_loop_loss(graph: STGraph, seed: int, seed_weight: float = 0.0,
                     weights: Mapping[str, Any] | None = None):
    """A ``loss_fn`` for the Trainer that trains on the model's own predictions.

    The batch (from :class:`MotionWindows` with ``length = seed + horizon - 1``) has inputs x[0:L] and targets
    x[1:L+1]. The first ``seed`` inputs run teacher-forced; the prediction of frame ``seed`` (from the last seed
    step) and every later frame are fed back as the next input, with edge features rebuilt from the predicted
    frames (:class:`EdgeFeatureBuilder`). The loss is the error of the ``horizon`` fed-back predictions plus
    ``seed_weight`` times the one-step error on the seed steps (0 gives Martinez et al.'s decoder-only loss).
    ``weights``: ``{node type: (N, F)}`` factors of every feature's squared error (e.g. the training variance of
    normalised features, so that the loss is the squared error in the data's own units); None weighs all alike.

    The window must fit one truncated-BPTT chunk: use ``TrainConfig(bptt=0)`` or ``bptt >= L``.
    """
    if seed < 1:
        raise ValueError(f"closed_loop_loss: seed must be >= 1, got {seed}")
    builder = EdgeFeatureBuilder(graph)
    if weights is not None:
        weights = {t: torch.as_tensor(np.asarray(w), dtype=torch.float32) for t, w in weights.items()}
        for t in graph.node_types:
            if t.output_size and tuple(weights[t.name].shape) != (len(graph.nodes_of_type(t.name)), t.output_size):
                raise ValueError(f"closed_loop_loss: weights[{t.name!r}] has shape {tuple(weights[t.name].shape)}, "
                                 f"expected ({len(graph.nodes_of_type(t.name))}, {t.output_size})")

    def loss_fn(model: nn.Module, batch: Mapping[str, Any], state: Any) -> tuple[Tensor, dict[str, float], Any]:
        L = next(iter(batch["nodes"].values())).shape[0]
        if L <= seed:
            raise ValueError(
                f"closed_loop_loss: the batch has {L} steps, no more than the {seed} seed steps; sample windows of "
                f"seed + horizon - 1 steps and set TrainConfig.bptt to 0 or at least that"
            )
        seed_nodes = {t: v[:seed] for t, v in batch["nodes"].items()}
        seed_out, preds, _ = forecast(model, seed_nodes, batch["node_mask"], L - seed + 1, builder)
        targets = batch["targets"]
        loss, metrics = _frame_loss(graph, preds, {t: v[seed - 1 :] for t, v in targets.items()}, batch["node_mask"],
                                    weights)
        metrics = {f"closed_{k}": v for k, v in metrics.items()}
        metrics["closed_loss"] = float(loss.detach())
        if seed_weight:
            sl, sm = _frame_loss(graph, seed_out, {t: v[:seed] for t, v in targets.items()}, batch["node_mask"], weights)
            metrics["seed_loss"] = float(sl.detach())
            loss = loss + seed_weight * sl
        return loss, metrics, None

    return loss_fn


# ------------------------------------------------------------------------------------ validation on held-out tails
#: validation seed frames (those of the standard test windows) and windows per held-out part
VAL_SEED_FRAMES, VAL_WINDOWS = 50, 2


def tail_validator(tails: Mapping[Any, np.ndarray], stats, graph, horizon: int, seed_frames: int = VAL_SEED_FRAMES,
                   windows: int = VAL_WINDOWS, skeleton=None, per_action: bool = False, guard=None):
    """``validate(model) -> float``: the mean Euler-angle error (the protocol's metric, per forecast frame, over
    the columns that move in the window) of ``model`` forecasting ``horizon`` frames closed loop after
    ``seed_frames`` teacher-forced ones, on up to ``windows`` consecutive windows of every held-out tail (25 Hz,
    even frames; ``skeleton``: another skeleton file's columns, nodes and rate). ``per_action``: the mean over the
    actions (``key[1]`` of the ``(subject, action, subaction)`` keys) of each action's mean, so that an action with
    few or short files weighs like one with many; else the mean over the windows. ``guard``: a
    :class:`~srnn_envs.mocap.guard.BranchGuard` applied to every forecast frame (as the evaluation plays a
    model trained with it). Never reads the test subject: ``tails`` come from :func:`hold_out_tails` of the
    training files (:func:`srnn_envs.mocap.protocol.hold_out_tails`)."""
    from srnn_envs.mocap.data import downsample
    from srnn_envs.mocap.graph import join_nodes, split_nodes
    from srnn_envs.mocap.metrics import euler_columns, evaluation_ground_truth, expmap_to_euler
    from srnn_envs.mocap.skeleton_file import load_skeleton

    L = seed_frames + horizon
    seeds, truths, groups = [], [], []
    step = load_skeleton(skeleton).step
    for key, frames in tails.items():
        x = downsample(frames, 0, step)
        for k in range(min(windows, x.shape[0] // L)):
            w = x[k * L : (k + 1) * L]
            seeds.append(stats.normalize(w[:seed_frames]))
            truths.append(evaluation_ground_truth(w[seed_frames:], stats))
            groups.append(key[1] if per_action else None)
    if not seeds:
        raise ValueError(f"no held-out tail holds a validation window of {L} frames at 25 Hz")
    nm, em = graph.empty_masks()
    seqs = [STSequence({t: v.astype(np.float32) for t, v in split_nodes(s, stats, graph, skeleton).items()}, {}, nm, em, {})
            for s in seeds]
    batch = batch_sequences(seqs, pad=False)
    gt_euler = expmap_to_euler(np.stack(truths))  # (W, H, 99)
    ignore = list(load_skeleton(skeleton).metric_ignore)
    gt_euler[..., ignore] = 0.0
    columns = np.zeros(gt_euler.shape[::2], dtype=bool)  # (W, 99): the columns scored per window
    for i, g in enumerate(gt_euler):
        columns[i, euler_columns(g, ignore=ignore)] = True
    builder = EdgeFeatureBuilder(graph)
    feedback = None if guard is None else guard_feedback(guard)
    size = Counter(groups)  # the weight of a window: 1 / (groups x windows of its group)
    weight = np.array([1.0 / (len(size) * size[g]) for g in groups])

    def validate(model, per_frame: bool = False):
        """The (weighted) mean error (float), or with ``per_frame`` the (horizon,) mean over windows per forecast
        frame."""
        device = next(model.parameters()).device
        b = to_batch({"nodes": batch["nodes"], "node_mask": batch["node_mask"]}, device)
        with torch.no_grad():
            _, preds, _ = forecast(model, b["nodes"], b["node_mask"], horizon, builder, feedback=feedback)
        raw = stats.unnormalize(join_nodes({t: v.float().cpu().numpy().transpose(1, 0, 2, 3) for t, v in preds.items()},
                                           stats, graph, skeleton))  # (W, H, columns)
        pe = expmap_to_euler(raw)
        pe[..., ignore] = 0.0
        err = np.sqrt((((pe - gt_euler) ** 2) * columns[:, None, :]).sum(-1))  # (W, H)
        per = (err * weight[:, None]).sum(0)
        return per if per_frame else float(per.mean())

    validate.windows = len(seeds)  # type: ignore[attr-defined]
    return validate


# ------------------------------------------------------------------------------------ the Euler-branch guard
def guard_feedback(guard: BranchGuard):
    """A ``feedback(prediction, previous)`` for :func:`srnn_models.motion.forecast` (torch ``{type: (B, N,
    F)}``); the guarded frames come back on the prediction's device and dtype."""
    def fb(pred: Mapping[str, Any], previous: Mapping[str, Any]) -> dict[str, Any]:
        kept = guard.nodes({t: v.detach().cpu().numpy() for t, v in pred.items()},
                          {t: previous[t].detach().cpu().numpy() for t in pred})
        return {t: torch.as_tensor(kept[t], device=v.device, dtype=v.dtype) for t, v in pred.items()}

    return fb


class BranchGuardPredictor(Predictor):
    """A mocap predictor with the guard: the reference is the observation's frame (the seed frame, then the
    predictor's own fed-back forecast), so the env scores and feeds back the guarded frame."""

    def __init__(self, inner: Predictor, guard: BranchGuard) -> None:
        self.inner = inner
        self.guard = guard
        self.name = inner.name
        self._keys = {t: obs_key("node", t) for t in guard.graph.node_type_names}

    def reset(self, num_envs: int = 1) -> None:
        self.inner.reset(num_envs)

    def reset_slots(self, done: np.ndarray) -> None:
        self.inner.reset_slots(done)

    def act(self, observation: Mapping[str, np.ndarray]) -> Any:
        action = self.inner.act(observation)
        k = self._keys
        kept = self.guard.nodes({t: action[k[t]] for t in k}, {t: observation[k[t]] for t in k})
        return {**action, **{k[t]: kept[t] for t in k}}

    def __getattr__(self, name: str) -> Any:  # env, model, ... of the wrapped predictor
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)
