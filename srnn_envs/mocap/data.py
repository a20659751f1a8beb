"""Human3.6M exponential-map data: the file format, the loader, downsampling and the normalisation statistics.

The real data is the exp-map distribution of Human3.6M that S-RNN, ERD and Martinez et al. use:
``ROOT/dataset/S{n}/{action}_{subaction}.txt``, one frame per line at 50 Hz, 99 comma-separated numbers
(columns 0-2 root translation, 3-5 root rotation, then one exp-map triplet per joint of the 32-joint skeleton).
These facts are data: the skeleton file ``srnn_envs/mocap/skeletons/h36m.json``
(:mod:`srnn_envs.mocap.skeleton_file`); every function here takes ``skeleton=`` (a file, a shipped name or a
:class:`~srnn_envs.mocap.skeleton_file.Skeleton`; None is Human3.6M's) for another data set's columns, layout and
rates.
``ROOT`` is the ``root`` argument or, when that is None, the environment variable ``SRNN_H36M_ROOT`` (the rule of
:func:`srnn_envs.sources.resolve_data_root`: ``"synthetic"`` selects the synthetic source).

Pipeline (as the S-RNN / Martinez code does it):

1. :func:`load_h36m` reads the 50 Hz frames (float64; a malformed file raises :class:`H36MFormatError` naming the
   file and line);
2. :class:`NormStats` fits mean and std on the *50 Hz* frames of the training subjects (the published code computes
   the statistics on the full-rate ``completeData``) and drops the dimensions with std < 1e-4: 45 of the 99 on the
   real data, so 54 are kept;
3. :func:`downsample` keeps every second frame (the even frames, 25 Hz; ``phase=1`` gives the odd frames, which the
   S-RNN code added for training);
4. :func:`srnn_envs.mocap.graph.frames_to_sequence` turns normalised frames into an st-graph sequence of
   :func:`~srnn_envs.mocap.graph.mocap_graph` (nodes at t, targets = nodes at t+1).

Plausible values (:data:`VALUE_RANGES`, checked by :func:`read_h36m_file` with the file, line and column of the
first value outside): columns 1-3 (the root position) ``|x| <= 1e4`` (the real files stay within ±60); the
exp-map rotation columns of the five body-part nodes (columns 4-6, the root rotation, and the joints' triplets)
``|x| <= 2π`` (a component beyond a full turn is no rotation of the distribution; the real files stay within ±π);
the 45 columns outside every node (:data:`srnn_envs.mocap.graph.CONSTANT_COLUMNS`) ``|x| <= 1e-4``: they are 0 in
the distribution, and a value this small keeps them constant for :class:`NormStats`, which drops them.

When no root is given anywhere, :func:`srnn_envs.mocap.synthetic.synthetic_h36m` stands in with the same dict shape
(:func:`load_source` chooses). The body-part columns and the st-graph are in :mod:`srnn_envs.mocap.graph`, the
training / test subjects and test windows in :mod:`srnn_envs.mocap.protocol`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..sources import DATA_ROOT_VARIABLES, SYNTHETIC, DataFormatError, outside_range, read_text, resolve_data_root
from .skeleton_file import Skeleton, load_skeleton

__all__ = [
    "ENV_VAR",
    "SYNTHETIC",
    "N_COLUMNS",
    "VALUE_RANGES",
    "column_limits",
    "FRAME_RATE",
    "ACTIONS",
    "H36MFormatError",
    "subject_name",
    "resolve_root",
    "h36m_path",
    "read_h36m_file",
    "load_h36m",
    "available_h36m",
    "missing_path",
    "check_h36m",
    "downsample",
    "NormStats",
]

ENV_VAR = DATA_ROOT_VARIABLES["mocap"]  # SRNN_H36M_ROOT
_H36M = load_skeleton()  # the default skeleton file: the facts below are read from it
N_COLUMNS = _H36M.columns  # 99
FRAME_RATE = int(_H36M.frame_rate)  # 50 Hz, of the files; the evaluation runs at 25 Hz after downsample()
#: The 15 actions of the distribution.
ACTIONS = _H36M.actions
#: the plausible magnitude of a value, by kind of column (the module docstring): root position, exp-map rotation,
#: and the columns outside every body-part node (constant 0 in the exp-map distributions)
VALUE_RANGES: dict[str, float] = {"root position": 1e4, "exp-map rotation": 2 * np.pi, "constant": 1e-4}


def column_limits(skeleton: Skeleton | str | None = None) -> tuple[np.ndarray, list[str]]:
    """(columns,) the largest plausible ``|x|`` of each column of ``skeleton`` (default Human3.6M's;
    :data:`VALUE_RANGES`) and each column's kind."""
    sk = load_skeleton(skeleton)
    kinds = ["root position"] * 3 + ["exp-map rotation"] * (sk.columns - 3)
    if sk.columns == _H36M.columns and sk.constant_columns == _H36M.constant_columns:
        # Human3.6M's layout: its columns outside every node hold 0 in the distribution; another skeleton's
        # columns in no node need only be constant (Skeleton.check_constant_columns)
        for c in sk.constant_columns:
            kinds[c] = "constant"
    return np.array([VALUE_RANGES[k] for k in kinds]), kinds


