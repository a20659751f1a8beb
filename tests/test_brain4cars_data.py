"""Brain4Cars loaders (.mat class files, the authors' pickles), the writer, folds and the released split."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from srnn_envs.driving.data import (
    MANEUVERS,
    ManeuverDataError,
    load_brain4cars,
    load_maneuver_dataset,
    load_rnn_pickle,
    released_split,
    save_maneuver_dataset,
)
from srnn_envs.driving.protocol import check_partition, fold_splits, stratified_folds, stratified_holdout

NAMES = [f"in{i}" for i in range(4)] + ["out0", "out1"]


def _write(tmp_path, rng, counts=(3, 2, 2, 1, 1), T=7):
    seqs = {c: [rng.random((T, 6)).astype(np.float32) for _ in range(n)] for c, n in zip(MANEUVERS, counts)}
    save_maneuver_dataset(tmp_path, seqs, NAMES, 2, step_seconds=0.5)
    return seqs


def _mat(path, data, obs, **extra):
    import scipy.io as sio

    d = np.empty((1, len(data)), dtype=object)
    o = np.empty((1, len(obs)), dtype=object)
    for k, x in enumerate(data):
        d[0, k] = x
    for k, x in enumerate(obs):
        o[0, k] = x
    sio.savemat(str(path), {"data": d, "inputObs": o, **extra})


def test_writer_round_trip(tmp_path, rng):
    seqs = _write(tmp_path, rng, counts=(3, 2, 0, 1, 1))
    seqs["lchange"][1] = rng.random((4, 6)).astype(np.float32)  # lengths may vary
    save_maneuver_dataset(tmp_path, seqs, NAMES, 2, step_seconds=0.5)
    ds = load_maneuver_dataset(tmp_path)
    assert ds.class_counts() == {"end_action": 3, "lchange": 2, "rchange": 0, "lturn": 1, "rturn": 1}
    assert ds.n_inside == 4 and ds.n_outside == 2 and ds.feature_names == tuple(NAMES) and ds.step_seconds == 0.5
    assert ds.ids[3] == "lchange:0" and list(ds.lengths()) == [7, 7, 7, 7, 4, 7, 7]
    flat = [x for c in MANEUVERS for x in seqs[c]]
    for a, b in zip(ds.features, flat):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-7)
    assert ds.summary()["steps"] == {"min": 4, "max": 7, "histogram": {4: 1, 7: 6}}
    # the features folder itself is accepted as the root
    assert len(load_maneuver_dataset(tmp_path / "features")) == 7
    with pytest.raises(ValueError, match="sequence 0 has shape"):
        save_maneuver_dataset(tmp_path, {"lturn": [np.zeros((3, 5))]}, NAMES, 2)
    with pytest.raises(ValueError, match="unknown class"):
        save_maneuver_dataset(tmp_path, {"uturn": []}, NAMES, 2)


def test_missing_root_and_class_file(tmp_path, rng, monkeypatch):
    with pytest.raises(ManeuverDataError, match="no such folder"):
        load_maneuver_dataset(tmp_path / "nope")
    with pytest.raises(ManeuverDataError, match="no features/ folder"):
        load_maneuver_dataset(tmp_path)
    _write(tmp_path, rng)
    (tmp_path / "features" / "rturn_f_6_ww_20_df_20.mat").unlink()
    with pytest.raises(ManeuverDataError, match=r"no file for class 'rturn'"):
        load_maneuver_dataset(tmp_path)
    monkeypatch.delenv("SRNN_BRAIN4CARS_ROOT", raising=False)
    with pytest.raises(ManeuverDataError, match="no Brain4Cars folder given"):
        load_brain4cars(None)


@pytest.mark.parametrize(
    "case, pattern",
    [
        ("garbage", r"lturn_f_6_ww_20_df_20\.mat: not a readable MATLAB"),
        ("no_inputObs", r"lturn_f_6_ww_20_df_20\.mat: missing field 'inputObs'"),
        ("not_cells", r"field 'data' must be a cell array"),
        ("count", r"'inputObs' holds 1 cells but 'data' holds 2"),
        ("mismatch", r"inputObs\{1,1\} differs from the last 2 rows of data\{1,1\}"),
        ("nan", r"data\{1,2\} holds a non-finite value at row 3, column 2"),
        ("rows", r"data\{1,2\} has 5 feature rows, expected 6"),
        ("features", r"sequences have 7 features"),
        ("steps", r"step_seconds"),
    ],
)
def test_bad_class_files_name_file_and_field(tmp_path, rng, case, pattern):
    import scipy.io as sio

    _write(tmp_path, rng)
    path = tmp_path / "features" / "lturn_f_6_ww_20_df_20.mat"
    x = rng.random((6, 7))
    if case == "garbage":
        path.write_bytes(b"not a mat file at all" * 10)
    elif case == "no_inputObs":
        d = np.empty((1, 1), dtype=object)
        d[0, 0] = x
        sio.savemat(str(path), {"data": d})
    elif case == "not_cells":
        sio.savemat(str(path), {"data": x, "inputObs": x[4:]})
    elif case == "count":
        _mat(path, [x, x], [x[4:]])
    elif case == "mismatch":
        _mat(path, [x], [x[4:] + 1.0])
    elif case == "nan":
        y = x.copy()
        y[2, 1] = np.nan
        _mat(path, [x, y], [x[4:], y[4:]])
    elif case == "rows":
        _mat(path, [x, x[:5]], [x[4:], x[3:5]])
    elif case == "features":
        z = rng.random((7, 7))
        _mat(path, [z], [z[5:]])
    elif case == "steps":
        _mat(path, [x], [x[4:]], step_seconds=-1.0)
    with pytest.raises(ManeuverDataError, match=pattern):
        load_maneuver_dataset(tmp_path)


def _pickle(path, obj):
    with open(path, "wb") as fh:
        pickle.dump(obj, fh, protocol=2)


def test_rnn_pickles_and_their_errors(tmp_path, rng):
    X = rng.random((5, 3, 4)).astype(np.float32)
    Y = np.array([[0, 0, 1], [0, 2, 1], [3, 2, 1], [3, 2, 1], [3, 2, 1]])  # right-aligned behind zero padding
    _pickle(tmp_path / "train.pik", {"features": X, "labels": Y, "actions": list(MANEUVERS), "params": {"extra_samples": 4}})
    tr = load_rnn_pickle(tmp_path / "train.pik")
    assert list(tr.padded) == [2, 1, 0] and list(tr.labels) == [2, 1, 0] and tr.params == {"extra_samples": 4}
    np.testing.assert_array_equal(tr.features[0], X[2:, 0])
    te = [rng.random((5, 1, 4)) for _ in range(2)]
    _pickle(tmp_path / "test.pik", {"features": te, "labels": [np.full((5, 1), 2), np.full((5, 1), 5)]})
    t = load_rnn_pickle(tmp_path / "test.pik")
    assert list(t.labels) == [1, 4] and t.actions == MANEUVERS
    (tmp_path / "bad.pik").write_bytes(b"\x80\x02garbage")
    with pytest.raises(ManeuverDataError, match=r"bad\.pik: not a readable pickle"):
        load_rnn_pickle(tmp_path / "bad.pik")
    _pickle(tmp_path / "nokey.pik", {"features": X})
    with pytest.raises(ManeuverDataError, match=r"nokey\.pik: missing key 'labels'"):
        load_rnn_pickle(tmp_path / "nokey.pik")
    _pickle(tmp_path / "shape.pik", {"features": X, "labels": Y[:, :2]})
    with pytest.raises(ManeuverDataError, match=r"shape\.pik: 'labels' has shape \(5, 2\)"):
        load_rnn_pickle(tmp_path / "shape.pik")
    _pickle(tmp_path / "gap.pik", {"features": X, "labels": np.array([[1, 1, 1], [0, 1, 1], [1, 1, 1], [1, 1, 1], [1, 1, 1]])})
    with pytest.raises(ManeuverDataError, match="padding \\(label 0\\) after"):
        load_rnn_pickle(tmp_path / "gap.pik")
    with pytest.raises(ManeuverDataError, match="no such file"):
        load_rnn_pickle(tmp_path / "absent.pik")


def test_stratified_folds_are_disjoint_cover_and_balance():
    labels = np.repeat(np.arange(5), [235, 124, 123, 58, 55])
    folds = stratified_folds(labels, 5, seed=0)
    check_partition(folds, len(labels))
    assert max(map(len, folds)) - min(map(len, folds)) <= 1
    for c in range(5):
        per = [int((labels[f] == c).sum()) for f in folds]
        assert max(per) - min(per) <= 1
    assert all(np.array_equal(a, b) for a, b in zip(folds, stratified_folds(labels, 5, seed=0)))
    assert not all(np.array_equal(a, b) for a, b in zip(folds, stratified_folds(labels, 5, seed=1)))
    for train, test in fold_splits(labels, 5, 0):
        assert len(np.intersect1d(train, test)) == 0 and len(train) + len(test) == len(labels)
    fit, val = stratified_holdout(fold_splits(labels)[0][0], labels, 0.2, 0)
    assert len(np.intersect1d(fit, val)) == 0 and set(labels[val]) == set(range(5))
    with pytest.raises(ValueError, match="more than one test fold"):
        check_partition([np.array([0, 1]), np.array([1, 2])], 3)
    with pytest.raises(ValueError, match="in no test fold"):
        check_partition([np.array([0]), np.array([2])], 3)


@pytest.mark.realdata
def test_real_release_and_released_split(real_data_root):
    root = real_data_root("SRNN_BRAIN4CARS_ROOT", "brain4cars")
    ds = load_maneuver_dataset(root)
    assert ds.class_counts() == {"end_action": 235, "lchange": 124, "rchange": 123, "lturn": 58, "rturn": 55}
    assert set(ds.lengths()) == {7} and ds.n_inside == 9 and ds.n_features == 13
    rs = released_split(ds, root)
    assert rs.test_sequences == 99 and len(rs.test) == 99  # every released test sequence is one of ours
    assert len(np.intersect1d(rs.train, rs.test)) == 0
    assert rs.train_columns_matched == rs.train_columns
    assert len(rs.train) + len(rs.test) + len(rs.unused) == len(ds)
    assert rs.summary()["overlap"] == rs.overlap <= 3  # the release holds 3 duplicated pairs; the test side keeps them
