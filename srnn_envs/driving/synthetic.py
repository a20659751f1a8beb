"""The embedded synthetic Brain4Cars source (the default when no data folder is given): sequences with the
release's shapes and class proportions whose signals depend on the class (see :func:`synthetic_maneuver_dataset`)."""

from __future__ import annotations

import numpy as np

from .data import BRAIN4CARS_FEATURE_NAMES, MANEUVERS, RELEASE_CLASS_COUNTS, STEP_SECONDS, ManeuverDataset

__all__ = ["synthetic_maneuver_dataset"]


def synthetic_maneuver_dataset(
    sequences: int = 200, steps: int = 7, seed: int = 0, noise: float = 0.15
) -> ManeuverDataset:
    """A synthetic data set with the release's shapes (13 features: 9 inside, 4 outside; ``steps`` steps of
    0.8 s) and class proportions, whose signals depend on the class and grow as the maneuver approaches.

    Inside (face) features: bins 0-1 rise for left maneuvers, 2-3 for right ones (the driver looks to that side),
    bins 4-7 are noise, feature 8 (a head-yaw-like angle) drifts negative / positive. Outside features: the lane on
    the side of a lane change is present, turns happen at intersections and slow down; straight driving has
    random lanes, few intersections and now and then a distracting glance. A signal's strength ramps as
    ``((t + 1) / T) ** 1.5`` times a per-sequence gain, so late steps are easier than early ones.
    """
    if sequences < len(MANEUVERS):
        raise ValueError(f"synthetic_maneuver_dataset: sequences must be >= {len(MANEUVERS)}, got {sequences}")
    if steps < 1:
        raise ValueError(f"synthetic_maneuver_dataset: steps must be >= 1, got {steps}")
    rng = np.random.default_rng(seed)
    total = sum(RELEASE_CLASS_COUNTS.values())
    counts = [max(1, int(round(sequences * RELEASE_CLASS_COUNTS[c] / total))) for c in MANEUVERS]
    counts[0] += sequences - sum(counts)
    feats: list[np.ndarray] = []
    labels: list[int] = []
    ramp = ((np.arange(steps) + 1.0) / steps) ** 1.5  # (T,)
    for ci, (cls, n) in enumerate(zip(MANEUVERS, counts)):
        for _ in range(n):
            gain = rng.uniform(0.5, 1.5)
            side = {"lchange": -1, "lturn": -1, "rchange": 1, "rturn": 1}.get(cls, 0)
            if side == 0 and rng.random() < 0.25:  # a straight sequence with a glance to one side
                side, gain = int(rng.choice([-1, 1])), rng.uniform(0.2, 0.6)
            x = np.zeros((steps, 13))
            face = np.clip(0.25 + noise * rng.normal(size=(steps, 8)), 0.0, 1.0)
            if side < 0:
                face[:, 0:2] += 0.6 * gain * ramp[:, None]
            elif side > 0:
                face[:, 2:4] += 0.6 * gain * ramp[:, None]
            x[:, :8] = np.clip(face, 0.0, 1.0)
            x[:, 8] = 4.0 * side * gain * ramp + 1.5 * rng.normal(size=steps)
            turn = cls in ("lturn", "rturn")
            left_lane = 1.0 if cls == "lchange" or rng.random() < 0.5 else 0.0
            right_lane = 1.0 if cls == "rchange" or rng.random() < 0.5 else 0.0
            inter = 1.0 if (turn and rng.random() < 0.9) or (not turn and rng.random() < 0.15) else 0.0
            speed0 = rng.uniform(0.5, 1.0) if not turn else rng.uniform(0.3, 0.6)
            speed = speed0 - (0.25 * gain * ramp if turn else 0.0) + 0.03 * rng.normal(size=steps)
            x[:, 9], x[:, 10], x[:, 11] = left_lane, right_lane, inter
            x[:, 12] = np.clip(speed, 0.0, None)
            feats.append(x.astype(np.float32))
            labels.append(ci)
    return ManeuverDataset(feats, np.array(labels), 9, MANEUVERS, BRAIN4CARS_FEATURE_NAMES, [], STEP_SECONDS,
                           f"synthetic(sequences={sequences}, steps={steps}, seed={seed})")
