"""The st-graph of a graph-task folder: ``DIR/graph.json``, read with :meth:`STGraph.from_json`, plus the rules the
task adds to it.

- A regression node type is forecast: its target at step t is the node's own features at t + 1, so its ``output``
  must equal its ``features``.
- A classification node type (``{"classes": C}``) is labelled per step; a node type without ``output`` is context
  (observed, never scored).
- Edge features follow the graph file: an edge type without an ``edge_features`` entry gets the concatenation of
  its two nodes' features (:meth:`STGraph.default_edge_features`); one that declares another size must have an
  ``edge:<a>|<b>`` array for every edge in every sequence file.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..stgraph import STGraph, STGraphError

__all__ = ["GRAPH_FILE", "read_graph", "concatenation_graph", "regression_types", "classification_types"]

GRAPH_FILE = "graph.json"


class GraphDataError(STGraphError):
    """A graph-task folder breaks the format; the message names the file, the array and what was expected."""



def read_graph(root: str | os.PathLike) -> STGraph:
    """``root/graph.json`` as an :class:`STGraph`; raises :class:`STGraphError` naming the file and the field."""
    path = Path(root) / GRAPH_FILE
    graph = STGraph.from_json(path)
    for t in graph.node_types:
        if t.output is not None and t.output != t.features:
            raise STGraphError(
                f"{path}: node_types.{t.name}: a regression node type is forecast (its target is its own features "
                f"one step later), so 'output' must equal 'features' ({t.features}), got {t.output}"
            )
    return graph


def regression_types(graph: STGraph) -> tuple[str, ...]:
    """Node types whose nodes are forecast."""
    return tuple(t.name for t in graph.node_types if t.output is not None)


def classification_types(graph: STGraph) -> tuple[str, ...]:
    """Node types whose nodes are labelled per step."""
    return tuple(t.name for t in graph.node_types if t.is_classification)


def concatenation_graph(graph: STGraph) -> STGraph | None:
    """The st-graph restricted to the edge types whose features are the concatenation default (None when there is
    none): its :meth:`STGraph.default_edge_features` builds exactly those types, edges in the same order, from
    node features (the closed loop rebuilds them from predicted nodes)."""
    names = {e.name for e in graph.edge_types if e.features == sum(graph.node_type(t).features for t in e.node_types)}
    if not names:
        return None
    spatial = [e for e in graph.spatial_edges if _edge_type(graph, e, "spatial") in names]
    temporal = [e for e in graph.temporal_edges if _edge_type(graph, e, "temporal") in names]
    return STGraph(graph.node_types, graph.nodes, spatial, temporal)


def _edge_type(graph: STGraph, edge: tuple[str, str], kind: str) -> str:
    from ..stgraph import spatial_edge_type_name, temporal_edge_type_name

    a, b = graph.type_of(edge[0]), graph.type_of(edge[1])
    return spatial_edge_type_name(a, b) if kind == "spatial" else temporal_edge_type_name(a, b)
