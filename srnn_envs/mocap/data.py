"""Human3.6M exponential-map data: loader, downsampling, normalisation, the paper's st-graph, a synthetic source.

The real data is the exp-map distribution of Human3.6M that S-RNN, ERD and Martinez et al. use:
``ROOT/dataset/S{n}/{action}_{subaction}.txt``, one frame per line at 50 Hz, 99 comma-separated numbers
(columns 0-2 root translation, 3-5 root rotation, then one exp-map triplet per joint of the 32-joint skeleton).
``ROOT`` is the ``root`` argument or, when that is None, the environment variable ``SRNN_H36M_ROOT``.

Pipeline (as the S-RNN / Martinez code does it):

1. :func:`load_h36m` reads the 50 Hz frames (float64; a malformed file raises :class:`H36MFormatError` naming the
   file and line);
2. :class:`NormStats` fits mean and std on the *50 Hz* frames of the training subjects (the published code computes
   the statistics on the full-rate ``completeData``) and drops the dimensions with std < 1e-4: 45 of the 99 on the
   real data, so 54 are kept;
3. :func:`downsample` keeps every second frame (the even frames, 25 Hz; ``phase=1`` gives the odd frames, which the
   S-RNN code added for training);
4. :func:`frames_to_sequence` turns normalised frames into an st-graph sequence of :func:`mocap_graph`
   (nodes at t, targets = nodes at t+1).

When no root is given anywhere, :func:`synthetic_h36m` stands in with the same dict shape (see its docstring).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..stgraph import NodeType, STGraph, STGraphError, STSequence

__all__ = [
    "ENV_VAR",
    "N_COLUMNS",
    "FRAME_RATE",
    "TRAIN_SUBJECTS",
    "TEST_SUBJECT",
    "ACTIONS",
    "NODE_COLUMNS",
    "NODE_TYPES",
    "H36MFormatError",
    "subject_name",
    "resolve_root",
    "h36m_path",
    "read_h36m_file",
    "load_h36m",
    "available_h36m",
    "load_source",
    "downsample",
    "NormStats",
    "node_indices",
    "mocap_graph",
    "split_nodes",
    "join_nodes",
    "frames_to_sequence",
    "synthetic_h36m",
    "CONSTANT_COLUMNS",
]

ENV_VAR = "SRNN_H36M_ROOT"
N_COLUMNS = 99
FRAME_RATE = 50  # Hz, of the files; the evaluation runs at 25 Hz after downsample()
#: The subjects the published protocol trains on (S5 is the test subject; the S-RNN code validates on S11).
TRAIN_SUBJECTS = ("S1", "S6", "S7", "S8", "S9", "S11")
TEST_SUBJECT = "S5"


def default_train_subjects(held_out: str | int) -> list[str]:
    """The training subjects when none are named: :data:`TRAIN_SUBJECTS` without the held-out one (S5, the
    standard test subject, is never trained on by default). The env's statistics and ``srnn train`` both use it."""
    held = subject_name(held_out)
    return [s for s in TRAIN_SUBJECTS if s != held]
#: The 15 actions of the distribution.
ACTIONS = (
    "directions", "discussion", "eating", "greeting", "phoning", "posing", "purchases", "sitting",
    "sittingdown", "smoking", "takingphoto", "waiting", "walking", "walkingdog", "walkingtogether",
)


def _cols(*ranges: tuple[int, int]) -> list[int]:
    return [c for a, b in ranges for c in range(a, b + 1)]


#: node -> its columns of the 99 (the paper's body-part split; inclusive ranges of the issue).
NODE_COLUMNS: dict[str, list[int]] = {
    "torso": _cols((0, 5), (36, 47)),
    "right_arm": _cols((75, 81), (84, 86)),
    "left_arm": _cols((51, 57), (60, 62)),
    "right_leg": _cols((6, 9), (12, 15)),
    "left_leg": _cols((21, 24), (27, 30)),
}
#: node -> node type: arms share a nodeRNN, legs share one.
NODE_TYPES: dict[str, str] = {
    "torso": "torso", "right_arm": "arm", "left_arm": "arm", "right_leg": "leg", "left_leg": "leg",
}
_NODE_COLUMN_SET = sorted(c for cols in NODE_COLUMNS.values() for c in cols)
#: The 45 columns that are constant (exactly 0) in the real distribution: everything outside the five nodes.
CONSTANT_COLUMNS: tuple[int, ...] = tuple(c for c in range(N_COLUMNS) if c not in set(_NODE_COLUMN_SET))


