"""The paper's two S-RNN insights on tiny models: swap_node_rnn (hybrid motion) and the nodeRNN memory cells
(srnn_models/hybrid.py, srnn_models/cells.py, `srnn hybrid|cells --task mocap`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from srnn_envs.mocap.env import MocapForecastTask  # noqa: E402
from srnn_envs.batches import batch_sequences
from srnn_models import swap_node_rnn  # noqa: E402
from srnn_models.baselines import build_model  # noqa: E402
from srnn_models.cells import lstm_cell_states, rank_cells  # noqa: E402
from srnn_models.hybrid import swapped_modules  # noqa: E402
from srnn_models.srnn import to_batch  # noqa: E402


@pytest.fixture(scope="module")
def legs_task():
    return MocapForecastTask(actions=["walking"], skeleton="h36m_legs", seed_frames=10, horizon=10, synthetic_frames=600)


def sequences(task, k: int):
    """k st-graph sequences of 60 frames of the task's ground truth."""
    from srnn_envs.mocap.graph import frames_to_sequence

    return [frames_to_sequence(task.graph, task.stats, task.ground_truth[i, :60], skeleton=task.skeleton) for i in range(k)]


def tiny(graph, seed):
    torch.manual_seed(seed)
    return build_model("srnn", graph, size="tiny").eval()


def test_swap_takes_the_donors_node_rnn_and_only_its_own_edge_rnns(legs_task):
    g = legs_task.graph
    a, b = tiny(g, 0), tiny(g, 1)
    h = swap_node_rnn(a, b, "left_leg")
    names = swapped_modules(a, "left_leg")
    assert names == ["node_rnns.left_leg", "heads.left_leg", "edge_rnns.left_leg__temporal"]
    pa, pb, ph = (dict(m.named_parameters()) for m in (a, b, h))
    for k, v in ph.items():
        donor = any(k.startswith(n + ".") for n in names)
        assert torch.equal(v, pb[k] if donor else pa[k]), k
    assert any(k.startswith("edge_rnns.left_leg_to_right_leg") or k.startswith("edge_rnns.left_leg_to_torso") for k in ph)  # shared: kept from a
    # the inputs are untouched and the result is a new model
    assert h is not a and not torch.equal(dict(a.named_parameters())["heads.left_leg.weight"], ph["heads.left_leg.weight"])
    batch = to_batch(batch_sequences(sequences(legs_task, 1), pad=False))
    with torch.no_grad():
        ya, yh = a(batch)[0], h(batch)[0]
    assert not torch.allclose(ya["left_leg"], yh["left_leg"])  # the donor's leg moves differently
    # the torso's nodeRNN is a's, but it reads the leg through the edgeRNN it shares: only the first step is equal
    assert torch.equal(ya["torso"][0], yh["torso"][0])


def test_swap_needs_the_same_skeleton_and_sizes(legs_task):
    g = legs_task.graph
    a = tiny(g, 0)
    plain = MocapForecastTask(actions=["walking"], seed_frames=10, horizon=10, synthetic_frames=600).graph
    with pytest.raises(ValueError, match="different st-graphs \\(skeletons\\)"):
        swap_node_rnn(a, tiny(plain, 1), "arm")
    torch.manual_seed(0)
    with pytest.raises(ValueError, match="different sizes or options"):
        swap_node_rnn(a, build_model("srnn", g, size="small"), "left_leg")
    with pytest.raises(KeyError, match="no node type 'leg'.*left_leg"):
        swap_node_rnn(a, tiny(g, 1), "leg")
    with pytest.raises(TypeError, match="only a StructuralRNN"):
        swap_node_rnn(a, build_model("erd", g, size="tiny"), "left_leg")


def test_cell_states_are_the_lstm_cells_step_by_step(legs_task):
    g = legs_task.graph
    m = tiny(g, 0)
    batch = to_batch(batch_sequences(sequences(legs_task, 2), pad=False))
    c = lstm_cell_states(m, batch, "arm")  # (T, B, N=2, H=32)
    T = batch["nodes"]["arm"].shape[0]
    assert c.shape == (T, 2, 2, 32)
    with torch.no_grad():
        _, state = m(batch)  # the whole sequence at once: the last step's cells
    last = state["node:arm"][0][1][0].reshape(2, 2, -1).numpy()
    np.testing.assert_allclose(c[-1], last, rtol=1e-5, atol=1e-6)
    with pytest.raises(KeyError, match="no node type"):
        lstm_cell_states(m, batch, "tail")


