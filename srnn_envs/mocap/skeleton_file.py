"""A motion-capture data set described as data: the skeleton file (Human3.6M's is ``skeletons/h36m.json``).

One JSON object per data set (no code change for a new one)::

    {"name": "h36m", "columns": 99, "frame_rate": 50, "target_rate": 25,
     "layout": "dataset/{subject}/{action}_{subaction}.txt",
     "actions": ["directions", ...], "train_subjects": ["S1", ...], "test_subject": "S5",
     "metric_ignore": [0, 1, 2, 3, 4, 5],
     "nodes": {"torso": {"type": "torso", "columns": [[0, 5], [36, 47]]}, ...},
     "spatial_edges": [["torso", "right_arm"], ...],
     "joints": {"parents": [-1, 0, ...], "offsets": [[0, 0, 0], ...], "rotation_columns": "3+3j",
                "names": ["hips", ...]}}

- ``columns``: comma-separated values per line of a data file; ``frame_rate`` of the files and ``target_rate``
  after downsampling (their ratio must be a whole number: every ``frame_rate / target_rate``-th frame is kept).
- ``layout``: a file's path under the data root with ``{subject}`` (any folder name), ``{action}`` (one of
  ``actions``; it may appear twice) and ``{subaction}`` (a number: the subactions are whatever files exist).
- ``metric_ignore``: columns left out of the Euler-angle error (default 0-5: the global position and rotation).
  The error of :mod:`srnn_envs.mocap.metrics` converts every exp-map triple from column 3 on (the root position in
  columns 0-2), so a skeleton has ``3 + 3 * joints`` columns.
- ``nodes``: the st-graph nodes with inclusive column ranges and a node type (nodes of one type share a nodeRNN);
  the columns in no node must be constant in the training data (:meth:`Skeleton.check_constant_columns`).
  ``spatial_edges`` join nodes; every node has a temporal edge to itself.
- ``joints`` (optional, for forward kinematics and pictures): ``parents`` (-1 for the root, parents before
  children), ``offsets`` (the bone in the parent's frame), ``rotation_columns`` (``"A+Bj"``: joint j's exp-map in
  columns A+Bj .. A+Bj+2, or a list of first columns), optional ``names``. The root position is columns 0-2.

:func:`load_skeleton` reads a file, a shipped name (``"h36m"``, ``"h36m_legs"``) or a dict; None gives the default
(Human3.6M). Every error is a :class:`SkeletonError` naming the file and the field.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..sources import DataFormatError

__all__ = [
    "SKELETON_DIR",
    "DEFAULT_SKELETON",
    "SkeletonError",
    "Joints",
    "Skeleton",
    "load_skeleton",
    "canonical_subject",
    "node_of_column",
    "shipped_skeletons",
]

#: the skeleton files shipped with the package (package data)
SKELETON_DIR = Path(__file__).with_name("skeletons")
#: the name of the default skeleton (Human3.6M's 99 exp-map columns, the paper's five body parts)
DEFAULT_SKELETON = "h36m"
#: the highest plausible frame rate of a data set's files (frames per second)
MAX_FRAME_RATE = 1e5

_FIELDS = ("name", "columns", "frame_rate", "target_rate", "layout", "actions", "train_subjects", "test_subject",
           "metric_ignore", "nodes", "spatial_edges", "joints")
_OPTIONAL = ("metric_ignore", "joints")
_PLACEHOLDER = re.compile(r"\{([^{}]*)\}")
_ROTATION_RULE = re.compile(r"^\s*(\d+)\s*\+\s*(\d+)\s*\*?\s*j\s*$")
_NUMBERED_SUBJECT = re.compile(r"^[Ss]?\d+$")


class SkeletonError(DataFormatError):
    """A skeleton file (or a data set read through one) is invalid; the message names the file and the field."""


def _int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and np.isfinite(v)


@dataclass(frozen=True, eq=False)
class Joints:
    """The forward-kinematics tree: ``parents`` (J,) int64 (-1: the root), ``offsets`` (J, 3) float64 (the bone of
    joint j in its parent's frame), ``rotation_columns`` (J,) int64 (joint j's exp-map is columns c..c+2),
    ``names`` (J,) joint names (``joint0``, ... when the file gives none)."""

    parents: np.ndarray
    offsets: np.ndarray
    rotation_columns: np.ndarray
    names: tuple[str, ...]

    @property
    def count(self) -> int:
        return int(self.parents.shape[0])

    def index(self, joint: str | int) -> int:
        """A joint's index from its name or its number (a KeyError lists the names)."""
        if _int(joint) or (isinstance(joint, str) and joint.strip().isdigit()):
            j = int(joint)
            if 0 <= j < self.count:
                return j
        elif joint in self.names:
            return self.names.index(joint)
        raise KeyError(f"no joint {joint!r}; joints are 0..{self.count - 1} or the names {', '.join(self.names)}")


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A validated skeleton file (see the module docstring). Build with :func:`load_skeleton`.

    ``nodes``: node -> its columns (ascending, from the inclusive ranges); ``node_types``: node -> node type;
    ``source``: the file (or "dict") it came from, named in every error.
    """

    name: str
    source: str
    columns: int
    frame_rate: float
    target_rate: float
    layout: str
    actions: tuple[str, ...]
    train_subjects: tuple[str, ...]
    test_subject: str
    metric_ignore: tuple[int, ...]
    nodes: dict[str, tuple[int, ...]]
    node_types: dict[str, str]
    spatial_edges: tuple[tuple[str, str], ...]
    joints: Joints | None
    spec: dict[str, Any] = field(repr=False)

    # ------------------------------------------------------------------ derived facts
    @property
    def step(self) -> int:
        """Frames of the files per frame after downsampling (``frame_rate / target_rate``; 2 for Human3.6M)."""
        return int(round(self.frame_rate / self.target_rate))

    @property
    def type_names(self) -> tuple[str, ...]:
        """The node types in the order of their first node."""
        return tuple(dict.fromkeys(self.node_types.values()))

    @property
    def node_columns(self) -> tuple[int, ...]:
        """Every column of some node, ascending."""
        return tuple(sorted(c for cols in self.nodes.values() for c in cols))

    @property
    def constant_columns(self) -> tuple[int, ...]:
        """The columns in no node (constant in the training data; the normalisation drops them)."""
        used = set(self.node_columns)
        return tuple(c for c in range(self.columns) if c not in used)

    @property
    def subjects(self) -> tuple[str, ...]:
        """The training subjects, then the test subject."""
        return tuple(dict.fromkeys((*self.train_subjects, self.test_subject)))

    def to_dict(self) -> dict[str, Any]:
        """The file's JSON object (what a checkpoint stores, so a model is rebuilt on its own skeleton)."""
        return json.loads(json.dumps(self.spec))

    def same_as(self, other: "Skeleton") -> bool:
        """Whether two skeletons describe the same data set (their JSON objects are equal)."""
        return self.to_dict() == other.to_dict()

    # ------------------------------------------------------------------ subjects and files
    def subject(self, subject: str | int) -> str:
        """:func:`canonical_subject`; when every subject of the file is numbered (Human3.6M's S1 .. S11), a name
        that is not (``"five"``) is a ValueError."""
        s = canonical_subject(subject)
        if not _NUMBERED_SUBJECT.match(s) and all(_NUMBERED_SUBJECT.match(x) for x in self.subjects):
            raise ValueError(f"subject {subject!r}: expected a subject number such as 5 or a name such as 'S5' "
                             f"(skeleton {self.name}'s subjects are {', '.join(self.subjects)})")
        return s

    def path(self, root: str | os.PathLike, subject: str | int, action: str, subaction: int) -> Path:
        """The file of one sequence: ``root / layout`` filled in."""
        return Path(root) / self.layout.format(subject=self.subject(subject), action=action, subaction=int(subaction))

    def _pattern(self, subject: str | None, action: str | None) -> re.Pattern:
        groups = {"subject": r"[^/]+" if subject is None else re.escape(subject),
                  "action": "|".join(re.escape(a) for a in sorted(self.actions, key=len, reverse=True))
                  if action is None else re.escape(action),
                  "subaction": r"\d+"}
        out, seen, pos = [], set(), 0
        for m in _PLACEHOLDER.finditer(self.layout):
            out.append(re.escape(self.layout[pos : m.start()]))
            key = m.group(1)
            out.append(f"(?P={key})" if key in seen else f"(?P<{key}>{groups[key]})")
            seen.add(key)
            pos = m.end()
        out.append(re.escape(self.layout[pos:]))
        return re.compile("".join(out))

    def find(
        self, root: str | os.PathLike, subject: str | int | None = None, action: str | None = None
    ) -> dict[tuple[str, str, int], Path]:
        """Every file of the layout under ``root`` (optionally of one subject / action): ``{(subject, action,
        subaction): path}``, sorted. Only the skeleton's actions count; no file is read. A directory in a file's place
        counts (the reader then names it), so nothing of the layout is passed over silently."""
        root = Path(root)
        subject = None if subject is None else self.subject(subject)
        glob = self.layout.format(subject=subject or "*", action=action or "*", subaction="*")
        pattern = self._pattern(subject, action)
        out = {}
        for p in root.glob(glob):
            m = pattern.fullmatch(p.relative_to(root).as_posix())
            if m:
                out[(self.subject(m.group("subject")), m.group("action"), int(m.group("subaction")))] = p
        return dict(sorted(out.items()))

    def subactions(self, root: str | os.PathLike, subject: str | int, action: str) -> list[int]:
        """The subaction numbers of the files that exist for (subject, action), ascending."""
        return [k[2] for k in self.find(root, subject, action)]

    def check_constant_columns(self, data: Mapping[Any, np.ndarray], threshold: float = 1e-4) -> None:
        """Raise :class:`SkeletonError` naming the columns in no node that vary in ``data`` (the training frames,
        ``{key: (T, columns)}``): the st-graph would drop motion without a word. A column varies when its std over
        the pooled frames is at least ``threshold`` (the normalisation's rule for a kept column)."""
        cols = list(self.constant_columns)
        if not cols or not data:
            return
        x = np.concatenate([np.asarray(v, dtype=np.float64)[:, cols] for v in data.values()], axis=0)
        std = x.std(axis=0)
        bad = [c for c, s in zip(cols, std) if s >= threshold]
        if bad:
            raise SkeletonError(
                f"{self.source}: nodes: column(s) {bad} belong to no node but vary in the training data (std up to "
                f"{float(std.max()):.3g}); columns in no node must be constant: add them to a node"
            )


