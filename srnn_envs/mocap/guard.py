"""The Euler-branch guard: a decoding rule for motion forecasters scored by the Euler-angle error.

The protocol's metric (:mod:`srnn_envs.mocap.metrics`) converts every exp-map triplet to Euler angles in
``(-pi, pi]`` and takes the plain difference, so a joint whose angle sits near +-pi and moves by a few hundredths
of a radian across the branch costs about 2 pi on that column although the rotation barely changed (measured on
the validation tails of the training files: posing, waiting and discussion). Zero-velocity never moves, so it never
pays that. The guard keeps a forecast joint on its branch: a joint whose Euler angles (of the scored columns) jump
by more than ``jump`` radians (default pi / 2, far beyond what a joint turns in one 25 Hz frame) from the frame the
model was given to the frame it forecasts keeps the given frame's values for that step (zero velocity for that
joint only). The forecast is fed back guarded, so the next step starts from the kept values.

It works on the normalised vectors the models read and write (:class:`srnn_envs.mocap.data.NormStats`): the
dimensions of a held joint take the reference's values exactly. The torch side (the feedback of :func:`srnn_models.motion.forecast` and the guarded predictor) is
:func:`srnn_models.motion.guard_feedback` and :class:`srnn_models.motion.BranchGuardPredictor`.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from .graph import join_nodes, mocap_graph, split_nodes
from .metrics import expmap_to_euler, joint_columns
from .skeleton_file import load_skeleton

__all__ = ["BranchGuard", "DEFAULT_JUMP"]

#: an Euler angle that changes by more than this in one frame has crossed a branch (radians)
DEFAULT_JUMP = float(np.pi / 2)


class BranchGuard:
    """``guard(pred, ref) -> pred'``: (..., size) normalised frames; the dimensions of every joint whose scored
    Euler angles jump by more than ``jump`` between ``ref`` and ``pred`` take ``ref``'s values.

    Args:
        stats: the model's normalisation statistics (``dims_to_use``, ``unnormalize``).
        skeleton: the skeleton (its ``metric_ignore`` columns are not checked); None: Human3.6M's.
        jump: the threshold in radians (> 0).
        graph: the motion graph of ``stats`` and ``skeleton`` (the node layout of :meth:`nodes`); None builds it.
    """

    def __init__(self, stats, skeleton: Any = None, jump: float = DEFAULT_JUMP, graph=None) -> None:
        if not np.isfinite(jump) or jump <= 0:
            raise ValueError(f"BranchGuard: jump must be a positive number of radians, got {jump}")
        self.stats = stats
        self.jump = float(jump)
        self.skeleton = load_skeleton(skeleton)
        self.graph = graph if graph is not None else mocap_graph(stats, self.skeleton)
        ignore = set(self.skeleton.metric_ignore)
        dims = np.asarray(stats.dims_to_use, dtype=np.int64)
        checked = np.array([c for c in dims if c >= 3 and c not in ignore], dtype=np.int64)
        #: the exp-map triplets converted (whole joints holding a checked column), and the checked columns' places
        self.columns = joint_columns(checked) if checked.size else np.zeros(0, dtype=np.int64)
        self._checked = np.isin(self.columns, checked)
        joints = self.columns[::3] // 3
        # normalised dimension -> its joint's place among the converted joints (len(joints): no joint, never held)
        place = {int(j): k for k, j in enumerate(joints)}
        self._place = np.array([place.get(int(c) // 3, len(joints)) if c >= 3 and c not in ignore else len(joints)
                                for c in dims], dtype=np.int64)
        self._n_joints = len(joints)
        #: joint-frames held so far (a count over every call)
        self.held = 0
        self.frames = 0

    def mask(self, pred: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """(..., size) bool: the normalised dimensions to take from ``ref``."""
        pred = np.asarray(pred, dtype=np.float64)
        ref = np.asarray(ref, dtype=np.float64)
        if pred.shape != ref.shape or pred.shape[-1] != self.stats.size:
            raise ValueError(f"BranchGuard: expected two (..., {self.stats.size}) arrays of one shape, got "
                             f"{pred.shape} and {ref.shape}")
        lead = pred.shape[:-1]
        if not self._n_joints:
            return np.zeros(pred.shape, dtype=bool)
        c = self.columns
        ep = expmap_to_euler(self.stats.unnormalize(pred), c)[..., c]
        er = expmap_to_euler(self.stats.unnormalize(ref), c)[..., c]
        jumped = (np.abs(ep - er) > self.jump) & self._checked
        per_joint = jumped.reshape(lead + (self._n_joints, 3)).any(-1)
        self.held += int(per_joint.sum())
        self.frames += int(np.prod(lead, dtype=np.int64))
        padded = np.concatenate([per_joint, np.zeros(lead + (1,), dtype=bool)], axis=-1)
        return padded[..., self._place]

    def __call__(self, pred: np.ndarray, ref: np.ndarray) -> np.ndarray:
        m = self.mask(pred, ref)
        out = np.array(pred, copy=True)
        out[m] = np.asarray(ref)[m]
        return out

    def nodes(self, pred: Mapping[str, np.ndarray], ref: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The guard on ``{node type: (..., N, F)}`` frames (:func:`srnn_envs.mocap.graph.join_nodes` order of
        :attr:`graph`); returns the same layout and dtypes as ``pred``."""
        g, sk = self.graph, self.skeleton
        out = split_nodes(self(join_nodes(pred, self.stats, g, sk), join_nodes(ref, self.stats, g, sk)), self.stats, g, sk)
        return {t: out[t].astype(np.asarray(pred[t]).dtype, copy=False) for t in pred}
