"""Synthetic CAD-120-shaped videos: the default source when no data root is given (no download needed).

Same shapes and label sets as the release (:data:`~srnn_envs.activity.data.FEATURE_SIZES`, 10 sub-activities,
12 affordances), 1 to 5 objects per video (drawn with the release's objects-per-video histogram), 3 to 25 segments
(3 + Binomial(22, 0.3): mean about 9.6, as the release's 9.4), and several fake subjects (``S1`` .. ``S{k}``) so
leave-one-subject-out works.

How the labels follow each other (learnable, and close to the release's imbalance):

- sub-activities run a Markov chain (:data:`TRANSITIONS`) shaped like the release's scripts: ``reaching`` leads to
  ``moving`` or ``opening``; ``moving`` to ``placing``, ``pouring``, ``eating``, ``drinking``, ``cleaning`` or on;
  ``placing`` to ``null`` or ``reaching``; ... so ``moving`` and ``reaching`` dominate and ``cleaning`` is rare;
- affordances are tied to the sub-activity: one *active* object takes the sub-activity's affordance (reaching ->
  reachable, moving -> movable, pouring -> pourable, eating -> containable, drinking -> drinkable, opening ->
  openable, placing -> placeable, closing -> closeable, cleaning -> cleaner), the pouring / cleaning partner object
  takes ``pourto`` / ``cleanable``, every other object is ``stationary`` (the release's dominant affordance);
  ``null`` leaves all objects stationary. The active object changes only at ``reaching`` or ``null``.

Features are binary, as the release's: every feature vector is ``(signal * code + N(0, 1)) > 0`` where ``code`` is a
fixed random +-1 pattern on a few informative dimensions (a ``world`` drawn from ``world_seed``, shared by every
video and subject) and zero elsewhere (those dimensions are coin flips). Codes depend on: the human node on the
sub-activity; an object node on its affordance and its kind; a human-object edge on (sub-activity, that object's
affordance); a directed object-object edge a->b on (affordance a as source, affordance b as target); the temporal
edges on (previous label, current label). Single nodes are weakly informative, so context helps.
"""

from __future__ import annotations

import numpy as np

from .data import AFFORDANCES, FEATURE_SIZES, SUB_ACTIVITIES, Video

__all__ = ["TRANSITIONS", "ACTIVE_AFFORDANCE", "OBJECTS_HISTOGRAM", "generate_videos", "stationary_distribution"]

_S = {n: i for i, n in enumerate(SUB_ACTIVITIES)}
_A = {n: i for i, n in enumerate(AFFORDANCES)}

#: unnormalised transition weights between sub-activities (row: current, column: next)
_WEIGHTS: dict[str, dict[str, float]] = {
    "reaching": {"moving": 0.75, "opening": 0.17, "reaching": 0.03, "null": 0.05},
    "moving": {"placing": 0.45, "pouring": 0.08, "eating": 0.1, "drinking": 0.08, "cleaning": 0.03, "moving": 0.2,
               "reaching": 0.06},
    "pouring": {"moving": 0.9, "placing": 0.1},
    "eating": {"moving": 0.6, "eating": 0.2, "null": 0.2},
    "drinking": {"moving": 0.8, "null": 0.2},
    "opening": {"reaching": 0.55, "moving": 0.3, "closing": 0.15},
    "placing": {"reaching": 0.45, "null": 0.45, "closing": 0.1},
    "closing": {"null": 0.6, "reaching": 0.4},
    "null": {"reaching": 0.85, "null": 0.05, "opening": 0.1},
    "cleaning": {"moving": 0.6, "cleaning": 0.2, "placing": 0.2},
}
#: (10, 10) row-stochastic transition matrix of the sub-activity Markov chain
TRANSITIONS: np.ndarray = np.zeros((len(SUB_ACTIVITIES), len(SUB_ACTIVITIES)))
for _a, _row in _WEIGHTS.items():
    for _b, _w in _row.items():
        TRANSITIONS[_S[_a], _S[_b]] = _w
TRANSITIONS /= TRANSITIONS.sum(axis=1, keepdims=True)

#: affordance of the active object per sub-activity (-1: no active object)
ACTIVE_AFFORDANCE: np.ndarray = np.array(
    [_A[a] if a else -1 for a in ("reachable", "movable", "pourable", "containable", "drinkable", "openable",
                                  "placeable", "closeable", None, "cleaner")],
    dtype=np.int64,
)
#: affordance of the partner object (pouring -> pourto, cleaning -> cleanable; -1: none)
PARTNER_AFFORDANCE: np.ndarray = np.full(len(SUB_ACTIVITIES), -1, dtype=np.int64)
PARTNER_AFFORDANCE[_S["pouring"]] = _A["pourto"]
PARTNER_AFFORDANCE[_S["cleaning"]] = _A["cleanable"]
#: objects-per-video histogram of the release (dev copy, 93 videos: 1..5 objects)
OBJECTS_HISTOGRAM: np.ndarray = np.array([27, 38, 18, 6, 4], dtype=np.float64)
#: first sub-activity of a video
_START = np.zeros(len(SUB_ACTIVITIES))
_START[_S["reaching"]], _START[_S["null"]] = 0.7, 0.3

_KINDS = 8  # object kinds (cup, bowl, ...): a persistent part of an object's features


