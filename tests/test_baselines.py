"""Every motion predictor behind the one model interface: shapes, step == forward, zero-velocity exactness, the
torch edge features, the closed-loop (own-prediction) loss, checkpoint specs.

The graph is a small body-like st-graph (torso, two arms, two legs; the paper's edge types) built here, so these
tests need no task module."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from srnn_envs.stgraph import NodeType, STGraph
from srnn_models.baselines import (
    MODEL_NAMES,
    FrameRNN,
    FrameRNNConfig,
    ZeroVelocity,
    build_model,
    model_from_spec,
    model_spec,
)
from srnn_models.motion import EdgeFeatureBuilder, MotionWindows, closed_loop_loss, forecast
from srnn_models.srnn import LayerStack, StructuralRNN, to_batch
from srnn_models.train import TrainConfig, Trainer


def body_graph() -> STGraph:
    nodes = {"torso": "torso", "right_arm": "arm", "left_arm": "arm", "right_leg": "leg", "left_leg": "leg"}
    spatial = [("torso", "right_arm"), ("torso", "left_arm"), ("torso", "right_leg"), ("torso", "left_leg"),
               ("right_arm", "left_arm"), ("right_leg", "left_leg")]
    temporal = [(n, n) for n in nodes]
    return STGraph([NodeType("torso", 6, output=6), NodeType("arm", 4, output=4), NodeType("leg", 3, output=3)],
                   nodes, spatial, temporal)


GRAPH = body_graph()


def smooth_sequences(count: int, T: int, seed: int) -> list[dict[str, np.ndarray]]:
    """Coupled sinusoids per node: predictable, so a few training steps lower the loss."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        phase = rng.uniform(0, 2 * np.pi)
        seq = {}
        for t in GRAPH.node_types:
            n = len(GRAPH.nodes_of_type(t.name))
            f = rng.uniform(0.1, 0.3, size=(n, t.features))
            ph = rng.uniform(0, 2 * np.pi, size=(n, t.features))
            time = np.arange(T)[:, None, None]
            seq[t.name] = np.sin(f * time + ph + phase).astype(np.float32)
        out.append(seq)
    return out


def batch_from(seqs: list[dict[str, np.ndarray]], T: int) -> dict:
    windows = MotionWindows(GRAPH, seqs, length=T, batch_size=len(seqs))
    return to_batch(windows(np.random.default_rng(1), 0.0))


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_shapes_and_step_equals_forward(name: str) -> None:
    torch.manual_seed(0)
    model = build_model(name, GRAPH, size="tiny").eval()
    batch = batch_from(smooth_sequences(3, 12, 0), 8)
    with torch.no_grad():
        out, _ = model(batch)
        for t in GRAPH.node_types:
            n = len(GRAPH.nodes_of_type(t.name))
            assert out[t.name].shape == (8, 3, n, t.features)
        state = None
        for k in range(8):
            step = {"nodes": {t: v[k] for t, v in batch["nodes"].items()},
                    "edges": {e: v[k] for e, v in batch["edges"].items()},
                    "node_mask": batch["node_mask"], "edge_mask": batch["edge_mask"]}
            o, state = model.step(step, state)
            for t in out:
                torch.testing.assert_close(o[t], out[t][k], atol=1e-5, rtol=1e-5)


def test_zero_velocity_is_exactly_the_last_frame() -> None:
    model = build_model("zero-velocity", GRAPH)
    assert isinstance(model, ZeroVelocity) and model.num_parameters() == 0
    batch = batch_from(smooth_sequences(2, 10, 3), 6)
    out, _ = model(batch)
    for t, x in batch["nodes"].items():
        assert torch.equal(out[t], x)


def test_masked_node_gets_zero_output() -> None:
    torch.manual_seed(0)
    model = build_model("erd", GRAPH, size="tiny")
    batch = batch_from(smooth_sequences(2, 10, 3), 6)
    batch["node_mask"]["arm"][0, 1] = False
    out, _ = model(batch)
    assert torch.all(out["arm"][:, 0, 1] == 0)
    assert torch.any(out["arm"][:, 1, 1] != 0)


