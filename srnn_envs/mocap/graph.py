"""The paper's human-motion st-graph on the Human3.6M exp-map columns (Figure 5 of Jain et al.).

:data:`NODE_COLUMNS` splits the 99 columns of a frame into the five body parts (the nodes), :data:`NODE_TYPES`
gives their node types (the arms share a nodeRNN, the legs share one); the columns outside every node
(:data:`CONSTANT_COLUMNS`) are constant in the real data and dropped by the normalisation. :func:`mocap_graph`
builds the st-graph for the dimensions a :class:`~srnn_envs.mocap.data.NormStats` keeps, :func:`split_nodes` /
:func:`join_nodes` convert between normalised vectors and per-node-type arrays, and :func:`frames_to_sequence`
turns frames into a next-frame-prediction sequence of the graph.

The nodes, their columns and types and the spatial edges are read from a skeleton file
(:mod:`srnn_envs.mocap.skeleton_file`); every function takes ``skeleton=`` (None: Human3.6M's, whose facts the
constants here hold).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..stgraph import NodeType, STGraph, STGraphError
from ..batches import STSequence
from .data import NormStats
from .skeleton_file import Skeleton, load_skeleton

__all__ = [
    "NODE_COLUMNS",
    "NODE_TYPES",
    "CONSTANT_COLUMNS",
    "node_indices",
    "mocap_graph",
    "split_nodes",
    "join_nodes",
    "frames_to_sequence",
]


_H36M = load_skeleton()
#: node -> its columns of the 99 (the paper's body-part split; the inclusive ranges of skeletons/h36m.json).
NODE_COLUMNS: dict[str, list[int]] = {n: list(cols) for n, cols in _H36M.nodes.items()}
#: node -> node type: arms share a nodeRNN, legs share one.
NODE_TYPES: dict[str, str] = dict(_H36M.node_types)
#: The 45 columns that are constant (exactly 0) in the real distribution: everything outside the five nodes.
CONSTANT_COLUMNS: tuple[int, ...] = _H36M.constant_columns


def node_indices(stats: NormStats, skeleton: Skeleton | str | None = None) -> dict[str, np.ndarray]:
    """node -> positions in the normalised vector of the node's KEPT columns (in column order).

    Raises :class:`STGraphError` when a kept column belongs to no node, or when two nodes of one type (the two arms,
    the two legs) keep a different number of columns (they share one nodeRNN, so their feature sizes must agree).
    """
    sk = load_skeleton(skeleton)
    if stats.mean.shape[0] != sk.columns:
        raise STGraphError(f"mocap graph: the statistics have {stats.mean.shape[0]} columns, skeleton {sk.name} "
                           f"({sk.source}) has {sk.columns}")
    pos = {int(c): i for i, c in enumerate(stats.dims_to_use)}
    out = {n: np.array([pos[c] for c in cols if c in pos], dtype=np.int64) for n, cols in sk.nodes.items()}
    covered = sorted(int(i) for v in out.values() for i in v)
    if covered != list(range(stats.size)):
        orphan = sorted(int(stats.dims_to_use[i]) for i in set(range(stats.size)) - set(covered))
        raise STGraphError(f"mocap graph: kept column(s) {orphan} belong to no node of skeleton {sk.name} ({sk.source})")
    first: dict[str, str] = {}
    for n, t in sk.node_types.items():
        a = first.setdefault(t, n)
        if len(out[a]) != len(out[n]):
            raise STGraphError(
                f"mocap graph: {a} keeps {len(out[a])} columns but {n} keeps {len(out[n])}; nodes of one type must "
                "have equal feature sizes (check the normalisation statistics)"
            )
    for n, v in out.items():
        if len(v) == 0:
            raise STGraphError(f"mocap graph: node {n} keeps no column (all its columns are near-constant)")
    return out


def mocap_graph(stats: NormStats, skeleton: Skeleton | str | None = None) -> STGraph:
    """The human-motion st-graph of a skeleton file for the kept dimensions of ``stats`` (default: the paper's,
    Figure 5 of Jain et al.).

    Human3.6M: nodes torso, right_arm, left_arm, right_leg, left_leg of types torso / arm / leg; spatial edges
    torso-arm (x2), torso-leg (x2), arm-arm, leg-leg; a temporal self edge on every node. Node features are the
    node's kept normalised dimensions (torso 18, arm 10, leg 8 on the real data); the output (next-frame prediction)
    has the same size; edge features are the default concatenation of the two ends. Node types come in the order
    of their first node, spatial edges in the file's order.
    """
    sk = load_skeleton(skeleton)
    idx = node_indices(stats, sk)
    sizes = {sk.node_types[n]: len(v) for n, v in idx.items()}
    types = [NodeType(t, sizes[t], output=sizes[t]) for t in sk.type_names]
    temporal = [(n, n) for n in sk.nodes]
    return STGraph(types, dict(sk.node_types), list(sk.spatial_edges), temporal)


def split_nodes(
    x: np.ndarray, stats: NormStats, graph: STGraph | None = None, skeleton: Skeleton | str | None = None
) -> dict[str, np.ndarray]:
    """(..., size) normalised vectors -> ``{node type: (..., N_type, F_type)}`` in the graph's node order."""
    graph = graph or mocap_graph(stats, skeleton)
    x = np.asarray(x)
    if x.shape[-1] != stats.size:
        raise ValueError(f"split_nodes: expected {stats.size} normalised dimensions, got {x.shape[-1]}")
    idx = node_indices(stats, skeleton)
    return {
        t: np.stack([x[..., idx[n]] for n in graph.nodes_of_type(t)], axis=-2) for t in graph.node_type_names
    }


