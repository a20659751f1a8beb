"""A tiny synthetic st-graph task with known coupled dynamics, registered as ``srnn/SyntheticCoupled-v0``.

The st-graph: one ``hub`` node and ``leaves`` nodes of type ``leaf``; spatial edges hub-leaf for every leaf and
leaf-leaf along a chain; a temporal self edge on every node. Every node carries a hidden 2-D oscillator state
(rotation by its own angular velocity, damped); only the first coordinate (plus a slowly varying drive) is
observed, so predicting the next observation needs memory (velocity is not in one frame). Each leaf is pushed by
the hub's position and by its chain neighbours, so spatial edges carry information.

Targets are the next step's node features: the predictor does one-step forecasting, open loop.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .actions import check_parts, check_values, part_checks
from .core import EpisodeState, STGraphTask
from .entry import check_episode_limit, pop_episode_limit, refuse_vector_render
from .render import RENDER_MODES, PictureEnv
from .stgraph import NodeType, STGraph
from .batches import STSequence

__all__ = ["synthetic_graph", "generate_coupled_sequences", "SyntheticCoupledTask", "make_synthetic_env",
           "make_synthetic_vector_env"]


_sum = np.add.reduce
_subtract = np.subtract
_F32 = np.dtype(np.float32)


def synthetic_graph(leaves: int = 3) -> STGraph:
    if leaves < 1:
        raise ValueError(f"leaves must be >= 1, got {leaves}")
    nodes = {"hub": "hub", **{f"leaf{i}": "leaf" for i in range(leaves)}}
    spatial = [("hub", f"leaf{i}") for i in range(leaves)] + [(f"leaf{i}", f"leaf{i + 1}") for i in range(leaves - 1)]
    temporal = [(n, n) for n in nodes]
    return STGraph(
        [NodeType("hub", 2, output=2), NodeType("leaf", 2, output=2)], nodes, spatial, temporal
    )


def generate_coupled_sequences(
    graph: STGraph, count: int, length: int, seed: int, noise: float = 0.01
) -> list[STSequence]:
    """``count`` sequences of ``length`` steps from the coupled oscillators (deterministic given ``seed``)."""
    rng = np.random.default_rng(seed)
    hubs = graph.nodes_of_type("hub")
    leaves = graph.nodes_of_type("leaf")
    n_leaf = len(leaves)
    out = []
    for k in range(count):
        omega_h = rng.uniform(0.15, 0.35)
        omega_l = rng.uniform(0.2, 0.5, size=n_leaf)
        h = rng.normal(size=2)
        z = rng.normal(size=(n_leaf, 2))
        obs_h, obs_l = [], []
        for t in range(length + 1):
            obs_h.append([h[0], np.tanh(h[1])])
            obs_l.append(np.stack([z[:, 0], np.tanh(z[:, 1])], axis=1))
            c, s = np.cos(omega_h), np.sin(omega_h)
            h = 0.995 * np.array([c * h[0] - s * h[1], s * h[0] + c * h[1]]) + noise * rng.normal(size=2)
            neigh = np.zeros(n_leaf)
            if n_leaf > 1:
                neigh[1:] += z[:-1, 0]
                neigh[:-1] += z[1:, 0]
            cl, sl = np.cos(omega_l), np.sin(omega_l)
            z = np.stack([cl * z[:, 0] - sl * z[:, 1], sl * z[:, 0] + cl * z[:, 1]], axis=1) * 0.97
            z[:, 1] += 0.3 * obs_h[-1][0] + 0.1 * neigh
            z += noise * rng.normal(size=z.shape)
        xh = np.asarray(obs_h, dtype=np.float32)[:, None, :].repeat(len(hubs), axis=1)
        xl = np.asarray(obs_l, dtype=np.float32)
        nodes = {"hub": xh[:-1], "leaf": xl[:-1]}
        targets = {"hub": xh[1:], "leaf": xl[1:]}
        nm, em = graph.empty_masks()
        out.append(STSequence(nodes, graph.default_edge_features(nodes), nm, em, targets, {"id": f"coupled-{seed}-{k}"}))
    return out


class SyntheticCoupledTask(STGraphTask):
    """One-step forecasting of the coupled oscillators; reward = negative MSE of the prediction.

    ``action_format``: "dict" (``node:hub``, ``node:leaf`` Boxes) or "flat" (one Box, hub then leaves; its bounds
    are the targets' range, for stable-baselines3: a finite prediction outside them is scored, as the mocap env
    scores it). The action is checked (:func:`~srnn_envs.actions.check_values`): the space's keys and shapes,
    finite numbers. Every episode is one sequence of ``length`` steps (``spec.max_episode_steps`` is the
    registered default's, 40). ``render_mode="rgb_array"``: the observed node features and the last prediction
    beside its target (:func:`~srnn_envs.render.graph_step_picture`).
    """

    metadata: dict[str, Any] = {"render_modes": RENDER_MODES, "render_fps": 4}
    reward_checks_finite = True  # check_action leaves finiteness to the default reward

    def __init__(
        self, leaves: int = 3, sequences: int = 64, length: int = 40, seed: int = 0, action_format: str = "dict"
    ) -> None:
        graph = synthetic_graph(leaves)
        super().__init__(graph, generate_coupled_sequences(graph, sequences, length, seed), source="synthetic-coupled",
                         action_format=action_format)
        self.episode_length = int(length)
        self._checks = part_checks(self.action_parts(), self._flat_layout, "the next step's features per node type")
        # step_one's fused path: a Dict action, every scored type a regression with every node present (the
        # default reward's one reduction per type), and none of the hooks it stands for overridden by a subclass
        hooks = ("check_action", "reward_and_info", "targets", "on_step", "observe", "step_batch")
        self._fused = (self._flat_layout is None and all(not c and m is None for _, _, c, _, m, *_ in self._scored)
                       and all(getattr(type(self), h) is getattr(SyntheticCoupledTask, h) for h in hooks))
        # per scored type in the reward's order, what step_one checks and scores in one pass: (action key, shape,
        # type, count, score key, target key); fused only when these are exactly the space's keys
        shapes = {key: shape for key, _, shape, _ in self._checks.entries}
        self._fused_entries = tuple((key, shapes.get(key), name, count, score_key, target_key)
                                    for key, name, _, _, _, count, score_key, target_key in self._scored)
        self._fused = self._fused and len(shapes) == len(self._fused_entries) and all(
            e[1] is not None for e in self._fused_entries)
        # two float32 types whose squared errors fit one (2, K) block, K the larger size, the other's row padded
        # with zeros only when it has at most 2 entries: the block's one row-wise sum then gives each row the bits
        # of its type's own sum (a padded row of <= 2 entries: adding zeros in any order is exact; a full row: the
        # same reduction over K contiguous entries); None: one sum per type
        sizes = [math.prod(shape) for _, shape, *_ in self._fused_entries] if self._fused else []
        self._block_sizes = tuple(sizes) if (
            len(sizes) == 2 and all(n == max(sizes) or n <= 2 for n in sizes)
            and all(self._target_rows[name].dtype == np.float32 for _, _, name, *_ in self._fused_entries)) else None
        self._block: tuple[np.ndarray, tuple[np.ndarray, ...]] | None = None

    def _sum_block(self) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        """A new (2, K) float32 scratch block of step_one's squared errors (zeros past each row's size) and per
        type its row's (N, F) view; step_one builds it on first use and again in a copy (a deep copy or pickle
        unlinks the views from the block)."""
        block = np.zeros((2, max(self._block_sizes)), np.float32)
        self._block = block, tuple(block[i, :n].reshape(shape) for i, (n, (_, shape, *_)) in
                                   enumerate(zip(self._block_sizes, self._fused_entries)))
        return self._block

    def check_action(self, action: Mapping[str, np.ndarray], batch: int) -> Mapping[str, np.ndarray]:
        # finiteness: the default reward's squared errors cover every entry (reward_checks_finite)
        check_parts(action, self._checks, finite=False)
        return action

    def step_one(self, state: EpisodeState, action: Any) -> tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]:
        """The single env's step in one frame: the check of :meth:`check_action` and the default reward's
        squared errors on the action's (N, F) entries as given, the clock and the episode copy's next observation,
        without the batched action dict; the values (bit for bit: the same float32 subtraction, square and
        reduction per type, float32 parts of both types in one block: ``_block_sizes``) and types of the batched path (:meth:`~srnn_envs.core.STGraphTask.step_one`), which
        takes any other action (to word its error) and every step of a subclass that overrides a hook of the
        step."""
        ep = state.episode
        entries = self._fused_entries
        # the space's keys: as many, each present (get: None is no array)
        if type(action) is not dict or ep is None or not self._fused or len(action) != len(entries):
            return super().step_one(state, action)
        t = state.t.item()
        # step_target_rows(t) inlined (slot 0's, as the batched path unbatches them): the final step's are copies
        targets = ep.target_rows[t] if t < ep.length - 1 else ep.step_target_rows(t)
        reward: float | None = None  # None: not yet scored
        info: dict[str, Any] = {}
        if self._block_sizes is not None:  # float32 parts: the squared errors in the block, one square, one sum
            block, outs = self._block if self._block is not None and self._block[1][0].base is self._block[0] \
                else self._sum_block()
            for (key, shape, name, _, score_key, target_key), out in zip(entries, outs):
                a = action.get(key)
                if type(a) is not np.ndarray or a.shape != shape or a.dtype != _F32:
                    info.clear()  # nothing changed but the scratch block: the per-type pass below
                    break
                y = targets[name]
                _subtract(a, y, out=out)
                info[score_key] = None  # the info's order: each type's score, then its target
                info[target_key] = y
            else:
                block *= block  # np.square's bits
                reward = 0.0
                # each row's float32 sum as a Python float (exact: tolist is cheaper than iterating scalars),
                # divided by the float32 count: a float32 scalar, as the per-type division
                for (_, _, _, count, score_key, _), total in zip(entries, _sum(block, 1).tolist()):
                    mse = total / count
                    reward -= float(mse)
                    info[score_key] = mse
        if reward is None:
            reward = 0.0
            # one pass checks and scores each part; nothing is changed before every part passed, so a part that
            # does not goes the batched way, which words its error
            for key, shape, name, count, score_key, target_key in entries:
                a = action.get(key)
                if type(a) is not np.ndarray or a.shape != shape or a.dtype.kind not in "fiu":
                    return super().step_one(state, action)
                y = targets[name]
                d = a - y
                d *= d  # np.square's bits
                mse = _sum(d, None) / count  # a contiguous array: the same pairwise sum as over its ravel
                reward -= float(mse)
                info[score_key] = mse
                info[target_key] = y
        if not math.isfinite(reward):  # as the default reward: a non-finite entry is an error naming it
            for key, (name, shape) in self._value_entries.items():
                check_values(name, action[key][None], shape)
        info["t"] = t
        state.t[0] = t + 1
        return ep.steps[t + 1], reward, t + 1 >= ep.length, info  # row length after the final step: the last row


def make_synthetic_env(render_mode: str | None = None, **kwargs: Any) -> PictureEnv:
    """Entry point of ``srnn/SyntheticCoupled-v0`` (``gymnasium.make("srnn_envs:srnn/SyntheticCoupled-v0")``);
    kwargs go to :class:`SyntheticCoupledTask`."""
    return PictureEnv(SyntheticCoupledTask(**kwargs), render_mode=render_mode)


def make_synthetic_vector_env(num_envs: int = 1, **kwargs: Any):
    """Vector entry point: ``gymnasium.make_vec("srnn_envs:srnn/SyntheticCoupled-v0", num_envs=B,
    vectorization_mode="vector_entry_point")``."""
    from .vector import STGraphVectorEnv

    refuse_vector_render(kwargs)
    limit = pop_episode_limit(kwargs)
    task = SyntheticCoupledTask(**kwargs)
    check_episode_limit(limit, task.episode_length, "srnn/SyntheticCoupled-v0")
    return STGraphVectorEnv(task, num_envs)