class H36MFormatError(ValueError):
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


#: ``data_root`` value that selects the synthetic source whatever ``$SRNN_H36M_ROOT`` says
SYNTHETIC = "synthetic"


def resolve_root(root: str | os.PathLike | None) -> Path | None:
    """The data root: ``root`` when given, else ``$SRNN_H36M_ROOT`` when set, else None (use the synthetic source).
    ``root="synthetic"`` (:data:`SYNTHETIC`) asks for the synthetic source even when the variable is set.

    Raises when the named folder does not exist (a wrong path is a user error, never a silent fallback).
    """
    if isinstance(root, str) and root == SYNTHETIC:
        return None
    if root is None:
        env = os.environ.get(ENV_VAR)
        if not env:
            return None
        root, origin = env, f"${ENV_VAR}"
    else:
        origin = "data_root"
    path = Path(root).expanduser()
    if not path.is_dir():
        raise FileNotFoundError(f"{origin}={os.fspath(root)!r}: no such directory (expected ROOT/dataset/S*/ACTION_N.txt)")
    return path


def h36m_path(root: str | os.PathLike, subject: str | int, action: str, subaction: int) -> Path:
    """``ROOT/dataset/S{n}/{action}_{subaction}.txt``."""
    return Path(root) / "dataset" / subject_name(subject) / f"{action}_{int(subaction)}.txt"


