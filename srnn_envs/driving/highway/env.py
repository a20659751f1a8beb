"""``srnn/HighwayManeuver-v0``: maneuver anticipation on live highway-env scenes (:class:`HighwayManeuverEnv`)."""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ...core import batch_action, graph_observation_space
from ...render import RENDER_MODES
from ...stgraph import STGraph
from ..data import MANEUVERS
from ..env import check_flat_action_format, maneuver_probabilities
from .config import HighwayConfig
from .episodes import HighwayEpisode, generate_episode
from .scene import HighwayScene

__all__ = ["HighwayManeuverEnv", "make_env"]


class HighwayManeuverEnv(gym.Env):
    """Maneuver anticipation on live highway-env scenes: ``srnn/HighwayManeuver-v0``.

    ## Description
    Each episode is one maneuver sequence simulated by highway-env (see the package docstring): at reset the scene is
    simulated until the chosen maneuver has happened and been verified, then its T steps before the maneuver are
    played one per step. The agent predicts, at every step, the probability of each of the 5 Brain4Cars maneuvers.

    ## Observation Space
    ``spaces.Dict`` in the house layout: ``"node:ego"`` (1, 7), ``"node:vehicle"`` (K, 7), ``"node:road"`` (1, 6),
    ``"edge:<type>"`` for ego-vehicle (K, 7), vehicle-vehicle (K(K-1)/2, 7), ego-road (1, 3) and the temporal edge
    types, and ``"node_mask:<type>"`` / ``"edge_mask:<type>"`` MultiBinary masks (vehicle slots come and go).

    ## Action Space
    ``Box(0, 1, (5,), float32)``: the probability of each maneuver in MANEUVERS order (end_action, lchange,
    rchange, lturn, rturn; ``from srnn_envs.driving.data import MANEUVERS``), each in [0, 1] with a positive sum,
    normalised by the env to sum 1; anything else (a value outside [0, 1], NaN, an all-zero vector, another
    shape) is a ValueError naming the entry, as for ``srnn/ManeuverAnticipation-v0``.

    ## Rewards
    1 when the most likely maneuver of the action is the episode's label, else 0 (reward = correct prediction).

    ## Episode End
    Terminates after the T-th step (the step just before the maneuver); never truncates.

    ## Arguments
    The fields of :class:`HighwayConfig` (``scenario``, ``vehicles``, ``horizon``, ``traffic``, ...), and
    ``maneuvers``: the classes to draw from (default: all classes of the scenario, uniformly); ``action_format``:
    "flat" only (the action is one Box already, as ``srnn/ManeuverAnticipation-v0``'s).
    ``reset(options={"maneuver": NAME})`` forces one. ``render_mode="rgb_array"``: :meth:`render` returns
    highway-env's own frame of the scene at the current observation (recorded while the reset simulates the
    episode; without a render mode nothing is drawn).

    ## Speed and vectorisation
    There is no native vector env (no sequence bank to batch: every reset simulates a new scene, a few hundred
    milliseconds to seconds, while a step only replays a recorded frame). Run several in
    ``gymnasium.vector.AsyncVectorEnv`` (``gymnasium.make_vec("srnn_envs:srnn/HighwayManeuver-v0", num_envs=N,
    vectorization_mode="async")``), one worker process per core: the resets then simulate in parallel.
    ``benchmarks/env_step.py --envs srnn/HighwayManeuver-v0`` measures episodes per second, single and async.

    ## Info
    reset: ``maneuver``, ``label``, ``seed``, ``retries``, ``slot_ids``; step: ``label``, ``time_to_maneuver``
    (seconds from this step to the maneuver), ``probabilities``, ``correct``, ``t``, ``slot_ids``.

    ## Version History
    * v0: initial version (highway-env 1.12)
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 2}

    def __init__(self, maneuvers: Sequence[str] | None = None, render_mode: str | None = None,
                 action_format: str = "flat", **kwargs: Any) -> None:
        check_flat_action_format(action_format)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            modes = self.metadata["render_modes"]
            raise ValueError(f"render_mode {render_mode!r} is not supported; choose from {modes}")
        self.render_mode = render_mode
        self.config = HighwayConfig.from_kwargs(**kwargs)
        self.maneuvers = tuple(maneuvers) if maneuvers is not None else self.config.classes
        for m in self.maneuvers:
            if m not in self.config.classes:
                raise ValueError(f"maneuvers: {m!r} is not a class of the {self.config.scenario!r} scenario {self.config.classes}")
        self.scene = HighwayScene(self.config)
        if render_mode == "rgb_array":
            self._record_frames()
        self.observation_space = graph_observation_space(self.scene.graph)
        self.action_space = spaces.Box(0.0, 1.0, (len(MANEUVERS),), np.float32)
        self.episode: HighwayEpisode | None = None
        self._t = 0

    @property
    def stgraph(self) -> STGraph:
        return self.scene.graph

    def _record_frames(self) -> None:
        """Every extracted frame of the scene also carries highway-env's picture of it (``frame["rgb"]``), so the
        replayed episode can show the scene of each step (the ego in highway-env's ego colour)."""
        scene = self.scene
        scene.env.render_mode = "rgb_array"
        observe = scene.observe

        from highway_env.vehicle.graphics import VehicleGraphics

        def observe_and_draw() -> dict[str, np.ndarray]:
            frame = observe()
            scene.ego.color = VehicleGraphics.EGO_COLOR  # highway-env draws an IDM vehicle (our ego) blue otherwise
            frame["rgb"] = scene.env.render()
            return frame

        scene.observe = observe_and_draw  # type: ignore[method-assign]

    def _obs(self) -> dict[str, np.ndarray]:
        assert self.episode is not None
        frame = self.episode.frames[min(self._t, self.episode.length - 1)]
        return {k: frame[k].copy() for k in self.observation_space.spaces}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options is not None and (not isinstance(options, dict) or set(options) - {"maneuver"}):
            what = sorted(map(str, set(options) - {"maneuver"})) if isinstance(options, dict) else repr(options)
            raise ValueError(f"reset options: {what} not understood; HighwayManeuver accepts a dict with 'maneuver'")
        if options and "maneuver" in options:
            maneuver = options["maneuver"]
            if maneuver not in self.config.classes:
                raise ValueError(f"reset option 'maneuver'={maneuver!r}: expected one of {list(self.config.classes)}")
        else:
            maneuver = self.maneuvers[int(self.np_random.integers(len(self.maneuvers)))]
        self.episode = generate_episode(self.scene, maneuver, self.np_random)
        self._t = 0
        m = self.episode.meta
        info = {"maneuver": maneuver, "label": self.episode.label, "seed": m["seed"], "retries": m["retries"],
                "slot_ids": self.episode.frames[0]["slot_ids"].copy()}
        return self._obs(), info

    def step(self, action: Any):
        if self.episode is None or self._t >= self.episode.length:
            raise RuntimeError("step() called before reset() or after the episode ended; call reset() first")
        p = maneuver_probabilities(batch_action(action), MANEUVERS)[0]
        ep = self.episode
        t = self._t
        correct = int(np.argmax(p)) == ep.label
        info = {"label": ep.label, "time_to_maneuver": float(ep.time_to_maneuver[t]), "probabilities": p.astype(np.float32),
                "correct": bool(correct), "t": t, "slot_ids": ep.frames[t]["slot_ids"].copy()}
        self._t += 1
        terminated = self._t >= ep.length
        return self._obs(), float(correct), terminated, False, info

    def render(self) -> np.ndarray | None:
        """highway-env's frame of the scene at the current observation, (H, W, 3) uint8 (with
        ``render_mode="rgb_array"``; else None)."""
        if self.render_mode != "rgb_array" or self.episode is None:
            return None
        return self.episode.frames[min(self._t, self.episode.length - 1)]["rgb"].copy()


def make_env(render_mode: str | None = None, **kwargs: Any) -> HighwayManeuverEnv:
    """Entry point of ``srnn/HighwayManeuver-v0``; kwargs are :class:`HighwayConfig` fields and ``maneuvers``."""
    return HighwayManeuverEnv(render_mode=render_mode, **kwargs)
