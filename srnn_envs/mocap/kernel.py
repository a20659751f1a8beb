"""The compiled per-step Euler-angle error of the mocap env (numba), bit for bit :mod:`srnn_envs.mocap.metrics`.

:mod:`srnn_envs.mocap.metrics` is the definition of the metric (the evaluation calls it); this module computes the
same numbers for the env's step with three compiled loops instead of some thirty small numpy calls. "The same" is
checked bit for bit (``tests/test_mocap_kernel.py``), which fixes every operation and its order:

* Rodrigues as ``metrics._rotmat``: ``theta = sqrt((r0^2 + r1^2) + r2^2)`` (numpy's reduction over a length-3 last
  axis), ``u = r / (theta + eps)``, ``R = (I + sin(theta) K) + (1 - cos(theta)) (K @ K)``, where ``K @ K`` is what
  OpenBLAS's dgemm computes for a 3x3 product: per entry a fused multiply-add chain over k = 0, 1, 2 from a zero
  accumulator (``llvm.fma``; a plain sum of products differs in the last bit for about a third of the entries);
* ``arcsin`` and ``arctan2`` stay numpy calls (two per step, on all slots and joints at once): on AVX-512 machines
  numpy computes them with its own SIMD library, whose last bit differs from the C library's ``asin`` / ``atan2``
  (what compiled code calls) for some 5-10 % of the arguments. ``sin``, ``cos``, ``sqrt`` and the divisions are the
  C library's / IEEE's in both;
* the error as ``metrics.euler_rows_error``: squared differences over the slot's scored columns, summed one column
  after the other, then ``sqrt``. (``ge[block][:, idx]`` there is a column-major block, so ``np.sum(..., axis=1)``
  adds whole columns in turn: per row a plain running sum, not numpy's pairwise order, which it takes on a
  contiguous row.)

The kernels are compiled on first use and cached on disk (``cache=True``, numba's ``__pycache__`` beside this file).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from .metrics import _EPS, DEFAULT_IGNORE

__all__ = ["EulerStepError"]

#: the entries of R the Euler angles read, in the order of the R buffer: R00, R01, R02, R12, R22
_R00, _R01, _R02, _R12, _R22 = range(5)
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


@njit(**_JIT)
def _rotation_parts(pred, jcols, R, sin_arg):
    """Rodrigues of every converted joint of every slot. ``pred`` (B, C) exp-map frames, ``jcols`` (3J,) the joints'
    columns; writes ``R`` (B, J, 5) (R00, R01, R02, R12, R22) and ``sin_arg`` (B, J) = clip(R02, -1, 1)."""
    B = pred.shape[0]
    J = jcols.shape[0] // 3
    for b in range(B):
        for j in range(J):
            r0 = pred[b, jcols[3 * j]]
            r1 = pred[b, jcols[3 * j + 1]]
            r2 = pred[b, jcols[3 * j + 2]]
            theta = math.sqrt((r0 * r0 + r1 * r1) + r2 * r2)
            den = theta + _EPS
            u0, u1, u2 = r0 / den, r1 / den, r2 / den
            # K = [[0, -u2, u1], [u2, 0, -u0], [-u1, u0, 0]] (the sign flips are exact, zeros included)
            k01, k02, k10, k12, k20, k21 = -u2, u1, u2, -u0, -u1, u0
            s = math.sin(theta)
            c = 1.0 - math.cos(theta)
            kk00 = _dot3(0.0, k01, k02, 0.0, k10, k20)
            kk01 = _dot3(0.0, k01, k02, k01, 0.0, k21)
            kk02 = _dot3(0.0, k01, k02, k02, k12, 0.0)
            kk12 = _dot3(k10, 0.0, k12, k02, k12, 0.0)
            kk22 = _dot3(k20, k21, 0.0, k02, k12, 0.0)
            R[b, j, _R00] = (1.0 + s * 0.0) + c * kk00
            R[b, j, _R01] = (0.0 + s * k01) + c * kk01
            r02 = (0.0 + s * k02) + c * kk02
            R[b, j, _R02] = r02
            R[b, j, _R12] = (0.0 + s * k12) + c * kk12
            R[b, j, _R22] = (1.0 + s * 0.0) + c * kk22
            sin_arg[b, j] = -1.0 if r02 < -1.0 else (1.0 if r02 > 1.0 else r02)


@njit(**_JIT)
def _unnormalized_rotation_parts(action, pcols, scale, shift, rest, jcols, pred, R, sin_arg):
    """``pred`` (B, C) = the action (B, D) float32 mapped back to raw columns (``pred[:, pcols] = a * scale + shift``,
    the other columns ``rest``), then :func:`_rotation_parts`."""
    for b in range(action.shape[0]):
        pred[b, :] = rest
        for i in range(pcols.shape[0]):
            pred[b, pcols[i]] = np.float64(action[b, i]) * scale[i] + shift[i]
    _rotation_parts(pred, jcols, R, sin_arg)


@njit(**_JIT)
def _euler_pairs(asin, R, e2, y, x):
    """E2 = -arcsin and the arctan2 arguments of (E1, E3): ``y`` / ``x`` (B, J, 2) = (R12, R01) / c2, (R22, R00) / c2
    with c2 = cos(E2). Returns the number of gimbal locks (|R02| == 1 exactly)."""
    locks = 0
    for b in range(R.shape[0]):
        for j in range(R.shape[1]):
            a = -asin[b, j]
            e2[b, j] = a
            c2 = math.cos(a)
            y[b, j, 0] = R[b, j, _R12] / c2
            y[b, j, 1] = R[b, j, _R01] / c2
            x[b, j, 0] = R[b, j, _R22] / c2
            x[b, j, 1] = R[b, j, _R00] / c2
            if abs(R[b, j, _R02]) == 1.0:
                locks += 1
    return locks


@njit(**_JIT)
def _rows_error(at, e2, d, locks, R, pred, colsrc, gt, frame, columns, err):
    """Per slot b: sqrt of the sum, one column after the other from 0, over its scored columns (``columns[b]``) of
    ``(gt[frame[b], c] - pe_c)^2``, pe_c the prediction's angle (``colsrc[c]`` = 3j + k: joint j's E1, E2, E3),
    its raw value (``_RAW``) or 0 (``_ZERO``, an ignored column). ``d`` (B, J): arctan2(R01, R02), read at locks."""
    for b in range(pred.shape[0]):
        g = frame[b]
        acc = 0.0
        for c in range(columns.shape[1]):
            if not columns[b, c]:
                continue
            src = colsrc[c]
            if src == _RAW:
                p = pred[b, c]
            elif src == _ZERO:
                p = 0.0
            elif src == _MISSING:
                p = np.nan
            else:
                j, k = src // 3, src % 3
                if locks > 0 and abs(R[b, j, _R02]) == 1.0:
                    # gimbal lock: E3 = 0, E2 = +-pi/2, E1 = arctan2(R01, R02) (metrics._euler_into)
                    if k == 0:
                        p = d[b, j]
                    elif k == 1:
                        p = np.pi / 2 if R[b, j, _R02] == -1.0 else -np.pi / 2
                    else:
                        p = 0.0
                elif k == 1:
                    p = e2[b, j]
                else:
                    p = at[b, j, k // 2]
            diff = gt[g, c] - p
            acc += diff * diff
        err[b] = math.sqrt(acc)


class EulerStepError:
    """The Euler-angle error of one predicted frame per slot against precomputed ground-truth angles, compiled.

    ``gt_euler``: (N, C) float64 ground-truth rows as :func:`~srnn_envs.mocap.metrics.scored_euler` gives them (the
    ``ignore`` columns zeroed); ``joints``: (3J,) the whole joint triplets to convert
    (:func:`~srnn_envs.mocap.metrics.joint_columns`), which must hold every scored column outside 0-2 and ``ignore``.
    A call scores ``frame`` (B,) rows of ``gt_euler`` over ``columns`` (B, C) bool per slot, exactly as
    :func:`~srnn_envs.mocap.metrics.step_euler_error` on those frames (bit for bit: see the module docstring).
    """

    def __init__(self, gt_euler: np.ndarray, joints: np.ndarray, ignore: Sequence[int] = DEFAULT_IGNORE) -> None:
        self.gt_euler = np.ascontiguousarray(gt_euler, dtype=np.float64)
        C = self.gt_euler.shape[1]
        self.joints = np.ascontiguousarray(joints, dtype=np.int64)
        if self.joints.ndim != 1 or self.joints.shape[0] % 3 or (self.joints < 3).any() or (self.joints >= C).any():
            raise ValueError(f"EulerStepError: joints must be whole triplets of columns 3..{C - 1}, got {joints!r}")
        self.colsrc = np.full(C, _MISSING, dtype=np.int64)
        self.colsrc[:3] = _RAW
        self.colsrc[self.joints] = np.arange(self.joints.shape[0])
        self.colsrc[list(ignore)] = _ZERO  # zeroed after the conversion, as scored_euler does
        self._B = -1

    def _buffers(self, B: int) -> None:
        if self._B == B:
            return
        J = self.joints.shape[0] // 3
        self._R = np.empty((B, J, 5))
        self._sin_arg = np.empty((B, J))
        self._asin = np.empty((B, J))
        self._e2 = np.empty((B, J))
        self._y = np.empty((B, J, 2))
        self._x = np.empty((B, J, 2))
        self._at = np.empty((B, J, 2))
        self._B = B

    def check_columns(self, columns: np.ndarray) -> None:
        """Raise when a scored column is a joint column this error does not convert."""
        bad = np.flatnonzero(np.asarray(columns, dtype=bool).any(axis=0) & (self.colsrc == _MISSING))
        if bad.size:
            raise ValueError(f"EulerStepError: columns {bad.tolist()} are scored but their joints are not converted")

    def _finish(self, pred: np.ndarray, frame: np.ndarray, columns: np.ndarray) -> np.ndarray:
        np.arcsin(self._sin_arg, out=self._asin)  # numpy's arcsin / arctan2 (see the module docstring)
        locks = _euler_pairs(self._asin, self._R, self._e2, self._y, self._x)
        np.arctan2(self._y, self._x, out=self._at)
        d = np.arctan2(self._R[..., _R01], self._R[..., _R02]) if locks else self._e2
        err = np.empty(pred.shape[0])
        _rows_error(self._at, self._e2, d, locks, self._R, pred, self.colsrc, self.gt_euler, frame, columns, err)
        return err

    def __call__(self, pred: np.ndarray, frame: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """(B,) errors of ``pred`` (B, C) float64 exp-map frames against ``gt_euler[frame]`` over ``columns``."""
        self._buffers(pred.shape[0])
        _rotation_parts(pred, self.joints, self._R, self._sin_arg)
        return self._finish(pred, frame, columns)

    def of_action(
        self, action: np.ndarray, unnormalize: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        frame: np.ndarray, columns: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The prediction (B, C) float64 and its (B,) errors, from ``action`` (B, D) float32 normalised values and
        ``unnormalize = (cols, scale, shift, rest)``: ``pred[:, cols] = float64(a) * scale + shift``, the other
        columns ``rest`` (what ``stats.unnormalize`` computes column by column)."""
        B = action.shape[0]
        self._buffers(B)
        pred = np.empty((B, self.gt_euler.shape[1]))
        _unnormalized_rotation_parts(action, *unnormalize, self.joints, pred, self._R, self._sin_arg)
        return pred, self._finish(pred, frame, columns)
