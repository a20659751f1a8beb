"""The vectorised StructuralRNN: per-node reference match, s^T F summation, streaming, factor sharing, masks."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from srnn_envs.stgraph import NodeType, STGraph
from srnn_envs.synthetic import synthetic_graph
from srnn_models.srnn import SRNNConfig, StructuralRNN
from srnn_models.sizes import srnn_config
from srnn_reference import per_node_forward, random_batch, random_stgraph

CONFIGS = {
    "lstm": srnn_config("graph", "tiny"),
    "fc-gru-skip": SRNNConfig(edge_layers=("fc:6", "gru:7"), node_layers=("lstm:9", "fc:5"), skip=True),
    "rnn-residual": SRNNConfig(edge_layers=("rnn:5",), node_layers=("gru:6",), residual=True),
    "no-edge-rnns": srnn_config("graph", "tiny", use_edge_rnns=False),
}
#: also streamed: models reading frame differences (the previous frame kept in the state)
STREAMED = {**CONFIGS, "velocity": srnn_config("graph", "tiny", inputs="velocity", residual=True),
            "both-no-edge-rnns": srnn_config("graph", "tiny", inputs="both", use_edge_rnns=False),
            "split-mean": srnn_config("graph", "tiny", split_edge_rnns=True, edge_pool="mean")}


def _model(graph: STGraph, cfg: SRNNConfig, seed: int = 0) -> StructuralRNN:
    torch.manual_seed(seed)
    return StructuralRNN.from_stgraph(graph, cfg).eval()


def _slice_t(batch, t):
    return {
        "nodes": {k: v[t] for k, v in batch["nodes"].items()},
        "edges": {k: v[t] for k, v in batch["edges"].items()},
        "node_mask": batch["node_mask"],
        "edge_mask": batch["edge_mask"],
    }


# ---------------------------------------------------------------------- the per-node reference
@pytest.mark.parametrize("cfg_name", sorted(CONFIGS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vectorised_model_matches_per_node_reference(cfg_name, seed):
    rng = np.random.default_rng(100 + seed)
    graph = random_stgraph(rng, node_types=3 + seed % 2, max_nodes=3 + seed)
    assert len(graph.edge_types) >= 4
    # some node sums several edges of one type (the case a wrong incidence would get wrong)
    assert any((graph.incidence(e, v).sum(axis=1) > 1).any() for e, v in graph.wiring())
    model = _model(graph, CONFIGS[cfg_name], seed)
    batch = random_batch(graph, T=5, B=3, rng=rng, pad_prob=0.3)
    with torch.no_grad():
        got, _ = model(batch)
        want = per_node_forward(model, batch)
    assert set(got) == set(want) == {t.name for t in graph.node_types}
    for t in graph.node_types:
        assert got[t.name].shape == (5, 3, len(graph.nodes_of_type(t.name)), t.output_size)
        torch.testing.assert_close(got[t.name], want[t.name], atol=1e-5, rtol=0)
        assert got[t.name].abs().sum() > 0


def test_reference_match_on_varying_node_counts_of_one_graph_family():
    # the same types with 1, 3 and 6 leaves: the same parameters serve all three graphs (factor sharing)
    torch.manual_seed(0)
    base = StructuralRNN.from_stgraph(synthetic_graph(2), srnn_config("graph", "tiny")).eval()
    for leaves in (2, 3, 6):
        g = synthetic_graph(leaves)
        model = StructuralRNN.from_stgraph(g, srnn_config("graph", "tiny")).eval()
        model.load_state_dict(base.state_dict())
        batch = random_batch(g, T=4, B=2, rng=np.random.default_rng(leaves), pad_prob=0.25)
        with torch.no_grad():
            got, _ = model(batch)
            want = per_node_forward(model, batch)
        for k in got:
            torch.testing.assert_close(got[k], want[k], atol=1e-5, rtol=0)


def test_edge_rnn_input_is_s_transpose_f(human_object_graph):
    """The paper's worked example: the human's human-object input is F_Hu + F_Hw, object u's is F_Hu."""
    model = _model(human_object_graph, srnn_config("graph", "tiny"))
    batch = random_batch(human_object_graph, T=2, B=2, rng=np.random.default_rng(0))
    seen = {}
    stack = model.edge_rnns[model._key("human-object")]
    hook = stack.register_forward_pre_hook(lambda mod, args: seen.setdefault("x", args[0].detach().clone()))
    with torch.no_grad():
        model(batch)
    hook.remove()
    x = seen["x"]  # [T, B*N_human + B*N_object, 400]: human part first, then objects (batch-major)
    F = batch["edges"]["human-object"]  # [T, B, 2 edges (H-u, H-w), 400]
    assert x.shape == (2, 2 * 1 + 2 * 2, 400)
    for b in range(2):
        torch.testing.assert_close(x[:, b], F[:, b, 0] + F[:, b, 1])  # s = [1 1] for the human
        torch.testing.assert_close(x[:, 2 + 2 * b + 0], F[:, b, 0])  # s = [1 0] for object u
        torch.testing.assert_close(x[:, 2 + 2 * b + 1], F[:, b, 1])  # s = [0 1] for object w


