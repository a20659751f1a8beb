"""Cross-validation folds for maneuver anticipation.

The authors' released "five folds" share one test set (a bug in the original split, see
:func:`srnn_envs.driving.data.released_split`); :func:`stratified_folds` builds a real stratified k-fold
split: every sequence is in exactly one test fold and every class is spread over the folds as evenly as possible.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["stratified_folds", "fold_splits", "stratified_holdout", "check_partition"]


def stratified_folds(labels: Sequence[int] | np.ndarray, k: int = 5, seed: int = 0) -> list[np.ndarray]:
    """``k`` disjoint test folds (sorted index arrays) covering ``range(len(labels))``.

    Each class's indices are shuffled with ``np.random.default_rng(seed)`` and dealt round-robin, the dealing
    starting where the previous class stopped, so fold sizes differ by at most one and per-class counts by at most one.
    """
    y = np.asarray(labels, dtype=np.int64)
    if k < 2:
        raise ValueError(f"stratified_folds: k must be >= 2, got {k}")
    if len(y) < k:
        raise ValueError(f"stratified_folds: {len(y)} sequences cannot fill {k} folds")
    rng = np.random.default_rng(seed)
    folds: list[list[int]] = [[] for _ in range(k)]
    offset = 0
    for c in np.unique(y):
        idx = rng.permutation(np.flatnonzero(y == c))
        for j, i in enumerate(idx):
            folds[(offset + j) % k].append(int(i))
        offset = (offset + len(idx)) % k
    return [np.array(sorted(f), dtype=np.int64) for f in folds]


def fold_splits(labels: Sequence[int] | np.ndarray, k: int = 5, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """(train indices, test indices) for each of the ``k`` stratified folds."""
    n = len(labels)
    out = []
    for test in stratified_folds(labels, k, seed):
        mask = np.ones(n, dtype=bool)
        mask[test] = False
        out.append((np.flatnonzero(mask), test))
    return out


def stratified_holdout(
    indices: Sequence[int] | np.ndarray, labels: Sequence[int] | np.ndarray, fraction: float = 0.2, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Split ``indices`` (into ``labels``) into (fit, validation) with about ``fraction`` of each class held out
    (at least one per class that has two or more members). Used to choose thresholds on training folds only."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"stratified_holdout: fraction must be in (0, 1), got {fraction}")
    idx = np.asarray(indices, dtype=np.int64)
    y = np.asarray(labels, dtype=np.int64)[idx]
    rng = np.random.default_rng(seed)
    val: list[int] = []
    for c in np.unique(y):
        members = rng.permutation(idx[y == c])
        n_val = int(round(fraction * len(members)))
        if len(members) >= 2:
            n_val = min(max(n_val, 1), len(members) - 1)
        else:
            n_val = 0
        val.extend(int(i) for i in members[:n_val])
    val_arr = np.array(sorted(val), dtype=np.int64)
    fit = np.setdiff1d(idx, val_arr)
    return fit, val_arr


def check_partition(test_folds: Sequence[np.ndarray], n: int) -> None:
    """Raise ValueError unless ``test_folds`` are pairwise disjoint and cover ``range(n)`` exactly."""
    seen = np.zeros(n, dtype=np.int64)
    for f in test_folds:
        f = np.asarray(f, dtype=np.int64)
        if f.size and (f.min() < 0 or f.max() >= n):
            raise ValueError(f"check_partition: fold holds an index outside [0, {n})")
        np.add.at(seen, f, 1)
    if np.any(seen > 1):
        raise ValueError(f"check_partition: {int((seen > 1).sum())} sequences are in more than one test fold")
    if np.any(seen == 0):
        raise ValueError(f"check_partition: {int((seen == 0).sum())} sequences are in no test fold")
