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
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping

import numpy as np

from .data import N_COLUMNS
from .graph import NODE_COLUMNS

__all__ = [
    "N_JOINTS",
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

N_JOINTS = 32
#: joint -> parent joint (-1: the root, the hips).
PARENTS = np.array(
    [-1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11, 12, 13, 14, 12, 16, 17, 18, 19, 20, 19, 22, 12, 24, 25, 26, 27, 28, 27, 30],
    dtype=np.int64,
)
#: (32, 3) bone offsets in the parent's frame, millimetres.
OFFSETS = np.array(
    [
        [0.0, 0.0, 0.0], [-132.948591, 0.0, 0.0], [0.0, -442.894612, 0.0], [0.0, -454.206447, 0.0],
        [0.0, 0.0, 162.767078], [0.0, 0.0, 74.999437], [132.948826, 0.0, 0.0], [0.0, -442.894413, 0.0],
        [0.0, -454.20659, 0.0], [0.0, 0.0, 162.767426], [0.0, 0.0, 74.999948], [0.0, 0.1, 0.0],
        [0.0, 233.383263, 0.0], [0.0, 257.077681, 0.0], [0.0, 121.134938, 0.0], [0.0, 115.002227, 0.0],
        [0.0, 257.077681, 0.0], [0.0, 151.034226, 0.0], [0.0, 278.882773, 0.0], [0.0, 251.733451, 0.0],
        [0.0, 0.0, 0.0], [0.0, 0.0, 99.999627], [0.0, 100.000188, 0.0], [0.0, 0.0, 0.0],
        [0.0, 257.077681, 0.0], [0.0, 151.031437, 0.0], [0.0, 278.892924, 0.0], [0.0, 251.72868, 0.0],
        [0.0, 0.0, 0.0], [0.0, 0.0, 99.999888], [0.0, 137.499922, 0.0], [0.0, 0.0, 0.0],
    ],
    dtype=np.float64,
)
#: (child, parent) pairs of the bones with a length (zero-length offsets join coincident joints and are not drawn).
BONES: tuple[tuple[int, int], ...] = tuple(
    (j, int(PARENTS[j])) for j in range(1, N_JOINTS) if np.linalg.norm(OFFSETS[j]) > 1.0
)


def _joint_node() -> dict[int, str]:
    # a joint belongs to the st-graph node that owns its exp-map columns; joints with no kept column follow a parent
    out: dict[int, str] = {}
    for node, cols in NODE_COLUMNS.items():
        for c in cols:
            if c >= 3:
                out.setdefault((c - 3) // 3, node)
    for j in range(N_JOINTS):
        if j not in out:
            p = int(PARENTS[j])
            out[j] = out.get(p, "torso")
    return out


#: joint -> the st-graph node (torso, right_arm, left_arm, right_leg, left_leg) it belongs to, for colouring.
JOINT_NODE: dict[int, str] = _joint_node()
_NODE_COLOURS = {
    "torso": "#34495e", "right_arm": "#e74c3c", "left_arm": "#3498db", "right_leg": "#c0392b", "left_leg": "#2980b9",
}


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


def forward_kinematics(frames: np.ndarray, zero_root: bool = False) -> np.ndarray:
    """Joint positions of exp-map frames: (..., 99) -> (..., 32, 3) float64, millimetres, the dataset's axes (y up).

    ``zero_root=True`` drops the global translation and rotation (columns 0-5), so poses are compared in the body
    frame (as the error metric does).
    """
    frames = np.asarray(frames, dtype=np.float64)
    if frames.shape[-1] != N_COLUMNS:
        raise ValueError(f"forward_kinematics: expected (..., {N_COLUMNS}) exp-map frames, got shape {frames.shape}")
    if not np.isfinite(frames).all():
        raise ValueError("forward_kinematics: the frames hold a non-finite value")
    lead = frames.shape[:-1]
    root = frames[..., 0:3]
    if zero_root:
        frames = frames.copy()
        frames[..., 0:6] = 0.0
        root = frames[..., 0:3]
    E = rotation_matrices(frames[..., 3:].reshape(lead + (N_JOINTS, 3)))  # (..., 32, 3, 3)
    pos = np.zeros(lead + (N_JOINTS, 3))
    rot = np.zeros(lead + (N_JOINTS, 3, 3))
    pos[..., 0, :] = OFFSETS[0] + root
    rot[..., 0, :, :] = E[..., 0, :, :]
    for j in range(1, N_JOINTS):
        p = PARENTS[j]
        pos[..., j, :] = np.einsum("k,...kl->...l", OFFSETS[j], rot[..., p, :, :]) + pos[..., p, :]
        rot[..., j, :, :] = E[..., j, :, :] @ rot[..., p, :, :]
    return pos


def rest_pose() -> np.ndarray:
    """(32, 3): the skeleton with every rotation and the root position zero (offsets summed along the chains)."""
    return forward_kinematics(np.zeros(N_COLUMNS))


def bone_lengths(positions: np.ndarray) -> np.ndarray:
    """(..., 32, 3) joint positions -> (..., 31) distance of every joint 1..31 to its parent."""
    positions = np.asarray(positions)
    return np.linalg.norm(positions[..., 1:, :] - positions[..., PARENTS[1:], :], axis=-1)


# ---------------------------------------------------------------------------------------------------- pictures
def _figure(width: float, height: float):
    # a bare Figure on an Agg canvas: no pyplot, no global backend switch, nothing left open
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3d projection)

    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _limits(points: np.ndarray) -> tuple[np.ndarray, float]:
    centre = (points.reshape(-1, 3).max(0) + points.reshape(-1, 3).min(0)) / 2
    radius = float(np.abs(points.reshape(-1, 3) - centre).max()) * 1.05 + 1.0
    return centre, radius


def _draw_pose(ax, pos: np.ndarray, centre: np.ndarray, radius: float, title: str, faded: bool = False) -> None:
    # dataset axes (x, y up, z) drawn as matplotlib's (x, z, y) so the figure stands upright
    for child, parent in BONES:
        a, b = pos[parent], pos[child]
        colour = "#95a5a6" if faded else _NODE_COLOURS[JOINT_NODE[child]]
        ax.plot([a[0], b[0]], [a[2], b[2]], [a[1], b[1]], color=colour, lw=2)
    ax.set_xlim(centre[0] - radius, centre[0] + radius)
    ax.set_ylim(centre[2] - radius, centre[2] + radius)
    ax.set_zlim(centre[1] - radius, centre[1] + radius)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xticklabels([])
    ax.set_yticklabels([])
    ax.set_zticklabels([])
    ax.view_init(elev=15, azim=-70)
    ax.set_title(title, fontsize=9)


def _canvas_rgb(fig) -> np.ndarray:
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def render_pose_rgb(pred_frame: np.ndarray, gt_frame: np.ndarray, title: str = "", size: tuple[float, float] = (6.0, 3.2), dpi: int = 80) -> np.ndarray:
    """One predicted pose beside its ground truth: (H, W, 3) uint8. Frames are (99,) exp-map vectors."""
    pts = forward_kinematics(np.stack([np.asarray(pred_frame), np.asarray(gt_frame)]), zero_root=True)
    centre, radius = _limits(pts)
    fig = _figure(*size)
    fig.set_dpi(dpi)
    for i, (p, name) in enumerate(zip(pts, ("prediction", "ground truth"))):
        ax = fig.add_subplot(1, 2, i + 1, projection="3d")
        _draw_pose(ax, p, centre, radius, name)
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
) -> Path:
    """Write a GIF of a forecast beside the ground truth and return its path.

    ``pred_frames``, ``gt_frames``: (T, 99) exp-map frames (raw scale, e.g. the env's ``info["prediction"]`` and
    ``info["frame"]``); ``seed_frames``: optional (S, 99) frames shown first in both panels (greyed, "seed").
    The GIF has S + T frames at ``fps`` frames per second; the body is drawn in its own frame (columns 0-5 zeroed)
    on axes fixed over the whole clip.
    """
    from PIL import Image

    pred = np.asarray(pred_frames, dtype=np.float64)
    gt = np.asarray(gt_frames, dtype=np.float64)
    if pred.ndim != 2 or pred.shape != gt.shape or pred.shape[1] != N_COLUMNS:
        raise ValueError(f"render_gif: pred {pred.shape} and gt {gt.shape} must both be (T, {N_COLUMNS})")
    if pred.shape[0] == 0:
        raise ValueError("render_gif: no frame to draw")
    if int(fps) < 1:
        raise ValueError(f"render_gif: fps must be >= 1, got {fps!r}")
    seed = np.zeros((0, N_COLUMNS)) if seed_frames is None else np.asarray(seed_frames, dtype=np.float64)
    if seed.ndim != 2 or seed.shape[1] != N_COLUMNS:
        raise ValueError(f"render_gif: seed_frames must be (S, {N_COLUMNS}), got {seed.shape}")
    p_pred = forward_kinematics(pred, zero_root=True)
    p_gt = forward_kinematics(gt, zero_root=True)
    p_seed = forward_kinematics(seed, zero_root=True)
    centre, radius = _limits(np.concatenate([p_pred, p_gt, p_seed], axis=0))
    S, T = seed.shape[0], pred.shape[0]
    images = []
    fig = _figure(6.0, 3.4)
    fig.set_dpi(dpi)
    for i in range(S + T):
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
            _draw_pose(ax, poses[j], centre, radius, labels[j], faded=i < S)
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
    ylabel: str = "mean Euler angle error",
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
