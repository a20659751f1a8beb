"""A stable-baselines3 PPO agent trained as a maneuver predictor, behind the :class:`~srnn_models.predictor.Predictor`
interface, so ``srnn evaluate`` compares it with S-RNN on the same envs and metrics.

The maneuver envs (``srnn/ManeuverAnticipation-v0``, ``srnn/HighwayManeuver-v0``) take a Box of 5 maneuver
probabilities. For PPO the choice is made discrete: :class:`ManeuverChoice` turns the action into ``Discrete(5)``
(the agent names one maneuver, the env receives its one-hot), so the reward of the env, 1 for a correct prediction,
is the reward of the choice. PPO's categorical policy over the 5 maneuvers *is* then a probability vector:
:class:`PPOPredictor` returns the policy's probabilities (not a sampled choice), which the anticipation metrics
threshold like any other predictor's. The discount is 0 (a prediction does not change the next observation).

The policy is SB3's ``MultiInputPolicy`` on the env's Dict observation (node/edge features and masks per type,
each key flattened by SB3's CombinedExtractor). It has no memory: it sees one step's graph, not the sequence,
which is the contrast with the S-RNN's recurrent state.

stable-baselines3 is the optional ``sb3`` extra; it is imported when this module is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from .predictor import Predictor

try:
    from stable_baselines3 import PPO
except ImportError as err:  # pragma: no cover - depends on the installation
    raise ImportError("srnn_models.sb3_predictor needs stable-baselines3: install the sb3 extra (pip install 'srnn-gym[sb3]')") from err

__all__ = ["ManeuverChoice", "PPOConfig", "PPOPredictor", "train_ppo_predictor", "build_maneuver_ppo"]


class ManeuverChoice(gym.ActionWrapper):
    """``Discrete(C)`` actions for an env whose action is a Box (C,) of class probabilities: action k -> one-hot."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise TypeError(f"ManeuverChoice wraps a Box (C,) probability action, got {space}")
        self.classes = int(space.shape[0])
        self.action_space = spaces.Discrete(self.classes)

    def action(self, action: Any) -> np.ndarray:
        k = int(np.asarray(action).reshape(()))
        if not 0 <= k < self.classes:
            raise ValueError(f"ManeuverChoice: action {k} outside [0, {self.classes})")
        onehot = np.zeros(self.classes, dtype=np.float32)
        onehot[k] = 1.0
        return onehot


@dataclass(frozen=True)
class PPOConfig:
    """PPO settings (SB3 names). ``gamma=0``: each step's reward depends only on that step's prediction."""

    total_timesteps: int = 8192
    n_steps: int = 256
    batch_size: int = 64
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float = 0.0
    gae_lambda: float = 0.0
    ent_coef: float = 0.01
    net_arch: tuple[int, ...] = (64, 64)
    seed: int = 0


class PPOPredictor(Predictor):
    """Plays a maneuver env with a trained PPO model: ``act(obs)`` is the policy's maneuver probabilities,
    (C,) for a single env's observation or (B, C) for a vector env's."""

    def __init__(self, model: PPO, name: str = "ppo") -> None:
        self.model = model
        self.name = name

    @torch.no_grad()
    def act(self, observation: Mapping[str, np.ndarray]) -> np.ndarray:
        policy = self.model.policy
        obs = {k: np.asarray(v) for k, v in observation.items()}
        key = next(iter(policy.observation_space.spaces))
        single = obs[key].shape == policy.observation_space.spaces[key].shape
        tensor, _ = policy.obs_to_tensor(obs)
        probs = policy.get_distribution(tensor).distribution.probs.cpu().numpy().astype(np.float32)  # [B, C]
        return probs[0] if single else probs


def train_ppo_predictor(
    make_env: Callable[[], gym.Env], config: PPOConfig = PPOConfig(), progress: bool = False, verbose: int = 0,
) -> tuple[PPOPredictor, dict[str, Any]]:
    """Train PPO on ``make_env()`` (wrapped in :class:`ManeuverChoice`); returns the predictor and training stats
    (timesteps, mean reward = accuracy of the sampled choices over the last rollouts)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: Monitor(ManeuverChoice(make_env()))])
    venv.seed(config.seed)
    model = PPO(
        "MultiInputPolicy", venv, n_steps=config.n_steps, batch_size=config.batch_size, n_epochs=config.n_epochs,
        learning_rate=config.learning_rate, gamma=config.gamma, gae_lambda=config.gae_lambda, ent_coef=config.ent_coef,
        policy_kwargs={"net_arch": list(config.net_arch)}, seed=config.seed, verbose=verbose, device="cpu",
    )
    model.learn(total_timesteps=config.total_timesteps, progress_bar=progress)
    episodes = list(model.ep_info_buffer)
    stats = {
        "timesteps": int(model.num_timesteps),
        "episodes_seen": len(episodes),
        "mean_step_reward": float(np.mean([e["r"] / max(e["l"], 1) for e in episodes])) if episodes else float("nan"),
    }
    venv.close()
    return PPOPredictor(model), stats


def build_maneuver_ppo(ctx: Any) -> PPOPredictor:
    """The ``"ppo"`` predictor of the registry (tasks brain4cars, highway): PPO trained on the fold's
    training env (``ctx.make_env("fit")``) for ``16 * ctx.iterations`` steps (at least 1024)."""
    steps = max(1024, 16 * int(ctx.iterations))
    cfg = PPOConfig(total_timesteps=steps, seed=int(ctx.seed))
    predictor, stats = train_ppo_predictor(lambda: ctx.make_env("fit"), cfg, progress=bool(ctx.progress))
    ctx.train_log.append(stats)
    ctx.log(f"ppo: {stats}")
    return predictor