def read_h36m_file(path: str | os.PathLike) -> np.ndarray:
    """Read one exp-map file: (T, 99) float64 at 50 Hz.

    Raises :class:`H36MFormatError` naming the file and line for a missing or empty file, a line whose column count
    is not 99, a blank line between frames, or a value that is not a finite number. Trailing blank lines at the end of
    the file are accepted (a final newline is common); nothing else is skipped.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise H36MFormatError(f"{path}: no such file (expected {N_COLUMNS} comma-separated values per line)") from None
    except UnicodeDecodeError as err:
        raise H36MFormatError(f"{path}: not a text file ({err.reason} at byte {err.start})") from None
    lines = text.splitlines()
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
    return arr


def load_h36m(
    root: str | os.PathLike | None,
    subjects: Iterable[str | int],
    actions: Iterable[str],
    subactions: Iterable[int] = (1, 2),
) -> dict[tuple[str, str, int], np.ndarray]:
    """Load real exp-map sequences: ``{(subject "S11", action, subaction): (T, 99) float64}`` at 50 Hz.

    ``root`` is the folder holding ``dataset/``; None reads ``$SRNN_H36M_ROOT`` (an error when neither is set: use
    :func:`load_source` for the synthetic fallback). Every requested file must exist: a missing one raises
    :class:`H36MFormatError` naming it (see :func:`available_h36m` to list what a copy holds).
    """
    path = resolve_root(root)
    if path is None:
        raise FileNotFoundError(f"no Human3.6M root: pass root= or set ${ENV_VAR} (the folder holding dataset/S*/)")
    out: dict[tuple[str, str, int], np.ndarray] = {}
    for s in subjects:
        for a in actions:
            for sub in subactions:
                out[(subject_name(s), str(a), int(sub))] = read_h36m_file(h36m_path(path, s, a, sub))
    return out


def available_h36m(
    root: str | os.PathLike | None,
    subjects: Iterable[str | int],
    actions: Iterable[str],
    subactions: Iterable[int] = (1, 2),
) -> tuple[list[tuple[str, str, int]], list[tuple[str, str, int]]]:
    """(present, missing) keys of the requested files under the root (no file is read)."""
    path = resolve_root(root)
    if path is None:
        raise FileNotFoundError(f"no Human3.6M root: pass root= or set ${ENV_VAR}")
    present, missing = [], []
    for s in subjects:
        for a in actions:
            for sub in subactions:
                key = (subject_name(s), str(a), int(sub))
                (present if h36m_path(path, s, a, sub).is_file() else missing).append(key)
    return present, missing


def load_source(
    data_root: str | os.PathLike | None,
    subjects: Iterable[str | int],
    actions: Iterable[str],
    subactions: Iterable[int] = (1, 2),
    seed: int = 0,
    **synthetic_kwargs: Any,
) -> dict[tuple[str, str, int], np.ndarray]:
    """The real loader when a root is given (argument or ``$SRNN_H36M_ROOT``), else :func:`synthetic_h36m`."""
    if resolve_root(data_root) is not None:
        return load_h36m(data_root, subjects, actions, subactions)
    return synthetic_h36m(subjects, actions, seed=seed, subactions=subactions, **synthetic_kwargs)


def downsample(frames: np.ndarray, phase: int = 0) -> np.ndarray:
    """Every second frame: ``phase=0`` the even frames (the 25 Hz sequence of the evaluation), ``phase=1`` the odd
    frames (the extra training sequence of the S-RNN code). (T, D) -> (ceil((T - phase) / 2), D), a copy."""
    if phase not in (0, 1):
        raise ValueError(f"downsample: phase must be 0 (even frames) or 1 (odd frames), got {phase!r}")
    return np.array(frames[phase::2], copy=True)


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


# ------------------------------------------------------------------------------------------------------ the st-graph
def node_indices(stats: NormStats) -> dict[str, np.ndarray]:
    """node -> positions in the normalised vector of the node's KEPT columns (in column order).

    Raises :class:`STGraphError` when a kept column belongs to no node, or when the two arms (or legs) keep a
    different number of columns (they share one nodeRNN, so their feature sizes must agree).
    """
    pos = {int(c): i for i, c in enumerate(stats.dims_to_use)}
    out = {n: np.array([pos[c] for c in cols if c in pos], dtype=np.int64) for n, cols in NODE_COLUMNS.items()}
    covered = sorted(int(i) for v in out.values() for i in v)
    if covered != list(range(stats.size)):
        orphan = sorted(int(stats.dims_to_use[i]) for i in set(range(stats.size)) - set(covered))
        raise STGraphError(f"mocap graph: kept column(s) {orphan} belong to no node of NODE_COLUMNS")
    for a, b in (("right_arm", "left_arm"), ("right_leg", "left_leg")):
        if len(out[a]) != len(out[b]):
            raise STGraphError(
                f"mocap graph: {a} keeps {len(out[a])} columns but {b} keeps {len(out[b])}; nodes of one type must "
                "have equal feature sizes (check the normalisation statistics)"
            )
    for n, v in out.items():
        if len(v) == 0:
            raise STGraphError(f"mocap graph: node {n} keeps no column (all its columns are near-constant)")
    return out


def mocap_graph(stats: NormStats) -> STGraph:
    """The paper's human-motion st-graph (Figure 5 of Jain et al.) for the kept dimensions of ``stats``.

    Nodes torso, right_arm, left_arm, right_leg, left_leg of types torso / arm / leg; spatial edges torso-arm (x2),
    torso-leg (x2), arm-arm, leg-leg; a temporal self edge on every node. Node features are the node's kept
    normalised dimensions (torso 18, arm 10, leg 8 on the real data); the output (next-frame prediction) has the same
    size; edge features are the default concatenation of the two ends.
    """
    idx = node_indices(stats)
    sizes = {NODE_TYPES[n]: len(v) for n, v in idx.items()}
    types = [NodeType(t, sizes[t], output=sizes[t]) for t in ("torso", "arm", "leg")]
    spatial = [
        ("torso", "right_arm"), ("torso", "left_arm"), ("torso", "right_leg"), ("torso", "left_leg"),
        ("right_arm", "left_arm"), ("right_leg", "left_leg"),
    ]
    temporal = [(n, n) for n in NODE_COLUMNS]
    return STGraph(types, dict(NODE_TYPES), spatial, temporal)


def split_nodes(x: np.ndarray, stats: NormStats, graph: STGraph | None = None) -> dict[str, np.ndarray]:
    """(..., size) normalised vectors -> ``{node type: (..., N_type, F_type)}`` in the graph's node order."""
    graph = graph or mocap_graph(stats)
    x = np.asarray(x)
    if x.shape[-1] != stats.size:
        raise ValueError(f"split_nodes: expected {stats.size} normalised dimensions, got {x.shape[-1]}")
    idx = node_indices(stats)
    return {
        t: np.stack([x[..., idx[n]] for n in graph.nodes_of_type(t)], axis=-2) for t in graph.node_type_names
    }


