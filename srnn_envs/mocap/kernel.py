"""The compiled per-step Euler-angle error of the mocap env (numba), bit for bit :mod:`srnn_envs.mocap.metrics`.

:mod:`srnn_envs.mocap.metrics` is the definition of the metric (the evaluation calls it); this module computes the
same numbers for the env's step (:meth:`EulerStepError.env_step`) with three compiled passes and two numpy calls
instead of some forty small numpy calls. "The same" is checked bit for bit (``tests/test_mocap_kernel.py``), which
fixes every operation and its order:

* Rodrigues as ``metrics._rotmat``: ``theta = sqrt((r0^2 + r1^2) + r2^2)`` (numpy's reduction over a length-3 last
  axis), ``u = r / (theta + eps)``, ``R = (I + sin(theta) K) + (1 - cos(theta)) (K @ K)``, where ``K @ K`` is what
  OpenBLAS's dgemm computes for a 3x3 product: per entry a fused multiply-add chain over k = 0, 1, 2 from a zero
  accumulator (``llvm.fma``; a plain sum of products differs in the last bit for about a third of the entries);
* ``arcsin`` and ``arctan2`` stay numpy calls (two per step, on all slots and joints at once, on planes of their
  own: numpy's SIMD loops need inputs and outputs that do not overlap): on AVX-512 machines numpy computes them
  with its own SIMD library, whose last bit differs from the C library's ``asin`` / ``atan2`` (what compiled code
  calls) for some 5-10 % of the arguments. ``sin``, ``cos``, ``sqrt`` and the divisions are the C library's /
  IEEE's in both;
* the error as ``metrics.euler_rows_error``: squared differences over the slot's scored columns, summed one column
  after the other, then ``sqrt``. (``ge[block][:, idx]`` there is a column-major block, so ``np.sum(..., axis=1)``
  adds whole columns in turn: per row a plain running sum, not numpy's pairwise order, which it takes on a
  contiguous row.)

The single env's step (:meth:`EulerStepError.step_one`, one slot) is three compiled calls and the two numpy calls
(the fewest: the numpy calls sit between the compiled ones), its first pass also the closed loop's advance and the
next observation's gather. The vector env's (:meth:`EulerStepError.env_step_loop`) is the same, its first pass also
the targets' gather, the closed loop's advance, the clock and the next observation's gather (the closed loop's
columns as runs, :func:`index_runs`) of every slot; the env gathers the rows of the slots it resets afterwards
again.

Indices computed at run time are cast to unsigned (``_u``): numba tests every signed index for wraparound (a
negative index counts from the end), which keeps a copy loop from running in SIMD lanes. Every such index is in
range by construction.

Where this machine's numpy computes otherwise (another BLAS, a CPU without FMA), :func:`kernel_matches_numpy` (one
probe per process) says so and :class:`EulerStepError` takes the numpy metric for the angles and the error.

Cost of the compilation: the kernels are compiled on first use and cached on disk (``cache=True``: numba's
``__pycache__`` beside this file, or its user-wide cache where that is read-only). On the 2-core development box:
importing numba about 0.5 s, a process's first use with the cache about 0.6 s (numba's own start), the first use
on a machine (compiling) about 4 s.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba import uint64 as _u
from numba.extending import intrinsic

from .metrics import _EPS

__all__ = ["gather_columns", "index_runs", "window_columns"]

#: ``colsrc`` codes of a column outside the converted joints: scored as given (columns 0-2, as expmap_to_euler keeps
#: them), as 0 (an ignored column), or a joint column left unconverted (NaN: ``check_columns`` refuses to score it)
_RAW, _ZERO, _MISSING = -1, -2, -3

_JIT = dict(nogil=True, cache=True, error_model="numpy")  # error_model: IEEE division, as numpy (no Python checks)


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (llvm.fma: the FMA instruction, or the C library's ``fma`` without one)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@njit(inline="always", **_JIT)
def _dot3(a0, a1, a2, b0, b1, b2):
    """One entry of a 3x3 product as OpenBLAS's dgemm kernel computes it (FMA chain over k from +0)."""
    return _fma(a2, b2, _fma(a1, b1, _fma(a0, b0, 0.0)))


