"""Maneuver-anticipation metrics, computed the way the authors' code computes them (``anticipatory-rnn/
maneuver-anticipation`` of Jain et al.: ``OutputActionThresh``, ``predictManeuver``, ``confusionMat``,
``getResults``).

An agent's action is a vector of C maneuver probabilities (each in [0, 1], a positive sum);
:func:`normalize_probabilities` divides it by its sum (the envs' rewards and info, and the evaluation, all use that
one rule).

For one sequence with per-step probabilities P (T, C):

1. threshold rule (``OutputActionThresh``): at each step the label is the most likely class, except that a
   maneuver (not "straight") whose probability is below the threshold becomes "straight";
2. the first step whose label is a maneuver fixes the sequence's prediction (``predictManeuver``); a sequence
   where no step fires is predicted "straight";
3. time-to-maneuver of a firing at 1-based step c is ``(T - c) * step_seconds``: ``(7 - c) * 0.8`` s in the
   release, so firing at step 2 gives 4.0 s and firing at the last step 0 s. (A sequence that never fires gets
   0 s, as in the original; it is never counted, see 5.)

Over a set of sequences (``confusionMat``, ``getResults``): the confusion matrix ``M[p, y]`` (rows predicted,
columns actual) and the summed times ``TM[p, y]``;

4. precision of maneuver c = ``M[c, c] / sum_y M[c, y]`` (a straight sequence predicted as c lowers it), recall
   = ``M[c, c] / sum_p M[p, c]`` (a maneuver predicted as straight, a missed maneuver, lowers it); both averaged
   over the maneuver classes of the setting (straight excluded, the ``[1:]`` of the original);
5. time-to-maneuver = the mean over maneuver classes of ``TM[c, c] / M[c, c]``: the average over the correct
   predictions of each class, then over classes;
6. false positive rate = the share of straight sequences predicted as any maneuver.

Two choices where the original yields NaN (0 / 0): a maneuver that is never predicted has precision 0 (the
original's NaN would make the whole mean NaN), and a maneuver with no correct prediction is left out of the
time-to-maneuver mean (NaN when no class has one). The threshold is chosen on training data only
(:func:`choose_threshold`, by F1 of the averaged precision and recall, as the authors' ``F1Plot``); the
authors picked it on the test folds. Fold results are averaged over folds with their standard deviation, as
``getBestResults`` does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .data import MANEUVERS, STEP_SECONDS

__all__ = [
    "THRESHOLD_ON", "THRESHOLD_RULES", "PUBLISHED_PROTOCOL", "balanced_threshold", "score_fold", "check_threshold_on",
    "STRAIGHT",
    "SETTING_TITLES",
    "DEFAULT_THRESHOLDS",
    "normalize_probabilities",
    "threshold_labels",
    "first_maneuver",
    "sequence_decisions",
    "confusion",
    "ManeuverScores",
    "maneuver_scores",
    "evaluate_probabilities",
    "threshold_sweep",
    "choose_threshold",
    "fold_summary",
    "plot_threshold_sweep",
]

#: index of "driving straight" (end_action) in MANEUVERS
STRAIGHT = 0
SETTING_TITLES = {"lane": "Lane change", "turns": "Turns", "all": "All maneuvers"}
#: thresholds swept when choosing one (below 1 / C the rule changes nothing for C classes)
DEFAULT_THRESHOLDS = tuple(np.round(np.arange(0.20, 0.96, 0.01), 2).tolist())


def normalize_probabilities(scores: Any, positive: bool = False) -> np.ndarray:
    """Maneuver scores (..., C) -> probabilities (..., C), float64: each row divided by its sum; a row whose sum is
    not positive (all zeros) counts as uniform, 1 / C each. ``positive=True``: every row is known to have a
    positive sum (a checked action), so the rows are divided without the test (the same values).

    The scores are not checked here: the maneuver envs check an action first
    (:func:`srnn_envs.driving.env.maneuver_probabilities`: values in [0, 1], a positive sum, else a ValueError), so
    what they normalise is valid; the uniform rule serves other callers. A row whose sum is NaN also comes out
    uniform.
    """
    a = np.asarray(scores, dtype=np.float64)
    s = a.sum(axis=-1, keepdims=True)
    if positive:
        return a / s
    return np.where(s > 0, a / np.where(s > 0, s, 1.0), 1.0 / a.shape[-1])


def threshold_labels(probs: np.ndarray, threshold: float, straight: int = STRAIGHT) -> np.ndarray:
    """Per-step labels (T,) from probabilities (T, C): the argmax, but "straight" where the argmax is a maneuver
    whose probability is below ``threshold`` (the original's ``OutputActionThresh``)."""
    p = np.asarray(probs, dtype=np.float64)
    if p.ndim != 2:
        raise ValueError(f"threshold_labels: probabilities must be (T, C), got shape {p.shape}")
    lab = p.argmax(axis=1)
    low = (lab != straight) & (p.max(axis=1) < threshold)
    lab[low] = straight
    return lab


def first_maneuver(labels: np.ndarray, step_seconds: float = STEP_SECONDS, straight: int = STRAIGHT) -> tuple[int, float, int | None]:
    """(prediction, time-to-maneuver in s, 0-based firing step or None) of one sequence's per-step labels
    (the original's ``predictManeuver``): the first maneuver label fixes the prediction, at ``(T - c) *
    step_seconds`` before the maneuver for 1-based step c; no maneuver label: straight, 0 s, None."""
    lab = np.asarray(labels)
    T = len(lab)
    fired = np.flatnonzero(lab != straight)
    if len(fired) == 0:
        return straight, 0.0, None
    t = int(fired[0])
    return int(lab[t]), round((T - (t + 1)) * float(step_seconds), 9), t


def sequence_decisions(
    prob_seqs: Sequence[np.ndarray], threshold: float, step_seconds: float = STEP_SECONDS, straight: int = STRAIGHT
) -> tuple[np.ndarray, np.ndarray]:
    """Predictions (N,) and times-to-maneuver (N,) of N probability sequences (T_k, C)."""
    preds = np.zeros(len(prob_seqs), dtype=np.int64)
    times = np.zeros(len(prob_seqs), dtype=np.float64)
    for i, p in enumerate(prob_seqs):
        preds[i], times[i], _ = first_maneuver(threshold_labels(p, threshold, straight), step_seconds, straight)
    return preds, times


def confusion(predictions: np.ndarray, labels: np.ndarray, times: np.ndarray, n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """``M[p, y]`` counts and ``TM[p, y]`` summed times (rows predicted, columns actual), as ``confusionMat``."""
    M = np.zeros((n_classes, n_classes))
    TM = np.zeros((n_classes, n_classes))
    np.add.at(M, (np.asarray(predictions, dtype=np.int64), np.asarray(labels, dtype=np.int64)), 1.0)
    np.add.at(TM, (np.asarray(predictions, dtype=np.int64), np.asarray(labels, dtype=np.int64)), np.asarray(times, dtype=np.float64))
    return M, TM


@dataclass
class ManeuverScores:
    """Scores of one setting on one set of sequences (fractions in [0, 1], times in seconds)."""

    precision: float
    recall: float
    time_to_maneuver: float
    false_positive_rate: float
    threshold: float
    per_class: dict[str, dict[str, float]] = field(default_factory=dict)
    confusion: list[list[float]] = field(default_factory=list)
    sequences: int = 0

    @property
    def f1(self) -> float:
        s = self.precision + self.recall
        return 2.0 * self.precision * self.recall / s if s > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "precision": self.precision, "recall": self.recall, "f1": self.f1,
            "time_to_maneuver": None if math.isnan(self.time_to_maneuver) else self.time_to_maneuver,
            "false_positive_rate": None if math.isnan(self.false_positive_rate) else self.false_positive_rate,
            "threshold": self.threshold, "sequences": self.sequences, "per_class": self.per_class,
            "confusion": self.confusion,
        }


def maneuver_scores(
    predictions: np.ndarray, labels: np.ndarray, times: np.ndarray, maneuver_classes: Sequence[int],
    n_classes: int = len(MANEUVERS), straight: int = STRAIGHT, threshold: float = float("nan"),
    class_names: Sequence[str] = MANEUVERS,
) -> ManeuverScores:
    """Precision, recall, time-to-maneuver (averaged over ``maneuver_classes``) and the false positive rate."""
    M, TM = confusion(predictions, labels, times, n_classes)
    per: dict[str, dict[str, float]] = {}
    prs, res, tts = [], [], []
    for c in maneuver_classes:
        predicted = M[c].sum()
        actual = M[:, c].sum()
        pr = M[c, c] / predicted if predicted > 0 else 0.0
        re = M[c, c] / actual if actual > 0 else 0.0
        tt = TM[c, c] / M[c, c] if M[c, c] > 0 else float("nan")
        prs.append(pr)
        res.append(re)
        if not math.isnan(tt):
            tts.append(tt)
        per[class_names[c]] = {"precision": float(pr), "recall": float(re), "time_to_maneuver": None if math.isnan(tt) else float(tt),
                               "sequences": int(actual), "predicted": int(predicted)}
    straight_total = M[:, straight].sum()
    fpr = (straight_total - M[straight, straight]) / straight_total if straight_total > 0 else float("nan")
    return ManeuverScores(
        float(np.mean(prs)) if prs else 0.0, float(np.mean(res)) if res else 0.0,
        float(np.mean(tts)) if tts else float("nan"), float(fpr), float(threshold), per, M.tolist(), int(len(labels)),
    )


def evaluate_probabilities(
    prob_seqs: Sequence[np.ndarray], labels: np.ndarray, threshold: float, maneuver_classes: Sequence[int],
    step_seconds: float = STEP_SECONDS, n_classes: int = len(MANEUVERS), straight: int = STRAIGHT,
    class_names: Sequence[str] = MANEUVERS,
) -> ManeuverScores:
    """Threshold rule + first firing + scores of N probability sequences (T_k, C) with labels (N,)."""
    if len(prob_seqs) != len(labels):
        raise ValueError(f"evaluate_probabilities: {len(prob_seqs)} probability sequences but {len(labels)} labels")
    preds, times = sequence_decisions(prob_seqs, threshold, step_seconds, straight)
    return maneuver_scores(preds, np.asarray(labels), times, maneuver_classes, n_classes, straight, threshold, class_names)


def threshold_sweep(
    prob_seqs: Sequence[np.ndarray], labels: np.ndarray, maneuver_classes: Sequence[int],
    thresholds: Sequence[float] = DEFAULT_THRESHOLDS, step_seconds: float = STEP_SECONDS, **kw: Any,
) -> list[ManeuverScores]:
    """:func:`evaluate_probabilities` at every threshold."""
    return [evaluate_probabilities(prob_seqs, labels, float(th), maneuver_classes, step_seconds, **kw) for th in thresholds]


def choose_threshold(sweep: Sequence[ManeuverScores]) -> float:
    """The threshold of the best F1 (of the class-averaged precision and recall) in a sweep on TRAINING data;
    ties go to the lowest threshold."""
    if not sweep:
        raise ValueError("choose_threshold: empty sweep")
    best = max(range(len(sweep)), key=lambda i: (round(sweep[i].f1, 12), -i))
    return sweep[best].threshold


def fold_summary(scores: Sequence[ManeuverScores]) -> dict[str, Any]:
    """Mean and standard deviation over folds (``getBestResults``): precision, recall, f1, time, FPR."""
    out: dict[str, Any] = {"folds": len(scores)}
    for key in ("precision", "recall", "f1", "time_to_maneuver", "false_positive_rate", "threshold"):
        vals = np.array([getattr(s, key) for s in scores], dtype=np.float64)
        ok = vals[~np.isnan(vals)]
        out[key] = float(ok.mean()) if len(ok) else None
        out[f"{key}_std"] = float(ok.std()) if len(ok) else None
    return out


def plot_threshold_sweep(
    curves: Mapping[str, tuple[Sequence[float], Sequence[ManeuverScores]]], path: str, title: str = "threshold sweep",
    chosen: Mapping[str, float] | None = None,
) -> str:
    """Precision, recall and F1 against the threshold, one panel per curve name (e.g. "srnn / all"); a dashed
    line marks the threshold chosen on training data. Written with matplotlib's Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    n = max(1, len(curves))
    cols = min(3, n)
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, (name, (ths, sc)) in zip(axes.ravel(), curves.items()):
        ax.plot(ths, [100 * s.precision for s in sc], label="precision")
        ax.plot(ths, [100 * s.recall for s in sc], label="recall")
        ax.plot(ths, [100 * s.f1 for s in sc], label="F1", linewidth=2)
        if chosen and name in chosen:
            ax.axvline(chosen[name], color="k", linestyle="--", linewidth=1, label="chosen (train)")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("threshold")
        ax.set_ylabel("%")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(curves):]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ------------------------------------------------------------------------------------------ one fold
# ------------------------------------------------------------------------------------------ cross-validation
#: where a fold's threshold is chosen: ``val`` (the validation part of the training folds, the default) or
#: ``test`` (the test fold itself: the authors' protocol, reported only as "published protocol")
THRESHOLD_ON = ("val", "test")


PUBLISHED_PROTOCOL = "published protocol: thresholds chosen on the test folds"


#: how a threshold is chosen from a sweep: ``balanced`` (the default) the best min(precision, recall),
#: ``f1`` the best F1 (:func:`srnn_envs.driving.metrics.choose_threshold`)
THRESHOLD_RULES = ("balanced", "f1")


def check_threshold_on(threshold_on: str, rule: str = "balanced") -> None:
    if threshold_on not in THRESHOLD_ON:
        raise ValueError(f"threshold_on: expected one of {list(THRESHOLD_ON)}, got {threshold_on!r}")
    if rule not in THRESHOLD_RULES:
        raise ValueError(f"threshold_rule: expected one of {list(THRESHOLD_RULES)}, got {rule!r}")


def balanced_threshold(sweep: Sequence[Any]) -> float:
    """The threshold of a sweep (ManeuverScores) where the worse of precision and recall is best; ties go to the
    lowest threshold. The table is judged on both; the best-F1 threshold of a confident model sits where its
    precision is well above its recall."""
    if not sweep:
        raise ValueError("balanced_threshold: empty sweep")
    best = max(range(len(sweep)), key=lambda i: (round(min(sweep[i].precision, sweep[i].recall), 12), -i))
    return sweep[best].threshold


def score_fold(
    val_probs: Sequence[np.ndarray], val_labels: np.ndarray, test_probs: Sequence[np.ndarray], test_labels: np.ndarray,
    maneuvers: Sequence[int], step_seconds: float, threshold_on: str = "val", threshold_rule: str = "balanced",
) -> tuple["ManeuverScores", list]:
    """One fold of the protocol: the threshold chosen by ``threshold_rule`` (:data:`THRESHOLD_RULES`) on the
    validation split (``threshold_on="test"``: the best F1 on the test split itself, the authors' choice,
    optimistic), the test split scored at it. Returns (test ManeuverScores, validation sweep)."""
    check_threshold_on(threshold_on, threshold_rule)
    vsweep = threshold_sweep(val_probs, val_labels, maneuvers, DEFAULT_THRESHOLDS, step_seconds)
    if threshold_on == "test":
        th = choose_threshold(threshold_sweep(test_probs, test_labels, maneuvers, DEFAULT_THRESHOLDS, step_seconds))
    else:
        th = balanced_threshold(vsweep) if threshold_rule == "balanced" else choose_threshold(vsweep)
    return evaluate_probabilities(test_probs, test_labels, th, maneuvers, step_seconds), vsweep