# ---------------------------------------------------------------------- streaming
@pytest.mark.parametrize("cfg_name", sorted(STREAMED))
def test_streaming_step_equals_full_forward(cfg_name):
    rng = np.random.default_rng(7)
    graph = random_stgraph(rng)
    model = _model(graph, STREAMED[cfg_name])
    T = 6
    batch = random_batch(graph, T=T, B=4, rng=rng, pad_prob=0.3)
    with torch.no_grad():
        full, full_state = model(batch)
        state = None
        steps = []
        for t in range(T):
            out, state = model.step(_slice_t(batch, t), state)
            steps.append(out)
        # two chunks with the state carried across give the same too (truncated BPTT relies on it)
        half = {p: ({k: v[:3] for k, v in d.items()} if p in ("nodes", "edges") else d) for p, d in batch.items()}
        rest = {p: ({k: v[3:] for k, v in d.items()} if p in ("nodes", "edges") else d) for p, d in batch.items()}
        a, s = model(half)
        b, _ = model(rest, s)
    for k in full:
        torch.testing.assert_close(torch.stack([o[k] for o in steps]), full[k], atol=1e-5, rtol=0)
        torch.testing.assert_close(torch.cat([a[k], b[k]]), full[k], atol=1e-5, rtol=0)
    assert set(state) == set(full_state)


@pytest.mark.parametrize("split", [False, True])
def test_reset_state_clears_exactly_the_given_slots(split):
    graph = synthetic_graph(3)
    model = _model(graph, SRNNConfig(edge_layers=("lstm:6",), node_layers=("gru:8",), split_edge_rnns=split))
    batch = random_batch(graph, T=5, B=3, rng=np.random.default_rng(3))
    with torch.no_grad():
        _, state = model({p: ({k: v[:4] for k, v in d.items()} if p in ("nodes", "edges") else d) for p, d in batch.items()})
        last = _slice_t(batch, 4)
        kept, _ = model.step(last, state)
        cleared, _ = model.step(last, model.reset_state(state, torch.tensor([True, False, True])))
        fresh, _ = model.step(last, None)
    for k in kept:
        torch.testing.assert_close(cleared[k][[0, 2]], kept[k][[0, 2]])  # untouched slots continue
        torch.testing.assert_close(cleared[k][1], fresh[k][1])  # the cleared slot starts from zero state
        assert not torch.allclose(kept[k][1], fresh[k][1])  # (the state did carry information)


# ---------------------------------------------------------------------- factor sharing
def test_parameter_count_does_not_depend_on_node_count(human_object_graph):
    counts = {n: StructuralRNN.from_stgraph(synthetic_graph(n), srnn_config("graph", "tiny")).num_parameters() for n in (2, 4, 9)}
    assert len(set(counts.values())) == 1, counts
    g = human_object_graph
    bigger = STGraph(
        g.node_types,
        {"H": "human", **{f"o{i}": "object" for i in range(5)}},
        [("H", f"o{i}") for i in range(5)] + [(f"o{i}", f"o{j}") for i in range(5) for j in range(i + 1, 5)],
        [("H", "H")] + [(f"o{i}", f"o{i}") for i in range(5)],
        {e.name: e.features for e in g.edge_types},
    )
    cfg = srnn_config("cad120", "paper")
    assert StructuralRNN.from_stgraph(bigger, cfg).num_parameters() == StructuralRNN.from_stgraph(g, cfg).num_parameters()