def join_nodes(
    nodes: Mapping[str, np.ndarray], stats: NormStats, graph: STGraph | None = None,
    skeleton: Skeleton | str | None = None,
) -> np.ndarray:
    """Inverse of :func:`split_nodes`: ``{node type: (..., N, F)}`` -> (..., size), float64."""
    graph = graph or mocap_graph(stats, skeleton)
    idx = node_indices(stats, skeleton)
    first = np.asarray(nodes[graph.node_type_names[0]])
    out = np.zeros(first.shape[:-2] + (stats.size,), dtype=np.float64)
    for t in graph.node_type_names:
        arr = np.asarray(nodes[t])
        names = graph.nodes_of_type(t)
        if arr.shape[-2:] != (len(names), len(idx[names[0]])):
            raise ValueError(
                f"join_nodes: node type {t!r} expects (..., {len(names)}, {len(idx[names[0]])}), got {arr.shape}"
            )
        for i, n in enumerate(names):
            out[..., idx[n]] = arr[..., i, :]
    return out


def frames_to_sequence(
    graph: STGraph, stats: NormStats, frames: np.ndarray, meta: Mapping[str, Any] | None = None,
    skeleton: Skeleton | str | None = None,
) -> STSequence:
    """An st-graph sequence for next-frame prediction from (T, 99) raw or (T, size) normalised frames.

    Nodes are the frames 0..T-2 and targets the frames 1..T-1 (length T-1); edges are the default concatenation
    features (temporal edges with x(-1) = x(0)). Float32 arrays.
    """
    frames = np.asarray(frames, dtype=np.float64)
    if frames.ndim != 2:
        raise ValueError(f"frames_to_sequence: expected (T, 99) or (T, {stats.size}) frames, got shape {frames.shape}")
    if frames.shape[1] == stats.mean.shape[0] and frames.shape[1] != stats.size:
        x = stats.normalize(frames)
    elif frames.shape[1] == stats.size:
        x = frames
    else:
        raise ValueError(f"frames_to_sequence: expected {stats.mean.shape[0]} or {stats.size} columns, got {frames.shape[1]}")
    if x.shape[0] < 2:
        raise ValueError(f"frames_to_sequence: need at least 2 frames for next-frame targets, got {x.shape[0]}")
    per_type = {k: v.astype(np.float32) for k, v in split_nodes(x, stats, graph, skeleton).items()}
    nodes = {k: v[:-1] for k, v in per_type.items()}
    targets = {k: v[1:] for k, v in per_type.items()}
    nm, em = graph.empty_masks()
    return STSequence(nodes, graph.default_edge_features(nodes), nm, em, targets, dict(meta or {}))