class H36MFormatError(DataFormatError):
    """A Human3.6M exp-map file is missing or malformed; the message names the file, the line and what was expected."""


# ---------------------------------------------------------------------------------------------------------- loading
def subject_name(subject: str | int) -> str:
    """Canonical subject name: ``5``, ``"5"``, ``"s5"`` and ``"S5"`` all give ``"S5"``."""
    s = str(subject).strip()
    if s[:1] in ("S", "s"):
        s = s[1:]
    if not s.isdigit():
        raise ValueError(f"subject {subject!r}: expected a subject number such as 5 or a name such as 'S5'")
    return f"S{int(s)}"


def resolve_root(root: str | os.PathLike | None) -> Path | None:
    """The data root: ``root`` when given, else ``$SRNN_H36M_ROOT`` when set, else None (use the synthetic source).
    ``root="synthetic"`` (:data:`SYNTHETIC`) asks for the synthetic source even when the variable is set.

    Raises :class:`~srnn_envs.sources.DataRootError` (a :class:`FileNotFoundError`) when the named folder does not
    exist or is not a directory (a wrong path is a user error, never a silent fallback). The rule is
    :func:`srnn_envs.sources.resolve_data_root`'s, the same for every task.
    """
    return resolve_data_root(root, ENV_VAR, expected="a Human3.6M exp-map folder holding dataset/S*/ACTION_N.txt")


def h36m_path(
    root: str | os.PathLike, subject: str | int, action: str, subaction: int, skeleton: Skeleton | str | None = None
) -> Path:
    """``ROOT/dataset/S{n}/{action}_{subaction}.txt`` (the skeleton's ``layout``)."""
    if skeleton is None:
        subject = subject_name(subject)
    return load_skeleton(skeleton).path(root, subject, action, subaction)


def read_h36m_file(path: str | os.PathLike, skeleton: Skeleton | str | None = None) -> np.ndarray:
    """Read one exp-map file of ``skeleton`` (default Human3.6M's): (T, columns) float64 at the skeleton's frame
    rate (Human3.6M: (T, 99) at 50 Hz).

    Raises :class:`H36MFormatError` naming the file and line for a missing, unreadable (a directory, bytes that are
    not UTF-8 text) or empty file, a line whose column count
    is not 99, a blank line between frames, a value that is not a finite number, or one outside the plausible
    range of its column (:data:`VALUE_RANGES`, with the column). Trailing blank lines at the end of
    the file are accepted (a final newline is common); nothing else is skipped.
    """
    path = Path(path)
    sk = load_skeleton(skeleton)
    N_COLUMNS = sk.columns  # noqa: N806 (the messages below name it)
    lines = list(read_text(path, error=H36MFormatError, expected=f"{N_COLUMNS} comma-separated values per line").lines)
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise H36MFormatError(f"{path}: empty file (expected one frame of {N_COLUMNS} comma-separated values per line)")
    rows = []
    for i, line in enumerate(lines, start=1):
        if not line.strip():
            raise H36MFormatError(f"{path}:{i}: blank line between frames (expected {N_COLUMNS} comma-separated values)")
        parts = line.split(",")
        if len(parts) != N_COLUMNS:
            raise H36MFormatError(f"{path}:{i}: {len(parts)} columns, expected {N_COLUMNS} comma-separated values")
        rows.append(parts)
    try:
        arr = np.array(rows, dtype=np.float64)
    except ValueError:
        arr = None
    if arr is None or not np.isfinite(arr).all():
        for i, parts in enumerate(rows, start=1):
            for j, v in enumerate(parts):
                try:
                    x = float(v)
                except ValueError:
                    raise H36MFormatError(f"{path}:{i}: column {j + 1}: {v.strip()!r} is not a number") from None
                if not np.isfinite(x):
                    raise H36MFormatError(f"{path}:{i}: column {j + 1}: {v.strip()!r} is not a finite number")
        raise H36MFormatError(f"{path}: could not parse the file as numbers")  # pragma: no cover (defensive)
    limit, kinds = column_limits(sk)
    bad = outside_range(np.abs(arr), 0.0, limit)
    if bad is not None:
        i, j = bad
        raise H36MFormatError(
            f"{path}:{i + 1}: column {j + 1}: {rows[i][j].strip()!r} is outside the plausible range "
            f"[-{limit[j]:.6g}, {limit[j]:.6g}] of a {kinds[j]} column (srnn_envs.mocap.data.VALUE_RANGES)"
        )
    return arr