def test_paper_sizes() -> None:
    erd = build_model("erd", GRAPH)
    assert isinstance(erd, FrameRNN) and erd.config.layers == ("fc:500", "fc:500", "lstm:1000", "lstm:1000", "fc:500", "fc:100")
    assert build_model("lstm3lr", GRAPH).config.layers == ("lstm:1000",) * 3
    rgru = build_model("rgru", GRAPH)
    assert rgru.config.layers == ("gru:1024",) and rgru.config.residual
    srnn = build_model("srnn", GRAPH)
    assert isinstance(srnn, StructuralRNN) and srnn.config.edge_layers == ("fc:256", "fc:256", "lstm:512")
    noedge = build_model("srnn-noedge", GRAPH, size="tiny")
    assert not noedge.config.use_edge_rnns and len(noedge.edge_rnns) == 0


def test_presets_and_defaults_read_the_one_size_table() -> None:
    from srnn_models.sizes import FRAME_SIZES, SIZES, SRNN_SIZES, srnn_config
    from srnn_models.srnn import SRNNConfig

    for kind in ("erd", "lstm3lr", "rgru"):
        for size in SIZES:
            cfg = FrameRNNConfig.preset(kind, size)
            assert cfg.layers == FRAME_SIZES[kind][size] and cfg.kind == kind and cfg.residual == (kind == "rgru")
            assert build_model(kind, GRAPH, size=size).config == cfg
        assert getattr(FrameRNNConfig, kind)() == FrameRNNConfig.preset(kind)
    assert FrameRNNConfig().layers == FRAME_SIZES["lstm3lr"]["paper"]
    for size in SIZES:
        assert build_model("srnn", GRAPH, size=size).config == srnn_config("mocap", size)
    assert srnn_config("graph", "paper") == SRNNConfig()  # the defaults are the generic paper row, one source
    assert srnn_config("graph", "tiny", use_edge_rnns=False).use_edge_rnns is False
    assert not any(hasattr(SRNNConfig, name) for name in ("paper_motion", "paper_activity", "paper_driving"))
    default = SRNNConfig()
    assert (default.edge_layers, default.node_layers) == (SRNN_SIZES["graph"]["paper"]["edge_layers"],
                                                          SRNN_SIZES["graph"]["paper"]["node_layers"])
    with pytest.raises(ValueError, match="unknown size 'huge'"):
        build_model("erd", GRAPH, size="huge")


def test_residual_output_adds_the_input() -> None:
    torch.manual_seed(0)
    model = FrameRNN(GRAPH, FrameRNNConfig(layers=("gru:8",), residual=True))
    with torch.no_grad():
        model.head.weight.zero_()
        model.head.bias.zero_()
    batch = batch_from(smooth_sequences(2, 10, 3), 6)
    out, _ = model(batch)
    for t, x in batch["nodes"].items():
        torch.testing.assert_close(out[t], x)


@pytest.mark.parametrize("name, inputs", [("lstm3lr", "pose"), ("srnn", "velocity"), ("rgru", "both")])
def test_hidden_state_carries_information_and_reset_clears_it(name: str, inputs: str) -> None:
    # with velocity inputs the state also holds the previous frame: a reset slot's next difference is 0 again
    torch.manual_seed(0)
    model = build_model(name, GRAPH, size="tiny", inputs=inputs).eval()
    batch = batch_from(smooth_sequences(2, 10, 3), 6)
    with torch.no_grad():
        _, state = model({k: {t: v[:3] for t, v in d.items()} if k in ("nodes", "edges") else d for k, d in batch.items()})
        last = {k: {t: v[3:4] for t, v in d.items()} if k in ("nodes", "edges") else d for k, d in batch.items()}
        with_state, _ = model(last, state)
        fresh, _ = model(last, None)
        assert not torch.allclose(with_state["torso"], fresh["torso"])
        cleared = model.reset_state(state, torch.tensor([False, True]))
        out, _ = model(last, cleared)
        torch.testing.assert_close(out["torso"][:, 0], fresh["torso"][:, 0])
        torch.testing.assert_close(out["torso"][:, 1], with_state["torso"][:, 1])


