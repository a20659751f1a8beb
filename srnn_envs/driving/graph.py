"""The Brain4Cars st-graph (S-RNN paper, Figure 5) and the conversion of a maneuver sequence to the house data shape.

Nodes (one of each type):

- ``driver`` (type ``driver``): the node labelled with the maneuver, ``classes`` = 5 (MANEUVERS order: straight
  (end_action), left lane change, right lane change, left turn, right turn). The driver is not observed directly;
  its one feature is the constant 1 (a bias), so the node carries no information of its own and everything it
  knows comes through its edges, as in the paper;
- ``inside`` (type ``inside``): the inside-the-car observations (9 face features in the release);
- ``outside`` (type ``outside``): the outside observations (left lane, right lane, intersection, speed).

Spatial edges ``driver-inside`` and ``driver-outside`` (one each); their features are the concatenation default of
:mod:`srnn_envs.stgraph`, ``[1, inside(t)]`` and ``[1, outside(t)]``, so the two edgeRNNs read the two observation
streams, which is the paper's S-RNN for this graph (and the authors' ``MultipleRNNsCombined``: one recurrent branch
per stream, fused by the driver's RNN). The graph has no temporal edges: the recurrence is inside the edgeRNNs
and the driver nodeRNN. Algorithm 1 also gives the inside and outside node types nodeRNNs; they have no output.

Shapes of one sequence of T steps (:func:`maneuver_to_sequence`): nodes driver (T, 1, 1), inside (T, 1, F_in),
outside (T, 1, F_out); edges ``driver-inside`` (T, 1, 1 + F_in), ``driver-outside`` (T, 1, 1 + F_out); targets
driver (T, 1) int64, the sequence's maneuver at every step. The sizes are arguments, so a generated data set (the
highway generator writes the same file layout) with other F_in / F_out builds the same graph shape.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..stgraph import NodeType, STGraph
from ..batches import STSequence

__all__ = ["DRIVER", "INSIDE", "OUTSIDE", "INSIDE_EDGE", "OUTSIDE_EDGE", "maneuver_graph", "maneuver_to_sequence"]

DRIVER, INSIDE, OUTSIDE = "driver", "inside", "outside"
INSIDE_EDGE, OUTSIDE_EDGE = "driver-inside", "driver-outside"


def maneuver_graph(n_inside: int = 9, n_outside: int = 4, classes: int = 5) -> STGraph:
    """The driver / inside / outside st-graph with the given feature sizes and number of maneuver classes."""
    for name, v in (("n_inside", n_inside), ("n_outside", n_outside)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
            raise ValueError(f"maneuver_graph: {name} must be an integer >= 1, got {v!r}")
    types = [
        NodeType(DRIVER, 1, classes=int(classes)),
        NodeType(INSIDE, int(n_inside)),
        NodeType(OUTSIDE, int(n_outside)),
    ]
    nodes = {DRIVER: DRIVER, INSIDE: INSIDE, OUTSIDE: OUTSIDE}
    return STGraph(types, nodes, [(DRIVER, INSIDE), (DRIVER, OUTSIDE)], [])


def maneuver_to_sequence(
    graph: STGraph, features: np.ndarray, label: int, meta: Mapping[str, Any] | None = None,
    mean: np.ndarray | None = None, std: np.ndarray | None = None,
) -> STSequence:
    """One sequence (T, F) with F = F_in + F_out (inside first, as in the release) -> an :class:`STSequence`.

    ``mean`` / ``std`` (F,) z-score the features first (the env passes training-split statistics).
    """
    x = np.asarray(features, dtype=np.float32)
    n_in = graph.node_type(INSIDE).features
    n_out = graph.node_type(OUTSIDE).features
    if x.ndim != 2 or x.shape[1] != n_in + n_out:
        raise ValueError(f"maneuver_to_sequence: features have shape {x.shape}, expected (T, {n_in + n_out})")
    if mean is not None:
        x = (x - np.asarray(mean, dtype=np.float32)) / np.asarray(std, dtype=np.float32)
    T = x.shape[0]
    nodes = {
        DRIVER: np.ones((T, 1, 1), dtype=np.float32),
        INSIDE: np.ascontiguousarray(x[:, None, :n_in]),
        OUTSIDE: np.ascontiguousarray(x[:, None, n_in:]),
    }
    nm, em = graph.empty_masks()
    targets = {DRIVER: np.full((T, 1), int(label), dtype=np.int64)}
    return STSequence(nodes, graph.default_edge_features(nodes), nm, em, targets, dict(meta or {})).check(graph)
