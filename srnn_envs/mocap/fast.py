"""The mocap env's fast path: the callers of the compiled kernels (:mod:`srnn_envs.mocap.kernel`), in one room.

:class:`EulerStepError` scores a step's predicted frames against precomputed ground-truth angles with the kernels,
bit for bit :mod:`srnn_envs.mocap.metrics` (the definition, which the evaluation calls); :func:`kernel_matches_numpy`
probes once per process whether the kernels give numpy's bits on this machine. :class:`CompiledSteps` is the part of
:class:`~srnn_envs.mocap.env.MocapForecastTask` that uses them: the single env's fused step, the vector env's step in
one compiled pass, its one-gather targets and observations (recycled in an :class:`_ObservationPool`). Which path a
task takes is chosen once, at construction, by :meth:`CompiledSteps.use_compiled`: the compiled one where the probe
says the bits match and ``SRNN_COMPILED`` (:mod:`srnn_envs.compiled`) does not switch it off, else the generic numpy
path of :class:`~srnn_envs.core.STGraphTask`, with the same values. ``tests/test_mocap_kernel.py`` and
``tests/test_single_step.py`` compare the two bit for bit wherever the compiled path is used.
"""

from __future__ import annotations

import sys
from typing import Any, Mapping, Sequence

import numpy as np

from ..compiled import compiled_enabled, numpy_path_note
from ..episodes import EpisodeState
from .kernel import (
    _AT, _ASIN, _D, _E2, _FRAME, _MISSING, _OVER, _PLANES, _R01, _R02, _RAW, _SIN_ARG, _X, _Y, _ZERO, _error_one,
    _euler_pairs, _rotation_parts, _rows_error, _step_loop, _step_one, _step_parts, gather_columns, index_runs,
    window_columns,
)
from .metrics import (
    DEFAULT_IGNORE, column_groups, euler_columns, euler_rows_error, joint_columns, scored_euler, step_euler_error,
)

__all__ = ["EulerStepError", "kernel_matches_numpy", "CompiledSteps"]

_FLOAT32 = np.dtype(np.float32)
_MINUS_ONE = np.int64(-1)  # the info's forecast_step during the seed frames

_NO_RUNS, _NO_ROWS = np.zeros((0, 3), np.int64), np.zeros((0, 0), np.float32)  # env_step_loop without a gather


