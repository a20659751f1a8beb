"""The maneuver-anticipation protocol: the paper's settings, the splits of one fold (:func:`split_indices`) and
the cross-validation folds.

The authors' released "five folds" share one test set (a bug in the original split, see
:func:`srnn_envs.driving.data.released_split`); :func:`stratified_folds` builds a real stratified k-fold
split: every sequence is in exactly one test fold and every class is spread over the folds as evenly as possible.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .data import MANEUVERS, ManeuverDataError, ManeuverDataset, released_split, resolve_root

__all__ = ["SETTINGS", "SPLITS", "setting_maneuvers", "split_indices", "stratified_folds", "fold_splits", "stratified_holdout", "check_partition"]

#: the paper's three settings: the classes whose sequences are used (straight is always in)
SETTINGS: dict[str, tuple[str, ...]] = {
    "lane": ("end_action", "lchange", "rchange"),
    "turns": ("end_action", "lturn", "rturn"),
    "all": MANEUVERS,
}
#: "train"/"test": the fold's split; "fit"/"val": the training split cut into a fitting part and a stratified
#: validation part (thresholds and early stopping are chosen on "val", never on "test"); "all": every sequence
SPLITS = ("train", "test", "fit", "val", "all")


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


def split_indices(
    dataset: ManeuverDataset, split: str = "train", fold: int = 0, folds: str = "stratified", k: int = 5,
    seed: int = 0, setting: str = "all", data_root: str | None = None, val_fraction: float = 0.2,
) -> np.ndarray:
    """Indices into ``dataset`` of one split of one fold (see :data:`SPLITS`), restricted to ``setting``'s classes.

    ``folds="stratified"``: :func:`~srnn_envs.driving.protocol.fold_splits` (k folds, ``seed``); ``"released"``: the
    authors' split read from ``data_root/rnn_splits/all/fold_<fold + 1>`` (needs the real data).
    """
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if setting not in SETTINGS:
        raise ValueError(f"setting must be one of {sorted(SETTINGS)}, got {setting!r}")
    missing = [c for c in SETTINGS[setting] if c not in dataset.classes]
    if missing:
        raise ValueError(f"setting {setting!r} needs classes {missing}, which the data set {dataset.source} lacks")
    keep = np.isin(dataset.labels, [dataset.classes.index(c) for c in SETTINGS[setting]])
    if split == "all":
        return np.flatnonzero(keep)
    if folds == "stratified":
        splits = fold_splits(dataset.labels, k, seed)
        if not 0 <= fold < k:
            raise ValueError(f"fold must be in [0, {k}), got {fold}")
        train, test = splits[fold]
    elif folds == "released":
        root = resolve_root(data_root)
        if root is None:
            raise ManeuverDataError("folds='released' reads the authors' split: give data_root (the Brain4Cars folder)")
        rs = released_split(dataset, root, fold=f"fold_{fold + 1}")
        train, test = rs.train, rs.test
    else:
        raise ValueError(f"folds must be 'stratified' or 'released', got {folds!r}")
    train = train[keep[train]]
    test = test[keep[test]]
    if split == "train":
        return train
    if split == "test":
        return test
    fit, val = stratified_holdout(train, dataset.labels, val_fraction, seed)
    return fit if split == "fit" else val


def setting_maneuvers(dataset: ManeuverDataset, setting: str) -> list[int]:
    """Indices of the setting's maneuver classes (straight left out) that ``dataset`` holds (a generated highway
    set may lack turns)."""
    counts = dataset.class_counts()
    return [dataset.classes.index(c) for c in SETTINGS[setting] if c != dataset.classes[0] and counts.get(c, 0) > 0]
