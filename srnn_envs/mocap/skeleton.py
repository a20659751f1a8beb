"""The Human3.6M 32-joint skeleton: forward kinematics from the 99 exp-map columns, and pictures (no torch).

Facts of the dataset (as published with the exp-map distribution, the S-RNN Matlab code ``exp2xyz.m`` and the
Martinez et al. port): :data:`PARENTS` (joint -> parent, -1 for the root, parents before children) and
:data:`OFFSETS` (the bone of joint j in its parent's frame, millimetres). Columns 0-2 are the root position,
columns 3+3j .. 5+3j the exp-map of joint j's rotation relative to its parent.

Forward kinematics in row-vector form (the published convention): ``R_j = E_j @ R_parent`` and
``p_j = OFFSETS[j] @ R_parent + p_parent``, ``p_root = OFFSETS[0] + root position``, ``R_root = E_root``, where
``E_j`` is the Rodrigues matrix of joint j's exp-map. Two differences from the published Python port, both on
purpose: the rotation matrices are exact (the port divides by theta + float32 eps, which the error metric keeps
for bit-exactness, but which would shrink bones by ~1e-7), and a joint has no translation but the root's (the port
also adds exp-map values as per-joint translations, a leftover of the Euler-channel layout).

Pictures use matplotlib's Agg backend and pillow: :func:`render_gif` (a forecast beside the ground truth),
:func:`render_pose_rgb` (one frame as an RGB array, the env's ``rgb_array`` render) and
:func:`plot_error_vs_horizon` (error against horizon for several predictors).

The tree is data: the ``joints`` of a skeleton file (:mod:`srnn_envs.mocap.skeleton_file`; the constants here are
``skeletons/h36m.json``'s). :func:`forward_kinematics`, :func:`render_gif` and :func:`render_pose_rgb` take
``skeleton=`` for another data set; a skeleton without ``joints`` cannot be drawn (:class:`SkeletonError` says so).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import numpy as np

from ..render import figure, figure_rgb
from .skeleton_file import Joints, Skeleton, SkeletonError, load_skeleton

__all__ = [
    "N_JOINTS",
    "skeleton_joints",
    "relative_rotations",
    "rotation_logs",
    "joint_angular_velocity",
    "joint_distance",
    "joint_nodes",
    "PARENTS",
    "OFFSETS",
    "BONES",
    "JOINT_NODE",
    "rotation_matrices",
    "forward_kinematics",
    "rest_pose",
    "bone_lengths",
    "render_pose_rgb",
    "render_gif",
    "plot_error_vs_horizon",
]

def skeleton_joints(skeleton: Skeleton | str | None = None) -> tuple[Skeleton, Joints]:
    """(the skeleton, its forward-kinematics tree); :class:`SkeletonError` when the file has no ``joints``."""
    sk = load_skeleton(skeleton)
    if sk.joints is None:
        raise SkeletonError(f"{sk.source}: joints: skeleton {sk.name} has no forward-kinematics tree, so it cannot be "
                            "drawn (add joints {parents, offsets, rotation_columns}); everything else works without")
    return sk, sk.joints


_H36M, _H36M_JOINTS = skeleton_joints()
N_JOINTS = _H36M_JOINTS.count  # 32
#: joint -> parent joint (-1: the root, the hips).
PARENTS = _H36M_JOINTS.parents
#: (32, 3) bone offsets in the parent's frame, millimetres.
OFFSETS = _H36M_JOINTS.offsets


def _bones(joints: Joints) -> tuple[tuple[int, int], ...]:
    return tuple((j, int(joints.parents[j])) for j in range(1, joints.count) if np.linalg.norm(joints.offsets[j]) > 1.0)


#: (child, parent) pairs of the bones with a length (zero-length offsets join coincident joints and are not drawn).
BONES: tuple[tuple[int, int], ...] = _bones(_H36M_JOINTS)


def _joint_node(sk: Skeleton, joints: Joints) -> dict[int, str]:
    # a joint belongs to the st-graph node that owns its exp-map columns; joints with no kept column follow a parent
    out: dict[int, str] = {}
    owner = {c: n for n, cols in sk.nodes.items() for c in cols}
    for j, c in enumerate(joints.rotation_columns):
        for k in range(3):
            if int(c) + k in owner and int(c) + k >= 3:
                out.setdefault(j, owner[int(c) + k])
    first = next(iter(sk.nodes))
    for j in range(joints.count):
        if j not in out:
            p = int(joints.parents[j])
            out[j] = out.get(p, first)
    return out


#: joint -> the st-graph node (torso, right_arm, left_arm, right_leg, left_leg) it belongs to, for colouring.
JOINT_NODE: dict[int, str] = _joint_node(_H36M, _H36M_JOINTS)
_NODE_COLOURS = {
    "torso": "#34495e", "right_arm": "#e74c3c", "left_arm": "#3498db", "right_leg": "#c0392b", "left_leg": "#2980b9",
}
_PALETTE = ("#34495e", "#e74c3c", "#3498db", "#27ae60", "#8e44ad", "#d35400", "#16a085", "#c0392b", "#2980b9")


def _colours(sk: Skeleton) -> dict[str, str]:
    # Human3.6M's node names keep their colours; any other node gets the next colour of the palette
    return {n: _NODE_COLOURS.get(n, _PALETTE[i % len(_PALETTE)]) for i, n in enumerate(sk.nodes)}


def rotation_matrices(r: np.ndarray) -> np.ndarray:
    """Exact Rodrigues: exp-maps (..., 3) -> rotation matrices (..., 3, 3), float64 (r = 0 gives I)."""
    r = np.asarray(r, dtype=np.float64)
    theta = np.linalg.norm(r, axis=-1)[..., None, None]
    K = np.zeros(r.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -r[..., 2], r[..., 1], -r[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = r[..., 2], -r[..., 1], r[..., 0]
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6, np.sin(safe) / safe)  # sin(t)/t
    b = np.where(small, 0.5 - theta**2 / 24, (1.0 - np.cos(safe)) / safe**2)  # (1 - cos t)/t^2
    return np.eye(3) + a * K + b * (K @ K)


def _checked(frames: np.ndarray, sk: Skeleton, where: str) -> np.ndarray:
    frames = np.asarray(frames, dtype=np.float64)
    if frames.shape[-1] != sk.columns:
        raise ValueError(f"{where}: expected (..., {sk.columns}) exp-map frames, got shape {frames.shape}")
    if not np.isfinite(frames).all():
        raise ValueError(f"{where}: the frames hold a non-finite value")
    return frames


def relative_rotations(frames: np.ndarray, skeleton: Skeleton | str | None = None) -> np.ndarray:
    """Every joint's rotation relative to its parent: (..., columns) -> (..., J, 3, 3) float64 (Rodrigues of the
    joint's ``rotation_columns``)."""
    sk, joints = skeleton_joints(skeleton)
    frames = _checked(frames, sk, "relative_rotations")
    cols = joints.rotation_columns[:, None] + np.arange(3)
    return rotation_matrices(frames[..., cols])


