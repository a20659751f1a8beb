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

Actions: ``action_format="dict"`` or ``"flat"`` (:mod:`srnn_envs.spaces`). Speed, and what a returned observation
may share: :mod:`srnn_envs.episodes`.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .actions import check_values, entry_name
from .batches import STSequence
from .episodes import (
    BorrowedCache, BorrowedEpisode, ClosedLoop, EpisodeState, EpisodeTables, SequenceBank, concat_feature_index, fresh,
    slot_options,
)
from .spaces import ACTION_FORMATS, ARRAY_ACTION_KEY, batch_action, flat_action_space, graph_observation_space
from .spaces import unbatch_info
from .stgraph import STGraph, STGraphError, obs_key

__all__ = [
    "graph_observation_space", "flat_action_space", "SequenceBank", "EpisodeState", "STGraphTask", "STGraphEnv",
    "obs_key", "batch_action", "ARRAY_ACTION_KEY", "ACTION_FORMATS", "concat_feature_index", "fresh",
]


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
    #: the reset options of the generic :meth:`reset_slots` (others, or options not a dict: an error naming them)
    reset_option_names: tuple[str, ...] = ("sequence",)
    #: per-slot list options of a vector reset (:meth:`slot_options`): list name -> the option each slot receives
    slot_option_lists: dict[str, str] = {"sequences": "sequence"}
    #: the default :meth:`reward_and_info` checks the regression actions' finiteness (a task's check_action skips it)
    reward_checks_finite: bool = False
    #: the single env plays whole sequences as read-only views of the tables (:class:`BorrowedEpisode`), not a
    #: copy per episode (:class:`EpisodeTables`): for a task with large rows, whose copy would cost most of a step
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
        """Lay out what depends only on the sequences, once: per observation key a table of rows per (sequence,
        step) (masked features) or per sequence (masks, int8), targets by row, per scored node type its mask and count."""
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
        # a batched step gathers its rows in one np.take and hands out views of that fresh block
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
        self._loop: ClosedLoop | None = None
        self._joined: tuple[dict, dict] | None = None  # _per_sequence_tables, built on first use
        self._borrowed = BorrowedCache()  # borrow_rows: the BorrowedEpisode of each sequence played so far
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
        """``options`` as a dict; a key neither ``accepted`` nor a per-slot list is an error naming what is accepted."""
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"reset options: expected a dict of option names, got {type(options).__name__} "
                             f"{options!r}; {env_name} accepts {list(accepted) + list(self.slot_option_lists)}")
        opts = dict(options or {})
        unknown = sorted(set(opts) - set(accepted) - set(self.slot_option_lists))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; {env_name} accepts "
                             f"{list(accepted) + list(self.slot_option_lists)}")
        return opts

    def slot_options(self, options: Mapping[str, Any] | None, n: int) -> list[Mapping[str, Any] | None]:
        """The reset options of each of ``n`` slots reset together (:func:`srnn_envs.episodes.slot_options`)."""
        return slot_options(options, n, self.slot_option_lists)

    def sample_episode(self, rng: np.random.Generator, options: Mapping[str, Any] | None) -> tuple[int, int, int]:
        """(sequence index, start, length) of a new episode. Default: a uniformly drawn whole sequence.

        ``options={"sequence": i}`` picks sequence i (a vector reset: ``{"sequences": [...]}``, one per slot).
        """
        if options and "sequence" in options:
            i = options["sequence"]
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
                raise ValueError(f"reset option 'sequence'={i!r}: expected an integer index in [0, {len(self.bank)})")
            i = int(i)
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
        self._loop = ClosedLoop(self, fed, seed_frames, rebuilt, given, first_previous)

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
        if options is not None:  # (a task that overrides this hook checks its own)
            options = self.checked_reset_options(options, self.reset_option_names, type(self).__name__)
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
        if state.single:  # slot 0's values as Python scalars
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
        return self.observe(state, 0), reward if type(reward) is float else float(reward[0]), done, unbatch_info(info)

    def episode_meta(self, state: EpisodeState, b: int) -> dict[str, Any]:
        i = state.seq.item(b)  # Python ints (item: without a numpy scalar in between)
        return {"sequence": i, "start": state.start.item(b), "length": state.length.item(b), **self.bank.meta[i]}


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

    #: whether a valid step is handed to :meth:`record_step` while rendering (a flag, not an override of :meth:`step`)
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
