"""Brain4Cars maneuver features (Jain et al., ICCV 2015): the per-class MATLAB files, the authors' RNN pickles,
and a writer of the same layout for generated data sets.

The data-set layout (the release's, and what :func:`save_maneuver_dataset` writes)::

    ROOT/features/{class}_f_{F}_ww_20_df_20.mat     one file per class, class in MANEUVERS
        data       cell array 1 x S; cell k is a float matrix F x T_k (features x steps), one column per step
                   (0.8 s in the release), the last column the step just before the maneuver
        inputObs   cell array 1 x S; cell k is the matrix K x T_k of the *outside* observations, equal to the last
                   K rows of data{k}; the first F - K rows of data are the *inside* observations
        feature_names  (optional, written by save_maneuver_dataset) cell array 1 x F of strings
        step_seconds   (optional) seconds per step; 0.8 when absent

In the release F = 13 (9 inside-the-car face features, 4 outside features: left lane, right lane, intersection,
speed), K = 4, T = 7 and the classes hold 235 / 124 / 123 / 58 / 55 sequences. The loader is generic in F, K and
T_k (a generator may write other sizes); a class file holding no sequence is valid (S = 0). ``ROOT`` may also be
the ``features`` folder itself. Plausible values: every feature ``|x| <= 1e4`` (:data:`FEATURE_LIMIT`; the release's
stay within ±10, face features and lane indicators in [0, 1]; a generated highway set's are metres and metres per
second of a scene); a value outside names the file, the cell, the row and the column.

The authors' RNN-ready pickles (``rnn_splits/all/fold_1/{train,test}_data_<id>.pik``, Python 2 pickles) hold
``features`` and ``labels`` with labels 1..5 for the classes of ``actions`` and 0 for padding: the training file
is one array (T, N, F) with augmented sub-sequences right-aligned behind zero padding, the test file lists (T, 1, F)
arrays. :func:`load_rnn_pickle` reads both; :func:`released_split` maps them back onto the .mat sequences.

``ROOT`` is the ``data_root`` argument, else ``$SRNN_BRAIN4CARS_ROOT``, by the rule of
:func:`srnn_envs.sources.resolve_data_root` (``"synthetic"`` selects the synthetic source).

Errors (:class:`ManeuverDataError`) name the file and the field and say what was expected.
"""

from __future__ import annotations

import glob
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..sources import DATA_ROOT_VARIABLES, DataFormatError, float32_checked, outside_range, resolve_data_root

__all__ = [
    "MANEUVERS",
    "MANEUVER_TITLES",
    "STEP_SECONDS",
    "RELEASE_CLASS_COUNTS",
    "BRAIN4CARS_FEATURE_NAMES",
    "FEATURE_LIMIT",
    "ENV_VAR",
    "ManeuverDataError",
    "ManeuverDataset",
    "resolve_root",
    "class_file",
    "load_maneuver_dataset",
    "load_brain4cars",
    "save_maneuver_dataset",
    "RNNPickle",
    "load_rnn_pickle",
    "released_split",
    "ReleasedSplit",
]

#: the five classes in the release's order; index 0 (end_action) is "driving straight"
MANEUVERS: tuple[str, ...] = ("end_action", "lchange", "rchange", "lturn", "rturn")
MANEUVER_TITLES: dict[str, str] = {
    "end_action": "straight",
    "lchange": "left lane change",
    "rchange": "right lane change",
    "lturn": "left turn",
    "rturn": "right turn",
}
#: seconds between two steps in the release (20 frames at 25 fps)
STEP_SECONDS = 0.8
#: sequences per class in the release (the synthetic source keeps these proportions)
RELEASE_CLASS_COUNTS: dict[str, int] = {"end_action": 235, "lchange": 124, "rchange": 123, "lturn": 58, "rturn": 55}
ENV_VAR = DATA_ROOT_VARIABLES["brain4cars"]  # SRNN_BRAIN4CARS_ROOT
BRAIN4CARS_FEATURE_NAMES: tuple[str, ...] = tuple(f"face_{i}" for i in range(9)) + (
    "left_lane",
    "right_lane",
    "intersection",
    "speed",
)
_RELEASE_SUFFIX = "_f_13_ww_20_df_20.mat"
#: the plausible magnitude of a feature value (the module docstring)
FEATURE_LIMIT = 1e4


