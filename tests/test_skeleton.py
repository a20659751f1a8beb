"""Forward kinematics of the H3.6M skeleton and the pictures: rest pose, bone lengths under rotation, known rotations,
the GIF and the error plot."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from srnn_envs.mocap import skeleton as sk
from srnn_envs.mocap.data import downsample
from srnn_envs.mocap.synthetic import synthetic_h36m
from scipy.spatial.transform import Rotation

from srnn_envs.mocap.metrics import expmap_to_rotmat


def rotvec(r):
    return Rotation.from_rotvec(np.asarray(r, dtype=np.float64)).as_matrix()


def reference_fk(frame: np.ndarray) -> np.ndarray:
    """One frame, joint by joint with plain 3x3 matrices (the published recursion, root translation only), rotations
    from scipy."""
    pos, rot = {}, {}
    for j in range(32):
        E = rotvec(frame[3 + 3 * j : 6 + 3 * j])
        p = sk.PARENTS[j]
        if p < 0:
            pos[j] = sk.OFFSETS[j] + frame[0:3]
            rot[j] = E
        else:
            pos[j] = sk.OFFSETS[j].dot(rot[p]) + pos[p]
            rot[j] = E.dot(rot[p])
    return np.stack([pos[j] for j in range(32)])


def descendants(j: int) -> set[int]:
    out = {j}
    for k in range(32):
        if sk.PARENTS[k] in out:
            out.add(k)
    return out


def test_skeleton_facts():
    assert sk.PARENTS.shape == (32,) and sk.OFFSETS.shape == (32, 3)
    assert sk.PARENTS[0] == -1 and all(0 <= sk.PARENTS[j] < j for j in range(1, 32))
    # the published bone lengths: thigh 442.89 mm, shin 454.21 mm, spine 233.38 mm, upper arm 278.88 mm
    np.testing.assert_allclose(np.linalg.norm(sk.OFFSETS[[2, 3, 12, 18]], axis=1), [442.894612, 454.206447, 233.383263, 278.882773])
    assert set(sk.JOINT_NODE.values()) == {"torso", "right_arm", "left_arm", "right_leg", "left_leg"}
    assert sk.JOINT_NODE[2] == "right_leg" and sk.JOINT_NODE[7] == "left_leg" and sk.JOINT_NODE[25] == "right_arm"


def test_zero_pose_gives_the_rest_skeleton():
    rest = sk.rest_pose()
    for j in range(32):  # each joint is the sum of the offsets along its chain
        want, k = np.zeros(3), j
        while k >= 0:
            want = want + sk.OFFSETS[k]
            k = sk.PARENTS[k]
        np.testing.assert_allclose(rest[j], want, atol=1e-12)
    np.testing.assert_allclose(sk.bone_lengths(rest), np.linalg.norm(sk.OFFSETS[1:], axis=1), atol=1e-9)
    assert rest[3, 1] < rest[0, 1] < rest[15, 1]  # ankle below hips below head (y up)


def test_random_rotations_preserve_bone_lengths_and_match_the_reference():
    rng = np.random.default_rng(0)
    frames = rng.normal(scale=1.0, size=(7, 99))
    frames[:, 0:3] *= 500
    pos = sk.forward_kinematics(frames)
    assert pos.shape == (7, 32, 3)
    np.testing.assert_allclose(sk.bone_lengths(pos), np.broadcast_to(np.linalg.norm(sk.OFFSETS[1:], axis=1), (7, 31)), rtol=1e-10, atol=1e-9)
    for i in range(7):
        np.testing.assert_allclose(pos[i], reference_fk(frames[i]), rtol=1e-12, atol=1e-9)
    # any leading shape
    assert sk.forward_kinematics(frames.reshape(7, 1, 99)).shape == (7, 1, 32, 3)
    # the root translation moves every joint; zero_root drops it and the root rotation
    shifted = frames.copy()
    shifted[:, 0:3] += [10.0, -20.0, 30.0]
    np.testing.assert_allclose(sk.forward_kinematics(shifted) - pos, np.broadcast_to([10.0, -20.0, 30.0], pos.shape), atol=1e-9)
    body = frames.copy()
    body[:, 0:6] = 0
    np.testing.assert_array_equal(sk.forward_kinematics(frames, zero_root=True), sk.forward_kinematics(body))


def test_a_known_rotation_moves_the_child_joints():
    frame = np.zeros(99)
    frame[6:9] = [0.0, 0.0, np.pi / 2]  # joint 1 (right hip) a quarter turn about z
    pos = sk.forward_kinematics(frame)
    rest = sk.rest_pose()
    # the thigh (0, -442.89, 0) in row-vector form v @ Rz(90) = (-442.89, 0, 0): the leg now points along -x
    np.testing.assert_allclose(pos[1], rest[1], atol=1e-9)
    np.testing.assert_allclose(pos[2], [-132.948591 - 442.894612, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(pos[3], [-132.948591 - 442.894612 - 454.206447, 0.0, 0.0], atol=1e-6)
    moved = descendants(1) - {1}
    for j in range(32):
        if j not in moved:
            np.testing.assert_allclose(pos[j], rest[j], atol=1e-9)
    # a root rotation turns the whole body about the root
    frame = np.zeros(99)
    frame[3:6] = [0.0, 0.7, 0.0]
    np.testing.assert_allclose(sk.forward_kinematics(frame), rest @ rotvec(frame[3:6]), atol=1e-9)
    # a knee rotation moves only the shin and foot
    frame = np.zeros(99)
    frame[9:12] = [0.4, 0.0, 0.0]
    pos = sk.forward_kinematics(frame)
    changed = {j for j in range(32) if not np.allclose(pos[j], rest[j])}
    assert changed == descendants(2) - {2} - {j for j in descendants(2) if np.allclose(sk.OFFSETS[j], 0) and sk.PARENTS[j] == 2}


def test_rotation_matrices_are_exact_rodrigues():
    rng = np.random.default_rng(1)
    r = rng.normal(size=(50, 3)) * rng.uniform(0, 3, size=(50, 1))
    r[0] = 0.0
    r[1] = [1e-10, 0, 0]
    R = sk.rotation_matrices(r)
    np.testing.assert_allclose(R, rotvec(r), atol=1e-13)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-13)
    # the metric's published Rodrigues agrees up to its float32-eps regularisation
    np.testing.assert_allclose(R[2:], expmap_to_rotmat(r[2:]), atol=1e-6)


def test_fk_rejects_bad_frames():
    with pytest.raises(ValueError, match="expected \\(..., 99\\)"):
        sk.forward_kinematics(np.zeros((3, 54)))
    with pytest.raises(ValueError, match="non-finite"):
        sk.forward_kinematics(np.full(99, np.nan))


def test_render_gif_writes_one_picture_per_frame(tmp_path):
    x = downsample(synthetic_h36m(["S5"], ["walking"], frames=200)[("S5", "walking", 1)])
    path = sk.render_gif(x[10:14], x[14:18], tmp_path / "sub" / "f.gif", fps=25, title="walking", seed_frames=x[8:10])
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == 2 + 4
        assert im.info["duration"] == 40 and im.info.get("loop") == 0
        first = np.asarray(im.convert("RGB"))
        im.seek(5)
        last = np.asarray(im.convert("RGB"))
    assert first.shape == last.shape and not np.array_equal(first, last)
    with pytest.raises(ValueError, match="must both be"):
        sk.render_gif(x[:3], x[:4], tmp_path / "bad.gif")
    with pytest.raises(ValueError, match="fps"):
        sk.render_gif(x[:3], x[:3], tmp_path / "bad.gif", fps=0)


def test_render_pose_rgb_and_the_error_plot(tmp_path):
    img = sk.render_pose_rgb(np.zeros(99), np.zeros(99), title="rest")
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3 and img.std() > 0
    results = {"zero-velocity": {80: 0.39, 160: 0.68, 320: 0.99, 1000: 1.32}, "srnn": {"80": 0.3, "160": 0.6, "1000": 1.1}}
    path = sk.plot_error_vs_horizon(results, tmp_path / "err.png", title="walking")
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size[0] > 100
    with pytest.raises(ValueError, match="no predictor"):
        sk.plot_error_vs_horizon({}, tmp_path / "e.png")
    with pytest.raises(ValueError, match="'srnn'"):
        sk.plot_error_vs_horizon({"srnn": {"80": "high"}}, tmp_path / "e.png")