def join_nodes(nodes: Mapping[str, np.ndarray], stats: NormStats, graph: STGraph | None = None) -> np.ndarray:
    """Inverse of :func:`split_nodes`: ``{node type: (..., N, F)}`` -> (..., size), float64."""
    graph = graph or mocap_graph(stats)
    idx = node_indices(stats)
    first = np.asarray(nodes[graph.node_type_names[0]])
    out = np.zeros(first.shape[:-2] + (stats.size,), dtype=np.float64)
    for t in graph.node_type_names:
        arr = np.asarray(nodes[t])
        names = graph.nodes_of_type(t)
        if arr.shape[-2:] != (len(names), len(idx[names[0]])):
            raise ValueError(
                f"join_nodes: node type {t!r} expects (..., {len(names)}, {len(idx[names[0]])}), got {arr.shape}"
            )
        for i, n in enumerate(names):
            out[..., idx[n]] = arr[..., i, :]
    return out


def frames_to_sequence(
    graph: STGraph, stats: NormStats, frames: np.ndarray, meta: Mapping[str, Any] | None = None
) -> STSequence:
    """An st-graph sequence for next-frame prediction from (T, 99) raw or (T, size) normalised frames.

    Nodes are the frames 0..T-2 and targets the frames 1..T-1 (length T-1); edges are the default concatenation
    features (temporal edges with x(-1) = x(0)). Float32 arrays.
    """
    frames = np.asarray(frames, dtype=np.float64)
    if frames.ndim != 2:
        raise ValueError(f"frames_to_sequence: expected (T, 99) or (T, {stats.size}) frames, got shape {frames.shape}")
    if frames.shape[1] == stats.mean.shape[0] and frames.shape[1] != stats.size:
        x = stats.normalize(frames)
    elif frames.shape[1] == stats.size:
        x = frames
    else:
        raise ValueError(f"frames_to_sequence: expected {stats.mean.shape[0]} or {stats.size} columns, got {frames.shape[1]}")
    if x.shape[0] < 2:
        raise ValueError(f"frames_to_sequence: need at least 2 frames for next-frame targets, got {x.shape[0]}")
    per_type = {k: v.astype(np.float32) for k, v in split_nodes(x, stats, graph).items()}
    nodes = {k: v[:-1] for k, v in per_type.items()}
    targets = {k: v[1:] for k, v in per_type.items()}
    nm, em = graph.empty_masks()
    return STSequence(nodes, graph.default_edge_features(nodes), nm, em, targets, dict(meta or {}))


# ------------------------------------------------------------------------------------------------- synthetic source
#: action -> (gait frequency Hz, leg amplitude, arm swing gain, arm burst rate per second, burst amplitude, torso sway)
_ACTION_STYLE: dict[str, tuple[float, float, float, float, float, float]] = {
    "walking": (0.95, 0.45, 0.55, 0.05, 0.10, 0.12),
    "eating": (0.25, 0.06, 0.15, 0.35, 0.60, 0.05),
    "smoking": (0.20, 0.05, 0.10, 0.20, 0.75, 0.05),
    "discussion": (0.40, 0.12, 0.25, 0.60, 0.45, 0.15),
}


def _style(action: str) -> tuple[float, float, float, float, float, float]:
    if action in _ACTION_STYLE:
        return _ACTION_STYLE[action]
    h = np.random.default_rng(sum((i + 1) * ord(c) for i, c in enumerate(action)))  # any other name: its own style
    return (
        float(h.uniform(0.2, 1.0)), float(h.uniform(0.05, 0.4)), float(h.uniform(0.1, 0.5)),
        float(h.uniform(0.05, 0.5)), float(h.uniform(0.1, 0.6)), float(h.uniform(0.03, 0.15)),
    )


