"""CAD-120 st-graph, padding and masks (1 and 5 objects), the env (check_env, determinism, rewards, vector env)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch

import srnn_envs  # noqa: F401  (registers the ids)
from srnn_envs.activity.env import ActivityTask, make_env, make_vector_env
from srnn_envs.activity.protocol import select_fold
from srnn_envs.activity.graph import NEXT_SUFFIX, activity_graph, video_to_sequence
from srnn_envs.activity.synthetic import generate_videos
from srnn_envs.batches import batch_sequences
from srnn_models.srnn import SRNNConfig, StructuralRNN, to_batch
from srnn_models.sizes import srnn_config
from srnn_models.train import masked_loss

ENV_ID = "srnn/ActivityAnticipation-v0"
VIDEOS = generate_videos(subjects=2, videos_per_subject=6, seed=1)
SMALL = {"subjects": 2, "videos_per_subject": 4, "seed": 2}


def _video(n_objects: int):
    return next(v for v in generate_videos(subjects=3, videos_per_subject=12, seed=5) if v.num_objects == n_objects)


@pytest.mark.parametrize("n", [1, 5])
def test_padding_and_masks(n: int):
    g = activity_graph(5)
    v = _video(n)
    s = video_to_sequence(v, g, "multitask")
    T = v.length
    assert s.node_mask["object"].tolist() == [True] * n + [False] * (5 - n)
    assert s.nodes["object"].shape == (T, 5, 180) and not s.nodes["object"][:, n:].any()
    np.testing.assert_array_equal(s.nodes["object"][:, :n], v.objects)
    assert (s.targets["object"][:, n:] == -1).all() and (s.targets["object" + NEXT_SUFFIX][:, n:] == -1).all()
    np.testing.assert_array_equal(s.targets["object"][:, :n], v.affordance)
    # anticipation targets: the next segment's labels, -1 at the last segment
    np.testing.assert_array_equal(s.targets["human" + NEXT_SUFFIX][:-1, 0], v.sub_activity[1:])
    assert s.targets["human" + NEXT_SUFFIX][-1, 0] == -1
    pairs = g.edges_of_type("object-object")
    em = s.edge_mask["object-object"]
    for e, (a, b) in enumerate(pairs):
        i, j = int(a[6:]), int(b[6:])
        assert em[e] == (i < n and j < n)
        if em[e]:  # undirected edge = mean of the two directed release vectors
            np.testing.assert_allclose(s.edges["object-object"][:, e], 0.5 * (v.object_object[:, i, j] + v.object_object[:, j, i]))
        else:
            assert not s.edges["object-object"][:, e].any()
    assert s.edge_mask["human-object"].tolist() == [True] * n + [False] * (5 - n)
    assert not s.edges["object/temporal"][0].any() and not s.edges["human/temporal"][0].any()  # t = 0: no previous
    np.testing.assert_array_equal(s.edges["human/temporal"][1:, 0], v.human_temporal)
    assert s.meta["object_ids"].tolist() == list(v.object_ids) + [-1] * (5 - n)


def test_one_object_slot_graph_has_no_object_object_edges():
    g = activity_graph(1)
    assert "object-object" not in [e.name for e in g.edge_types]
    s = video_to_sequence(_video(1), g, "detection")
    assert set(s.edges) == {"human-object", "human/temporal", "object/temporal"}
    with pytest.raises(ValueError, match="more than max_objects=1"):
        video_to_sequence(_video(2), g, "detection")
    with pytest.raises(ValueError, match="max_objects must be an integer >= 1"):
        activity_graph(0)


@pytest.mark.parametrize("n", [1, 5])
def test_padded_objects_change_nothing_and_get_no_gradient(n: int):
    torch.manual_seed(0)
    g = activity_graph(5)
    model = StructuralRNN.from_stgraph(g, srnn_config("graph", "tiny"))
    seqs = [video_to_sequence(_video(n), g, "detection"), video_to_sequence(_video(3), g, "detection")]
    b = batch_sequences(seqs)
    batch = to_batch({k: v for k, v in b.items() if k != "time_mask"})
    batch["time_mask"] = torch.as_tensor(b["time_mask"])
    # garbage in the padded slots (features of masked nodes and edges) changes no output of a real node
    noisy = {part: {k: v.clone() for k, v in batch[part].items()} for part in ("nodes", "edges")}
    rng = np.random.default_rng(0)
    noisy["nodes"]["object"][:, 0, n:] = torch.as_tensor(rng.normal(size=noisy["nodes"]["object"][:, 0, n:].shape), dtype=torch.float32)
    for e, m in batch["edge_mask"].items():
        pad = ~m[0]
        noisy["edges"][e][:, 0, pad] = 5.0
    out, _ = model(batch)
    out2, _ = model({**batch, **noisy})
    for t in ("human", "object"):
        torch.testing.assert_close(out[t], out2[t])
    assert not out["object"][:, 0, n:].any()  # padded slots output zeros
    # no gradient reaches the padded inputs
    nodes = batch["nodes"]["object"].clone().requires_grad_(True)
    edges = {e: v.clone().requires_grad_(True) for e, v in batch["edges"].items()}
    loss, _, _ = masked_loss(g)(model, {**batch, "nodes": {**batch["nodes"], "object": nodes}, "edges": edges}, None)
    loss.backward()
    assert nodes.grad[:, 0, :n].abs().sum() > 0
    assert nodes.grad[:, 0, n:].abs().sum() == 0
    for e, m in batch["edge_mask"].items():
        assert edges[e].grad[:, 0, ~m[0]].abs().sum() == 0


def test_videos_batch_with_time_mask_and_no_label_past_their_end():
    g = activity_graph(5)
    seqs = [video_to_sequence(v, g, "anticipation") for v in VIDEOS[:3]]
    b = batch_sequences(seqs)
    T = max(s.length for s in seqs)
    assert b["nodes"]["human"].shape == (T, 3, 1, 630)
    assert b["time_mask"].sum(axis=0).tolist() == [s.length for s in seqs]
    for i, s in enumerate(seqs):
        assert (b["targets"]["object"][s.length :, i] == -1).all()
        np.testing.assert_array_equal(b["targets"]["object"][: s.length, i], s.targets["object"])


@pytest.mark.parametrize("mode", ["detection", "anticipation", "multitask"])
@pytest.mark.parametrize("action_format", ["dict", "multidiscrete"])
def test_check_env(mode: str, action_format: str):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(ENV_ID, mode=mode, action_format=action_format, synthetic=SMALL)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    allowed = (
        "unconventional shape",  # SB3 prefers 1-D vectors; an st-graph observation is (nodes, features) by design
        "not based off a numpy array",  # the Dict action; action_format="multidiscrete" is SB3's form
    )
    unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in allowed)]
    assert not unexpected
    if action_format == "multidiscrete":
        assert not any("numpy array" in str(w.message) for w in caught)


def test_spaces_and_info():
    env = gym.make(ENV_ID, mode="multitask", synthetic=SMALL)
    obs, info = env.reset(seed=3)
    assert obs["node:object"].shape == (5, 180) and obs["edge:object-object"].shape == (10, 200)
    assert set(env.action_space.spaces) == {"node:human", "node:object", "node:human:next", "node:object:next"}
    n = info["num_objects"]
    assert info["object_ids"].tolist() == list(range(1, n + 1)) + [-1] * (5 - n)
    assert obs["node_mask:object"].tolist() == [1] * n + [0] * (5 - n)
    steps, done = 0, False
    while not done:
        _, r, done, trunc, step_info = env.step(env.action_space.sample())
        assert step_info["object_ids"].tolist() == info["object_ids"].tolist()  # stable over the episode
        steps += 1
    assert steps == info["length"]
    assert step_info["scored:human:next"] == 0 and step_info["scored:human"] == 1  # last segment: no next


def test_reward_counts_correct_labels():
    env = make_env(mode="anticipation", synthetic=SMALL)
    obs, info = env.reset(seed=0, options={"sequence": 1})
    task = env.task
    seq = task.sequences[1]
    total, t = 0.0, 0
    done = False
    while not done:
        y_h, y_o = seq.targets["human"][t], seq.targets["object"][t]
        wrong_o = np.where(y_o >= 0, (y_o + 1) % 12, 0)
        # the human right, every object wrong
        _, r, done, _, si = env.step({"node:human": np.maximum(y_h, 0), "node:object": wrong_o})
        assert r == (1.0 if y_h[0] >= 0 else 0.0)
        assert si["scored:object"] == (int((y_o >= 0).sum()) if y_h[0] >= 0 else 0)
        total += r
        t += 1
    assert total == seq.length - 1  # every segment but the last has a next sub-activity
    env.reset(seed=0, options={"sequence": 1})
    _, r, *_ = env.step({"node:human": seq.targets["human"][0], "node:object": np.maximum(seq.targets["object"][0], 0)})
    assert r == 1 + info["num_objects"]
    with pytest.raises(ValueError, match=r"missing key\(s\) \['node:object'\]"):
        env.step({"node:human": seq.targets["human"][1]})


def test_multidiscrete_actions_score_like_dict_actions():
    """The flat MultiDiscrete action is the dict's labels in output order: same rewards and info, single and vector."""
    envs = {f: make_env(mode="multitask", action_format=f, synthetic=SMALL) for f in ("dict", "multidiscrete")}
    task = envs["dict"].task
    keys = [k for k, _, _ in task.outputs]
    rng = np.random.default_rng(0)
    for e in envs.values():
        e.reset(seed=0, options={"sequence": 2})
    done, rewards = False, []
    while not done:
        labels = {k: rng.integers(0, 2, task.action_space[k].shape) for k in keys}  # classes 0/1: hits and misses
        _, r_d, done, _, si_d = envs["dict"].step(labels)
        _, r_f, done_f, _, si_f = envs["multidiscrete"].step(np.concatenate([labels[k] for k in keys]))
        assert r_d == r_f and done == done_f
        assert si_d.keys() == si_f.keys() and all(np.array_equal(si_d[k], si_f[k]) for k in si_d)
        rewards.append(r_d)
    assert len(set(rewards)) > 1  # the labels were not all scored the same way
    flat = envs["multidiscrete"]
    flat.reset(seed=0)
    with pytest.raises(ValueError, match="expected 12 labels per env"):
        flat.step(np.zeros(11, dtype=np.int64))
    with pytest.raises(ValueError, match="expected one flat array of labels"):
        flat.step({k: np.zeros(task.action_space[k].shape, dtype=np.int64) for k in keys})
    venv = make_vector_env(2, mode="multitask", action_format="multidiscrete", synthetic=SMALL)
    dvenv = make_vector_env(2, mode="multitask", synthetic=SMALL)
    venv.reset(seed=1)
    dvenv.reset(seed=1)
    for _ in range(8):
        labels = {k: rng.integers(0, 2, (2,) + task.action_space[k].shape) for k in keys}
        _, r_f, _, _, si_f = venv.step(np.concatenate([labels[k] for k in keys], axis=1))
        _, r_d, _, _, si_d = dvenv.step(labels)
        np.testing.assert_array_equal(r_f, r_d)
        np.testing.assert_array_equal(si_f["object_ids"], si_d["object_ids"])


