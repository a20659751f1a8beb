"""The Euler-branch guard (srnn_envs.mocap.guard, srnn_models.motion): which joints it holds, and where it plugs in."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from srnn_envs.mocap.data import NormStats
from srnn_envs.mocap.graph import mocap_graph, split_nodes
from srnn_envs.mocap.metrics import expmap_to_euler
from srnn_envs.mocap.guard import BranchGuard
from srnn_models.motion import BranchGuardPredictor


def _stats() -> NormStats:
    from srnn_envs.mocap.synthetic import synthetic_h36m

    stats = NormStats.fit(list(synthetic_h36m(["S1"], ["walking"], seed=0).values()))
    assert {6, 7, 8, 12}.issubset(stats.dims_to_use.tolist())  # the columns the cases below move
    return stats


def _crossing_pair():
    """A reference frame with joint 2 (columns 6-8) turned pi - 0.01 about x, and a forecast that turns it 0.02
    further (across the Euler branch: E1 goes from about +3.13 to about -3.13) and moves column 12 a little."""
    ref = np.zeros(99)
    ref[6:9] = [np.pi - 0.01, 0.0, 0.0]
    ref[12] = 0.2
    pred = ref.copy()
    pred[6] = np.pi + 0.01
    pred[12] = 0.25
    return pred, ref


def test_a_joint_that_crosses_the_branch_keeps_the_reference_values() -> None:
    stats = _stats()
    pred, ref = _crossing_pair()
    e = expmap_to_euler(np.stack([pred, ref]))
    assert abs(e[0, 6] - e[1, 6]) > 6.0  # the metric's view: a 2 pi jump for a 0.02 rad turn
    guard = BranchGuard(stats)
    out = stats.unnormalize(guard(stats.normalize(pred), stats.normalize(ref)))
    np.testing.assert_allclose(out[6:9], ref[6:9], atol=1e-12)  # held
    assert out[12] == pytest.approx(0.25)  # another joint moves as forecast
    assert guard.held == 1 and guard.frames == 1
    # the metric's difference to a truth that stayed on the reference's branch: small held, about 2 pi forecast
    truth = ref.copy()
    truth[6] = np.pi - 0.005
    gap = lambda x: np.abs(expmap_to_euler(x)[6:9] - expmap_to_euler(truth)[6:9]).sum()
    assert gap(out) < 0.1 < 6.0 < gap(pred)


def test_small_moves_and_ignored_columns_pass_unchanged() -> None:
    stats = _stats()
    rng = np.random.default_rng(1)
    ref = rng.normal(scale=0.3, size=(5, 99))
    pred = ref + rng.normal(scale=0.01, size=ref.shape)
    pred[:, 3:6] = ref[:, 3:6] + [np.pi, 0.0, 0.0]  # the root rotation (ignored by the metric) may do anything
    guard = BranchGuard(stats)
    p = stats.normalize(pred)
    np.testing.assert_array_equal(guard(p, stats.normalize(ref)), p)
    assert guard.held == 0 and guard.frames == 5


def test_bad_arguments_are_clear_errors() -> None:
    stats = _stats()
    with pytest.raises(ValueError, match="positive number of radians"):
        BranchGuard(stats, jump=0.0)
    with pytest.raises(ValueError, match=r"\(\.\.\., 54\) arrays of one shape"):
        BranchGuard(stats)(np.zeros((2, 54)), np.zeros((3, 54)))


def test_node_layout_and_forecast_feedback_hold_the_same_joint() -> None:
    from srnn_models.baselines import build_model
    from srnn_models.motion import forecast

    stats = _stats()
    graph = mocap_graph(stats)
    pred, ref = _crossing_pair()
    guard = BranchGuard(stats)
    pn = {t: v.astype(np.float32) for t, v in split_nodes(stats.normalize(pred)[None], stats, graph).items()}
    rn = {t: v.astype(np.float32) for t, v in split_nodes(stats.normalize(ref)[None], stats, graph).items()}
    kept = guard.nodes(pn, rn)
    want = split_nodes(guard(stats.normalize(pred), stats.normalize(ref))[None], stats, graph)
    for t in pn:
        assert kept[t].dtype == np.float32
        np.testing.assert_allclose(kept[t], want[t], atol=1e-6)
    # forecast: feedback is applied to every frame; an identity feedback changes nothing
    torch.manual_seed(0)
    model = build_model("srnn", graph, "tiny").eval()
    seed = {t: torch.from_numpy(np.repeat(v[None], 4, axis=0)) for t, v in rn.items()}  # (S=4, B=1, N, F)
    mask = {t: torch.ones(1, v.shape[1]) for t, v in rn.items()}
    with torch.no_grad():
        _, plain, _ = forecast(model, seed, mask, 3)
        _, same, _ = forecast(model, seed, mask, 3, feedback=lambda p, prev: p)
        seen = []
        _, held, _ = forecast(model, seed, mask, 3, feedback=lambda p, prev: seen.append(1) or prev)
    for t in plain:
        torch.testing.assert_close(same[t], plain[t])
        torch.testing.assert_close(held[t], seed[t][-1:].expand_as(held[t]))  # "hold everything" = zero velocity
    assert len(seen) == 3


def test_guarded_predictor_plays_the_env_and_passes_frames_without_a_jump_unchanged() -> None:
    import gymnasium as gym

    from srnn_models.predictor import ModelPredictor
    from srnn_models.baselines import build_model

    env = gym.make("srnn_envs:srnn/MocapForecast-v0", seed_frames=4, horizon=3)
    obs, _ = env.reset(seed=0)
    task = env.unwrapped.task
    stats, graph = task.stats, task.graph
    torch.manual_seed(0)
    inner = ModelPredictor(build_model("srnn", graph, "tiny").eval(), graph, env.action_space)
    guard = BranchGuard(stats, graph=graph)
    guarded = BranchGuardPredictor(inner, guard)
    guarded.reset()
    inner_copy = ModelPredictor(inner.model, graph, env.action_space)
    inner_copy.reset()
    done = False
    while not done:
        a = guarded.act(obs)
        b = inner_copy.act(obs)
        assert env.action_space.contains(a)
        if guard.held == 0:
            for k in a:
                np.testing.assert_array_equal(a[k], b[k])
        obs, _, term, trunc, _ = env.step(a)
        done = term or trunc
    assert guard.frames > 0


def test_branch_guard_is_recorded_by_train_and_played_by_evaluate(tmp_path, capsys, monkeypatch) -> None:
    import json

    from srnn_models.cli import main
    from srnn_models import motion as mocap_guard

    out = tmp_path / "run"
    base = ["train", "--task", "mocap", "--preset", "tiny", "--no-progress", "--synthetic", "--actions", "walking",
            "--iterations", "4", "--validate-every", "2", "--residual", "--own-predictions"]
    assert main([*base, "--branch-guard", "--out", str(out)]) == 0
    best = torch.load(out / "best.pt", weights_only=False)
    assert best["extra"]["branch_guard"] == {"jump": pytest.approx(np.pi / 2)}
    assert best["extra"]["settings"]["branch_guard"] is True
    assert main([*base, "--out", str(tmp_path / "plain")]) == 0  # the tiny preset: off, recorded as off
    assert torch.load(tmp_path / "plain" / "best.pt", weights_only=False)["extra"]["branch_guard"] is None

    played = []
    real_act = mocap_guard.BranchGuardPredictor.act

    def act(self, observation):
        played.append(self.guard.jump)
        return real_act(self, observation)

    monkeypatch.setattr(mocap_guard.BranchGuardPredictor, "act", act)
    ev = ["evaluate", "--task", "mocap", "--synthetic", "--actions", "walking", "--json", "--horizon", "10"]
    capsys.readouterr()
    assert main([*ev, "--predictor", f"srnn={out}"]) == 0
    guarded = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert played and all(j == pytest.approx(np.pi / 2) for j in played)
    played.clear()
    assert main([*ev, "--no-branch-guard", "--predictor", f"srnn={out}"]) == 0
    raw = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert not played
    assert main([*ev, "--predictor", f"srnn={tmp_path / 'plain'}"]) == 0
    assert not played
    # the guard changes a forecast only where an angle jumps: the tiny synthetic run has none to hold
    assert guarded["results"][0]["metrics"] == raw["results"][0]["metrics"]


def test_variance_loss_weights_are_the_squared_error_in_the_datas_units() -> None:
    from srnn_models.motion import _frame_loss, closed_loop_loss

    stats = _stats()
    graph = mocap_graph(stats)
    var = stats.std[stats.dims_to_use] ** 2
    w = split_nodes(var / var.mean(), stats, graph)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3, 2, stats.size))  # (T, B, size) normalised frames
    y = rng.normal(size=(3, 2, stats.size))
    nodes = lambda a: {t: torch.tensor(v, dtype=torch.float32) for t, v in split_nodes(a, stats, graph).items()}
    mask = {t: torch.ones(2, len(graph.nodes_of_type(t))) for t in graph.node_type_names}
    loss, _ = _frame_loss(graph, nodes(x), nodes(y), mask, {t: torch.tensor(v) for t, v in w.items()})
    # by hand: sum over node types of the mean over (t, b, node) of sum over features of var-weighted squares
    want = 0.0
    for t in graph.node_type_names:
        sq = (split_nodes(x, stats, graph)[t] - split_nodes(y, stats, graph)[t]) ** 2 * w[t]
        want += sq.sum(-1).mean()
    assert float(loss) == pytest.approx(want, rel=1e-5)
    with pytest.raises(ValueError, match=r"weights\[.*\] has shape"):
        closed_loop_loss(graph, 2, weights={t: np.ones((1, 1)) for t in graph.node_type_names})


def test_loss_weights_need_closed_loop_training(tmp_path, capsys) -> None:
    from srnn_models.cli import main

    rc = main(["train", "--task", "mocap", "--preset", "tiny", "--synthetic", "--no-progress", "--loss-weights",
               "variance", "--out", str(tmp_path / "r")])
    assert rc == 2 and "--loss-weights variance needs --own-predictions" in capsys.readouterr().err
