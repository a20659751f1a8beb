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

Actions: ``action_format="dict"`` (the default of the Dict-action tasks) takes one entry per output key;
``action_format="flat"`` takes the same values as one flat ``Box`` (regression outputs) or one ``MultiDiscrete``
(label outputs), the keys' values raveled one after the other in the task's output order (:meth:`STGraphTask.
action_parts`), which is what stable-baselines3's algorithms accept; a task with both kinds takes one ``Box`` with
a score per class for each label (:func:`flat_action_space`).

Speed: what depends only on the sequences (masked features, masks, targets, per-sequence mask counts) is laid out
once at construction in tables with one row per (sequence, step), so a step gathers one row per key. Every call
returns arrays that no other call's share (Gymnasium's ``check_env`` rejects observations that share memory
between calls) and that the env never writes while anyone can reach them: the vector env gathers fresh rows; the
single env (one slot) copies its episode's rows at reset (:class:`EpisodeTables`: into the previous episode's
arrays when nothing outside holds any of them) and hands out a prebuilt dict of row views per step, so a step
copies nothing and builds no view (a closed loop writes its one gather into the step's row); a task whose rows
are large (``borrow_rows``: activity) hands out read-only views of its own tables instead, copying nothing but
the reset's observation (:class:`BorrowedEpisode`: the same read-only memory when a sequence is replayed). The
single env's state is marked (``EpisodeState.single``) so that the step's bookkeeping and the hooks can return
slot 0's values as Python or numpy scalars instead of one-entry arrays, and its step is one hook,
:meth:`STGraphTask.step_one`, that a task may fuse into one frame on the action as given, with the batched
path's values bit for bit (``benchmarks/env_step.py``).
"""

from __future__ import annotations

import itertools
import math
import sys
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .actions import check_values, entry_name
from .stgraph import STGraph, STGraphError, STSequence, batch_sequences, obs_key

__all__ = [
    "graph_observation_space", "flat_action_space", "SequenceBank", "EpisodeState", "STGraphTask", "STGraphEnv",
    "obs_key", "batch_action", "ARRAY_ACTION_KEY", "ACTION_FORMATS", "concat_feature_index", "fresh",
]

#: ``"dict"``: one action entry per output key; ``"flat"``: one flat Box / MultiDiscrete (see the module docstring)
ACTION_FORMATS = ("dict", "flat")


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


def flat_action_space(
    parts: Sequence[tuple[str, spaces.Space]]
) -> tuple[spaces.Space, list[tuple[str, tuple[int, ...], int, int, int | None]]]:
    """One flat space for ordered per-key action spaces, and its layout ``(key, shape, start, stop, classes)``.

    Every part a ``Box``: a ``Box`` of the raveled bounds (regression outputs); every part a ``MultiDiscrete``: a
    ``MultiDiscrete`` of the raveled class counts (labels). Mixed parts (a graph with regression and labelled node
    types): one ``Box``, where each label of a ``MultiDiscrete`` part is given as one score in [0, 1] per class
    (``classes`` in the layout; the label is the argmax, the first on ties).
    """
    if not parts:
        raise STGraphError("action_format='flat': the task has no output to act on")
    labels = all(isinstance(sp, spaces.MultiDiscrete) for _, sp in parts)
    if not all(isinstance(sp, (spaces.Box, spaces.MultiDiscrete)) for _, sp in parts):
        raise STGraphError(f"action_format='flat': parts must be Box or MultiDiscrete, got {[type(sp).__name__ for _, sp in parts]}")
    layout, low, high, start = [], [], [], 0
    for key, sp in parts:
        classes = None
        size = int(np.prod(sp.shape))
        if isinstance(sp, spaces.MultiDiscrete) and not labels:
            classes = int(sp.nvec.flat[0])
            if not (sp.nvec == classes).all():
                raise STGraphError(f"action_format='flat': {key!r} mixes class counts {sorted(set(sp.nvec.flat))}")
            size *= classes
            low.append(np.zeros(size, np.float32))
            high.append(np.ones(size, np.float32))
        elif isinstance(sp, spaces.Box):
            low.append(np.ravel(sp.low))
            high.append(np.ravel(sp.high))
        layout.append((key, tuple(sp.shape), start, start + size, classes))
        start += size
    if labels:
        return spaces.MultiDiscrete(np.concatenate([np.ravel(sp.nvec) for _, sp in parts])), layout
    dtype = np.result_type(*[sp.dtype for _, sp in parts if isinstance(sp, spaces.Box)])  # at least one Box here
    return spaces.Box(np.concatenate(low), np.concatenate(high), (start,), dtype), layout


def fresh(table: np.ndarray, index: slice | np.ndarray) -> np.ndarray:
    """``table[index]`` as a new array (fancy indexing copies already; a slice is a view, copied here)."""
    out = table[index]
    return out.copy() if isinstance(index, slice) else out


def concat_feature_index(graph: STGraph, edges: bool = True) -> tuple[int, dict[str, np.ndarray]]:
    """Index arrays that build one step's node and edge features with one gather per observation key.

    The node features of one step flattened in graph order (node types in order, their nodes in order, then the
    features) are a vector of D values; ``src = [previous step | current step]`` is (2D,) (or (B, 2D)). Returns D
    and, per ``node:<type>`` and ``edge:<type>`` key, an int array of the key's shape ((N, F) or (E, F_edge)) with
    ``src[..., index]`` equal to the key's features: the current step's node features, and
    :meth:`STGraph.default_edge_features` (a temporal edge's first end from the previous step), which builds the
    index itself from the positions (and raises as it does for an edge type that is not a concatenation).
    ``edges=False``: the node keys only.
    """
    sizes = [len(graph.nodes_of_type(t.name)) * t.features for t in graph.node_types]
    D = int(sum(sizes))
    if 2 * D > 2**24:  # positions travel as float32 through default_edge_features
        raise STGraphError(f"concat_feature_index: {D} node features per step is more than float32 indexes exactly")
    current, start = {}, D
    for t, size in zip(graph.node_types, sizes):
        current[t.name] = np.arange(start, start + size, dtype=np.float32).reshape(size // t.features, t.features)
        start += size
    previous = {k: v - D for k, v in current.items()}
    index = {obs_key("node", k): v.astype(np.int64) for k, v in current.items()}
    for e, v in (graph.default_edge_features(current, previous) if edges else {}).items():
        index[obs_key("edge", e)] = v.astype(np.int64)
    return D, index


class SequenceBank:
    """All sequences of a source padded to a common length: arrays (S, T_max, ...), masks (S, ...), built by the one
    batch builder (:func:`srnn_envs.stgraph.batch_sequences`, so padding past a sequence's end is its: features 0,
    integer targets -1, float targets 0).

    Edges are stored only when the sequences carry them; a closed-loop task derives them from node features.
    """

    def __init__(self, graph: STGraph, sequences: Sequence[STSequence], source: str = "source") -> None:
        if len(sequences) == 0:
            raise STGraphError(f"{source}: the data source holds no sequence")
        for i, s in enumerate(sequences):
            s.check(graph, source=f"{source}: sequence {i}")
        self.graph = graph
        self.lengths = np.array([s.length for s in sequences], dtype=np.int64)
        # the one batch builder, time-major (T, S, ...); the bank keeps sequence-major rows (S, T, ...)
        batch = batch_sequences(sequences, pad=True)

        def rows(part: str) -> dict[str, np.ndarray]:
            return {k: np.ascontiguousarray(v.swapaxes(0, 1)) for k, v in batch[part].items()}

        self.nodes = rows("nodes")
        self.edges = rows("edges")
        self.targets = rows("targets")
        self.node_mask = batch["node_mask"]
        self.edge_mask = batch["edge_mask"]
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
    #: a closed-loop task's (B, 2D) float32 [previous | current] node features (:meth:`STGraphTask.closed_loop`)
    loop: np.ndarray | None = None
    #: one slot's episode (B = 1, open loop): its observation and target rows, copied once at reset
    episode: "EpisodeTables | BorrowedEpisode | None" = None
    #: the state of a single env (:class:`STGraphEnv`, B = 1): :meth:`STGraphTask.step_batch` and the hooks may
    #: return slot 0's values (``t``, termination, reward, info) without the batch axis, as the env hands them out
    single: bool = False

    @classmethod
    def empty(cls, batch: int) -> "EpisodeState":
        z = np.zeros(batch, dtype=np.int64)
        return cls(z.copy(), z.copy(), np.ones(batch, dtype=np.int64), z.copy())


class EpisodeTables:
    """The rows of one slot's episode, copied out of the task's tables when it starts (B = 1, open loop).

    ``obs``: per observation key in the space's order a (C + 1, ...) array, row t the observation after t steps;
    ``targets``: per target key a (C, 1, ...) array, row t the targets of step t. C (``capacity``) is the length
    of the episode they were built for, or more (``capacity``: an outgrown copy's rows doubled, at most the task's
    longest sequence); an episode refilled into them uses its first ``length`` observation rows, and row
    ``length`` holds the last one again, copied at refill (the observation shown after the final step: its own
    memory, not the step before's), and its first ``length`` target rows.
    ``steps[t]`` / ``target_rows[t]`` are the dicts of row-t views, built once (the targets without the slot
    axis, (...) per key, what a fused single step hands out; :meth:`step_targets` gives them with it, (1, ...),
    as views made on the call, for the batched path). A step hands out those views:
    memory that no other step's arrays share (each row is handed out once; the final step's targets are copies)
    and that the env never writes while anyone can still reach it, so a returned observation stays as it was, as
    a fresh copy would. A per-sequence entry (a mask) is repeated to C + 1 rows, so that every step's array is its
    own memory too.

    Recycling: the next episode refills these arrays and reuses the dicts (:meth:`refill`) only when it fits and
    nothing outside holds any of them, which CPython's reference counts tell exactly (:meth:`reusable`: every
    array it owns, every view and every dict at the count it had when built; any view a user makes of an
    observation holds the array it owns). Otherwise the episode gets new arrays and the old ones stay as the user
    holds them. Building the views costs about what the steps that use them would, so a recycled episode's steps
    cost no view at all (``benchmarks/env_step.py``).
    """

    def __init__(self, task: "STGraphTask", state: "EpisodeState", capacity: int = 0) -> None:
        self.capacity = max(int(state.length[0]), capacity)
        self._task = task
        self._build(task, self.capacity)
        self.length = 0
        self.refill(task, state)
        self._counts = self._built_counts()  # here no local name holds an array: the counts of the object alone

    # a copy (copy.deepcopy, pickle) would turn every view into an array of its own, unlinked from the arrays a
    # refill writes: the state is the owned arrays, and the views and dicts are built again over their copies
    def __getstate__(self) -> dict[str, Any]:
        return {"task": self._task, "capacity": self.capacity, "length": self.length, "shown": self.shown,
                "first_row": self.first_row, "owned": self._owned}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._task, self.capacity, self.length, self.shown = state["task"], state["capacity"], state["length"], state["shown"]
        self.first_row = state["first_row"]
        self._build(self._task, self.capacity)
        self._fill(state["owned"])
        self._counts = self._built_counts()

    def _fill(self, owned: Sequence[np.ndarray]) -> None:
        for mine, theirs in zip(self._owned, owned):
            mine[...] = theirs

    def _build(self, task: "STGraphTask", C: int) -> None:
        #: the arrays this episode copy owns: the feature block, the repeated per-sequence tables, the targets, and
        #: for a closed-loop task the block its buffer's gathers are written into (row t at step t)
        rows = C + 1  # the episode's observations and the last one again (shown after the final step)
        self.block = np.empty((rows, task._feature_rows.shape[1]), np.float32)
        loop = task._loop
        gathered = loop is not None and loop.gather_index is not None
        self.loop_block = np.empty((rows, loop.gather_index.size), np.float32) if gathered else None
        self.obs: list[tuple[str, np.ndarray | None]] = []  # None: a key built every step (given edges)
        #: a closed loop's keys built every step, ``(key, loop index, table, given)``
        self.dynamic: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []
        # the per-sequence tables (masks) side by side, one (C, W) array per dtype and its (S, W) table: a refill
        # repeats each in one assignment
        joined, where = task._per_sequence_tables()
        self._repeated: list[tuple[np.ndarray, np.ndarray]] = [(np.empty((rows,) + t.shape[1:], t.dtype), t)
                                                              for t in joined.values()]
        repeated = dict(zip(joined, (a for a, _ in self._repeated)))
        spans = {k: span for k, span, _, _ in task._spans}
        layout = loop.layout if loop is not None else [(k, None, table, by_row, None) for k, table, by_row in task._layout]
        for k, index, table, by_row, given in layout:
            if index is not None and given is None:  # gathered from the closed loop's buffer
                a, b, shape = loop.spans[k]
                self.obs.append((k, self.loop_block[:, a:b].reshape((rows,) + shape)))
            elif index is not None:
                self.obs.append((k, None))
                self.dynamic.append((k, index, table, given))
            elif by_row:
                if spans[k] is None:  # every by-row table is in the feature block; this one the sequences do not carry
                    raise STGraphError(f"{k!r}: the sequences carry no such features (only a closed-loop task rebuilds them)")
                a, b, shape = spans[k]
                self.obs.append((k, self.block[:, a:b].reshape((rows,) + shape)))
            else:  # a per-sequence table (a mask), its columns of the repeated block of its dtype
                dtype, a, b, shape = where[k]
                self.obs.append((k, repeated[dtype][:, a:b].reshape((rows,) + shape)))
        self.targets = {k: np.empty((C, 1) + v.shape[1:], v.dtype) for k, v in task._target_rows.items()}
        self.steps = [{k: None if v is None else v[t] for k, v in self.obs} for t in range(rows)]
        self.target_rows = [{k: v[t, 0] for k, v in self.targets.items()} for t in range(C)] + [{}]
        self._owned = [self.block, *(a for a, _ in self._repeated), *self.targets.values()]
        if self.loop_block is not None:
            self._owned.append(self.loop_block)
        # row by row (row t's observation views, then its target views), so that the rows of one episode are a
        # prefix: ``_row_ends[n]`` views belong to rows < n (row C has no targets: an empty dict)
        self._views = [v for t in range(rows) for d in (self.steps[t], self.target_rows[t]) for v in d.values()
                       if v is not None]
        self._row_ends = [0, *itertools.accumulate(
            sum(v is not None for v in self.steps[t].values()) + len(self.target_rows[t]) for t in range(rows))]

    def refill(self, task: "STGraphTask", state: "EpisodeState") -> None:
        """Copy slot 0's episode in: its rows of every by-row table (the feature keys in one block), a
        per-sequence table's row repeated."""
        L, s = state.length.item(0), state.seq.item(0)
        r0 = s * task._steps_per_row + state.start.item(0)
        self.block[:L] = task._feature_rows[r0 : r0 + L]
        self.block[L] = self.block[L - 1]  # the observation after the final step: the last row, its own memory
        for a, table in self._repeated:
            a[: L + 1] = table[s]
        for k, v in self.targets.items():
            v[:L, 0] = task._target_rows[k][r0 : r0 + L]
        self.length = L
        self.first_row = r0  # the task's row of the episode's first step (its rows are first_row + t)
        self.shown = -1  # the last step whose closed-loop row is written

    def step_targets(self, t: int) -> dict[str, np.ndarray]:
        """Step t's targets (t < ``length``), (1, ...) per target key: views of row t made on the call (the
        batched path's; a fused step reads :meth:`step_target_rows`), or for the final step copies (its info is
        what a user holds over the next reset)."""
        if t < self.length - 1:  # views of the owned arrays: one a user holds holds the array (reusable says so)
            return {k: v[t] for k, v in self.targets.items()}
        return {k: v[t].copy() for k, v in self.targets.items()}

    def step_target_rows(self, t: int) -> dict[str, np.ndarray]:
        """:meth:`step_targets` without the slot axis, (...) per target key: the prebuilt dict of row-t views
        (``target_rows[t]``), or for the final step copies."""
        return self.target_rows[t] if t < self.length - 1 else {k: v[t, 0].copy() for k, v in self.targets.items()}

    def loop_row(self, t: int) -> np.ndarray:
        """Row t of the closed loop's gather block, for a fused step that writes step t's gather itself (then
        ``loop_observation(..., t, written=True)``)."""
        return self.loop_block[t]

    def loop_observation(self, task: "STGraphTask", state: "EpisodeState", t: int,
                         written: bool = False) -> dict[str, np.ndarray]:
        """Step t's observation of a closed-loop task (t <= ``length``; row ``length``: the observation after the
        final step): the buffer's gather written into row t
        of ``loop_block`` once (a second call at the same step shows the same row; ``written``: the caller wrote
        it into :meth:`loop_row` already), the dict of row-t views; a key built every step (given edges) in a
        copy of that dict."""
        if written:
            self.shown = t
        elif t != self.shown and self.loop_block is not None:
            # indices are in range by construction (no bounds buffering: "clip")
            np.take(state.loop[0], task._loop.gather_index, out=self.loop_block[t], mode="clip")
        self.shown = t
        if not self.dynamic:
            return self.steps[t]
        loop, src = task._loop, state.loop[0]
        obs = dict(self.steps[t])
        r, s = task.row(state, 0), state.seq.item()
        for key, index, table, given in self.dynamic:
            obs[key] = np.where(given[s], table[r], src[index])
        return obs

    def _built_counts(self) -> tuple[tuple[int, ...], list[int], list[int], list[int]]:
        """The reference counts as built: the owned arrays', and for every n the sums over rows < n of the views',
        the observation dicts' and the target dicts' (every count is at least the built one: equal sums, equal
        counts)."""
        count = sys.getrefcount
        return (tuple(map(count, self._owned)), [0, *itertools.accumulate(map(count, self._views))],
                [0, *itertools.accumulate(map(count, self.steps))],
                [0, *itertools.accumulate(map(count, self.target_rows))])

    def reusable(self, state: "EpisodeState") -> bool:
        """Whether slot 0's new episode fits (no longer than the capacity) and nothing outside this object holds
        any of its arrays or dicts (every count as when built)."""
        return state.length.item() <= self.capacity and self.free()

    def free(self) -> bool:
        """Whether nothing outside this object holds any of its arrays or dicts (every count as when built)."""
        # only the last episode's rows can be held: the episode before it found every row free (or they were
        # built), and a step hands out rows <= length alone (row length: the final observation; the final
        # targets are copies; the target views of row length, if any, were not handed out and count as built)
        owned, views, steps, targets = self._counts
        n, count = self.length + 1, sys.getrefcount
        return (tuple(map(count, self._owned)) == owned
                and sum(map(count, itertools.islice(self._views, self._row_ends[n]))) == views[self._row_ends[n]]
                and sum(map(count, itertools.islice(self.steps, n))) == steps[n]
                and sum(map(count, itertools.islice(self.target_rows, n))) == targets[n])


class BorrowedEpisode:
    """One slot's whole-sequence episode as read-only views of the task's tables, for a task that sets
    :attr:`STGraphTask.borrow_rows` (open loop, single env): nothing is copied at reset but the first observation.

    The interface of :class:`EpisodeTables` that a step reads: ``length``, ``steps[t]`` (the observation after t
    steps, t <= ``length``), ``target_rows[t]``, :meth:`step_targets` and :meth:`step_target_rows`. Row t's
    feature arrays are views of the task's feature table, its masks views of the sequence's masks repeated to ``length + 1`` rows (so every step's arrays are
    memory of their own within the episode), row ``length`` the last row again as a copy of its own; all of it is
    read-only, and the same memory again when the sequence is played again: neither the env nor a user can write
    into it (numpy refuses), so what a user keeps stays as it was. The first observation (the reset's) is a fresh,
    writable copy, as two resets to one sequence must not share memory (Gymnasium's ``check_env``). The views are
    built once per sequence (:meth:`STGraphTask.on_reset` keeps them); copies (``copy.deepcopy``, pickle) rebuild
    them over the copied task.
    """

    def __init__(self, task: "STGraphTask", seq: int) -> None:
        self._task, self.seq = task, seq
        L, T = task.bank.lengths.item(seq), task._steps_per_row
        r0 = seq * T
        # the feature rows are the task's (never written after construction: read-only from here on, so that no
        # view of them can be made writable), the last row again a copy; masks and targets are small: copies
        task._feature_rows.flags.writeable = False
        last = task._feature_rows[r0 + L - 1 : r0 + L].copy()
        joined, where = task._per_sequence_tables()
        masks = {dtype: np.repeat(table[seq : seq + 1], L + 1, axis=0) for dtype, table in joined.items()}
        targets = {k: v[r0 : r0 + L].copy() for k, v in task._target_rows.items()}
        for a in (last, *masks.values(), *targets.values()):
            a.flags.writeable = False
        self.length = L
        self._template: list[dict[str, np.ndarray]] = []
        for t in range(L + 1):
            row = {}
            for k, span, table, by_row in task._spans:
                if by_row:
                    a, b, shape = span
                    row[k] = (task._feature_rows[r0 + t] if t < L else last[0])[a:b].reshape(shape)
                else:
                    dtype, a, b, shape = where[k]
                    row[k] = masks[dtype][t, a:b].reshape(shape)
            self._template.append(row)
        self.target_steps = [{k: v[t : t + 1] for k, v in targets.items()} for t in range(L)]
        self.target_rows = [{k: v[t] for k, v in targets.items()} for t in range(L)]
        self.steps = self._template

    def __reduce__(self):
        return BorrowedEpisode, (self._task, self.seq)

    def start(self) -> "BorrowedEpisode":
        """A new episode of the sequence: ``steps[0]`` a fresh copy (the others are shared, read-only)."""
        self.steps = [{k: v.copy() for k, v in self._template[0].items()}, *self._template[1:]]
        return self

    def step_targets(self, t: int) -> dict[str, np.ndarray]:
        """Step t's targets (t < ``length``), (1, ...) read-only views per target key."""
        return self.target_steps[t]

    def step_target_rows(self, t: int) -> dict[str, np.ndarray]:
        """:meth:`step_targets` without the slot axis, (...) per target key (prebuilt read-only views)."""
        return self.target_rows[t]


class _BorrowedCache(dict):
    """A task's :class:`BorrowedEpisode` per sequence; copied or pickled empty (rebuilt over the copy)."""

    def __reduce__(self):
        return _BorrowedCache, ()


class STGraphTask:
    """Batched episode logic over a :class:`SequenceBank`. Subclass it for a task.

    Hooks a task may override: :meth:`sample_episode`, :meth:`action_parts` / :meth:`build_action_space`,
    :meth:`check_action`, :meth:`reward_and_info`, :meth:`observe`, :meth:`on_reset`, :meth:`on_step`. A
    closed-loop task (the observation shows the agent's own predictions after some seed frames) declares it with
    :meth:`closed_loop` and overrides nothing of the observation.

    ``action_format``: one of :data:`ACTION_FORMATS`.
    """

    #: gymnasium metadata of the envs built on this task
    metadata: dict[str, Any] = {"render_modes": []}
    #: per-slot list options of a vector reset (:meth:`slot_options`): list name -> the option each slot receives
    slot_option_lists: dict[str, str] = {"sequences": "sequence"}
    #: the default :meth:`reward_and_info` finishes the check of the regression actions (their finiteness: see
    #: there); a task sets it when its :meth:`check_action` leaves that out, which saves one reduction per entry
    reward_checks_finite: bool = False
    #: the single env plays whole sequences of an open-loop task as read-only views of the tables
    #: (:class:`BorrowedEpisode`) instead of a copy per episode (:class:`EpisodeTables`): a task with large
    #: observation rows sets it, where copying an episode's rows at every reset is most of the cost of a step
    borrow_rows: bool = False

    def __init__(
        self, graph: STGraph, sequences: Sequence[STSequence], source: str = "source", action_format: str = "dict"
    ) -> None:
        if action_format not in ACTION_FORMATS:
            raise ValueError(f"action_format must be one of {ACTION_FORMATS}, got {action_format!r}")
        self.graph = graph
        self.action_format = action_format
        self.bank = SequenceBank(graph, sequences, source=source)
        self._flat_layout: list[tuple[str, tuple[int, ...], int, int, int | None]] | None = None
        self.observation_space = self.build_observation_space()
        self.action_space = self.build_action_space()
        self._prepare_tables()

    def _prepare_tables(self) -> None:
        """Lay out what depends only on the sequences, once: per observation key a table with one row per
        (sequence, step) (features, masked) or per sequence (masks, int8), targets by row, and per scored node type
        its mask and its count of unmasked nodes."""
        bank, g = self.bank, self.graph
        S = len(bank)
        T = int(next(iter(bank.nodes.values())).shape[1])
        self._steps_per_row = T

        def rows(a: np.ndarray) -> np.ndarray:
            return a.reshape((S * T,) + a.shape[2:])

        def masked(x: np.ndarray, m: np.ndarray) -> np.ndarray:
            # x * mask as observe() computed it per step; an all-present mask changes nothing, so the bank is shared
            return rows(x) if m.all() else rows((x * m[:, None, :, None]).astype(np.float32))

        layout: list[tuple[str, np.ndarray | None, bool]] = []
        for t in g.node_type_names:
            m = bank.node_mask[t]
            layout.append((obs_key("node", t), masked(bank.nodes[t], m), True))
            layout.append((obs_key("node_mask", t), m.astype(np.int8), False))
        for e in g.edge_types:
            m = bank.edge_mask[e.name]
            table = masked(bank.edges[e.name], m) if e.name in bank.edges else None
            layout.append((obs_key("edge", e.name), table, True))
            layout.append((obs_key("edge_mask", e.name), m.astype(np.int8), False))
        # every by-row feature table side by side in one (S*T, W) float32 table, the layout's tables views of it:
        # a batched step gathers its rows in one np.take (one pass over the bytes; per-key gathers cost about 40 %
        # more at B = 128) and hands out views of that fresh block
        parts = [(k, table) for k, table, by_row in layout if by_row and table is not None]
        widths = np.cumsum([0] + [int(np.prod(table.shape[1:])) for _, table in parts])
        self._feature_rows = np.empty((S * T, int(widths[-1])), np.float32)
        views, spans = {}, {}
        for (k, table), a, b in zip(parts, widths[:-1], widths[1:]):
            self._feature_rows[:, a:b] = table.reshape(S * T, -1)
            views[k] = self._feature_rows[:, a:b].reshape(table.shape)  # a view: the last axis stays contiguous
            spans[k] = (int(a), int(b), table.shape[1:])
        #: (observation key, table, indexed by row (else by sequence)); a None table: edges the sequences do not
        #: carry, which only a closed-loop task can observe (it rebuilds them)
        self._layout = [(k, views.get(k, table), by_row) for k, table, by_row in layout]
        #: the layout with each feature key's (start, stop, per-slot shape) in _feature_rows (None for the others)
        self._spans = [(k, spans.get(k), table, by_row) for k, table, by_row in self._layout]
        self._loop: _ClosedLoop | None = None
        self._joined: tuple[dict, dict] | None = None  # _per_sequence_tables, built on first use
        self._borrowed = _BorrowedCache()  # borrow_rows: the BorrowedEpisode of each sequence played so far
        self._target_rows = {k: rows(v) for k, v in bank.targets.items()}
        # per scored node type: its mask (None when every node of every sequence is present) and the unmasked
        # nodes per sequence (at least 1), or with every node present the number of scored entries N * output
        self._scored = []
        for t in g.node_types:
            if not t.output_size:
                continue
            m = bank.node_mask[t.name]
            count = np.maximum(m.sum(axis=1), 1)
            full = bool(m.all())
            key = obs_key("node", t.name)
            # the count of a full type as a float32 scalar: a float32 sum divided by it is what the Python float
            # gives (an integer below 2**24 is exact), and a float64 one stays float64, at a scalar's cost
            self._scored.append((key, t.name, t.is_classification, t.output_size, None if full else m,
                                 np.float32(count[0] * t.output_size) if full else count,
                                 (f"correct:{t.name}" if t.is_classification else f"mse:{t.name}"), f"target:{t.name}"))
        at = {k: (a, b) for k, _, a, b, _ in self._flat_layout or ()}
        #: per regression action key: (how an error message names it, its shape per slot)
        self._value_entries = {k: (entry_name(k, at.get(k)), (len(g.nodes_of_type(name)), width))
                               for k, name, classification, width, *_ in self._scored if not classification}

    def _per_sequence_tables(self) -> tuple[dict[np.dtype, np.ndarray], dict[str, tuple[np.dtype, int, int, tuple[int, ...]]]]:
        """The observation's per-sequence tables (masks) side by side: per dtype one (S, W) table, and per key its
        (dtype, start, stop, per-slot shape) in it (built once, for :class:`EpisodeTables`)."""
        if self._joined is None:
            parts: dict[np.dtype, list[tuple[str, np.ndarray]]] = {}
            for k, table, by_row in self._layout:
                if not by_row:
                    parts.setdefault(table.dtype, []).append((k, table))
            joined, where, S = {}, {}, len(self.bank)
            for dtype, tables in parts.items():
                ends = np.cumsum([0] + [t[0].size for _, t in tables])
                joined[dtype] = np.concatenate([t.reshape(S, -1) for _, t in tables], axis=1)
                where.update((k, (dtype, int(a), int(b), t.shape[1:])) for (k, t), a, b in zip(tables, ends[:-1], ends[1:]))
            self._joined = joined, where
        return self._joined

    def rows(self, state: EpisodeState) -> np.ndarray:
        """(B,) row of every slot's current step in the tables (sequence * T_max + time index)."""
        return state.seq * self._steps_per_row + state.start + np.minimum(state.t, state.length - 1)

    def step_rows(self, state: EpisodeState) -> slice | np.ndarray:
        """Every slot's current row as an index into the tables: for one slot a slice (basic indexing, cheaper than
        fancy indexing for one row, but a view: copy what is handed out), else :meth:`rows`."""
        if state.seq.shape[0] == 1:
            r = self.row(state, 0)
            return slice(r, r + 1)
        return self.rows(state)

    def row(self, state: EpisodeState, b: int) -> int:
        """:meth:`rows` of slot ``b`` alone, as a Python int."""
        t, n = state.t.item(b), state.length.item(b)
        return state.seq.item(b) * self._steps_per_row + state.start.item(b) + (t if t < n else n - 1)

    # ------------------------------------------------------------------ spaces
    def build_observation_space(self) -> spaces.Dict:
        return graph_observation_space(self.graph)

    def action_parts(self) -> list[tuple[str, spaces.Space]]:
        """The action's entries in output order (the flat layout's order). Default: for each node type with an
        output, in graph order, ``"node:<type>"`` -> Box (N, output) for regression, MultiDiscrete of N labels for
        classification. A regression Box is unbounded; with ``action_format="flat"`` its bounds are the range of the
        type's targets over the sequences (:meth:`target_range`: stable-baselines3 needs finite bounds)."""
        g = self.graph
        parts: list[tuple[str, spaces.Space]] = []
        for t in g.node_types:
            n = len(g.nodes_of_type(t.name))
            if t.is_classification:
                parts.append((obs_key("node", t.name), spaces.MultiDiscrete(np.full(n, t.classes, dtype=np.int64))))
            elif t.output_size:
                low, high = self.target_range(t.name) if self.action_format == "flat" else (-np.inf, np.inf)
                parts.append((obs_key("node", t.name), spaces.Box(low, high, (n, t.output_size), np.float32)))
        return parts

    def target_range(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Per entry the (min, max) of target ``name`` over every step of every sequence (padding excluded)."""
        y = self.bank.targets[name]
        steps = np.arange(y.shape[1])[None, :] < self.bank.lengths[:, None]  # (S, T) real steps
        return y[steps].min(axis=0).astype(np.float32), y[steps].max(axis=0).astype(np.float32)

    def build_action_space(self) -> spaces.Space:
        """A ``Dict`` of :meth:`action_parts` (``action_format="dict"``), or their :func:`flat_action_space`."""
        parts = self.action_parts()
        if self.action_format == "flat":
            space, self._flat_layout = flat_action_space(parts)
            return space
        return spaces.Dict(dict(parts))

    def unflatten_action(self, action: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """A flat (B, K) action (under :data:`ARRAY_ACTION_KEY`) -> the dict form, views keyed like
        :meth:`action_parts`. Only for ``action_format="flat"`` on a task whose parts are a Dict."""
        assert self._flat_layout is not None
        what = "labels" if isinstance(self.action_space, spaces.MultiDiscrete) else "values"
        if ARRAY_ACTION_KEY not in action:
            raise ValueError(f"action_format='flat': expected one flat array of {what}, got keys {sorted(action)}")
        flat = np.asarray(action[ARRAY_ACTION_KEY])
        size = self._flat_layout[-1][3]
        if flat.ndim != 2 or flat.shape[1] != size:
            raise ValueError(f"flat action: expected {size} {what} per env, got shape {flat.shape[1:]}")
        B = flat.shape[0]
        return {
            k: flat[:, a:b].reshape((B,) + shape) if classes is None
            else flat[:, a:b].reshape((B,) + shape + (classes,)).argmax(axis=-1)
            for k, shape, a, b, classes in self._flat_layout
        }

    def check_action(self, action: Mapping[str, np.ndarray], batch: int) -> Mapping[str, np.ndarray]:
        """Validate (and convert) a batched action before it is scored; returns what the hooks read. Default: as
        given (reward_and_info reads what it needs)."""
        return action

    # ------------------------------------------------------------------ hooks
    def checked_reset_options(self, options: Mapping[str, Any] | None, accepted: Sequence[str], env_name: str) -> dict[str, Any]:
        """``options`` as a dict, after refusing any key that is neither one of the task's ``accepted`` reset options
        nor a per-slot list (:attr:`slot_option_lists`); the error names the env and what it accepts."""
        opts = dict(options or {})
        unknown = sorted(set(opts) - set(accepted) - set(self.slot_option_lists))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; {env_name} accepts "
                             f"{list(accepted) + list(self.slot_option_lists)}")
        return opts

    def slot_options(self, options: Mapping[str, Any] | None, n: int) -> list[Mapping[str, Any] | None]:
        """The reset options of each of ``n`` slots reset together (in order): ``options`` as given for every slot,
        except that a per-slot list (a key of :attr:`slot_option_lists`, e.g. ``{"sequences": [i_0, ..., i_{n-1}]}``)
        gives slot k its k-th entry under the single option's name (``{"sequence": i_k}``). A list must hold one
        entry per slot and cannot be combined with its single option."""
        if not options or not any(k in options for k in self.slot_option_lists):
            return [options] * n
        lists = {k: single for k, single in self.slot_option_lists.items() if k in options}
        per_slot = {k: v for k, v in options.items() if k not in lists}
        for k, single in lists.items():
            v = options[k]
            if isinstance(v, (str, bytes, Mapping)) or not hasattr(v, "__len__") or len(v) != n:
                raise ValueError(f"reset option {k!r}: expected a list of one entry per slot ({n}), got {v!r}")
            if single in options:
                raise ValueError(f"reset options: give {single!r} (every slot) or {k!r} (one per slot), not both")
        return [{**per_slot, **{single: options[k][i] for k, single in lists.items()}} for i in range(n)]


    def sample_episode(self, rng: np.random.Generator, options: Mapping[str, Any] | None) -> tuple[int, int, int]:
        """(sequence index, start, length) of a new episode. Default: a uniformly drawn whole sequence.

        ``options={"sequence": i}`` picks sequence i (a vector reset: ``{"sequences": [...]}``, one per slot).
        """
        if options and "sequence" in options:
            i = int(options["sequence"])
            if not 0 <= i < len(self.bank):
                raise ValueError(f"reset option 'sequence'={i} out of range [0, {len(self.bank)})")
        else:
            i = int(rng.integers(len(self.bank)))
        return i, 0, self.bank.lengths.item(i)

    def on_reset(self, state: EpisodeState, slots: np.ndarray) -> None:
        """Called after ``slots`` start new episodes; the default starts a closed-loop task's buffer and for one
        slot (the single env) copies the episode's rows out (:class:`EpisodeTables`, its arrays refilled when
        nothing outside holds them); an override calls it."""
        if self._loop is not None:
            self._loop.reset(self, state, slots)
        if state.single and self.borrow_rows and self._loop is None and state.start.item() == 0 and (
                state.length.item() == self.bank.lengths.item(state.seq.item())):
            s = state.seq.item()
            ep = self._borrowed.get(s)
            if ep is None:
                ep = self._borrowed[s] = BorrowedEpisode(self, s)
            state.episode = ep.start()
        elif state.seq.shape[0] == 1:
            ep = state.episode
            if isinstance(ep, BorrowedEpisode):
                ep = None
            if ep is not None and ep.reusable(state):
                ep.refill(self, state)
            elif ep is not None and ep.free():
                # outgrown, held by no one: room for longer episodes, so that episodes of varying length settle
                # on one copy (its arrays refilled) instead of a new one at every longer episode
                state.episode = EpisodeTables(self, state, min(2 * ep.capacity, self._steps_per_row))
            else:
                state.episode = EpisodeTables(self, state)

    def on_step(self, state: EpisodeState, action: Mapping[str, np.ndarray]) -> None:
        """Called with the (batched, checked) action before the clock advances (after the closed loop took it)."""

    # ------------------------------------------------------------------ closed loop
    def closed_loop(self, fed: Sequence[str], seed_frames: int, rebuilt: STGraph | bool = True,
                    given: Mapping[str, np.ndarray] | None = None, first_previous: str = "repeat") -> None:
        """Declare the task closed loop (call it at the end of ``__init__``); the observation is then built here.

        For the first ``seed_frames`` steps of an episode the observation is the sequence's. From then on the node
        types ``fed`` show the previous step's action ``node:<type>`` (their predicted next features, (N, F)) in
        place of the sequence's; the other node types stay the sequence's. The edge types of ``rebuilt`` (True:
        the task's graph, every edge type a concatenation; an st-graph with the task's node types and nodes whose
        edge types are concatenations; False: none) always show the concatenation of the observed nodes (so, past
        the seed frames, of the fed-back ones), a temporal edge joining the previous step's observation to the
        current one, except the edges ``given[edge type]`` ((S, E) bool per bank sequence) marks, which stay the
        sequence's, as do edge types not in ``rebuilt``.

        ``first_previous``: the previous frame of an episode's first step: ``"repeat"`` (x(-1) = x(0), as models
        are trained) or ``"sequence"`` (the sequence's step before the episode's start, and x(-1) = x(0) at the
        sequence's own start: what recorded concatenation edges hold).

        Per slot one [previous | current] float32 buffer of the D node features of a step (node types in graph
        order, their nodes, their features: :func:`concat_feature_index`) lives on the :class:`EpisodeState`; every
        observed feature key is one gather from it. Every node and rebuilt edge must be present (all-ones masks).
        """
        self._loop = _ClosedLoop(self, fed, seed_frames, rebuilt, given, first_previous)

    def fed_action(self, action: Mapping[str, np.ndarray], batch: int) -> np.ndarray:
        """(B, D_fed) float32: the fed node types' action values in the loop's layout. A task that already holds
        them (its check_action built them) returns those."""
        return np.concatenate([np.asarray(action[obs_key("node", t)], dtype=np.float32).reshape(batch, -1)
                               for t in self._loop.fed], axis=1)

    def targets(self, state: EpisodeState) -> dict[str, np.ndarray]:
        """Targets of the current step, (B, ...) per target key (fresh arrays, or for one slot rows of its
        :class:`EpisodeTables`)."""
        ep = state.episode
        if ep is not None and state.seq.shape[0] == 1:
            t = state.t.item()
            if t < ep.length:
                return ep.step_targets(t)
        rows = self.step_rows(state)
        return {k: fresh(v, rows) for k, v in self._target_rows.items()}

    def reward_and_info(
        self, state: EpisodeState, action: Mapping[str, np.ndarray], targets: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reward (B,) and info arrays (B, ...) for one step; for the single env (``state.single``) the reward may
        be slot 0's already (a float) and so may info entries that are scalars (numpy scalars, not arrays: every
        array keeps the slot axis); :meth:`STGraphEnv.step` hands out both forms.
        Default: regression types add the negative masked mean squared error; classification types add the number
        of correct labels.

        The default also finishes the check of regression actions: their squared errors cover every entry, so a
        finite reward means finite entries (NaN and inf propagate, also through a mask's 0), and a reward that is
        not finite has each regression entry checked (:func:`~srnn_envs.actions.check_values`, the error naming it;
        finite entries whose squares overflow pass, scored as before). A task whose :meth:`check_action` leaves
        finiteness out (``check_parts(..., finite=False)``) sets :attr:`reward_checks_finite` and relies on that.
        """
        single = state.single
        B = state.seq.shape[0]
        reward: Any = 0.0 if single else np.zeros(B, dtype=np.float64)
        info: dict[str, Any] = {}
        seq = state.seq
        for key, name, classification, width, node_mask, count, score_key, target_key in self._scored:
            a = np.asarray(action[key])
            y = targets[name]
            if classification:
                hit = a == y
                if single:  # one count (an int64 scalar, as the batched sum's entry)
                    correct = np.int64(np.count_nonzero(hit if node_mask is None else hit & node_mask[seq]))
                    reward += float(correct)
                else:
                    correct = (hit if node_mask is None else hit & node_mask[seq]).sum(axis=1)
                    reward += correct
                info[score_key] = correct
            else:
                if node_mask is None:
                    # every node present: the mean over nodes of the mean over features is the mean over all N * F
                    # entries, one reduction of the squared errors of each slot (float32 sum, float64 mean); one
                    # slot: the same reduction over the whole array, a scalar
                    d = a - y
                    np.square(d, out=d)
                    mse = np.add.reduce(d.ravel(), 0) / count if single else np.add.reduce(d.reshape(B, -1), axis=1) / count
                else:
                    # the mean over features (add.reduce / width is what ndarray.mean computes), masked, then the
                    # mean over unmasked nodes
                    se = np.add.reduce(np.square(a - y), axis=-1) / width * node_mask[seq]
                    mse = np.add.reduce(se, axis=1) / count[seq]
                    if single:
                        mse = mse[0]
                if single:
                    reward -= float(mse)  # float64, as the array's subtraction
                else:
                    reward -= mse
                info[score_key] = mse
            info[target_key] = y  # an array keeps its slot axis (the env's unbatching takes slot 0's)
        if self.reward_checks_finite and self._value_entries and not math.isfinite(
                reward if single else np.add.reduce(reward)):
            for key, (name, shape) in self._value_entries.items():
                check_values(name, action[key], shape)  # raises on the first entry that is not finite
        return reward, info

    # ------------------------------------------------------------------ batched core
    def reset_slots(
        self, state: EpisodeState, slots: np.ndarray, rng: np.random.Generator, options: Mapping[str, Any] | None
    ) -> None:
        if state.single and not (options and any(k in options for k in self.slot_option_lists)):
            # the single env's one slot (what slot_options gives it, without building the list)
            seq, start, length = self.sample_episode(rng, options)
            if length < 1:
                raise STGraphError(f"episode of sequence {seq} has no step")
            state.seq[0], state.start[0], state.length[0], state.t[0] = seq, start, length, 0
            self.on_reset(state, slots)
            return
        slots = np.asarray(slots)
        if not options and slots.size and type(self).sample_episode is STGraphTask.sample_episode:
            # every slot draws a whole sequence: the draws of the loop below in one call (the same stream: k
            # draws of integers(n) are integers(n, size=k))
            seqs = rng.integers(len(self.bank), size=slots.shape[0])
            lengths = self.bank.lengths[seqs]
            if lengths.min() < 1:
                raise STGraphError(f"episode of sequence {seqs[lengths < 1][0]} has no step")
            state.seq[slots], state.start[slots], state.length[slots], state.t[slots] = seqs, 0, lengths, 0
            self.on_reset(state, slots)
            return
        for b, opts in zip(slots, self.slot_options(options, len(slots))):
            seq, start, length = self.sample_episode(rng, opts)
            if length < 1:
                raise STGraphError(f"episode of sequence {seq} has no step")
            state.seq[b], state.start[b], state.length[b], state.t[b] = seq, start, length, 0
        self.on_reset(state, slots)

    def observe(self, state: EpisodeState, slot: int | None = None) -> dict[str, np.ndarray]:
        """The observation of every slot, (B, ...) per key, or with ``slot`` that slot's alone (no batch axis).

        Arrays that no earlier call's share: one row per key gathered from the tables, a closed-loop task's
        features gathered from its buffer (:meth:`closed_loop`), or for the one slot of a single env the row views
        of its :class:`EpisodeTables` (each row handed out once and never written again; a closed loop's gather
        written into its row first).
        """
        ep = state.episode
        if self._loop is not None:
            if ep is not None and slot is not None:
                # t <= length: after the last step, row length (its own memory, as every row)
                return ep.loop_observation(self, state, state.t.item())
            return self._loop.observe(self, state, slot)
        if ep is not None and state.seq.shape[0] == 1:
            t = state.t.item()
            if slot is not None:
                # t <= length: after the last step, row length (the last row again, its own memory)
                return ep.steps[t]
            if t < ep.length:
                return {k: v[t : t + 1] for k, v in ep.obs}
            return {k: v[ep.length - 1 : ep.length].copy() for k, v in ep.obs}
        if slot is None and state.seq.shape[0] > 1:
            # one gather of every feature row; the keys are views of that fresh block
            rows, seq = self.rows(state), state.seq
            block, B = np.take(self._feature_rows, rows, axis=0), rows.shape[0]
            return {k: block[:, span[0]:span[1]].reshape((B,) + span[2]) if span is not None
                    else table[rows if by_row else seq] for k, span, table, by_row in self._spans}
        return self.gather(self._layout, state, slot)

    def gather(
        self, layout: Sequence[tuple[str, np.ndarray, bool]], state: EpisodeState, slot: int | None = None
    ) -> dict[str, np.ndarray]:
        """Fresh rows of the tables of ``layout`` ``(key, table, by_row)``: the current step's row when ``by_row``,
        else the sequence's; (B, ...) per key, or slot ``slot``'s alone."""
        if slot is None:
            rows, seq = self.rows(state), state.seq
            return {k: table[rows if by_row else seq] for k, table, by_row in layout}
        r, s = self.row(state, slot), int(state.seq[slot])
        return {k: table[r if by_row else s].copy() for k, table, by_row in layout}

    def step_batch(
        self, state: EpisodeState, action: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Score ``action`` against the current targets and advance every slot one step.

        Returns reward (B,), terminated (B,) and a fresh info dict of fresh arrays (the env hands them out as they
        are; the single env takes slot 0's entries in that dict, so a hook builds a new one every step); the caller
        observes afterwards. For a single env's state (``state.single``) terminated and ``info["t"]`` are slot 0's
        (a bool, an int), and the reward and info may be (see :meth:`reward_and_info`).
        """
        if self._flat_layout is not None:
            action = self.unflatten_action(action)
        action = self.check_action(action, state.seq.shape[0])
        targets = self.targets(state)
        reward, info = self.reward_and_info(state, action, targets)
        if self._loop is not None:
            self._loop.advance(self, state, action)
        self.on_step(state, action)
        t = state.t
        if state.single:  # slot 0's values as Python scalars (array updates of one entry cost ~0.5 us each)
            now = t.item()
            info["t"] = now
            t[0] = now + 1
            return reward, now + 1 >= state.length.item(), info
        info["t"] = t.copy()
        t += 1
        return reward, t >= state.length, info

    def step_one(self, state: EpisodeState, action: Any) -> tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]:
        """The single env's step (``state.single``, B = 1) on its action as given (not batched): the observation
        after it (:meth:`observe` of slot 0), the reward as a float, terminated and the info as slot 0's entries.
        Default: :meth:`step_batch` of the batched action. A task may override it with a fused path (one frame,
        no batched dict) that gives the same values and types, and hands anything else to this one."""
        reward, done, info = self.step_batch(state, batch_action(action))
        return self.observe(state, 0), reward if type(reward) is float else float(reward[0]), done, _unbatch(info)

    def episode_meta(self, state: EpisodeState, b: int) -> dict[str, Any]:
        i = state.seq.item(b)  # Python ints (item: without a numpy scalar in between)
        return {"sequence": i, "start": state.start.item(b), "length": state.length.item(b), **self.bank.meta[i]}


class _ClosedLoop:
    """The closed-loop plan of :meth:`STGraphTask.closed_loop`: index arrays and tables, built once."""

    def __init__(self, task: STGraphTask, fed: Sequence[str], seed_frames: int, rebuilt: STGraph | bool,
                 given: Mapping[str, np.ndarray] | None, first_previous: str) -> None:
        g, bank = task.graph, task.bank
        if first_previous not in ("repeat", "sequence"):
            raise ValueError(f"first_previous must be 'repeat' or 'sequence', got {first_previous!r}")
        unknown = [t for t in fed if t not in g.node_type_names]
        if unknown:
            raise STGraphError(f"closed loop: fed node types {unknown} are not in the graph ({g.node_type_names})")
        absent = [k for k, m in [*bank.node_mask.items(), *bank.edge_mask.items()] if not m.all()]
        if absent:
            raise STGraphError(f"closed loop: every node and edge must be present; masked entries in {absent}")
        self.fed, self.seed_frames, self.first_previous = tuple(fed), int(seed_frames), first_previous
        self.D, index = concat_feature_index(g if isinstance(rebuilt, bool) else rebuilt, edges=rebuilt is not False)
        #: per observation key, its features' columns in the [previous | current] buffer (concat_feature_index)
        self.index = index
        S, T = len(bank), task._steps_per_row
        #: (S*T, D) the sequence's node features of every (sequence, step) in the loop's layout
        self.rows = np.concatenate([bank.nodes[t].reshape(S * T, -1) for t in g.node_type_names], axis=1)
        fed_index = [index[obs_key("node", t)].reshape(-1) for t in self.fed]
        fed_pos = np.concatenate(fed_index) - self.D if fed_index else np.zeros(0, np.int64)
        self.fed_pos = None if np.array_equal(fed_pos, np.arange(self.D)) else fed_pos  # None: every feature
        self.fed_cols = None if self.fed_pos is None else self.D + self.fed_pos  # their columns in the buffer
        # the same columns as a slice when they are one run (basic indexing: no fancy assignment per step)
        run = (self.fed_cols is not None and self.fed_cols.size > 0
               and np.array_equal(self.fed_cols, np.arange(self.fed_cols[0], self.fed_cols[-1] + 1)))
        self.fed_block = slice(int(self.fed_cols[0]), int(self.fed_cols[-1]) + 1) if run else self.fed_cols
        # per observation key, in the space's order: (key, loop index or None, table, by row, given (S, E) or None)
        self.layout = []
        for key, table, by_row in task._layout:
            if key not in index:
                if table is None:
                    raise STGraphError(f"closed loop: {key!r} is neither in the sequences nor rebuilt")
                self.layout.append((key, None, table, by_row, None))
                continue
            mask = None if given is None or key.split(":", 1)[0] != "edge" else given.get(key.split(":", 1)[1])
            mask = None if mask is None or not mask.any() else np.asarray(mask, dtype=bool)[:, :, None]
            if mask is not None and table is None:
                raise STGraphError(f"closed loop: {key!r} has given edges but the sequences carry no features")
            self.layout.append((key, index[key], table, by_row, mask))
        # the keys gathered from the buffer alone, side by side: one gather per step, each key a view of that fresh
        # block (start, stop, per-slot shape), as the open-loop vector step does with its rows
        gathered = [(k, i) for k, i, _, _, given_mask in self.layout if i is not None and given_mask is None]
        self.gather_index = np.concatenate([i.reshape(-1) for _, i in gathered]) if gathered else None
        ends = np.cumsum([0] + [i.size for _, i in gathered])
        self.spans = {k: (int(a), int(b), i.shape) for (k, i), a, b in zip(gathered, ends[:-1], ends[1:])}

    def reset(self, task: STGraphTask, state: EpisodeState, slots: np.ndarray) -> None:
        B = state.seq.shape[0]
        if state.loop is None or state.loop.shape[0] != B:
            state.loop = np.zeros((B, 2 * self.D), np.float32)
        if state.single:  # one slot: the same rows, with Python scalars for the row arithmetic
            start, first = state.start.item(), task.row(state, 0)
            row, D = state.loop[0], self.D
            row[D:] = self.rows[first]
            row[:D] = self.rows[first - (start > 0) if self.first_previous == "sequence" else first]
            return
        first = task.rows(state)[slots]
        state.loop[slots, self.D :] = self.rows[first]
        if self.first_previous == "sequence":
            first = first - (state.start[slots] > 0)
        state.loop[slots, : self.D] = self.rows[first]

    def advance(self, task: STGraphTask, state: EpisodeState, action: Mapping[str, np.ndarray]) -> None:
        """The current step becomes the previous one; the next one is the sequence's, with the fed node types
        showing ``action`` once past the seed frames."""
        D, src = self.D, state.loop
        src[:, :D] = src[:, D:]
        if state.single:  # one slot: the same copies, with Python scalars for the step arithmetic
            t, n = state.t.item(), state.length.item()
            if t + 1 >= self.seed_frames and self.fed_pos is None:
                src[:, D:] = task.fed_action(action, 1)
                return
            src[0, D:] = self.rows[state.seq.item() * task._steps_per_row + state.start.item() + min(t + 1, n - 1)]
            if t + 1 >= self.seed_frames:
                src[:, self.fed_block] = task.fed_action(action, 1)
            return
        closed = state.t + 1 >= self.seed_frames
        if closed.all() and self.fed_pos is None:
            src[:, D:] = task.fed_action(action, src.shape[0])
            return
        nxt = state.seq * task._steps_per_row + state.start + np.minimum(state.t + 1, state.length - 1)
        src[:, D:] = self.rows[nxt]
        if closed.any():
            fed = task.fed_action(action, src.shape[0])
            if self.fed_pos is None:
                src[closed, D:] = fed[closed]
            elif closed.all():  # every slot (the single env past its seed frames): no row selection
                src[:, self.fed_block] = fed
            else:
                src[np.ix_(closed, self.fed_cols)] = fed[closed]

    def observe(self, task: STGraphTask, state: EpisodeState, slot: int | None) -> dict[str, np.ndarray]:
        if slot is None:
            src, rows, seq = state.loop, task.rows(state), state.seq
        else:
            src, rows, seq = state.loop[slot], task.row(state, slot), int(state.seq[slot])
        obs = {}
        block = src[..., self.gather_index] if self.gather_index is not None else None  # fresh: a gather
        lead = src.shape[:-1]
        for key, index, table, by_row, given in self.layout:
            if index is None:
                v = table[rows if by_row else seq]
                obs[key] = v if slot is None else v.copy()
            elif given is None:
                a, b, shape = self.spans[key]
                obs[key] = block[..., a:b].reshape(lead + shape)
            else:
                obs[key] = np.where(given[seq], table[rows], src[..., index])
        return obs


def _unbatch(tree: dict[str, Any]) -> dict[str, Any]:
    # the task's info arrays are fresh every step, so slot 0's entries are handed out without a copy; an entry
    # that is slot 0's already (a scalar, an int) as it is
    # (an exact type test: the hooks' arrays are plain ndarrays, and isinstance on every scalar costs more)
    # in place: step_batch's info dict is fresh every step (it writes "t" into it), and replacing values while
    # iterating changes no key, so no second dict is built
    for k, v in tree.items():
        if type(v) is _NDARRAY and v.shape:
            tree[k] = v[0]
    return tree


_NDARRAY = np.ndarray


#: key under which a task's hooks receive an action that is a plain array (a Box action space, not a Dict)
ARRAY_ACTION_KEY = "action"


def batch_action(action: Any, batched: bool = False) -> dict[str, np.ndarray]:
    """An env action -> the dict of (B, ...) arrays the task hooks read: a Dict action keeps its keys, an array
    action (Box, Discrete, ...) is passed under :data:`ARRAY_ACTION_KEY`. ``batched``: the action already has B."""
    # the common types first (dict, ndarray): the Mapping ABC check costs microseconds
    if type(action) is _NDARRAY:
        return {ARRAY_ACTION_KEY: action if batched else action[None]}
    if type(action) is not dict and isinstance(action, np.ndarray):
        a = np.asarray(action)  # a subclass as a plain array
        return {ARRAY_ACTION_KEY: a if batched else a[None]}
    if type(action) is dict or isinstance(action, Mapping):
        if batched:
            return {k: np.asarray(v) for k, v in action.items()}
        return {k: v[None] if type(v) is np.ndarray else np.asarray(v)[None] for k, v in action.items()}
    if isinstance(action, (list, tuple, int, float, np.number)):
        a = np.asarray(action)
        return {ARRAY_ACTION_KEY: a if batched else a[None]}
    raise TypeError(f"action must be a dict keyed like the action space or an array, got {type(action).__name__}")


_SLOT0 = np.zeros(1, dtype=np.int64)


class STGraphEnv(gym.Env):
    """A sequence-backed st-graph environment: one episode is one sequence of a task.

    ## Description
    Wraps an :class:`STGraphTask`. Each step shows the st-graph features of one time step of the sequence; the
    agent predicts the step's targets (the next frame, the labels, ...).

    ## Observation Space
    ``spaces.Dict`` of node features, edge features and masks per type (see the module docstring).

    ## Action Space
    The task's: by default ``"node:<type>"`` -> Box (N, output) or MultiDiscrete labels per node type with an output;
    with ``action_format="flat"`` the same values as one flat Box or MultiDiscrete (see the module docstring).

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
        self._state.single = True
        self._needs_reset = True

    @property
    def stgraph(self) -> STGraph:
        return self.task.graph

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.task.reset_slots(self._state, _SLOT0, self.np_random, options)
        self._needs_reset = False
        return self.task.observe(self._state, 0), self.task.episode_meta(self._state, 0)

    def step(self, action: Any):
        if self._needs_reset:
            raise RuntimeError("step() called before reset() or after the episode ended; call reset() first")
        obs, reward, done, info = self.task.step_one(self._state, action)
        self._needs_reset = done
        out = (obs, reward, done, False, info)
        if self.render_mode is not None and self._records_steps:
            self.record_step(action, out)
        return out

    #: whether a valid step is handed to :meth:`record_step` while rendering (:class:`~srnn_envs.render.PictureEnv`);
    #: a flag, not an override of :meth:`step`: a layer more costs every step about 0.4 us
    _records_steps = False
    #: the vector env class that plays this env's task (:meth:`srnn_envs.vector.STGraphVectorEnv.sharing`); None: the
    #: plain STGraphVectorEnv
    vector_class: Any = None

    def record_step(self, action: Any, out: tuple) -> None:
        """Called by :meth:`step` with the action as given and what the step returns, after a valid step, while
        ``render_mode`` is set, when :attr:`_records_steps`."""

    def share_task(self) -> STGraphTask:
        """This env's task, for another env to play (:meth:`srnn_envs.vector.STGraphVectorEnv.sharing`): the same
        sequences, tables and settings, not rebuilt. A task's per-slot buffers follow the env that reset last, so
        this env must be reset before its next step (it is marked so here)."""
        self._needs_reset = True
        return self.task

    def render(self):
        return None
