"""Splits and test windows of a graph-task folder.

Splits: ``DIR/splits.json`` ``{"train": [NAME, ...], "val": [...], "test": [...]}`` names the sequences of each
split; every sequence of ``DIR/sequences`` is in exactly one split (train and test non-empty, val may be empty).
Without the file, a seeded split by sequence: the sorted names shuffled by ``numpy.random.default_rng(seed)``, the
first 10% (at least one) to test, the next 10% (at least one, when three or more sequences remain) to val, the rest
to train.

Windows: one episode is a window of ``seed_frames + horizon`` frames of one sequence (``seed_frames + horizon - 1``
steps; see :mod:`.env`). The test protocol (:func:`protocol_windows`) cuts every sequence of a split into
consecutive non-overlapping windows from frame 0 (a tail shorter than a window is not played), in split order.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .graph import GraphDataError

__all__ = ["SPLITS", "SPLITS_FILE", "Window", "split_sequences", "protocol_windows", "play_windows"]

SPLITS = ("train", "val", "test")
SPLITS_FILE = "splits.json"


def _error(msg: str) -> GraphDataError:
    return GraphDataError(msg)


def split_sequences(root: str | os.PathLike, names: Sequence[str], seed: int = 0) -> tuple[dict[str, tuple[str, ...]], str]:
    """``({"train", "val", "test"} -> names, source)``: from ``root/splits.json`` when it exists, else seeded.

    Raises :class:`~srnn_envs.graph.graph.GraphDataError` naming splits.json and the field for a malformed file, a
    name that is no sequence, a sequence in two splits or in none.
    """
    path = Path(root) / SPLITS_FILE
    known = sorted(names)
    if not path.exists():
        return _seeded_split(known, seed, Path(root)), f"seeded 80/10/10 split by sequence (seed {seed})"
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise _error(f"{path}: line {err.lineno} column {err.colno}: invalid JSON: {err.msg}") from None
    if not isinstance(spec, dict) or set(spec) != set(SPLITS):
        got = sorted(spec) if isinstance(spec, dict) else type(spec).__name__
        raise _error(f"{path}: expected an object with exactly the keys {list(SPLITS)}, got {got}")
    where: dict[str, str] = {}
    out: dict[str, tuple[str, ...]] = {}
    for split in SPLITS:
        items = spec[split]
        if not isinstance(items, list) or not all(isinstance(n, str) for n in items):
            raise _error(f"{path}: {split!r} must be a list of sequence names (strings), got {items!r}")
        for n in items:
            if n not in names:
                raise _error(f"{path}: {split!r} names sequence {n!r}, which does not exist (no "
                             f"{Path(root) / 'sequences' / (n + '.npz')}); sequences: {', '.join(known)}")
            if n in where:
                raise _error(f"{path}: sequence {n!r} is in both {where[n]!r} and {split!r}; a sequence is in one split")
            where[n] = split
        out[split] = tuple(items)
    missing = [n for n in known if n not in where]
    if missing:
        raise _error(f"{path}: sequence(s) {', '.join(missing)} are in no split; name every sequence once")
    for split in ("train", "test"):
        if not out[split]:
            raise _error(f"{path}: {split!r} is empty; train and test need at least one sequence each")
    return out, str(path)


def _seeded_split(names: list[str], seed: int, root: Path) -> dict[str, tuple[str, ...]]:
    n = len(names)
    if n < 2:
        raise _error(f"{root}: {n} sequence(s); a split needs at least 2 (one to train, one to test), or give "
                     f"{root / SPLITS_FILE}")
    order = [names[i] for i in np.random.default_rng(seed).permutation(n)]
    n_test = max(1, round(0.1 * n))
    n_val = max(1, round(0.1 * n)) if n - n_test >= 3 else 0
    return {
        "train": tuple(order[n_test + n_val:]),
        "val": tuple(order[n_test : n_test + n_val]),
        "test": tuple(order[:n_test]),
    }


@dataclass(frozen=True)
class Window:
    """One test window: the index of its sequence in the split's list, its name and its first frame."""

    sequence: int
    name: str
    start: int


def protocol_windows(lengths: Sequence[int], names: Sequence[str], frames: int) -> list[Window]:
    """The test windows of ``frames`` frames: per sequence, starts 0, frames, 2 frames, ... that fit."""
    out = []
    for i, (T, name) in enumerate(zip(lengths, names)):
        for start in range(0, int(T) - frames + 1, frames):
            out.append(Window(i, name, start))
    return out


def play_windows(env: Any, predictor: Any) -> dict[str, Any]:
    """Play every test window of a graph-task vector env once, one slot per window, all in one batch.

    ``env``: :func:`srnn_envs.graph.env.make_vector_env` with ``num_envs == len(env.task.windows)``;
    ``predictor``: anything with ``reset(num_envs)`` and ``act(obs) -> action`` (the Predictor interface).
    Returns per regression type ``forecast[type]`` and ``truth[type]`` (W, H, N, F) float64 (forecast steps 1..H
    in order), per classification type ``labels[type]`` and ``label_truth[type]`` (W, S + H - 1, N) int64 (every
    step's labels), and ``windows`` (the :class:`Window` list), windows in protocol order.
    """
    task = env.task
    W, H, steps = len(task.windows), task.horizon, task.episode_length
    if env.num_envs != W:
        raise ValueError(f"play_windows: the vector env has {env.num_envs} slots; it needs one per window ({W})")
    g = task.graph
    shape = {t: (len(g.nodes_of_type(t)), g.node_type(t).features) for t in task.regression}
    forecast = {t: np.full((W, H) + s, np.nan) for t, s in shape.items()}
    truth = {t: np.full((W, H) + s, np.nan) for t, s in shape.items()}
    labels = {t: np.full((W, steps, len(g.nodes_of_type(t))), -1, np.int64) for t in task.classification}
    label_truth = {t: np.full_like(v, -1) for t, v in labels.items()}
    obs, _ = env.reset(seed=0, options={"window": 0})
    predictor.reset(W)
    for i in range(steps):
        action = predictor.act(obs)
        obs, _, _, _, info = env.step(action)
        w = np.asarray(info["window"])
        k = np.asarray(info["forecast_step"])
        rows = np.flatnonzero(k >= 0)
        for t in task.regression:
            forecast[t][w[rows], k[rows]] = np.asarray(action[f"node:{t}"])[rows]
            truth[t][w[rows], k[rows]] = info[f"target:{t}"][rows]
        for t in task.classification:
            labels[t][w, i] = np.asarray(action[f"node:{t}"])
            label_truth[t][w, i] = info[f"target:{t}"]
    if any(np.isnan(v).any() for v in forecast.values()):
        raise RuntimeError("play_windows: some forecast steps were never scored")  # an env bug, not user input
    return {"forecast": forecast, "truth": truth, "labels": labels, "label_truth": label_truth,
            "windows": list(task.windows)}