def canonical_subject(subject: str | int) -> str:
    """Canonical subject name: a numbered one as ``S{n}`` (``5``, ``"s5"`` -> ``"S5"``), any other folder name as it
    is (``"train"``). Raises ValueError for an empty name or one that is not a single folder."""
    s = str(subject).strip()
    if _NUMBERED_SUBJECT.match(s):
        return f"S{int(s.lstrip('Ss'))}"
    if not s or "/" in s or "\\" in s or s in (".", ".."):
        raise ValueError(f"subject {subject!r}: expected a subject folder name such as 'S5' or 'train'")
    return s


# ---------------------------------------------------------------------------------------------------- reading
def _fail(source: str, where: str, msg: str) -> SkeletonError:
    return SkeletonError(f"{source}: {where}: {msg}")


def _names(source: str, key: str, v: Any, allow_empty: bool = False) -> tuple[str, ...]:
    if not isinstance(v, list) or not all(isinstance(x, str) and x.strip() for x in v):
        raise _fail(source, key, f"expected a list of names, got {v!r}")
    if not v and not allow_empty:
        raise _fail(source, key, "expected at least one name")
    if len(set(v)) != len(v):
        raise _fail(source, key, f"{v} names an entry twice")
    return tuple(x.strip() for x in v)


def _ranges(source: str, where: str, v: Any, columns: int) -> tuple[int, ...]:
    if not isinstance(v, list) or not v:
        raise _fail(source, where, f"a node needs at least one inclusive column range [first, last], got {v!r}")
    out: list[int] = []
    for r in v:
        if not (isinstance(r, list) and len(r) == 2 and all(_int(x) for x in r)):
            raise _fail(source, where, f"expected inclusive ranges [first, last] of column numbers, got {r!r}")
        a, b = int(r[0]), int(r[1])
        if a < 0 or b < a:
            raise _fail(source, where, f"range {r}: expected 0 <= first <= last")
        if b >= columns:
            raise _fail(source, where, f"range {r} goes past the {columns} columns (0..{columns - 1})")
        out.extend(range(a, b + 1))
    if len(set(out)) != len(out):
        raise _fail(source, where, f"the ranges {v} overlap")
    return tuple(sorted(out))


