"""The CAD-120 protocol: leave-one-subject-out folds (the subjects from ``subjects.tsv`` for the real data)."""

from __future__ import annotations

import os
from typing import Any, Mapping, Sequence

from .data import read_subjects

__all__ = ["loso_folds"]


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
