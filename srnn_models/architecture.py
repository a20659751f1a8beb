"""Algorithm 1 of Structural-RNN (Jain et al., CVPR 2016): st-graph -> S-RNN architecture.

Nodes are partitioned by semantic type (one nodeRNN each), edges by the pair of node types they join (one edgeRNN
each; spatial and temporal edges never share), and edgeRNN E is wired to nodeRNN V iff some node of type V touches
an edge of type E. The result is a bipartite graph of RNNs, printable the way the paper's Figure 3(b) draws it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from srnn_envs.stgraph import STGraph

__all__ = ["EdgeRNNSpec", "NodeRNNSpec", "Architecture"]


@dataclass(frozen=True)
class EdgeRNNSpec:
    """One edgeRNN: models one semantic edge type. ``input_size`` is the edge-feature size."""

    name: str
    kind: str
    node_types: tuple[str, str]
    input_size: int


@dataclass(frozen=True)
class NodeRNNSpec:
    """One nodeRNN: models one semantic node type; reads its node features and its wired edgeRNNs' outputs."""

    name: str
    node_type: str
    input_size: int
    edge_rnns: tuple[str, ...]
    output_size: int
    classification: bool
    nodes: tuple[str, ...]


@dataclass(frozen=True)
class Architecture:
    graph: STGraph
    node_rnns: tuple[NodeRNNSpec, ...]
    edge_rnns: tuple[EdgeRNNSpec, ...]
    wiring: tuple[tuple[str, str], ...]  # (edgeRNN name, nodeRNN name)

    @classmethod
    def from_stgraph(cls, graph: STGraph) -> "Architecture":
        edge_rnns = tuple(EdgeRNNSpec(e.name, e.kind, e.node_types, e.features) for e in graph.edge_types)
        node_rnns = tuple(
            NodeRNNSpec(
                name=t.name,
                node_type=t.name,
                input_size=t.features,
                edge_rnns=graph.edge_types_of(t.name),
                output_size=t.output_size,
                classification=t.is_classification,
                nodes=graph.nodes_of_type(t.name),
            )
            for t in graph.node_types
        )
        return cls(graph, node_rnns, edge_rnns, tuple(graph.wiring()))

    def edge_rnn(self, name: str) -> EdgeRNNSpec:
        for e in self.edge_rnns:
            if e.name == name:
                return e
        raise KeyError(f"no edgeRNN {name!r}; edgeRNNs: {[e.name for e in self.edge_rnns]}")

    def node_types_fed_by(self, edge_rnn: str) -> tuple[str, ...]:
        return tuple(v for e, v in self.wiring if e == edge_rnn)

    def to_dict(self, parameters: int | None = None) -> dict[str, Any]:
        d: dict[str, Any] = {
            "node_rnns": [{"name": n.name, "node_type": n.node_type} for n in self.node_rnns],
            "edge_rnns": [{"name": e.name, "kind": e.kind, "node_types": list(e.node_types)} for e in self.edge_rnns],
            "wiring": [list(w) for w in self.wiring],
        }
        if parameters is not None:
            d["parameters"] = int(parameters)
        return d

    def to_json(self, parameters: int | None = None) -> str:
        return json.dumps(self.to_dict(parameters))

    def describe(self) -> str:
        """A text rendering of the paper's Figure 3(b): edgeRNNs on top, nodeRNNs below, the wiring between."""
        lines = ["S-RNN architecture", "", "edgeRNNs (one per semantic edge type):"]
        for e in self.edge_rnns:
            feeds = ", ".join(self.node_types_fed_by(e.name))
            lines.append(f"  [{e.name}]  {e.kind:<8} {e.node_types[0]}~{e.node_types[1]}  in={e.input_size}  -> {feeds}")
        lines += ["", "nodeRNNs (one per semantic node type):"]
        for n in self.node_rnns:
            ins = " + ".join(["node features"] + [f"[{e}]" for e in n.edge_rnns])
            out = f"softmax({n.output_size})" if n.classification else (f"regression({n.output_size})" if n.output_size else "no output")
            lines.append(f"  ({n.name})  nodes={list(n.nodes)}  input: {ins}  -> {out}")
        lines += ["", "wiring (edgeRNN -> nodeRNN):"]
        for e, v in self.wiring:
            lines.append(f"  [{e}] -> ({v})")
        return "\n".join(lines)