def _joints(source: str, v: Any, columns: int) -> Joints:
    if not isinstance(v, Mapping):
        raise _fail(source, "joints", f"expected an object with parents, offsets, rotation_columns, got {v!r}")
    unknown = sorted(set(v) - {"parents", "offsets", "rotation_columns", "names"})
    if unknown:
        raise _fail(source, "joints", f"unknown field(s) {unknown}; expected parents, offsets, rotation_columns, names")
    for k in ("parents", "offsets", "rotation_columns"):
        if k not in v:
            raise _fail(source, f"joints.{k}", "missing")
    parents = v["parents"]
    if not isinstance(parents, list) or not parents or not all(_int(p) for p in parents):
        raise _fail(source, "joints.parents", f"expected a list of parent indices (-1 for the root), got {parents!r}")
    J = len(parents)
    if parents[0] != -1:
        raise _fail(source, "joints.parents", f"joint 0 must be the root (parent -1), got {parents[0]}")
    for j, p in enumerate(parents[1:], start=1):
        if not 0 <= p < j:
            raise _fail(source, "joints.parents", f"joint {j}: parent {p} must be an earlier joint (0..{j - 1})")
    offsets = v["offsets"]
    if not (isinstance(offsets, list) and len(offsets) == J
            and all(isinstance(o, list) and len(o) == 3 and all(_number(x) for x in o) for o in offsets)):
        raise _fail(source, "joints.offsets", f"expected {J} bone offsets [x, y, z] (one per parent), got {offsets!r:.80}")
    rule = v["rotation_columns"]
    if isinstance(rule, str):
        m = _ROTATION_RULE.match(rule)
        if not m:
            raise _fail(source, "joints.rotation_columns", f"expected 'A+Bj' (e.g. '3+3j') or a list, got {rule!r}")
        rot = [int(m.group(1)) + int(m.group(2)) * j for j in range(J)]
    elif isinstance(rule, list) and len(rule) == J and all(_int(c) for c in rule):
        rot = [int(c) for c in rule]
    else:
        raise _fail(source, "joints.rotation_columns", f"expected 'A+Bj' or a list of {J} first columns, got {rule!r}")
    for j, c in enumerate(rot):
        if not 0 <= c or c + 2 >= columns:
            raise _fail(source, "joints.rotation_columns",
                        f"joint {j}: columns {c}..{c + 2} go past the {columns} columns (0..{columns - 1})")
    names = _names(source, "joints.names", v["names"]) if "names" in v else tuple(f"joint{j}" for j in range(J))
    if len(names) != J:
        raise _fail(source, "joints.names", f"{len(names)} names for {J} joints")
    return Joints(np.asarray(parents, np.int64), np.asarray(offsets, np.float64), np.asarray(rot, np.int64), names)