class ManeuverDataError(DataFormatError):
    """A maneuver data file is missing or malformed; the message names the file and the field."""


@dataclass
class ManeuverDataset:
    """Sequences of one maneuver data set.

    Attributes:
        features: S arrays (T_k, F) float32, time-major (step t is row t).
        labels: (S,) int64 class index into ``classes``.
        n_inside: the first ``n_inside`` features are inside observations, the other ``F - n_inside`` outside.
        classes: class names (MANEUVERS for Brain4Cars).
        feature_names: F names.
        ids: S identifiers ``"<class>:<index in its file>"``.
        step_seconds: seconds per step.
        source: where the data came from (a folder or "synthetic").
    """

    features: list[np.ndarray]
    labels: np.ndarray
    n_inside: int
    classes: tuple[str, ...] = MANEUVERS
    feature_names: tuple[str, ...] = BRAIN4CARS_FEATURE_NAMES
    ids: list[str] = field(default_factory=list)
    step_seconds: float = STEP_SECONDS
    source: str = ""

    def __post_init__(self) -> None:
        self.labels = np.asarray(self.labels, dtype=np.int64)
        if len(self.features) != len(self.labels):
            raise ManeuverDataError(f"{self.source}: {len(self.features)} sequences but {len(self.labels)} labels")
        if not self.ids:
            seen: dict[int, int] = {}
            ids = []
            for y in self.labels:
                k = seen.get(int(y), 0)
                seen[int(y)] = k + 1
                ids.append(f"{self.classes[int(y)]}:{k}")
            self.ids = ids
        F = self.n_features
        for i, x in enumerate(self.features):
            if x.ndim != 2 or x.shape[1] != F:
                raise ManeuverDataError(f"{self.source}: sequence {self.ids[i]} has shape {x.shape}, expected (T, {F})")
        if not 0 <= self.n_inside <= F:
            raise ManeuverDataError(f"{self.source}: n_inside={self.n_inside} outside [0, {F}]")

    @property
    def n_features(self) -> int:
        return len(self.feature_names)

    @property
    def n_outside(self) -> int:
        return self.n_features - self.n_inside

    def __len__(self) -> int:
        return len(self.features)

    def lengths(self) -> np.ndarray:
        return np.array([x.shape[0] for x in self.features], dtype=np.int64)

    def class_counts(self) -> dict[str, int]:
        return {c: int((self.labels == i).sum()) for i, c in enumerate(self.classes)}

    def subset(self, indices: Sequence[int] | np.ndarray) -> "ManeuverDataset":
        idx = [int(i) for i in indices]
        return ManeuverDataset(
            [self.features[i] for i in idx], self.labels[idx], self.n_inside, self.classes, self.feature_names,
            [self.ids[i] for i in idx], self.step_seconds, self.source,
        )

    def summary(self) -> dict[str, Any]:
        """Counts, steps and per-feature ranges (what ``srnn data check`` prints)."""
        allx = np.concatenate(self.features, axis=0) if self.features else np.zeros((0, self.n_features))
        lengths = self.lengths()
        return {
            "source": self.source,
            "sequences": len(self),
            "class_counts": self.class_counts(),
            "steps": {"min": int(lengths.min()) if len(lengths) else 0, "max": int(lengths.max()) if len(lengths) else 0,
                      "histogram": {int(t): int((lengths == t).sum()) for t in np.unique(lengths)}},
            "step_seconds": self.step_seconds,
            "features": self.n_features,
            "inside_features": self.n_inside,
            "outside_features": self.n_outside,
            "feature_ranges": {
                name: [float(allx[:, j].min()), float(allx[:, j].max())] if len(allx) else [0.0, 0.0]
                for j, name in enumerate(self.feature_names)
            },
        }


