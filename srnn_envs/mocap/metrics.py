"""The Euler-angle error of the Human3.6M forecasting protocol (float64), as the field reports it.

Per window: predictions mapped back to the 99 columns; every exp-map triplet (columns 3..98) converted to a rotation
matrix (Rodrigues) and then to Euler angles with the conventions of the S-RNN Matlab code that Martinez et al.
ported (``expmap2rotmat``, ``rotmat2euler``); columns 0-5 (global translation and rotation) set to zero; the columns
kept are those whose ground-truth std over the window exceeds 1e-4; per frame the L2 norm over those columns. The
table is the mean over the 8 windows at frames 1, 3, 7, 9, 13, 24 (80 .. 1000 ms at 25 Hz).

Ground truth as the published code evaluates it went through normalise -> unnormalise with the training statistics
(its dropped dimensions hold the training mean): :func:`evaluation_ground_truth` does that.
"""

from __future__ import annotations

from typing import Iterable, Mapping, Sequence

import numpy as np

__all__ = [
    "MS_FRAMES",
    "expmap_to_rotmat",
    "rotmat_to_euler",
    "expmap_to_euler",
    "joint_columns",
    "euler_columns",
    "euler_error",
    "step_euler_error",
    "scored_euler",
    "column_groups",
    "euler_rows_error",
    "mean_over_windows",
    "at_horizons",
    "evaluation_ground_truth",
    "format_table",
]

#: milliseconds -> 0-based frame index of the 25 Hz forecast (frame k is (k + 1) * 40 ms ahead).
MS_FRAMES: dict[int, int] = {80: 1, 160: 3, 320: 7, 400: 9, 560: 13, 1000: 24}

_EPS = float(np.finfo(np.float32).eps)  # the published Rodrigues divides by (theta + float32 eps)


#: the cross-product matrix K of u, flattened: K[0,1] = -u2, K[0,2] = u1, K[1,0] = u2, K[1,2] = -u0, K[2,0] = -u1,
#: K[2,1] = u0 (one gather and one product instead of six assignments; a sign flip is exact)
_K_SLOTS = np.array([1, 2, 3, 5, 6, 7])
_K_FROM = np.array([2, 1, 2, 0, 1, 0])
_K_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])
_EYE3 = np.eye(3)