class EulerStepError:
    """The Euler-angle error of one predicted frame per slot against precomputed ground-truth angles, compiled.

    ``gt_euler``: (N, C) float64 ground-truth rows as :func:`~srnn_envs.mocap.metrics.scored_euler` gives them (the
    ``ignore`` columns zeroed); ``joints``: (3J,) the whole joint triplets to convert
    (:func:`~srnn_envs.mocap.metrics.joint_columns`), which must hold every scored column outside 0-2 and ``ignore``
    (:meth:`check_columns`). A call scores ``frame`` (B,) rows of ``gt_euler`` over ``columns`` (B, C) bool per
    slot, exactly as :func:`~srnn_envs.mocap.metrics.step_euler_error` on those frames (bit for bit: see the module
    docstring). Not thread-safe: one scratch block per instance.

    ``compiled``: None (default) uses the kernels where :func:`kernel_matches_numpy` (else the errors come from
    the numpy metric, on the first pass's prediction); False forces the numpy metric.
    """

    def __init__(self, gt_euler: np.ndarray, joints: np.ndarray, ignore: Sequence[int] = DEFAULT_IGNORE,
                 compiled: bool | None = None) -> None:
        self.compiled = kernel_matches_numpy() if compiled is None else bool(compiled)
        self.ignore = tuple(ignore)
        self.gt_euler = np.ascontiguousarray(gt_euler, dtype=np.float64)
        C = self.gt_euler.shape[1]
        self.joints = np.ascontiguousarray(joints, dtype=np.int64)
        if self.joints.ndim != 1 or self.joints.shape[0] % 3 or (self.joints < 3).any() or (self.joints >= C).any():
            raise ValueError(f"EulerStepError: joints must be whole triplets of columns 3..{C - 1}, got {joints!r}")
        # per column (2, C): the plane of the scratch block holding its angle and its joint (_slot_error), or a code
        self.colsrc = np.zeros((2, C), dtype=np.int64)
        self.colsrc[0] = _MISSING
        self.colsrc[0, :3] = _RAW
        k = np.arange(self.joints.shape[0])
        self.colsrc[0, self.joints] = np.array([_AT, _E2, _AT + 1])[k % 3]
        self.colsrc[1, self.joints] = k // 3
        self.colsrc[0, list(ignore)] = _ZERO  # zeroed after the conversion, as scored_euler does
        self._B = -1
        self._one = self._scratch(1)  # step_one's (the single env's), apart from the batch's

    def _scratch(self, B: int) -> tuple[np.ndarray, ...]:
        """A scratch block F (planes, B + k, J) and the planes the numpy calls read and write: F, sin_arg, asin, y,
        x, at, r01, r02, d. The k >= 1 rows past the slots (zeros, and kept zero: a pass reads and writes them as a
        slot at rest) set the planes apart in the cache: with B * J * 8 bytes a multiple of 4096 (B = 128, J = 20)
        every plane starts on the same cache sets, and a slot's pass over its joints, which reads or writes eleven
        planes at once, evicts its own lines."""
        J = self.joints.shape[0] // 3
        F = np.zeros((_PLANES, B + _pad_rows(B, J), J))
        return F, F[_SIN_ARG], F[_ASIN], F[_Y : _Y + 2], F[_X : _X + 2], F[_AT : _AT + 2], F[_R01], F[_R02], F[_D]

    def _buffers(self, B: int) -> None:
        if self._B == B:
            return
        (self._F, self._sin_arg, self._asin, self._y, self._x, self._at, self._r01, self._r02,
         self._d) = self._scratch(B)
        self._I = np.empty((2, B), dtype=np.int64)
        self._B = B

    def check_columns(self, columns: np.ndarray) -> None:
        """Raise when a scored column is a joint column this error does not convert."""
        bad = np.flatnonzero(np.asarray(columns, dtype=bool).any(axis=0) & (self.colsrc[0] == _MISSING))
        if bad.size:
            raise ValueError(f"EulerStepError: columns {bad.tolist()} are scored but their joints are not converted")

    def _finish(self, pred: np.ndarray, columns: np.ndarray, err: np.ndarray) -> None:
        """The passes after the first: numpy's arcsin, the pairs, numpy's arctan2, the errors into ``err``."""
        if not self.compiled:  # the numpy metric itself (the angles of every joint, as scored_euler converts them)
            frame, over = self._I[_FRAME], self._I[_OVER] != 0
            err[:] = euler_rows_error(scored_euler(pred, self.ignore), self.gt_euler[frame], column_groups(columns))
            err[over] = 0.0
            return
        F = self._F
        np.arcsin(self._sin_arg, out=self._asin)  # numpy's, on planes of their own (see the module docstring)
        locks = _euler_pairs(F)
        np.arctan2(self._y, self._x, out=self._at)
        if locks:
            np.arctan2(self._r01, self._r02, out=self._d)
        _rows_error(F, locks, pred, self.colsrc, self.gt_euler, columns, self._I, err)

    def __call__(self, pred: np.ndarray, frame: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """(B,) errors of ``pred`` (B, C) float64 exp-map frames against ``gt_euler[frame]`` over ``columns``."""
        pred = np.ascontiguousarray(pred, dtype=np.float64)
        columns = np.ascontiguousarray(columns, dtype=bool)
        self.check_columns(columns)
        self._buffers(pred.shape[0])
        _rotation_parts(pred, np.asarray(frame, dtype=np.int64), self.joints, self._F, self._I)
        err = np.empty(pred.shape[0])
        self._finish(pred, columns, err)
        return err

    def env_step(
        self, parts: tuple[np.ndarray, ...], flat: np.ndarray, seq: np.ndarray, start: np.ndarray, t: np.ndarray,
        length: np.ndarray, frames: int, seed_frames: int, unnormalize: tuple[np.ndarray, np.ndarray],
        gt_rows: np.ndarray, columns: np.ndarray,
    ) -> tuple[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None]:
        """One mocap env step's scoring (:func:`_step_parts`): ``flat`` (B, D) float32 filled with the action's
        ``parts`` (C-ordered float32 (B, N, F) arrays, the node types in order) side by side, then, when every value
        is finite, fresh arrays: the prediction (B, C), the ground truth ``truth`` (B, C) (rows of ``gt_rows``, the
        frames as evaluated), the predicted frame's 25 Hz ``index`` (B,), the forecast ``step`` (B,) and the error
        (B,) (0 past the episode's end). Returns ``(bad, arrays)``: ``bad`` the first part holding a NaN or an inf
        (then ``arrays`` is None), else -1.

        ``seq``, ``start``, ``t``, ``length`` (B,) int64 the episodes' state; ``frames`` the 25 Hz frames per
        sequence in the tables (row ``seq * frames + index``); ``unnormalize = (ints, floats)`` as
        :func:`_step_parts` reads them; ``columns`` (B, C) bool.
        """
        B, C = flat.shape[0], self.gt_euler.shape[1]
        self._buffers(B)
        pred, truth, err = np.empty((B, C)), np.empty((B, C)), np.empty(B)
        index, step = np.empty(B, dtype=np.int64), np.empty(B, dtype=np.int64)
        bad = _step_parts(parts, seq, start, t, length, frames, seed_frames, *unnormalize, gt_rows, flat, pred, truth,
                          index, step, self._F, self._I)
        if bad >= 0:
            return bad, None
        self._finish(pred, columns, err)
        return bad, (pred, truth, index, step, err)


    def env_step_loop(
        self, parts: tuple[np.ndarray, ...], flat: np.ndarray, seq: np.ndarray, start: np.ndarray, t: np.ndarray,
        length: np.ndarray, frames: int, seed_frames: int, unnormalize: tuple[np.ndarray, np.ndarray],
        gt_rows: np.ndarray, columns: np.ndarray, loop: np.ndarray, rows: np.ndarray, steps_per_row: int,
        targets: np.ndarray, gather: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[int, tuple[np.ndarray, ...] | None]:
        """:meth:`env_step` and the rest of a vector env step in the same first pass (:func:`_step_loop`; compiled
        only): the targets' rows, the closed loop's advance in ``loop`` (B, 2D) float32 from ``rows`` (every feature
        fed back) and the clock ``t`` (advanced in place). Returns ``(bad, arrays)``: ``bad`` the first part holding
        a NaN or an inf (then ``arrays`` is None and nothing but ``flat`` was written), else -1 and fresh arrays:
        :meth:`env_step`'s five, the targets (B, W) (rows of ``targets``, the target tables side by side), the
        clock before the step (B,) and whether each slot's episode ended with it (B,) bool. ``gather = (runs,
        shown)``: also the next observation's gather of every slot into ``shown`` (B, K) float32, the columns of
        ``loop`` after the advance (:func:`gather_columns`)."""
        B, C = flat.shape[0], self.gt_euler.shape[1]
        self._buffers(B)
        pred, truth, err = np.empty((B, C)), np.empty((B, C)), np.empty(B)
        index, step, t_before = np.empty(B, dtype=np.int64), np.empty(B, dtype=np.int64), np.empty(B, dtype=np.int64)
        block, done = np.empty((B, targets.shape[1]), targets.dtype), np.empty(B, dtype=bool)
        runs, shown = gather if gather is not None else (_NO_RUNS, _NO_ROWS)
        bad = _step_loop(parts, seq, start, t, length, frames, seed_frames, *unnormalize, gt_rows, flat, pred, truth,
                         index, step, self._F, self._I, loop, rows, steps_per_row, targets, block, t_before, done,
                         runs, shown, gather is not None)
        if bad >= 0:
            return bad, None
        self._finish(pred, columns, err)
        return bad, (pred, truth, index, step, err, block, t_before, done)

    def step_one(
        self, parts: tuple[np.ndarray, ...], flat: np.ndarray, g: int, unnormalize: tuple[np.ndarray, np.ndarray],
        gt_rows: np.ndarray, columns: np.ndarray, loop: tuple[np.ndarray, np.ndarray, int, np.ndarray, np.ndarray],
    ) -> tuple[int, np.ndarray | None, float]:
        """:meth:`env_step` of one slot whose episode has not ended (the single env's step; compiled only), in
        three compiled calls: ``parts`` the slot's C-ordered float32 (N, F) arrays, ``flat`` (1, D) float32,
        ``g`` the predicted frame's row of the tables (``seq * frames + index``), ``columns`` (C,) bool; ``loop``
        = ``(loop, rows, nxt, gather, shown)`` the closed loop's step as :func:`_step_one` takes it, done when the
        action is finite. Returns ``(bad, out, error)``: ``bad`` the first part holding a NaN or an inf (then
        ``out`` is None), else -1, ``out`` a fresh (2, C) block (the prediction, then the ground truth) and
        ``error`` a float, the bits of :meth:`env_step`'s."""
        F, sin_arg, asin, y, x, at, r01, r02, d = self._one
        out = np.empty((2, self.gt_euler.shape[1]))
        ints, floats = unnormalize
        bad = _step_one(parts, flat, g, ints, floats, gt_rows, out, F, *loop)
        if bad >= 0:
            return bad, None, 0.0
        np.arcsin(sin_arg, out=asin)  # numpy's (see the module docstring)
        locks = _euler_pairs(F)
        np.arctan2(y, x, out=at)
        if locks:
            np.arctan2(r01, r02, out=d)
        return -1, out, _error_one(F, locks, out, self.colsrc, self.gt_euler, g, columns)


def _pad_rows(B: int, J: int, line: int = 64, page: int = 4096) -> int:
    """The fewest rows k >= 1 past B such that the planes of a (planes, B + k, J) float64 block start on distinct
    cache sets (their offsets modulo ``page``, in ``line``-byte lines, all different)."""
    for k in range(1, page // line + 1):
        stride = (B + k) * J * 8
        if len({(p * stride % page) // line for p in range(_PLANES)}) == _PLANES:
            return k
    return 1


_MATCHES: list[bool] = []  # kernel_matches_numpy's answer, once per process


def kernel_matches_numpy() -> bool:
    """Whether the kernels give numpy's bits on this machine, probed once per process through the env's own road
    (:meth:`EulerStepError.env_step`, so no other kernel is compiled for it): 64 random float32 frames, half of
    them with rotation angles near pi, every joint scored, against :func:`~srnn_envs.mocap.metrics.step_euler_error`.

    They do where numpy's 3x3 ``matmul`` is OpenBLAS's FMA chain and its ``sin`` / ``cos`` are the C library's
    (every x86-64 machine with FMA we know of: numpy's wheels ship OpenBLAS). Elsewhere (a numpy with another BLAS,
    a CPU without FMA) :class:`EulerStepError` scores with the numpy metric instead: slower, and still the same
    numbers as the evaluation."""
    if not compiled_enabled():
        return False
    if not _MATCHES:
        rng = np.random.default_rng(0)
        B, C = 64, 99
        gt = rng.normal(scale=1.5, size=(B, C))
        axis = rng.normal(size=(B, 32, 3))
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        angle = np.where(np.arange(B)[:, None, None] < B // 2, rng.uniform(0, 4, (B, 32, 1)),
                         np.pi - rng.uniform(-1e-6, 1e-6, (B, 32, 1)))
        part = (axis * angle).astype(np.float32)  # (B, 32 nodes, 3) = columns 3..98
        pred = np.zeros((B, C))
        pred[:, 3:] = part.reshape(B, 96)
        # in three parts, as the Human3.6M st-graph's three node types: the env's own compiled specialisation
        parts = tuple(np.ascontiguousarray(p) for p in np.split(part, [10, 21], axis=1))
        columns = np.ones((B, C), dtype=bool)
        joints = joint_columns(np.arange(C))
        kernel = EulerStepError(scored_euler(gt), joints, compiled=True)
        unnormalize = (np.concatenate([np.arange(3, C), joints]), np.concatenate([np.ones(96), np.zeros(96 + C)]))
        z = np.zeros(B, dtype=np.int64)
        # seq 0, start b - 1, t 0, length 1: the predicted frame of slot b is row b of the tables
        _, out = kernel.env_step(parts, np.empty((B, 96), np.float32), z, np.arange(B) - 1, z, z + 1, B, 1,
                                 unnormalize, gt, columns)
        _MATCHES.append(out is not None and bool(np.array_equal(out[0], pred))
                        and bool(np.array_equal(out[4], step_euler_error(pred, gt, columns))))
        if not _MATCHES[0]:
            numpy_path_note("srnn/MocapForecast-v0", "its Euler-angle kernels differ from numpy's bits here")
    return _MATCHES[0]


class CompiledSteps:
    """The compiled steps of :class:`~srnn_envs.mocap.env.MocapForecastTask` (a mixin before
    :class:`~srnn_envs.core.STGraphTask`): every method falls back to the generic one (``super()``) where the fast
    path does not apply, with the same values bit for bit."""

    def use_compiled(self, on: bool | None = None) -> bool:
        """Choose the step path, the one place it is chosen (at construction; ``on=False`` forces the numpy path,
        as a test comparing the two does): the compiled kernels where :class:`EulerStepError` uses them, and the
        fused single and vector steps where, moreover, the action is a Dict of the node layout, every feature is
        fed back and no hook of the step is overridden (``_fused``). Returns whether the kernels are used."""
        if on is not None:
            self._euler_step.compiled = bool(on) and self._euler_step.compiled
        self._compiled = bool(self._euler_step.compiled)
        self._fast = self._compiled and bool(self._fused)
        return self._compiled

    def _window_columns(self, seq: int, start: int) -> np.ndarray:
        """(99,) bool: the columns scored in the window starting at ``start`` (std of its target frames), read-only:
        computed once per window (a reset of a random window would spend more on it than on the rest of the reset)."""
        mask = self._column_memo.get((seq, start))
        if mask is None:
            first = start + self.seed_frames
            if self._compiled:  # euler_columns compiled (the same std bits; srnn_envs.mocap.kernel)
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

    def step_one(self, state: EpisodeState, action: Any) -> tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]:
        """The single env's step in one frame: the compiled error of one slot on the action's (N, F) parts as
        given (:meth:`EulerStepError.step_one`), the closed loop's advance, the clock, the episode copy's next
        observation and the info without the batched action dict; the values (bit for bit) and types of the
        batched path (:meth:`~srnn_envs.core.STGraphTask.step_one`), which takes any other action (to convert it
        or word its error) and every step of a subclass that overrides a hook of the step."""
        ep = state.episode
        # the space's keys: as many, each present (get: None is no array)
        if (type(action) is not dict or ep is None or not self._fast or len(action) != len(self._one_parts)):  # the numpy path: the batched one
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
        if B == 1 or not self._fast or type(action) is not dict:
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
