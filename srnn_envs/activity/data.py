"""CAD-120 loader: Koppula et al.'s released features with ground-truth segmentation (SVM-struct text format).

Layout, as users download it (``ROOT`` from ``data_root=``, ``--data-root`` or ``SRNN_CAD120_ROOT``, by the rule of
:func:`srnn_envs.sources.resolve_data_root`)::

    ROOT/segments_svm_format/{video}.txt          line 1: "nSeg nTemp"; then nSeg segment file names, then nTemp
                                                  temporal file names (any directory prefix; only the base name counts)
    ROOT/features_binary_svm_format/{video}_{k}.txt        segment k (1-based)
    ROOT/features_binary_svm_format/{video}_{k}_{k+1}.txt  temporal edges from segment k to k+1
    ROOT/subjects.tsv                             "video_id<TAB>subject" with a header line (not in the release: the
                                                  release carries no subject ids; needed for leave-one-subject-out)

Segment file: header ``nObj nObjObj nSkelObj 12 10 k`` (object count, object-object edge count = nObj*(nObj-1),
human-object edge count = nObj, the affordance and sub-activity class counts, the segment number), then

- nObj object lines ``affordance obj_id 1:v ... 180:v``;
- one skeleton line ``sub_activity skel_id 1:v ... 630:v``;
- nObjObj object-object lines ``aff_a aff_b id_a id_b 1:v ... 200:v`` (directed: a->b and b->a both appear);
- nSkelObj human-object lines ``affordance sub_activity obj_id 1:v ... 400:v``.

Temporal file: header ``nObj nSkel k k+1``, then nObj lines ``aff_k aff_k+1 obj_id 1:v ... 40:v`` and nSkel
(= 1) lines ``sub_k sub_k+1 skel_id 1:v ... 160:v``.

Labels are 1-based in the files and 0-based here (:data:`SUB_ACTIVITIES`, :data:`AFFORDANCES` give the names).
Features must be dense (indices 1..F in order), of the release's sizes (:data:`FEATURE_SIZES`) and inside the
plausible range :data:`FEATURE_RANGE` = [0, 1] (the release's features are binary: "features_binary_svm_format");
every label
that a file repeats (edge lines, temporal files) must agree with the node lines. Anything else malformed raises
:class:`CAD120FormatError` naming the file, the line and what was expected.

The release's two known quirks are handled deliberately and recorded in :attr:`CAD120Data.quirks` (with a third
record for files that are not read):

- ``temporal_past_last_segment``: temporal files ``{video}_{k}_{k+1}.txt`` whose segment k+1 has no segment file
  (the list ends at k). They describe no segment pair of the video and are ignored (listed in the record).
- ``files_not_read`` (only when there are such files): names in ``features_binary_svm_format`` that are not
  ``{video}_{k}.txt`` / ``{video}_{k}_{k+1}.txt`` or belong to a video without a list file; never read.
- ``unlisted_segments``: segment files beyond the list's last segment that do exist, with their temporal file
  (e.g. ``0510141923_4.txt`` while the list says 3 segments). By default they are NOT used: the list is the
  release's definition of the video, and the published evaluations read the list. ``include_unlisted=True``
  appends them (they must continue the chain: k = nSeg+1, nSeg+2, ... with every temporal file present). Either
  way each one is recorded.

Subjects: ``subjects.tsv`` lines for videos that the list does not hold are recorded as quirk
``subjects_without_video``; a listed video without a subject line is an error when ``subjects.tsv`` exists.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ..sources import DATA_ROOT_VARIABLES, DataFormatError, outside_range, read_text, resolve_data_root

__all__ = [
    "SUB_ACTIVITIES",
    "AFFORDANCES",
    "FEATURE_SIZES",
    "FEATURE_RANGE",
    "ENV_VAR",
    "CAD120FormatError",
    "Video",
    "CAD120Data",
    "parse_segment_file",
    "parse_temporal_file",
    "read_subjects",
    "load_cad120",
    "resolve_root",
]

#: the 10 sub-activity classes, in the release's label order (file label k+1 is SUB_ACTIVITIES[k])
SUB_ACTIVITIES: tuple[str, ...] = (
    "reaching", "moving", "pouring", "eating", "drinking", "opening", "placing", "closing", "null", "cleaning",
)
#: the 12 affordance classes, in the release's label order
AFFORDANCES: tuple[str, ...] = (
    "movable", "stationary", "reachable", "pourable", "pourto", "containable", "drinkable", "openable", "placeable",
    "closeable", "cleanable", "cleaner",
)
#: feature sizes of the release
FEATURE_SIZES: dict[str, int] = {
    "human": 630,
    "object": 180,
    "object-object": 200,
    "human-object": 400,
    "object/temporal": 40,
    "human/temporal": 160,
}
#: the plausible range of every feature value: the release's features are binarised (0 or 1)
FEATURE_RANGE: tuple[float, float] = (0.0, 1.0)
ENV_VAR = DATA_ROOT_VARIABLES["cad120"]  # SRNN_CAD120_ROOT


class CAD120FormatError(DataFormatError):
    """A CAD-120 file is missing or malformed; the message names the file, the line and what was expected."""


@dataclass
class Video:
    """One video: T segments, n objects (object order = increasing file object id).

    Arrays (float32 features, int64 0-based labels):
    ``human`` (T, 630); ``objects`` (T, n, 180); ``human_object`` (T, n, 400); ``object_object`` (T, n, n, 200),
    entry [t, i, j] the directed edge i->j (diagonal zero); ``human_temporal`` (T-1, 160) and ``object_temporal``
    (T-1, n, 40), entry k the edge from segment k to k+1; ``sub_activity`` (T,); ``affordance`` (T, n).
    """

    video_id: str
    human: np.ndarray
    objects: np.ndarray
    human_object: np.ndarray
    object_object: np.ndarray
    human_temporal: np.ndarray
    object_temporal: np.ndarray
    sub_activity: np.ndarray
    affordance: np.ndarray
    object_ids: tuple[int, ...]
    subject: str | None = None
    segment_files: tuple[str, ...] = ()

    @property
    def length(self) -> int:
        return int(self.human.shape[0])

    @property
    def num_objects(self) -> int:
        return int(self.objects.shape[1])


@dataclass
class CAD120Data:
    """What :func:`load_cad120` read: the videos (in video-id order) and the quirks met."""

    root: str
    videos: list[Video]
    quirks: dict[str, list[str]] = field(default_factory=dict)
    subjects: tuple[str, ...] = ()

    def summary(self) -> dict[str, Any]:
        """Counts for ``srnn data check``: videos, segments, objects histogram, label counts, quirk counts."""
        hist: dict[str, int] = {}
        for v in self.videos:
            hist[str(v.num_objects)] = hist.get(str(v.num_objects), 0) + 1
        sub = np.zeros(len(SUB_ACTIVITIES), dtype=np.int64)
        aff = np.zeros(len(AFFORDANCES), dtype=np.int64)
        for v in self.videos:
            sub += np.bincount(v.sub_activity, minlength=len(SUB_ACTIVITIES))
            aff += np.bincount(v.affordance.reshape(-1), minlength=len(AFFORDANCES))
        per_subject: dict[str, int] = {}
        for v in self.videos:
            per_subject[str(v.subject)] = per_subject.get(str(v.subject), 0) + 1
        lengths = [v.length for v in self.videos]
        return {
            "root": self.root,
            "videos": len(self.videos),
            "segments": int(sum(lengths)),
            "segments_per_video": {"min": int(min(lengths)), "max": int(max(lengths)), "mean": float(np.mean(lengths))},
            "objects_histogram": dict(sorted(hist.items())),
            "videos_per_subject": dict(sorted(per_subject.items())),
            "sub_activity_counts": {n: int(c) for n, c in zip(SUB_ACTIVITIES, sub)},
            "affordance_counts": {n: int(c) for n, c in zip(AFFORDANCES, aff)},
            "quirks": {k: len(v) for k, v in self.quirks.items()},
        }


# ---------------------------------------------------------------------------------------------------- parsing
def _ints(tokens: list[str], path: str, lineno: int, what: str) -> list[int]:
    try:
        return [int(t) for t in tokens]
    except ValueError:
        raise CAD120FormatError(f"{path}: line {lineno}: expected integer {what}, got {' '.join(tokens)!r}") from None


def _features(tokens: list[str], size: int, path: str, lineno: int, what: str) -> np.ndarray:
    """Dense ``i:v`` tokens with i = 1..size in order -> (size,) float32."""
    if len(tokens) != size:
        raise CAD120FormatError(
            f"{path}: line {lineno}: {what} line has {len(tokens)} features, expected {size} (dense 1:v ... {size}:v)"
        )
    out = np.empty(size, dtype=np.float64)
    for i, tok in enumerate(tokens):
        idx, sep, val = tok.partition(":")
        if not sep or idx != str(i + 1):
            raise CAD120FormatError(
                f"{path}: line {lineno}: {what} feature {i + 1}: expected '{i + 1}:value', got {tok!r}"
            )
        try:
            out[i] = float(val)
        except ValueError:
            raise CAD120FormatError(f"{path}: line {lineno}: {what} feature {i + 1}: value {val!r} is not a number") from None
    if not np.all(np.isfinite(out)):
        raise CAD120FormatError(f"{path}: line {lineno}: {what} has a non-finite feature value")
    bad = outside_range(out, *FEATURE_RANGE)
    if bad is not None:
        raise CAD120FormatError(f"{path}: line {lineno}: {what} feature {bad[0] + 1}: value {tokens[bad[0]].partition(':')[2]!r} "
                                f"is outside the plausible range [{FEATURE_RANGE[0]:g}, {FEATURE_RANGE[1]:g}] of the "
                                "binary feature release")
    return out.astype(np.float32)  # exact: every value is in [0, 1]


def _label(value: int, classes: int, path: str, lineno: int, what: str) -> int:
    if not 1 <= value <= classes:
        raise CAD120FormatError(f"{path}: line {lineno}: {what} label {value} out of range 1..{classes}")
    return value - 1


def _read_lines(path: str) -> list[str]:
    """The lines of an ASCII text file of the release (:func:`srnn_envs.sources.read_text`'s errors)."""
    return list(read_text(path, error=CAD120FormatError, encoding="ascii").lines)


def _read_header(path: str, layout: str) -> tuple[list[str], list[int]]:
    """The file's lines and its integer header: line 1 holds the fields named by ``layout`` (e.g. 'nObj nSkel k k+1')."""
    lines = _read_lines(path)
    if not lines:
        raise CAD120FormatError(f"{path}: line 1: empty file, expected the header '{layout}'")
    head = lines[0].split()
    want = len(layout.split())
    if len(head) != want:
        raise CAD120FormatError(f"{path}: line 1: header has {len(head)} fields, expected {want} '{layout}'")
    return lines, _ints(head, path, 1, "header counts")


@dataclass
class Segment:
    """One parsed segment file (0-based labels, objects in file order)."""

    human: np.ndarray  # (630,)
    sub_activity: int
    object_ids: list[int]
    objects: dict[int, np.ndarray]  # id -> (180,)
    affordance: dict[int, int]  # id -> label
    object_object: dict[tuple[int, int], np.ndarray]  # (a, b) -> (200,)
    human_object: dict[int, np.ndarray]  # id -> (400,)


def parse_segment_file(path: str | os.PathLike, segment: int | None = None) -> Segment:
    """Parse one segment file (format in the module docstring); ``segment`` checks the header's segment number."""
    path = os.fspath(path)
    lines, (n_obj, n_oo, n_so, n_aff, n_sub, k) = _read_header(path, "nObj nObjObj nSkelObj 12 10 k")
    if n_aff != len(AFFORDANCES) or n_sub != len(SUB_ACTIVITIES):
        raise CAD120FormatError(
            f"{path}: line 1: header declares {n_aff} affordance and {n_sub} sub-activity classes, expected 12 and 10"
        )
    if n_obj < 1:
        raise CAD120FormatError(f"{path}: line 1: header declares {n_obj} objects, expected at least 1")
    if n_oo != n_obj * (n_obj - 1):
        raise CAD120FormatError(
            f"{path}: line 1: header declares {n_oo} object-object edges, expected nObj*(nObj-1) = {n_obj * (n_obj - 1)}"
        )
    if n_so != n_obj:
        raise CAD120FormatError(f"{path}: line 1: header declares {n_so} human-object edges, expected nObj = {n_obj}")
    if segment is not None and k != segment:
        raise CAD120FormatError(f"{path}: line 1: header names segment {k}, expected {segment} (from the file name)")
    expected_lines = 1 + n_obj + 1 + n_oo + n_so
    if len(lines) != expected_lines:
        raise CAD120FormatError(
            f"{path}: has {len(lines)} lines, expected {expected_lines} (header, {n_obj} object, 1 skeleton, "
            f"{n_oo} object-object, {n_so} human-object lines)"
        )
    objects: dict[int, np.ndarray] = {}
    affordance: dict[int, int] = {}
    ids: list[int] = []
    ln = 1
    for _ in range(n_obj):
        ln += 1
        tok = lines[ln - 1].split()
        if len(tok) < 2:
            raise CAD120FormatError(f"{path}: line {ln}: expected an object line 'affordance obj_id 1:v ...'")
        lab, oid = _ints(tok[:2], path, ln, "object label and id")
        if oid in objects:
            raise CAD120FormatError(f"{path}: line {ln}: object id {oid} appears twice")
        affordance[oid] = _label(lab, n_aff, path, ln, "affordance")
        objects[oid] = _features(tok[2:], FEATURE_SIZES["object"], path, ln, "object")
        ids.append(oid)
    ln += 1
    tok = lines[ln - 1].split()
    if len(tok) < 2:
        raise CAD120FormatError(f"{path}: line {ln}: expected the skeleton line 'sub_activity skel_id 1:v ...'")
    lab, _sid = _ints(tok[:2], path, ln, "skeleton label and id")
    sub = _label(lab, n_sub, path, ln, "sub-activity")
    human = _features(tok[2:], FEATURE_SIZES["human"], path, ln, "skeleton")
    oo: dict[tuple[int, int], np.ndarray] = {}
    for _ in range(n_oo):
        ln += 1
        tok = lines[ln - 1].split()
        if len(tok) < 4:
            raise CAD120FormatError(f"{path}: line {ln}: expected an object-object line 'aff_a aff_b id_a id_b 1:v ...'")
        la, lb, a, b = _ints(tok[:4], path, ln, "object-object labels and ids")
        for oid, lab_ in ((a, la), (b, lb)):
            if oid not in objects:
                raise CAD120FormatError(f"{path}: line {ln}: object-object edge names unknown object id {oid}")
            if lab_ - 1 != affordance[oid]:
                raise CAD120FormatError(
                    f"{path}: line {ln}: object-object edge gives object {oid} affordance {lab_}, "
                    f"its object line says {affordance[oid] + 1}"
                )
        if a == b or (a, b) in oo:
            raise CAD120FormatError(f"{path}: line {ln}: object-object edge ({a}, {b}) is a self loop or a duplicate")
        oo[(a, b)] = _features(tok[4:], FEATURE_SIZES["object-object"], path, ln, "object-object")
    ho: dict[int, np.ndarray] = {}
    for _ in range(n_so):
        ln += 1
        tok = lines[ln - 1].split()
        if len(tok) < 3:
            raise CAD120FormatError(f"{path}: line {ln}: expected a human-object line 'affordance sub_activity obj_id 1:v ...'")
        la, ls, oid = _ints(tok[:3], path, ln, "human-object labels and id")
        if oid not in objects:
            raise CAD120FormatError(f"{path}: line {ln}: human-object edge names unknown object id {oid}")
        if oid in ho:
            raise CAD120FormatError(f"{path}: line {ln}: human-object edge for object {oid} appears twice")
        if la - 1 != affordance[oid] or ls - 1 != sub:
            raise CAD120FormatError(
                f"{path}: line {ln}: human-object edge labels ({la}, {ls}) disagree with the node lines "
                f"(affordance {affordance[oid] + 1}, sub-activity {sub + 1})"
            )
        ho[oid] = _features(tok[3:], FEATURE_SIZES["human-object"], path, ln, "human-object")
    return Segment(human, sub, ids, objects, affordance, oo, ho)


@dataclass
class TemporalLink:
    """One parsed temporal file (edges from segment k to k+1)."""

    human: np.ndarray  # (160,)
    sub_activity: tuple[int, int]  # labels at k and k+1 (0-based)
    objects: dict[int, np.ndarray]  # id -> (40,)
    affordance: dict[int, tuple[int, int]]


def parse_temporal_file(path: str | os.PathLike, segments: tuple[int, int] | None = None) -> TemporalLink:
    """Parse one temporal file; ``segments`` = (k, k+1) checks the header."""
    path = os.fspath(path)
    lines, (n_obj, n_skel, k0, k1) = _read_header(path, "nObj nSkel k k+1")
    if n_obj < 1 or n_skel != 1:
        raise CAD120FormatError(f"{path}: line 1: header declares {n_obj} objects and {n_skel} skeletons, expected >= 1 and 1")
    if k1 != k0 + 1 or (segments is not None and (k0, k1) != tuple(segments)):
        want = segments if segments is not None else (k0, k0 + 1)
        raise CAD120FormatError(f"{path}: line 1: header names segments {k0} {k1}, expected {want[0]} {want[1]}")
    if len(lines) != 1 + n_obj + n_skel:
        raise CAD120FormatError(
            f"{path}: has {len(lines)} lines, expected {1 + n_obj + n_skel} (header, {n_obj} object, 1 skeleton lines)"
        )
    objects: dict[int, np.ndarray] = {}
    aff: dict[int, tuple[int, int]] = {}
    for ln in range(2, 2 + n_obj):
        tok = lines[ln - 1].split()
        if len(tok) < 3:
            raise CAD120FormatError(f"{path}: line {ln}: expected an object temporal line 'aff_k aff_k+1 obj_id 1:v ...'")
        la, lb, oid = _ints(tok[:3], path, ln, "object temporal labels and id")
        if oid in objects:
            raise CAD120FormatError(f"{path}: line {ln}: object id {oid} appears twice")
        aff[oid] = (_label(la, len(AFFORDANCES), path, ln, "affordance"), _label(lb, len(AFFORDANCES), path, ln, "affordance"))
        objects[oid] = _features(tok[3:], FEATURE_SIZES["object/temporal"], path, ln, "object temporal")
    ln = 2 + n_obj
    tok = lines[ln - 1].split()
    if len(tok) < 3:
        raise CAD120FormatError(f"{path}: line {ln}: expected the skeleton temporal line 'sub_k sub_k+1 skel_id 1:v ...'")
    la, lb, _sid = _ints(tok[:3], path, ln, "skeleton temporal labels and id")
    sub = (_label(la, len(SUB_ACTIVITIES), path, ln, "sub-activity"), _label(lb, len(SUB_ACTIVITIES), path, ln, "sub-activity"))
    human = _features(tok[3:], FEATURE_SIZES["human/temporal"], path, ln, "skeleton temporal")
    return TemporalLink(human, sub, objects, aff)


def read_subjects(path: str | os.PathLike) -> dict[str, str]:
    """``subjects.tsv`` -> {video id: subject}. Header line ``video_id<TAB>subject`` required."""
    path = os.fspath(path)
    text = read_text(path, error=CAD120FormatError, encoding="ascii")
    if not text.lines or text.lines[0].split("\t") != ["video_id", "subject"]:
        raise CAD120FormatError(f"{path}: line 1: expected the header 'video_id<TAB>subject'")
    out: dict[str, str] = {}
    for i, line in text.numbered(start=2):
        if not line.strip():
            raise CAD120FormatError(f"{path}: line {i}: empty line, expected 'video_id<TAB>subject'")
        parts = line.split("\t")
        if len(parts) != 2 or not parts[0] or not parts[1]:
            raise CAD120FormatError(f"{path}: line {i}: expected 'video_id<TAB>subject', got {line!r}")
        if parts[0] in out:
            raise CAD120FormatError(f"{path}: line {i}: video {parts[0]!r} listed twice")
        out[parts[0]] = parts[1].strip()
    return out


# ---------------------------------------------------------------------------------------------------- videos
_FEATURE_NAME = re.compile(r"^(?P<vid>[^_]+)_(?P<a>\d+)(?:_(?P<b>\d+))?\.txt$")


def _read_list(path: str) -> tuple[int, int, list[str], list[str]]:
    lines = _read_lines(path)
    if not lines:
        raise CAD120FormatError(f"{path}: line 1: empty file, expected 'nSeg nTemp'")
    head = lines[0].split()
    if len(head) != 2:
        raise CAD120FormatError(f"{path}: line 1: expected 'nSeg nTemp', got {lines[0]!r}")
    n_seg, n_temp = _ints(head, path, 1, "'nSeg nTemp'")
    if n_seg < 1 or n_temp != n_seg - 1:
        raise CAD120FormatError(f"{path}: line 1: 'nSeg nTemp' = {n_seg} {n_temp}, expected nSeg >= 1 and nTemp = nSeg-1")
    names = [ln.strip() for ln in lines[1:]]
    if len(names) != n_seg + n_temp or any(not n for n in names):
        raise CAD120FormatError(f"{path}: has {len(names)} file names after line 1, expected nSeg+nTemp = {n_seg + n_temp} non-empty lines")
    vid = Path(path).stem
    base = [n.replace("\\", "/").rsplit("/", 1)[-1] for n in names]
    for i, b in enumerate(base):
        want = f"{vid}_{i + 1}.txt" if i < n_seg else f"{vid}_{i - n_seg + 1}_{i - n_seg + 2}.txt"
        if b != want:
            raise CAD120FormatError(f"{path}: line {i + 2}: file name {b!r}, expected {want!r}")
    return n_seg, n_temp, base[:n_seg], base[n_seg:]


def _build_video(vid: str, segs: list[Segment], links: list[TemporalLink], seg_files: list[str], feat_dir: str) -> Video:
    ids = sorted(segs[0].object_ids)
    for k, s in enumerate(segs):
        if sorted(s.object_ids) != ids:
            raise CAD120FormatError(
                f"{os.path.join(feat_dir, seg_files[k])}: objects {sorted(s.object_ids)} differ from segment 1's {ids}"
            )
    T, n = len(segs), len(ids)
    objects = np.stack([np.stack([s.objects[i] for i in ids]) for s in segs])
    ho = np.stack([np.stack([s.human_object[i] for i in ids]) for s in segs])
    oo = np.zeros((T, n, n, FEATURE_SIZES["object-object"]), dtype=np.float32)
    for t, s in enumerate(segs):
        for a in range(n):
            for b in range(n):
                if a != b:
                    key = (ids[a], ids[b])
                    if key not in s.object_object:
                        raise CAD120FormatError(f"{os.path.join(feat_dir, seg_files[t])}: missing object-object edge {key}")
                    oo[t, a, b] = s.object_object[key]
    sub = np.array([s.sub_activity for s in segs], dtype=np.int64)
    aff = np.array([[s.affordance[i] for i in ids] for s in segs], dtype=np.int64).reshape(T, n)
    ht = np.zeros((max(T - 1, 0), FEATURE_SIZES["human/temporal"]), dtype=np.float32)
    ot = np.zeros((max(T - 1, 0), n, FEATURE_SIZES["object/temporal"]), dtype=np.float32)
    for k, link in enumerate(links):
        where = os.path.join(feat_dir, f"{vid}_{k + 1}_{k + 2}.txt")
        if sorted(link.objects) != ids:
            raise CAD120FormatError(f"{where}: objects {sorted(link.objects)} differ from the segments' {ids}")
        if link.sub_activity != (int(sub[k]), int(sub[k + 1])):
            raise CAD120FormatError(
                f"{where}: skeleton labels {link.sub_activity[0] + 1} {link.sub_activity[1] + 1} disagree with "
                f"segments {k + 1} and {k + 2} ({sub[k] + 1} {sub[k + 1] + 1})"
            )
        for j, i in enumerate(ids):
            if link.affordance[i] != (int(aff[k, j]), int(aff[k + 1, j])):
                raise CAD120FormatError(
                    f"{where}: object {i} labels {link.affordance[i][0] + 1} {link.affordance[i][1] + 1} disagree "
                    f"with segments {k + 1} and {k + 2} ({aff[k, j] + 1} {aff[k + 1, j] + 1})"
                )
            ot[k, j] = link.objects[i]
        ht[k] = link.human
    human = np.stack([s.human for s in segs])
    return Video(vid, human, objects, ho, oo, ht, ot, sub, aff, tuple(ids), None, tuple(seg_files))


def resolve_root(data_root: str | os.PathLike | None) -> str | None:
    """``data_root``, else the ``SRNN_CAD120_ROOT`` environment variable, else None (the synthetic source); the rule
    of :func:`srnn_envs.sources.resolve_data_root` (``"synthetic"`` selects the synthetic source; a named folder
    that is missing or not a directory raises :class:`CAD120FormatError` naming it and where it came from).
    The folder comes back as a string (it is also the source's name in reports)."""
    root = resolve_data_root(
        data_root, ENV_VAR, error=CAD120FormatError,
        expected="a CAD-120 folder holding segments_svm_format/ and features_binary_svm_format/",
    )
    return None if root is None else os.fspath(root)


def load_cad120(
    root: str | os.PathLike,
    include_unlisted: bool = False,
    videos: Iterable[str] | None = None,
    progress: bool = False,
) -> CAD120Data:
    """Read every listed video under ``root`` (layout and quirks in the module docstring).

    Args:
        root: the data folder.
        include_unlisted: append existing segment files beyond a list's end (the ``unlisted_segments`` quirk).
        videos: only these video ids (default: every file in ``segments_svm_format``).
        progress: show a progress bar.
    """
    root = os.fspath(root)
    list_dir = os.path.join(root, "segments_svm_format")
    feat_dir = os.path.join(root, "features_binary_svm_format")
    for d in (list_dir, feat_dir):
        if not os.path.isdir(d):
            raise CAD120FormatError(f"{d}: no such folder; expected the CAD-120 layout ROOT/segments_svm_format, "
                                    "ROOT/features_binary_svm_format")
    listed = sorted(f[:-4] for f in os.listdir(list_dir) if f.endswith(".txt"))
    if not listed:
        raise CAD120FormatError(f"{list_dir}: holds no {{video}}.txt list file")
    if videos is not None:
        want = list(videos)
        missing = [v for v in want if v not in listed]
        if missing:
            raise CAD120FormatError(f"{list_dir}: no list file for video(s) {missing}")
        listed = sorted(want)
    # feature files by video
    by_video: dict[str, tuple[set[int], set[int]]] = {}
    files_of: dict[str, list[str]] = {}
    not_features: list[str] = []
    for f in sorted(os.listdir(feat_dir)):
        m = _FEATURE_NAME.match(f)
        if not m:
            not_features.append(f)
            continue
        files_of.setdefault(m.group("vid"), []).append(f)
        segs, temps = by_video.setdefault(m.group("vid"), (set(), set()))
        if m.group("b") is None:
            segs.add(int(m.group("a")))
        else:
            a, b = int(m.group("a")), int(m.group("b"))
            if b != a + 1:
                raise CAD120FormatError(f"{os.path.join(feat_dir, f)}: temporal file name joins segments {a} and {b}, expected k and k+1")
            temps.add(a)
    quirks: dict[str, list[str]] = {"temporal_past_last_segment": [], "unlisted_segments": [], "subjects_without_video": []}
    if videos is None:
        # nothing is skipped silently: files that belong to no listed video are reported
        unread = not_features + [f for v in sorted(set(files_of) - set(listed)) for f in files_of[v]]
        if unread:
            quirks["files_not_read"] = unread
    subj_path = os.path.join(root, "subjects.tsv")
    subjects = read_subjects(subj_path) if os.path.exists(subj_path) else None
    out: list[Video] = []
    it: Iterable[str] = listed
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(listed, desc="cad120", unit="video")
    for vid in it:
        n_seg, _n_temp, seg_files, temp_files = _read_list(os.path.join(list_dir, f"{vid}.txt"))
        have_segs, have_temps = by_video.get(vid, (set(), set()))
        # quirk: segment files beyond the list that continue the chain
        extra = sorted(k for k in have_segs if k > n_seg)
        k_last = n_seg
        for k in extra:
            if k != k_last + 1 or (k - 1) not in have_temps:
                raise CAD120FormatError(
                    f"{os.path.join(feat_dir, f'{vid}_{k}.txt')}: unlisted segment {k} does not continue the list "
                    f"(last segment {k_last}, needs {vid}_{k - 1}_{k}.txt)"
                )
            quirks["unlisted_segments"].append(f"{vid}_{k}.txt")
            k_last = k
        if include_unlisted and extra:
            seg_files = seg_files + [f"{vid}_{k}.txt" for k in extra]
            temp_files = temp_files + [f"{vid}_{k - 1}_{k}.txt" for k in extra]
        last = k_last if include_unlisted else n_seg
        # quirk: temporal files past the last segment file (no segment k+1 at all)
        for a in sorted(have_temps):
            if a >= k_last:
                quirks["temporal_past_last_segment"].append(f"{vid}_{a}_{a + 1}.txt")
        segs = [parse_segment_file(os.path.join(feat_dir, f), k + 1) for k, f in enumerate(seg_files)]
        links = [parse_temporal_file(os.path.join(feat_dir, f), (k + 1, k + 2)) for k, f in enumerate(temp_files)]
        assert len(segs) == last
        video = _build_video(vid, segs, links, seg_files, feat_dir)
        if subjects is not None:
            if vid not in subjects:
                raise CAD120FormatError(f"{subj_path}: no line for video {vid!r} (listed in {list_dir})")
            video.subject = subjects[vid]
        out.append(video)
    if subjects is not None and videos is None:
        quirks["subjects_without_video"] = sorted(set(subjects) - set(listed))
    subj = tuple(sorted({v.subject for v in out if v.subject is not None}))
    return CAD120Data(root, out, quirks, subj)