# the scratch block F (16, B, J) float64 of one step, one plane per quantity (the numpy calls read and write whole
# planes: contiguous, none overlapping another, as numpy's SIMD loops need)
_R00, _R01, _R02, _R12, _R22 = range(5)  # the entries of R the Euler angles read
_SIN_ARG, _ASIN, _E2 = 5, 6, 7  # clip(R02, -1, 1); its arcsin; E2 = -arcsin
_Y, _X, _AT = 8, 10, 12  # arctan2's arguments (E1, E3) = arctan2((R12, R01) / c2, (R22, R00) / c2): 2 planes each
_D = 14  # arctan2(R01, R02), E1 at a gimbal lock
_PLANES = 15
# the int block I (2, B): per slot the row of the ground-truth tables, and 1 where the slot scores nothing
_FRAME, _OVER = 0, 1


@njit(inline="always", **_JIT)
def _rotation_of(pred, b, jcols, F):
    """Rodrigues of every converted joint of slot b of ``pred`` (B, C) exp-map frames into the R planes of F.

    Three loops over the joints, so that the two without calls can run in SIMD lanes (the same IEEE operations, so
    the same bits): theta and u (into the Y, X planes, free until the pairs), sin and cos (into AT), then R."""
    J = jcols.shape[0] // 3
    for j in range(J):
        r0 = pred[b, _u(jcols[3 * j])]
        r1 = pred[b, _u(jcols[3 * j + 1])]
        r2 = pred[b, _u(jcols[3 * j + 2])]
        theta = math.sqrt((r0 * r0 + r1 * r1) + r2 * r2)
        den = theta + _EPS
        F[_Y, b, j] = r0 / den
        F[_Y + 1, b, j] = r1 / den
        F[_X, b, j] = r2 / den
        F[_X + 1, b, j] = theta
    for j in range(J):
        theta = F[_X + 1, b, j]
        F[_AT, b, j] = math.sin(theta)
        F[_AT + 1, b, j] = 1.0 - math.cos(theta)
    for j in range(J):
        u0, u1, u2 = F[_Y, b, j], F[_Y + 1, b, j], F[_X, b, j]
        s, c = F[_AT, b, j], F[_AT + 1, b, j]
        # K = [[0, -u2, u1], [u2, 0, -u0], [-u1, u0, 0]] (the sign flips are exact, zeros included)
        k01, k02, k10, k12, k20, k21 = -u2, u1, u2, -u0, -u1, u0
        kk00 = _dot3(0.0, k01, k02, 0.0, k10, k20)
        kk01 = _dot3(0.0, k01, k02, k01, 0.0, k21)
        kk02 = _dot3(0.0, k01, k02, k02, k12, 0.0)
        kk12 = _dot3(k10, 0.0, k12, k02, k12, 0.0)
        kk22 = _dot3(k20, k21, 0.0, k02, k12, 0.0)
        F[_R00, b, j] = (1.0 + s * 0.0) + c * kk00
        F[_R01, b, j] = (0.0 + s * k01) + c * kk01
        r02 = (0.0 + s * k02) + c * kk02
        F[_R02, b, j] = r02
        F[_R12, b, j] = (0.0 + s * k12) + c * kk12
        F[_R22, b, j] = (1.0 + s * 0.0) + c * kk22
        F[_SIN_ARG, b, j] = -1.0 if r02 < -1.0 else (1.0 if r02 > 1.0 else r02)


@njit(**_JIT)
def _rotation_parts(pred, frame, jcols, F, I):
    """The first pass over given frames: ``pred`` (B, C), ``frame`` (B,) their ground-truth rows."""
    for b in range(pred.shape[0]):
        I[_FRAME, b] = frame[b]
        I[_OVER, b] = 0
        _rotation_of(pred, b, jcols, F)


