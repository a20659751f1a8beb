"""The SB3 PPO maneuver predictor on srnn/HighwayManeuver-v0: it trains a few hundred steps and acts."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("highway_env")
pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402

import srnn_envs  # noqa: E402,F401
from srnn_envs.driving.data import MANEUVERS  # noqa: E402
from srnn_models.predictor import rollout  # noqa: E402
from srnn_models.sb3_predictor import ManeuverChoice, PPOConfig, train_ppo_predictor  # noqa: E402

FAST = dict(vehicles=2, horizon=4.0, traffic=3, warmup_steps=1, lookahead=3.0)


def test_maneuver_choice_is_a_one_hot():
    env = ManeuverChoice(gym.make("srnn/HighwayManeuver-v0", **FAST))
    assert env.action_space == gym.spaces.Discrete(len(MANEUVERS))
    obs, info = env.reset(seed=0)
    _, r, *_ , step_info = env.step(info["label"])
    assert r == 1.0 and step_info["probabilities"][info["label"]] == 1.0
    with pytest.raises(ValueError):
        env.step(7)


def test_ppo_predictor_trains_and_acts():
    import torch

    torch.manual_seed(0)
    cfg = PPOConfig(total_timesteps=200, n_steps=100, batch_size=50, n_epochs=2, net_arch=(16,), seed=0)
    predictor, stats = train_ppo_predictor(lambda: gym.make("srnn/HighwayManeuver-v0", **FAST), cfg)
    assert stats["timesteps"] >= 200
    env = gym.make("srnn/HighwayManeuver-v0", **FAST)
    eps = rollout(env, predictor, episodes=2, seed=3)
    assert len(eps) == 2 and all(len(ep.infos) == env.unwrapped.config.steps for ep in eps)
    # the predictor's own output (not the env's normalisation of it) is a probability vector, and it is the action
    obs, _ = env.reset(seed=3)
    done = False
    while not done:
        p = predictor.act(obs)
        assert p.shape == (len(MANEUVERS),) and abs(p.sum() - 1) < 1e-5 and np.all(p >= 0)
        obs, r, term, trunc, info = env.step(p)
        np.testing.assert_allclose(info["probabilities"], p, atol=1e-6)
        assert r == float(np.argmax(p) == info["label"])
        done = term or trunc
    # batched observations give one probability row per slot
    venv = gym.vector.SyncVectorEnv([lambda: gym.make("srnn/HighwayManeuver-v0", **FAST) for _ in range(2)])
    obs, _ = venv.reset(seed=1)
    probs = predictor.act(obs)
    assert probs.shape == (2, len(MANEUVERS))
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-5)
    single = predictor.act({k: v[0] for k, v in obs.items()})
    np.testing.assert_allclose(single, probs[0], atol=1e-6)