def load_h36m(
    root: str | os.PathLike | None,
    subjects: Iterable[str | int],
    actions: Iterable[str],
    subactions: Iterable[int] | None = (1, 2),
    skeleton: Skeleton | str | None = None,
) -> dict[tuple[str, str, int], np.ndarray]:
    """Load real exp-map sequences: ``{(subject "S11", action, subaction): (T, 99) float64}`` at 50 Hz.

    ``root`` is the folder holding ``dataset/``; None reads ``$SRNN_H36M_ROOT`` (an error when neither is set: use
    :func:`load_source` for the synthetic fallback). Every requested file must exist: a missing one raises
    :class:`H36MFormatError` naming it (see :func:`available_h36m` to list what a copy holds).
    ``subactions=None``: whatever subactions exist per (subject, action); none at all is the error.
    ``skeleton``: the data set's layout and column count (default Human3.6M's).
    """
    path = resolve_root(root)
    if path is None:
        raise FileNotFoundError(f"no Human3.6M root: pass root= or set ${ENV_VAR} (the folder holding dataset/S*/)")
    sk = load_skeleton(skeleton)
    if subactions is None:
        keys, missing = available_h36m(path, subjects, actions, None, skeleton)
        if missing:
            raise H36MFormatError(f"no file {missing_path(path, missing[0], skeleton)} (expected at least one subaction)")
    else:
        canon = subject_name if skeleton is None else sk.subject
        keys = [(canon(s), str(a), int(sub)) for s in subjects for a in actions for sub in subactions]
    return {key: read_h36m_file(h36m_path(path, *key, skeleton=skeleton), sk) for key in keys}


def available_h36m(
    root: str | os.PathLike | None,
    subjects: Iterable[str | int],
    actions: Iterable[str],
    subactions: Iterable[int] | None = (1, 2),
    skeleton: Skeleton | str | None = None,
) -> tuple[list[tuple[str, str, int]], list[tuple[str, str, int]]]:
    """(present, missing) keys of the requested files under the root (no file is read).

    ``subactions=None``: present are the files that exist (every subaction), missing the (subject, action, None)
    pairs with no file at all (:func:`missing_path` names them)."""
    path = resolve_root(root)
    if path is None:
        raise FileNotFoundError(f"no Human3.6M root: pass root= or set ${ENV_VAR}")
    sk = load_skeleton(skeleton)
    canon = subject_name if skeleton is None else sk.subject
    present, missing = [], []
    for s in subjects:
        for a in actions:
            if subactions is None:
                found = sk.subactions(path, canon(s), a)
                present += [(canon(s), str(a), sub) for sub in found]
                if not found:
                    missing.append((canon(s), str(a), None))
                continue
            for sub in subactions:
                key = (canon(s), str(a), int(sub))
                # exists, not is_file: a directory in a file's place is the reader's error, not a missing file
                (present if h36m_path(path, *key, skeleton=skeleton).exists() else missing).append(key)
    return present, missing


def missing_path(root: str | os.PathLike, key: tuple, skeleton: Skeleton | str | None = None) -> Path:
    """The file of a missing key of :func:`available_h36m` (``*`` for the subaction of a (subject, action, None))."""
    s, a, sub = key
    if sub is not None:
        return h36m_path(root, s, a, sub, skeleton=skeleton)
    sk = load_skeleton(skeleton)
    return Path(root) / sk.layout.format(subject=s, action=a, subaction="*")


