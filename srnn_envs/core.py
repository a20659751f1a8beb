"""The environment base: sequence-backed st-graph episodes, written once in batched form.

One episode is one sequence (or one window of a sequence) from a data source. At step t the observation holds the
st-graph features at t; the action is the predictor's output for that step (the prediction of ``targets[t]``); the
reward is the negative task loss; ``info`` carries the target and the step's metric terms.

The episode logic lives in :class:`STGraphTask`, which works on a batch of B episode slots at once with numpy
fancy indexing. :class:`STGraphEnv` is a task with B = 1 behind the ``gymnasium.Env`` API, and
:class:`srnn_envs.vector.STGraphVectorEnv` is the same task with B slots behind ``gymnasium.vector.VectorEnv``, so
the single and the batched env cannot drift apart. A task module subclasses :class:`STGraphTask` and overrides the
hooks it needs (episode sampling, action space, reward, closed-loop observations).

Observation keys (a ``spaces.Dict`` of fixed-shape spaces, which vector envs and stable-baselines3 accept):
``"node:<type>"`` (N_type, F_type), ``"edge:<edge type>"`` (E_type, F_edge), ``"node_mask:<type>"`` (N_type,) and
``"edge_mask:<edge type>"`` (E_type,), masks as ``MultiBinary``. Padded nodes and edges are zeros with mask 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .stgraph import STGraph, STGraphError, STSequence, obs_key

__all__ = ["graph_observation_space", "SequenceBank", "EpisodeState", "STGraphTask", "STGraphEnv", "obs_key", "batch_action", "ARRAY_ACTION_KEY"]


def graph_observation_space(graph: STGraph) -> spaces.Dict:
    """The observation space of an st-graph: per node type ``node:<type>`` Box (N, F) and ``node_mask:<type>``
    MultiBinary (N); per edge type ``edge:<type>`` Box (E, F) and ``edge_mask:<type>`` MultiBinary (E)."""
    d: dict[str, spaces.Space] = {}
    for t in graph.node_types:
        n = len(graph.nodes_of_type(t.name))
        d[obs_key("node", t.name)] = spaces.Box(-np.inf, np.inf, (n, t.features), np.float32)
        d[obs_key("node_mask", t.name)] = spaces.MultiBinary(n)
    for e in graph.edge_types:
        m = len(graph.edges_of_type(e.name))
        d[obs_key("edge", e.name)] = spaces.Box(-np.inf, np.inf, (m, e.features), np.float32)
        d[obs_key("edge_mask", e.name)] = spaces.MultiBinary(m)
    return spaces.Dict(d)


class SequenceBank:
    """All sequences of a source padded to a common length: arrays (S, T_max, ...), masks (S, ...).

    Edges are stored only when the sequences carry them; a closed-loop task derives them from node features.
    """

    def __init__(self, graph: STGraph, sequences: Sequence[STSequence], source: str = "source") -> None:
        if len(sequences) == 0:
            raise STGraphError(f"{source}: the data source holds no sequence")
        for i, s in enumerate(sequences):
            s.check(graph, source=f"{source}: sequence {i}")
        self.graph = graph
        self.lengths = np.array([s.length for s in sequences], dtype=np.int64)
        T = int(self.lengths.max())
        S = len(sequences)

        def pad(key_arrays: list[np.ndarray], dtype: Any) -> np.ndarray:
            first = key_arrays[0]
            out = np.zeros((S, T) + first.shape[1:], dtype=dtype)
            for i, a in enumerate(key_arrays):
                out[i, : a.shape[0]] = a
            return out

        self.nodes = {k: pad([s.nodes[k] for s in sequences], np.float32) for k in sequences[0].nodes}
        self.edges = {k: pad([s.edges[k] for s in sequences], np.float32) for k in sequences[0].edges}
        self.targets = {
            k: pad([s.targets[k] for s in sequences], sequences[0].targets[k].dtype) for k in sequences[0].targets
        }
        self.node_mask = {k: np.stack([s.node_mask[k] for s in sequences]).astype(bool) for k in sequences[0].node_mask}
        self.edge_mask = {k: np.stack([s.edge_mask[k] for s in sequences]).astype(bool) for k in sequences[0].edge_mask}
        self.meta = [dict(s.meta) for s in sequences]

    def __len__(self) -> int:
        return int(self.lengths.shape[0])


@dataclass
class EpisodeState:
    """Per-slot episode bookkeeping, arrays of shape (B,)."""

    seq: np.ndarray  # index into the bank
    start: np.ndarray  # first time index of the episode in its sequence
    length: np.ndarray  # number of steps of the episode
    t: np.ndarray  # steps taken so far

    @classmethod
    def empty(cls, batch: int) -> "EpisodeState":
        z = np.zeros(batch, dtype=np.int64)
        return cls(z.copy(), z.copy(), np.ones(batch, dtype=np.int64), z.copy())


class STGraphTask:
    """Batched episode logic over a :class:`SequenceBank`. Subclass it for a task.

    Hooks a task may override: :meth:`sample_episode`, :meth:`build_action_space`, :meth:`reward_and_info`,
    :meth:`node_features` (closed-loop tasks), :meth:`on_reset`, :meth:`on_step`.
    """

    #: gymnasium metadata of the envs built on this task
    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, graph: STGraph, sequences: Sequence[STSequence], source: str = "source") -> None:
        self.graph = graph
        self.bank = SequenceBank(graph, sequences, source=source)
        self.observation_space = self.build_observation_space()
        self.action_space = self.build_action_space()

    # ------------------------------------------------------------------ spaces
    def build_observation_space(self) -> spaces.Dict:
        return graph_observation_space(self.graph)

    def build_action_space(self) -> spaces.Space:
        """Default: for each node type with an output, ``"node:<type>"`` -> Box (N, output) for regression,
        MultiDiscrete of N labels for classification."""
        g = self.graph
        d: dict[str, spaces.Space] = {}
        for t in g.node_types:
            n = len(g.nodes_of_type(t.name))
            if t.is_classification:
                d[obs_key("node", t.name)] = spaces.MultiDiscrete(np.full(n, t.classes, dtype=np.int64))
            elif t.output_size:
                d[obs_key("node", t.name)] = spaces.Box(-np.inf, np.inf, (n, t.output_size), np.float32)
        return spaces.Dict(d)

    # ------------------------------------------------------------------ hooks
    def sample_episode(self, rng: np.random.Generator, options: Mapping[str, Any] | None) -> tuple[int, int, int]:
        """(sequence index, start, length) of a new episode. Default: a uniformly drawn whole sequence.

        ``options={"sequence": i}`` picks sequence i.
        """
        if options and "sequence" in options:
            i = int(options["sequence"])
            if not 0 <= i < len(self.bank):
                raise ValueError(f"reset option 'sequence'={i} out of range [0, {len(self.bank)})")
        else:
            i = int(rng.integers(len(self.bank)))
        return i, 0, int(self.bank.lengths[i])

    def on_reset(self, state: EpisodeState, slots: np.ndarray) -> None:
        """Called after ``slots`` start new episodes (closed-loop tasks reset their buffers here)."""

    def on_step(self, state: EpisodeState, action: Mapping[str, np.ndarray]) -> None:
        """Called with the (batched) action before the clock advances."""

    def node_features(self, state: EpisodeState) -> dict[str, np.ndarray]:
        """Node features at the current step, (B, N, F) per node type. Default: read from the bank."""
        idx = state.start + np.minimum(state.t, state.length - 1)
        return {k: v[state.seq, idx] for k, v in self.bank.nodes.items()}

    def edge_features(self, state: EpisodeState, nodes: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Edge features at the current step, (B, E, F) per edge type: from the bank when it has them."""
        idx = state.start + np.minimum(state.t, state.length - 1)
        return {k: v[state.seq, idx] for k, v in self.bank.edges.items()}

    def targets(self, state: EpisodeState) -> dict[str, np.ndarray]:
        idx = state.start + np.minimum(state.t, state.length - 1)
        return {k: v[state.seq, idx] for k, v in self.bank.targets.items()}

    def reward_and_info(
        self, state: EpisodeState, action: Mapping[str, np.ndarray], targets: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reward (B,) and info arrays (B, ...) for one step. Default: regression types add the negative masked
        mean squared error; classification types add the number of correct labels.
        """
        B = state.seq.shape[0]
        reward = np.zeros(B, dtype=np.float64)
        info: dict[str, np.ndarray] = {}
        for t in self.graph.node_types:
            if not t.output_size:
                continue
            key = obs_key("node", t.name)
            mask = self.bank.node_mask[t.name][state.seq]  # (B, N)
            a = np.asarray(action[key])
            y = targets[t.name]
            if t.is_classification:
                correct = ((a == y) & mask).sum(axis=1)
                reward += correct
                info[f"correct:{t.name}"] = correct
            else:
                se = ((a - y) ** 2).mean(axis=-1) * mask
                mse = se.sum(axis=1) / np.maximum(mask.sum(axis=1), 1)
                reward -= mse
                info[f"mse:{t.name}"] = mse
            info[f"target:{t.name}"] = y
        return reward, info

    # ------------------------------------------------------------------ batched core
    def reset_slots(
        self, state: EpisodeState, slots: np.ndarray, rng: np.random.Generator, options: Mapping[str, Any] | None
    ) -> None:
        for b in slots:
            seq, start, length = self.sample_episode(rng, options)
            if length < 1:
                raise STGraphError(f"episode of sequence {seq} has no step")
            state.seq[b], state.start[b], state.length[b], state.t[b] = seq, start, length, 0
        self.on_reset(state, np.asarray(slots))

    def observe(self, state: EpisodeState) -> dict[str, np.ndarray]:
        nodes = self.node_features(state)
        edges = self.edge_features(state, nodes)
        obs: dict[str, np.ndarray] = {}
        for t in self.graph.node_type_names:
            m = self.bank.node_mask[t][state.seq]
            obs[obs_key("node", t)] = (nodes[t] * m[..., None]).astype(np.float32)
            obs[obs_key("node_mask", t)] = m.astype(np.int8)
        for e in self.graph.edge_types:
            m = self.bank.edge_mask[e.name][state.seq]
            obs[obs_key("edge", e.name)] = (edges[e.name] * m[..., None]).astype(np.float32)
            obs[obs_key("edge_mask", e.name)] = m.astype(np.int8)
        return obs

    def step_batch(
        self, state: EpisodeState, action: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Score ``action`` against the current targets and advance every slot one step.

        Returns reward (B,), terminated (B,) and info arrays; the caller observes afterwards.
        """
        targets = self.targets(state)
        reward, info = self.reward_and_info(state, action, targets)
        info["t"] = state.t.copy()
        self.on_step(state, action)
        state.t += 1
        terminated = state.t >= state.length
        return reward, terminated, info

    def episode_meta(self, state: EpisodeState, b: int) -> dict[str, Any]:
        i = int(state.seq[b])
        return {"sequence": i, "start": int(state.start[b]), "length": int(state.length[b]), **self.bank.meta[i]}


def _unbatch(tree: Mapping[str, np.ndarray]) -> dict[str, Any]:
    return {k: (v[0].copy() if isinstance(v, np.ndarray) and v.ndim > 0 else v) for k, v in tree.items()}


#: key under which a task's hooks receive an action that is a plain array (a Box action space, not a Dict)
ARRAY_ACTION_KEY = "action"


def batch_action(action: Any, batched: bool = False) -> dict[str, np.ndarray]:
    """An env action -> the dict of (B, ...) arrays the task hooks read: a Dict action keeps its keys, an array
    action (Box, Discrete, ...) is passed under :data:`ARRAY_ACTION_KEY`. ``batched``: the action already has B."""
    if isinstance(action, Mapping):
        return {k: np.asarray(v) if batched else np.asarray(v)[None] for k, v in action.items()}
    if isinstance(action, (np.ndarray, list, tuple, int, float, np.number)):
        a = np.asarray(action)
        return {ARRAY_ACTION_KEY: a if batched else a[None]}
    raise TypeError(f"action must be a dict keyed like the action space or an array, got {type(action).__name__}")


class STGraphEnv(gym.Env):
    """A sequence-backed st-graph environment: one episode is one sequence of a task.

    ## Description
    Wraps an :class:`STGraphTask`. Each step shows the st-graph features of one time step of the sequence; the
    agent predicts the step's targets (the next frame, the labels, ...).

    ## Observation Space
    ``spaces.Dict`` of node features, edge features and masks per type (see the module docstring).

    ## Action Space
    The task's: by default ``"node:<type>"`` -> Box (N, output) or MultiDiscrete labels per node type with an output.

    ## Rewards
    The negative task loss of the step (the task's :meth:`STGraphTask.reward_and_info`).

    ## Episode End
    Terminates after the episode's last step; never truncates (the sequence has a fixed length).

    ## Arguments
    ``task``: the :class:`STGraphTask` to play.

    ## Version History
    * v0: initial version
    """

    def __init__(self, task: STGraphTask, render_mode: str | None = None) -> None:
        self.task = task
        self.metadata = dict(task.metadata)
        if render_mode is not None and render_mode not in self.metadata.get("render_modes", []):
            raise ValueError(f"render_mode {render_mode!r} is not supported; choose from {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.observation_space = task.observation_space
        self.action_space = task.action_space
        self._state = EpisodeState.empty(1)
        self._needs_reset = True

    @property
    def stgraph(self) -> STGraph:
        return self.task.graph

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.task.reset_slots(self._state, np.array([0]), self.np_random, options)
        self._needs_reset = False
        obs = _unbatch(self.task.observe(self._state))
        return obs, self.task.episode_meta(self._state, 0)

    def step(self, action: Any):
        if self._needs_reset:
            raise RuntimeError("step() called before reset() or after the episode ended; call reset() first")
        reward, terminated, info = self.task.step_batch(self._state, batch_action(action))
        done = bool(terminated[0])
        self._needs_reset = done
        obs = _unbatch(self.task.observe(self._state))
        info_out = _unbatch(info)
        info_out["t"] = int(info["t"][0])
        return obs, float(reward[0]), done, False, info_out

    def render(self):
        return None