def expmap_to_rotmat(r: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: exp-maps (..., 3) -> rotation matrices (..., 3, 3), float64.

    ``R = I + sin(theta) K + (1 - cos(theta)) K^2`` with K the cross-product matrix of ``r / (theta + eps)``,
    eps the float32 machine epsilon exactly as the published code (so r = 0 gives I).
    """
    r = np.asarray(r, dtype=np.float64)
    if r.shape[-1] != 3:
        raise ValueError(f"expmap_to_rotmat: expected (..., 3) exp-maps, got shape {r.shape}")
    return _rotmat(r)


def _rotmat(r: np.ndarray) -> np.ndarray:
    theta = np.sqrt(np.add.reduce(r * r, axis=-1))  # np.linalg.norm(r, axis=-1), the same operations
    u = r / (theta + _EPS)[..., None]
    K = np.zeros(r.shape[:-1] + (9,))
    K[..., _K_SLOTS] = u[..., _K_FROM] * _K_SIGN
    K = K.reshape(r.shape[:-1] + (3, 3))
    s = np.sin(theta)[..., None, None]
    c = (1.0 - np.cos(theta))[..., None, None]
    return _EYE3 + s * K + c * (K @ K)


def rotmat_to_euler(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> Euler angles (..., 3) = (E1, E2, E3), the S-RNN Matlab convention.

    General case: ``E2 = -asin(R[0,2])``, ``E1 = atan2(R[1,2]/cos E2, R[2,2]/cos E2)``,
    ``E3 = atan2(R[0,1]/cos E2, R[0,0]/cos E2)``. When ``R[0,2]`` is exactly +-1 (gimbal lock): ``E3 = 0``,
    ``d = atan2(R[0,1], R[0,2])``; ``R[0,2] == -1`` gives ``E2 = pi/2, E1 = d``, ``+1`` gives ``E2 = -pi/2, E1 = d``.
    """
    R = np.asarray(R, dtype=np.float64)
    if R.shape[-2:] != (3, 3):
        raise ValueError(f"rotmat_to_euler: expected (..., 3, 3) matrices, got shape {R.shape}")
    out = np.empty(R.shape[:-2] + (3,))
    _euler_into(R, out)
    return out


def _euler_into(R: np.ndarray, out: np.ndarray) -> None:
    """:func:`rotmat_to_euler` of (..., 3, 3) written into ``out`` (..., 3): E1 and E3 come from one ``arctan2``
    of the stacked pairs (element by element the same operations as one call each)."""
    R9 = R.reshape(R.shape[:-2] + (9,))
    r02 = R9[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        e2 = -np.arcsin(np.clip(r02, -1.0, 1.0))
        c2 = np.cos(e2)[..., None]
        e13 = np.arctan2(R9[..., [5, 1]] / c2, R9[..., [8, 0]] / c2)  # (E1, E3)
    lock = np.abs(r02) == 1.0
    if lock.any():
        d = np.arctan2(R9[..., 1], r02)
        e13[..., 1] = np.where(lock, 0.0, e13[..., 1])
        e2 = np.where(lock, np.where(r02 == -1.0, np.pi / 2, -np.pi / 2), e2)
        e13[..., 0] = np.where(lock, d, e13[..., 0])
    out[..., 0::2] = e13
    out[..., 1] = e2


def expmap_to_euler(frames: np.ndarray, columns: np.ndarray | None = None) -> np.ndarray:
    """(..., 99) exp-map frames -> (..., 99) with every triplet of columns 3..98 in Euler angles (columns 0-2 kept).

    ``columns``: only these triplets are converted (:func:`joint_columns`: whole triplets, in order); the other
    columns are copied as given. Each triplet's angles are those of the full conversion, bit for bit (the same
    operations, joint by joint), so a caller that scores only some joints converts only those.
    """
    frames = np.asarray(frames, dtype=np.float64)
    D = frames.shape[-1]
    if D < 6 or D % 3 != 0:
        raise ValueError(f"expmap_to_euler: expected a multiple of 3 columns (99), got {D}")
    out = frames.copy()
    if columns is None:
        lead = frames.shape[:-1] + ((D - 3) // 3, 3)
        _euler_into(_rotmat(frames[..., 3:].reshape(lead)), out[..., 3:].reshape(lead))
        return out
    lead = frames.shape[:-1] + (columns.shape[0] // 3, 3)
    part = np.empty(lead)
    _euler_into(_rotmat(frames[..., columns].reshape(lead)), part)
    out[..., columns] = part.reshape(frames.shape[:-1] + (columns.shape[0],))
    return out


def joint_columns(columns: np.ndarray) -> np.ndarray:
    """The whole joint triplets (columns 3k, 3k + 1, 3k + 2 for k >= 1) that hold any of ``columns``, in order:
    what :func:`expmap_to_euler` must convert to score ``columns``."""
    joints = np.unique(np.asarray(columns, dtype=np.int64) // 3)
    joints = joints[joints >= 1]
    return (3 * joints[:, None] + np.arange(3)).reshape(-1)


#: the columns the Euler-angle error leaves out by default: the root's position and rotation (a skeleton file's
#: ``metric_ignore``, :mod:`srnn_envs.mocap.skeleton_file`, may name others)
DEFAULT_IGNORE: tuple[int, ...] = (0, 1, 2, 3, 4, 5)


def euler_columns(gt_euler: np.ndarray, threshold: float = 1e-4, ignore: Sequence[int] = DEFAULT_IGNORE) -> np.ndarray:
    """Columns scored in a window: those (outside ``ignore``) whose ground-truth Euler std over the window >
    ``threshold``.

    ``gt_euler``: (T, columns) Euler-angle ground truth of the window (the ``ignore`` columns are never scored).
    """
    g = np.array(gt_euler, dtype=np.float64, copy=True)
    g[:, list(ignore)] = 0.0
    return np.flatnonzero(np.std(g, axis=0) > threshold)


def euler_error(
    pred: np.ndarray, gt: np.ndarray, columns: np.ndarray | None = None, ignore: Sequence[int] = DEFAULT_IGNORE
) -> np.ndarray:
    """Per-frame Euler-angle error of one window: (T,) float64.

    ``pred``, ``gt``: (T, 99) exp-map frames (raw scale, 99 columns). Both are converted to Euler angles, the
    ``ignore`` columns (default 0-5) zeroed, and the L2 norm is taken over the columns whose ground-truth std over the window exceeds 1e-4 (or over
    ``columns`` when given, e.g. the columns of the full window while scoring one step).
    """
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if pred.shape != gt.shape or pred.ndim != 2:
        raise ValueError(f"euler_error: pred {pred.shape} and gt {gt.shape} must both be (T, 99)")
    pe, ge = expmap_to_euler(pred), expmap_to_euler(gt)
    pe[:, list(ignore)] = 0.0
    ge[:, list(ignore)] = 0.0
    idx = euler_columns(ge, ignore=ignore) if columns is None else np.asarray(columns, dtype=np.int64)
    return np.sqrt(np.sum((ge[:, idx] - pe[:, idx]) ** 2, axis=1))


def step_euler_error(
    pred: np.ndarray, gt: np.ndarray, columns: np.ndarray, ignore: Sequence[int] = DEFAULT_IGNORE
) -> np.ndarray:
    """Euler-angle error of one frame per slot, batched: (B,) float64.

    ``pred``, ``gt``: (B, 99) exp-map frames; ``columns``: (B, 99) bool, the window's scored columns
    (:func:`euler_columns` of the window's ground truth). The same operations as
    :func:`euler_error` on a whole window (slots sharing a column set are reduced together),
    so a rollout reproduces the directly computed numbers (bit for bit on numpy 2: a lone slot is reduced as one
    row of a 2-row block, because numpy sums a one-row block in another order than the rows of a window).
    """
    columns = np.asarray(columns, dtype=bool)
    return euler_rows_error(scored_euler(pred, ignore), scored_euler(gt, ignore), column_groups(columns))


def scored_euler(frames: np.ndarray, ignore: Sequence[int] = DEFAULT_IGNORE) -> np.ndarray:
    """Exp-map frames -> Euler angles with the ``ignore`` columns (default 0-5) zeroed (as the metric scores them)."""
    e = expmap_to_euler(frames)
    e[..., list(ignore)] = 0.0
    return e


def column_groups(columns: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Slots sharing a column set: ``(rows, block, idx)`` per set, ``block`` the rows reduced together (a lone slot
    twice, see :func:`step_euler_error`), ``idx`` the scored columns."""
    if (columns == columns[:1]).all():
        sets = [np.arange(columns.shape[0])]
    else:
        by_mask: dict[bytes, list[int]] = {}
        for b, key in enumerate(np.packbits(columns, axis=1)):
            by_mask.setdefault(key.tobytes(), []).append(b)
        sets = [np.asarray(v) for v in by_mask.values()]
    return [(rows, rows if rows.size > 1 else np.repeat(rows, 2), np.flatnonzero(columns[rows[0]])) for rows in sets]


def euler_rows_error(pe: np.ndarray, ge: np.ndarray, groups) -> np.ndarray:
    """Per-row Euler error (B,) of :func:`scored_euler` angles ``pe`` / ``ge`` (B, 99) over each group's columns."""
    out = np.zeros(pe.shape[0], dtype=np.float64)
    for rows, block, idx in groups:
        # two indexing steps on purpose: the result's memory order (and so numpy's summation order) is today's
        err = np.sqrt(np.sum((ge[block][:, idx] - pe[block][:, idx]) ** 2, axis=1))
        out[rows] = err[: rows.size]
    return out


def mean_over_windows(errors: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
    """Mean per-frame error over windows: list of (H,) or (W, H) -> (H,)."""
    e = np.asarray(errors, dtype=np.float64)
    if e.ndim != 2:
        raise ValueError(f"mean_over_windows: expected (windows, horizon) errors, got shape {e.shape}")
    return e.mean(axis=0)


def at_horizons(mean_error: np.ndarray, ms: Iterable[int] = tuple(MS_FRAMES), rate: float = 25.0) -> dict[int, float]:
    """``{ms: error}`` at the reported horizons (those that fit the forecast length). Forecast frame k (0-based) is
    ``(k + 1) / rate`` seconds ahead; ``rate`` is the skeleton's ``target_rate`` (25 Hz for Human3.6M:
    :data:`MS_FRAMES`)."""
    mean_error = np.asarray(mean_error, dtype=np.float64)
    out = {}
    for m in ms:
        k = MS_FRAMES[int(m)] if rate == 25.0 and int(m) in MS_FRAMES else int(round(int(m) * rate / 1000.0)) - 1
        if 0 <= k < mean_error.shape[0]:
            out[int(m)] = float(mean_error[k])
    return out


def evaluation_ground_truth(frames: np.ndarray, stats) -> np.ndarray:
    """Ground truth as the published evaluation sees it: ``stats.unnormalize(stats.normalize(frames))`` (the dropped
    dimensions hold the training mean). ``stats`` is a :class:`~srnn_envs.mocap.data.NormStats`."""
    return stats.unnormalize(stats.normalize(frames))


def format_table(results: Mapping[str, Mapping[int, float]], title: str = "") -> str:
    """The paper-style table: one row per action, one column per horizon (ms)."""
    ms = sorted({int(m) for r in results.values() for m in r})
    head = f"{title or 'milliseconds':<16}|" + "|".join(f"{m:>6d} " for m in ms)
    lines = [head, "-" * len(head)]
    for action, r in results.items():
        lines.append(f"{action:<16}|" + "|".join(f"{r[m]:>6.2f} " if m in r else "   n/a " for m in ms))
    return "\n".join(lines)
