"""The one Predictor interface through which every model plays every env, and rollouts.

A predictor keeps its own recurrent state: ``reset(num_envs)`` clears it, ``act(obs)`` maps one observation (of a
single env, or a batch from a vector env) to an action of the env's action space. ``rollout`` plays whole episodes
and collects each step's reward and info for the task's metrics.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from srnn_envs.stgraph import STGraph, obs_key
from srnn_envs.vector import STGraphVectorEnv

from .srnn import observation_to_batch

__all__ = ["Predictor", "ModelPredictor", "MemorylessPredictor", "Episode", "rollout", "rollout_sequences",
           "rollout_sequences_vector", "rollout_vector", "outputs_to_action"]


class Predictor:
    """Base class. Subclasses implement :meth:`act`; stateful ones also :meth:`reset` and :meth:`reset_slots`."""

    name: str = "predictor"

    def reset(self, num_envs: int = 1) -> None:
        """Start new episodes for ``num_envs`` slots (clears recurrent state)."""

    def reset_slots(self, done: np.ndarray) -> None:
        """Clear the state of the slots where ``done`` (B,) is True (vector-env autoreset)."""

    def act(self, observation: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        raise NotImplementedError


def outputs_to_action(
    graph: STGraph, outputs: Mapping[str, torch.Tensor], action_space: spaces.Space, single: bool
) -> dict[str, np.ndarray]:
    """Model outputs {type: (B, N, out)} -> an action of ``action_space`` (a Dict keyed ``node:<type>``).

    Regression types give their values; classification types give labels (MultiDiscrete) or probabilities (Box).
    """
    if not isinstance(action_space, spaces.Dict):
        raise TypeError("outputs_to_action handles Dict action spaces; give the predictor a to_action function")
    action = {}
    for key, sub in action_space.spaces.items():
        t = key.split(":", 1)[1]
        out = outputs[t].detach()
        if graph.node_type(t).is_classification:
            a = out.argmax(-1).cpu().numpy().astype(np.int64) if isinstance(sub, spaces.MultiDiscrete) else torch.softmax(out, -1).cpu().numpy().astype(np.float32)
        else:
            a = out.cpu().numpy().astype(np.float32)
        action[key] = a[0] if single else a
    return action


class ModelPredictor(Predictor):
    """Plays an env with any model that has ``step(batch, state) -> (outputs, state)`` (StructuralRNN and the
    baselines). ``to_action(outputs, single)`` overrides the default output-to-action mapping."""

    def __init__(
        self,
        model: torch.nn.Module,
        graph: STGraph,
        action_space: spaces.Space,
        to_action: Callable[[Mapping[str, torch.Tensor], bool], Any] | None = None,
        name: str = "srnn",
    ) -> None:
        self.model = model
        self.graph = graph
        self.action_space = action_space
        self.to_action = to_action
        self.name = name
        self.state = None

    def reset(self, num_envs: int = 1) -> None:
        self.state = None

    def reset_slots(self, done: np.ndarray) -> None:
        if self.state is not None and np.any(done):
            keep = torch.as_tensor(~np.asarray(done, dtype=bool), device=next(self.model.parameters()).device)
            self.state = self.model.reset_state(self.state, keep)

    @torch.no_grad()
    def act(self, observation: Mapping[str, np.ndarray]) -> Any:
        key0 = obs_key("node", self.graph.node_type_names[0])
        single = np.asarray(observation[key0]).ndim == 2
        was_training = self.model.training
        self.model.eval()
        device = next(self.model.parameters()).device
        outputs, self.state = self.model.step(observation_to_batch(self.graph, observation, device), self.state)
        self.model.train(was_training)
        if self.to_action is not None:
            return self.to_action(outputs, single)
        return outputs_to_action(self.graph, outputs, self.action_space, single)


class MemorylessPredictor(Predictor):
    """Wraps a predictor and clears its state before every step: an ablation showing that state carries information."""

    def __init__(self, inner: Predictor) -> None:
        self.inner = inner
        self.name = f"{inner.name}-memoryless"

    def act(self, observation: Mapping[str, np.ndarray]) -> Any:
        self.inner.reset()
        return self.inner.act(observation)


@dataclass
class Episode:
    """One played episode: the reset info, each step's action (as the predictor gave it), reward and info."""

    reset_info: dict[str, Any]
    rewards: list[float] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)
    actions: list[Any] = field(default_factory=list)

    @property
    def total_reward(self) -> float:
        return float(np.sum(self.rewards))


def rollout(
    env: gym.Env, predictor: Predictor, episodes: int = 1, seed: int | None = None, options: dict | None = None,
    progress: bool = False,
) -> list[Episode]:
    """Play ``episodes`` episodes of ``env`` with ``predictor``; the first reset uses ``seed``."""
    from tqdm.auto import tqdm

    out = []
    for k in tqdm(range(episodes), disable=not progress, desc="rollout", unit="ep"):
        obs, info = env.reset(seed=seed if k == 0 else None, options=options)
        predictor.reset(1)
        ep = Episode(dict(info))
        done = False
        while not done:
            action = predictor.act(obs)
            obs, reward, terminated, truncated, step_info = env.step(action)
            ep.actions.append(action)
            ep.rewards.append(float(reward))
            ep.infos.append(step_info)
            done = terminated or truncated
        out.append(ep)
    return out


