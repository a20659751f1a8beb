"""``srnn/GraphSequence-v0``: seed frames then closed loop on the agent's own predictions, per-step labels, edges
the files give stay observed, the native vector env equals the single env, and the play/score road."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import srnn_envs  # noqa: F401  (registers the ids)
from srnn_envs.graph.data import load_folder
from srnn_envs.graph.env import GraphSequenceTask, make_env, make_vector_env
from srnn_envs.graph.metrics import forecast_rmse, score_rollout
from srnn_envs.graph.protocol import play_windows
from srnn_envs.graph.synthetic import EXAMPLE_DIR

from graph_folders import good_folder

S, H = 4, 3


@pytest.fixture
def data(tmp_path):
    return load_folder(good_folder(tmp_path, count=4, T=12, splits={"train": ["s0"], "val": [], "test": ["s1", "s2", "s3"]}))


def random_action(env, rng):
    space = env.action_space
    return {"node:body": rng.normal(size=space["node:body"].shape).astype(np.float32),
            "node:tag": rng.integers(0, 3, size=space["node:tag"].shape)}


def test_seed_frames_then_closed_loop_on_the_agents_actions(data):
    env = make_env(data=data, split="test", seed_frames=S, horizon=H)
    obs, info = env.reset(seed=0, options={"sequence": "s2", "start": 5})
    f = data.sequences["s2"]
    assert info["name"] == "s2" and info["start"] == 5
    rng = np.random.default_rng(0)
    prev_action = prev_obs = None
    for t in range(S + H - 1):
        frame = 5 + t
        if t < S:  # the ground truth
            np.testing.assert_array_equal(obs["node:body"], f.nodes["body"][frame])
        else:  # the previous action, and the concatenation edges rebuilt from it
            np.testing.assert_array_equal(obs["node:body"], prev_action["node:body"])
            a, b = obs["node:body"]
            np.testing.assert_array_equal(obs["edge:body-body"][0], np.concatenate([a, b]))
            np.testing.assert_array_equal(obs["edge:body/temporal"][1], np.concatenate([prev_obs["node:body"][1], b]))
            np.testing.assert_array_equal(obs["edge:body-tag"][0], np.concatenate([a, f.nodes["tag"][frame, 0]]))
        # classification, context nodes and the edges a file gives stay observed
        np.testing.assert_array_equal(obs["node:tag"], f.nodes["tag"][frame])
        np.testing.assert_array_equal(obs["node:wall"], f.nodes["wall"][frame])
        np.testing.assert_array_equal(obs["edge:body-wall"], f.edges["body-wall"][frame])
        action = random_action(env, rng)
        prev_obs = obs
        obs, reward, terminated, truncated, info = env.step(action)
        # targets: the next frame of the regression nodes, this frame's labels
        np.testing.assert_array_equal(info["target:body"], f.nodes["body"][frame + 1])
        np.testing.assert_array_equal(info["target:tag"], f.labels["tag"][frame])
        mse = float(((action["node:body"] - f.nodes["body"][frame + 1]) ** 2).mean())
        correct = int((action["node:tag"] == f.labels["tag"][frame]).sum())
        assert reward == pytest.approx(-mse + correct, rel=1e-5)
        assert info["forecast_step"] == (t - (S - 1) if t >= S - 1 else -1)
        assert terminated == (t == S + H - 2) and not truncated
        prev_action = action


def test_windows_sequences_and_options(data):
    task = GraphSequenceTask(data, "test", S, H)
    # 12 frames per sequence, windows of 7: one per sequence, from frame 0
    assert [(w.name, w.start) for w in task.windows] == [("s1", 0), ("s2", 0), ("s3", 0)]
    env = make_env(data=data, split="test", seed_frames=S, horizon=H)
    _, info = env.reset(options={"window": 2})
    assert (info["name"], info["start"], info["window"]) == ("s3", 0, 2)
    for bad in ({"window": 3}, {"sequence": "s0"}, {"start": 6}, {"protocol": True}, {"window": 0, "start": 0}):
        with pytest.raises(ValueError):
            env.reset(options=bad)
    env.reset(seed=1)
    with pytest.raises(ValueError, match="do not match the action space"):
        env.step({"node:body": np.zeros((2, 2), np.float32)})
    with pytest.raises(ValueError, match="non-finite"):
        env.step({"node:body": np.full((2, 2), np.nan, np.float32), "node:tag": np.zeros(1, np.int64)})


def test_a_sequence_too_short_for_the_window_is_an_error_naming_it(data):
    with pytest.raises(ValueError, match=r"s1.npz: 12 frames, but a window of seed_frames=10 \+ horizon=3 needs 13"):
        GraphSequenceTask(data, "test", seed_frames=10, horizon=3)
    with pytest.raises(ValueError, match="split 'val' holds no sequence"):
        GraphSequenceTask(data, "val", S, H)


def test_vector_env_equals_the_single_env_on_the_same_windows(data):
    W = 3
    venv = make_vector_env(W, data=data, split="test", seed_frames=S, horizon=H)
    envs = [make_env(data=data, split="test", seed_frames=S, horizon=H) for _ in range(W)]
    vobs, _ = venv.reset(seed=0, options={"window": 0})  # slot k plays window k
    single = [e.reset(options={"window": k})[0] for k, e in enumerate(envs)]
    rng = np.random.default_rng(3)
    for t in range(S + H - 1):
        for k in range(W):
            for key in single[k]:
                np.testing.assert_array_equal(vobs[key][k], single[k][key], err_msg=f"step {t} slot {k} {key}")
        actions = [random_action(envs[0], rng) for _ in range(W)]
        vobs, vreward, vterm, _, vinfo = venv.step({key: np.stack([a[key] for a in actions]) for key in actions[0]})
        for k, e in enumerate(envs):
            single[k], reward, term, _, info = e.step(actions[k])
            assert vreward[k] == pytest.approx(reward, rel=1e-6) and bool(vterm[k]) == term
            assert vinfo["forecast_step"][k] == info["forecast_step"]


def test_play_windows_scores_last_value_in_the_datas_units(data):
    venv = make_vector_env(3, data=data, split="test", seed_frames=S, horizon=H)

    class LastValue:
        def reset(self, n):
            pass

        def act(self, obs):
            return {"node:body": obs["node:body"].copy(), "node:tag": np.zeros((3, 1), np.int64)}

    rollout = play_windows(venv, LastValue())
    # the forecast is constant: the last seed frame, for every forecast step
    for w, name in enumerate(["s1", "s2", "s3"]):
        x = data.sequences[name].nodes["body"]
        np.testing.assert_array_equal(rollout["forecast"]["body"][w], np.repeat(x[S - 1][None], H, axis=0))
        np.testing.assert_array_equal(rollout["truth"]["body"][w], x[S : S + H])
        np.testing.assert_array_equal(rollout["label_truth"]["tag"][w], data.sequences[name].labels["tag"][: S + H - 1])
    m = score_rollout(data.graph, rollout)
    err = rollout["forecast"]["body"] - rollout["truth"]["body"]  # [W, H, N, F]
    expected = np.sqrt((err**2).mean(axis=(0, 3))).mean(axis=1)
    assert [m["rmse"][str(k + 1)] for k in range(H)] == pytest.approx(expected.tolist())
    y = rollout["label_truth"]["tag"]
    assert m["accuracy"]["tag"] == pytest.approx(float((y == 0).mean()))
    assert m["windows"] == 3 and set(m) == {"windows", "rmse", "rmse_mean", "accuracy", "macro_f1"}


def test_forecast_rmse_averages_nodes_after_the_root():
    f = {"a": np.zeros((2, 1, 2, 1)), "b": np.zeros((2, 1, 1, 3))}
    t = {"a": np.array([[[[3.0], [0.0]]], [[[3.0], [0.0]]]]), "b": np.full((2, 1, 1, 3), 2.0)}
    assert forecast_rmse(f, t).tolist() == pytest.approx([(3.0 + 0.0 + 2.0) / 3])


def test_gymnasium_make_with_no_argument_plays_the_shipped_example():
    env = gymnasium.make("srnn/GraphSequence-v0")
    task = env.unwrapped.task
    assert task.data.root == EXAMPLE_DIR and task.split == "test" and (task.seed_frames, task.horizon) == (20, 10)
    assert set(task.regression) == {"mass", "driver"} and task.classification == ("monitor",)
    obs, info = env.reset(seed=0)
    assert obs["node:mass"].shape == (4, 2) and info["seed_frames"] == 20
    venv = gymnasium.make_vec("srnn/GraphSequence-v0", num_envs=2, vectorization_mode="vector_entry_point", split="val")
    assert venv.unwrapped.task.split == "val"
