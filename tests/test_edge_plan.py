"""The edge plan (index arrays) against straightforward per-edge references, the scatter-add s^T F against the
dense incidence product, and the one batch builder."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from srnn_envs.stgraph import NodeType, STGraph, STGraphError, spatial_edge_type_name, temporal_edge_type_name
from srnn_envs.batches import STSequence, batch_sequences, stack_sequences
from srnn_models.srnn import SRNNConfig, StructuralRNN, edge_rows, incident_sum, to_batch
from srnn_models.sizes import srnn_config
from srnn_reference import random_batch, random_stgraph

SEEDS = [0, 1, 2, 3]


def _graph(seed: int) -> STGraph:
    rng = np.random.default_rng(300 + seed)
    return random_stgraph(rng, node_types=3 + seed % 2, max_nodes=3 + seed)


# ---------------------------------------------------------------------- per-edge references (plain Python loops)
def reference_edges(graph: STGraph) -> dict[str, list[tuple[str, str]]]:
    """Edge types in order of first appearance (spatial, then temporal) with their edges in feature-layout order."""
    out: dict[str, list[tuple[str, str]]] = {}
    for kind, edges in (("spatial", graph.spatial_edges), ("temporal", graph.temporal_edges)):
        for a, b in edges:
            ta, tb = graph.type_of(a), graph.type_of(b)
            if kind == "spatial":
                if ta > tb:
                    a, b, ta, tb = b, a, tb, ta
                name = spatial_edge_type_name(ta, tb)
            else:
                name = temporal_edge_type_name(ta, tb)
            out.setdefault(name, []).append((a, b))
    return out


def reference_incidence(graph: STGraph, edge_type: str, node_type: str) -> np.ndarray:
    nodes = graph.nodes_of_type(node_type)
    edges = reference_edges(graph)[edge_type]
    s = np.zeros((len(nodes), len(edges)), dtype=np.float32)
    for j, (a, b) in enumerate(edges):
        for i, n in enumerate(nodes):
            if n in (a, b):  # a temporal self edge (v, v) counts once
                s[i, j] = 1.0
    return s


def reference_edge_features(graph: STGraph, nodes, previous=None) -> dict[str, np.ndarray]:
    where = {n: (t, i) for t in graph.node_type_names for i, n in enumerate(graph.nodes_of_type(t))}
    out = {}
    for et in graph.edge_types:
        cols = []
        for a, b in reference_edges(graph)[et.name]:
            (ta, ia), (tb, ib) = where[a], where[b]
            xb = nodes[tb][..., ib, :]
            if et.kind == "spatial":
                xa = nodes[ta][..., ia, :]
            elif previous is not None:
                xa = previous[ta][..., ia, :]
            else:
                cur = nodes[ta][..., ia, :]
                xa = np.concatenate([cur[:1], cur[:-1]], axis=0)
            cols.append(np.concatenate([xa, xb], axis=-1))
        out[et.name] = np.stack(cols, axis=-2)
    return out


def _concat_graph(graph: STGraph) -> STGraph:
    """The same graph with every edge type at its concatenation size."""
    return STGraph(graph.node_types, graph.nodes, graph.spatial_edges, graph.temporal_edges)


# ---------------------------------------------------------------------- the plan's tables
@pytest.mark.parametrize("seed", SEEDS)
def test_edge_types_and_edges_match_the_per_edge_derivation(seed):
    g = _graph(seed)
    ref = reference_edges(g)
    assert [e.name for e in g.edge_types] == list(ref)
    plan = g.edge_plan
    for et in g.edge_types:
        assert g.edges_of_type(et.name) == tuple(ref[et.name])
        assert g.num_edges(et.name) == plan.edge_counts[et.name] == len(ref[et.name])
        first, second = plan.ends[et.name]
        na, nb = g.nodes_of_type(et.node_types[0]), g.nodes_of_type(et.node_types[1])
        assert [(na[i], nb[j]) for i, j in zip(first, second)] == ref[et.name]
    assert plan.node_counts == {t: len(g.nodes_of_type(t)) for t in g.node_type_names}


@pytest.mark.parametrize("seed", SEEDS)
def test_plan_incidence_pairs_are_the_nonzeros_of_s(seed):
    g = _graph(seed)
    for e, v in g.wiring():
        s = reference_incidence(g, e, v)
        np.testing.assert_array_equal(g.incidence(e, v), s)
        pairs = []
        for edge_idx, node_idx in g.edge_plan.incident[(e, v)]:
            if edge_idx is None:  # every edge, in order
                edge_idx = np.arange(s.shape[1])
            assert edge_idx.shape == node_idx.shape
            pairs += zip(node_idx.tolist(), edge_idx.tolist())
        assert sorted(pairs) == sorted(zip(*np.nonzero(s)))  # each non-zero once
    assert not g.edge_plan.ends[g.edge_types[0].name][0].flags.writeable  # the cached plan is read-only


def test_graph_accepts_a_generator_of_edges_and_reuses_node_name_strings():
    types = [NodeType("a", 2, output=2)]
    names = [f"n{i}" for i in range(5)]
    g = STGraph(types, {n: "a" for n in names}, ((names[i], names[i + 1]) for i in range(4)), [(n, n) for n in names])
    assert g.spatial_edges == tuple((names[i], names[i + 1]) for i in range(4))
    assert g.spatial_edges[0][0] is g.nodes[0][0]


def test_the_first_bad_edge_in_declaration_order_is_named():
    types = [NodeType("a", 1, output=1)]
    nodes = {f"n{i}": "a" for i in range(4)}
    # a duplicate at index 2 comes before a missing node at index 3 and a self loop at index 4
    spatial = [("n0", "n1"), ("n1", "n2"), ("n1", "n0"), ("n2", "zz"), ("n3", "n3")]
    with pytest.raises(STGraphError, match=r"spatial_edges\[2\] = \['n1', 'n0'\] is a duplicate edge"):
        STGraph(types, nodes, spatial)
    with pytest.raises(STGraphError, match=r"spatial_edges\[2\] = \['n2', 'zz'\] refers to missing node 'zz'"):
        STGraph(types, nodes, spatial[:2] + spatial[3:])
    with pytest.raises(STGraphError, match=r"spatial_edges\[2\] = \['n3', 'n3'\] is a self loop"):
        STGraph(types, nodes, spatial[:2] + spatial[4:])
    # temporal edges are directed: (a, b) and (b, a) are two edges, a repeated (a, b) is a duplicate
    STGraph(types, nodes, temporal_edges=[("n0", "n1"), ("n1", "n0"), ("n0", "n0")])
    with pytest.raises(STGraphError, match=r"temporal_edges\[1\] = \['n0', 'n1'\] is a duplicate edge"):
        STGraph(types, nodes, temporal_edges=[("n0", "n1"), ("n0", "n1")])


# ---------------------------------------------------------------------- numpy: features and masks
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("lead", [(4,), (4, 3)])
def test_default_edge_features_equal_the_per_edge_reference(seed, lead):
    g = _concat_graph(_graph(seed))
    rng = np.random.default_rng(seed)
    nodes = {t.name: rng.normal(size=lead + (len(g.nodes_of_type(t.name)), t.features)).astype(np.float32)
             for t in g.node_types}
    previous = {k: rng.normal(size=v.shape).astype(np.float32) for k, v in nodes.items()}
    for prev in (None, previous):
        got = g.default_edge_features(nodes, prev)
        want = reference_edge_features(g, nodes, prev)
        assert list(got) == list(want)
        for k in want:
            assert got[k].dtype == np.float32
            np.testing.assert_array_equal(got[k], want[k])


def test_default_edge_features_write_into_preallocated_out():
    g = _concat_graph(_graph(1))
    rng = np.random.default_rng(0)
    nodes = {t.name: rng.normal(size=(3, len(g.nodes_of_type(t.name)), t.features)) for t in g.node_types}  # float64
    prev = {k: rng.normal(size=v.shape) for k, v in nodes.items()}
    want = reference_edge_features(g, nodes, prev)
    out = {e.name: np.full((3, g.num_edges(e.name), e.features), np.nan, np.float32) for e in g.edge_types}
    got = g.default_edge_features(nodes, prev, out=out)
    for k in want:
        assert got[k] is out[k]
        np.testing.assert_allclose(out[k], want[k].astype(np.float32))
    name = g.edge_types[0].name
    bad = dict(out, **{name: np.zeros((3, g.num_edges(name) + 1, g.edge_types[0].features), np.float32)})
    with pytest.raises(STGraphError, match=rf"out\[{name!r}\] must be a float32 array of shape"):
        g.default_edge_features(nodes, prev, out=bad)
    with pytest.raises(STGraphError, match=r"nodes\['t0'\] has shape"):
        g.default_edge_features({**nodes, "t0": nodes["t0"][:, :-1]}, prev)


@pytest.mark.parametrize("seed", SEEDS)
def test_edge_mask_from_nodes_equals_the_per_edge_rule_with_any_leading_shape(seed):
    g = _graph(seed)
    rng = np.random.default_rng(seed)
    nm = {t: rng.random((2, 3, len(g.nodes_of_type(t)))) < 0.6 for t in g.node_type_names}
    got = g.edge_mask_from_nodes(nm)
    where = {n: (t, i) for t in g.node_type_names for i, n in enumerate(g.nodes_of_type(t))}
    for e, edges in reference_edges(g).items():
        want = np.stack([nm[where[a][0]][..., where[a][1]] & nm[where[b][0]][..., where[b][1]] for a, b in edges], -1)
        np.testing.assert_array_equal(got[e], want)
        np.testing.assert_array_equal(g.edge_mask_from_nodes({t: m[1, 2] for t, m in nm.items()})[e], want[1, 2])


# ---------------------------------------------------------------------- torch: scatter-add s^T F
@pytest.mark.parametrize("seed", SEEDS)
def test_scatter_sum_equals_the_dense_incidence_product_with_masks(seed):
    g = _graph(seed)
    batch = random_batch(g, T=3, B=4, rng=np.random.default_rng(seed), pad_prob=0.35)
    assert any((~m).any() for m in batch["edge_mask"].values())
    model = StructuralRNN.from_stgraph(g, srnn_config("graph", "tiny"))
    for e, v in g.wiring():
        feat = torch.randn(batch["edges"][e].shape, generator=torch.Generator().manual_seed(seed), requires_grad=True)
        s = torch.from_numpy(reference_incidence(g, e, v))
        dense = torch.einsum("nj,tbjf->tbnf", s, feat * batch["edge_mask"][e].float()[None, :, :, None])
        blocks = [(None if ei is None else torch.from_numpy(ei.copy()), torch.from_numpy(ni.copy()))
                  for ei, ni in g.edge_plan.incident[(e, v)]]
        rows = edge_rows(feat, batch["edge_mask"][e])
        got = incident_sum(rows, blocks, s.shape[0]).permute(1, 2, 0, 3)
        torch.testing.assert_close(got, dense, atol=1e-6, rtol=0)
        # the gradient (s applied backwards) matches too
        w = torch.randn(dense.shape, generator=torch.Generator().manual_seed(seed))
        (ga,) = torch.autograd.grad((dense * w).sum(), feat)
        (gb,) = torch.autograd.grad((got * w).sum(), feat)
        torch.testing.assert_close(gb, ga, atol=1e-6, rtol=0)
        # the model's buffers are the plan's blocks
        for k, (ei, ni) in enumerate(g.edge_plan.incident[(e, v)]):
            np.testing.assert_array_equal(getattr(model, model._inc_name(e, v, f"node{k}")).numpy(), ni)
            if ei is not None:
                np.testing.assert_array_equal(getattr(model, model._inc_name(e, v, f"edge{k}")).numpy(), ei)


@pytest.mark.parametrize("shape", [(1, 1, 4, 3), (2, 3, 4, 3)])
def test_edge_rows_mask_without_touching_the_input(shape):
    # (1, 1, E, F) permutes to a contiguous view of the input itself: the mask must not be applied in place there
    x = torch.arange(float(np.prod(shape))).reshape(shape) + 1
    mask = torch.ones(shape[1], shape[2], dtype=torch.bool)
    mask[:, 1] = False
    before = x.clone()
    rows = edge_rows(x, mask)
    assert torch.equal(x, before)
    assert rows.shape == (shape[2], shape[0], shape[1], shape[3])
    assert torch.all(rows[1] == 0) and torch.equal(rows[0], x[:, :, 0])


def test_padded_nodes_get_no_gradient_through_the_scatter():
    g = _graph(2)
    batch = random_batch(g, T=3, B=3, rng=np.random.default_rng(9), pad_prob=0.4)
    model = StructuralRNN.from_stgraph(g, SRNNConfig(edge_layers=("gru:5",), node_layers=("lstm:6",)))
    leaf = {p: ({k: v.clone().requires_grad_(True) for k, v in d.items()} if p in ("nodes", "edges") else d)
            for p, d in batch.items()}
    out, _ = model(leaf)
    sum(o.square().sum() for o in out.values()).backward()
    padded = 0
    for k, x in leaf["nodes"].items():
        m = batch["node_mask"][k]
        padded += int((~m).sum())
        assert torch.all(x.grad[:, ~m] == 0)
    for k, x in leaf["edges"].items():
        assert torch.all(x.grad[:, ~batch["edge_mask"][k]] == 0)
    assert padded > 0


def test_model_memory_is_linear_in_the_edge_count():
    # a banded graph, 2 node types: the model's buffers are index pairs (at most 2 per edge end), not N x E matrices
    n, band = 300, 12
    names = [f"n{i}" for i in range(n)]
    g = STGraph([NodeType("a", 3, output=3), NodeType("b", 2, output=2)],
                {x: "ab"[i % 2] for i, x in enumerate(names)},
                [(names[i], names[j]) for i in range(n) for j in range(i + 1, min(n, i + band + 1))],
                [(x, x) for x in names])
    edges = len(g.spatial_edges) + len(g.temporal_edges)
    model = StructuralRNN.from_stgraph(g, srnn_config("graph", "tiny"))
    assert sum(b.numel() for b in model.buffers()) <= 2 * 2 * edges
    assert sum(a.size for blocks in g.edge_plan.incident.values() for b in blocks for a in b if a is not None) \
        <= 2 * 2 * edges


# ---------------------------------------------------------------------- the one batch builder
def _seq(g: STGraph, T: int, seed: int, n_pad: int = 0) -> STSequence:
    rng = np.random.default_rng(seed)
    nodes = {t.name: rng.normal(size=(T, len(g.nodes_of_type(t.name)), t.features)).astype(np.float32)
             for t in g.node_types}
    nm, _ = g.empty_masks()
    t0 = g.node_type_names[0]
    if n_pad:
        nm[t0][-n_pad:] = False
    targets = {}
    for t in g.node_types:
        n = len(g.nodes_of_type(t.name))
        targets[t.name] = (rng.integers(0, t.classes, (T, n)) if t.is_classification
                           else rng.normal(size=(T, n, t.output_size)).astype(np.float32))
    return STSequence(nodes, g.default_edge_features(nodes), nm, g.edge_mask_from_nodes(nm), targets).check(g)


def test_batch_sequences_pads_and_masks():
    g = _concat_graph(_graph(1))
    seqs = [_seq(g, 5, 0), _seq(g, 3, 1, n_pad=1), _seq(g, 4, 2)]
    b = batch_sequences(seqs)
    assert set(b) == {"nodes", "edges", "node_mask", "edge_mask", "targets", "time_mask"}
    np.testing.assert_array_equal(b["time_mask"], np.arange(5)[:, None] < np.array([5, 3, 4])[None, :])
    for i, s in enumerate(seqs):
        L = s.length
        for part in ("nodes", "edges", "targets"):
            for k, v in getattr(s, part).items():
                assert b[part][k].shape == (5, 3) + v.shape[1:]
                np.testing.assert_array_equal(b[part][k][:L, i], v)
                pad = -1 if np.issubdtype(v.dtype, np.integer) else 0
                assert (b[part][k][L:, i] == pad).all()
        for part in ("node_mask", "edge_mask"):
            for k, v in getattr(s, part).items():
                assert b[part][k].dtype == bool
                np.testing.assert_array_equal(b[part][k][i], v)
    assert b["nodes"][g.node_type_names[0]].dtype == np.float32
    assert not b["node_mask"][g.node_type_names[0]][1, -1]
    # tensors: to_batch converts the whole dict, time_mask included
    tb = to_batch(b)
    assert tb["time_mask"].dtype == torch.bool and tb["time_mask"].shape == (5, 3)


def test_batch_sequences_matches_stack_sequences_on_equal_lengths():
    g = _concat_graph(_graph(2))
    seqs = [_seq(g, 4, k) for k in range(3)]
    a, b = batch_sequences(seqs), stack_sequences(seqs)
    assert a["time_mask"].all() and b["time_mask"].all()
    for part in ("nodes", "edges", "targets"):
        for k, v in a[part].items():
            np.testing.assert_array_equal(v, np.stack([getattr(s, part)[k] for s in seqs], axis=1))
            np.testing.assert_array_equal(b[part][k], v)
    for part in ("node_mask", "edge_mask"):
        for k, v in a[part].items():
            np.testing.assert_array_equal(v, np.stack([getattr(s, part)[k] for s in seqs]))
    with pytest.raises(ValueError, match="different lengths"):
        batch_sequences([seqs[0], seqs[1].slice(0, 2)], pad=False)


def test_batch_sequences_names_a_mismatched_sequence():
    g = _concat_graph(_graph(0))
    a, b = _seq(g, 3, 0), _seq(g, 3, 1)
    t0 = g.node_type_names[0]
    b.nodes[t0] = b.nodes[t0][:, :-1]
    with pytest.raises(ValueError, match=rf"sequence 1 nodes\[{t0!r}\] has per-step shape"):
        batch_sequences([a, b])
    del b.targets[t0]
    b.nodes[t0] = a.nodes[t0]
    with pytest.raises(ValueError, match=rf"sequence 1 has no targets\[{t0!r}\]"):
        batch_sequences([a, b])
    with pytest.raises(ValueError, match="no sequence"):
        batch_sequences([])
