"""Small graph-task folders written by the graph tests (not a test module)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from srnn_envs.graph.synthetic import write_npz

#: a regression type ("body", 2 features), a classification type ("tag", 3 classes, 1 feature), a context type
#: ("wall", 1 feature, no output) and an edge type that declares its own size ("body-wall": 5, not 2 + 1)
GRAPH: dict[str, Any] = {
    "node_types": {
        "body": {"features": 2, "output": 2},
        "tag": {"features": 1, "output": {"classes": 3}},
        "wall": {"features": 1},
    },
    "nodes": {"a": "body", "b": "body", "t": "tag", "x": "wall"},
    "spatial_edges": [["a", "b"], ["a", "t"], ["b", "t"], ["a", "x"], ["b", "x"]],
    "temporal_edges": [["a", "a"], ["b", "b"], ["t", "t"]],
    "edge_features": {"body-wall": 5},
}


def sequence_arrays(rng: np.random.Generator, T: int) -> dict[str, np.ndarray]:
    return {
        "node:a": rng.normal(size=(T, 2)).astype(np.float32),
        "node:b": rng.normal(size=(T, 2)).astype(np.float32),
        "node:t": rng.normal(size=(T, 1)).astype(np.float32),
        "node:x": rng.normal(size=(T, 1)).astype(np.float32),
        "label:t": rng.integers(0, 3, size=T),
        "edge:a|x": rng.normal(size=(T, 5)).astype(np.float32),
        "edge:x|b": rng.normal(size=(T, 5)).astype(np.float32),  # either order names a spatial edge
    }


def write_folder(root: Path, sequences: Mapping[str, Mapping[str, np.ndarray]], graph: Mapping[str, Any] = GRAPH,
                 splits: Mapping[str, Any] | None = None) -> Path:
    (root / "sequences").mkdir(parents=True, exist_ok=True)
    (root / "graph.json").write_text(json.dumps(graph), encoding="utf-8")
    for name, arrays in sequences.items():
        write_npz(root / "sequences" / f"{name}.npz", arrays)
    if splits is not None:
        (root / "splits.json").write_text(json.dumps(splits), encoding="utf-8")
    return root


def good_folder(root: Path, count: int = 4, T: int = 12, seed: int = 0, **kw: Any) -> Path:
    rng = np.random.default_rng(seed)
    return write_folder(root, {f"s{i}": sequence_arrays(rng, T) for i in range(count)}, **kw)
