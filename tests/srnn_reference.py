"""A plain per-node Structural-RNN, as the original (Theano) code ran it: a Python loop over nodes and edges.

It reuses the parameter modules of a vectorised :class:`srnn_models.srnn.StructuralRNN` (its edgeRNN, nodeRNN and
output-head modules), so with the same parameters the two must agree. Nothing here is vectorised over nodes: for
every node v and every edge type E wired into v's nodeRNN, the edges of type E touching v are summed one by one
(no incidence matrix, no scatter over the edge plan), the edgeRNN runs on that node alone (over the batch), and the
nodeRNN runs on that node alone. The test suite (``tests/test_srnn.py``) checks the vectorised model against it, and
``benchmarks/forward_throughput.py`` times it.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import torch
from torch import Tensor

from srnn_envs.stgraph import NodeType, STGraph
from srnn_models.srnn import StructuralRNN

__all__ = ["per_node_forward", "random_stgraph", "random_batch"]


def per_node_forward(model: StructuralRNN, batch: Mapping[str, Mapping[str, Tensor]]) -> dict[str, Tensor]:
    """Outputs ``{node type: (T, B, N_type, out)}`` of ``model`` on ``batch``, computed node by node.

    ``batch`` is the house data shape (time-major): nodes (T, B, N, F), edges (T, B, E, F), node_mask (B, N),
    edge_mask (B, E). The recurrent state starts at zero (a full-sequence forward).
    """
    g = model.graph
    cfg = model.config
    arch = model.architecture
    nodes, edges = batch["nodes"], batch["edges"]
    T, B = next(iter(nodes.values())).shape[:2]
    outputs: dict[str, Tensor] = {}
    for spec in arch.node_rnns:
        v_type = spec.node_type
        per_node = []
        for i, v in enumerate(g.nodes_of_type(v_type)):
            m_v = batch["node_mask"][v_type][:, i].to(nodes[v_type].dtype)  # [B]
            x_v = nodes[v_type][:, :, i] * m_v[None, :, None]  # [T, B, F]
            parts = [x_v]
            for e_name in spec.edge_rnns:
                e_spec = arch.edge_rnn(e_name)
                # sum of the features of v's incident edges of type E, one edge at a time
                total = torch.zeros(T, B, e_spec.input_size, dtype=x_v.dtype, device=x_v.device)
                for j, (a, b) in enumerate(g.edges_of_type(e_name)):
                    if v in (a, b):  # a temporal self edge (v, v) counts once
                        m_e = batch["edge_mask"][e_name][:, j].to(x_v.dtype)  # [B]
                        total = total + edges[e_name][:, :, j] * m_e[None, :, None]
                if cfg.use_edge_rnns:
                    y, _ = model.edge_rnns[model._key(e_name)](total)  # [T, B, H_E]
                    parts.append(y)
                else:
                    parts.append(total)
            h, _ = model.node_rnns[model._key(v_type)](torch.cat(parts, dim=-1))  # [T, B, H_V]
            if not spec.output_size:
                continue
            out = model.heads[model._key(v_type)](model.dropout(h))  # [T, B, out]
            if cfg.residual and not spec.classification:
                out = out + x_v
            per_node.append(out * m_v[None, :, None])
        if spec.output_size:
            outputs[v_type] = torch.stack(per_node, dim=2)  # [T, B, N, out]
    return outputs


# ---------------------------------------------------------------------- random graphs and batches for the tests
def random_stgraph(rng: np.random.Generator, node_types: int = 3, max_nodes: int = 4) -> STGraph:
    """A random st-graph: ``node_types`` types with 1..max_nodes nodes each, random spatial edges (within and across
    types), a temporal self edge on every node, one cross-type temporal edge, and some declared edge sizes."""
    types = []
    for k in range(node_types):
        feats = int(rng.integers(2, 6))
        if k % 3 == 1:
            types.append(NodeType(f"t{k}", feats, classes=int(rng.integers(2, 5))))
        else:
            types.append(NodeType(f"t{k}", feats, output=feats))
    nodes = {}
    for k, t in enumerate(types):
        # the first two types get at least two nodes, so sums over several edges of one type always occur
        count = int(rng.integers(1, max_nodes + 1))
        for i in range(max(count, 2) if k < 2 else count):
            nodes[f"{t.name}_{i}"] = t.name
    names = list(nodes)
    spatial = []
    # a chain over all nodes keeps the graph connected; extra random edges make multi-edge sums
    for a, b in zip(names[:-1], names[1:]):
        spatial.append((a, b))
    for _ in range(len(names)):
        a, b = rng.choice(len(names), size=2, replace=False)
        pair = (names[a], names[b])
        if pair not in spatial and pair[::-1] not in spatial:
            spatial.append(pair)
    temporal = [(n, n) for n in names]
    first = [n for n in names if nodes[n] == "t0"][0]
    other = [n for n in names if nodes[n] == "t1"][0]
    temporal.append((first, other))
    graph = STGraph(types, nodes, spatial, temporal)
    # declare a non-default size on one spatial edge type (features then come from the data, not concatenation)
    sized = {graph.edge_types[0].name: int(rng.integers(3, 8))}
    return STGraph(types, nodes, spatial, temporal, sized)


def random_batch(
    graph: STGraph, T: int, B: int, rng: np.random.Generator, pad_prob: float = 0.0
) -> dict[str, dict[str, Tensor]]:
    """A random batch in the house data shape; each node is padded (mask 0) with probability ``pad_prob`` (at least
    one node per sample stays), edges are masked when either end is padded, padded entries are zeros."""
    nodes, node_mask = {}, {}
    for t in graph.node_types:
        n = len(graph.nodes_of_type(t.name))
        node_mask[t.name] = rng.random((B, n)) >= pad_prob
    node_mask[graph.node_type_names[0]][:, 0] = True
    for t in graph.node_types:
        n = len(graph.nodes_of_type(t.name))
        x = rng.normal(size=(T, B, n, t.features)).astype(np.float32)
        nodes[t.name] = x * node_mask[t.name][None, :, :, None]
    edge_mask = graph.edge_mask_from_nodes(node_mask)  # (B, E) per edge type
    edges = {}
    for e in graph.edge_types:
        x = rng.normal(size=(T, B, graph.num_edges(e.name), e.features)).astype(np.float32)
        edges[e.name] = x * edge_mask[e.name][None, :, :, None]
    arrays = {"nodes": nodes, "edges": edges, "node_mask": node_mask, "edge_mask": edge_mask}
    return {part: {k: torch.as_tensor(v) for k, v in d.items()} for part, d in arrays.items()}