def resolve_root(data_root: str | os.PathLike | None) -> Path | None:
    """The data folder: ``data_root`` when given, else ``$SRNN_BRAIN4CARS_ROOT``, else None (synthetic); the rule of
    :func:`srnn_envs.sources.resolve_data_root` (``"synthetic"`` selects the synthetic source; a named folder that is
    missing or not a directory raises :class:`ManeuverDataError` naming it and where it came from)."""
    return resolve_data_root(
        data_root, ENV_VAR, error=ManeuverDataError,
        expected=f"a Brain4Cars folder holding features/{{class}}{_RELEASE_SUFFIX}",
    )


def _features_dir(root: Path) -> Path:
    if (root / "features").is_dir():
        return root / "features"
    if root.is_dir() and any(root.glob("*_f_*.mat")):
        return root
    if not root.exists():
        raise ManeuverDataError(f"{root}: no such folder (expected a Brain4Cars root holding features/*.mat)")
    raise ManeuverDataError(f"{root}: no features/ folder and no *_f_*.mat file in it (expected ROOT/features/{{class}}_f_13_ww_20_df_20.mat)")


def class_file(root: str | os.PathLike, cls: str) -> Path:
    """The one ``{cls}_f_*.mat`` file of class ``cls`` under ``root``; errors when none or several exist."""
    fdir = _features_dir(Path(root))
    matches = sorted(glob.glob(str(fdir / f"{glob.escape(cls)}_f_*.mat")))
    if not matches:
        raise ManeuverDataError(f"{fdir}: no file for class {cls!r} (expected {cls}{_RELEASE_SUFFIX})")
    if len(matches) > 1:
        raise ManeuverDataError(f"{fdir}: several files for class {cls!r}: {[os.path.basename(m) for m in matches]}; keep one")
    return Path(matches[0])


def _cells(mat: Mapping[str, Any], key: str, path: Path) -> list[Any]:
    if key not in mat:
        present = sorted(k for k in mat if not k.startswith("__"))
        raise ManeuverDataError(f"{path}: missing field {key!r} (fields present: {present})")
    v = mat[key]
    if not isinstance(v, np.ndarray) or v.dtype != object:
        raise ManeuverDataError(
            f"{path}: field {key!r} must be a cell array of matrices, got {type(v).__name__} "
            f"{getattr(v, 'dtype', '')} {getattr(v, 'shape', '')}"
        )
    if v.ndim != 2 or (v.size and 1 not in v.shape):
        raise ManeuverDataError(f"{path}: field {key!r} must be a 1 x S cell array, got shape {v.shape}")
    return list(v.ravel(order="F"))


