"""The Brain4Cars st-graph and srnn/ManeuverAnticipation-v0: spaces, the contract, checkers, determinism."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import srnn_envs  # noqa: F401  (registers the ids)
from srnn_envs.driving.data import MANEUVERS
from srnn_envs.driving.env import make_env, make_vector_env
from srnn_envs.driving.protocol import SETTINGS, split_indices
from srnn_envs.driving.synthetic import synthetic_maneuver_dataset
from srnn_envs.driving.protocol import check_partition
from srnn_envs.driving.graph import maneuver_graph, maneuver_to_sequence

ENV_ID = "srnn/ManeuverAnticipation-v0"

# warnings we accept from the checkers, each for a reason:
ALLOWED = (
    "unconventional shape",  # SB3: our (N, F) node arrays are neither images nor vectors; MultiInputPolicy flattens them
    "symmetric and normalized Box action space",  # the action is a probability vector, so [0, 1] is its natural range
    "minimum value is -infinity",  # z-scored features have no natural bound
    "maximum value is infinity",
)


def _check_warnings(ws) -> None:
    bad = [str(w.message) for w in ws if not any(a in str(w.message) for a in ALLOWED)]
    assert not bad, bad


def test_graph_edges_and_wiring():
    g = maneuver_graph()
    assert g.node_type_names == ("driver", "inside", "outside")
    assert {e.name: e.features for e in g.edge_types} == {"driver-inside": 10, "driver-outside": 5}
    assert g.node_type("driver").classes == 5 and g.temporal_edges == ()
    assert set(g.edge_types_of("driver")) == {"driver-inside", "driver-outside"}
    seq = maneuver_to_sequence(g, np.arange(7 * 13, dtype=np.float32).reshape(7, 13), 3)
    np.testing.assert_array_equal(seq.edges["driver-outside"][:, 0, 1:], seq.nodes["outside"][:, 0])
    np.testing.assert_array_equal(seq.nodes["inside"][2, 0], np.arange(26, 35))
    assert (seq.targets["driver"] == 3).all()
    with pytest.raises(ValueError, match=r"expected \(T, 13\)"):
        maneuver_to_sequence(g, np.zeros((7, 12)), 0)


def test_synthetic_source_has_release_shapes_and_proportions():
    d = synthetic_maneuver_dataset(sequences=100, seed=3)
    assert len(d) == 100 and d.n_inside == 9 and d.n_outside == 4 and set(d.lengths()) == {7}
    counts = d.class_counts()
    assert counts["end_action"] > counts["lchange"] > counts["lturn"] and min(counts.values()) >= 1
    d2 = synthetic_maneuver_dataset(sequences=100, seed=3)
    assert all(np.array_equal(a, b) for a, b in zip(d.features, d2.features))


def test_checkers_pass():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(ENV_ID, synthetic={"sequences": 40})
    with warnings.catch_warnings(record=True) as ws:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    _check_warnings(ws)


def test_episode_contract_reward_and_info():
    env = make_env(synthetic={"sequences": 40}, split="test")
    assert env.action_space == gym.spaces.Box(0.0, 1.0, (5,), np.float32)
    obs, info = env.reset(seed=0, options={"sequence": 1})
    y = info["label"]
    assert info["maneuver"] == MANEUVERS[y] and info["length"] == 7
    ttms, rewards = [], []
    for t in range(7):
        a = np.zeros(5, np.float32)
        a[y if t % 2 == 0 else (y + 1) % 5] = 3.0  # unnormalised: the env divides by the sum
        obs, r, term, trunc, inf = env.step(a)
        assert inf["label"] == y and inf["t"] == t and inf["correct"] == (t % 2 == 0)
        ttms.append(inf["time_to_maneuver"])
        rewards.append(r)
        assert term == (t == 6) and not trunc
    np.testing.assert_allclose(ttms, [4.8, 4.0, 3.2, 2.4, 1.6, 0.8, 0.0])
    assert rewards == [1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0]
    with pytest.raises(RuntimeError):
        env.step(np.ones(5, np.float32))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="non-negative"):
        env.step(np.array([-1, 0, 0, 0, 1], np.float32))
    pe = make_env(synthetic={"sequences": 40}, reward="probability")
    _, info = pe.reset(seed=1)
    _, r, *_ = pe.step(np.array([1, 1, 1, 1, 0], np.float32) if info["label"] < 4 else np.array([0, 0, 0, 1, 1], np.float32))
    assert r == pytest.approx(0.25 if info["label"] < 4 else 0.5)


def test_determinism_and_vector_env_agree():
    a, b = make_env(synthetic={"sequences": 40}), make_env(synthetic={"sequences": 40})
    for seed in (0, 5):
        oa, ia = a.reset(seed=seed)
        ob, ib = b.reset(seed=seed)
        assert ia == ib
        for _ in range(7):
            for k in oa:
                np.testing.assert_array_equal(oa[k], ob[k])
            act = a.action_space.sample()
            oa, ra, ta, *_ = a.step(act)
            ob, rb, tb, *_ = b.step(act)
            assert ra == rb and ta == tb
    venv = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", synthetic={"sequences": 40})
    obs, info = venv.reset(seed=0)
    single = make_env(synthetic={"sequences": 40})
    for slot in range(3):
        o, _ = single.reset(options={"sequence": int(info["sequence"][slot])})
        np.testing.assert_array_equal(o["node:inside"], obs["node:inside"][slot])
    _, r, _, _, inf = venv.step(np.tile(np.eye(5, dtype=np.float32)[1], (3, 1)))
    np.testing.assert_array_equal(r, (inf["label"] == 1).astype(float))
    assert isinstance(make_vector_env(2, synthetic={"sequences": 40}).stgraph, type(single.stgraph))


def test_splits_settings_and_normalisation():
    d = synthetic_maneuver_dataset(sequences=120, seed=1)
    tests = [split_indices(d, "test", fold=f) for f in range(5)]
    check_partition(tests, len(d))
    for f in range(5):
        tr = split_indices(d, "train", fold=f)
        assert not set(tr) & set(tests[f]) and len(tr) + len(tests[f]) == len(d)
        fit, val = split_indices(d, "fit", fold=f), split_indices(d, "val", fold=f)
        assert sorted(np.concatenate([fit, val])) == sorted(tr) and len(val) > 0
    lane = split_indices(d, "test", fold=0, setting="lane")
    assert set(d.labels[lane]) <= {MANEUVERS.index(c) for c in SETTINGS["lane"]}
    env = make_env(dataset=d, split="train", fold=0)
    x = np.concatenate([env.unwrapped.task.bank.nodes["inside"][:, :, 0], env.unwrapped.task.bank.nodes["outside"][:, :, 0]], axis=-1)
    np.testing.assert_allclose(x.reshape(-1, 13).mean(axis=0), 0.0, atol=1e-4)  # z-scored on its own (training) split
    raw = make_env(dataset=d, split="train", fold=0, normalize=False)
    assert raw.unwrapped.task.bank.nodes["outside"].max() <= 1.5
    with pytest.raises(ValueError, match="split must be one of"):
        make_env(dataset=d, split="validation")
    with pytest.raises(ValueError, match="released"):
        make_env(dataset=d, folds="released")