def rollout_sequences(env: gym.Env, predictor: Predictor) -> list[Episode]:
    """Play every sequence of a sequence-backed env (:class:`~srnn_envs.core.STGraphEnv`) once, in the bank's
    order (``reset(options={"sequence": i})``): one :class:`Episode` per sequence, with the actions the task's
    metrics score."""
    n = len(env.unwrapped.task.bank)
    return [rollout(env, predictor, 1, options={"sequence": i})[0] for i in range(n)]


def rollout_sequences_vector(
    env: gym.Env | gym.vector.VectorEnv | Callable[[int], gym.vector.VectorEnv], predictor: Predictor,
    batch: int | None = None,
) -> list[Episode]:
    """:func:`rollout_sequences` in the native vector env: every sequence of the task once, in the bank's order,
    ``batch`` at a time. Returns the same :class:`Episode` list as :func:`rollout_sequences` on the single env
    (reset info, and per step the slot's row of the batched action, its reward and its info as the single env
    gives them), as long as the predictor answers a batch row by row as it answers one observation.

    ``env``: a native vector env (:class:`~srnn_envs.vector.STGraphVectorEnv`; waves of its ``num_envs``), a
    function ``num_envs -> vector env``, or a single sequence-backed env (then a vector env over its task,
    :meth:`~srnn_envs.vector.STGraphVectorEnv.sharing`). ``batch``: slots per wave (default: every sequence in one wave;
    a given vector env: its ``num_envs``). Each wave resets with ``options={"sequences": [...]}`` (the last wave's
    spare slots replay its first sequences) and steps until each of its episodes has ended; a slot whose episode
    ended autoresets and is ignored from then on (its predictor state is cleared).
    """
    if isinstance(env, gym.vector.VectorEnv):
        venv, owned = env, False
    else:
        single = env.unwrapped if isinstance(env, gym.Env) else None
        n = len(single.task.bank) if single is not None else None
        if batch is None and n is None:
            raise ValueError("rollout_sequences_vector: give batch= with a vector env factory")
        B = int(batch or n)
        venv, owned = (STGraphVectorEnv.sharing(single, B) if single is not None else env(B)), True
    task = venv.unwrapped.task
    n, B = len(task.bank), venv.num_envs
    episodes: list[Episode] = []
    for first in range(0, n, B):
        ids = [first + k for k in range(min(B, n - first))]
        live = len(ids)
        ids += [ids[k % live] for k in range(B - live)]
        obs, _ = venv.reset(options={"sequences": ids})
        predictor.reset(B)
        wave = [Episode(venv.unwrapped.episode_info(b)) for b in range(live)]
        playing = np.ones(live, dtype=bool)
        while playing.any():
            action = predictor.act(obs)
            obs, reward, terminated, truncated, info = venv.step(action)
            if hasattr(predictor, "reset_slots"):  # ended slots are ignored; clearing them is hygiene only
                predictor.reset_slots(np.asarray(info["_reset"], dtype=bool))
            for b in np.flatnonzero(playing):
                ep = wave[b]
                ep.actions.append({k: np.asarray(v)[b] for k, v in action.items()} if isinstance(action, Mapping)
                                  else np.asarray(action)[b])
                ep.rewards.append(float(reward[b]))
                # Gymnasium's vector info: key k holds slot b's value where info["_" + k][b]
                step_info = {k: v[b] for k, v in info.items() if not k.startswith("_") and info[f"_{k}"][b]}
                step_info["t"] = int(step_info["t"])
                ep.infos.append(step_info)
            playing[: live] &= ~(np.asarray(terminated) | np.asarray(truncated))[:live]
        episodes += wave
    if owned:
        venv.close()
    return episodes


def rollout_vector(env: gym.vector.VectorEnv, predictor: Predictor, steps: int, seed: int | None = None) -> dict[str, np.ndarray]:
    """Play ``steps`` batched steps of a vector env; returns rewards (steps, B) and episode-end flags (steps, B).

    Slots that autoreset have their predictor state cleared, so no state leaks between episodes.
    """
    obs, _ = env.reset(seed=seed)
    predictor.reset(env.num_envs)
    rewards = np.zeros((steps, env.num_envs))
    dones = np.zeros((steps, env.num_envs), dtype=bool)
    for i in range(steps):
        action = predictor.act(obs)
        obs, r, term, trunc, info = env.step(action)
        resetting = np.asarray(info.get("_reset", np.zeros(env.num_envs, dtype=bool)), dtype=bool)
        # NEXT_STEP autoreset: on a resetting step the action was ignored and obs is a new episode's first one,
        # so the slot's state is cleared now, before the predictor sees that obs
        predictor.reset_slots(resetting)
        rewards[i] = np.where(resetting, np.nan, r)
        dones[i] = np.asarray(term) | np.asarray(trunc)
    return {"rewards": rewards, "dones": dones}
