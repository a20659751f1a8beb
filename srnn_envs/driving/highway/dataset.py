"""Highway data sets in the Brain4Cars layout (:func:`generate_dataset`, ``srnn generate highway``): balanced
episodes, flattened per step (:func:`flatten_frames`, names :func:`flat_feature_names`), written per class."""

from __future__ import annotations

import time as _time
from typing import Any, Mapping, Sequence

import numpy as np

from ...stgraph import obs_key
from ..data import MANEUVERS, STEP_SECONDS
from .config import EGO_FEATURES, EGO_ROAD_FEATURES, PAIR_FEATURES, ROAD_FEATURES, HighwayConfig
from .episodes import HighwayEpisode, generate_episode
from .scene import HighwayScene

__all__ = [
    "flat_feature_names",
    "flatten_frames",
    "generate_episodes",
    "write_dataset",
    "dataset_order",
    "dataset_summary",
    "generate_dataset",
]


def flat_feature_names(vehicles: int) -> tuple[list[str], int]:
    """(names of the flattened per-step features, number of outside features) for K = ``vehicles``."""
    inside = [f"ego_{n}" for n in EGO_FEATURES]
    outside = [f"road_{n}" for n in ROAD_FEATURES] + [f"ego_road_{n}" for n in EGO_ROAD_FEATURES]
    for k in range(vehicles):
        outside += [f"near{k}_present"] + [f"near{k}_{n}" for n in PAIR_FEATURES]
    return inside + outside, len(outside)


def flatten_frames(frames: Sequence[Mapping[str, np.ndarray]], vehicles: int) -> np.ndarray:
    """(T, F) flat features of a sequence of frames (layout: the package docstring, names: :func:`flat_feature_names`)."""
    rows = []
    for f in frames:
        rel = f[obs_key("edge", "ego-vehicle")]
        mask = f[obs_key("edge_mask", "ego-vehicle")].astype(bool)
        order = [k for k in np.argsort(rel[:, 4], kind="stable") if mask[k]]  # nearest first (distance/50)
        near = np.zeros((vehicles, 1 + rel.shape[1]), dtype=np.float32)
        for r, k in enumerate(order):
            near[r, 0] = 1.0
            near[r, 1:] = rel[k]
        rows.append(np.concatenate([
            f[obs_key("node", "ego")][0], f[obs_key("node", "road")][0], f[obs_key("edge", "ego-road")][0], near.ravel(),
        ]))
    return np.asarray(rows, dtype=np.float32)


def generate_episodes(
    config: HighwayConfig, episodes: int, seed: int = 0, progress: bool = True, desc: str | None = None,
) -> list[HighwayEpisode]:
    """``episodes`` verified episodes, the scenario's classes in turn (balanced), deterministic given ``seed``."""
    from tqdm.auto import tqdm

    if episodes < 1:
        raise ValueError(f"generate_episodes: episodes must be >= 1, got {episodes}")
    scene = HighwayScene(config)
    rng = np.random.default_rng(seed)
    out = []
    for i in tqdm(range(episodes), disable=not progress, desc=desc or f"highway {config.scenario}", unit="ep"):
        out.append(generate_episode(scene, config.classes[i % len(config.classes)], rng))
    return out


def write_dataset(out: str, episodes: Sequence[HighwayEpisode], vehicles: int, step_seconds: float = STEP_SECONDS) -> list:
    """Write episodes in the Brain4Cars layout (per class, in the given order); returns the paths. The loaded data
    set lists the sequences by class (MANEUVERS order), each class in this order (see :func:`dataset_order`)."""
    from ..data import save_maneuver_dataset

    by_class: dict[str, list[np.ndarray]] = {m: [] for m in MANEUVERS}
    for ep in episodes:
        by_class[ep.maneuver].append(flatten_frames(ep.frames, vehicles))
    names, n_outside = flat_feature_names(vehicles)
    return save_maneuver_dataset(out, by_class, names, n_outside, step_seconds=step_seconds)


def dataset_order(episodes: Sequence[HighwayEpisode]) -> list[int]:
    """Indices of ``episodes`` in the order :func:`load_maneuver_dataset` lists them after :func:`write_dataset`."""
    return sorted(range(len(episodes)), key=lambda i: (episodes[i].label, i))


def dataset_summary(episodes: Sequence[HighwayEpisode], config: HighwayConfig) -> dict[str, Any]:
    """Class counts, flat feature counts (:func:`flat_feature_names`), steps and scene redraws of ``episodes``
    generated with ``config``."""
    names, n_outside = flat_feature_names(config.vehicles)
    return {
        "class_counts": {m: sum(ep.maneuver == m for ep in episodes) for m in MANEUVERS}, "features": len(names),
        "outside_features": n_outside, "steps": config.steps, "step_seconds": config.step_seconds,
        "retries": int(sum(ep.meta["retries"] for ep in episodes)),
    }


def generate_dataset(
    out: str, episodes: int, scenario: str = "highway", vehicles: int = 5, seed: int = 0, progress: bool = True,
    **kwargs: Any,
) -> dict[str, Any]:
    """Write ``episodes`` sequences, classes of the scenario in turn (balanced), in the Brain4Cars layout under
    ``out`` (readable by :func:`srnn_envs.driving.data.load_maneuver_dataset`). Returns a summary."""
    if episodes < 1:
        raise ValueError(f"generate_dataset: episodes must be >= 1, got {episodes}")
    cfg = HighwayConfig.from_kwargs(scenario=scenario, vehicles=vehicles, **kwargs)
    t0 = _time.perf_counter()
    eps = generate_episodes(cfg, episodes, seed, progress)
    paths = write_dataset(out, eps, vehicles, cfg.step_seconds)
    return {
        "out": str(out), "scenario": scenario, "episodes": episodes, "vehicles": vehicles, "seed": seed,
        **dataset_summary(eps, cfg), "seconds": round(_time.perf_counter() - t0, 3),
        "files": [str(p) for p in paths], "config": cfg.to_dict(),
    }
