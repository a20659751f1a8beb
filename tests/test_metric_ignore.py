"""A skeleton decides the metric: its ``metric_ignore`` (the columns the Euler-angle error leaves out, default 0-5) and
its ``target_rate`` (how many ms ahead each forecast frame is)."""

from __future__ import annotations

import numpy as np

from srnn_envs.mocap import metrics as mm
from srnn_envs.mocap.skeleton_file import load_skeleton


def _window(rng, T=10):
    gt = rng.normal(scale=0.3, size=(T, 99))
    pred = gt.copy()
    pred[:, 3:6] += 0.5  # only the root's rotation is wrong
    return pred, gt


def test_default_leaves_out_the_root_and_a_smaller_set_scores_its_rotation():
    pred, gt = _window(np.random.default_rng(0))
    assert np.all(mm.euler_error(pred, gt) == 0.0)  # columns 0-5 ignored: the root rotation does not count
    scored = mm.euler_error(pred, gt, ignore=(0, 1, 2))
    assert np.all(scored > 0.1)
    # the batched step path agrees with the window path for the same ignore set
    ge = mm.scored_euler(gt, (0, 1, 2))
    cols = np.zeros((1, 99), bool)
    cols[0, mm.euler_columns(ge, ignore=(0, 1, 2))] = True
    assert {3, 4, 5} <= set(np.flatnonzero(cols[0]))
    step = mm.step_euler_error(pred[:1], gt[:1], cols, ignore=(0, 1, 2))
    np.testing.assert_allclose(step, mm.euler_error(pred, gt, np.flatnonzero(cols[0]), ignore=(0, 1, 2))[:1])


def test_a_skeleton_file_may_name_other_ignored_columns(tmp_path):
    import json

    d = load_skeleton().to_dict()
    d["metric_ignore"] = [0, 1, 2]
    path = tmp_path / "root_rotation_scored.json"
    path.write_text(json.dumps(d))
    assert load_skeleton(str(path)).metric_ignore == (0, 1, 2)


def test_horizons_follow_the_skeleton_rate():
    e = np.arange(50, dtype=np.float64)  # forecast frame k has error k
    assert mm.at_horizons(e) == {80: 1.0, 160: 3.0, 320: 7.0, 400: 9.0, 560: 13.0, 1000: 24.0}  # 25 Hz
    # 15 Hz (the tests' second skeleton): frame k is (k + 1) / 15 s ahead
    assert mm.at_horizons(e, rate=15.0) == {80: 0.0, 160: 1.0, 320: 4.0, 400: 5.0, 560: 7.0, 1000: 14.0}
