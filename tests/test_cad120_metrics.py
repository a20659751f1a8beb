"""CAD-120 metrics on hand-made predictions: confusion matrix, both macro-F1 averages, folds, the plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from srnn_envs.activity.metrics import (
    ANTICIPATION_LAST_SEGMENT,
    average_folds,
    confusion_matrix,
    macro_scores,
    per_class_scores,
    plot_confusion,
)
from srnn_envs.activity.protocol import loso_folds


def test_confusion_matrix_ignores_unlabelled_entries():
    y = np.array([0, 0, 1, 2, -1, 2])
    p = np.array([0, 1, 1, 0, 2, 2])
    cm = confusion_matrix(y, p, 3)
    assert cm.tolist() == [[1, 1, 0], [0, 1, 0], [1, 0, 1]]
    with pytest.raises(ValueError, match="predicted label 3 out of range"):
        confusion_matrix([0], [3], 3)
    with pytest.raises(ValueError, match="true label 5 out of range"):
        confusion_matrix([5], [0], 3)
    with pytest.raises(ValueError, match="y_true has 2 entries, y_pred 1"):
        confusion_matrix([0, 1], [0], 3)


def test_both_macro_averages_by_hand():
    # truth:  a a a a b b c ; prediction: a a a b b c c  (class d: absent from both -> not counted)
    y = np.array([0, 0, 0, 0, 1, 1, 2])
    p = np.array([0, 0, 0, 1, 1, 2, 2])
    cm = confusion_matrix(y, p, 4)
    s = per_class_scores(cm)
    # a: P 3/3, R 3/4 ; b: P 1/2, R 1/2 ; c: P 1/2, R 1/1
    np.testing.assert_allclose(s["precision"][:3], [1.0, 0.5, 0.5])
    np.testing.assert_allclose(s["recall"][:3], [0.75, 0.5, 1.0])
    f1 = [2 * 1 * 0.75 / 1.75, 0.5, 2 * 0.5 * 1 / 1.5]
    np.testing.assert_allclose(s["f1"][:3], f1)
    assert s["counted"].tolist() == [True, True, True, False]
    m = macro_scores(cm)
    assert m["f1_mean"] == pytest.approx(np.mean(f1))  # way 1: mean of per-class F1
    P, R = np.mean([1.0, 0.5, 0.5]), np.mean([0.75, 0.5, 1.0])
    assert m["f1_of_means"] == pytest.approx(2 * P * R / (P + R))  # way 2: F1 of macro P and macro R
    assert m["f1_mean"] != pytest.approx(m["f1_of_means"])  # the two ways differ here
    assert m["precision"] == pytest.approx(P) and m["recall"] == pytest.approx(R)
    assert m["accuracy"] == pytest.approx(5 / 7) and m["count"] == 7 and m["classes_counted"] == 3


def test_never_predicted_and_never_true_classes_count_as_zero():
    # class 1 is true but never predicted (precision 0/0 -> 0); class 2 predicted but never true (recall -> 0)
    y = np.array([0, 0, 1, 1])
    p = np.array([0, 0, 0, 2])
    m = macro_scores(confusion_matrix(y, p, 3))
    s = per_class_scores(confusion_matrix(y, p, 3))
    np.testing.assert_allclose(s["precision"], [2 / 3, 0.0, 0.0])
    np.testing.assert_allclose(s["recall"], [1.0, 0.0, 0.0])
    assert m["classes_counted"] == 3
    assert m["f1_mean"] == pytest.approx((2 * (2 / 3) / (5 / 3)) / 3)
    perfect = macro_scores(confusion_matrix([0, 1, 2, 2], [0, 1, 2, 2], 5))
    assert perfect["f1_mean"] == perfect["f1_of_means"] == perfect["accuracy"] == 1.0
    with pytest.raises(ValueError, match="empty"):
        macro_scores(np.zeros((3, 3)))


def test_fold_average_and_loso_folds(tmp_path: Path):
    avg = average_folds([{"f1_mean": 0.5, "count": 10}, {"f1_mean": 0.7, "count": 20}])
    assert avg["f1_mean"]["mean"] == pytest.approx(0.6) and avg["f1_mean"]["std"] == pytest.approx(0.1)
    p = tmp_path / "subjects.tsv"
    p.write_text("video_id\tsubject\nv1\tS1\nv2\tS3\nv3\tS1\nv4\tS4\n")
    folds = loso_folds(p)
    assert [f["subject"] for f in folds] == ["S1", "S3", "S4"]
    assert folds[0] == {"subject": "S1", "train": ["v2", "v4"], "test": ["v1", "v3"]}
    assert all(set(f["train"]) | set(f["test"]) == {"v1", "v2", "v3", "v4"} for f in folds)
    assert [f["subject"] for f in loso_folds({"a": "S1", "b": "S2"}, video_ids=["a", "b"])] == ["S1", "S2"]
    with pytest.raises(ValueError, match="no subject for video"):
        loso_folds(p, video_ids=["v1", "v9"])
    with pytest.raises(ValueError, match="at least 2 subjects"):
        loso_folds({"a": "S1"})
    assert "last segment" in ANTICIPATION_LAST_SEGMENT


def test_confusion_plot(tmp_path: Path):
    cm = confusion_matrix([0, 1, 1, 2], [0, 1, 2, 2], 3)
    path = plot_confusion(cm, ["a", "b", "c"], tmp_path / "sub" / "cm.png", "test")
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