@njit(inline="always", **_JIT)
def _flatten_slot(parts, b, flat):
    """Row b of ``flat`` (B, D) float32 = slot b of the parts (B, N, F) side by side, each node's features in turn;
    the index of the first part holding a NaN or an inf there, or -1."""
    bad = -1
    col = 0
    for p in range(len(parts)):
        col, finite = _flatten_part(parts[p][b], flat[b], col)
        if bad < 0 and not finite:
            bad = p
    return bad


@njit(inline="always", **_JIT)
def _flatten_part(a, row, col):
    """``row[col:]`` = the part ``a`` (N, F), each node's features in turn. Returns the next column and whether
    every value is finite."""
    finite = True
    for n in range(a.shape[0]):
        for f in range(a.shape[1]):
            v = a[n, f]
            row[_u(col)] = v
            col += 1
            if finite and not math.isfinite(v):
                finite = False
    return col, finite


@njit(**_JIT)
def _step_parts(parts, seq, start, t, length, frames, seed_frames, ints, floats, gt_rows, flat, pred, truth, index,
                step, F, I):
    """The first pass of a mocap env step (:class:`~srnn_envs.mocap.env.MocapForecastTask`), per slot b:

    * ``flat[b]`` (B, D) float32 = the action's parts (B, N, F) float32 side by side (the node layout);
    * the predicted frame's 25 Hz index ``index[b] = start + min(t, length - 1) + 1``, its ground-truth row
      ``seq * frames + index`` (``I``), ``truth[b]`` = that row of ``gt_rows`` (N, C), ``step[b]`` the forecast step
      (``max(t - (seed_frames - 1), -1)``, -1 past the episode's end, where the slot scores nothing);
    * ``pred[b]`` = the action mapped back to raw columns: ``pred[b, cols] = float64(a) * scale + shift``, the other
      columns ``rest`` (``ints`` = cols (D,) then the joints' columns (3J,); ``floats`` = scale (D,), shift (D,),
      rest (C,));
    * Rodrigues of its joints (F).

    Returns the index of the first part that holds a NaN or an inf (-1: every value finite).
    """
    bad = -1
    for b in range(flat.shape[0]):
        p = _flatten_slot(parts, b, flat)
        if p >= 0 and (bad < 0 or p < bad):
            bad = p
        g = _slot_clock(b, seq, start, t, length, frames, seed_frames, index, step, I)
        _slot_frames(flat, b, g, ints, floats, gt_rows, pred, truth, F)
    return bad


@njit(inline="always", **_JIT)
def _slot_clock(b, seq, start, t, length, frames, seed_frames, index, step, I):
    """Slot b's predicted frame (``index[b]``, 25 Hz), its ground-truth row (``I[_FRAME, b]``, returned), whether it
    scores nothing (``I[_OVER, b]``: past its episode's end) and its forecast step (``step[b]``); see
    :func:`_step_parts`."""
    tb, n = t[b], length[b]
    k = start[b] + min(tb, n - 1) + 1
    index[b] = k
    g = seq[b] * frames + k
    I[_FRAME, b] = g
    over = tb >= n
    I[_OVER, b] = over
    step[b] = -1 if over else max(tb - (seed_frames - 1), -1)
    return g


@njit(inline="always", **_JIT)
def _slot_frames(flat, b, g, ints, floats, gt_rows, pred, truth, F):
    """Slot b's ``truth[b]`` = row g of ``gt_rows``, ``pred[b]`` = ``flat[b]`` mapped back to raw columns (see
    :func:`_step_parts`) and Rodrigues of its joints (F)."""
    D, C = flat.shape[1], pred.shape[1]
    g, D2 = _u(g), _u(2 * D)
    for c in range(C):
        truth[b, c] = gt_rows[g, c]
        pred[b, c] = floats[D2 + _u(c)]
    for i in range(D):
        pred[b, _u(ints[i])] = np.float64(flat[b, i]) * floats[i] + floats[_u(D + i)]
    _rotation_of(pred, b, ints[D:], F)