def _from_dict(d: Mapping[str, Any], source: str) -> Skeleton:
    if not isinstance(d, Mapping):
        raise SkeletonError(f"{source}: expected a JSON object, got {type(d).__name__}")
    unknown = sorted(set(d) - set(_FIELDS))
    if unknown:
        raise SkeletonError(f"{source}: unknown field(s) {unknown}; the fields are {', '.join(_FIELDS)}")
    missing = [k for k in _FIELDS if k not in d and k not in _OPTIONAL]
    if missing:
        raise SkeletonError(f"{source}: missing field(s) {missing}")
    name = d["name"]
    if not isinstance(name, str) or not name.strip():
        raise _fail(source, "name", f"expected a non-empty string, got {name!r}")
    columns = d["columns"]
    if not _int(columns) or columns < 1:
        raise _fail(source, "columns", f"expected a positive integer (values per line), got {columns!r}")
    columns = int(columns)
    if columns < 6 or columns % 3 != 0:
        raise _fail(source, "columns", f"{columns}: the Euler-angle error reads the root (columns 0-5) and one exp-map "
                                       "triple per joint, so columns must be 3 + 3 * joints (6, 9, ..., 99)")
    for k in ("frame_rate", "target_rate"):
        if not _number(d[k]) or d[k] <= 0:
            raise _fail(source, k, f"expected a positive number of frames per second, got {d[k]!r}")
        if d[k] > MAX_FRAME_RATE:
            raise _fail(source, k, f"{d[k]!r} frames per second is beyond any capture system; expected at most "
                                   f"{MAX_FRAME_RATE:g}")
    ratio = float(d["frame_rate"]) / float(d["target_rate"])
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise _fail(source, "target_rate", f"frame_rate / target_rate = {ratio:g} must be a whole number (the "
                                           "downsampling keeps every n-th frame)")
    layout = d["layout"]
    if not isinstance(layout, str):
        raise _fail(source, "layout", f"expected a path pattern string, got {layout!r}")
    keys = _PLACEHOLDER.findall(layout)
    bad = sorted(set(keys) - {"subject", "action", "subaction"})
    if bad or "{" in _PLACEHOLDER.sub("", layout) or "}" in _PLACEHOLDER.sub("", layout):
        raise _fail(source, "layout", f"{layout!r}: only {{subject}}, {{action}} and {{subaction}} may be filled in "
                                      f"(found {bad or 'an unmatched brace'})")
    for k in ("subject", "action", "subaction"):
        if k not in keys:
            raise _fail(source, "layout", f"{layout!r} has no {{{k}}}")
    if keys.count("subject") > 1 or keys.count("subaction") > 1:
        raise _fail(source, "layout", f"{layout!r}: {{subject}} and {{subaction}} may appear once")
    if layout.startswith("/") or ".." in Path(layout).parts:
        raise _fail(source, "layout", f"{layout!r} must be a path under the data root")
    actions = _names(source, "actions", d["actions"])
    try:
        train = tuple(canonical_subject(s) for s in _names(source, "train_subjects", d["train_subjects"]))
        if not isinstance(d["test_subject"], str):
            raise ValueError(f"expected a subject name, got {d['test_subject']!r}")
        test = canonical_subject(d["test_subject"])
    except ValueError as err:
        raise _fail(source, "train_subjects / test_subject", str(err)) from None
    if test in train:
        raise _fail(source, "test_subject", f"{test} is also in train_subjects")
    ignore = d.get("metric_ignore", [0, 1, 2, 3, 4, 5])
    if not isinstance(ignore, list) or not all(_int(c) and 0 <= c < columns for c in ignore):
        raise _fail(source, "metric_ignore", f"expected a list of column numbers in 0..{columns - 1}, got {ignore!r}")
    nodes_in = d["nodes"]
    if not isinstance(nodes_in, Mapping) or not nodes_in:
        raise _fail(source, "nodes", f"expected an object of nodes {{name: {{type, columns}}}}, got {nodes_in!r}")
    nodes: dict[str, tuple[int, ...]] = {}
    types: dict[str, str] = {}
    owner: dict[int, str] = {}
    for n, spec in nodes_in.items():
        where = f"nodes.{n}"
        if not isinstance(spec, Mapping) or set(spec) != {"type", "columns"}:
            raise _fail(source, where, f"expected {{\"type\": NAME, \"columns\": [[first, last], ...]}}, got {spec!r}")
        if not isinstance(spec["type"], str) or not spec["type"].strip():
            raise _fail(source, f"{where}.type", f"expected a node type name, got {spec['type']!r}")
        cols = _ranges(source, f"{where}.columns", spec["columns"], columns)
        for c in cols:
            if c in owner:
                raise _fail(source, where, f"column {c} is also in node {owner[c]!r}; nodes must not overlap")
            owner[c] = n
        nodes[n], types[n] = cols, spec["type"].strip()
    width: dict[str, tuple[str, int]] = {}  # node type -> (its first node, its column count)
    for n, t in types.items():
        first, w = width.setdefault(t, (n, len(nodes[n])))
        if len(nodes[n]) != w:
            raise _fail(source, f"nodes.{n}.columns", f"{len(nodes[n])} columns, but node {first!r} of the same type "
                                                      f"{t!r} has {w}; nodes of one type share a nodeRNN, so they "
                                                      "need the same number of columns")
    edges_in = d["spatial_edges"]
    if not isinstance(edges_in, list):
        raise _fail(source, "spatial_edges", f"expected a list of [node, node] pairs, got {edges_in!r}")
    edges: list[tuple[str, str]] = []
    for e in edges_in:
        if not (isinstance(e, list) and len(e) == 2 and all(isinstance(x, str) for x in e)):
            raise _fail(source, "spatial_edges", f"expected [node, node], got {e!r}")
        for x in e:
            if x not in nodes:
                raise _fail(source, "spatial_edges", f"edge {e} names a missing node {x!r}; nodes are {list(nodes)}")
        if e[0] == e[1]:
            raise _fail(source, "spatial_edges", f"edge {e} joins a node to itself (temporal edges are implied)")
        if tuple(e) in edges or (e[1], e[0]) in edges:
            raise _fail(source, "spatial_edges", f"edge {e} is given twice")
        edges.append((e[0], e[1]))
    joints = _joints(source, d["joints"], columns) if d.get("joints") is not None else None
    return Skeleton(
        name.strip(), source, columns, float(d["frame_rate"]), float(d["target_rate"]), layout, actions, train, test,
        tuple(sorted(set(int(c) for c in ignore))), nodes, types, tuple(edges), joints, json.loads(json.dumps(dict(d))),
    )