def test_shared_edge_rnn_gets_gradient_from_every_node_type_it_feeds(human_object_graph):
    model = _model(human_object_graph, srnn_config("graph", "tiny"))
    batch = random_batch(human_object_graph, T=3, B=2, rng=np.random.default_rng(1))
    shared = model.edge_rnns[model._key("human-object")]
    grads = {}
    for v in ("human", "object"):
        model.zero_grad()
        out, _ = model(batch)
        out[v].square().sum().backward()  # a loss on one node type only
        grads[v] = [p.grad.clone() for p in shared.parameters()]
        assert all(g.abs().sum() > 0 for g in grads[v]), f"no gradient from the {v} nodeRNN"
        # the human loss does not reach the object-only edgeRNNs, and vice versa
        other = "object-object" if v == "human" else "human/temporal"
        assert all(p.grad is None or p.grad.abs().sum() == 0 for p in model.edge_rnns[model._key(other)].parameters())
    model.zero_grad()
    out, _ = model(batch)
    (out["human"].square().sum() + out["object"].square().sum()).backward()
    for total, gh, go in zip((p.grad for p in shared.parameters()), grads["human"], grads["object"]):
        torch.testing.assert_close(total, gh + go, atol=1e-5, rtol=1e-4)


def test_split_edge_rnns_give_each_end_of_an_edge_type_its_own_edge_rnn(human_object_graph):
    """``split_edge_rnns``: the human-object edge type (it feeds the human and the object nodeRNNs) gets one edgeRNN
    per node type, each trained by its own node type's loss alone; the edge types that feed one node type keep
    one; one more stack's parameters, still independent of the number of nodes; the state has one entry per stack."""
    g = human_object_graph
    shared = _model(g, srnn_config("graph", "tiny"))
    split = _model(g, srnn_config("graph", "tiny", split_edge_rnns=True))
    key = split._key("human-object")
    assert set(split.edge_rnns) == (set(shared.edge_rnns) - {key}) | {f"{key}__for__human", f"{key}__for__object"}
    extra = sum(p.numel() for p in shared.edge_rnns[key].parameters())
    assert split.num_parameters() == shared.num_parameters() + extra
    batch = random_batch(g, T=3, B=2, rng=np.random.default_rng(1))
    out, state = split(batch)
    assert {"edge:human-object>human", "edge:human-object>object"} <= set(state) and "edge:human-object" not in state
    for v, other in (("human", "object"), ("object", "human")):
        split.zero_grad()
        out, _ = split(batch)
        out[v].square().sum().backward()
        assert all(p.grad.abs().sum() > 0 for p in split.edge_rnns[f"{key}__for__{v}"].parameters())
        assert all(p.grad is None or p.grad.abs().sum() == 0 for p in split.edge_rnns[f"{key}__for__{other}"].parameters())
    cfg = srnn_config("graph", "tiny", split_edge_rnns=True)
    assert SRNNConfig.from_dict(cfg.to_dict()) == cfg
    assert srnn_config("graph", "tiny", split_edge_rnns=True, use_edge_rnns=False).to_dict()["split_edge_rnns"]  # kept, no effect
    plain = _model(g, srnn_config("graph", "tiny", use_edge_rnns=False))
    assert _model(g, srnn_config("graph", "tiny", split_edge_rnns=True, use_edge_rnns=False)).num_parameters() == plain.num_parameters()


# ---------------------------------------------------------------------- masks
def _padded_case():
    rng = np.random.default_rng(11)
    graph = random_stgraph(rng, node_types=3, max_nodes=4)
    batch = random_batch(graph, T=4, B=3, rng=rng, pad_prob=0.4)
    assert any((~m).any() for m in batch["node_mask"].values()), "the case needs padded nodes"
    return graph, batch


