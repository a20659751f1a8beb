"""The CAD-120 protocol: leave-one-subject-out folds (the subjects from ``subjects.tsv`` for the real data) and
the videos of one split of a fold (:func:`select_fold`)."""

from __future__ import annotations

import os
from typing import Any, Mapping, Sequence

import numpy as np

from ..batches import STSequence
from .data import Video, read_subjects

__all__ = ["SPLITS", "loso_folds", "select_fold"]

#: "train": every subject but the fold's; "test": the fold's subject; "all": every video (no fold)
SPLITS = ("all", "train", "test")


def loso_folds(subjects: str | os.PathLike | Mapping[str, str], video_ids: Sequence[str] | None = None
               ) -> list[dict[str, Any]]:
    """Leave-one-subject-out folds from ``subjects.tsv`` (a path) or a {video id: subject} mapping.

    Returns one fold per subject, in sorted subject order: ``{"subject", "train": [video ids], "test": [...]}``.
    With ``video_ids``, only those videos are used and every one of them must have a subject.
    """
    mapping = read_subjects(subjects) if isinstance(subjects, (str, os.PathLike)) else dict(subjects)
    if video_ids is not None:
        missing = [v for v in video_ids if v not in mapping]
        if missing:
            raise ValueError(f"loso_folds: no subject for video(s) {missing[:5]}")
        mapping = {v: mapping[v] for v in video_ids}
    subs = sorted(set(mapping.values()))
    if len(subs) < 2:
        raise ValueError(f"loso_folds: leave-one-subject-out needs at least 2 subjects, got {subs}")
    return [
        {
            "subject": s,
            "train": sorted(v for v, m in mapping.items() if m != s),
            "test": sorted(v for v, m in mapping.items() if m == s),
        }
        for s in subs
    ]


def select_fold(videos: Sequence[Video], fold: str | int | None, split: str) -> list[Video]:
    """The videos of one leave-one-subject-out split: ``fold`` names the held-out subject (its name, e.g. ``"S3"``,
    or its index in the sorted subject list); ``split="test"`` gives that subject's videos, ``split="train"`` every
    other subject's; with ``fold=None`` the split must be ``"all"`` (every video)."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    if fold is None:
        if split != "all":
            raise ValueError(f"split={split!r} needs a fold (the held-out subject); use split='all' without a fold")
        return list(videos)
    if split == "all":
        raise ValueError("a fold was given: choose split='train' (other subjects) or split='test' (the held-out one)")
    subjects = sorted({v.subject for v in videos if v.subject is not None})
    missing = [v.video_id for v in videos if v.subject is None]
    if missing:
        raise ValueError(f"folds need a subject for every video; no subject for {missing[:5]} (subjects.tsv?)")
    if isinstance(fold, (int, np.integer)) and not isinstance(fold, bool):
        if not 0 <= fold < len(subjects):
            raise ValueError(f"fold index {fold} out of range: {len(subjects)} subjects {subjects}")
        subject = subjects[int(fold)]
    else:
        subject = str(fold)
        if subject not in subjects:
            raise ValueError(f"fold {subject!r} is not a subject of this source; subjects: {subjects}")
    out = [v for v in videos if (v.subject == subject) == (split == "test")]
    if not out:
        raise ValueError(f"fold {subject!r}, split {split!r} holds no video")
    return out


#: how a CAD-120 model's training videos are split for model selection (:func:`validation_split`)
VALIDATION = ("videos", "subject")


def validation_split(seqs: Sequence[STSequence], how: str, fraction: float, seed: int
                     ) -> tuple[list[STSequence], list[STSequence]]:
    """(training, validation) videos of a model's training videos: ``how="videos"`` a seeded ``fraction`` of them
    (:func:`_hold_out`; none when ``fraction`` is 0), ``"subject"`` every video of their first subject in sorted
    order (``meta["subject"]``), the others train: selection on a person the model does not train on, as the
    test subject is (with ``fraction`` 0, no validation either)."""
    if how not in VALIDATION:
        raise ValueError(f"validation must be one of {VALIDATION}, got {how!r}")
    if how == "videos" or fraction <= 0:
        return _hold_out(seqs, fraction, seed)
    subjects = sorted({s.meta.get("subject") for s in seqs if s.meta.get("subject") is not None})
    if any(s.meta.get("subject") is None for s in seqs):
        raise ValueError("validation 'subject' needs a subject for every training video (subjects.tsv)")
    if len(subjects) < 2:
        raise ValueError(f"validation 'subject' needs two training subjects or more; the training videos have "
                         f"{subjects or 'none'}: use validation 'videos'")
    held = subjects[0]
    return [s for s in seqs if s.meta["subject"] != held], [s for s in seqs if s.meta["subject"] == held]


def _hold_out(seqs: Sequence[STSequence], fraction: float, seed: int) -> tuple[list[STSequence], list[STSequence]]:
    """(training, validation) videos: a seeded ``fraction`` of ``seqs`` (at least one of two or more) held out."""
    n = len(seqs)
    k = 0 if fraction <= 0 or n < 2 else max(1, int(round(fraction * n)))
    held = set(np.random.default_rng([seed, 120]).permutation(n)[:k].tolist())
    return [s for i, s in enumerate(seqs) if i not in held], [s for i, s in enumerate(seqs) if i in held]
