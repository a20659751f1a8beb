"""CAD-120 metrics: macro F1 over classes (both ways of averaging), precision/recall, confusion matrices, plots,
and the average over folds (the folds themselves: :mod:`srnn_envs.activity.protocol`). numpy only (matplotlib, with the Agg backend, for the plot).

Macro averaging over classes, computed from the confusion matrix of one evaluation set:

- per class c: precision_c = TP/(TP+FP), recall_c = TP/(TP+FN), F1_c = 2 P R / (P + R);
- the classes counted are those that occur in the ground truth or in the predictions (scikit-learn's default
  label set); a ratio with a zero denominator counts as 0 (a class never predicted has precision 0, a class
  predicted but absent from the truth has recall 0); classes absent from both are not counted;
- ``f1_mean`` (way 1): the mean over counted classes of F1_c;
- ``f1_of_means`` (way 2): 2 P R / (P + R) of the macro precision P = mean_c precision_c and the macro recall
  R = mean_c recall_c (the way Koppula et al. report precision, recall and F1).

Fold results are averaged over folds (each fold's F1 computed on its own test subject), mean and standard
deviation over folds.

Anticipation and the last segment (:data:`ANTICIPATION_LAST_SEGMENT`): at segment t the anticipated labels are
those of segment t+1. A video's last segment has no next segment, so it has no anticipation target (-1): it is
observed (its features update the model's state) but neither trained on nor scored. Anticipation scores
therefore count sum over videos of (T - 1) segments; detection counts all T.
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = [
    "ANTICIPATION_LAST_SEGMENT",
    "confusion_matrix",
    "per_class_scores",
    "macro_scores",
    "average_folds",
    "plot_confusion",
]

ANTICIPATION_LAST_SEGMENT = (
    "anticipation: the last segment of each video has no next segment; it is observed but not scored "
    "(scores count T-1 segments per video)"
)


def confusion_matrix(y_true: Any, y_pred: Any, classes: int) -> np.ndarray:
    """(classes, classes) int64 counts, row = true class, column = predicted class.

    Entries with ``y_true < 0`` (no label: padding, the last segment in anticipation) are ignored. Predictions of
    scored entries must lie in [0, classes).
    """
    t = np.asarray(y_true).reshape(-1)
    p = np.asarray(y_pred).reshape(-1)
    if t.shape != p.shape:
        raise ValueError(f"confusion_matrix: y_true has {t.size} entries, y_pred {p.size}")
    keep = t >= 0
    t, p = t[keep].astype(np.int64), p[keep].astype(np.int64)
    if t.size and (t.max() >= classes):
        raise ValueError(f"confusion_matrix: true label {int(t.max())} out of range [0, {classes})")
    if p.size and (p.min() < 0 or p.max() >= classes):
        bad = p[(p < 0) | (p >= classes)][0]
        raise ValueError(f"confusion_matrix: predicted label {int(bad)} out of range [0, {classes})")
    return np.bincount(t * classes + p, minlength=classes * classes).reshape(classes, classes)


def _ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.divide(a, b, out=np.zeros_like(a, dtype=np.float64), where=b > 0)


def per_class_scores(cm: np.ndarray) -> dict[str, np.ndarray]:
    """Per-class ``precision``, ``recall``, ``f1`` (zero where undefined), ``support`` (true count) and
    ``counted`` (class occurs in truth or predictions) from a confusion matrix."""
    cm = np.asarray(cm, dtype=np.float64)
    tp = np.diag(cm)
    pred = cm.sum(axis=0)
    true = cm.sum(axis=1)
    precision = _ratio(tp, pred)
    recall = _ratio(tp, true)
    f1 = _ratio(2 * precision * recall, precision + recall)
    return {
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "support": true.astype(np.int64),
        "counted": (true + pred) > 0,
    }


def macro_scores(cm: np.ndarray) -> dict[str, float]:
    """Macro scores of a confusion matrix (module docstring): ``f1_mean``, ``f1_of_means``, ``precision``,
    ``recall`` (macro), ``accuracy``, ``count`` (scored entries), ``classes_counted``. All in [0, 1]."""
    s = per_class_scores(cm)
    c = s["counted"]
    if not c.any():
        raise ValueError("macro_scores: the confusion matrix is empty (nothing was scored)")
    p = float(s["precision"][c].mean())
    r = float(s["recall"][c].mean())
    total = float(np.asarray(cm).sum())
    return {
        "f1_mean": float(s["f1"][c].mean()),
        "f1_of_means": 2 * p * r / (p + r) if p + r > 0 else 0.0,
        "precision": p,
        "recall": r,
        "accuracy": float(np.trace(cm)) / total,
        "count": int(total),
        "classes_counted": int(c.sum()),
    }


def average_folds(folds: Sequence[Mapping[str, float]]) -> dict[str, dict[str, float]]:
    """Mean and standard deviation over folds of every numeric key: ``{key: {"mean", "std"}}``."""
    if not folds:
        raise ValueError("average_folds: no fold given")
    keys = [k for k in folds[0] if isinstance(folds[0][k], (int, float))]
    return {k: {"mean": float(np.mean([f[k] for f in folds])), "std": float(np.std([f[k] for f in folds]))} for k in keys}


def plot_confusion(cm: np.ndarray, class_names: Sequence[str], path: str | os.PathLike, title: str = "") -> str:
    """Row-normalised confusion matrix (rows: true class) as a PNG at ``path``; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cm = np.asarray(cm, dtype=np.float64)
    norm = _ratio(cm, cm.sum(axis=1, keepdims=True).repeat(cm.shape[1], axis=1))
    n = len(class_names)
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * n, 0.8 + 0.5 * n))
    im = ax.imshow(norm, vmin=0.0, vmax=1.0, cmap="Blues")
    ax.set_xticks(range(n), class_names, rotation=60, ha="right", fontsize=8)
    ax.set_yticks(range(n), [f"{c} ({int(cm[i].sum())})" for i, c in enumerate(class_names)], fontsize=8)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true (count)")
    for i in range(n):
        for j in range(n):
            if cm[i, j]:
                ax.text(j, i, f"{norm[i, j]:.2f}", ha="center", va="center", fontsize=6,
                        color="white" if norm[i, j] > 0.5 else "black")
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.04)
    fig.tight_layout()
    path = os.fspath(path)
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