def test_padded_nodes_output_zero_and_do_not_affect_others():
    graph, batch = _padded_case()
    model = _model(graph, SRNNConfig(edge_layers=("lstm:6",), node_layers=("lstm:8",), residual=True))
    with torch.no_grad():
        out, _ = model(batch)
        # garbage in every padded node and masked edge slot must change nothing
        noisy = {p: dict(d) for p, d in batch.items()}
        g = torch.Generator().manual_seed(0)
        for k, m in batch["node_mask"].items():
            noisy["nodes"][k] = batch["nodes"][k] + 100 * torch.randn(batch["nodes"][k].shape, generator=g) * (~m)[None, :, :, None]
        for k, m in batch["edge_mask"].items():
            noisy["edges"][k] = batch["edges"][k] + 100 * torch.randn(batch["edges"][k].shape, generator=g) * (~m)[None, :, :, None]
        out2, _ = model(noisy)
    for k, m in batch["node_mask"].items():
        assert torch.all(out[k][:, ~m] == 0), f"padded {k} nodes have non-zero output"
        torch.testing.assert_close(out2[k], out[k], atol=1e-6, rtol=0)


def test_padded_nodes_and_edges_receive_no_gradient():
    graph, batch = _padded_case()
    model = _model(graph, srnn_config("graph", "tiny"))
    leaf = {p: ({k: v.clone().requires_grad_(True) for k, v in d.items()} if p in ("nodes", "edges") else d)
            for p, d in batch.items()}
    out, _ = model(leaf)
    sum(o.square().sum() for o in out.values()).backward()
    for part, mask_part in (("nodes", "node_mask"), ("edges", "edge_mask")):
        for k, x in leaf[part].items():
            m = batch[mask_part][k]
            assert torch.all(x.grad[:, ~m] == 0), f"padded {part} {k} got a gradient"
            if m.any():
                assert x.grad[:, m].abs().sum() > 0, f"present {part} {k} got no gradient"


def test_a_padded_node_equals_a_graph_without_it():
    """Padding is the same as absence: an object padded out gives the human what a graph without it gives."""
    types = [NodeType("human", 3, output=3), NodeType("object", 2, output=2)]
    full = STGraph(types, {"H": "human", "u": "object", "w": "object"}, [("H", "u"), ("H", "w"), ("u", "w")],
                   [("H", "H"), ("u", "u"), ("w", "w")])
    small = STGraph(types, {"H": "human", "u": "object"}, [("H", "u")], [("H", "H"), ("u", "u")])
    model = _model(full, srnn_config("graph", "tiny"))
    small_model = StructuralRNN.from_stgraph(small, srnn_config("graph", "tiny")).eval()
    # the human's RNNs have the same shapes in both graphs (object-object feeds only the object nodeRNN)
    for part, name in (("edge_rnns", "human-object"), ("edge_rnns", "human/temporal"), ("node_rnns", "human"),
                       ("heads", "human")):
        key = model._key(name)
        getattr(small_model, part)[key].load_state_dict(getattr(model, part)[key].state_dict())
    batch = random_batch(full, T=4, B=1, rng=np.random.default_rng(5))
    batch["node_mask"]["object"][:, 1] = False  # w is padding
    for k, m in full.edge_mask_from_nodes({t: v[0].numpy() for t, v in batch["node_mask"].items()}).items():
        batch["edge_mask"][k][0] = torch.as_tensor(m)
    sb = {
        "nodes": {"human": batch["nodes"]["human"], "object": batch["nodes"]["object"][:, :, :1]},
        "edges": {"human-object": batch["edges"]["human-object"][:, :, :1],
                  "human/temporal": batch["edges"]["human/temporal"],
                  "object/temporal": batch["edges"]["object/temporal"][:, :, :1]},
        "node_mask": {"human": batch["node_mask"]["human"], "object": batch["node_mask"]["object"][:, :1]},
        "edge_mask": {"human-object": batch["edge_mask"]["human-object"][:, :1],
                      "human/temporal": batch["edge_mask"]["human/temporal"],
                      "object/temporal": batch["edge_mask"]["object/temporal"][:, :1]},
    }
    with torch.no_grad():
        a, _ = model(batch)
        b, _ = small_model(sb)
    torch.testing.assert_close(a["human"], b["human"], atol=1e-6, rtol=0)
    # u's object-object input is all padding in the full graph; the small graph has no such edge type, so u's
    # nodeRNN input differs by the object-object edgeRNN's zero-input output: compare only the human here.
