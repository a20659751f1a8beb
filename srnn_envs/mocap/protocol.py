"""The Human3.6M protocol: the training and test subjects, and the standard test windows (S-RNN's, as Martinez et
al. 2017 re-implemented them).

Per action a fresh legacy ``numpy.random.RandomState(1234567890)``; with T1, T2 the downsampled (25 Hz) lengths of
``{action}_1`` and ``{action}_2`` of the test subject, the draws alternate ``randint(16, T1 - 150)``,
``randint(16, T2 - 150)`` four times (the published ``find_indices_srnn`` hard-codes prefix 50 + suffix 100).
Window i uses subaction ``(i % 2) + 1`` and its draw s.

What the published ``get_batch_srnn`` evaluates on: it sets ``idx = s + 50`` and slices
``data[idx - source_seq_len : idx + target_seq_len]``; the encoder reads the first ``source_seq_len - 1`` frames, the
decoder starts from frame ``idx - 1`` and the targets are ``data[idx : idx + target_seq_len]``. With the standard
50 seed frames and 100 targets: seed frames s..s+49 (the last one, s+49, is the decoder's first input), targets
s+50..s+149. For other lengths the first target stays at s+50 (the offset is fixed in that code), so the seed frames
are s+50-seed_frames..s+49 and the targets s+50..s+49+horizon.

Another skeleton file (:mod:`srnn_envs.mocap.skeleton_file`) names its own subjects; its test windows follow the
same algorithm on whatever test files exist: with subactions n_1 < ... < n_k of an action, window i uses
subaction n_(i mod k) and the draws cycle over their lengths (k = 2 is the published order above; with one
subaction every window comes from it). Frames are at the skeleton's ``target_rate``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .data import downsample, subject_name
from .skeleton_file import Skeleton, load_skeleton

__all__ = [
    "TRAIN_SUBJECTS",
    "TEST_SUBJECT",
    "default_train_subjects",
    "hold_out_tails",
    "SEED",
    "N_WINDOWS",
    "test_windows",
    "Window",
    "protocol_windows",
    "window_frames",
]

#: The subjects the published protocol trains on (S5 is the test subject; the S-RNN code validates on S11).
TRAIN_SUBJECTS = load_skeleton().train_subjects
TEST_SUBJECT = load_skeleton().test_subject


def default_train_subjects(held_out: str | int, skeleton: Skeleton | str | None = None) -> list[str]:
    """The training subjects when none are named: :data:`TRAIN_SUBJECTS` (a skeleton's ``train_subjects``)
    without the held-out one (S5, the standard test subject, is never trained on by default). The env's statistics
    and ``srnn train`` both use it."""
    sk = load_skeleton(skeleton)
    held = subject_name(held_out) if skeleton is None else sk.subject(held_out)
    return [s for s in sk.train_subjects if s != held]


SEED = 1234567890
N_WINDOWS = 8
_LOW = 16
_SPAN = 150  # prefix 50 + suffix 100, fixed in the published code whatever the model's lengths
_FIRST_TARGET = 50  # offset of the first target from the draw


def test_windows(*lengths: int) -> list[tuple[int, int]]:
    """The 8 standard windows for one action: ``[(subaction, s), ...]``, s the first seed frame (25 Hz index).

    ``lengths``: downsampled lengths T1, T2 of subactions 1 and 2 (the published protocol; any number k >= 1 of
    sequences: window i uses sequence (i mod k) + 1). Raises ValueError when a sequence is too short for the
    draw (``randint(16, T - 150)`` needs T - 150 > 16, i.e. T >= 167 frames at 25 Hz).
    """
    if not lengths:
        raise ValueError("test_windows: give the length of at least one test sequence")
    for name, T in ((f"T{k + 1}", T) for k, T in enumerate(lengths)):
        if int(T) - _SPAN <= _LOW:
            raise ValueError(
                f"test_windows: {name}={int(T)} downsampled frames is too short for the standard windows "
                f"(need at least {_LOW + _SPAN + 1} frames at 25 Hz, i.e. {2 * (_LOW + _SPAN) + 1} at 50 Hz)"
            )
    rng = np.random.RandomState(SEED)
    out = []
    for i in range(N_WINDOWS):
        T = lengths[i % len(lengths)]
        out.append((i % len(lengths) + 1, int(rng.randint(_LOW, int(T) - _SPAN))))
    return out


def window_frames(start: int, seed_frames: int = 50, horizon: int = 100) -> tuple[slice, slice]:
    """(seed slice, target slice) of 25 Hz frame indices for a draw ``start`` (see the module docstring)."""
    if seed_frames < 1 or horizon < 1:
        raise ValueError(f"window_frames: seed_frames and horizon must be >= 1, got {seed_frames}, {horizon}")
    first_target = start + _FIRST_TARGET
    if first_target - seed_frames < 0:
        raise ValueError(
            f"window_frames: {seed_frames} seed frames before frame {first_target} would start before frame 0"
        )
    return slice(first_target - seed_frames, first_target), slice(first_target, first_target + horizon)


@dataclass(frozen=True)
class Window:
    """One test window: ``seed`` (seed_frames, 99) and ``target`` (horizon, 99) raw frames at 25 Hz."""

    subject: str
    action: str
    index: int  # 0..7 in protocol order
    subaction: int
    start: int  # the draw s (25 Hz index of the first standard seed frame)
    seed: np.ndarray
    target: np.ndarray

    @property
    def frames(self) -> np.ndarray:
        """(seed_frames + horizon, 99): the seed frames then the targets."""
        return np.concatenate([self.seed, self.target], axis=0)


def protocol_windows(
    data: Mapping[tuple[str, str, int], np.ndarray],
    subject: str,
    action: str,
    seed_frames: int = 50,
    horizon: int = 100,
    downsampled: bool = False,
    skeleton: Skeleton | str | None = None,
) -> list[Window]:
    """The 8 standard windows of ``action`` for ``subject`` from a :func:`~srnn_envs.mocap.data.load_h36m`-shaped
    dict (50 Hz frames; ``downsampled=True`` when the arrays are already at 25 Hz).

    Raises KeyError naming the missing sequence, ValueError when a sequence is too short for a window.
    ``skeleton=None`` (Human3.6M) needs subactions 1 and 2; another skeleton uses every subaction in ``data``
    (module docstring) and downsamples by its ``frame_rate / target_rate``.
    """
    subject = subject_name(subject) if str(subject).strip().lstrip("Ss").isdigit() else subject
    subs = (1, 2) if skeleton is None else sorted(k[2] for k in data if k[:2] == (subject, action))
    step = load_skeleton(skeleton).step
    seqs = {}
    for sub in subs or (1,):
        key = (subject, action, sub)
        if key not in data:
            raise KeyError(f"protocol_windows: no sequence {key}; have {sorted(k for k in data if k[1] == action)}")
        seqs[sub] = data[key] if downsampled else downsample(data[key], step=step)
    out = []
    draws = test_windows(*(seqs[k].shape[0] for k in subs))
    for i, (sub, s) in enumerate((subs[k - 1], s) for k, s in draws):
        seed_sl, tgt_sl = window_frames(s, seed_frames, horizon)
        T = seqs[sub].shape[0]
        if tgt_sl.stop > T:
            raise ValueError(
                f"protocol_windows: {subject} {action}_{sub} has {T} frames at 25 Hz; window {i} needs frames "
                f"{seed_sl.start}..{tgt_sl.stop - 1}"
            )
        x = seqs[sub]
        out.append(Window(subject, action, i, sub, s, x[seed_sl].copy(), x[tgt_sl].copy()))
    return out


def hold_out_tails(
    data: Mapping[tuple[str, str, int], np.ndarray], fraction: float, window: int, train_window: int
) -> tuple[dict[tuple[str, str, int], np.ndarray], dict[tuple[str, str, int], np.ndarray]]:
    """Split every training file (50 Hz frames) into a training head and a held-out validation tail.

    The tail is the last ``fraction`` of the frames, at least ``2 * window`` (one validation window of ``window``
    frames at 25 Hz); the head must keep a training window (``train_window`` + 1 frames at 25 Hz). A file too short
    for both is an error naming it. ``fraction`` 0: no tail (``({...all}, {})``)."""
    if fraction == 0:
        return dict(data), {}
    heads, tails = {}, {}
    for key, frames in data.items():
        T = frames.shape[0]
        n = max(int(np.ceil(fraction * T)), 2 * window)
        if T - n < 2 * (train_window + 1):
            raise ValueError(
                f"{'/'.join(map(str, key))}: {T} frames (50 Hz) cannot hold a validation tail of {n} frames and a "
                f"training window of {train_window + 1} frames at 25 Hz; lower --val-fraction / --val-horizon or "
                f"pass --val-fraction 0 (no validation)")
        heads[key], tails[key] = frames[: T - n], frames[T - n :]
    return heads, tails