def check_h36m(
    root: str | os.PathLike | None, skeleton: Skeleton | str | None = None, progress: bool = False
) -> dict[str, Any]:
    """Read every file of a data set's layout under ``root`` (each is checked: column count, numbers) and say what
    it holds: ``{"skeleton": name, "subjects": {subject: {action: [subactions]}}, "frames": total frames read,
    "columns": values per line, "constant_columns": columns with std < 1e-4 over the training subjects' frames,
    "missing": layout paths (``*`` for the subaction) of the skeleton's subjects x actions with no file}``.

    Raises :class:`H36MFormatError` for a malformed file, a :class:`~srnn_envs.mocap.skeleton_file.SkeletonError`
    when a column in no node varies in the training data, FileNotFoundError when there is no root or no file."""
    path = resolve_root(root)
    if path is None:
        raise FileNotFoundError(f"no data root: pass --data-root or set ${ENV_VAR}")
    sk = load_skeleton(skeleton)
    found = sk.find(path)
    if not found:
        raise FileNotFoundError(f"{path}: no file of the layout {sk.layout!r} (skeleton {sk.name}, {sk.source})")
    subjects: dict[str, dict[str, list[int]]] = {}
    for s, a, n in found:
        subjects.setdefault(s, {}).setdefault(a, []).append(n)
    from tqdm.auto import tqdm

    frames, train = 0, {}
    for key, p in tqdm(found.items(), desc=sk.name, unit="file", disable=not progress):
        x = read_h36m_file(p, sk)
        frames += x.shape[0]
        if key[0] in sk.train_subjects:
            train[key] = x
    sk.check_constant_columns(train)
    pooled = np.concatenate(list(train.values())) if train else np.zeros((0, sk.columns))
    constant = np.flatnonzero(pooled.std(axis=0) < 1e-4).tolist() if train else []
    missing = [os.fspath(Path(sk.layout.format(subject=s, action=a, subaction="*")))
               for s in sk.subjects for a in sk.actions if a not in subjects.get(s, {})]
    return {"skeleton": sk.name, "subjects": subjects, "frames": int(frames), "columns": sk.columns,
            "constant_columns": constant, "missing": missing}


def downsample(frames: np.ndarray, phase: int = 0, step: int = 2) -> np.ndarray:
    """Every ``step``-th frame (a skeleton's ``frame_rate / target_rate``; 2 for Human3.6M): ``phase=0`` the even
    frames (the 25 Hz sequence of the evaluation), ``phase=1`` the odd frames (the extra training sequence of the
    S-RNN code), any phase in [0, step). (T, D) -> (ceil((T - phase) / step), D), a copy."""
    if not isinstance(step, (int, np.integer)) or step < 1:
        raise ValueError(f"downsample: step must be a positive integer, got {step!r}")
    if phase not in range(step):
        if step == 2:
            raise ValueError(f"downsample: phase must be 0 (even frames) or 1 (odd frames), got {phase!r}")
        raise ValueError(f"downsample: phase must be in [0, {step}), got {phase!r}")
    return np.array(frames[phase::step], copy=True)


