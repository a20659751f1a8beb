"""Every branch of the maneuver metrics on hand-made probability sequences (the authors' rules)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from srnn_envs.driving.metrics import (
    choose_threshold,
    evaluate_probabilities,
    first_maneuver,
    fold_summary,
    maneuver_scores,
    normalize_probabilities,
    plot_threshold_sweep,
    sequence_decisions,
    threshold_labels,
    threshold_sweep,
)

S, LL, RL, LT, RT = range(5)
ALL = (LL, RL, LT, RT)


def seq(*steps) -> np.ndarray:
    """Probability rows from (class, probability) pairs; the rest of the mass goes evenly to the other classes."""
    rows = []
    for c, p in steps:
        r = np.full(5, (1.0 - p) / 4)
        r[c] = p
        rows.append(r)
    return np.array(rows)


def flat(n=7) -> np.ndarray:
    return seq(*[(S, 0.9)] * n)


def test_threshold_rule_only_demotes_weak_maneuvers():
    p = seq((LL, 0.5), (LL, 0.7), (S, 0.4), (RT, 0.59))
    np.testing.assert_array_equal(threshold_labels(p, 0.6), [S, LL, S, S])
    np.testing.assert_array_equal(threshold_labels(p, 0.3), [LL, LL, S, RT])
    # straight as argmax stays straight even when its probability is below the threshold
    assert threshold_labels(seq((S, 0.3)), 0.9)[0] == S


def test_firing_at_step_2_gives_4_seconds_and_first_firing_fixes_the_prediction():
    p = seq((S, 0.9), (LL, 0.8), (RL, 0.95), (RL, 0.95), (RL, 0.95), (RL, 0.95), (RL, 0.95))
    pred, ttm, t = first_maneuver(threshold_labels(p, 0.7))
    assert (pred, ttm, t) == (LL, 4.0, 1)  # 1-based step 2: (7 - 2) * 0.8
    assert first_maneuver(threshold_labels(p, 0.85))[:2] == (RL, pytest.approx(3.2))  # weak LL demoted: fires at step 3
    assert first_maneuver([LT, S, S, S, S, S, S])[1] == pytest.approx(4.8)  # first step
    assert first_maneuver([S] * 6 + [RT])[1] == 0.0  # last step: 0 s
    assert first_maneuver([S, S, RT], step_seconds=1.0)[1] == 0.0  # generalised to any length / step
    assert first_maneuver([S, RT, S, S, S], step_seconds=0.5)[1] == pytest.approx(1.5)
    assert first_maneuver([S] * 7) == (S, 0.0, None)  # never fires: straight


def test_missed_maneuver_lowers_recall_false_positive_lowers_precision():
    seqs = [
        seq(*[(S, 0.9)] * 3, *[(LL, 0.9)] * 4),  # LL fires at step 4: correct, 2.4 s
        seq(*[(LL, 0.55)] * 7),  # LL never crosses 0.6: predicted straight -> LL recall missed
        seq(*[(S, 0.9)] * 5, (LL, 0.95), (LL, 0.95)),  # a straight sequence crossing the threshold: false positive
        flat(),  # straight, correct
    ]
    labels = np.array([LL, LL, S, S])
    sc = evaluate_probabilities(seqs, labels, 0.6, (LL,))
    assert sc.per_class["lchange"]["recall"] == 0.5  # 1 of 2 lane changes found
    assert sc.per_class["lchange"]["precision"] == 0.5  # 1 of 2 LL predictions right (one is the straight one)
    assert sc.false_positive_rate == 0.5  # 1 of 2 straight sequences fired
    assert sc.time_to_maneuver == pytest.approx(2.4)  # only the correct prediction counts
    assert sc.confusion[LL][S] == 1 and sc.confusion[S][LL] == 1
    assert sc.f1 == pytest.approx(0.5)
    # lower threshold: the weak LL sequence fires at step 1 (4.8 s); mean over the two correct LL predictions
    lo = evaluate_probabilities(seqs, labels, 0.5, (LL,))
    assert lo.recall == 1.0 and lo.time_to_maneuver == pytest.approx((2.4 + 4.8) / 2)


def test_averages_over_maneuver_classes_and_zero_division_choices():
    # LL: 2 sequences both right (4.0 s and 0 s); RL: 1 sequence predicted LT; LT never occurs but is predicted once
    preds = np.array([LL, LL, LT, S])
    labels = np.array([LL, LL, RL, S])
    times = np.array([4.0, 0.0, 2.4, 0.0])
    sc = maneuver_scores(preds, labels, times, ALL)
    assert sc.per_class["lchange"] == {"precision": 1.0, "recall": 1.0, "time_to_maneuver": 2.0, "sequences": 2, "predicted": 2}
    assert sc.per_class["rchange"]["precision"] == 0.0  # never predicted: 0, not NaN
    assert sc.per_class["rchange"]["recall"] == 0.0
    assert sc.per_class["lturn"]["precision"] == 0.0 and sc.per_class["lturn"]["recall"] == 0.0  # no LT sequence
    assert sc.precision == pytest.approx(1.0 / 4) and sc.recall == pytest.approx(1.0 / 4)
    assert sc.time_to_maneuver == 2.0  # classes without a correct prediction are left out of the time mean
    assert sc.false_positive_rate == 0.0
    none = maneuver_scores(np.array([S, S]), np.array([LL, RL]), np.zeros(2), ALL)
    assert math.isnan(none.time_to_maneuver) and math.isnan(none.false_positive_rate)
    assert none.to_dict()["time_to_maneuver"] is None


def test_settings_restrict_the_averaged_classes():
    preds = np.array([LL, RT, S])
    labels = np.array([LL, LT, S])
    lane = maneuver_scores(preds, labels, np.array([3.2, 1.6, 0.0]), (LL, RL))
    turns = maneuver_scores(preds, labels, np.array([3.2, 1.6, 0.0]), (LT, RT))
    assert lane.precision == pytest.approx(0.5) and lane.recall == pytest.approx(0.5)
    assert turns.precision == 0.0 and turns.recall == 0.0


def test_sweep_choice_and_fold_summary(tmp_path):
    rng = np.random.default_rng(0)
    labels = np.array([S] * 10 + [LL] * 10)
    seqs = []
    for y in labels:
        p = 0.62 + 0.3 * rng.random() if y == LL else 0.5 + 0.09 * rng.random()  # straight sequences fire weakly
        seqs.append(seq(*[(LL, p)] * 7))
    sweep = threshold_sweep(seqs, labels, (LL,), thresholds=[0.3, 0.5, 0.6, 0.65, 0.8, 0.95])
    assert [s.threshold for s in sweep] == [0.3, 0.5, 0.6, 0.65, 0.8, 0.95]
    best = choose_threshold(sweep)
    assert best == 0.6  # the lowest threshold that separates them
    assert sweep[-1].recall < 1.0 and sweep[0].false_positive_rate == 1.0
    preds, _ = sequence_decisions(seqs, best)
    assert (preds == labels).all()
    summ = fold_summary([sweep[0], sweep[2]])
    assert summ["folds"] == 2 and summ["precision"] == pytest.approx((sweep[0].precision + sweep[2].precision) / 2)
    assert summ["precision_std"] == pytest.approx(abs(sweep[0].precision - sweep[2].precision) / 2)
    out = plot_threshold_sweep({"toy / all": ([s.threshold for s in sweep], sweep)}, str(tmp_path / "sweep.png"), chosen={"toy / all": best})
    assert (tmp_path / "sweep.png").stat().st_size > 1000 and out.endswith("sweep.png")
    with pytest.raises(ValueError, match="labels"):
        evaluate_probabilities(seqs, labels[:3], 0.5, (LL,))
    with pytest.raises(ValueError, match=r"\(T, C\)"):
        threshold_labels(np.zeros(5), 0.5)


# ---------------------------------------------------------------------------------------- the one normalisation
def test_normalize_probabilities_divides_by_the_sum_and_zeros_are_uniform():
    p = normalize_probabilities(np.array([1, 3, 0, 0, 4], np.float32))
    assert p.dtype == np.float64 and p.shape == (5,)
    np.testing.assert_array_equal(p, [0.125, 0.375, 0.0, 0.0, 0.5])
    np.testing.assert_array_equal(normalize_probabilities(np.zeros(5)), np.full(5, 0.2))  # no score: uniform
    np.testing.assert_array_equal(normalize_probabilities([0.0, 0.0, 0.0]), np.full(3, 1 / 3))
    # rows of a batch are normalised independently; a zero row next to a scored one stays uniform
    batch = normalize_probabilities(np.array([[2.0, 2.0, 0.0, 0.0, 0.0], [0.0] * 5, [0.0, 0.0, 0.0, 0.0, 7.0]]))
    np.testing.assert_array_equal(batch, [[0.5, 0.5, 0, 0, 0], [0.2] * 5, [0, 0, 0, 0, 1.0]])
    # the rule is only "sum > 0": scores are not validated here (the envs do that), a non-positive or NaN sum is uniform
    np.testing.assert_array_equal(normalize_probabilities([-1.0, 1.0]), [0.5, 0.5])
    np.testing.assert_array_equal(normalize_probabilities([np.nan, 1.0]), [0.5, 0.5])
    np.testing.assert_array_equal(normalize_probabilities([-1.0, 3.0]), [-0.5, 1.5])


def test_the_maneuver_env_reports_the_normalised_probability():
    from srnn_envs.driving.env import make_env

    env = make_env(synthetic={"sequences": 20}, reward="probability")
    _, info = env.reset(seed=0)
    for action in (np.zeros(5, np.float32), np.array([0, 1, 2, 3, 4], np.float32)):
        _, reward, _, _, step_info = env.step(action)
        expected = normalize_probabilities(action)[info["label"]]
        assert reward == step_info["probability"] == expected