def stationary_distribution() -> np.ndarray:
    """(10,) stationary distribution of :data:`TRANSITIONS` (the chain's long-run label frequencies)."""
    w, v = np.linalg.eig(TRANSITIONS.T)
    p = np.real(v[:, np.argmin(np.abs(w - 1.0))])
    return p / p.sum()


class _World:
    """Fixed codes shared by all videos: ``code(group, *labels)`` -> (F,) of {-1, 0, +1}."""

    def __init__(self, seed: int, informative: float) -> None:
        rng = np.random.default_rng([seed, 120])
        self.codes: dict[str, np.ndarray] = {}

        def make(name: str, size: int, *levels: int) -> None:
            k = max(4, int(round(informative * size)))
            # every factor gets its own informative block so that the factors add up
            for f, lv in enumerate(levels):
                c = np.zeros((lv, size), dtype=np.float32)
                dims = rng.choice(size, size=k, replace=False)
                c[:, dims] = rng.choice([-1.0, 1.0], size=(lv, k))
                self.codes[f"{name}/{f}"] = c

        S, A = len(SUB_ACTIVITIES), len(AFFORDANCES)
        make("human", FEATURE_SIZES["human"], S)
        make("object", FEATURE_SIZES["object"], A, _KINDS)
        make("human-object", FEATURE_SIZES["human-object"], S, A)
        make("object-object", FEATURE_SIZES["object-object"], A, A)
        make("human/temporal", FEATURE_SIZES["human/temporal"], S, S)
        make("object/temporal", FEATURE_SIZES["object/temporal"], A, A)

    def code(self, name: str, *labels: np.ndarray) -> np.ndarray:
        """Sum of the factor codes for label arrays of one shape -> (..., F)."""
        return sum(self.codes[f"{name}/{f}"][np.asarray(lab)] for f, lab in enumerate(labels))  # type: ignore[return-value]


def _binary(rng: np.random.Generator, code: np.ndarray, signal: float) -> np.ndarray:
    return ((signal * code + rng.standard_normal(code.shape)) > 0).astype(np.float32)


def generate_videos(
    subjects: int = 4,
    videos_per_subject: int = 24,
    seed: int = 0,
    signal: float = 0.8,
    informative: float = 0.05,
    world_seed: int = 0,
) -> list[Video]:
    """Synthetic videos, deterministic given the arguments; ids ``syn-S{s}-{k:03d}``, subjects ``S1..S{subjects}``.

    Args:
        subjects: number of fake subjects (folds of leave-one-subject-out).
        videos_per_subject: videos each subject performs.
        seed: draws of the videos (labels, noise).
        signal: strength of the label codes in the features (per informative dimension, in noise std units).
        informative: fraction of each feature vector's dimensions that carry a code (per factor).
        world_seed: the fixed codes (keep it equal between train and test sources).
    """
    if subjects < 1 or videos_per_subject < 1:
        raise ValueError(f"subjects and videos_per_subject must be >= 1, got {subjects}, {videos_per_subject}")
    world = _World(world_seed, informative)
    rng = np.random.default_rng([seed, 7])
    S = len(SUB_ACTIVITIES)
    out: list[Video] = []
    obj_p = OBJECTS_HISTOGRAM / OBJECTS_HISTOGRAM.sum()
    for s in range(1, subjects + 1):
        for k in range(videos_per_subject):
            T = 3 + int(rng.binomial(22, 0.3))
            n = 1 + int(rng.choice(5, p=obj_p))
            kinds = rng.integers(_KINDS, size=n)
            sub = np.empty(T, dtype=np.int64)
            sub[0] = rng.choice(S, p=_START)
            for t in range(1, T):
                sub[t] = rng.choice(S, p=TRANSITIONS[sub[t - 1]])
            aff = np.full((T, n), _A["stationary"], dtype=np.int64)
            active = int(rng.integers(n))
            for t in range(T):
                if sub[t] in (_S["reaching"], _S["null"]) and rng.random() < 0.5:
                    active = int(rng.integers(n))
                if ACTIVE_AFFORDANCE[sub[t]] >= 0:
                    aff[t, active] = ACTIVE_AFFORDANCE[sub[t]]
                    if PARTNER_AFFORDANCE[sub[t]] >= 0 and n > 1:
                        aff[t, (active + 1) % n] = PARTNER_AFFORDANCE[sub[t]]
            human = _binary(rng, world.code("human", sub), signal)
            objects = _binary(rng, world.code("object", aff, np.broadcast_to(kinds, (T, n))), signal)
            ho = _binary(rng, world.code("human-object", np.repeat(sub[:, None], n, axis=1), aff), signal)
            src = np.repeat(aff[:, :, None], n, axis=2)
            dst = np.repeat(aff[:, None, :], n, axis=1)
            oo = _binary(rng, world.code("object-object", src, dst), signal)
            oo[:, np.arange(n), np.arange(n)] = 0.0
            ht = _binary(rng, world.code("human/temporal", sub[:-1], sub[1:]), signal)
            ot = _binary(rng, world.code("object/temporal", aff[:-1], aff[1:]), signal)
            out.append(
                Video(
                    f"syn-S{s}-{k:03d}", human, objects, ho, oo, ht.reshape(T - 1, -1), ot.reshape(T - 1, n, -1),
                    sub, aff, tuple(range(1, n + 1)), f"S{s}",
                )
            )
    return out