def _ar1(rng: np.random.Generator, n: int, rho: float, sigma: float) -> np.ndarray:
    """A stationary AR(1) series with marginal std ``sigma``."""
    e = rng.normal(size=n) * sigma * np.sqrt(1 - rho**2)
    out = np.empty(n)
    x = rng.normal() * sigma
    for i in range(n):
        x = rho * x + e[i]
        out[i] = x
    return out


def _delay(x: np.ndarray, d: int) -> np.ndarray:
    """x(t - d) along axis 0, holding the first value before the start."""
    if d <= 0:
        return x
    return np.concatenate([np.repeat(x[:1], d, axis=0), x[:-d]], axis=0)


def _bursts(rng: np.random.Generator, n: int, rate_hz: float, width_s: float = 0.8) -> np.ndarray:
    """Smooth aperiodic bumps (hand-to-mouth, gestures): Poisson onsets, raised-cosine shape of random height."""
    out = np.zeros(n)
    w = max(int(width_s * FRAME_RATE), 4)
    shape = 0.5 - 0.5 * np.cos(np.linspace(0, 2 * np.pi, w))
    onsets = np.flatnonzero(rng.random(n) < rate_hz / FRAME_RATE)
    for o in onsets:
        seg = shape[: max(0, min(w, n - o))] * rng.uniform(0.5, 1.0)
        out[o : o + seg.shape[0]] += seg
    return np.minimum(out, 1.5)


def synthetic_h36m(
    subjects: Iterable[str | int],
    actions: Iterable[str],
    seed: int = 0,
    subactions: Iterable[int] = (1, 2),
    frames: int = 1200,
    noise: float = 2e-3,
) -> dict[tuple[str, str, int], np.ndarray]:
    """Synthetic exp-map motion in the real format: ``{(subject, action, subaction): (frames, 99) float64}``, 50 Hz.

    Every sequence is generated from latent body dynamics with real coupling between the body parts, so that the
    spatial edges of the st-graph carry information a node's own history lacks:

    - a gait phase phi(t) whose frequency (per action: walking ~0.95 Hz, eating 0.25 Hz, ...) and amplitude drift
      as slow AR(1) processes (aperiodic), plus a leg-specific aperiodic AR(1) term; the left leg runs half a
      cycle behind the right one, each joint with its own phase lag (hip, knee, ankle);
    - the arms counter-swing, driven by the OPPOSITE leg's hip signal delayed by ~120 ms (so the legs' drift and
      perturbations reach the arms later), plus action-specific aperiodic bursts (hand-to-mouth while eating and
      smoking, gestures in discussion) on the right arm that the left arm echoes, delayed and weaker;
    - the torso (root and spine/neck/head columns) follows the difference of the two hips with a ~80 ms delay, plus
      its own slow drift, and the root translation follows the gait speed.

    The 45 columns that are constant in the real data (:data:`CONSTANT_COLUMNS`) are exactly 0 here, all 54 others
    vary, so normalisation keeps the same 54 dimensions and the st-graph has the real sizes. Deterministic given
    ``seed``, the subject name, the action and the subaction; any subject name works.
    """
    subs = [int(s) for s in subactions]
    out: dict[tuple[str, str, int], np.ndarray] = {}
    for s in subjects:
        sname = subject_name(s) if str(s).strip().lstrip("Ss").isdigit() else str(s)
        for a in actions:
            for sub in subs:
                key_seed = [int(seed), sum(ord(c) * (i + 1) for i, c in enumerate(f"{sname}|{a}")), sub]
                rng = np.random.default_rng(key_seed)
                out[(sname, str(a), sub)] = _synthetic_sequence(rng, str(a), int(frames), float(noise))
    return out


