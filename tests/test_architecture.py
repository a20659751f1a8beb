"""Algorithm 1 (st-graph -> S-RNN architecture) and the layer stacks the model builds from it."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from srnn_envs.synthetic import synthetic_graph
from srnn_models.architecture import Architecture
from srnn_models.sizes import srnn_config
from srnn_models.srnn import LayerStack, SRNNConfig, StructuralRNN


def test_architecture_of_figure_3(human_object_graph):
    arch = Architecture.from_stgraph(human_object_graph)
    assert [n.name for n in arch.node_rnns] == ["human", "object"]
    assert [(e.name, e.kind, e.node_types) for e in arch.edge_rnns] == [
        ("human-object", "spatial", ("human", "object")),
        ("object-object", "spatial", ("object", "object")),
        ("human/temporal", "temporal", ("human", "human")),
        ("object/temporal", "temporal", ("object", "object")),
    ]
    human, obj = arch.node_rnns
    assert human.edge_rnns == ("human-object", "human/temporal")
    assert obj.edge_rnns == ("human-object", "object-object", "object/temporal")
    assert (human.input_size, human.output_size, human.classification) == (630, 10, True)
    assert (obj.input_size, obj.output_size, obj.nodes) == (180, 12, ("u", "w"))
    assert arch.node_types_fed_by("human-object") == ("human", "object")
    assert arch.edge_rnn("object/temporal").input_size == 40
    with pytest.raises(KeyError, match="no edgeRNN 'chair-human'"):
        arch.edge_rnn("chair-human")


def test_describe_draws_every_rnn_and_wire(human_object_graph):
    arch = Architecture.from_stgraph(human_object_graph)
    text = arch.describe()
    for e in arch.edge_rnns:
        assert f"[{e.name}]" in text
    for n in arch.node_rnns:
        assert f"({n.name})" in text
    for e, v in arch.wiring:
        assert f"[{e}] -> ({v})" in text
    assert "softmax(10)" in text and "softmax(12)" in text


def test_model_has_one_rnn_per_type_with_the_wired_input_sizes(human_object_graph):
    cfg = SRNNConfig(edge_layers=("lstm:8",), node_layers=("lstm:16",))
    model = StructuralRNN.from_stgraph(human_object_graph, cfg)
    assert len(model.edge_rnns) == 4 and len(model.node_rnns) == 2 and len(model.heads) == 2
    # the human nodeRNN reads its features + two edgeRNN outputs; the object one its features + three
    assert model.node_rnns[model._key("human")].layers[0].input_size == 630 + 2 * 8
    assert model.node_rnns[model._key("object")].layers[0].input_size == 180 + 3 * 8
    assert model.edge_rnns[model._key("human-object")].layers[0].input_size == 400
    assert model.heads[model._key("object")].out_features == 12


def test_paper_motion_stacks_are_fc_fc_lstm_and_lstm_fc_fc_fc_with_skips():
    g = synthetic_graph(2)
    model = StructuralRNN.from_stgraph(g, srnn_config("mocap", "paper"))
    edge = model.edge_rnns[model._key("hub-leaf")]
    assert [type(l) for l in edge.layers] == [nn.Linear, nn.Linear, nn.LSTM]
    assert [l.out_features if isinstance(l, nn.Linear) else l.hidden_size for l in edge.layers] == [256, 256, 512]
    node = model.node_rnns[model._key("leaf")]
    assert [type(l) for l in node.layers] == [nn.LSTM, nn.Linear, nn.Linear]
    in_size = node.layers[0].input_size  # 2 features + 3 edgeRNNs x 512
    assert in_size == 2 + 3 * 512
    # skip connections: every layer after the first also reads the stack input
    assert node.layers[1].in_features == 512 + in_size and node.layers[2].in_features == 256 + in_size
    assert model.heads[model._key("leaf")].in_features == 100  # the FC(out) head after FC(100)


def test_without_edge_rnns_summed_edge_features_feed_the_node_rnn(human_object_graph):
    model = StructuralRNN.from_stgraph(human_object_graph, srnn_config("graph", "tiny", use_edge_rnns=False))
    assert len(model.edge_rnns) == 0
    assert model.node_rnns[model._key("human")].layers[0].input_size == 630 + 400 + 160
    assert model.node_rnns[model._key("object")].layers[0].input_size == 180 + 400 + 200 + 40


def test_overrides_replace_one_stack_and_unknown_names_raise():
    g = synthetic_graph(2)
    cfg = srnn_config("graph", "tiny", edge_overrides={"hub/temporal": ("gru:5",)}, node_overrides={"hub": ("rnn:7", "fc:3")})
    model = StructuralRNN.from_stgraph(g, cfg)
    assert isinstance(model.edge_rnns[model._key("hub/temporal")].layers[0], nn.GRU)
    assert isinstance(model.edge_rnns[model._key("leaf/temporal")].layers[0], nn.LSTM)
    assert [type(l) for l in model.node_rnns[model._key("hub")].layers] == [nn.RNN, nn.Linear]
    with pytest.raises(KeyError, match="no edgeRNN 'hub-hub'"):
        StructuralRNN.from_stgraph(g, srnn_config("graph", "tiny", edge_overrides={"hub-hub": ("lstm:4",)}))
    with pytest.raises(KeyError, match="unknown nodeRNN 'tail'"):
        StructuralRNN.from_stgraph(g, srnn_config("graph", "tiny", node_overrides={"tail": ("lstm:4",)}))


def test_bad_layer_specs_and_residual_sizes_raise(human_object_graph):
    with pytest.raises(ValueError, match="layer 'conv:3' is not of the form"):
        LayerStack(4, ["conv:3"])
    with pytest.raises(ValueError, match="at least one layer"):
        LayerStack(4, [])
    # human: 630 features but 10 class outputs is fine (classification); a regression size mismatch is not
    StructuralRNN.from_stgraph(human_object_graph, srnn_config("graph", "tiny", residual=True))
    from srnn_envs.stgraph import NodeType, STGraph

    g = STGraph([NodeType("a", 3, output=2)], {"x": "a"}, temporal_edges=[("x", "x")])
    with pytest.raises(ValueError, match="residual output needs output size == feature size"):
        StructuralRNN.from_stgraph(g, srnn_config("graph", "tiny", residual=True))


def test_config_dict_round_trip_and_unknown_keys():
    cfg = srnn_config("mocap", "paper", residual=True, edge_overrides={"a-b": ("lstm:3",)})
    assert SRNNConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown key"):
        SRNNConfig.from_dict({"hidden": 3})


def test_layer_stack_state_round_trip():
    torch.manual_seed(0)
    stack = LayerStack(3, ["fc:4", "lstm:5", "gru:6"], skip=True)
    x = torch.randn(7, 2, 3)  # [T, M, F]
    y, state = stack(x)
    assert y.shape == (7, 2, 6) and state[0] is None and len(state) == 3
    y1, s1 = stack(x[:4])
    y2, _ = stack(x[4:], s1)
    torch.testing.assert_close(torch.cat([y1, y2]), y, atol=1e-6, rtol=0)