def test_edge_feature_builder_matches_numpy() -> None:
    rng = np.random.default_rng(0)
    nodes = {t.name: rng.normal(size=(5, 2, len(GRAPH.nodes_of_type(t.name)), t.features)).astype(np.float32) for t in GRAPH.node_types}
    prev = {k: rng.normal(size=v.shape).astype(np.float32) for k, v in nodes.items()}
    builder = EdgeFeatureBuilder(GRAPH)
    for p in (None, prev):
        ref = GRAPH.default_edge_features(nodes, p)
        got = builder({k: torch.from_numpy(v) for k, v in nodes.items()},
                      None if p is None else {k: torch.from_numpy(v) for k, v in p.items()})
        assert set(got) == set(ref)
        for k in ref:
            np.testing.assert_array_equal(got[k].numpy(), ref[k])


def test_forecast_feeds_predictions_back_with_their_edges() -> None:
    torch.manual_seed(0)
    model = build_model("srnn", GRAPH, size="tiny").eval()
    batch = batch_from(smooth_sequences(2, 20, 3), 12)
    seed = {t: v[:5] for t, v in batch["nodes"].items()}
    with torch.no_grad():
        _, preds, _ = forecast(model, seed, batch["node_mask"], 4)
        # reference: step by step, building numpy edge features from the fed-back frames
        state = None
        prev = None
        frames = [{t: v[k].numpy() for t, v in seed.items()} for k in range(5)]
        outs = []
        for k in range(8):
            cur = frames[k] if k < 5 else {t: outs[-1][t].numpy() for t in outs[-1]}
            if k >= 5:
                frames.append(cur)
            e = GRAPH.default_edge_features({t: v[None] for t, v in cur.items()},
                                            None if prev is None else {t: v[None] for t, v in prev.items()})
            step = {"nodes": {t: torch.from_numpy(v) for t, v in cur.items()},
                    "edges": {n: torch.from_numpy(v[0]) for n, v in e.items()},
                    "node_mask": batch["node_mask"], "edge_mask": batch["edge_mask"]}
            o, state = model.step(step, state)
            outs.append(o)
            prev = cur
    for h in range(4):
        for t in preds:
            torch.testing.assert_close(preds[t][h], outs[4 + h][t], atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("name", ["rgru", "srnn"])
def test_closed_loop_loss_runs_and_decreases(name: str) -> None:
    torch.manual_seed(0)
    model = build_model(name, GRAPH, size="tiny", residual=True)
    seed, horizon = 6, 5
    windows = MotionWindows(GRAPH, smooth_sequences(8, 40, 0), length=seed + horizon - 1, batch_size=8)
    cfg = TrainConfig(iterations=25, batch_size=8, optimizer="adam", lr=1e-2, bptt=0, progress=False, seed=0)
    history = Trainer(model, cfg, windows, loss_fn=closed_loop_loss(GRAPH, seed)).fit()
    first = np.mean([h["train_loss"] for h in history[:3]])
    last = np.mean([h["train_loss"] for h in history[-3:]])
    assert "closed_loss" in history[0]
    assert last < 0.7 * first, (first, last)


def test_closed_loop_loss_rejects_a_window_without_horizon() -> None:
    model = build_model("rgru", GRAPH, size="tiny")
    batch = batch_from(smooth_sequences(2, 10, 3), 4)
    with pytest.raises(ValueError, match="seed steps"):
        closed_loop_loss(GRAPH, seed=4)(model, batch, None)


@pytest.mark.parametrize("name, inputs", [(n, "pose") for n in MODEL_NAMES] + [("srnn", "both"), ("rgru", "velocity")])
def test_model_spec_round_trip(name: str, inputs: str) -> None:
    torch.manual_seed(0)
    model = build_model(name, GRAPH, size="tiny", residual=(name != "zero-velocity"), inputs=inputs)
    assert model_spec(model)["config"].get("inputs", "pose") == inputs
    rebuilt = model_from_spec(model_spec(model))
    rebuilt.load_state_dict(model.state_dict())
    batch = batch_from(smooth_sequences(2, 10, 3), 4)
    with torch.no_grad():
        a, _ = model.eval()(batch)
        b, _ = rebuilt.eval()(batch)
    for t in a:
        torch.testing.assert_close(a[t], b[t])


def test_bad_names_and_specs_raise() -> None:
    with pytest.raises(ValueError, match="unknown model"):
        build_model("gpt", GRAPH)
    with pytest.raises(ValueError, match="unknown size"):
        build_model("erd", GRAPH, size="huge")
    with pytest.raises(ValueError, match="missing field"):
        model_from_spec({"class": "FrameRNN"})
    with pytest.raises(ValueError, match="unknown key"):
        FrameRNNConfig.from_dict({"layers": ["gru:4"], "colour": 1})
    with pytest.raises(ValueError, match="not of the form"):
        FrameRNNConfig(layers=("conv:3",))


def test_windows_reject_short_sequences() -> None:
    with pytest.raises(ValueError, match="needs 11"):
        MotionWindows(GRAPH, smooth_sequences(1, 10, 0), length=10, batch_size=2)


def test_windows_groups_are_drawn_equally_often() -> None:
    # one long sequence (group a) against two short ones (group b): by windows a dominates, balanced ~half each
    seqs = smooth_sequences(1, 400, 0) + smooth_sequences(2, 30, 1)
    plain = MotionWindows(GRAPH, seqs, length=9, batch_size=4)
    balanced = MotionWindows(GRAPH, seqs, length=9, batch_size=4, groups=["a", "b", "b"])
    assert plain.weights[0] > 0.9
    np.testing.assert_allclose(balanced.weights, [0.5, 0.25, 0.25])
    draws = np.random.default_rng(0).choice(3, size=4000, p=balanced.weights)
    assert abs(np.mean(draws == 0) - 0.5) < 0.03
    with pytest.raises(ValueError, match="2 group labels for 3 sequences"):
        MotionWindows(GRAPH, seqs, length=9, batch_size=4, groups=["a", "b"])


def test_every_predictor_shares_the_graph_model_base() -> None:
    from srnn_models.base import GraphModel

    batch = batch_from(smooth_sequences(2, 10, 3), 4)
    for name in MODEL_NAMES:
        torch.manual_seed(0)
        model = build_model(name, GRAPH, size="tiny").eval()
        assert isinstance(model, GraphModel), name
        assert model.num_parameters() == sum(p.numel() for p in model.parameters())
        assert model.reset_state(None, torch.tensor([True, False])) is None
        with torch.no_grad():
            _, state = model(batch)
        cleared = model.reset_state(state, torch.tensor([True, False]))
        assert set(cleared) == set(state), name
        for key, layers in cleared.items():
            for s in layers:
                for x in (s if isinstance(s, tuple) else (s,)):
                    if x is not None:
                        rows = model.state_rows(key, torch.tensor([1.0, 0.0]))
                        assert x.shape[1] == rows.shape[0] and torch.all(x[:, rows == 0] == 0), (name, key)


def test_erd_and_lstm3lr_are_the_authors_dense_multilayer_lstm() -> None:
    """RNNexp builds ERD and LSTM-3LR with multilayerLSTM(skip_input=True, skip_output=True): every LSTM after the
    first also reads the run's input, and the layer above reads all the LSTMs' outputs concatenated."""
    lstm3 = build_model("lstm3lr", GRAPH, size="tiny")  # lstm:24 x 3 on the 6 + 2*4 + 2*3 = 20 frame features
    assert lstm3.config.dense and not build_model("rgru", GRAPH, size="tiny").config.dense
    assert [layer.input_size for layer in lstm3.stack.layers] == [20, 24 + 20, 24 + 20]
    assert lstm3.head.in_features == 3 * 24
    erd = FrameRNN(GRAPH, FrameRNNConfig(layers=("fc:8", "lstm:6", "lstm:5", "fc:4"), kind="erd", dense=True))
    assert [getattr(m, "input_size", getattr(m, "in_features", None)) for m in erd.stack.layers] == [20, 8, 6 + 8, 6 + 5]
    # the head's view of the first LSTM is direct: cutting the second LSTM off leaves the first one's output in place
    x = torch.randn(5, 2, 20)
    h, _ = lstm3.stack(x)
    first, _ = lstm3.stack.layers[0](x)
    torch.testing.assert_close(h[..., :24], first)
    # a checkpoint written before the field rebuilds the plain stack it was trained as
    old = {k: v for k, v in lstm3.config.to_dict().items() if k != "dense"}
    assert not FrameRNNConfig.from_dict(old).dense
    with pytest.raises(ValueError, match="exclusive"):
        LayerStack(4, ("lstm:3", "lstm:3"), skip=True, dense_runs=True)


def test_noise_curriculum_perturbs_about_half_of_the_frames_whole() -> None:
    """The authors' addNoise: each input frame (step, window) gets Gaussian noise on every feature of every node
    with probability 1/2; the other frames and all targets stay clean."""
    seqs = smooth_sequences(4, 60, 5)
    clean = MotionWindows(GRAPH, seqs, length=50, batch_size=64)(np.random.default_rng(3), 0.0)
    noisy = MotionWindows(GRAPH, seqs, length=50, batch_size=64)(np.random.default_rng(3), 0.5)
    changed = {t: np.abs(noisy["nodes"][t] - clean["nodes"][t]) > 0 for t in clean["nodes"]}  # [T, B, N, F]
    frame_hit = [c.any(axis=(2, 3)) for c in changed.values()]
    for c, hit in zip(changed.values(), frame_hit):
        np.testing.assert_array_equal(hit, frame_hit[0])  # one draw per frame for every node type
        np.testing.assert_array_equal(c.all(axis=(2, 3)), hit)  # a perturbed frame is perturbed everywhere
    assert 0.4 < frame_hit[0].mean() < 0.6
    for t in clean["targets"]:
        np.testing.assert_array_equal(noisy["targets"][t], clean["targets"][t])
    every = MotionWindows(GRAPH, seqs, length=50, batch_size=64, noise_fraction=1.0)(np.random.default_rng(3), 0.5)
    assert all((np.abs(every["nodes"][t] - clean["nodes"][t]) > 0).all() for t in clean["nodes"])
    with pytest.raises(ValueError, match="noise_fraction"):
        MotionWindows(GRAPH, seqs, length=50, batch_size=4, noise_fraction=0.0)


# ---------------------------------------------------------------------------------------------- inputs (velocity)
def _shifted(batch: dict, offsets: dict) -> dict:
    """``batch`` with ``offsets[type]`` (F,) added to every frame of every node, edges rebuilt from the new nodes."""
    nodes = {t: v + offsets[t] for t, v in batch["nodes"].items()}
    return {**batch, "nodes": nodes, "edges": EdgeFeatureBuilder(GRAPH)(nodes)}


def _steps(model, batch: dict, T: int, state=None) -> list[dict]:
    outs = []
    for k in range(T):
        step = {"nodes": {t: v[k] for t, v in batch["nodes"].items()},
                "edges": {e: v[k] for e, v in batch["edges"].items()},
                "node_mask": batch["node_mask"], "edge_mask": batch["edge_mask"]}
        o, state = model.step(step, state)
        outs.append(o)
    return outs


def test_input_differences_are_zero_first_then_frame_changes_streamed() -> None:
    from srnn_models.srnn import input_differences

    x = torch.randn(5, 3, 2, 4)
    (d,), state = input_differences([x], None)
    assert d.shape == x.shape and torch.equal(d[0], torch.zeros_like(d[0]))
    torch.testing.assert_close(d[1:], x[1:] - x[:-1])
    # in two calls, the state carries the last frame across; a reset slot (seen 0) starts again at 0
    (a,), s = input_differences([x[:2]], None)
    (b,), _ = input_differences([x[2:]], s)
    torch.testing.assert_close(torch.cat([a, b]), d)
    s[-1] = s[-1] * torch.tensor([1.0, 0.0, 1.0])[None, :, None]
    (c,), _ = input_differences([x[2:]], s)
    torch.testing.assert_close(c[:, [0, 2]], d[2:, [0, 2]])
    assert torch.equal(c[0, 1], torch.zeros_like(c[0, 1])) and torch.equal(c[1:, 1], d[3:, 1])


@pytest.mark.parametrize("name", ["srnn", "srnn-noedge", "rgru", "lstm3lr"])
@pytest.mark.parametrize("inputs", ["velocity", "both"])
def test_velocity_inputs_shapes_and_step_equals_forward(name: str, inputs: str) -> None:
    torch.manual_seed(0)
    model = build_model(name, GRAPH, size="tiny", residual=True, inputs=inputs).eval()
    pose = build_model(name, GRAPH, size="tiny", residual=True)
    wider = model.num_parameters() > pose.num_parameters()
    assert wider == (inputs == "both")  # both: the stacks read [features, differences]
    batch = batch_from(smooth_sequences(3, 12, 0), 8)
    with torch.no_grad():
        out, state = model(batch)
        steps = _steps(model, batch, 8)
        half = {k: {t: v[:3] for t, v in d.items()} if k in ("nodes", "edges") else d for k, d in batch.items()}
        rest = {k: {t: v[3:] for t, v in d.items()} if k in ("nodes", "edges") else d for k, d in batch.items()}
        a, s = model(half)
        b, _ = model(rest, s)
    assert "inputs" in state
    for t in GRAPH.node_types:
        assert out[t.name].shape == (8, 3, len(GRAPH.nodes_of_type(t.name)), t.features)
        torch.testing.assert_close(torch.stack([o[t.name] for o in steps]), out[t.name], atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(torch.cat([a[t.name], b[t.name]]), out[t.name], atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("name", ["srnn", "rgru"])
def test_velocity_inputs_read_only_the_frame_changes(name: str) -> None:
    """A constant offset added to every frame leaves a velocity model's predicted change as it is (the residual
    output moves by the offset exactly), while the pose and both models see it."""
    batch = batch_from(smooth_sequences(2, 12, 4), 8)
    offsets = {t.name: torch.linspace(-1.5, 2.0, t.features) for t in GRAPH.node_types}
    moved = _shifted(batch, offsets)
    for inputs in ("velocity", "pose", "both"):
        torch.manual_seed(0)
        model = build_model(name, GRAPH, size="tiny", residual=True, inputs=inputs).eval()
        with torch.no_grad():
            a, _ = model(batch)
            b, _ = model(moved)
        change_a = {t: a[t] - batch["nodes"][t] for t in a}
        change_b = {t: b[t] - moved["nodes"][t] for t in b}
        same = all(torch.allclose(change_a[t], change_b[t], atol=1e-5) for t in a)
        assert same == (inputs == "velocity"), inputs


@pytest.mark.parametrize("name", ["srnn", "rgru"])
def test_inputs_default_to_pose_also_in_a_spec_from_before_the_option(name: str) -> None:
    # (test_model_spec_round_trip rebuilds velocity and both models) a spec without "inputs" is a pose model, as
    # every default one; a pose model's state has no inputs entry
    spec = model_spec(build_model(name, GRAPH, size="tiny", residual=True, inputs="both"))
    batch = batch_from(smooth_sequences(2, 10, 3), 4)
    old = {**spec, "config": {k: v for k, v in spec["config"].items() if k != "inputs"}}
    assert model_from_spec(old).config.inputs == "pose" == build_model(name, GRAPH, size="tiny").config.inputs
    with torch.no_grad():
        _, state = build_model(name, GRAPH, size="tiny").eval()(batch)
    assert "inputs" not in state


def test_bad_inputs_raise() -> None:
    from srnn_models.srnn import SRNNConfig

    with pytest.raises(ValueError, match="inputs must be one of"):
        build_model("srnn", GRAPH, size="tiny", inputs="acceleration")
    with pytest.raises(ValueError, match="inputs must be one of"):
        SRNNConfig.from_dict({"inputs": "speed"})
    with pytest.raises(ValueError, match="inputs must be one of"):
        FrameRNNConfig(layers=("gru:4",), inputs="speed")
    with pytest.raises(ValueError, match="zero-velocity reads the pose only"):
        build_model("zero-velocity", GRAPH, inputs="velocity")