def forward_kinematics(frames: np.ndarray, zero_root: bool = False, skeleton: Skeleton | str | None = None) -> np.ndarray:
    """Joint positions of exp-map frames: (..., 99) -> (..., 32, 3) float64, millimetres, the dataset's axes (y up).

    ``zero_root=True`` drops the global translation and rotation (columns 0-5), so poses are compared in the body
    frame (as the error metric does). ``skeleton``: another skeleton file's tree ((..., columns) -> (..., J, 3)).
    """
    sk, joints = skeleton_joints(skeleton)
    frames = _checked(frames, sk, "forward_kinematics")
    lead = frames.shape[:-1]
    root = frames[..., 0:3]
    if zero_root:
        frames = frames.copy()
        frames[..., 0:6] = 0.0
        root = frames[..., 0:3]
    E = relative_rotations(frames, sk)  # (..., J, 3, 3)
    J, offsets, parents = joints.count, joints.offsets, joints.parents
    pos = np.zeros(lead + (J, 3))
    rot = np.zeros(lead + (J, 3, 3))
    pos[..., 0, :] = offsets[0] + root
    rot[..., 0, :, :] = E[..., 0, :, :]
    for j in range(1, J):
        p = parents[j]
        pos[..., j, :] = np.einsum("k,...kl->...l", offsets[j], rot[..., p, :, :]) + pos[..., p, :]
        rot[..., j, :, :] = E[..., j, :, :] @ rot[..., p, :, :]
    return pos


def rotation_logs(R: np.ndarray) -> np.ndarray:
    """The inverse of :func:`rotation_matrices`: rotation matrices (..., 3, 3) -> exp-maps (..., 3) with angle in
    [0, pi] (float64; exact up to rounding away from angle pi)."""
    R = np.asarray(R, dtype=np.float64)
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos)
    w = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    s = np.sin(theta)
    small = s < 1e-8
    scale = np.where(small, 0.5, theta / (2.0 * np.where(small, 1.0, s)))  # theta / (2 sin theta) -> 1/2 at 0
    return w * scale[..., None]