def test_determinism_and_vector_env():
    def play(seed: int):
        env = gym.make(ENV_ID, mode="detection", synthetic=SMALL)
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        trace = [info["video_id"]]
        for _ in range(30):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            trace.append((r, float(obs["node:human"].sum())))
            if term:
                obs, info = env.reset()
                trace.append(info["video_id"])
        return trace

    assert play(4) == play(4)
    assert play(4) != play(5)
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", mode="multitask",
                        action_format="multidiscrete", synthetic=SMALL)
    obs, info = venv.reset(seed=0)
    assert obs["node:object"].shape == (3, 5, 180) and venv.action_space.shape == (3, 2 * (1 + 5))
    for _ in range(25):
        obs, r, term, trunc, si = venv.step(venv.action_space.sample())
        assert r.shape == (3,) and si["object_ids"].shape == (3, 5)
    venv.close()


def test_folds_and_arguments():
    train = select_fold(VIDEOS, "S1", "train")
    test = select_fold(VIDEOS, 0, "test")
    assert {v.subject for v in train} == {"S2"} and {v.subject for v in test} == {"S1"}
    env = make_env(mode="detection", fold="S2", split="test", videos=VIDEOS)
    assert {m["subject"] for m in env.task.bank.meta} == {"S2"}
    with pytest.raises(ValueError, match="not a subject"):
        select_fold(VIDEOS, "S9", "test")
    with pytest.raises(ValueError, match="needs a fold"):
        make_env(split="test", videos=VIDEOS)
    with pytest.raises(ValueError, match="choose split='train'"):
        make_env(fold="S1", videos=VIDEOS)
    with pytest.raises(ValueError, match="mode must be one of"):
        ActivityTask(VIDEOS, mode="forecast")
    with pytest.raises(ValueError, match="unknown option"):
        make_env(synthetic={"subject": 3})
    with pytest.raises(ValueError, match="more than max_objects=2"):  # nothing is dropped
        make_env(videos=[_video(5)], max_objects=2)


@pytest.mark.parametrize("mode", ["detection", "anticipation"])
def test_env_rollout_matches_batched_predictions(mode: str):
    """A model played step by step through the env scores exactly what its batched forward predicts."""
    from srnn_models.predictor import ModelPredictor, rollout
    from srnn_models.activity import build_model, predict

    torch.manual_seed(1)
    env = make_env(mode=mode, synthetic=SMALL)
    g = env.unwrapped.stgraph
    model = build_model("srnn", g, "tiny")
    task = env.unwrapped.task
    rewards = []
    for i in range(len(task.sequences)):
        ep = rollout(env, ModelPredictor(model, g, env.action_space), 1, seed=0, options={"sequence": i})[0]
        rewards.append(ep.total_reward)
    seqs = [video_to_sequence(v, g, "multitask") for v in generate_videos(**SMALL)]
    out = predict(model, mode, seqs, g)
    correct = 0
    for t in ("human", "object"):
        y, p = out["true"][mode][t], out["pred"][mode][t]
        correct += int(((y == p) & (y >= 0)).sum())
    assert sum(rewards) == correct