def shipped_skeletons() -> list[str]:
    """Names of the skeleton files shipped with the package (``load_skeleton(name)`` reads them)."""
    return sorted(p.stem for p in SKELETON_DIR.glob("*.json"))


@lru_cache(maxsize=32)
def _read_file(path: str, mtime: float) -> Skeleton:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise SkeletonError(f"{path}: cannot read the skeleton file ({err})") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as err:
        raise SkeletonError(f"{path}:{err.lineno}: not valid JSON ({err.msg})") from None
    return _from_dict(d, path)


def _is_shipped_name(text: str) -> bool:
    """A bare name: no path separator and no ``.json`` suffix."""
    return not (os.sep in text or "/" in text or (os.altsep and os.altsep in text) or text.lower().endswith(".json"))


def load_skeleton(spec: "Skeleton | Mapping[str, Any] | str | os.PathLike | None" = None) -> Skeleton:
    """A :class:`Skeleton` from a file path, a shipped name (see :func:`shipped_skeletons`), a dict (e.g. a
    checkpoint's copy) or a Skeleton; None gives :data:`DEFAULT_SKELETON`. Raises :class:`SkeletonError`."""
    if isinstance(spec, Skeleton):
        return spec
    if spec is None:
        spec = DEFAULT_SKELETON
    if isinstance(spec, Mapping):
        return _from_dict(spec, "skeleton dict")
    if not isinstance(spec, (str, os.PathLike)):
        raise TypeError(f"skeleton must be a path, a shipped name, a dict or a Skeleton, got {type(spec).__name__}")
    text = os.fspath(spec)
    # a bare name (no separator, no .json) is a shipped name, never a file of the working folder: a user's data
    # folder called ``h36m`` must not shadow the shipped skeleton
    if isinstance(spec, str) and _is_shipped_name(text):
        shipped = SKELETON_DIR / f"{text}.json"
        if not shipped.is_file():
            raise SkeletonError(f"{text}: no shipped skeleton of that name (shipped skeletons: "
                                f"{', '.join(shipped_skeletons())}; a file path needs a separator or .json)")
        return _read_file(os.fspath(shipped), shipped.stat().st_mtime)
    path = Path(spec)
    if not path.is_file():
        raise SkeletonError(f"{os.fspath(spec)}: no such skeleton file (shipped skeletons: {', '.join(shipped_skeletons())})")
    return _read_file(os.fspath(path), path.stat().st_mtime)


def node_of_column(skeleton: Skeleton) -> dict[int, str]:
    """column -> the node that owns it."""
    return {c: n for n, cols in skeleton.nodes.items() for c in cols}
