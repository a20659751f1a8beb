"""``srnn/MocapForecast-v0``: Human3.6M motion forecasting as a closed-loop st-graph environment (no torch).

One episode is one window of a 25 Hz exp-map sequence of the test subject: ``seed_frames`` ground-truth frames, then
``horizon`` frames to forecast. The agent predicts the next frame at every step. During the seed frames the
observation is the ground truth; from then on the env runs closed loop, exactly as the evaluation protocol does: the
next observation is built from the agent's own prediction (its node features are the action, its temporal edges
join the previous observation to it). ``protocol=True`` replays the standard test windows of
:mod:`srnn_envs.mocap.protocol` in order, so a rollout gives the published error table
(:func:`evaluate_protocol`, :func:`protocol_errors_from_episodes`).

Time line of an episode (S = seed_frames, H = horizon, x_k the window's k-th frame, normalised):

======================  ===============================  ================================  =====================
step t                  observation                      action = prediction of            ``forecast_step``
======================  ===============================  ================================  =====================
0 .. S-2                ground truth x_t                 x_{t+1} (a seed frame)            -1
S-1                     ground truth x_{S-1}             x_S (first target)                0
S .. S+H-2              the action of step t-1           x_{t+1} (target t+1-S)            t+1-S
======================  ===============================  ================================  =====================

The episode has S + H - 1 steps and terminates after the last one. The standard protocol has S = 50, H = 100.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from ..core import EpisodeState, STGraphEnv, STGraphTask
from ..entry import check_episode_limit, pop_episode_limit
from ..vector import STGraphVectorEnv
from .data import (
    NormStats,
    available_h36m,
    downsample,
    h36m_path,
    load_h36m,
    resolve_root,
)
from .graph import frames_to_sequence, mocap_graph, node_indices
from .kernel import EulerStepError, gather_columns, index_runs, window_columns
from .metrics import (
    MS_FRAMES,
    at_horizons,
    euler_columns,
    evaluation_ground_truth,
    joint_columns,
    mean_over_windows,
    scored_euler,
)
from .protocol import N_WINDOWS, default_train_subjects, protocol_windows, window_frames
from .skeleton_file import Skeleton, load_skeleton
from .synthetic import synthetic_h36m

__all__ = [
    "DEFAULT_ACTIONS",
    "ALL_SUBJECTS",
    "MocapForecastTask",
    "MocapForecastEnv",
    "MocapForecastVectorEnv",
    "make_env",
    "make_vector_env",
    "ProtocolResult",
    "evaluate_protocol",
    "play_protocol",
    "protocol_errors_from_episodes",
]

#: The four actions of the S-RNN paper's table.
DEFAULT_ACTIONS = ("walking", "eating", "smoking", "discussion")
#: The seven subjects of the exp-map distribution (S5 is the standard test subject).
ALL_SUBJECTS = ("S1", "S5", "S6", "S7", "S8", "S9", "S11")
_RESET_OPTIONS = ("protocol", "window", "sequence", "start")
_FLOAT32 = np.dtype(np.float32)
_MINUS_ONE = np.int64(-1)


def _parse_actions(actions: str | Iterable[str] | None, skeleton: Skeleton | None = None) -> tuple[str, ...]:
    ACTIONS = load_skeleton(skeleton).actions  # noqa: N806 (a skeleton file's actions; Human3.6M's by default)
    if actions is None:
        return DEFAULT_ACTIONS if set(DEFAULT_ACTIONS) <= set(ACTIONS) else ACTIONS
    if isinstance(actions, str):
        actions = actions.split(",")
    out = tuple(str(a).strip() for a in actions)
    if not out:
        raise ValueError("actions: give at least one action, e.g. actions=['walking']")
    for a in out:
        if a not in ACTIONS:
            raise ValueError(f"actions: unknown action {a!r}; the {load_skeleton(skeleton).name} actions are {', '.join(ACTIONS)}")
    if len(set(out)) != len(out):
        raise ValueError(f"actions: {list(out)} names an action twice")
    return out


def _int_in(v: Any, low: int, high: float) -> bool:
    """Whether ``v`` is an integer (not a bool) in [low, high]."""
    return not isinstance(v, bool) and isinstance(v, (int, np.integer)) and low <= int(v) <= high


def _positive_int(name: str, v: Any) -> int:
    if not _int_in(v, 1, float("inf")):
        raise ValueError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


@dataclass(frozen=True)
class _Episode:
    """A protocol window as an episode: bank sequence, first frame, window index, the draw s."""

    seq: int
    start: int
    window: int
    action: str
    subaction: int
    draw: int


class MocapForecastTask(STGraphTask):
    """Batched episode logic of ``srnn/MocapForecast-v0`` (see the module docstring and :class:`MocapForecastEnv`).

    Attributes useful to a caller: ``stats`` (the :class:`NormStats` in use), ``graph`` (``mocap_graph(stats)``),
    ``actions``, ``subject``, ``seed_frames``, ``horizon``, ``windows`` (the protocol's episodes in order),
    ``sequence_keys`` (``(subject, action, subaction)`` of every bank sequence), ``ground_truth`` (per bank
    sequence the (T, 99) float64 frames as the evaluation sees them), ``stats_files`` (what the statistics were fitted
    on).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 25}
    slot_option_lists = {"sequences": "sequence", "starts": "start"}

    def __init__(
        self,
        actions: str | Iterable[str] | None = None,
        data_root: str | os.PathLike | None = None,
        subject: str | int | None = None,
        seed_frames: int = 50,
        horizon: int = 100,
        protocol: bool = False,
        stats: NormStats | Mapping[str, Any] | str | os.PathLike | None = None,
        train_subjects: Iterable[str | int] | None = None,
        source_seed: int = 0,
        synthetic_frames: int = 1200,
        action_format: str = "dict",
        skeleton: Skeleton | Mapping[str, Any] | str | os.PathLike | None = None,
    ) -> None:
        self.skeleton = load_skeleton(skeleton)
        self.actions = _parse_actions(actions, self.skeleton)
        self.seed_frames = _positive_int("seed_frames", seed_frames)
        self.horizon = _positive_int("horizon", horizon)
        if not isinstance(protocol, (bool, np.bool_)):
            raise ValueError(f"protocol must be True or False, got {protocol!r}")
        self.subject = self.skeleton.subject(self.skeleton.test_subject if subject is None else subject)
        self.root = resolve_root(data_root)
        self.source = "synthetic" if self.root is None else str(self.root)
        self.source_seed = int(source_seed)
        self.synthetic_frames = _positive_int("synthetic_frames", synthetic_frames)

        # ---- the test subject's sequences (50 Hz), then the normalisation statistics
        data = self._load([self.subject], self.actions)
        L = self.seed_frames + self.horizon
        for key, raw in data.items():
            n = downsample(raw, step=self.skeleton.step).shape[0]
            if n < L:
                raise ValueError(
                    f"{self._where(key)}: {n} frames at 25 Hz ({raw.shape[0]} at 50 Hz), but a window of "
                    f"seed_frames={self.seed_frames} + horizon={self.horizon} needs {L}"
                )
        self.stats, self.stats_files = self._resolve_stats(stats, train_subjects)
        graph = mocap_graph(self.stats, self.skeleton)

        # ---- one bank sequence per (action, subaction), 25 Hz (even frames)
        keys, seqs, gts = [], [], []
        for a in self.actions:
            for sub in sorted(k[2] for k in data if k[1] == a):  # whatever subactions the test subject has
                key = (self.subject, a, sub)
                x = downsample(data[key], step=self.skeleton.step)
                meta = {"subject": self.subject, "action": a, "subaction": sub, "file": self._where(key)}
                keys.append(key)
                seqs.append(frames_to_sequence(graph, self.stats, x, meta, self.skeleton))
                gts.append(evaluation_ground_truth(x, self.stats))
        self.sequence_keys: tuple[tuple[str, str, int], ...] = tuple(keys)
        self._frames25 = [len(g) for g in gts]
        T = max(self._frames25)
        N_COLUMNS = self.skeleton.columns  # noqa: N806 (the skeleton's columns; 99 for Human3.6M)
        self.ground_truth = np.zeros((len(gts), T, N_COLUMNS), dtype=np.float64)
        for i, g in enumerate(gts):
            self.ground_truth[i, : g.shape[0]] = g
        self._gt_euler = scored_euler(self.ground_truth, self.skeleton.metric_ignore)  # what every step's reward compares against
        self._gt_rows = self.ground_truth.reshape(-1, N_COLUMNS)  # views, one row per (sequence, frame)
        self._gt_euler_rows = self._gt_euler.reshape(-1, N_COLUMNS)
        # a window scores only columns that vary over it, so only the joints with a column that varies anywhere in
        # the ground truth (the metric_ignore columns, zeroed, never do) need the prediction in Euler angles
        varying = np.flatnonzero((self._gt_euler_rows != self._gt_euler_rows[:1]).any(axis=0))
        self._euler_joints = joint_columns(varying)
        # every step's error, compiled (bit for bit metrics.step_euler_error: srnn_envs.mocap.kernel)
        self._euler_step = EulerStepError(self._gt_euler_rows, self._euler_joints, self.skeleton.metric_ignore)
        self._scorable = np.ones(N_COLUMNS, dtype=bool)  # the columns a window may score (window_columns)
        self._scorable[list(self.skeleton.metric_ignore)] = False
        super().__init__(graph, seqs, source=f"mocap {self.source} {self.subject}", action_format=action_format)
        # the action in the graph's node layout (node types in order, their nodes, their features: D values) ->
        # the raw columns it fills: pred[cols] = a * std[cols] + mean[cols], the other columns 0 * std + mean, which
        # is what stats.unnormalize computes column by column
        idx = node_indices(self.stats, self.skeleton)
        pos = np.concatenate([idx[n] for t in graph.node_type_names for n in graph.nodes_of_type(t)])
        self._pred_cols = self.stats.dims_to_use[pos]
        self._pred_scale = self.stats.std[self._pred_cols]
        self._pred_shift = self.stats.mean[self._pred_cols]
        self._pred_rest = np.zeros(N_COLUMNS) * self.stats.std + self.stats.mean
        self._unnormalize = (  # as the compiled step reads them (kernel._step_parts)
            np.concatenate([self._pred_cols, self._euler_joints]).astype(np.int64),
            np.concatenate([self._pred_scale, self._pred_shift, self._pred_rest]).astype(np.float64),
        )
        self._action_shapes = {k: sp.shape for k, sp in self.action_parts()}  # in the node layout's order
        self._batched_shapes: dict[int, tuple[tuple[str, tuple[int, ...]], ...]] = {}  # check_action's, per B
        self._target_keys = tuple((f"target:{t}", t) for t in graph.node_type_names)
        # closed loop: every node type is fed back; x(-1) = x(0) at a window's first step, as in training
        self.closed_loop(graph.node_type_names, self.seed_frames)
        # step_one's fused path: a Dict action of C-ordered float32 parts, every feature fed back (the loop's layout
        # is the action's), the compiled error (checked per step: it can be switched off), and none of the hooks
        # it stands for overridden by a subclass
        hooks = ("check_action", "reward_and_info", "targets", "fed_action", "on_step", "observe", "step_batch")
        self._fused = (self._flat_layout is None and self._loop.fed_pos is None and self._loop.gather_index is not None
                       and all(getattr(type(self), h) is getattr(MocapForecastTask, h) for h in hooks))
        # the info's int64 scalars, built once (a numpy scalar costs more to make than to look up): 0..frames
        self._int64s = tuple(np.arange(self.ground_truth.shape[1] + 1))
        self._one_parts = tuple((k, shape, np.empty(shape, np.float32).strides) for k, shape in self._action_shapes.items())
        self._batch_plan: tuple[Any, Any, Any] | None = None  # _build_batch_plan, on a batch's first step
        self._obs_pool: _ObservationPool | None = None  # the vector step's recycled observations (observe)
        self._target_spans: tuple[tuple[str, int, int, tuple[int, ...]], ...] | None = None  # step_batch's

        # ---- the standard test windows, in protocol order (8 per action)
        # (a source too short for them still plays random windows; asking for the protocol then raises)
        self.windows: list[_Episode] = []
        self._protocol_error: str | None = None
        try:
            for a in self.actions:
                for w in protocol_windows(data, self.subject, a, self.seed_frames, self.horizon, skeleton=self.skeleton):
                    seed_sl, _ = window_frames(w.start, self.seed_frames, self.horizon)
                    seq = keys.index((self.subject, a, w.subaction))
                    self.windows.append(_Episode(seq, seed_sl.start, w.index, a, w.subaction, w.start))
        except ValueError as err:
            self.windows = []
            self._protocol_error = f"{self.source} {self.subject}: the standard test windows do not fit: {err}"
        self._column_memo: dict[tuple[int, int], np.ndarray] = {}
        self._protocol_columns = np.stack([self._window_columns(w.seq, w.start) for w in self.windows]) if self.windows else None

        self._cursor = 0
        self._batch = 0
        self.protocol = False
        if protocol:
            self._require_protocol()
            self.protocol = True
        self._alloc(1)

    def _require_protocol(self) -> None:
        if self._protocol_error is not None:
            raise ValueError(self._protocol_error)

    # ------------------------------------------------------------------ data
    def _where(self, key: tuple[str, str, int]) -> str:
        if self.root is None:
            return f"synthetic {key[0]} {key[1]}_{key[2]}"
        return os.fspath(h36m_path(self.root, *key, skeleton=self.skeleton))

    def _load(self, subjects: Sequence[str], actions: Sequence[str]) -> dict[tuple[str, str, int], np.ndarray]:
        if self.root is None:
            return synthetic_h36m(subjects, actions, seed=self.source_seed, frames=self.synthetic_frames,
                                  skeleton=self.skeleton)
        return load_h36m(self.root, subjects, actions, None, self.skeleton)  # every subaction that exists

    def _resolve_stats(
        self, stats: Any, train_subjects: Iterable[str | int] | None
    ) -> tuple[NormStats, tuple[str, ...]]:
        if stats is not None:
            if train_subjects is not None:
                raise ValueError("give either stats= (a trained model's statistics) or train_subjects=, not both")
            if isinstance(stats, NormStats):
                return stats, ()
            if isinstance(stats, (Mapping, str, os.PathLike)):
                return NormStats.load(stats), ()
            raise TypeError(f"stats must be a NormStats, its to_dict() or an .npz path, got {type(stats).__name__}")
        if train_subjects is not None:
            subjects = [self.skeleton.subject(s) for s in train_subjects]
            if not subjects:
                raise ValueError("train_subjects: give at least one subject")
            if self.subject in subjects:
                raise ValueError(f"train_subjects: {subjects} includes the test subject {self.subject}")
            data = self._load(subjects, self.actions)  # every named file must exist
        elif self.root is None:
            subjects = default_train_subjects(self.subject, self.skeleton)
            data = self._load(subjects, self.actions)
        else:
            # a copy of the distribution may lack some files: use every file present of the other subjects, and
            # say which (``stats_files`` and ``stats.meta``); name train_subjects= to require specific files
            candidates = default_train_subjects(self.subject, self.skeleton)
            present, missing = available_h36m(self.root, candidates, self.actions, None, self.skeleton)
            if not present:
                raise FileNotFoundError(
                    f"{self.root}: no training file for the normalisation statistics (looked for subjects "
                    f"{candidates}, actions {list(self.actions)}); pass stats= or train_subjects="
                )
            data = {}
            for key in present:
                data[key] = load_h36m(self.root, [key[0]], [key[1]], [key[2]], self.skeleton)[key]
        self.skeleton.check_constant_columns(data)
        files = tuple(self._where(k) for k in data)
        st = NormStats.fit(list(data.values()))
        st.meta.update({"source": self.source, "files": list(files), "test_subject": self.subject})
        return st, files

    def _window_columns(self, seq: int, start: int) -> np.ndarray:
        """(99,) bool: the columns scored in the window starting at ``start`` (std of its target frames), read-only:
        computed once per window (a reset of a random window would spend more on it than on the rest of the reset)."""
        mask = self._column_memo.get((seq, start))
        if mask is None:
            first = start + self.seed_frames
            if self._euler_step.compiled:  # euler_columns compiled (the same std bits; srnn_envs.mocap.kernel)
                # the window's frames as rows of the (sequences * frames, C) table: in range by construction
                mask = window_columns(self._gt_euler_rows, seq * self._gt_euler.shape[1] + first, self.horizon,
                                      self._scorable)
            else:
                mask = np.zeros(self.skeleton.columns, dtype=bool)
                mask[euler_columns(self._gt_euler[seq, first : first + self.horizon],
                                   ignore=self.skeleton.metric_ignore)] = True
            mask.flags.writeable = False
            self._column_memo[(seq, start)] = mask  # at most one entry per window of the bank
        return mask

    # ------------------------------------------------------------------ per-slot buffers
    def _alloc(self, B: int) -> None:
        if self._batch == B:
            return
        self._batch = B
        self._action_flat = np.zeros((B, self._loop.D), np.float32)  # this step's action, the node layout (reward)
        self._columns = np.zeros((B, self.skeleton.columns), dtype=bool)
        self._window = np.full(B, -1, dtype=np.int64)

    @property
    def episode_length(self) -> int:
        return self.seed_frames + self.horizon - 1

    def rewind(self) -> None:
        """Restart the protocol replay at its first window (a seeded reset does this)."""
        self._cursor = 0

    # ------------------------------------------------------------------ episodes
    def reset_slots(
        self, state: EpisodeState, slots: np.ndarray, rng: np.random.Generator, options: Mapping[str, Any] | None
    ) -> None:
        """Start new episodes in ``slots`` (in order).

        Reset options: ``{"protocol": True}`` replays the standard windows from here on (from the first one when the
        replay was off), ``{"protocol": False}`` goes back to random windows; ``{"window": i}`` continues the replay
        at window i (slot k of a vector reset gets window i + k); ``{"sequence": i, "start": s}`` plays the window
        of bank sequence i (see ``sequence_keys``) whose first seed frame is s (each optional, else drawn; a vector
        reset takes them per slot as lists ``{"sequences": [...], "starts": [...]}``).
        The replay mode persists over later resets (vector autoresets included).
        """
        self._alloc(state.seq.shape[0])
        opts = self.checked_reset_options(options, _RESET_OPTIONS, "MocapForecast")
        if "protocol" in opts:
            on = bool(opts["protocol"])
            if on:
                self._require_protocol()
            if on and not self.protocol:
                self._cursor = 0
            self.protocol = on
        if "window" in opts:
            self._require_protocol()
            w = opts["window"]
            if not _int_in(w, 0, len(self.windows) - 1):
                raise ValueError(f"reset option 'window'={w!r}: expected an integer in [0, {len(self.windows)})")
            self.protocol, self._cursor = True, int(w)
        explicit = any(k in opts for k in ("sequence", "start", *self.slot_option_lists))
        if explicit and self.protocol and ("protocol" in opts or "window" in opts):
            raise ValueError("reset options: 'sequence'/'start' pick a random-mode window; do not combine them with 'protocol'/'window'")
        slots = np.asarray(slots)
        seqs, starts, windows = [], [], []
        for b, opts in zip(slots.tolist(), self.slot_options(opts, len(slots))):
            if self.protocol and not explicit:
                window = self._cursor % len(self.windows)
                self._cursor += 1
                seq, start = self.windows[window].seq, self.windows[window].start
                self._columns[b] = self._protocol_columns[window]
            else:
                seq, start = self._draw(rng, opts)
                window = -1
                self._columns[b] = self._window_columns(seq, start)
            seqs.append(seq)
            starts.append(start)
            windows.append(window)
        # the slots' state in one assignment per array (the slots are distinct)
        state.seq[slots], state.start[slots], state.length[slots], state.t[slots] = seqs, starts, self.episode_length, 0
        self._window[slots] = windows
        self.on_reset(state, slots)
        if self._obs_pool is not None:
            self._obs_pool.reset(state, slots)  # a step's pending gather of these slots is stale

    def _draw(self, rng: np.random.Generator, opts: Mapping[str, Any]) -> tuple[int, int]:
        n = len(self.sequence_keys)
        if "sequence" in opts:
            seq = opts["sequence"]
            if not _int_in(seq, 0, n - 1):
                raise ValueError(f"reset option 'sequence'={seq!r}: expected an integer in [0, {n}) (see sequence_keys)")
            seq = int(seq)
        else:
            seq = int(rng.integers(n))
        last = self._frames25[seq] - (self.seed_frames + self.horizon)
        if "start" in opts:
            s = opts["start"]
            if not _int_in(s, 0, last):
                raise ValueError(
                    f"reset option 'start'={s!r}: sequence {self.sequence_keys[seq]} has {self._frames25[seq]} frames, "
                    f"so a window of {self.seed_frames + self.horizon} frames starts in [0, {last}]"
                )
            return seq, int(s)
        return seq, int(rng.integers(last + 1))

    def episode_meta(self, state: EpisodeState, b: int) -> dict[str, Any]:
        meta = super().episode_meta(state, b)
        w = int(self._window[b])
        meta.update(
            window=w,
            draw=self.windows[w].draw if w >= 0 else -1,
            seed_frames=self.seed_frames,
            horizon=self.horizon,
            first_target=int(state.start[b]) + self.seed_frames,
        )
        return meta

    # ------------------------------------------------------------------ closed loop
    def fed_action(self, action: Mapping[str, np.ndarray], batch: int) -> np.ndarray:
        return self._action_flat  # reward_and_info laid the action out in the loop's node layout already

    def check_action(self, action: Mapping[str, np.ndarray], batch: int) -> Mapping[str, np.ndarray]:
        """Keys and shapes against the action space; keeps the parts as C-ordered float32 for the reward, whose
        compiled pass lays them out in the node layout (for the closed loop) and checks that they are finite."""
        expected = self._action_shapes
        if action.keys() != expected.keys():
            raise ValueError(
                f"action keys {sorted(action)} do not match the action space {sorted(expected)} "
                "(the predicted next frame per node type, normalised)"
            )
        shapes = self._batched_shapes.get(batch)
        if shapes is None:
            shapes = self._batched_shapes[batch] = tuple((k, (batch,) + shape) for k, shape in expected.items())
        parts = []
        for k, shape in shapes:
            a = action[k]
            if type(a) is not np.ndarray or a.dtype is not _FLOAT32 or not a.flags.c_contiguous:
                a = np.ascontiguousarray(a, dtype=np.float32)  # the same array when it is one already
            if a.shape != shape:
                raise ValueError(f"action[{k!r}] has shape {a.shape[1:]}, expected {shape[1:]} (per slot)")
            parts.append(a)
        self._action_parts = tuple(parts)
        return action

    def reward_and_info(
        self, state: EpisodeState, action: Mapping[str, np.ndarray], targets: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reward = minus the Euler-angle error of the predicted frame (the protocol's metric, float64)."""
        # compiled (srnn_envs.mocap.kernel): the action in the node layout (self._action_flat, what the closed loop
        # feeds back) and its finiteness, the predicted frame's index start + min(t, length - 1) + 1 (25 Hz), its
        # rows of the (sequences * frames, 99) tables, stats.unnormalize of the action (see __init__), its error;
        # a slot past its episode's end (the vector env's autoreset step: the action is ignored) scores nothing
        bad, out = self._euler_step.env_step(
            self._action_parts, self._action_flat, state.seq, state.start, state.t, state.length,
            self.ground_truth.shape[1], self.seed_frames, self._unnormalize, self._gt_rows, self._columns)
        if out is None:  # before anything of the step is changed
            raise self._non_finite(bad)
        pred, frame, idx, step, err = out
        info = self._step_info({key: targets[t] for key, t in self._target_keys}, err, frame, pred, step, idx)
        return (-err.item() if state.single else -err), info

    def _step_info(self, info: dict[str, Any], err: np.ndarray, frame: np.ndarray, pred: np.ndarray,
                   step: np.ndarray, idx: np.ndarray) -> dict[str, Any]:
        """A batched step's info: ``info`` (the targets) and the step's metric terms, in this order."""
        info.update(
            euler_error=err,
            frame=frame,
            prediction=pred,
            forecast_step=step,
            window=self._window.copy(),
            frame_index=idx,
        )
        return info

    def _non_finite(self, part: int) -> ValueError:
        return ValueError(f"action[{list(self._action_shapes)[part]!r}] holds a non-finite value (NaN or inf)")

    def step_one(self, state: EpisodeState, action: Any) -> tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]:
        """The single env's step in one frame: the compiled error of one slot on the action's (N, F) parts as
        given (:meth:`EulerStepError.step_one`), the closed loop's advance, the clock, the episode copy's next
        observation and the info without the batched action dict; the values (bit for bit) and types of the
        batched path (:meth:`~srnn_envs.core.STGraphTask.step_one`), which takes any other action (to convert it
        or word its error) and every step of a subclass that overrides a hook of the step."""
        ep = state.episode
        # the space's keys: as many, each present (get: None is no array)
        if (type(action) is not dict or ep is None or not self._fused or len(action) != len(self._one_parts)
                or not self._euler_step.compiled):  # the numpy metric: the batched path
            return super().step_one(state, action)
        parts = []
        for key, shape, strides in self._one_parts:
            a = action.get(key)
            if type(a) is not np.ndarray or a.dtype is not _FLOAT32 or a.shape != shape or a.strides != strides:
                return super().step_one(state, action)  # it converts the array, or words the error
            parts.append(a)
        t, n, seq, start = state.t.item(), state.length.item(), state.seq.item(), state.start.item()
        index = start + t + 1  # the predicted frame (t < n: a single env steps no ended episode)
        # the closed loop's advance (ClosedLoop.advance of one slot, every feature fed) and the next observation's
        # gather into its row of the episode copy (EpisodeTables.loop_observation) are the compiled pass's
        loop = self._loop
        nxt = -1 if t + 1 >= self.seed_frames else seq * self._steps_per_row + start + min(t + 1, n - 1)
        shown = ep.loop_row(t + 1)  # row n after the final step: the observation shown then
        bad, out, err = self._euler_step.step_one(
            tuple(parts), self._action_flat, seq * self.ground_truth.shape[1] + index, self._unnormalize,
            self._gt_rows, self._columns[0], (state.loop, loop.rows, nxt, loop.gather_index, shown))
        if out is None:  # before anything of the step is changed
            raise self._non_finite(bad)
        targets = ep.step_target_rows(t)  # slot 0's, as the batched path unbatches them
        info: dict[str, Any] = {key: targets[name] for key, name in self._target_keys}
        info["euler_error"] = np.float64(err)
        info["frame"] = out[1]
        info["prediction"] = out[0]
        info["forecast_step"] = self._int64s[t - (self.seed_frames - 1)] if t >= self.seed_frames - 1 else _MINUS_ONE
        info["window"] = self._window[0]
        info["frame_index"] = self._int64s[index]
        info["t"] = t
        state.t[0] = t + 1
        return ep.loop_observation(self, state, t + 1, written=True), -err, t + 1 >= n, info

    # ------------------------------------------------------------------ the vector env's gathers (B > 1)
    def _build_batch_plan(self) -> tuple[Any, Any, Any]:
        """What the batched :meth:`targets` and :meth:`observe` read, built once: ``(targets, observation,
        per-sequence tables)``. ``targets`` = the target tables side by side, ((S*T, W) table, per target name
        (name, start, stop, per-slot shape)); ``observation`` = per observation key, in the space's order, (key,
        source, start, stop, per-slot shape), source None for the closed loop's gather (its spans), else the dtype
        of the per-sequence table (:meth:`~srnn_envs.core.STGraphTask._per_sequence_tables`) holding it; each None
        where the layout is not of that form (then the generic paths run)."""
        rows = self._target_rows
        targets = None
        if len({v.dtype for v in rows.values()}) == 1:
            widths = np.cumsum([0] + [int(np.prod(v.shape[1:])) for v in rows.values()])
            table = np.concatenate([v.reshape(v.shape[0], -1) for v in rows.values()], axis=1)
            targets = table, tuple((k, int(a), int(b), v.shape[1:]) for (k, v), a, b in zip(rows.items(), widths[:-1], widths[1:]))
        loop, joined, where = self._loop, *self._per_sequence_tables()
        observation: list[tuple[str, Any, int, int, tuple[int, ...]]] | None = []
        for key, index, _table, by_row, given in loop.layout if loop.gather_index is not None else ():
            if index is not None and given is None:
                observation.append((key, None, *loop.spans[key]))
            elif index is None and not by_row and key in where:
                observation.append((key, *where[key]))
            else:
                observation = None
                break
        self._batch_plan = targets, observation if loop.gather_index is not None else None, joined
        return self._batch_plan

    def step_batch(
        self, state: EpisodeState, action: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """The vector env's step (more than one slot) in one compiled pass where the single env's fused step
        applies (a Dict action, every feature fed back, the compiled error, no hook overridden): the action's
        check and layout, the error's first pass, the targets' gather, the closed loop's advance and the clock
        (:meth:`EulerStepError.env_step_loop`), then the error's other passes; the same values (bit for bit),
        types and info as the generic step (:meth:`~srnn_envs.core.STGraphTask.step_batch`), which runs otherwise."""
        B = state.seq.shape[0]
        if B == 1 or not self._fused or not self._euler_step.compiled or type(action) is not dict:
            return super().step_batch(state, action)
        plan = (self._batch_plan or self._build_batch_plan())[0]
        if plan is None:
            return super().step_batch(state, action)
        self.check_action(action, B)
        # the next observation's gather in the same pass, into a free set of the pool (observe hands it out, the
        # slots reset in between gathered again)
        pool = self._pool(B)
        held = pool.free_set() if pool is not None else None
        bad, out = self._euler_step.env_step_loop(
            self._action_parts, self._action_flat, state.seq, state.start, state.t, state.length,
            self.ground_truth.shape[1], self.seed_frames, self._unnormalize, self._gt_rows, self._columns,
            state.loop, self._loop.rows, self._steps_per_row, plan[0],
            None if held is None else (pool.runs, held.block))
        if out is None:  # before anything of the step is changed
            raise self._non_finite(bad)
        if held is not None:
            pool.pend(state, held)
        pred, frame, idx, step, err, block, t_before, done = out
        spans = self._target_spans
        if spans is None:
            where = {name: (a, b, shape) for name, a, b, shape in plan[1]}
            spans = self._target_spans = tuple((key, *where[name]) for key, name in self._target_keys)
        info = self._step_info({key: block[:, a:b].reshape((B,) + shape) for key, a, b, shape in spans}, err, frame,
                               pred, step, idx)
        info["t"] = t_before
        return -err, done, info

    def _pool(self, B: int) -> "_ObservationPool | None":
        """The vector step's recycled observations for B slots (None where the observation is not of the batch
        plan's form)."""
        pool = self._obs_pool
        if pool is None or pool.batch != B:
            plan = self._batch_plan or self._build_batch_plan()
            if plan[1] is None:
                return None
            pool = self._obs_pool = _ObservationPool(B, self._loop.gather_index, plan[1], plan[2])
        return pool

    def targets(self, state: EpisodeState) -> dict[str, np.ndarray]:
        """As the generic targets; with more than one slot one gather of the side-by-side target rows, each key a
        view of that fresh block (one gather instead of one per node type)."""
        B = state.seq.shape[0]
        if B > 1:
            plan = (self._batch_plan or self._build_batch_plan())[0]
            if plan is not None:
                block = np.take(plan[0], self.rows(state), axis=0)
                return {k: block[:, a:b].reshape((B,) + shape) for k, a, b, shape in plan[1]}
        return super().targets(state)

    def observe(self, state: EpisodeState, slot: int | None = None) -> dict[str, np.ndarray]:
        """As the generic observe; for every slot of a batch (``slot`` None, more than one slot) the closed loop's
        one gather and one gather of the per-sequence tables (the masks) per dtype, each key a view of those fresh
        blocks (the same values)."""
        B = state.seq.shape[0]
        if slot is None and B > 1:
            plan = self._batch_plan or self._build_batch_plan()
            if plan[1] is not None:
                pool = self._pool(B)
                held, stale = pool.take_pending(state)  # the step's gather, made in its compiled pass
                if held is not None and stale is not None:  # slots reset since: gathered again
                    held.block[stale] = state.loop[stale][:, self._loop.gather_index]
                if held is None:
                    held = pool.free_set()
                    if held is not None:  # the arrays of an observation no one holds any more, written again
                        gather_columns(state.loop, pool.runs, held.block)
                if held is not None:
                    for d, table in plan[2].items():
                        np.take(table, state.seq, axis=0, out=held.masks[d], mode="clip")  # seq is in range
                    return held.obs
                blocks: dict[Any, np.ndarray] = {d: table[state.seq] for d, table in plan[2].items()}
                blocks[None] = state.loop[:, self._loop.gather_index]
                return {k: blocks[src][:, a:b].reshape((B,) + shape) for k, src, a, b, shape in plan[1]}
        return super().observe(state, slot)


class _ObservationSet:
    """One observation of the vector env's batch (B slots): its closed-loop block (B, K) float32, its mask blocks
    per dtype (B, W) and the dict of views of them in the space's order, built once; :meth:`free` says whether
    nothing outside holds any of them (every reference count as when built, as
    :meth:`~srnn_envs.core.EpisodeTables.free` does for a single env's episode copy)."""

    def __init__(self, B: int, K: int, plan: Sequence[tuple[str, Any, int, int, tuple[int, ...]]],
                 tables: Mapping[Any, np.ndarray]) -> None:
        self.block = np.empty((B, K), np.float32)
        self.masks = {d: np.empty((B,) + t.shape[1:], t.dtype) for d, t in tables.items()}
        blocks: dict[Any, np.ndarray] = {None: self.block, **self.masks}
        self.obs = {k: blocks[src][:, a:b].reshape((B,) + shape) for k, src, a, b, shape in plan}
        self._owned = (self.block, *self.masks.values())
        self._views = tuple(self.obs.values())
        del blocks  # no local name holds an array when the counts are taken
        self._counts = self._now()

    def _now(self) -> tuple[Any, ...]:
        count = sys.getrefcount
        return tuple(map(count, self._owned)), sum(map(count, self._views)), count(self.obs), len(self.obs)

    def free(self) -> bool:
        # the dict first: the set a loop still holds (its last observation) is told apart by one count
        return sys.getrefcount(self.obs) == self._counts[2] and self._now() == self._counts


class _ObservationPool:
    """The vector env's observations (:meth:`MocapForecastTask.observe` of every slot): a few
    :class:`_ObservationSet` handed out in turn, each written again only when nobody holds any of its arrays or its
    dict (what a user keeps stays as it was, as a fresh observation would: a loop that keeps the last observation
    or two cycles over two or three sets). When every set is held and there are :attr:`LIMIT` of them, the
    observation is a fresh one (``free_set`` None). A copy of the task (``copy.deepcopy``, pickle) starts with no
    set."""

    LIMIT = 4

    def __init__(self, batch: int, gather_index: np.ndarray, plan: Sequence[tuple[str, Any, int, int, tuple[int, ...]]],
                 tables: Mapping[Any, np.ndarray]) -> None:
        self.batch, self._plan, self._tables = batch, tuple(plan), dict(tables)
        self._K = int(gather_index.size)
        self.runs = index_runs(gather_index)  # the closed loop's gather as runs of columns (kernel.gather_columns)
        self.sets: list[_ObservationSet] = []
        #: a step's gather for the next observation: (state, set, slots reset since or None)
        self._pending: tuple[EpisodeState, _ObservationSet, list[np.ndarray]] | None = None

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["sets"], state["_pending"] = [], None
        return state

    def pend(self, state: EpisodeState, held: _ObservationSet) -> None:
        """``held`` (from :meth:`free_set`, not handed out) holds ``state``'s next observation, its closed-loop block
        gathered by the step."""
        self._pending = (state, held, [])

    def reset(self, state: EpisodeState, slots: np.ndarray) -> None:
        if self._pending is not None and self._pending[0] is state:
            self._pending[2].append(np.asarray(slots))

    def take_pending(self, state: EpisodeState) -> tuple[_ObservationSet | None, np.ndarray | None]:
        """The set a step gathered ``state``'s observation into (None: no step did since the last observation)
        and the slots reset since (their rows stale; None: none)."""
        pending, self._pending = self._pending, None
        if pending is None or pending[0] is not state:
            return None, None
        stale = pending[2]
        return pending[1], (np.unique(np.concatenate(stale)) if stale else None)

    def free_set(self) -> _ObservationSet | None:
        for held in self.sets:
            if held.free():
                return held
        if len(self.sets) >= self.LIMIT:
            return None
        held = _ObservationSet(self.batch, self._K, self._plan, self._tables)
        self.sets.append(held)
        return held


# ---------------------------------------------------------------------------------------------------- the envs
class MocapForecastEnv(STGraphEnv):
    """Human3.6M motion forecasting, closed loop after the seed frames.

    ## Description
    One episode is one window of a 25 Hz exp-map sequence of ``subject``: ``seed_frames`` ground-truth frames, then
    ``horizon`` forecast frames (see the module docstring for the time line). The st-graph is the paper's
    (``env.unwrapped.stgraph``: torso, two arms, two legs; node types torso, arm, leg).

    ## Observation Space
    ``Dict``: ``node:torso`` (1, 18), ``node:arm`` (2, 10), ``node:leg`` (2, 8) normalised node features (sizes on
    the real data), ``edge:<type>`` the concatenation edge features, and all-ones masks. During the seed frames the
    features are the ground truth's; afterwards they are built from the agent's previous action.

    ## Action Space
    ``Dict`` of ``node:<type>`` -> Box (N, F) float32: the predicted next frame per node type, normalised with
    ``env.unwrapped.task.stats`` (a trained model's statistics when ``stats=`` was given). ``action_format="flat"``:
    the same values as one Box (torso, arms, legs; each node's features in turn).

    ## Rewards
    Minus the Euler-angle error of the predicted frame against the ground truth (the protocol's metric, float64: the
    prediction mapped back to 99 columns, Euler angles, columns 0-5 zeroed, the window's columns whose ground-truth
    std over the forecast exceeds 1e-4). ``info``: ``euler_error``, ``frame`` (the ground truth, 99 columns, as the
    evaluation sees it), ``prediction`` (the action in 99 columns), ``target:<type>`` (normalised ground truth),
    ``forecast_step`` (k >= 0 when the action predicts forecast frame k, -1 during the seed), ``window`` (protocol
    window index, -1 for a random window), ``frame_index`` (25 Hz index of the predicted frame).

    ## Episode End
    Terminates after ``seed_frames + horizon - 1`` steps (the prediction of the last forecast frame); never truncates.

    ## Arguments
    ``actions`` (names or a comma-separated string; default the paper's four), ``data_root`` (the folder holding
    ``dataset/S*/``; None reads ``$SRNN_H36M_ROOT``, else the synthetic source; "synthetic" forces the synthetic
    source), ``subject`` (default "S5"),
    ``seed_frames`` (50), ``horizon`` (100), ``protocol`` (replay the standard test windows in order),
    ``stats`` (NormStats, its dict or an .npz; default: fitted on the other subjects' frames of these actions),
    ``train_subjects`` (fit on exactly these; every file must exist), ``source_seed`` and ``synthetic_frames`` (the
    synthetic source), ``action_format`` ("dict" or "flat"), ``skeleton`` (a skeleton file, a shipped name such
    as "h36m_legs", or a dict: another data set's columns, nodes, layout and subjects; default Human3.6M's),
    ``render_mode`` ("rgb_array": the current pose beside
    the ground truth).

    Reset: ``reset(seed=...)`` draws random windows reproducibly and restarts the protocol replay at its first
    window; options ``protocol``, ``window``, ``sequence``, ``start`` (:meth:`MocapForecastTask.reset_slots`).

    ## Version History
    * v0: initial version
    """

    _records_steps = True  # while rendering, STGraphEnv.step hands each step to record_step (no step layer)

    def __init__(self, task: MocapForecastTask, render_mode: str | None = None) -> None:
        super().__init__(task, render_mode=render_mode)
        self._last_info: dict[str, Any] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self.task.rewind()
        self._last_info = None
        return super().reset(seed=seed, options=options)

    def record_step(self, action: Any, out: tuple) -> None:
        self._last_info = out[4]  # what render draws

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from .skeleton import render_pose_rgb

        task: MocapForecastTask = self.task
        st = self._state
        if self._last_info is None:  # just reset: the first seed frame
            frame = task.ground_truth[st.seq[0], st.start[0]]
            return render_pose_rgb(frame, frame, title="seed frame 0", skeleton=task.skeleton)
        info = self._last_info
        k = int(info["forecast_step"])
        title = f"forecast frame {k}" if k >= 0 else f"seed frame {int(info['t']) + 1}"
        return render_pose_rgb(info["prediction"], info["frame"], title=title, skeleton=task.skeleton)


class MocapForecastVectorEnv(STGraphVectorEnv):
    """B windows stepped in one numpy operation; a seeded reset restarts the protocol replay (slot k gets window k)."""

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            self.task.rewind()
        obs, info = super().reset(seed=seed, options=options)
        info["window"] = self.task._window.copy()
        info["first_target"] = self._state.start + self.task.seed_frames
        return obs, info


MocapForecastEnv.vector_class = MocapForecastVectorEnv  # what STGraphVectorEnv.sharing builds over its task


def make_env(render_mode: str | None = None, **kwargs: Any) -> MocapForecastEnv:
    """Entry point of ``srnn/MocapForecast-v0``; kwargs go to :class:`MocapForecastTask`."""
    return MocapForecastEnv(MocapForecastTask(**kwargs), render_mode=render_mode)


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> MocapForecastVectorEnv:
    """Vector entry point: ``gymnasium.make_vec("srnn_envs:srnn/MocapForecast-v0", num_envs=B,
    vectorization_mode="vector_entry_point", ...)``."""
    if kwargs.pop("render_mode", None) is not None:
        raise ValueError("the native vector env does not render; use make_env(render_mode='rgb_array')")
    limit = pop_episode_limit(kwargs)  # gymnasium.make_vec passes the spec's
    task = MocapForecastTask(**kwargs)
    check_episode_limit(limit, task.episode_length, "srnn/MocapForecast-v0")
    return MocapForecastVectorEnv(task, num_envs)


# ---------------------------------------------------------------------------------------------------- evaluation
@dataclass
class ProtocolResult:
    """Per action the per-window forecast errors (8, H) float64, their mean (H,) and the table at the horizons."""

    subject: str
    errors: dict[str, np.ndarray]

    @property
    def mean(self) -> dict[str, np.ndarray]:
        return {a: mean_over_windows(e) for a, e in self.errors.items()}

    def table(self, ms: Iterable[int] = tuple(MS_FRAMES), rate: float = 25.0) -> dict[str, dict[int, float]]:
        """``{action: {ms: error}}`` (the paper's table); ``rate``: the forecast frames' rate (the skeleton's
        ``target_rate``, 25 Hz for Human3.6M)."""
        ms = tuple(ms)
        return {a: at_horizons(m, ms, rate) for a, m in self.mean.items()}


def _as_policy(predictor: Any) -> tuple[Callable[[int], None], Callable[[Any], Any]]:
    if hasattr(predictor, "act"):
        return getattr(predictor, "reset", lambda n: None), predictor.act
    if callable(predictor):
        return (lambda n: None), predictor
    raise TypeError("predictor must have act(observation) (the Predictor interface) or be a callable obs -> action")


def play_protocol(env: MocapForecastVectorEnv, predictor: Any) -> dict[str, Any]:
    """Play every window of a protocol vector env (one slot per window) once, all in one batch.

    ``predictor``: as for :func:`evaluate_protocol`. Returns ``errors`` (W, H) (the env's per-step Euler error),
    ``forecasts`` (W, H, 99) (the env's raw-scale ``info["prediction"]``), ``truth`` (W, H, 99) and ``seed``
    (W, S, 99) (ground truth as evaluated), and ``actions`` (per window its action), windows in protocol order
    (action by action, 8 each).
    """
    task: MocapForecastTask = env.task
    W, H, S = len(task.windows), task.horizon, task.seed_frames
    if env.num_envs != W:
        raise ValueError(f"play_protocol: the vector env has {env.num_envs} slots; it needs one per window ({W})")
    reset, act = _as_policy(predictor)
    obs, _ = env.reset(seed=0, options={"protocol": True})
    reset(W)
    errors = np.full((W, H), np.nan)
    forecasts = np.zeros((W, H, task.skeleton.columns))
    truth = np.zeros((W, H, task.skeleton.columns))
    for _ in range(task.episode_length):
        obs, _, _, _, info = env.step(act(obs))
        k = np.asarray(info["forecast_step"])
        rows = np.flatnonzero(k >= 0)
        w = np.asarray(info["window"])[rows]
        errors[w, k[rows]] = info["euler_error"][rows]
        forecasts[w, k[rows]] = info["prediction"][rows]
        truth[w, k[rows]] = info["frame"][rows]
    if np.isnan(errors).any():
        raise RuntimeError("play_protocol: some forecast frames were never scored")  # an env bug, not user input
    seed = np.stack([task.ground_truth[ep.seq, ep.start : ep.start + S] for ep in task.windows])
    return {"errors": errors, "forecasts": forecasts, "truth": truth, "seed": seed,
            "actions": [ep.action for ep in task.windows]}


def evaluate_protocol(predictor: Any, env: MocapForecastVectorEnv | None = None, **env_kwargs: Any) -> ProtocolResult:
    """Play every standard test window once, all in one batch, and collect the forecast errors.

    ``predictor``: anything with ``reset(num_envs)`` and ``act(obs) -> action`` (e.g.
    :class:`srnn_models.predictor.ModelPredictor`) or a callable obs -> action, applied to batched observations.
    ``env``: a vector env built with ``make_vector_env(num_envs=len(windows), ...)``; else one is built from
    ``env_kwargs`` (``protocol`` is forced on).
    """
    if env is None:
        env_kwargs = {**env_kwargs, "protocol": True}
        probe = MocapForecastTask(**env_kwargs)
        env = MocapForecastVectorEnv(probe, len(probe.windows))
    elif env_kwargs:
        raise ValueError("give either env= or env kwargs, not both")
    task: MocapForecastTask = env.task
    errors = play_protocol(env, predictor)["errors"]
    out = {}
    for i, a in enumerate(task.actions):
        out[a] = errors[i * N_WINDOWS : (i + 1) * N_WINDOWS]
    return ProtocolResult(task.subject, out)


def protocol_errors_from_episodes(episodes: Sequence[Any], actions: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """Forecast errors ``{action: (windows, H)}`` from played single-env episodes (objects with ``reset_info`` and
    ``infos``, as :func:`srnn_models.predictor.rollout` returns), in the order played; windows of an action in
    protocol order when the episodes replayed the protocol."""
    per: dict[str, list[np.ndarray]] = {}
    for ep in episodes:
        info0 = ep.reset_info
        steps = [(int(i["forecast_step"]), float(i["euler_error"])) for i in ep.infos if int(i["forecast_step"]) >= 0]
        e = np.full(int(info0["horizon"]), np.nan)
        for k, v in steps:
            e[k] = v
        if np.isnan(e).any():
            raise ValueError(f"episode of {info0.get('action')} window {info0.get('window')} was not played to its end")
        per.setdefault(str(info0["action"]), []).append(e)
    order = list(actions) if actions is not None else list(per)
    return {a: np.stack(per[a]) for a in order}


def load_source(
    data_root: str | os.PathLike | None,
    subjects: Iterable[str | int],
    actions: Iterable[str],
    subactions: Iterable[int] | None = (1, 2),
    seed: int = 0,
    skeleton: Skeleton | str | None = None,
    **synthetic_kwargs: Any,
) -> dict[tuple[str, str, int], np.ndarray]:
    """The real loader when a root is given (argument or ``$SRNN_H36M_ROOT``), else
    :func:`~srnn_envs.mocap.synthetic.synthetic_h36m` (subactions 1 and 2 for ``subactions=None``)."""
    if resolve_root(data_root) is not None:
        return load_h36m(data_root, subjects, actions, subactions, skeleton)
    return synthetic_h36m(subjects, actions, seed=seed, subactions=subactions or (1, 2), skeleton=skeleton,
                          **synthetic_kwargs)
