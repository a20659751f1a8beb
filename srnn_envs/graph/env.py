"""``srnn/GraphSequence-v0``: a user's own st-graph and sequences (a graph-task folder, :mod:`.data`) as a
closed-loop forecasting and labelling environment (no torch).

One episode is one window of ``seed_frames + horizon`` frames of one sequence of the chosen split. At every step
the agent predicts, for each regression node, the node's features at the next frame, and for each classification
node the label of the current frame. During the seed frames the observation is the ground truth; from then on the
env runs closed loop like ``srnn/MocapForecast-v0``: the regression nodes' features are the agent's previous action
and the concatenation edge features are rebuilt from them (temporal edges join the previous observation to it).
Classification and context nodes stay observed, and so do edges whose features the file gives (``edge:`` arrays):
they are inputs of the problem, not things the agent predicts.

Time line (S = seed_frames, H = horizon, x_k the window's k-th frame):

======================  ===============================  ===================================  ================
step t                  regression nodes observed        action = prediction of               forecast_step
======================  ===============================  ===================================  ================
0 .. S-2                ground truth x_t                 x_{t+1} (a seed frame), labels of t  -1
S-1                     ground truth x_{S-1}             x_S (forecast step 1), labels of t   0
S .. S+H-2              the action of step t-1           x_{t+1} (step t+2-S), labels of t    t+1-S
======================  ===============================  ===================================  ================

The episode has S + H - 1 steps. ``forecast_step`` k is 0-based (the metrics report steps 1..H).
"""

from __future__ import annotations

import math
import os
from typing import Any, Mapping

import numpy as np

from ..actions import check_labels, check_values, part_checks
from ..core import EpisodeState, STGraphTask
from ..entry import check_episode_limit, pop_episode_limit, refuse_vector_render
from ..render import RENDER_MODES, PictureEnv
from ..batches import STSequence
from ..vector import STGraphVectorEnv
from .data import GraphData, SequenceFile, load_folder
from .kernel import ENTRIES as _KERNEL_ENTRIES, compiled_step, kernel_matches_numpy
from .graph import classification_types, concatenation_graph, regression_types
from .protocol import Window, protocol_windows

__all__ = ["DEFAULT_SEED_FRAMES", "DEFAULT_HORIZON", "GraphSequenceTask", "GraphSequenceEnv", "make_env",
           "make_vector_env", "file_to_sequence"]

#: defaults that fit sequences of a few dozen steps
DEFAULT_SEED_FRAMES = 20
DEFAULT_HORIZON = 10
_RESET_OPTIONS = ("window", "sequence", "start")
_F32 = np.dtype(np.float32)
_I64 = np.dtype(np.int64)