def joint_angular_velocity(frames: np.ndarray, joint: str | int, skeleton: Skeleton | str | None = None) -> np.ndarray:
    """The angular velocity of ``joint`` relative to its parent, (T, columns) frames -> (T, 3) rad/s in the
    skeleton's ``target_rate`` (frames as the evaluation sees them): ``log(E_t E_{t-1}^-1)`` times the rate, with
    E the joint's rotation; the first frame repeats the second's."""
    sk, joints = skeleton_joints(skeleton)
    j = joints.index(joint)
    E = relative_rotations(frames, sk)[:, j]
    if E.shape[0] < 2:
        raise ValueError("joint_angular_velocity: need at least 2 frames")
    w = rotation_logs(E[1:] @ np.swapaxes(E[:-1], -1, -2)) * sk.target_rate
    return np.concatenate([w[:1], w], axis=0)


def joint_distance(frames: np.ndarray, a: str | int, b: str | int, skeleton: Skeleton | str | None = None) -> np.ndarray:
    """The distance between joints ``a`` and ``b`` by forward kinematics (body frame): (T, columns) -> (T,)."""
    sk, joints = skeleton_joints(skeleton)
    pos = forward_kinematics(frames, zero_root=True, skeleton=sk)
    return np.linalg.norm(pos[..., joints.index(a), :] - pos[..., joints.index(b), :], axis=-1)


def joint_nodes(skeleton: Skeleton | str | None = None) -> dict[int, str]:
    """joint -> the st-graph node that owns its exp-map columns (a joint with none follows its parent)."""
    sk, joints = skeleton_joints(skeleton)
    return _joint_node(sk, joints)


def rest_pose(skeleton: Skeleton | str | None = None) -> np.ndarray:
    """(32, 3): the skeleton with every rotation and the root position zero (offsets summed along the chains)."""
    sk = load_skeleton(skeleton)
    return forward_kinematics(np.zeros(sk.columns), skeleton=sk)


def bone_lengths(positions: np.ndarray, skeleton: Skeleton | str | None = None) -> np.ndarray:
    """(..., 32, 3) joint positions -> (..., 31) distance of every joint 1..31 to its parent."""
    parents = skeleton_joints(skeleton)[1].parents
    positions = np.asarray(positions)
    return np.linalg.norm(positions[..., 1:, :] - positions[..., parents[1:], :], axis=-1)


# ---------------------------------------------------------------------------------------------------- pictures
def _figure(width: float, height: float):
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3d projection)

    return figure(width, height, dpi=None)


def _limits(points: np.ndarray) -> tuple[np.ndarray, float]:
    centre = (points.reshape(-1, 3).max(0) + points.reshape(-1, 3).min(0)) / 2
    radius = float(np.abs(points.reshape(-1, 3) - centre).max()) * 1.05 + 1.0
    return centre, radius


def _ticks():
    from matplotlib.ticker import MaxNLocator

    return MaxNLocator(3)


def _draw_pose(
    ax, pos: np.ndarray, centre: np.ndarray, radius: float, title: str, faded: bool = False, skeleton=None
) -> None:
    # dataset axes (x, y up, z) drawn as matplotlib's (x, z, y) so the figure stands upright
    sk, joints = skeleton_joints(skeleton)
    node, colours = _joint_node(sk, joints), _colours(sk)
    for child, parent in _bones(joints):
        a, b = pos[parent], pos[child]
        colour = "#95a5a6" if faded else colours[node[child]]
        ax.plot([a[0], b[0]], [a[2], b[2]], [a[1], b[1]], color=colour, lw=2)
    ax.set_xlim(centre[0] - radius, centre[0] + radius)
    ax.set_ylim(centre[2] - radius, centre[2] + radius)
    ax.set_zlim(centre[1] - radius, centre[1] + radius)
    ax.set_box_aspect((1, 1, 1))
    # forward kinematics is in millimetres (OFFSETS); the axes say so, with few ticks to keep the body visible
    for axis, name in ((ax.xaxis, "x (mm)"), (ax.yaxis, "z (mm)"), (ax.zaxis, "y, up (mm)")):
        axis.set_major_locator(_ticks())
        axis.set_tick_params(labelsize=5, pad=0)
        axis.set_label_text(name, fontsize=6)
        axis.labelpad = -6
    ax.view_init(elev=15, azim=-70)
    ax.set_title(title, fontsize=9)


_canvas_rgb = figure_rgb


def render_pose_rgb(
    pred_frame: np.ndarray, gt_frame: np.ndarray, title: str = "", size: tuple[float, float] = (6.0, 3.2), dpi: int = 80,
    skeleton: Skeleton | str | None = None,
) -> np.ndarray:
    """One predicted pose beside its ground truth: (H, W, 3) uint8. Frames are (99,) exp-map vectors."""
    pts = forward_kinematics(np.stack([np.asarray(pred_frame), np.asarray(gt_frame)]), zero_root=True, skeleton=skeleton)
    centre, radius = _limits(pts)
    fig = _figure(*size)
    fig.set_dpi(dpi)
    for i, (p, name) in enumerate(zip(pts, ("prediction", "ground truth"))):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        _draw_pose(ax, p, centre, radius, name, skeleton=skeleton)
    if title:
        fig.suptitle(title, fontsize=10)
    return _canvas_rgb(fig)


