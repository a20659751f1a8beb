"""The embedded synthetic Human3.6M source: exp-map motion in the real file format, with real coupling between
the body parts (the default when no data folder is given; see :func:`synthetic_h36m`)."""

from __future__ import annotations

from typing import Iterable

import numpy as np

from .data import FRAME_RATE, N_COLUMNS, subject_name
from .graph import CONSTANT_COLUMNS, NODE_COLUMNS

__all__ = ["synthetic_h36m"]

#: the columns of the five nodes, ascending (the complement of CONSTANT_COLUMNS)
_NODE_COLUMN_SET = [c for c in range(N_COLUMNS) if c not in CONSTANT_COLUMNS]

#: action -> (gait frequency Hz, leg amplitude, arm swing gain, arm burst rate per second, burst amplitude, torso sway)
_ACTION_STYLE: dict[str, tuple[float, float, float, float, float, float]] = {
    "walking": (0.95, 0.45, 0.55, 0.05, 0.10, 0.12),
    "eating": (0.25, 0.06, 0.15, 0.35, 0.60, 0.05),
    "smoking": (0.20, 0.05, 0.10, 0.20, 0.75, 0.05),
    "discussion": (0.40, 0.12, 0.25, 0.60, 0.45, 0.15),
}


def _style(action: str) -> tuple[float, float, float, float, float, float]:
    if action in _ACTION_STYLE:
        return _ACTION_STYLE[action]
    h = np.random.default_rng(sum((i + 1) * ord(c) for i, c in enumerate(action)))  # any other name: its own style
    return (
        float(h.uniform(0.2, 1.0)), float(h.uniform(0.05, 0.4)), float(h.uniform(0.1, 0.5)),
        float(h.uniform(0.05, 0.5)), float(h.uniform(0.1, 0.6)), float(h.uniform(0.03, 0.15)),
    )


def _ar1(rng: np.random.Generator, n: int, rho: float, sigma: float) -> np.ndarray:
    """A stationary AR(1) series with marginal std ``sigma``."""
    e = rng.normal(size=n) * sigma * np.sqrt(1 - rho**2)
    out = np.empty(n)
    x = rng.normal() * sigma
    for i in range(n):
        x = rho * x + e[i]
        out[i] = x
    return out


def _delay(x: np.ndarray, d: int) -> np.ndarray:
    """x(t - d) along axis 0, holding the first value before the start."""
    if d <= 0:
        return x
    return np.concatenate([np.repeat(x[:1], d, axis=0), x[:-d]], axis=0)


def _bursts(rng: np.random.Generator, n: int, rate_hz: float, width_s: float = 0.8) -> np.ndarray:
    """Smooth aperiodic bumps (hand-to-mouth, gestures): Poisson onsets, raised-cosine shape of random height."""
    out = np.zeros(n)
    w = max(int(width_s * FRAME_RATE), 4)
    shape = 0.5 - 0.5 * np.cos(np.linspace(0, 2 * np.pi, w))
    onsets = np.flatnonzero(rng.random(n) < rate_hz / FRAME_RATE)
    for o in onsets:
        seg = shape[: max(0, min(w, n - o))] * rng.uniform(0.5, 1.0)
        out[o : o + seg.shape[0]] += seg
    return np.minimum(out, 1.5)


def synthetic_h36m(
    subjects: Iterable[str | int],
    actions: Iterable[str],
    seed: int = 0,
    subactions: Iterable[int] = (1, 2),
    frames: int = 1200,
    noise: float = 2e-3,
) -> dict[tuple[str, str, int], np.ndarray]:
    """Synthetic exp-map motion in the real format: ``{(subject, action, subaction): (frames, 99) float64}``, 50 Hz.

    Every sequence is generated from latent body dynamics with real coupling between the body parts, so that the
    spatial edges of the st-graph carry information a node's own history lacks:

    - a gait phase phi(t) whose frequency (per action: walking ~0.95 Hz, eating 0.25 Hz, ...) and amplitude drift
      as slow AR(1) processes (aperiodic), plus a leg-specific aperiodic AR(1) term; the left leg runs half a
      cycle behind the right one, each joint with its own phase lag (hip, knee, ankle);
    - the arms counter-swing, driven by the OPPOSITE leg's hip signal delayed by ~120 ms (so the legs' drift and
      perturbations reach the arms later), plus action-specific aperiodic bursts (hand-to-mouth while eating and
      smoking, gestures in discussion) on the right arm that the left arm echoes, delayed and weaker;
    - the torso (root and spine/neck/head columns) follows the difference of the two hips with a ~80 ms delay, plus
      its own slow drift, and the root translation follows the gait speed.

    The 45 columns that are constant in the real data (:data:`CONSTANT_COLUMNS`) are exactly 0 here, all 54 others
    vary, so normalisation keeps the same 54 dimensions and the st-graph has the real sizes. Deterministic given
    ``seed``, the subject name, the action and the subaction; any subject name works.
    """
    subs = [int(s) for s in subactions]
    out: dict[tuple[str, str, int], np.ndarray] = {}
    for s in subjects:
        sname = subject_name(s) if str(s).strip().lstrip("Ss").isdigit() else str(s)
        for a in actions:
            for sub in subs:
                key_seed = [int(seed), sum(ord(c) * (i + 1) for i, c in enumerate(f"{sname}|{a}")), sub]
                rng = np.random.default_rng(key_seed)
                out[(sname, str(a), sub)] = _synthetic_sequence(rng, str(a), int(frames), float(noise))
    return out