@njit(**_JIT)
def _step_one(parts, flat, g, ints, floats, gt_rows, out, F, loop, rows, nxt, gather, shown):
    """:func:`_step_parts` of one slot whose episode has not ended, its ground-truth row ``g`` given: ``parts``
    the slot's (N, F) float32 arrays, ``flat`` (1, D), ``out`` (2, C): the prediction, then the ground truth.
    Then, when every value is finite, the single env's closed loop (:meth:`~srnn_envs.core.STGraphTask.closed_loop`
    with every feature fed back, as its ``advance`` and the observation's gather): ``loop`` (1, 2D) float32
    [previous | current] takes the current as the previous and as the current ``flat`` (``nxt`` < 0: past the seed
    frames) or row ``nxt`` of ``rows``, then ``shown[i] = loop[0, gather[i]]``.
    Returns the first part holding a NaN or an inf (nothing but ``flat`` written), or -1."""
    bad = -1
    col = 0
    for p in range(len(parts)):
        col, finite = _flatten_part(parts[p], flat[0], col)
        if bad < 0 and not finite:
            bad = p
    if bad >= 0:
        return bad
    _slot_frames(flat, 0, g, ints, floats, gt_rows, out[:1], out[1:], F)
    D = flat.shape[1]
    for i in range(D):
        loop[0, i] = loop[0, D + i]
    for i in range(D):
        loop[0, D + i] = flat[0, i] if nxt < 0 else rows[nxt, i]
    for i in range(shown.shape[0]):
        shown[i] = loop[0, gather[i]]
    return -1


@njit(**_JIT)
def _step_loop(parts, seq, start, t, length, frames, seed_frames, ints, floats, gt_rows, flat, pred, truth, index,
               step, F, I, loop, rows, steps_per_row, targets, target_block, t_before, done, runs, shown, gather):
    """:func:`_step_parts` of a vector env step, then the rest of the step that depends on nothing but the slots'
    state (:meth:`~srnn_envs.mocap.env.MocapForecastTask.step_batch`), when every value is finite (else nothing but
    ``flat`` is written and the first part holding a NaN or an inf is returned; -1 otherwise). Per slot b:

    * ``target_block[b]`` = row ``seq * steps_per_row + start + min(t, length - 1)`` of ``targets`` (the target
      tables side by side: the step's targets, :meth:`~srnn_envs.core.STGraphTask.rows`);
    * the closed loop's advance with every feature fed back (``ClosedLoop.advance``): ``loop`` (B, 2D) float32
      [previous | current] takes the current as the previous and as the current ``flat[b]`` once ``t + 1 >=
      seed_frames``, else the sequence's next row of ``rows`` (``seq * steps_per_row + start + min(t + 1,
      length - 1)``);
    * the clock: ``t_before[b] = t[b]``, ``t[b] += 1``, ``done[b] = t[b] >= length[b]``;
    * when ``gather``, the next observation's gather: ``shown[b]`` = the columns of ``loop[b]`` (after the advance)
      given by ``runs`` (:func:`gather_columns`).
    """
    B = flat.shape[0]
    bad = -1
    for b in range(B):
        p = _flatten_slot(parts, b, flat)
        if p >= 0 and (bad < 0 or p < bad):
            bad = p
    if bad >= 0:
        return bad
    D, W = flat.shape[1], targets.shape[1]
    for b in range(B):
        tb, n, s0 = t[b], length[b], seq[b] * steps_per_row + start[b]
        g = _slot_clock(b, seq, start, t, length, frames, seed_frames, index, step, I)
        _slot_frames(flat, b, g, ints, floats, gt_rows, pred, truth, F)
        r = _u(s0 + min(tb, n - 1))
        for w in range(W):
            target_block[b, w] = targets[r, w]
        for i in range(D):
            loop[b, i] = loop[b, _u(D + i)]
        if tb + 1 >= seed_frames:
            for i in range(D):
                loop[b, _u(D + i)] = flat[b, i]
        else:
            r = _u(s0 + min(tb + 1, n - 1))
            for i in range(D):
                loop[b, _u(D + i)] = rows[r, i]
        t_before[b] = tb
        t[b] = tb + 1
        done[b] = tb + 1 >= n
        if gather:
            for q in range(runs.shape[0]):
                src, dst, m = _u(runs[q, 0]), _u(runs[q, 1]), _u(runs[q, 2])
                for i in range(m):
                    shown[b, dst + i] = loop[b, src + i]
    return -1


