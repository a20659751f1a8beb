"""The st-graph spec: the paper's worked example (Figure 3), validation errors, the graph file round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from srnn_envs.stgraph import NodeType, STGraph, STGraphError
from srnn_envs.batches import STSequence, stack_sequences


# ---------------------------------------------------------------------- the paper's Figure 3(a)
def test_human_object_partition_matches_figure_3a(human_object_graph):
    g = human_object_graph
    assert g.node_type_names == ("human", "object")
    assert g.nodes_of_type("human") == ("H",)
    assert g.nodes_of_type("object") == ("u", "w")
    # four edge factor types: human-object and object-object spatial, human and object temporal
    kinds = {e.name: (e.kind, e.node_types) for e in g.edge_types}
    assert kinds == {
        "human-object": ("spatial", ("human", "object")),
        "object-object": ("spatial", ("object", "object")),
        "human/temporal": ("temporal", ("human", "human")),
        "object/temporal": ("temporal", ("object", "object")),
    }
    assert g.edges_of_type("human-object") == (("H", "u"), ("H", "w"))
    assert g.edges_of_type("object-object") == (("u", "w"),)
    # the release's edge feature sizes, declared in the example file
    assert {e.name: e.features for e in g.edge_types} == {
        "human-object": 400, "object-object": 200, "human/temporal": 160, "object/temporal": 40,
    }


def test_human_object_incidence_is_the_papers_s(human_object_graph):
    g = human_object_graph
    s_h = g.incidence("human-object", "human")  # (N_human, E_human-object)
    s_o = g.incidence("human-object", "object")
    np.testing.assert_array_equal(s_h, [[1, 1]])  # the human touches both human-object edges
    np.testing.assert_array_equal(s_o[0], [1, 0])  # object u touches H-u only
    np.testing.assert_array_equal(s_o[1], [0, 1])  # object w touches H-w only
    np.testing.assert_array_equal(g.incidence("object-object", "object"), [[1], [1]])
    # a temporal self edge counts once for its node
    np.testing.assert_array_equal(g.incidence("object/temporal", "object"), np.eye(2))


def test_human_object_wiring_matches_figure_3b(human_object_graph):
    assert sorted(human_object_graph.wiring()) == sorted([
        ("human-object", "human"),
        ("human-object", "object"),  # the shared spatial edgeRNN feeds both nodeRNNs
        ("human/temporal", "human"),
        ("object-object", "object"),
        ("object/temporal", "object"),
    ])
    assert human_object_graph.edge_types_of("human") == ("human-object", "human/temporal")


def test_edge_type_names_are_unordered_for_spatial_and_ordered_for_temporal():
    g = STGraph(
        [NodeType("torso", 3, output=3), NodeType("arm", 2, output=2)],
        {"t": "torso", "a": "arm", "b": "arm"},
        spatial_edges=[("t", "a"), ("b", "t"), ("a", "b")],
        temporal_edges=[("t", "t"), ("a", "a"), ("t", "b")],
    )
    names = [e.name for e in g.edge_types]
    assert names == ["arm-torso", "arm-arm", "torso/temporal", "arm/temporal", "torso-arm/temporal"]
    # spatial edges are stored with the alphabetically first type first, which is the default feature layout
    assert g.edges_of_type("arm-torso") == (("a", "t"), ("b", "t"))
    assert g.edge_type("arm-torso").features == 5


def test_default_edge_features_concatenate_ends_and_shift_temporal():
    g = STGraph(
        [NodeType("p", 1, output=1), NodeType("q", 2, output=2)],
        {"a": "p", "b": "q"},
        spatial_edges=[("b", "a")],
        temporal_edges=[("a", "a")],
    )
    nodes = {"p": np.arange(3, dtype=np.float32).reshape(3, 1, 1), "q": 10 + np.arange(6, dtype=np.float32).reshape(3, 1, 2)}
    e = g.default_edge_features(nodes)
    np.testing.assert_array_equal(e["p-q"][:, 0], np.concatenate([nodes["p"][:, 0], nodes["q"][:, 0]], axis=1))
    # temporal (a at t-1) -> (a at t), with x(-1) = x(0)
    np.testing.assert_array_equal(e["p/temporal"][:, 0], [[0, 0], [0, 1], [1, 2]])


# ---------------------------------------------------------------------- bad specs
GOOD = {
    "node_types": {"human": {"features": 4, "output": {"classes": 3}}, "object": {"features": 2, "output": 2}},
    "nodes": {"H": "human", "u": "object"},
    "spatial_edges": [["H", "u"]],
    "temporal_edges": [["H", "H"], ["u", "u"]],
}


def _with(**changes):
    spec = json.loads(json.dumps(GOOD))
    for k, v in changes.items():
        if v is None:
            spec.pop(k)
        else:
            spec[k] = v
    return spec


@pytest.mark.parametrize(
    "spec, words",
    [
        (_with(nodes={"H": "human", "u": "chair"}), ["node 'u'", "unknown node type 'chair'"]),
        (_with(spatial_edges=[["H", "v"]]), ["spatial_edges[0]", "missing node 'v'"]),
        (_with(temporal_edges=[["H", "H"], ["x", "x"]]), ["temporal_edges[1]", "missing node 'x'"]),
        (_with(edge_features={"human-chair": 3}), ["edge_features", "'human-chair'", "no edge"]),
        (_with(edge_features={"human-object": 0}), ["edge_features['human-object']", "positive integer"]),
        (_with(edge_features={"human-object": "big"}), ["edge_features['human-object']", "positive integer"]),
        (_with(node_types={"human": {"features": 0, "output": 2}}, nodes={"H": "human"}, spatial_edges=[],
               temporal_edges=[]), ["node type 'human'", "'features'", "positive integer"]),
        (_with(node_types={"human": {"features": 4, "output": {"classes": 1}}}, nodes={"H": "human"},
               spatial_edges=[], temporal_edges=[]), ["'classes'", ">= 2"]),
        (_with(node_types={}), ["empty graph", "node_types"]),
        (_with(nodes={}, spatial_edges=[], temporal_edges=[]), ["empty graph", "nodes"]),
        (_with(nodes=None), ["missing required field 'nodes'"]),
        (_with(colour="red"), ["unknown field", "colour"]),
        (_with(spatial_edges=[["H", "H"]]), ["self loop"]),
        (_with(spatial_edges=[["H", "u"], ["u", "H"]]), ["spatial_edges[1]", "duplicate edge"]),
        (_with(spatial_edges=[["H", "u", "w"]]), ["spatial_edges[0]", "pair"]),
        (_with(node_types={"a-b": {"features": 1, "output": 1}}, nodes={"n": "a-b"}, spatial_edges=[],
               temporal_edges=[]), ["'a-b'", "may not contain"]),
    ],
)
def test_bad_graph_dict_names_the_problem(spec, words):
    with pytest.raises(STGraphError) as err:
        STGraph.from_dict(spec, source="g.json")
    msg = str(err.value)
    assert msg.startswith("g.json: ")
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"


def test_duplicate_node_is_rejected():
    # a JSON object cannot hold a duplicate key, so duplicates come from the Python constructor's pair list
    with pytest.raises(STGraphError, match="duplicate node 'u'"):
        STGraph([NodeType("object", 2, output=2)], [("u", "object"), ("u", "object")])


def test_duplicate_node_type_is_rejected():
    with pytest.raises(STGraphError, match="duplicate node type 'object'"):
        STGraph([NodeType("object", 2, output=2), NodeType("object", 3, output=3)], {"u": "object"})


def test_invalid_json_names_file_and_line(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{\n  "node_types": {},\n  "nodes": {"H": "human",}\n}\n')
    with pytest.raises(STGraphError) as err:
        STGraph.from_json(path)
    msg = str(err.value)
    assert str(path) in msg and "line 3" in msg and "invalid JSON" in msg


def test_missing_graph_file_is_named(tmp_path):
    with pytest.raises(STGraphError, match="no such graph file"):
        STGraph.from_json(tmp_path / "nope.json")


def test_sequence_shape_mismatch_names_the_field(human_object_graph):
    g = human_object_graph
    T = 3
    nodes = {t.name: np.zeros((T, len(g.nodes_of_type(t.name)), t.features), np.float32) for t in g.node_types}
    edges = {e.name: np.zeros((T, len(g.edges_of_type(e.name)), e.features), np.float32) for e in g.edge_types}
    edges["human-object"] = np.zeros((T, 2, 399), np.float32)  # one feature short of the declared 400
    nm, em = g.empty_masks()
    targets = {t.name: np.zeros((T, len(g.nodes_of_type(t.name))), np.int64) for t in g.node_types}
    with pytest.raises(STGraphError, match=r"edges\['human-object'\]: expected shape \(3, 2, 400\), got \(3, 2, 399\)"):
        STSequence(nodes, edges, nm, em, targets).check(g, source="video 7")


def test_stack_sequences_refuses_unequal_lengths(human_object_graph):
    from srnn_envs.synthetic import generate_coupled_sequences, synthetic_graph

    g = synthetic_graph(2)
    a = generate_coupled_sequences(g, 1, 5, seed=0)[0]
    b = generate_coupled_sequences(g, 1, 6, seed=0)[0]
    with pytest.raises(ValueError, match="different lengths"):
        stack_sequences([a, b])
    batch = stack_sequences([a, a.slice(0, 5)])
    assert batch["nodes"]["leaf"].shape == (5, 2, 2, 2)  # (T, B, N, F)
    assert batch["node_mask"]["leaf"].shape == (2, 2)  # (B, N)


# ---------------------------------------------------------------------- round trip
def test_json_round_trip(tmp_path, human_object_graph, examples_dir):
    path = tmp_path / "g.json"
    human_object_graph.to_json(path)
    again = STGraph.from_json(path)
    assert again == human_object_graph
    assert again.to_dict() == human_object_graph.to_dict()
    # the written file is the documented graph-file format, the example file is the same graph
    assert json.loads(path.read_text()) == human_object_graph.to_dict()
    original = json.loads((examples_dir / "human_object.json").read_text())
    assert STGraph.from_dict(original) == again


def test_every_shipped_graph_file_loads(examples_dir):
    files = sorted(examples_dir.glob("*.json"))
    assert files, f"no graph file in {examples_dir}"
    for f in files:
        g = STGraph.from_json(f)
        assert g.nodes and g.edge_types, f


def test_declared_edge_size_cannot_take_concatenation_features(human_object_graph):
    g = human_object_graph
    nodes = {t.name: np.zeros((2, len(g.nodes_of_type(t.name)), t.features), np.float32) for t in g.node_types}
    with pytest.raises(STGraphError, match="'human-object' declares 400 features, not the concatenation \\(810\\)"):
        g.default_edge_features(nodes)