def _synthetic_sequence(rng: np.random.Generator, action: str, n: int, noise: float) -> np.ndarray:
    freq, leg_amp, arm_gain, burst_rate, burst_amp, sway = _style(action)
    dt = 1.0 / FRAME_RATE
    f = freq * np.exp(_ar1(rng, n, 0.998, 0.15))  # drifting gait frequency
    phi = rng.uniform(0, 2 * np.pi) + np.cumsum(2 * np.pi * f * dt)
    amp = leg_amp * np.exp(_ar1(rng, n, 0.995, 0.25))  # drifting stride amplitude
    X = np.zeros((n, N_COLUMNS))

    # legs: per column a phase lag along the chain and a small second harmonic; left leg half a cycle behind
    legs = {}
    for side, cols, offset in (("right", NODE_COLUMNS["right_leg"], 0.0), ("left", NODE_COLUMNS["left_leg"], np.pi)):
        perturb = _ar1(rng, n, 0.97, 0.6 * leg_amp + 0.02)
        sig = np.zeros((n, len(cols)))
        for j, c in enumerate(cols):
            lag = 0.35 * (j // 4) + 0.15 * (j % 4)
            gain = (1.0, 0.3, 0.2, 0.6, 1.2, 0.25, 0.2, 0.5)[j]
            sig[:, j] = gain * (amp * np.sin(phi + offset - lag) + 0.25 * amp * np.sin(2 * (phi + offset) - lag))
            sig[:, j] += gain * 0.5 * _delay(perturb, 2 * (j // 4))
            sig[:, j] += (-0.3 if j in (0, 4) else 0.1) * (1 if side == "right" else -1) * 0.3
        X[:, cols] = sig
        legs[side] = sig[:, 0]  # the hip's main angle drives the arms and the torso

    # arms: counter-swing from the opposite leg's hip, delayed ~120 ms; bursts on the right arm echoed by the left
    d_arm = 6
    burst_r = burst_amp * _bursts(rng, n, burst_rate)
    burst_l = 0.5 * _delay(burst_r, 10) + 0.3 * burst_amp * _bursts(rng, n, burst_rate * 0.3)
    for side, cols, leg, burst in (
        ("right", NODE_COLUMNS["right_arm"], "left", burst_r),
        ("left", NODE_COLUMNS["left_arm"], "right", burst_l),
    ):
        drive = _delay(legs[leg], d_arm)
        drift = _ar1(rng, n, 0.99, 0.05)
        sig = np.zeros((n, len(cols)))
        for j in range(len(cols)):
            g = (0.9, 0.3, 0.4, 0.6, 0.2, 0.3, 0.5, 0.4, 0.3, 0.2)[j]
            b = (0.4, 0.6, 1.2, 0.5, 1.5, 0.3, 0.4, 0.6, 0.2, 0.3)[j]
            base = (0.1, -0.2, 0.3, 0.2, 0.4, -0.1, 0.1, 0.0, 0.2, -0.1)[j] * (1 if side == "right" else -1)
            sig[:, j] = base + arm_gain * g * _delay(drive, j // 3) + b * burst + 0.3 * drift
        X[:, cols] = sig

    # torso: root translation (follows the gait speed), root rotation and spine/neck/head follow the hips' difference
    hips = _delay(legs["right"] - legs["left"], 4)
    torso_cols = NODE_COLUMNS["torso"]
    drift = _ar1(rng, n, 0.995, 0.1)
    speed = f * amp
    X[:, 0] = 3.0 * speed + 0.5 * hips
    X[:, 1] = 0.3 * np.sin(2 * phi) * amp + 0.2 * drift
    X[:, 2] = 1.0 * speed * np.cos(0.05 * np.cumsum(f) * dt + drift)
    X[:, 3] = 0.01 * hips
    X[:, 4] = 0.01 * drift
    X[:, 5] = 0.005 * np.sin(phi)
    for j, c in enumerate(torso_cols[6:]):
        g = (0.4, 0.2, 0.1, 0.3, 0.15, 0.1, 0.2, 0.1, 0.05, 0.3, 0.15, 0.1)[j]
        X[:, c] = 0.1 * (j % 3 - 1) + sway * g * _delay(hips, j // 3) / max(leg_amp, 1e-3) * 0.5 + g * 0.5 * drift
    X[:, _NODE_COLUMN_SET] += noise * rng.normal(size=(n, len(_NODE_COLUMN_SET)))
    X[:, list(CONSTANT_COLUMNS)] = 0.0
    return X