def test_rank_cells_puts_the_following_cell_first():
    rng = np.random.default_rng(0)
    q = np.sin(np.linspace(0, 12, 300))
    cells = rng.normal(size=(300, 5))
    cells[:, 3] = -2.0 * q + 0.1 * rng.normal(size=300)  # follows the quantity (anti-correlated)
    cells[:, 1] = 7.0  # never changes
    order, r = rank_cells(cells, q)
    assert order[0] == 3 and r[3] < -0.99 and r[1] == 0.0 and np.all(np.abs(r) <= 1)
    with pytest.raises(ValueError, match="must be \\(M, H\\)"):
        rank_cells(cells[:10], q)


@pytest.fixture(scope="module")
def two_checkpoints(tmp_path_factory):
    from srnn_models.cli import main

    tmp = tmp_path_factory.mktemp("hyb")
    out = {}
    for name, seed in (("a", 0), ("b", 1)):
        args = ["train", "--task", "mocap", "--synthetic", "--skeleton", "h36m_legs", "--actions", "walking",
                "--preset", "tiny", "--iterations", "2", "--validate-every", "0", "--no-progress", "--seed", str(seed),
                "--out", str(tmp / name)]
        assert main(args) == 0
        out[name] = tmp / name / "checkpoint.pt"
    return out


def test_hybrid_cli_plays_the_swapped_model(two_checkpoints, tmp_path, capsys):
    from srnn_models.cli import main

    ck = two_checkpoints
    args = ["hybrid", "--task", "mocap", "--synthetic", "--base", str(ck["a"]), "--donor", str(ck["b"]),
            "--node-type", "left_leg", "--seed-frames", "10", "--horizon", "10", "--out", str(tmp_path), "--json"]
    assert main(args) == 0
    out = capsys.readouterr().out
    res = json.loads(out.strip().splitlines()[-1])
    assert set(res["errors"]) == {"base", "donor", "hybrid"} and res["node_type"] == "left_leg"
    e = {n: res["errors"][n]["walking"]["80"] for n in res["errors"]}
    assert len({round(v, 6) for v in e.values()}) == 3  # three different forecasts
    assert all(Path(p).stat().st_size > 1000 for p in res["gifs"]) and len(res["gifs"]) == 2
    # a node type that is not its own nodeRNN in that skeleton
    assert main([a if a != "left_leg" else "leg" for a in args]) == 2
    assert "no node type 'leg'" in capsys.readouterr().err


def test_cells_cli_ranks_the_cells_and_draws_them(two_checkpoints, tmp_path, capsys):
    from srnn_models.cli import main

    base = ["cells", "--task", "mocap", "--synthetic", "--checkpoint", str(two_checkpoints["a"]),
            "--seed-frames", "10", "--horizon", "20", "--out", str(tmp_path)]
    assert main([*base, "--node-type", "left_leg"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["quantity"] == "angular-velocity:left_up_leg" and res["node"] == "left_leg" and len(res["r"]) == 32
    top = [c["r"] for c in res["top"]]
    assert top == sorted(top, key=abs, reverse=True) and abs(top[0]) == max(abs(x) for x in res["r"])
    assert Path(res["png"]).stat().st_size > 1000 and res["windows"] == 32 and res["steps"] == 29
    assert main([*base, "--node-type", "arm", "--quantity", "distance:right_hand,head"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["node"] == "right_arm" and res["axis"] is None
    assert main([*base, "--node-type", "arm", "--quantity", "distance:left_up_leg,head"]) == 2
    assert "belongs to node left_leg" in capsys.readouterr().err
    assert main([*base, "--node-type", "arm", "--quantity", "speed:elbow"]) == 2
    assert "no joint 'elbow'" in capsys.readouterr().err


from pathlib import Path  # noqa: E402