def _synthetic_sequence(rng: np.random.Generator, action: str, n: int, noise: float) -> np.ndarray:
    freq, leg_amp, arm_gain, burst_rate, burst_amp, sway = _style(action)
    dt = 1.0 / FRAME_RATE
    f = freq * np.exp(_ar1(rng, n, 0.998, 0.15))  # drifting gait frequency
    phi = rng.uniform(0, 2 * np.pi) + np.cumsum(2 * np.pi * f * dt)
    amp = leg_amp * np.exp(_ar1(rng, n, 0.995, 0.25))  # drifting stride amplitude
    X = np.zeros((n, N_COLUMNS))

    # legs: per column a phase lag along the chain and a small second harmonic; left leg half a cycle behind
    legs = {}
    for side, cols, offset in (("right", NODE_COLUMNS["right_leg"], 0.0), ("left", NODE_COLUMNS["left_leg"], np.pi)):
        perturb = _ar1(rng, n, 0.97, 0.6 * leg_amp + 0.02)
        sig = np.zeros((n, len(cols)))
        for j, c in enumerate(cols):
            lag = 0.35 * (j // 4) + 0.15 * (j % 4)
            gain = (1.0, 0.3, 0.2, 0.6, 1.2, 0.25, 0.2, 0.5)[j]
            sig[:, j] = gain * (amp * np.sin(phi + offset - lag) + 0.25 * amp * np.sin(2 * (phi + offset) - lag))
            sig[:, j] += gain * 0.5 * _delay(perturb, 2 * (j // 4))
            sig[:, j] += (-0.3 if j in (0, 4) else 0.1) * (1 if side == "right" else -1) * 0.3
        X[:, cols] = sig
        legs[side] = sig[:, 0]  # the hip's main angle drives the arms and the torso

    # arms: counter-swing from the opposite leg's hip, delayed ~120 ms; bursts on the right arm echoed by the left
    d_arm = 6
    burst_r = burst_amp * _bursts(rng, n, burst_rate)
    burst_l = 0.5 * _delay(burst_r, 10) + 0.3 * burst_amp * _bursts(rng, n, burst_rate * 0.3)
    for side, cols, leg, burst in (
        ("right", NODE_COLUMNS["right_arm"], "left", burst_r),
        ("left", NODE_COLUMNS["left_arm"], "right", burst_l),
    ):
        drive = _delay(legs[leg], d_arm)
        drift = _ar1(rng, n, 0.99, 0.05)
        sig = np.zeros((n, len(cols)))
        for j in range(len(cols)):
            g = (0.9, 0.3, 0.4, 0.6, 0.2, 0.3, 0.5, 0.4, 0.3, 0.2)[j]
            b = (0.4, 0.6, 1.2, 0.5, 1.5, 0.3, 0.4, 0.6, 0.2, 0.3)[j]
            base = (0.1, -0.2, 0.3, 0.2, 0.4, -0.1, 0.1, 0.0, 0.2, -0.1)[j] * (1 if side == "right" else -1)
            sig[:, j] = base + arm_gain * g * _delay(drive, j // 3) + b * burst + 0.3 * drift
        X[:, cols] = sig

    # torso: root translation (follows the gait speed), root rotation and spine/neck/head follow the hips' difference
    hips = _delay(legs["right"] - legs["left"], 4)
    torso_cols = NODE_COLUMNS["torso"]
    drift = _ar1(rng, n, 0.995, 0.1)
    speed = f * amp
    X[:, 0] = 3.0 * speed + 0.5 * hips
    X[:, 1] = 0.3 * np.sin(2 * phi) * amp + 0.2 * drift
    X[:, 2] = 1.0 * speed * np.cos(0.05 * np.cumsum(f) * dt + drift)
    X[:, 3] = 0.01 * hips
    X[:, 4] = 0.01 * drift
    X[:, 5] = 0.005 * np.sin(phi)
    for j, c in enumerate(torso_cols[6:]):
        g = (0.4, 0.2, 0.1, 0.3, 0.15, 0.1, 0.2, 0.1, 0.05, 0.3, 0.15, 0.1)[j]
        X[:, c] = 0.1 * (j % 3 - 1) + sway * g * _delay(hips, j // 3) / max(leg_amp, 1e-3) * 0.5 + g * 0.5 * drift
    X[:, _NODE_COLUMN_SET] += noise * rng.normal(size=(n, len(_NODE_COLUMN_SET)))
    X[:, list(CONSTANT_COLUMNS)] = 0.0
    return X
