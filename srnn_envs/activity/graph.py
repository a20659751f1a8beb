"""The CAD-120 st-graph (the paper's Figure 3) and the conversion of a video to the house data shape.

Nodes: ``human`` (type ``human``, 630 features, 10 sub-activity classes) and ``object0`` .. ``object{M-1}`` (type
``object``, 180 features, 12 affordance classes), M = ``max_objects`` slots; a video with n <= M objects fills the
first n slots (in increasing file object id) and masks the rest. Edge types (sizes from the release, declared
through ``edge_features``; the features come from the data, not the concatenation default):

- ``human-object`` (400): human to every object slot; it touches both node types, so Algorithm 1 wires its edgeRNN
  into both the human and the object nodeRNN (the paper's shared human-object edgeRNN);
- ``object-object`` (200): every pair of object slots (absent when M = 1). The release has directed features
  (a->b and b->a differ); the st-graph's spatial edges are undirected, so the edge {a, b} carries the MEAN of the
  two directed vectors;
- ``human/temporal`` (160) and ``object/temporal`` (40): segment t-1 to t. At t = 0 there is no previous segment
  and the temporal features are zeros (the edge stays unmasked; zeros are the "no motion information" input).

Targets by mode (0-based labels; -1 = no label, never scored):

- ``detection``: ``targets[type]`` are the labels of the current segment;
- ``anticipation``: ``targets[type]`` are the labels of the NEXT segment; the video's last segment has no next
  segment, so its targets are -1: it is still observed (a step of the episode) but excluded from anticipation
  training and scoring;
- ``multitask``: ``targets[type]`` current labels and ``targets[type + ":next"]`` next labels (-1 at the end).

Padded object slots have targets -1 as well as mask 0.
"""

from __future__ import annotations

import numpy as np

from ..stgraph import NodeType, STGraph
from ..batches import STSequence
from .data import AFFORDANCES, FEATURE_SIZES, SUB_ACTIVITIES, Video

__all__ = ["MODES", "NEXT_SUFFIX", "activity_graph", "video_to_sequence", "next_labels"]

MODES = ("detection", "anticipation", "multitask")
NEXT_SUFFIX = ":next"


def activity_graph(max_objects: int = 5) -> STGraph:
    """The human-object st-graph with ``max_objects`` object slots."""
    if not isinstance(max_objects, (int, np.integer)) or isinstance(max_objects, bool) or max_objects < 1:
        raise ValueError(f"max_objects must be an integer >= 1, got {max_objects!r}")
    objs = [f"object{i}" for i in range(max_objects)]
    nodes = {"human": "human", **{o: "object" for o in objs}}
    spatial = [("human", o) for o in objs] + [(objs[i], objs[j]) for i in range(max_objects) for j in range(i + 1, max_objects)]
    temporal = [(n, n) for n in nodes]
    sizes = {k: FEATURE_SIZES[k] for k in ("human-object", "human/temporal", "object/temporal")}
    if max_objects > 1:
        sizes["object-object"] = FEATURE_SIZES["object-object"]
    types = [
        NodeType("human", FEATURE_SIZES["human"], classes=len(SUB_ACTIVITIES)),
        NodeType("object", FEATURE_SIZES["object"], classes=len(AFFORDANCES)),
    ]
    return STGraph(types, nodes, spatial, temporal, sizes)


def next_labels(labels: np.ndarray) -> np.ndarray:
    """Labels shifted one segment ahead along axis 0; the last segment gets -1 (no next segment)."""
    out = np.full_like(labels, -1)
    out[:-1] = labels[1:]
    return out


def video_to_sequence(video: Video, graph: STGraph, mode: str = "detection") -> STSequence:
    """One :class:`Video` -> an :class:`STSequence` of ``graph`` (see the module docstring for targets)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    M = len(graph.nodes_of_type("object"))
    T, n = video.length, video.num_objects
    if n > M:
        raise ValueError(
            f"video {video.video_id} has {n} objects, more than max_objects={M}; raise max_objects (nothing is dropped)"
        )
    human = video.human[:, None, :].astype(np.float32)  # (T, 1, 630)
    objects = np.zeros((T, M, FEATURE_SIZES["object"]), dtype=np.float32)
    objects[:, :n] = video.objects
    edges: dict[str, np.ndarray] = {}
    ho = np.zeros((T, M, FEATURE_SIZES["human-object"]), dtype=np.float32)
    ho[:, :n] = video.human_object
    edges["human-object"] = ho
    if M > 1:
        pairs = graph.edges_of_type("object-object")
        slot = {f"object{i}": i for i in range(M)}
        oo = np.zeros((T, len(pairs), FEATURE_SIZES["object-object"]), dtype=np.float32)
        for e, (a, b) in enumerate(pairs):
            i, j = slot[a], slot[b]
            if i < n and j < n:
                oo[:, e] = 0.5 * (video.object_object[:, i, j] + video.object_object[:, j, i])
        edges["object-object"] = oo
    ht = np.zeros((T, 1, FEATURE_SIZES["human/temporal"]), dtype=np.float32)
    ht[1:, 0] = video.human_temporal
    edges["human/temporal"] = ht
    ot = np.zeros((T, M, FEATURE_SIZES["object/temporal"]), dtype=np.float32)
    ot[1:, :n] = video.object_temporal
    edges["object/temporal"] = ot
    node_mask = {"human": np.ones(1, dtype=bool), "object": np.arange(M) < n}
    edge_mask = graph.edge_mask_from_nodes(node_mask)
    sub = video.sub_activity[:, None].astype(np.int64)  # (T, 1)
    aff = np.full((T, M), -1, dtype=np.int64)
    aff[:, :n] = video.affordance
    cur = {"human": sub, "object": aff}
    nxt = {k: next_labels(v) for k, v in cur.items()}
    if mode == "detection":
        targets = cur
    elif mode == "anticipation":
        targets = nxt
    else:
        targets = {**cur, **{k + NEXT_SUFFIX: v for k, v in nxt.items()}}
    ids = np.full(M, -1, dtype=np.int64)
    ids[:n] = video.object_ids
    meta = {"video_id": video.video_id, "subject": video.subject, "object_ids": ids, "num_objects": n}
    return STSequence({"human": human, "object": objects}, edges, node_mask, edge_mask, targets, meta).check(
        graph, source=f"video {video.video_id}"
    )