# ---------------------------------------------------------------------------------------------------- normalisation
@dataclass
class NormStats:
    """Mean / std normalisation over the training frames with the near-constant dimensions dropped.

    ``mean``, ``std``: (99,) float64 (std of a dropped dimension is stored as 1.0, as the published code does);
    ``dims_to_use``: (54,) int64 column indices kept, ascending. ``normalize`` maps (T, 99) -> (T, len(dims_to_use)),
    ``unnormalize`` maps back, filling the dropped dimensions with their mean.
    """

    mean: np.ndarray
    std: np.ndarray
    dims_to_use: np.ndarray
    threshold: float = 1e-4
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.mean = np.asarray(self.mean, dtype=np.float64).reshape(-1)
        self.std = np.asarray(self.std, dtype=np.float64).reshape(-1)
        self.dims_to_use = np.asarray(self.dims_to_use, dtype=np.int64).reshape(-1)
        D = self.mean.shape[0]
        if self.std.shape != (D,):
            raise ValueError(f"NormStats: std has shape {self.std.shape}, mean has ({D},)")
        if self.dims_to_use.size and (self.dims_to_use.min() < 0 or self.dims_to_use.max() >= D):
            raise ValueError(f"NormStats: dims_to_use must lie in [0, {D})")
        if np.any(np.diff(self.dims_to_use) <= 0):
            raise ValueError("NormStats: dims_to_use must be strictly increasing")

    @classmethod
    def fit(cls, arrays: Sequence[np.ndarray] | np.ndarray, threshold: float = 1e-4) -> "NormStats":
        """Fit on a list of (T_i, D) arrays (all frames pooled): population std (numpy's default, ddof=0)."""
        if isinstance(arrays, np.ndarray):
            arrays = [arrays]
        arrays = [np.asarray(a, dtype=np.float64) for a in arrays]
        if not arrays or sum(a.shape[0] for a in arrays) == 0:
            raise ValueError("NormStats.fit: no training frame given")
        x = np.concatenate(arrays, axis=0)
        mean = x.mean(axis=0)
        std = x.std(axis=0)
        use = np.flatnonzero(std >= threshold)
        std = std.copy()
        std[std < threshold] = 1.0
        return cls(mean, std, use, float(threshold), {"frames": int(x.shape[0])})

    @property
    def dims_to_ignore(self) -> np.ndarray:
        return np.setdiff1d(np.arange(self.mean.shape[0]), self.dims_to_use)

    @property
    def size(self) -> int:
        """Number of kept dimensions (54 on the real data)."""
        return int(self.dims_to_use.shape[0])

    def normalize(self, frames: np.ndarray) -> np.ndarray:
        """(..., 99) raw frames -> (..., size) normalised kept dimensions, float64."""
        frames = np.asarray(frames, dtype=np.float64)
        if frames.shape[-1] != self.mean.shape[0]:
            raise ValueError(f"normalize: expected {self.mean.shape[0]} columns, got {frames.shape[-1]}")
        return ((frames - self.mean) / self.std)[..., self.dims_to_use]

    def unnormalize(self, x: np.ndarray) -> np.ndarray:
        """(..., size) normalised -> (..., 99) raw frames; dropped dimensions get the training mean. float64."""
        x = np.asarray(x, dtype=np.float64)
        if x.shape[-1] != self.size:
            raise ValueError(f"unnormalize: expected {self.size} normalised dimensions, got {x.shape[-1]}")
        out = np.zeros(x.shape[:-1] + (self.mean.shape[0],), dtype=np.float64)
        out[..., self.dims_to_use] = x
        return out * self.std + self.mean

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (lists), for a JSON file or a torch checkpoint."""
        return {
            "mean": self.mean.tolist(), "std": self.std.tolist(), "dims_to_use": self.dims_to_use.tolist(),
            "threshold": self.threshold, "meta": dict(self.meta),
        }

    def save(self, path: str | os.PathLike | None = None) -> dict[str, Any]:
        """Return :meth:`to_dict`; with ``path`` also write an ``.npz`` there."""
        d = self.to_dict()
        if path is not None:
            np.savez(
                path, mean=self.mean, std=self.std, dims_to_use=self.dims_to_use,
                threshold=np.float64(self.threshold),
            )
        return d

    @classmethod
    def load(cls, source: Mapping[str, Any] | str | os.PathLike) -> "NormStats":
        """From :meth:`to_dict`'s dictionary or a file written by :meth:`save`."""
        if isinstance(source, Mapping):
            missing = {"mean", "std", "dims_to_use"} - set(source)
            if missing:
                raise ValueError(f"NormStats.load: missing field(s) {sorted(missing)}")
            return cls(
                np.asarray(source["mean"]), np.asarray(source["std"]), np.asarray(source["dims_to_use"]),
                float(source.get("threshold", 1e-4)), dict(source.get("meta", {})),
            )
        with np.load(os.fspath(source)) as z:
            missing = {"mean", "std", "dims_to_use"} - set(z.files)
            if missing:
                raise ValueError(f"{os.fspath(source)}: missing array(s) {sorted(missing)}")
            return cls(z["mean"], z["std"], z["dims_to_use"], float(z["threshold"]) if "threshold" in z.files else 1e-4)

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, NormStats)
            and np.array_equal(self.mean, other.mean)
            and np.array_equal(self.std, other.std)
            and np.array_equal(self.dims_to_use, other.dims_to_use)
        )
