"""`srnn architecture FILE [--json]`, run in-process through srnn_models.cli.main."""

from __future__ import annotations

import json

from srnn_envs.stgraph import STGraph
from srnn_models.cli import main
from srnn_models.srnn import SRNNConfig, StructuralRNN


def test_architecture_json_last_line_has_the_documented_keys(capsys, examples_dir):
    path = examples_dir / "human_object.json"
    assert main(["architecture", str(path), "--json"]) == 0
    out = capsys.readouterr().out
    last = json.loads(out.strip().splitlines()[-1])
    assert set(last) == {"node_rnns", "edge_rnns", "wiring", "parameters"}
    assert last["node_rnns"] == [{"name": "human", "node_type": "human"}, {"name": "object", "node_type": "object"}]
    assert {e["name"]: (e["kind"], e["node_types"]) for e in last["edge_rnns"]} == {
        "human-object": ("spatial", ["human", "object"]),
        "object-object": ("spatial", ["object", "object"]),
        "human/temporal": ("temporal", ["human", "human"]),
        "object/temporal": ("temporal", ["object", "object"]),
    }
    assert sorted(map(tuple, last["wiring"])) == sorted([
        ("human-object", "human"), ("human-object", "object"), ("object-object", "object"),
        ("human/temporal", "human"), ("object/temporal", "object"),
    ])
    # parameters counts the model built with default sizes
    graph = STGraph.from_json(path)
    assert last["parameters"] == StructuralRNN.from_stgraph(graph, SRNNConfig()).num_parameters()
    # the text drawing comes first
    assert "edgeRNNs (one per semantic edge type)" in out and "[human-object] -> (object)" in out


def test_architecture_without_json_prints_only_text(capsys, examples_dir):
    assert main(["architecture", str(examples_dir / "human_object.json")]) == 0
    out = capsys.readouterr().out
    assert not out.strip().splitlines()[-1].startswith("{")
    assert "nodeRNNs (one per semantic node type)" in out


def test_every_shipped_graph_prints_consistent_json(capsys, examples_dir):
    for path in sorted(examples_dir.glob("*.json")):
        assert main(["architecture", str(path), "--json"]) == 0, path
        last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        names = {e["name"] for e in last["edge_rnns"]}
        nodes = {n["name"] for n in last["node_rnns"]}
        assert all(e in names and v in nodes for e, v in last["wiring"]), path
        assert last["parameters"] > 0


def test_bad_graph_file_exits_2_naming_file_and_problem(capsys, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"node_types": {"human": {"features": 3, "output": 2}}, "nodes": {"H": "robot"}}))
    assert main(["architecture", str(bad), "--json"]) == 2
    captured = capsys.readouterr()
    assert str(bad) in captured.err and "unknown node type 'robot'" in captured.err
    assert captured.out == ""
