"""``srnn/MocapForecast-v0``: Human3.6M motion forecasting as a closed-loop st-graph environment (no torch).

One episode is one window of a 25 Hz exp-map sequence of the test subject: ``seed_frames`` ground-truth frames, then
``horizon`` frames to forecast. The agent predicts the next frame at every step. During the seed frames the
observation is the ground truth; from then on the env runs closed loop, exactly as the evaluation protocol does: the
next observation is built from the agent's own prediction (its node features are the action, its temporal edges
join the previous observation to it). ``protocol=True`` replays the standard test windows of
:mod:`srnn_envs.mocap.protocol` in order, so a rollout gives the published error table
(:func:`srnn_envs.mocap.evaluate.evaluate_protocol`, :func:`~srnn_envs.mocap.evaluate.protocol_errors_from_episodes`).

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
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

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
from .fast import CompiledSteps, EulerStepError
from .metrics import evaluation_ground_truth, joint_columns, scored_euler
from .protocol import default_train_subjects, protocol_windows, window_frames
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
    "load_source",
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


class MocapForecastTask(CompiledSteps, STGraphTask):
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
        self.use_compiled()  # the one choice of the step path (srnn_envs.mocap.fast)
        # the info's int64 scalars, built once (a numpy scalar costs more to make than to look up): 0..frames
        self._int64s = tuple(np.arange(self.ground_truth.shape[1] + 1))
        self._one_parts = tuple((k, shape, np.empty(shape, np.float32).strides) for k, shape in self._action_shapes.items())
        self._batch_plan: tuple[Any, Any, Any] | None = None  # _build_batch_plan, on a batch's first step
        self._obs_pool: Any = None  # the vector step's recycled observations (observe)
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
