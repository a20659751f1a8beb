"""The shipped example graphs: examples/graphs/h36m.json is the motion st-graph of the real normalised H3.6M data."""

from __future__ import annotations

import json

import pytest

from srnn_envs.mocap.data import ACTIONS, NormStats, available_h36m, h36m_path, read_h36m_file
from srnn_envs.mocap.graph import CONSTANT_COLUMNS, mocap_graph
from srnn_envs.mocap.protocol import TRAIN_SUBJECTS
from srnn_envs.stgraph import STGraph
from srnn_models.cli import main


def test_h36m_graph_file_is_the_motion_graph(examples_dir):
    g = STGraph.from_json(examples_dir / "h36m.json")
    assert tuple(g.node_type_names) == ("torso", "arm", "leg")
    assert dict(g.nodes) == {
        "torso": "torso", "right_arm": "arm", "left_arm": "arm", "right_leg": "leg", "left_leg": "leg",
    }
    # 18 + 2 * 10 + 2 * 8 = 54: the normalised data's kept dimensions
    sizes = {t.name: t.features for t in g.node_types}
    assert sizes == {"torso": 18, "arm": 10, "leg": 8}
    assert sizes["torso"] + 2 * sizes["arm"] + 2 * sizes["leg"] == 99 - len(CONSTANT_COLUMNS) == 54
    assert all(t.output_size == t.features and not t.is_classification for t in g.node_types)
    assert {e.name: (e.kind, e.features) for e in g.edge_types} == {
        "arm-torso": ("spatial", 28), "leg-torso": ("spatial", 26), "arm-arm": ("spatial", 20),
        "leg-leg": ("spatial", 16), "torso/temporal": ("temporal", 36), "arm/temporal": ("temporal", 20),
        "leg/temporal": ("temporal", 16),
    }


def test_h36m_architecture_json_has_3_node_rnns_and_7_edge_rnns(capsys, examples_dir):
    assert main(["architecture", str(examples_dir / "h36m.json"), "--json"]) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [n["node_type"] for n in last["node_rnns"]] == ["torso", "arm", "leg"]
    assert len(last["edge_rnns"]) == 7
    assert sorted(e["kind"] for e in last["edge_rnns"]) == ["spatial"] * 4 + ["temporal"] * 3
    # every nodeRNN is fed by three edgeRNNs: two spatial (or one for the torso's two limb types) and its temporal one
    fed = {v: sorted(e for e, w in last["wiring"] if w == v) for v in ("torso", "arm", "leg")}
    assert fed == {
        "torso": ["arm-torso", "leg-torso", "torso/temporal"],
        "arm": ["arm-arm", "arm-torso", "arm/temporal"],
        "leg": ["leg-leg", "leg-torso", "leg/temporal"],
    }


@pytest.mark.realdata
def test_h36m_graph_file_matches_stats_fitted_on_real_data(examples_dir, real_data_root):
    root = real_data_root("SRNN_H36M_ROOT", "h36m")
    present, _ = available_h36m(root, TRAIN_SUBJECTS, ACTIONS)
    if not present:
        pytest.skip(f"{root}: no training-subject file of the exp-map distribution")
    stats = NormStats.fit([read_h36m_file(h36m_path(root, *key)) for key in present])
    # the dropped dimensions of the real data are exactly the columns outside the five body-part nodes
    assert stats.size == 54
    assert tuple(stats.dims_to_ignore.tolist()) == CONSTANT_COLUMNS
    assert STGraph.from_json(examples_dir / "h36m.json").to_dict() == mocap_graph(stats).to_dict()
