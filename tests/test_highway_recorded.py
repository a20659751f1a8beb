"""The recorded-scenes highway env (srnn_envs.driving.highway.recorded): the maneuver contract over recorded
episodes, single and native vector env alike, and the srnn-graph predictor's play equal to its batched forward."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("highway_env")

from srnn_envs.driving.data import MANEUVERS  # noqa: E402
from srnn_envs.driving.highway import (  # noqa: E402
    HighwayConfig,
    RecordedManeuverTask,
    generate_episodes,
    highway_graph,
    make_recorded_env,
    make_recorded_vector_env,
)
from srnn_envs.stgraph import STGraphError, obs_key  # noqa: E402

CFG = HighwayConfig(vehicles=3, horizon=2.4, traffic=8, warmup_steps=1, lookahead=4.0)


@pytest.fixture(scope="module")
def eps():
    return generate_episodes(CFG, 3, seed=5, progress=False)  # end_action, lchange, rchange


def test_single_env_replays_the_frames_with_the_maneuver_contract(eps):
    env = make_recorded_env(eps, reward="probability")
    assert env.action_space.shape == (len(MANEUVERS),)
    obs, info = env.reset(options={"sequence": 1})
    assert (info["episode"], info["label"], info["maneuver"], info["length"]) == (1, eps[1].label, "lchange", CFG.steps)
    assert info["seed"] == eps[1].meta["seed"]
    p = np.array([0.1, 0.6, 0.2, 0.0, 0.1], np.float32)
    # a slot's mask: present at some step of the episode
    mask = np.stack([f[obs_key("node_mask", "vehicle")] for f in eps[1].frames]).any(axis=0)
    for t, f in enumerate(eps[1].frames):
        np.testing.assert_array_equal(obs["node:ego"], f["node:ego"])
        np.testing.assert_array_equal(obs["node_mask:vehicle"], mask.astype(np.int8))
        np.testing.assert_array_equal(obs["node:vehicle"], f["node:vehicle"])
        obs, reward, terminated, truncated, step = env.step(0.5 * p)  # normalised by the env
        assert step["label"] == eps[1].label and step["t"] == t
        assert step["time_to_maneuver"] == pytest.approx(eps[1].time_to_maneuver[t])
        np.testing.assert_allclose(step["probabilities"], p / p.sum(), rtol=1e-6)
        assert reward == pytest.approx(0.6) and step["correct"]
        assert terminated == (t == CFG.steps - 1) and not truncated
    env.reset(options={"sequence": 0})
    with pytest.raises(ValueError, match="maneuver probabilities"):
        env.step(np.array([0.5, 0.5, 0.5, 1.5, 0.0], np.float32))


def test_vector_env_gives_the_single_envs_steps(eps):
    single = make_recorded_env(eps)
    venv = make_recorded_vector_env(eps, 3)
    obs, _ = venv.reset(options={"sequences": [2, 0, 1]})
    assert [venv.episode_info(b)["episode"] for b in range(3)] == [2, 0, 1]
    rng = np.random.default_rng(0)
    singles = []
    for i in (2, 0, 1):
        o, _ = single.reset(options={"sequence": i})
        singles.append(o)
    for t in range(CFG.steps):
        for b, o in enumerate(singles):
            for k, v in o.items():
                np.testing.assert_array_equal(obs[k][b], v, err_msg=f"{k} slot {b} step {t}")
        a = rng.dirichlet(np.ones(5), size=3).astype(np.float32)
        obs, reward, terminated, _, info = venv.step(a)
        for b, i in enumerate((2, 0, 1)):
            single.reset(options={"sequence": i})
            for _ in range(t):
                single.step(a[b])
            singles[b], r, term, _, step = single.step(a[b])
            assert reward[b] == r and terminated[b] == term
            for k in ("label", "time_to_maneuver", "correct", "probability"):
                assert info[k][b] == step[k], k
            np.testing.assert_array_equal(info["probabilities"][b], step["probabilities"])


def test_gymnasium_check_env(eps):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(make_recorded_env(eps), skip_render_check=True)


def test_bad_episodes_are_refused(eps):
    with pytest.raises(STGraphError, match="no episode"):
        RecordedManeuverTask([])
    other = generate_episodes(HighwayConfig(vehicles=2, horizon=2.4, traffic=8, warmup_steps=1, lookahead=4.0), 1,
                              seed=1, progress=False)
    with pytest.raises(STGraphError, match="episode 1 has 2 vehicle slots, expected 3"):
        RecordedManeuverTask([eps[0], other[0]])
    with pytest.raises(ValueError, match="reward must be one of"):
        RecordedManeuverTask(eps, reward="nll")


def test_graph_srnn_play_equals_its_batched_forward(eps):
    """srnn-graph played through the vector env (rollout_sequences_vector, as the evaluation scores it) gives the
    probabilities of one forward over the episodes' batch, to float precision, and the same labels."""
    torch = pytest.importorskip("torch")
    from srnn_models.predictor import rollout_sequences, rollout_sequences_vector
    from srnn_models.sizes import srnn_config
    from srnn_models.srnn import StructuralRNN
    from srnn_models.maneuver import collect_probabilities, graph_probabilities, graph_srnn_predictor

    graph = highway_graph(3)
    torch.manual_seed(0)
    model = StructuralRNN.from_stgraph(graph, srnn_config("graph", "tiny"))
    batched = graph_probabilities(model, graph, eps)
    pred = graph_srnn_predictor(model, graph)
    played, labels = collect_probabilities(make_recorded_vector_env(eps, len(eps)), pred)
    assert labels.tolist() == [ep.label for ep in eps]
    for p, q in zip(played, batched):
        assert p.shape == q.shape == (CFG.steps, len(MANEUVERS))
        np.testing.assert_allclose(p, q, atol=1e-6)
        assert not np.allclose(q, q[0])  # the probabilities move with the scene (a real comparison)
    # waves of 2 slots (the last one padded) and the single env play the same
    waves = rollout_sequences_vector(lambda n: make_recorded_vector_env(eps, n), pred, batch=2)
    one = rollout_sequences(make_recorded_env(eps), pred)
    for w, o, q in zip(waves, one, batched):
        np.testing.assert_allclose(np.stack(w.actions), q, atol=1e-6)
        np.testing.assert_allclose(np.stack(o.actions), q, atol=1e-6)