@njit(**_JIT)
def _gather_runs(src, runs, out):
    """``out[b, d : d + n] = src[b, s : s + n]`` for every row b and every run ``(s, d, n)`` of ``runs`` (R, 3):
    a gather of columns given as contiguous runs (a closed loop's observation)."""
    for b in range(src.shape[0]):
        for r in range(runs.shape[0]):
            s, d, n = _u(runs[r, 0]), _u(runs[r, 1]), _u(runs[r, 2])
            for i in range(n):
                out[b, d + i] = src[b, s + i]


def index_runs(index: np.ndarray) -> np.ndarray:
    """(R, 3) int64 ``(source, destination, length)`` of the maximal runs of consecutive values in ``index`` (K,):
    what :func:`gather_columns` reads."""
    index = np.asarray(index, dtype=np.int64).reshape(-1)
    if index.size == 0:
        return np.zeros((0, 3), np.int64)
    cut = np.flatnonzero(np.diff(index) != 1) + 1
    first = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [index.size]])
    return np.stack([index[first], first, ends - first], axis=1).astype(np.int64)


def gather_columns(src: np.ndarray, runs: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out[...] = src[:, index]`` for the ``index`` whose :func:`index_runs` are ``runs`` (compiled, run by run;
    ``src`` and ``out`` 2-D C-ordered of one dtype, B rows each)."""
    _gather_runs(src, runs, out)
    return out


@njit(**_JIT)
def _euler_pairs(F):
    """E2 = -arcsin and the arctan2 arguments of (E1, E3) with c2 = cos(E2). Returns the number of gimbal locks
    (|R02| == 1 exactly)."""
    locks = 0
    for b in range(F.shape[1]):
        for j in range(F.shape[2]):
            a = -F[_ASIN, b, j]
            F[_E2, b, j] = a
            c2 = math.cos(a)
            F[_Y, b, j] = F[_R12, b, j] / c2
            F[_Y + 1, b, j] = F[_R01, b, j] / c2
            F[_X, b, j] = F[_R22, b, j] / c2
            F[_X + 1, b, j] = F[_R00, b, j] / c2
            if abs(F[_R02, b, j]) == 1.0:
                locks += 1
    return locks


@njit(**_JIT)
def _rows_error(F, locks, pred, colsrc, gt, columns, I, err):
    """Per slot b: sqrt of the sum, one column after the other from 0, over its scored columns (``columns[b]``) of
    ``(gt[I[_FRAME, b], c] - pe_c)^2``, pe_c the prediction's angle (``colsrc[:, c]``: its plane of F and joint),
    its raw value (``_RAW``) or 0 (``_ZERO``, an ignored column); 0 where ``I[_OVER, b]``."""
    for b in range(pred.shape[0]):
        err[b] = 0.0 if I[_OVER, b] else _slot_error(F, locks, pred, b, colsrc, gt, I[_FRAME, b], columns[b])


@njit(**_JIT)
def _error_one(F, locks, out, colsrc, gt, g, columns):
    """:func:`_rows_error` of one slot that scores, its ground-truth row ``g`` given: ``out`` (2, C) as
    :func:`_step_one` fills it, ``columns`` (C,) bool. Returns the error."""
    return _slot_error(F, locks, out, 0, colsrc, gt, g, columns)


@njit(inline="always", **_JIT)
def _slot_error(F, locks, pred, b, colsrc, gt, g, columns):
    """Slot b's error against row g of ``gt`` over ``columns`` (C,) bool (see :func:`_rows_error`). ``colsrc``
    (2, C): per column the plane of F that holds its angle (E1 ``_AT``, E2 ``_E2``, E3 ``_AT + 1``) and the joint,
    or a code (``_RAW``, ``_ZERO``, ``_MISSING``)."""
    acc = 0.0
    g = _u(g)
    for c in range(columns.shape[0]):
        if not columns[c]:
            continue
        plane = colsrc[0, c]
        if plane >= 0:
            j = _u(colsrc[1, c])
            p = F[_u(plane), b, j]
            if locks > 0:
                r02 = F[_R02, b, j]
                if abs(r02) == 1.0:
                    # gimbal lock: E3 = 0, E2 = +-pi/2, E1 = arctan2(R01, R02) (metrics._euler_into)
                    if plane == _AT:
                        p = F[_D, b, j]
                    elif plane == _E2:
                        p = np.pi / 2 if r02 == -1.0 else -np.pi / 2
                    else:
                        p = 0.0
        elif plane == _RAW:
            p = pred[b, c]
        elif plane == _ZERO:
            p = 0.0
        else:
            p = np.nan
        diff = gt[g, c] - p
        acc += diff * diff
    return math.sqrt(acc)


@njit(**_JIT)
def _window_columns(g, first, horizon, scored, threshold, out):
    """``out[c]`` = whether column c of the frames ``g[first : first + horizon]`` (T, C) float64 varies: the std
    over those frames (``np.std(..., axis=0)``'s operations and order: per column a running sum from 0 of the
    frames in turn, divided by their number, then the same of the squared deviations, divided, sqrt) >
    ``threshold``, for the columns ``scored`` (C,) bool, else False."""
    C = g.shape[1]
    mean, dev = np.zeros(C), np.zeros(C)
    for i in range(horizon):
        r = _u(first + i)  # unsigned: no wraparound test per element (numba's, for signed indices)
        for c in range(C):
            mean[c] += g[r, c]
    for c in range(C):
        mean[c] = mean[c] / horizon
    for i in range(horizon):
        r = _u(first + i)
        for c in range(C):
            d = g[r, c] - mean[c]
            dev[c] += d * d
    for c in range(C):
        out[c] = scored[c] and math.sqrt(dev[c] / horizon) > threshold


def window_columns(gt_euler: np.ndarray, first: int, horizon: int, scored: np.ndarray,
                   threshold: float = 1e-4) -> np.ndarray:
    """(C,) bool: the columns :func:`~srnn_envs.mocap.metrics.euler_columns` scores in the window
    ``gt_euler[first : first + horizon]`` ((T, C) float64 Euler-angle ground truth, C-contiguous), ``scored``
    (C,) bool the columns outside its ``ignore``; compiled, one pass and no copy, the same std bits, so the same
    mask (``tests/test_mocap_kernel.py``)."""
    if not (gt_euler.ndim == 2 and gt_euler.dtype == np.float64 and gt_euler.flags.c_contiguous and horizon >= 1
            and 0 <= first and first + horizon <= gt_euler.shape[0] and scored.shape == gt_euler.shape[1:]):
        raise ValueError(f"window_columns: frames [{first}, {first + horizon}) of a {gt_euler.shape} "
                         f"{gt_euler.dtype} ground truth (C-contiguous float64), scored {scored.shape}")
    out = np.empty(gt_euler.shape[1], dtype=bool)
    _window_columns(gt_euler, int(first), int(horizon), np.asarray(scored, dtype=bool), float(threshold), out)
    return out


