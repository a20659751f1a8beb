"""Native batched vector env: B sequence-backed episodes stepped in one numpy operation.

:class:`STGraphVectorEnv` runs one :class:`~srnn_envs.core.STGraphTask` over B episode slots; observation, reward
and target arrays are gathered for all slots with one fancy-indexing operation per key, not B Python env steps.
Autoreset follows Gymnasium's default ``NEXT_STEP`` mode: the step after a slot's episode ends resets that slot
(its action is ignored, reward 0, not terminated). Step info follows Gymnasium's vector convention: ``info[k]`` is
(B, ...) and ``info["_" + k]`` (B,) marks the slots where it holds a value; on a resetting slot the step's metric
terms are masked out and ``info["sequence"]`` / ``info["start"]`` give the new episode, as :meth:`reset` does.

Reset options are the single env's, for every slot; a per-slot list gives slot k its own
(:meth:`~srnn_envs.core.STGraphTask.slot_options`): ``reset(options={"sequences": [i_0, ..., i_{B-1}]})`` plays
sequence i_k in slot k (what the single env's ``{"sequence": i}`` plays), so an evaluation plays a list of
sequences in one batch (:func:`srnn_models.predictor.rollout_sequences_vector`). Options apply to that reset only:
autoresets draw episodes as a reset without options does. :meth:`episode_info` gives a slot's episode as the
single env's reset info.

Use it through the registry: ``gymnasium.make_vec("srnn/SyntheticCoupled-v0", num_envs=8,
vectorization_mode="vector_entry_point")``.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from gymnasium.utils import seeding

from .core import EpisodeState, STGraphTask, batch_action
from .stgraph import STGraph

__all__ = ["STGraphVectorEnv"]


def _check_step_memory(task: STGraphTask, num_envs: int) -> None:
    """A ValueError when ``num_envs`` slots would not fit in the memory this machine has free: the env keeps a
    few observations of all slots (up to four) and some 256 bytes of bookkeeping per slot; names num_envs and
    the bytes."""
    import os

    per_slot = sum(int(np.prod(sp.shape)) * np.dtype(sp.dtype).itemsize for sp in task.observation_space.spaces.values())
    need = (4 * per_slot + 256) * num_envs
    try:
        free = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # no sysconf (Windows): no check
        return
    if need > free:
        raise ValueError(f"num_envs={num_envs}: the vector env needs about {need / 2**30:.1f} GiB ({per_slot} bytes "
                         f"of observation a slot, a few kept), more than the {free / 2**30:.1f} GiB of memory free "
                         "here; use fewer slots")


class STGraphVectorEnv(VectorEnv):
    """B slots of one task. ``env.unwrapped.stgraph`` is the task's st-graph, as for the single env."""

    def __init__(self, task: STGraphTask, num_envs: int) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        _check_step_memory(task, int(num_envs))
        self.task = task
        self.num_envs = int(num_envs)
        self.metadata = {**task.metadata, "autoreset_mode": AutoresetMode.NEXT_STEP}
        self.render_mode = None
        self.single_observation_space = task.observation_space
        self.single_action_space = task.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._state = EpisodeState.empty(self.num_envs)
        self._needs_reset = np.ones(self.num_envs, dtype=bool)
        self._np_random, _ = seeding.np_random(None)
        self._started = False
        self._flag_names: dict[tuple[str, ...], tuple[str, ...]] = {}  # step: info keys -> their "_" flags' names

    @classmethod
    def sharing(cls, env: Any, num_envs: int) -> "STGraphVectorEnv":
        """A vector env of ``num_envs`` slots over a single env's task (:meth:`srnn_envs.core.STGraphEnv.share_task`):
        the same sequences, tables and settings, shared, not rebuilt; the single env must be reset before its next
        step. An env class names its own vector env class as ``vector_class`` (mocap's keeps the protocol replay)."""
        return (getattr(env, "vector_class", None) or cls)(env.share_task(), num_envs)

    @property
    def stgraph(self) -> STGraph:
        return self.task.graph

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        if isinstance(seed, (list, tuple)):
            # one generator drives all slots; a list seeds it from its first entry (slots are drawn in order)
            seed = seed[0]
        if seed is not None or not self._started:
            self._np_random, _ = seeding.np_random(seed)
        self._started = True
        slots = np.arange(self.num_envs)
        self.task.reset_slots(self._state, slots, self._np_random, options)
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)  # a new array: the last one may be handed out
        obs = self.task.observe(self._state)
        return obs, {"sequence": self._state.seq.copy(), "start": self._state.start.copy()}

    def step(self, actions: Mapping[str, np.ndarray] | np.ndarray):
        if not self._started:
            raise RuntimeError("step() called before reset(); call reset() first")
        resetting = self._needs_reset  # replaced below, never written in place while handed out (info["_reset"])
        reward, terminated, info = self.task.step_batch(self._state, batch_action(actions, batched=True))
        if resetting.any():
            slots = np.flatnonzero(resetting)
            self.task.reset_slots(self._state, slots, self._np_random, None)
            reward[slots] = 0.0
            terminated[slots] = False
        self._needs_reset = terminated.copy()
        obs = self.task.observe(self._state)
        truncated = np.zeros(self.num_envs, dtype=bool)
        # Gymnasium's vector-info convention: "_<key>" marks the slots whose entry is real. A resetting slot took no
        # step (its metric terms and target are left over from the ended episode); it reports its new episode instead.
        # (step_batch's info dict is fresh every step: the flags go into it, each its own array, under names made once)
        keys = tuple(info)
        names = self._flag_names.get(keys)
        if names is None:
            names = self._flag_names[keys] = tuple(f"_{k}" for k in keys)
        # the flags: rows of one fresh block (each its own memory), the valid slots' then the resetting slots'
        flags = np.empty((len(names) + 2, self.num_envs), dtype=bool)
        np.logical_not(resetting, out=flags[0])
        flags[1 : len(names)] = flags[0]
        flags[len(names) :] = resetting
        for i, name in enumerate(names):
            info[name] = flags[i]
        info["sequence"], info["_sequence"] = self._state.seq.copy(), flags[-2]
        info["start"], info["_start"] = self._state.start.copy(), flags[-1]
        info["_reset"] = resetting
        return obs, reward, terminated, truncated, info

    def episode_info(self, slot: int) -> dict[str, Any]:
        """The episode slot ``slot`` plays now, as the single env's reset info describes it (sequence, start, length
        and the task's metadata)."""
        if not self._started:
            raise RuntimeError("episode_info() called before reset(); call reset() first")
        if not 0 <= slot < self.num_envs:
            raise ValueError(f"slot {slot} out of range [0, {self.num_envs})")
        return self.task.episode_meta(self._state, int(slot))

    def render(self):
        return None

    def close_extras(self, **kwargs: Any) -> None:
        pass
