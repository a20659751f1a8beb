"""The H3.6M evaluation: the standard test windows (srnn_envs.mocap.protocol) against an independent re-implementation
of Martinez et al.'s ``find_indices_srnn`` / ``get_batch_srnn``, and the Euler-angle error (srnn_envs.mocap.metrics)
against known rotations, scipy, and a per-triplet loop written as the published ``translate.py`` evaluates."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from srnn_envs.mocap import data as mdata
from srnn_envs.mocap import synthetic as msynthetic
from srnn_envs.mocap import metrics as mm
from srnn_envs.mocap import protocol as mp

EPS32 = float(np.finfo(np.float32).eps)


# ------------------------------------------------------------------------------------------------------ protocol
def reference_windows(T1: int, T2: int) -> list[tuple[int, int]]:
    """Martinez et al. 2017 ``find_indices_srnn`` + the seeds of ``get_batch_srnn``, written out."""
    rng = np.random.RandomState(1234567890)
    draws = []
    for _ in range(4):
        draws.append(rng.randint(16, T1 - 50 - 100))
        draws.append(rng.randint(16, T2 - 50 - 100))
    return [((i % 2) + 1, int(s)) for i, s in enumerate(draws)]


@pytest.mark.parametrize("T1, T2", [(167, 167), (167, 900), (200, 180), (1000, 800), (1638, 1612), (3311, 2999), (5000, 170)])
def test_test_windows_match_the_published_algorithm(T1, T2):
    got = mp.test_windows(T1, T2)
    assert got == reference_windows(T1, T2)
    assert [sub for sub, _ in got] == [1, 2] * 4
    assert all(16 <= s < (T1 if sub == 1 else T2) - 150 for sub, s in got)
    assert all(isinstance(s, int) for _, s in got)


def test_test_windows_use_a_fresh_state_per_call_and_leave_the_global_one_alone():
    np.random.seed(5)
    first = mp.test_windows(1000, 800)
    after = np.random.rand()
    np.random.seed(5)
    assert np.random.rand() == after  # the global numpy state was not consumed
    assert mp.test_windows(300, 400) != first  # other lengths, other draws ...
    assert mp.test_windows(1000, 800) == first  # ... and no state carried from one action to the next
    assert (mp.SEED, mp.N_WINDOWS) == (1234567890, 8)
    # the smallest length has one possible draw
    assert [s for sub, s in mp.test_windows(167, 500) if sub == 1] == [16] * 4


def test_too_short_lengths_raise_a_clear_error():
    for T1, T2, name in ((166, 500, "T1=166"), (500, 166, "T2=166"), (10, 10, "T1=10")):
        with pytest.raises(ValueError, match=f"{name} downsampled frames is too short.*at least 167 frames at 25 Hz, i.e. 333 at 50 Hz"):
            mp.test_windows(T1, T2)


def test_protocol_windows_slice_seed_and_targets():
    data = msynthetic.synthetic_h36m(["S5"], ["walking", "eating"], frames=800)
    for action in ("walking", "eating"):
        even = {sub: data[("S5", action, sub)][::2] for sub in (1, 2)}
        draws = reference_windows(even[1].shape[0], even[2].shape[0])
        windows = mp.protocol_windows(data, 5, action)
        assert len(windows) == 8
        for i, (w, (sub, s)) in enumerate(zip(windows, draws)):
            assert (w.subject, w.action, w.index, w.subaction, w.start) == ("S5", action, i, sub, s)
            np.testing.assert_array_equal(w.seed, even[sub][s : s + 50])  # seed frames s..s+49
            np.testing.assert_array_equal(w.target, even[sub][s + 50 : s + 150])  # targets s+50..s+149
            np.testing.assert_array_equal(w.frames, even[sub][s : s + 150])
        # other lengths keep the first target at s + 50
        short = mp.protocol_windows(data, "S5", action, seed_frames=10, horizon=25)
        for w, (sub, s) in zip(short, draws):
            np.testing.assert_array_equal(w.seed, even[sub][s + 40 : s + 50])
            np.testing.assert_array_equal(w.target, even[sub][s + 50 : s + 75])
        # already-downsampled input gives the same windows
        pre = {k: mdata.downsample(v) for k, v in data.items()}
        for a, b in zip(windows, mp.protocol_windows(pre, "S5", action, downsampled=True)):
            np.testing.assert_array_equal(a.frames, b.frames)
    # two actions with the same lengths get the same draws (a fresh RandomState per action)
    assert [w.start for w in mp.protocol_windows(data, "S5", "walking")] == [w.start for w in mp.protocol_windows(data, "S5", "eating")]


def test_window_frames():
    assert mp.window_frames(20) == (slice(20, 70), slice(70, 170))
    assert mp.window_frames(20, seed_frames=70, horizon=5) == (slice(0, 70), slice(70, 75))
    with pytest.raises(ValueError, match="would start before frame 0"):
        mp.window_frames(20, seed_frames=71)
    with pytest.raises(ValueError, match="must be >= 1"):
        mp.window_frames(20, seed_frames=50, horizon=0)


# ------------------------------------------------------------------------------------------- rotation conversions
def Rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def compose(e1, e2, e3):
    """The matrix whose S-RNN Euler angles are (e1, e2, e3): R = (Rz(e3) Ry(e2) Rx(e1))^T."""
    return (Rz(e3) @ Ry(e2) @ Rx(e1)).T


@pytest.mark.parametrize("theta", [0.3, -1.2, np.pi / 2, 2.5, np.pi])
def test_expmap_about_an_axis_is_that_rotation(theta):
    for axis, R in ((0, Rx), (1, Ry), (2, Rz)):
        r = np.zeros(3)
        r[axis] = theta
        got = mm.expmap_to_rotmat(r)
        assert got.dtype == np.float64 and got.shape == (3, 3)
        np.testing.assert_allclose(got, R(theta), atol=1e-6)  # the published eps scales the axis by 1 - 1e-7
        # exactly the published Rodrigues: the unit axis is r / (|r| + float32 eps)
        u = abs(theta) / (abs(theta) + EPS32)
        K = np.zeros((3, 3))
        K[[2, 0, 1][axis], [1, 2, 0][axis]] = np.sign(theta) * u
        K = K - K.T
        np.testing.assert_allclose(got, np.eye(3) + np.sin(abs(theta)) * K + (1 - np.cos(theta)) * K @ K, rtol=0, atol=1e-15)


def test_expmap_zero_is_identity_and_batches_match_scipy():
    np.testing.assert_array_equal(mm.expmap_to_rotmat(np.zeros(3)), np.eye(3))
    np.testing.assert_array_equal(mm.expmap_to_rotmat(np.zeros((4, 2, 3))), np.broadcast_to(np.eye(3), (4, 2, 3, 3)))
    r = np.random.default_rng(0).normal(size=(50, 3))
    got = mm.expmap_to_rotmat(r.reshape(5, 10, 3)).reshape(50, 3, 3)
    np.testing.assert_allclose(got, Rotation.from_rotvec(r).as_matrix(), atol=1e-6)
    # orthogonal up to the published eps (the axis is shortened by ~1e-7, so R R^T = I only to that order)
    np.testing.assert_allclose(got @ np.swapaxes(got, -1, -2), np.broadcast_to(np.eye(3), (50, 3, 3)), atol=1e-6)
    with pytest.raises(ValueError, match=r"expected \(\.\.\., 3\) exp-maps"):
        mm.expmap_to_rotmat(np.zeros(4))


def test_rotmat_to_euler_of_known_matrices():
    np.testing.assert_array_equal(mm.rotmat_to_euler(np.eye(3)), [0.0, 0.0, 0.0])
    # a rotation by a about x, y or z (as a matrix) has S-RNN Euler angles -a on that axis
    for a in (0.4, -1.1, 2.9):
        np.testing.assert_allclose(mm.rotmat_to_euler(Rx(a)), [-a, 0, 0], atol=1e-12)
        np.testing.assert_allclose(mm.rotmat_to_euler(Rz(a)), [0, 0, -a], atol=1e-12)
    for a in (0.4, -1.1, 1.5):  # the pitch lies in (-pi/2, pi/2)
        np.testing.assert_allclose(mm.rotmat_to_euler(Ry(a)), [0, -a, 0], atol=1e-12)
    # general angles (|e2| < pi/2) come back and re-compose; scipy agrees on the convention
    rng = np.random.default_rng(1)
    e = np.stack([rng.uniform(-np.pi, np.pi, 200), rng.uniform(-1.5, 1.5, 200), rng.uniform(-np.pi, np.pi, 200)], 1)
    Rs = np.stack([compose(*x) for x in e])
    got = mm.rotmat_to_euler(Rs)
    np.testing.assert_allclose(got, e, atol=1e-10)
    np.testing.assert_allclose(np.stack([compose(*x) for x in got]), Rs, atol=1e-12)
    np.testing.assert_allclose(got, Rotation.from_matrix(np.swapaxes(Rs, 1, 2)).as_euler("ZYX")[:, ::-1], atol=1e-10)
    # close to gimbal lock (pitch pi/2 - 1e-6): still the general branch, still re-composes
    near = compose(0.3, np.pi / 2 - 1e-6, -0.2)
    np.testing.assert_allclose(np.array([compose(*mm.rotmat_to_euler(near))]), [near], atol=1e-9)
    with pytest.raises(ValueError, match=r"expected \(\.\.\., 3, 3\) matrices"):
        mm.rotmat_to_euler(np.eye(4))


def test_rotmat_to_euler_gimbal_lock_follows_the_published_code():
    # R[0,2] == -1: pitch +pi/2, E3 = 0, E1 = atan2(R[0,1], R[0,2]); R[0,2] == +1: pitch -pi/2
    up = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])  # = compose(pi, pi/2, 0)
    down = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # = compose(0, -pi/2, 0)
    for R, want in ((up, [np.pi, np.pi / 2, 0.0]), (down, [0.0, -np.pi / 2, 0.0])):
        got = mm.rotmat_to_euler(R)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_allclose(compose(*got), R, atol=1e-15)
        np.testing.assert_array_equal(mm.rotmat_to_euler(np.stack([R, np.eye(3)])), [want, [0.0, 0.0, 0.0]])
    # the published special case reads E1 from R[0,1], which is 0 on a locked matrix: whatever the remaining
    # angle, it reports E1 = pi (pitch +pi/2) or 0 (pitch -pi/2). We keep that, to score as the field does.
    locked = np.round(compose(0.7, np.pi / 2, 0.0), 15) + 0.0
    assert locked[0, 2] == -1.0
    np.testing.assert_array_equal(mm.rotmat_to_euler(locked), [np.pi, np.pi / 2, 0.0])


# ------------------------------------------------------------------------------------------------ the error
def published_euler_error(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """The per-window loop of Martinez et al.'s ``translate.py`` (srnn_gts_euler / eulerchannels_pred), written out
    with the per-triplet ``expmap2rotmat`` / ``rotmat2euler`` of ``data_utils.py``."""

    def expmap2rotmat(r):
        theta = np.linalg.norm(r)
        r0 = np.divide(r, theta + np.finfo(np.float32).eps)
        r0x = np.array([0, -r0[2], r0[1], 0, 0, -r0[0], 0, 0, 0]).reshape(3, 3)
        r0x = r0x - r0x.T
        return np.eye(3, 3) + np.sin(theta) * r0x + (1 - np.cos(theta)) * (r0x).dot(r0x)

    def rotmat2euler(R):
        if R[0, 2] == 1 or R[0, 2] == -1:
            E3 = 0
            dlta = np.arctan2(R[0, 1], R[0, 2])
            if R[0, 2] == -1:
                E2, E1 = np.pi / 2, E3 + dlta
            else:
                E2, E1 = -np.pi / 2, -E3 + dlta
        else:
            E2 = -np.arcsin(R[0, 2])
            E1 = np.arctan2(R[1, 2] / np.cos(E2), R[2, 2] / np.cos(E2))
            E3 = np.arctan2(R[0, 1] / np.cos(E2), R[0, 0] / np.cos(E2))
        return np.array([E1, E2, E3])

    def to_euler(x):
        x = np.copy(x)
        for j in range(x.shape[0]):
            for k in np.arange(3, 97, 3):
                x[j, k : k + 3] = rotmat2euler(expmap2rotmat(x[j, k : k + 3]))
        return x

    ge, pe = to_euler(gt), to_euler(pred)
    ge[:, 0:6] = 0
    pe[:, 0:6] = 0
    idx_to_use = np.where(np.std(ge, 0) > 1e-4)[0]
    return np.sqrt(np.sum(np.power(ge[:, idx_to_use] - pe[:, idx_to_use], 2), 1))


def test_euler_error_equals_the_published_loop():
    rng = np.random.default_rng(2)
    gt = msynthetic.synthetic_h36m(["S5"], ["walking"], subactions=[1], frames=400)[("S5", "walking", 1)][::2][:25]
    pred = gt + rng.normal(scale=0.05, size=gt.shape) * (np.abs(gt) > 0)
    got = mm.euler_error(pred, gt)
    assert got.dtype == np.float64 and got.shape == (25,)
    np.testing.assert_allclose(got, published_euler_error(pred, gt), rtol=1e-12, atol=1e-13)
    assert (got > 0).all()
    euler = mm.expmap_to_euler(gt)
    np.testing.assert_array_equal(euler[:, :3], gt[:, :3])  # translation kept, every triplet from column 3 converted
    np.testing.assert_allclose(euler[:, 96:99], mm.rotmat_to_euler(mm.expmap_to_rotmat(gt[:, 96:99])), rtol=0, atol=0)
    with pytest.raises(ValueError, match="multiple of 3 columns"):
        mm.expmap_to_euler(gt[:, :98])
    with pytest.raises(ValueError, match=r"must both be \(T, 99\)"):
        mm.euler_error(pred[:24], gt)


def test_euler_error_columns_and_norm():
    T = 6
    gt = np.zeros((T, 99))
    a = np.linspace(0.1, 0.6, T)
    gt[:, 9] = a  # joint at columns 9-11: a rotation by a about x, Euler (-a, 0, 0): only column 9 varies
    gt[:, 12:15] = [0.2, -0.1, 0.3]  # a joint that does not move in the window: its columns are not scored
    gt[:, 99 - 3] = 0.5 * a  # last joint (96-98) about x
    d = np.array([0.01, -0.02, 0.03, 0.0, 0.05, -0.04])
    pred = gt.copy()
    pred[:, 9] += d
    pred[:, 96] += 2 * d
    pred[:, 12:15] += 0.3  # error on a constant joint: ignored
    pred[:, 0:6] += np.arange(6) + 1.0  # global translation and rotation: zeroed
    got = mm.euler_error(pred, gt)
    np.testing.assert_allclose(got, np.sqrt(d**2 + (2 * d) ** 2), rtol=1e-6, atol=1e-12)
    assert got[3] == 0.0
    np.testing.assert_array_equal(mm.euler_columns(mm.expmap_to_euler(gt)), [9, 96])
    # the threshold is on the ground truth's std over the window (> 1e-4), not the prediction's
    small = gt.copy()
    small[:, 9] = 1e-4 * np.array([1, -1, 1, -1, 1, -1]) * 0.99  # Euler std 0.99e-4: not scored
    assert 9 not in mm.euler_columns(mm.expmap_to_euler(small))
    small[:, 9] *= 1.02 / 0.99  # std 1.02e-4: scored
    assert 9 in mm.euler_columns(mm.expmap_to_euler(small))
    # a fixed column set (e.g. the full window's, to score one step) overrides the per-window choice
    np.testing.assert_allclose(mm.euler_error(pred[:1], gt[:1], columns=np.array([9])), np.abs(d[:1]), rtol=1e-6)
    assert mm.euler_error(pred[:1], gt[:1])[0] == 0.0  # one frame has no std: nothing is scored


def test_mean_horizons_and_ground_truth():
    e = np.arange(2 * 100, dtype=np.float64).reshape(2, 100) / 100.0
    mean = mm.mean_over_windows(e)
    np.testing.assert_allclose(mean, (e[0] + e[1]) / 2)
    np.testing.assert_array_equal(mm.mean_over_windows([e[0], e[1]]), mean)
    with pytest.raises(ValueError, match=r"expected \(windows, horizon\)"):
        mm.mean_over_windows(e[0])
    # the issue: frames 1, 3, 7, 9, 13, 24 are 80, 160, 320, 400, 560, 1000 ms at 25 Hz (frame k is (k+1)*40 ms)
    assert mm.MS_FRAMES == {80: 1, 160: 3, 320: 7, 400: 9, 560: 13, 1000: 24}
    assert all(k == ms // 40 - 1 for ms, k in mm.MS_FRAMES.items())
    h = mm.at_horizons(mean)
    assert list(h) == [80, 160, 320, 400, 560, 1000]
    assert h == {m: float(mean[k]) for m, k in zip(h, (1, 3, 7, 9, 13, 24))}
    assert all(type(v) is float for v in h.values())
    assert list(mm.at_horizons(mean[:10])) == [80, 160, 320, 400]  # only the horizons a 10-frame forecast reaches
    assert mm.at_horizons(mean, ms=[400, 80]) == {400: float(mean[9]), 80: float(mean[1])}
    # ground truth as the published evaluation sees it: dropped dimensions hold the training mean
    stats = mdata.NormStats.fit(list(msynthetic.synthetic_h36m(["S1"], ["walking"], frames=400).values()))
    frames = msynthetic.synthetic_h36m(["S5"], ["walking"], subactions=[1], frames=100)[("S5", "walking", 1)]
    frames[:, 40] = 7.0  # a dropped column with a value of its own
    gt = mm.evaluation_ground_truth(frames, stats)
    np.testing.assert_allclose(gt[:, stats.dims_to_use], frames[:, stats.dims_to_use], atol=1e-12)
    np.testing.assert_array_equal(gt[:, stats.dims_to_ignore], np.broadcast_to(stats.mean[stats.dims_to_ignore], (100, 45)))


def test_format_table_layout():
    table = mm.format_table({"walking": {80: 0.391, 160: 0.6849, 1000: 1.3}, "eating": {80: 0.27, 1000: 12.345}})
    assert table.splitlines() == [
        "milliseconds    |    80 |   160 |  1000 ",
        "----------------------------------------",
        "walking         |  0.39 |  0.68 |  1.30 ",
        "eating          |  0.27 |   n/a | 12.35 ",
    ]
    assert mm.format_table({"smoking": {80: 0.26}}, title="zero-velocity").splitlines()[0] == "zero-velocity   |    80 "


def test_converting_some_joints_gives_their_angles_bit_for_bit():
    rng = np.random.default_rng(4)
    frames = rng.normal(scale=1.5, size=(7, 99))
    frames[2, 9:12] = 0.0  # a zero rotation
    full = mm.expmap_to_euler(frames)
    cols = mm.joint_columns(np.array([4, 10, 11, 50, 98, 0, 1]))  # the root position's columns hold no joint
    np.testing.assert_array_equal(cols, [3, 4, 5, 9, 10, 11, 48, 49, 50, 96, 97, 98])
    part = mm.expmap_to_euler(frames, cols)
    np.testing.assert_array_equal(part[:, cols], full[:, cols])
    rest = np.setdiff1d(np.arange(99), cols)
    np.testing.assert_array_equal(part[:, rest], frames[:, rest])  # the others as given
    np.testing.assert_array_equal(mm.expmap_to_euler(frames[0], cols), part[0])  # one frame too