def _matrix(cell: Any, path: Path, where: str) -> np.ndarray:
    a = np.asarray(cell)
    if a.dtype == object or not np.issubdtype(a.dtype, np.number):
        raise ManeuverDataError(f"{path}: {where} must be a numeric matrix, got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0:
        raise ManeuverDataError(f"{path}: {where} must be a non-empty 2-D matrix (features x steps), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ManeuverDataError(f"{path}: {where} holds a non-finite value at row {bad[0] + 1}, column {bad[1] + 1}")
    bad = outside_range(np.abs(a), 0.0, FEATURE_LIMIT)
    if bad is not None:
        raise ManeuverDataError(f"{path}: {where} holds {float(a[bad]):.6g} at row {bad[0] + 1}, column {bad[1] + 1}, "
                                f"outside the plausible range [-{FEATURE_LIMIT:g}, {FEATURE_LIMIT:g}] of a maneuver feature")
    return a.astype(np.float64)


def _read_class_file(path: Path) -> tuple[list[np.ndarray], int | None, tuple[str, ...] | None, float | None]:
    """Sequences (T, F) of one class file, the outside-feature count K, optional names and step seconds."""
    import scipy.io as sio

    try:
        mat = sio.loadmat(str(path))
    except FileNotFoundError:
        raise ManeuverDataError(f"{path}: no such file") from None
    except Exception as err:  # scipy raises ValueError, MatReadError, TypeError... on a corrupt file
        raise ManeuverDataError(f"{path}: not a readable MATLAB .mat file ({type(err).__name__}: {err})") from None
    data = _cells(mat, "data", path)
    obs = _cells(mat, "inputObs", path)
    if len(obs) != len(data):
        raise ManeuverDataError(f"{path}: field 'inputObs' holds {len(obs)} cells but 'data' holds {len(data)}; expected one per sequence")
    seqs: list[np.ndarray] = []
    K: int | None = None
    F: int | None = None
    for k, (d, o) in enumerate(zip(data, obs)):
        x = _matrix(d, path, f"data{{1,{k + 1}}}")
        z = _matrix(o, path, f"inputObs{{1,{k + 1}}}")
        if F is None:
            F = x.shape[0]
        elif x.shape[0] != F:
            raise ManeuverDataError(f"{path}: data{{1,{k + 1}}} has {x.shape[0]} feature rows, expected {F} like data{{1,1}}")
        if K is None:
            K = z.shape[0]
        if z.shape != (K, x.shape[1]) or K > F:
            raise ManeuverDataError(
                f"{path}: inputObs{{1,{k + 1}}} has shape {z.shape}, expected ({K}, {x.shape[1]}) (outside features x steps of data{{1,{k + 1}}})"
            )
        if not np.allclose(x[F - K :], z, atol=1e-5):
            raise ManeuverDataError(
                f"{path}: inputObs{{1,{k + 1}}} differs from the last {K} rows of data{{1,{k + 1}}}; "
                "expected the outside observations to be the last rows of data"
            )
        seqs.append(float32_checked(x.T, f"{path}: data{{1,{k + 1}}}", ManeuverDataError))
    names = None
    if "feature_names" in mat:
        raw = mat["feature_names"]
        try:
            names = tuple(str(np.asarray(c).ravel()[0]) for c in np.asarray(raw, dtype=object).ravel())
        except Exception:
            raise ManeuverDataError(f"{path}: field 'feature_names' must be a cell array of strings") from None
        if F is not None and len(names) != F:
            raise ManeuverDataError(f"{path}: field 'feature_names' names {len(names)} features, but data has {F} rows")
    step = None
    if "step_seconds" in mat:
        s = np.asarray(mat["step_seconds"], dtype=float).ravel()
        if s.size != 1 or not s[0] > 0:
            raise ManeuverDataError(f"{path}: field 'step_seconds' must be one positive number, got {s.tolist()}")
        step = float(s[0])
    return seqs, K, names, step


def load_maneuver_dataset(root: str | os.PathLike, classes: Sequence[str] = MANEUVERS) -> ManeuverDataset:
    """Read every class file of ``classes`` under ``root`` (layout in the module docstring).

    All files must agree on the feature count F, the outside count K, the names and the step length.
    """
    root = Path(root)
    features: list[np.ndarray] = []
    labels: list[int] = []
    ids: list[str] = []
    F = K = None
    names: tuple[str, ...] | None = None
    step: float | None = None
    first = f_file = None
    for ci, cls in enumerate(classes):
        path = class_file(root, cls)
        seqs, k, nm, st = _read_class_file(path)
        first = first or path
        for name, val, ref in (("outside feature count (inputObs rows)", k, K), ("feature names", nm, names), ("step_seconds", st, step)):
            if val is not None and ref is not None and val != ref:
                raise ManeuverDataError(f"{path}: {name} {val!r} differs from {ref!r} in {first}")
        if seqs:
            f = seqs[0].shape[1]
            if F is not None and f != F:
                raise ManeuverDataError(f"{path}: sequences have {f} features, but {f_file} has {F}")
            if F is None:
                F, f_file = f, path
        K = k if k is not None else K
        names = nm if nm is not None else names
        step = st if st is not None else step
        for j, x in enumerate(seqs):
            features.append(x)
            labels.append(ci)
            ids.append(f"{cls}:{j}")
    if not features:
        raise ManeuverDataError(f"{root}: the class files hold no sequence")
    assert F is not None and K is not None
    if names is None:
        names = BRAIN4CARS_FEATURE_NAMES if (F, K) == (13, 4) else tuple(
            [f"inside_{i}" for i in range(F - K)] + [f"outside_{i}" for i in range(K)]
        )
    return ManeuverDataset(features, np.array(labels), F - K, tuple(classes), names, ids, step or STEP_SECONDS, str(root))


def load_brain4cars(data_root: str | os.PathLike | None = None) -> ManeuverDataset:
    """The Brain4Cars release from ``data_root`` or ``$SRNN_BRAIN4CARS_ROOT``."""
    root = resolve_root(data_root)
    if root is None:
        raise ManeuverDataError(f"no Brain4Cars folder given: pass data_root= / --data-root or set {ENV_VAR}")
    return load_maneuver_dataset(root)


def save_maneuver_dataset(
    root: str | os.PathLike,
    sequences_by_class: Mapping[str, Sequence[np.ndarray]],
    feature_names: Sequence[str],
    n_outside: int,
    step_seconds: float = STEP_SECONDS,
    classes: Sequence[str] = MANEUVERS,
) -> list[Path]:
    """Write sequences in the release's layout so :func:`load_maneuver_dataset` (and ``srnn evaluate --task
    brain4cars --data-root ROOT``) reads them.

    Args:
        root: output folder; files go to ``root/features/{class}_f_{F}_ww_20_df_20.mat``.
        sequences_by_class: class name -> arrays (T_k, F) (time-major; T_k may vary). Every class of ``classes``
            gets a file; a class absent from the mapping gets an empty one.
        feature_names: F names; the last ``n_outside`` are the outside observations (written to ``inputObs``).
        n_outside: K, the number of outside features (1 <= K <= F).
        step_seconds: seconds per step, stored in the file.
    Returns the written paths.
    """
    import scipy.io as sio

    F = len(feature_names)
    if not 1 <= n_outside <= F:
        raise ValueError(f"save_maneuver_dataset: n_outside={n_outside} must be in [1, {F}]")
    unknown = set(sequences_by_class) - set(classes)
    if unknown:
        raise ValueError(f"save_maneuver_dataset: unknown class(es) {sorted(unknown)}; classes are {list(classes)}")
    fdir = Path(root) / "features"
    fdir.mkdir(parents=True, exist_ok=True)
    names = np.empty((1, F), dtype=object)
    for j, n in enumerate(feature_names):
        names[0, j] = str(n)
    paths = []
    for cls in classes:
        seqs = list(sequences_by_class.get(cls, []))
        data = np.empty((1, len(seqs)), dtype=object)
        obs = np.empty((1, len(seqs)), dtype=object)
        for k, x in enumerate(seqs):
            x = np.asarray(x, dtype=np.float64)
            if x.ndim != 2 or x.shape[1] != F or x.shape[0] < 1:
                raise ValueError(f"save_maneuver_dataset: class {cls!r} sequence {k} has shape {x.shape}, expected (T, {F})")
            if not np.all(np.isfinite(x)):
                raise ValueError(f"save_maneuver_dataset: class {cls!r} sequence {k} holds non-finite values")
            data[0, k] = x.T.copy()
            obs[0, k] = x.T[F - n_outside :].copy()
        path = fdir / f"{cls}_f_{F}_ww_20_df_20.mat"
        for old in fdir.glob(f"{glob.escape(cls)}_f_*.mat"):
            if old != path:
                old.unlink()  # one file per class, so the loader finds exactly one
        sio.savemat(str(path), {"data": data, "inputObs": obs, "feature_names": names, "step_seconds": float(step_seconds)})
        paths.append(path)
    return paths


# ---------------------------------------------------------------------------------------------- RNN pickles
@dataclass
class RNNPickle:
    """One of the authors' RNN-ready pickles.

    Attributes:
        features: N arrays (T_k, F) float32 with the padding steps removed.
        step_labels: N arrays (T_k,) int64 class indices (0-based, the pickle's labels minus 1).
        labels: (N,) the sequence label (the last step's).
        padded: (N,) number of leading padding steps that were removed.
        actions: class names of the file.
        params: the augmentation parameters of a training file (empty for a test file).
    """

    path: str
    features: list[np.ndarray]
    step_labels: list[np.ndarray]
    labels: np.ndarray
    padded: np.ndarray
    actions: tuple[str, ...]
    params: dict[str, Any]


def load_rnn_pickle(path: str | os.PathLike) -> RNNPickle:
    """Read a ``train_data_*.pik`` or ``test_data_*.pik`` file (Python 2 pickle, latin1)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            obj = pickle.load(fh, encoding="latin1")
    except FileNotFoundError:
        raise ManeuverDataError(f"{path}: no such file") from None
    except Exception as err:
        raise ManeuverDataError(f"{path}: not a readable pickle ({type(err).__name__}: {err})") from None
    if not isinstance(obj, dict):
        raise ManeuverDataError(f"{path}: expected a dict with 'features', 'labels', 'actions', got {type(obj).__name__}")
    for key in ("features", "labels"):
        if key not in obj:
            raise ManeuverDataError(f"{path}: missing key {key!r} (keys present: {sorted(obj)})")
    actions = tuple(obj.get("actions", MANEUVERS))
    X, Y = obj["features"], obj["labels"]
    cols: list[tuple[np.ndarray, np.ndarray]] = []
    if isinstance(X, np.ndarray) and X.ndim == 3:
        Y = np.asarray(Y)
        if Y.shape != X.shape[:2]:
            raise ManeuverDataError(f"{path}: 'labels' has shape {Y.shape}, expected {X.shape[:2]} (steps x sequences) like 'features' {X.shape}")
        cols = [(X[:, i, :], Y[:, i]) for i in range(X.shape[1])]
    elif isinstance(X, (list, tuple)) and isinstance(Y, (list, tuple)):
        if len(X) != len(Y):
            raise ManeuverDataError(f"{path}: 'features' lists {len(X)} sequences but 'labels' lists {len(Y)}")
        for i, (x, y) in enumerate(zip(X, Y)):
            x, y = np.asarray(x), np.asarray(y)
            if x.ndim != 3 or x.shape[1] != 1 or y.shape != (x.shape[0], 1):
                raise ManeuverDataError(f"{path}: features[{i}] / labels[{i}] have shapes {x.shape} / {y.shape}, expected (T, 1, F) / (T, 1)")
            cols.append((x[:, 0, :], y[:, 0]))
    else:
        raise ManeuverDataError(
            f"{path}: 'features' must be a (T, N, F) array or a list of (T, 1, F) arrays, got {type(X).__name__}"
        )
    feats, steps, labels, padded = [], [], [], []
    for i, (x, y) in enumerate(cols):
        y = np.asarray(y, dtype=np.int64)
        if y.min() < 0 or y.max() > len(actions):
            raise ManeuverDataError(f"{path}: labels of sequence {i} outside 0..{len(actions)}: {y.tolist()}")
        valid = np.flatnonzero(y > 0)
        if len(valid) == 0:
            raise ManeuverDataError(f"{path}: sequence {i} is all padding (every label 0)")
        p = int(valid[0])
        if np.any(y[p:] == 0):
            raise ManeuverDataError(f"{path}: sequence {i} has padding (label 0) after its first labelled step: {y.tolist()}")
        feats.append(float32_checked(np.asarray(x[p:], dtype=np.float64), f"{path}: features of sequence {i}", ManeuverDataError))
        steps.append(y[p:] - 1)
        labels.append(int(y[-1]) - 1)
        padded.append(p)
    params = dict(obj.get("params", {}) or {})
    return RNNPickle(str(path), feats, steps, np.array(labels, dtype=np.int64), np.array(padded, dtype=np.int64), actions, params)


@dataclass
class ReleasedSplit:
    """The released split mapped onto a :class:`ManeuverDataset` (indices into it)."""

    train: np.ndarray
    test: np.ndarray
    unused: np.ndarray
    train_columns: int
    train_columns_matched: int
    test_sequences: int
    files: tuple[str, str]
    overlap: int = 0  # sequences matched by both a training column and a test sequence (kept on the test side)

    def summary(self) -> dict[str, Any]:
        return {
            "train": int(len(self.train)), "test": int(len(self.test)), "unused": int(len(self.unused)),
            "train_columns": self.train_columns, "train_columns_matched": self.train_columns_matched,
            "test_sequences": self.test_sequences, "overlap": self.overlap, "files": list(self.files),
        }


def _find_pickle(root: Path, which: str, fold: str) -> Path:
    base = root / "rnn_splits" / "all" / fold
    matches = sorted(base.glob(f"{which}_data_*.pik"))
    if not matches:
        raise ManeuverDataError(f"{base}: no {which}_data_*.pik (expected the released RNN split)")
    return matches[0]


def released_split(dataset: ManeuverDataset, root: str | os.PathLike, fold: str = "fold_1", atol: float = 1e-5) -> ReleasedSplit:
    """Map the released RNN split of ``root/rnn_splits/all/<fold>`` onto ``dataset``'s sequences.

    A test sequence matches the .mat sequence with the same features (float32, ``atol``); a training column (an
    augmented sub-sequence: step 0 of the sequence followed by a contiguous block, right-aligned) matches the
    sequence whose rows it reproduces. Every test sequence must match (else an error names it); training columns
    that match nothing are counted. Sequences in neither set are ``unused``.
    """
    root = Path(root)
    test_path, train_path = _find_pickle(root, "test", fold), _find_pickle(root, "train", fold)
    te, tr = load_rnn_pickle(test_path), load_rnn_pickle(train_path)
    lengths = dataset.lengths()
    firsts = np.stack([x[0] for x in dataset.features]).astype(np.float64)  # (S, F): candidate lookup

    def match(x: np.ndarray, y: int, full: bool) -> int | None:
        for j in np.flatnonzero(np.abs(firsts - x[0]).max(axis=1) <= atol):
            if int(dataset.labels[j]) != y:
                continue
            s = dataset.features[j]
            if full:
                if s.shape == x.shape and np.allclose(s, x, atol=atol):
                    return j
                continue
            if not np.allclose(s[0], x[0], atol=atol):
                continue
            rest = x[1:]
            if len(rest) == 0:
                return j
            # rest is a contiguous block s[a:a+len(rest)]
            for a in range(0, len(s) - len(rest) + 1):
                if np.allclose(s[a : a + len(rest)], rest, atol=atol):
                    return j
        return None

    test_idx = []
    for i, (x, y) in enumerate(zip(te.features, te.labels)):
        j = match(x, int(y), full=True)
        if j is None:
            raise ManeuverDataError(f"{test_path}: test sequence {i} ({te.actions[int(y)]}) matches no sequence of {dataset.source}")
        test_idx.append(j)
    train_set: set[int] = set()
    matched = 0
    for x, y in zip(tr.features, tr.labels):
        j = match(x, int(y), full=len(x) == lengths.max())
        if j is None and len(x) == lengths.max():
            j = match(x, int(y), full=False)
        if j is not None:
            matched += 1
            train_set.add(j)
    test_set = set(test_idx)
    overlap = train_set & test_set
    train = np.array(sorted(train_set - test_set), dtype=np.int64)
    test = np.array(sorted(test_set), dtype=np.int64)
    unused = np.array(sorted(set(range(len(dataset))) - train_set - test_set), dtype=np.int64)
    # a sequence duplicated in the release can be matched on both sides; the test side wins (counted, not hidden)
    return ReleasedSplit(train, test, unused, len(tr.features), matched, len(te.features), (str(train_path), str(test_path)),
                         len(overlap))
