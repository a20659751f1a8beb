"""The index arrays of an st-graph's edges (:class:`EdgePlan`): what moves features between nodes and edges, in
numpy (observations) and torch (the S-RNN's incident-edge sums), linear in the number of edges.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np

__all__ = ["EdgePlan"]


@dataclass(frozen=True)
class EdgePlan:
    """The index arrays of an st-graph's edges, built once per graph (:attr:`STGraph.edge_plan`).

    Everything that moves features between nodes and edges reads these arrays: the numpy observation code
    (:meth:`STGraph.default_edge_features`, :meth:`STGraph.edge_mask_from_nodes`) gathers with ``ends``, and the
    torch model (:class:`srnn_models.srnn.StructuralRNN`) sums incident edges with ``incident`` (a scatter-add,
    the sparse form of the paper's s^T F). Memory and time are linear in the number of edges. The arrays are
    read-only.

    Attributes:
        node_counts: ``{node type: N_type}``.
        edge_counts: ``{edge type: E_type}``.
        ends: ``{edge type: (first, second)}``, two (E_type,) int64 arrays: edge j of the type joins node
            ``first[j]`` of node type ``node_types[0]`` and node ``second[j]`` of ``node_types[1]`` (indices into
            :meth:`STGraph.nodes_of_type`), ends in feature-layout order, edges in declaration order.
        incident: ``{(edge type, node type): blocks}`` for every wired pair: the non-zeros of s as one block
            ``(edge_index, node_index)`` per end of the edge type that is of the node type (one block, or two for
            an edge type within one node type): edge ``edge_index[k]`` touches node ``node_index[k]``. The first
            end's block has ``edge_index`` None, meaning every edge in order (``node_index`` is then ``first``), so
            a scatter needs no gather for it; the second end's block is None too unless some edges are temporal
            self edges (v, v), which count once and are left out of it.
    """

    node_counts: Mapping[str, int]
    edge_counts: Mapping[str, int]
    ends: Mapping[str, tuple[np.ndarray, np.ndarray]]
    incident: Mapping[tuple[str, str], tuple[tuple[np.ndarray | None, np.ndarray], ...]]

    @classmethod
    def build(
        cls,
        node_counts: Mapping[str, int],
        edge_types: Mapping[str, "EdgeType"],
        ends: Mapping[str, tuple[np.ndarray, np.ndarray]],
        wiring: Iterable[tuple[str, str]],
    ) -> "EdgePlan":
        incident = {}
        for e, v in wiring:
            first, second = ends[e]
            ta, tb = edge_types[e].node_types
            blocks: list[tuple[np.ndarray | None, np.ndarray]] = []
            if ta == v:
                blocks.append((None, _frozen(first)))
            if tb == v:
                # both ends of a same-type edge count, but a self edge (v, v) counts once
                own = first != second if ta == v else np.ones(first.shape, dtype=bool)
                if own.all():
                    blocks.append((None, _frozen(second)))
                elif own.any():
                    blocks.append((_frozen(np.flatnonzero(own)), _frozen(second[own])))
            incident[(e, v)] = tuple(blocks)
        return cls(
            dict(node_counts),
            {e: int(f.shape[0]) for e, (f, _) in ends.items()},
            {e: (_frozen(f), _frozen(s)) for e, (f, s) in ends.items()},
            incident,
        )

    def incidence(self, edge_type: str, node_type: str) -> np.ndarray:
        """Dense (N_node_type, E_edge_type) 0/1 float32 s of a wired pair, built on demand (for display and tests;
        N x E memory, so never on a hot path)."""
        s = np.zeros((self.node_counts[node_type], self.edge_counts[edge_type]), dtype=np.float32)
        # an unwired pair (no node of the type touches the edges) has no blocks: all zeros
        for ei, ni in self.incident.get((edge_type, node_type), ()):
            s[ni, np.arange(s.shape[1]) if ei is None else ei] = 1.0
        return s


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.int64)
    a.setflags(write=False)
    return a