def _positive_int(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise ValueError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


def file_to_sequence(f: SequenceFile, regression: tuple[str, ...]) -> STSequence:
    """A sequence file of T frames -> an :class:`STSequence` of T - 1 steps: step t observes frame t; its targets are
    frame t + 1's features (regression types) and frame t's labels (classification types)."""
    nodes = {k: v[:-1] for k, v in f.nodes.items()}
    targets = {k: f.nodes[k][1:] for k in regression}
    targets.update({k: v[:-1] for k, v in f.labels.items()})
    nm = {k: np.ones(v.shape[1], dtype=bool) for k, v in f.nodes.items()}
    em = {k: np.ones(v.shape[1], dtype=bool) for k, v in f.edges.items()}
    return STSequence(nodes, {k: v[:-1] for k, v in f.edges.items()}, nm, em, targets, {"name": f.name, "file": str(f.path)})


class GraphSequenceTask(STGraphTask):
    """Batched episode logic of ``srnn/GraphSequence-v0`` (module docstring; :class:`GraphSequenceEnv`).

    Args:
        data: a graph-task folder, an already loaded :class:`~srnn_envs.graph.data.GraphData`, or None for the
            example folder shipped with the package.
        split: ``"train"``, ``"val"``, ``"test"`` or ``"all"``.
        seed_frames, horizon: S and H; every sequence of the split needs at least S + H frames.
        split_seed: seed of the 80/10/10 split when the folder has no splits.json.

    Attributes: ``data`` (the :class:`GraphData`), ``files`` (the split's sequence files, in bank order),
    ``windows`` (the test protocol's :class:`~srnn_envs.graph.protocol.Window` list), ``regression`` /
    ``classification`` (node-type names).
    """

    metadata: dict[str, Any] = {"render_modes": RENDER_MODES, "render_fps": 4}
    slot_option_lists = {"sequences": "sequence", "starts": "start"}

    def __init__(self, data: str | os.PathLike | GraphData | None = None, split: str = "test",
                 seed_frames: int = DEFAULT_SEED_FRAMES, horizon: int = DEFAULT_HORIZON, split_seed: int = 0,
                 action_format: str = "dict") -> None:
        self.data = data if isinstance(data, GraphData) else load_folder(data, split_seed)
        self.split = split
        self.seed_frames = _positive_int("seed_frames", seed_frames)
        self.horizon = _positive_int("horizon", horizon)
        self.files = self.data.split(split)
        if not self.files:
            raise ValueError(f"{self.data.root}: split {split!r} holds no sequence ({self.data.split_source})")
        L = self.seed_frames + self.horizon
        for f in self.files:
            if f.length < L:
                raise ValueError(f"{f.path}: {f.length} frames, but a window of seed_frames={self.seed_frames} + "
                                 f"horizon={self.horizon} needs {L}; pass smaller seed_frames / horizon")
        graph = self.data.graph
        self.regression = regression_types(graph)
        self.classification = classification_types(graph)
        self._concat = concatenation_graph(graph)
        seqs = [file_to_sequence(f, self.regression) for f in self.files]
        super().__init__(graph, seqs, source=f"{self.data.root} split {split}", action_format=action_format)
        self.windows: list[Window] = protocol_windows([f.length for f in self.files], [f.name for f in self.files], L)
        # closed loop: the regression nodes are fed back; the concatenation edges are rebuilt from the observed
        # nodes, except the edges a file gives (per bank sequence and edge type): they stay observed. The window's
        # first temporal edges join the sequence's previous frame, as the file's ground-truth edges do.
        given = {e.name: np.stack([f.given[e.name] for f in self.files]) for e in graph.edge_types}
        self.closed_loop(self.regression, self.seed_frames, self._concat if self._concat is not None else False,
                         given, first_previous="sequence")
        self._action_shapes = {k: sp.shape for k, sp in self.action_parts()}
        self._checks = part_checks(self.action_parts(), None, "per regression node type its next features, "
                                   "per classification node type its labels")
        self._batch = 0
        self._alloc(1)
        self._plan_fused_step()

    def _plan_fused_step(self) -> None:
        """What :meth:`step_one` hands the compiled step (:mod:`srnn_envs.graph.kernel`), built once: per scored
        type in the reward's order its action key, shape, target and info keys; per regression type its count
        and its first column in the closed loop's buffer; and whether the fused step applies (``_fused``: a Dict
        action; every fed type one run of columns; float32 regression and int64 label targets; none of the hooks
        it stands for overridden by a subclass)."""
        hooks = ("check_action", "reward_and_info", "targets", "on_step", "observe", "step_batch", "fed_action")
        shapes = {key: shape for key, _, shape, _ in self._checks.entries}
        values, labels, order, info = [], [], [], []
        for key, name, classification, width, _, count, score_key, target_key in self._scored:
            part = labels if classification else values
            order.append(-1 - len(labels) if classification else len(values))
            info.append((score_key, target_key, classification, len(part)))
            part.append((key, shapes[key], name, count, width))
        loop = self._loop
        starts, contiguous = [], True
        for key, *_ in values:
            cols = loop.index[key].reshape(-1) if key.split(":", 1)[1] in loop.fed else None
            if cols is None or not cols.size:
                starts.append(-1)
                continue
            contiguous &= bool(np.array_equal(cols, np.arange(cols[0], cols[0] + cols.size)))
            starts.append(int(cols[0]))
        self._value_parts = tuple((key, shape, name) for key, shape, name, _, _ in values)
        self._label_parts = tuple((key, shape, name) for key, shape, name, _, _ in labels)
        V, L = len(values), len(labels)
        gather = loop.gather_index if loop.gather_index is not None else np.zeros(0, np.int64)
        # the kernel's two work arrays (srnn_envs.graph.kernel.step_one): ints [V, L, G, order, classes, fed starts,
        # gather, correct (out)], floats [count, mse (out), scratch]; the info reads its outputs at fixed places
        self._ints = np.concatenate([[V, L, gather.size], order, [width for *_, width in labels], starts, gather,
                                     np.zeros(L)]).astype(np.int64)
        self._floats = np.zeros(2 * V + max([math.prod(shape) for _, shape, *_ in values] or [1]), np.float32)
        self._floats[:V] = [count for *_, count, _ in values]
        # step_one's reads, flat: the parts to check (values, then labels: key, shape, dtype), the target names in
        # that order, and per scored type in the reward's order (score key, the work array and place holding its
        # score, target key, its target's place in the parts' order)
        self._fused_parts = tuple((key, shape, _F32) for key, shape, _ in self._value_parts) + tuple(
            (key, shape, _I64) for key, shape, _ in self._label_parts)
        self._fused_targets = tuple(name for _, _, name in self._value_parts + self._label_parts)
        self._n_values = V
        self._info_reads = tuple(
            (score_key, self._ints, self._ints.size - L + k, target_key, V + k) if classification
            else (score_key, self._floats, V + k, target_key, k)
            for score_key, target_key, classification, k in info)
        self._pads = (np.zeros((1, 1), np.float32),) * 2, (np.zeros(1, np.int64),) * 2  # a tuple's entries when empty
        self._no_block = np.zeros((1, 0), np.float32)
        #: the kernel's argument types, as :func:`~srnn_envs.graph.kernel.compiled_step` keys its entry: the
        #: numbers of dimensions of the value and label parts (the targets' are the same); all else is fixed (the
        #: work arrays, the loop buffer and the episode block are built here as int64 / float32 C arrays, the
        #: sequence rows are checked for it in _fused)
        self._kernel_key = ("graph", tuple(len(shape) for _, shape, *_ in values),
                            tuple(len(shape) for _, shape, *_ in labels))
        #: info["forecast_step"] of each step t (numpy int64 scalars, immutable: shared by every episode)
        self._forecast_steps = tuple(np.int64(t - (self.seed_frames - 1) if t >= self.seed_frames - 1 else -1)
                                     for t in range(self.episode_length))
        self._fused = (self._flat_layout is None and contiguous
                       # the kernel entry's fixed argument types (_kernel_key): the sequence rows float32, C order
                       and loop.rows.dtype == _F32 and loop.rows.ndim == 2 and loop.rows.flags.c_contiguous
                       and all(self._target_rows[name].dtype == _F32 for _, _, name in self._value_parts)
                       and all(self._target_rows[name].dtype == _I64 for _, _, name in self._label_parts)
                       and all(m is None for *_, m, _, _, _ in self._scored)
                       and all(getattr(type(self), h) is getattr(GraphSequenceTask, h) for h in hooks))

    def step_one(self, state: EpisodeState, action: Any) -> tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]:
        """The single env's step in one frame: one compiled call (:func:`srnn_envs.graph.kernel.step_one`) checks
        the action's parts as given (C-contiguous float32 regression parts, int64 labels, of their shapes),
        scores them as the default reward, advances the closed loop and gathers the next observation into its row
        of the episode copy; then the clock and the info. The values (bit for bit) and types of the batched path
        (:meth:`~srnn_envs.core.STGraphTask.step_one`), which takes any other action (to convert it or word its
        error), every step of a subclass that overrides a hook of the step, and every step where this machine's
        numpy sums otherwise (:func:`~srnn_envs.graph.kernel.kernel_matches_numpy`)."""
        ep = state.episode
        if type(action) is not dict or ep is None or not self._fused or len(action) != len(self._fused_parts):
            return super().step_one(state, action)
        parts = []
        for key, shape, dtype in self._fused_parts:  # the values' parts, then the labels'
            a = action.get(key)
            if type(a) is not np.ndarray or a.dtype is not dtype or a.shape != shape or not a.flags.carray:
                return super().step_one(state, action)  # it converts the array, or words the error
            parts.append(a)
        t, n = state.t.item(), ep.length
        # slot 0's targets, as the batched path unbatches them (step_target_rows inlined), in the parts' order
        targets = ep.target_rows[t] if t < n - 1 else ep.step_target_rows(t)
        ys = [targets[name] for name in self._fused_targets]
        V = self._n_values
        closed = t + 1 >= self.seed_frames
        nxt = -1 if closed and self._loop.fed_pos is None else ep.first_row + min(t + 1, n - 1)
        block = ep.loop_block
        args = (tuple(parts[:V] + ys[:V]) or self._pads[0], tuple(parts[V:] + ys[V:]) or self._pads[1], self._ints,
                self._floats, state.loop, self._loop.rows, self._no_block if block is None else block,
                t + 1 if block is not None else -1, nxt, closed)
        entry = _KERNEL_ENTRIES.get(self._kernel_key)  # the compiled step of these types, once it was needed
        if entry is None:
            if not kernel_matches_numpy():  # nothing changed yet
                return super().step_one(state, action)
            entry = compiled_step(self._kernel_key, args)
        code, reward = entry(*args)
        if code:
            return super().step_one(state, action)  # a non-finite entry or a label out of range: it words the error
        info: dict[str, Any] = {}
        for score_key, scores, at, target_key, k in self._info_reads:
            info[score_key] = scores[at]
            info[target_key] = ys[k]
        info["forecast_step"] = self._forecast_steps[t]
        info["window"] = self._window[0]
        info["t"] = t
        state.t[0] = t + 1
        # ep.loop_observation(self, state, t + 1, written=True), inlined: the kernel wrote row t + 1
        ep.shown = t + 1
        obs = ep.steps[t + 1] if not ep.dynamic else ep.loop_observation(self, state, t + 1, written=True)
        return obs, reward, t + 1 >= n, info

    @property
    def episode_length(self) -> int:
        return self.seed_frames + self.horizon - 1

    def _alloc(self, B: int) -> None:
        if self._batch == B:
            return
        self._batch = B
        self._window = np.full(B, -1, dtype=np.int64)

    # ------------------------------------------------------------------ episodes
    def reset_slots(self, state: EpisodeState, slots: np.ndarray, rng: np.random.Generator,
                    options: Mapping[str, Any] | None) -> None:
        """Start new episodes in ``slots`` (in order). Options: ``{"window": i}`` plays test window i (slot k of a
        vector reset gets window i + k, modulo the number of windows); ``{"sequence": i or NAME, "start": s}`` the
        window of the split's sequence i (or the one named NAME) whose first frame is s (each optional, else drawn);
        a vector reset takes them per slot as lists ``{"sequences": [...], "starts": [...]}``.
        Without options: a sequence and a start drawn uniformly."""
        self._alloc(state.seq.shape[0])
        if state.single and not options:  # the single env's one slot, drawn (what the loop below does for it)
            seq, start = self._draw(rng, {})
            state.seq[0], state.start[0], state.length[0], state.t[0] = seq, start, self.episode_length, 0
            self._window[0] = -1
            self.on_reset(state, slots)
            return
        opts = self.checked_reset_options(options, _RESET_OPTIONS, "GraphSequence")
        if "window" in opts and set(opts) - {"window"}:
            raise ValueError("reset options: give 'window' or 'sequence'/'start', not both")
        for k, (b, opts) in enumerate(zip(np.asarray(slots), self.slot_options(opts, len(slots)))):
            if "window" in opts:
                w = opts["window"]
                if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or not 0 <= w < len(self.windows):
                    raise ValueError(f"reset option 'window'={w!r}: expected an integer in [0, {len(self.windows)})")
                window = (int(w) + k) % len(self.windows)
                seq, start = self.windows[window].sequence, self.windows[window].start
            else:
                seq, start = self._draw(rng, opts)
                window = -1
            state.seq[b], state.start[b], state.length[b], state.t[b] = seq, start, self.episode_length, 0
            self._window[b] = window
        self.on_reset(state, np.asarray(slots))

    def _draw(self, rng: np.random.Generator, opts: Mapping[str, Any]) -> tuple[int, int]:
        files = self.files
        if "sequence" in opts:
            s = opts["sequence"]
            if isinstance(s, str):
                names = [f.name for f in files]
                if s not in names:
                    raise ValueError(f"reset option 'sequence'={s!r}: no such sequence in split {self.split!r}; "
                                     f"sequences: {', '.join(names)}")
                seq = names.index(s)
            elif not isinstance(s, bool) and isinstance(s, (int, np.integer)) and 0 <= s < len(files):
                seq = int(s)
            else:
                raise ValueError(f"reset option 'sequence'={s!r}: expected a name or an integer in [0, {len(files)})")
        else:
            seq = int(rng.integers(len(files)))
        length = files[seq].length
        last = length - (self.seed_frames + self.horizon)
        if "start" in opts:
            st = opts["start"]
            if isinstance(st, bool) or not isinstance(st, (int, np.integer)):
                raise ValueError(f"reset option 'start'={st!r}: expected an integer frame index in [0, {last}]")
            if not 0 <= st <= last:
                raise ValueError(f"reset option 'start'={st!r}: sequence {files[seq].name!r} has {length} "
                                 f"frames, so a window of {self.seed_frames + self.horizon} starts in [0, {last}]")
            return seq, int(st)
        return seq, int(rng.integers(last + 1))

    def episode_meta(self, state: EpisodeState, b: int) -> dict[str, Any]:
        meta = super().episode_meta(state, b)
        meta.update(window=int(self._window[b]), seed_frames=self.seed_frames, horizon=self.horizon)
        return meta

    # ------------------------------------------------------------------ action and reward
    def check_action(self, action: Mapping[str, np.ndarray], B: int) -> dict[str, np.ndarray]:
        if action.keys() != self._action_shapes.keys():
            raise ValueError(f"action keys {sorted(action)} do not match the action space {sorted(self._action_shapes)} "
                             "(per regression node type its next features, per classification node type its labels)")
        out = {}
        for k, name, shape, classes in self._checks.entries:  # the shared checks (srnn_envs.actions)
            if classes is None:
                out[k] = check_values(name, action[k], shape).astype(np.float32, copy=False)
            else:
                out[k] = check_labels(name, action[k], shape, classes)
        return out

    def reward_and_info(self, state: EpisodeState, action: Mapping[str, np.ndarray],
                        targets: Mapping[str, np.ndarray]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The default reward (minus the regression MSE, plus the number of correct labels; see
        :meth:`STGraphTask.reward_and_info`) and info: ``target:<type>``, ``mse:<type>``, ``correct:<type>``,
        ``forecast_step`` (k >= 0 when the action predicts forecast frame k + 1, -1 during the seed), ``window``."""
        reward, info = super().reward_and_info(state, action, targets)
        if state.single:  # slot 0's, as scalars of the same types
            t = state.t.item()
            k = t - (self.seed_frames - 1)
            info["forecast_step"] = np.int64(k if k >= 0 and t < state.length.item() else -1)
            info["window"] = self._window[0]
            return reward, info
        k = state.t - (self.seed_frames - 1)
        # a slot past its episode's end (the vector env's autoreset step: the action is ignored) forecasts nothing
        info["forecast_step"] = np.where((k >= 0) & (state.t < state.length), k, -1).astype(np.int64)
        info["window"] = self._window.copy()
        return reward, info


class GraphSequenceEnv(PictureEnv):
    """A user's st-graph and sequences, closed loop after the seed frames.

    ## Description
    One episode is one window of ``seed_frames + horizon`` frames of one sequence of the folder's ``split`` (see
    :mod:`srnn_envs.graph.env` for the time line). ``env.unwrapped.stgraph`` is the folder's graph.json.

    ## Observation Space
    ``Dict``: ``node:<type>`` (N, F), ``edge:<edge type>`` (E, F_edge), all-ones masks. Regression nodes are the
    ground truth during the seed frames and the agent's previous action afterwards; concatenation edges follow them.

    ## Action Space
    ``Dict``: ``node:<type>`` -> Box (N, F) float32 for regression types (the next frame's features, in the data's
    units) and MultiDiscrete (N,) for classification types (the current frame's labels).

    ## Rewards
    Minus the regression mean squared error, plus the number of correct labels. ``info``: ``target:<type>``,
    ``mse:<type>``, ``correct:<type>``, ``forecast_step``, ``window``.

    ## Episode End
    Terminates after ``seed_frames + horizon - 1`` steps (``spec.max_episode_steps``: 29, the registered
    defaults'); the env itself never truncates.

    ## Arguments
    ``render_mode`` ("rgb_array": the observed node features and the step's prediction beside its target,
    :func:`srnn_envs.render.graph_step_picture`), ``data`` (the folder, a loaded ``GraphData``, or None: the example shipped in ``srnn_envs/graph/examples``),
    ``split`` ("test"), ``seed_frames`` (20), ``horizon`` (10), ``split_seed`` (0), ``action_format`` ("dict"; "flat":
    one Box, see :func:`srnn_envs.core.flat_action_space`). Reset options ``window``,
    ``sequence``, ``start`` (:meth:`GraphSequenceTask.reset_slots`).

    ## Version History
    * v0: initial version
    """


def make_env(render_mode: str | None = None, **kwargs: Any) -> GraphSequenceEnv:
    """Entry point of ``srnn/GraphSequence-v0``; kwargs go to :class:`GraphSequenceTask`."""
    return GraphSequenceEnv(GraphSequenceTask(**kwargs), render_mode=render_mode)


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> STGraphVectorEnv:
    """Vector entry point: ``gymnasium.make_vec("srnn_envs:srnn/GraphSequence-v0", num_envs=B,
    vectorization_mode="vector_entry_point", data=DIR)``."""
    refuse_vector_render(kwargs)
    limit = pop_episode_limit(kwargs)  # gymnasium.make_vec passes the spec's
    task = GraphSequenceTask(**kwargs)
    check_episode_limit(limit, task.episode_length, "srnn/GraphSequence-v0")
    return STGraphVectorEnv(task, num_envs)