def render_gif(
    pred_frames: np.ndarray,
    gt_frames: np.ndarray,
    path: str | os.PathLike,
    fps: int = 25,
    title: str | None = None,
    seed_frames: np.ndarray | None = None,
    dpi: int = 60,
    skeleton: Skeleton | str | None = None,
    progress: bool = False,
) -> Path:
    """Write a GIF of a forecast beside the ground truth and return its path.

    ``pred_frames``, ``gt_frames``: (T, 99) exp-map frames (raw scale, e.g. the env's ``info["prediction"]`` and
    ``info["frame"]``); ``seed_frames``: optional (S, 99) frames shown first in both panels (greyed, "seed").
    The GIF has S + T frames at ``fps`` frames per second; the body is drawn in its own frame (columns 0-5 zeroed)
    on axes fixed over the whole clip, in millimetres. ``skeleton``: another skeleton file's columns and tree.
    ``progress``: a progress bar over the frames on stderr (drawing takes a fraction of a second per frame).
    """
    from tqdm.auto import tqdm
    from PIL import Image

    n_cols = skeleton_joints(skeleton)[0].columns
    pred = np.asarray(pred_frames, dtype=np.float64)
    gt = np.asarray(gt_frames, dtype=np.float64)
    if pred.ndim != 2 or pred.shape != gt.shape or pred.shape[1] != n_cols:
        raise ValueError(f"render_gif: pred {pred.shape} and gt {gt.shape} must both be (T, {n_cols})")
    if pred.shape[0] == 0:
        raise ValueError("render_gif: no frame to draw")
    if int(fps) < 1:
        raise ValueError(f"render_gif: fps must be >= 1, got {fps!r}")
    seed = np.zeros((0, n_cols)) if seed_frames is None else np.asarray(seed_frames, dtype=np.float64)
    if seed.ndim != 2 or seed.shape[1] != n_cols:
        raise ValueError(f"render_gif: seed_frames must be (S, {n_cols}), got {seed.shape}")
    p_pred = forward_kinematics(pred, zero_root=True, skeleton=skeleton)
    p_gt = forward_kinematics(gt, zero_root=True, skeleton=skeleton)
    p_seed = forward_kinematics(seed, zero_root=True, skeleton=skeleton)
    centre, radius = _limits(np.concatenate([p_pred, p_gt, p_seed], axis=0))
    S, T = seed.shape[0], pred.shape[0]
    images = []
    fig = _figure(6.0, 3.4)
    fig.set_dpi(dpi)
    for i in tqdm(range(S + T), desc=Path(path).name, unit="frame", disable=not progress, leave=False):
        fig.clear()
        if i < S:
            poses = (p_seed[i], p_seed[i])
            labels = (f"seed {i + 1}/{S}", f"seed {i + 1}/{S}")
        else:
            k = i - S
            poses = (p_pred[k], p_gt[k])
            ms = (k + 1) * 1000 // fps
            labels = (f"prediction +{ms} ms", f"ground truth +{ms} ms")
        for j in range(2):
            ax = fig.add_subplot(1, 2, j + 1, projection="3d")
            _draw_pose(ax, poses[j], centre, radius, labels[j], faded=i < S, skeleton=skeleton)
        fig.suptitle(f"{title + '  ' if title else ''}frame {i + 1}/{S + T}", fontsize=10)
        images.append(Image.fromarray(_canvas_rgb(fig)))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    duration = max(int(round(1000 / int(fps))), 10)
    images[0].save(path, save_all=True, append_images=images[1:], duration=duration, loop=0, optimize=False)
    return path


def plot_error_vs_horizon(
    results: Mapping[str, Mapping[int | str, float]],
    path: str | os.PathLike,
    title: str | None = None,
    ylabel: str = "mean Euler angle error (rad)",
) -> Path:
    """Write a PNG of error against horizon (ms), one line per predictor, and return its path.

    ``results``: ``{predictor: {ms: error}}``; ms may be ints or strings (the ``--json`` output of evaluate).
    """
    if not results:
        raise ValueError("plot_error_vs_horizon: no predictor to plot")
    fig = _figure(6.0, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    for name, row in results.items():
        if not row:
            raise ValueError(f"plot_error_vs_horizon: predictor {name!r} has no error")
        try:
            pts = sorted((int(m), float(v)) for m, v in row.items())
        except (TypeError, ValueError):
            raise ValueError(f"plot_error_vs_horizon: predictor {name!r}: expected {{ms: error}} numbers, got {dict(row)!r}") from None
        ax.plot([m for m, _ in pts], [v for _, v in pts], marker="o", label=str(name))
    ax.set_xlabel("horizon (ms)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=100)
    return path
