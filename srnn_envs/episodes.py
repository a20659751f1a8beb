"""The episode state and tables behind :class:`srnn_envs.core.STGraphTask`: the per-sequence tables laid out once
(:class:`SequenceBank`), the B slots' bookkeeping (:class:`EpisodeState`), the single env's episode copy
(:class:`EpisodeTables`) or borrowed read-only rows (:class:`BorrowedEpisode`), and a closed loop's plan
(:class:`ClosedLoop`).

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
import sys
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from .stgraph import STGraph, STGraphError, obs_key
from .batches import STSequence, batch_sequences

__all__ = ["fresh", "concat_feature_index", "SequenceBank", "EpisodeState", "EpisodeTables", "BorrowedEpisode",
           "ClosedLoop", "slot_options"]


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
    batch builder (:func:`srnn_envs.batches.batch_sequences`, so padding past a sequence's end is its: features 0,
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
        src = state.loop[0]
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


class BorrowedCache(dict):
    """A task's :class:`BorrowedEpisode` per sequence; copied or pickled empty (rebuilt over the copy)."""

    def __reduce__(self):
        return BorrowedCache, ()


class ClosedLoop:
    """The closed-loop plan of :meth:`STGraphTask.closed_loop`: index arrays and tables, built once."""

    def __init__(self, task: "STGraphTask", fed: Sequence[str], seed_frames: int, rebuilt: STGraph | bool,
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

    def reset(self, task: "STGraphTask", state: EpisodeState, slots: np.ndarray) -> None:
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

    def advance(self, task: "STGraphTask", state: EpisodeState, action: Mapping[str, np.ndarray]) -> None:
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

    def observe(self, task: "STGraphTask", state: EpisodeState, slot: int | None) -> dict[str, np.ndarray]:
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


def slot_options(options: Mapping[str, Any] | None, n: int, lists_of: Mapping[str, str]) -> list[Mapping[str, Any] | None]:
    """The reset options of each of ``n`` slots reset together (in order): ``options`` as given for every slot,
    except that a per-slot list (a key of ``lists_of``, a task's ``slot_option_lists``, e.g. ``{"sequences": [i_0,
    ..., i_{n-1}]}``) gives slot k its k-th entry under the single option's name (``{"sequence": i_k}``). A list
    must hold one entry per slot and cannot be combined with its single option."""
    if not options or not any(k in options for k in lists_of):
        return [options] * n
    lists = {k: single for k, single in lists_of.items() if k in options}
    per_slot = {k: v for k, v in options.items() if k not in lists}
    for k, single in lists.items():
        v = options[k]
        if isinstance(v, (str, bytes, Mapping)) or not hasattr(v, "__len__") or len(v) != n:
            raise ValueError(f"reset option {k!r}: expected a list of one entry per slot ({n}), got {v!r}")
        if single in options:
            raise ValueError(f"reset options: give {single!r} (every slot) or {k!r} (one per slot), not both")
    return [{**per_slot, **{single: options[k][i] for k, single in lists.items()}} for i in range(n)]
