"""Labelled maneuver episodes (:func:`generate_episode`): simulate a scene until the chosen maneuver happened, then
verify the label against what the ego did and cut the T steps before the maneuver instant."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..data import MANEUVERS
from .config import HighwayConfig
from .scene import HighwayScene

__all__ = ["HighwayEpisode", "ManeuverGenerationError", "generate_episode"]

#: the ego enters from the south ("o0"); exits: left = west ("o1"), straight = north ("o2"), right = east ("o3")
_TURN_DESTINATION = {"end_action": "o2", "lturn": "o1", "rturn": "o3"}


class ManeuverGenerationError(RuntimeError):
    """No valid episode (no crash, a safe gap, the maneuver verified) within the allowed tries."""


@dataclass
class HighwayEpisode:
    """One labelled sequence: T observation frames (dicts like the env's observation, plus ``slot_ids``), the label
    (index into MANEUVERS), the time to the maneuver per step, and ``meta`` (seed, retries, the ego's track over
    the whole simulated run and the lane/exit facts the label was verified with)."""

    frames: list[dict[str, np.ndarray]]
    label: int
    time_to_maneuver: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def length(self) -> int:
        return len(self.frames)

    @property
    def maneuver(self) -> str:
        return MANEUVERS[self.label]


class _Rejected(Exception):
    pass


def generate_episode(scene: HighwayScene, maneuver: str, rng: np.random.Generator) -> HighwayEpisode:
    """Simulate scenes until one yields a verified ``maneuver`` episode; raises :class:`ManeuverGenerationError`
    after ``config.max_tries`` draws. Deterministic given ``rng``'s state."""
    c = scene.config
    if maneuver not in c.classes:
        raise ValueError(f"maneuver {maneuver!r} is not produced by the {c.scenario!r} scenario; choose from {c.classes}")
    reasons: dict[str, int] = {}
    for attempt in range(c.max_tries):
        seed = int(rng.integers(2**31 - 1))
        try:
            if c.scenario == "highway":
                ep = _highway_episode(scene, maneuver, seed, rng)
            else:
                ep = _intersection_episode(scene, maneuver, seed)
        except _Rejected as why:
            reasons[str(why)] = reasons.get(str(why), 0) + 1
            continue
        ep.meta.update({"seed": seed, "retries": attempt, "rejected": dict(reasons), "scenario": c.scenario,
                        "ego_crashed": scene.crashed})
        return ep
    raise ManeuverGenerationError(
        f"no valid {maneuver!r} episode in {c.max_tries} scene draws ({c.scenario}, traffic={c.traffic}); "
        f"rejections: {reasons}"
    )


def _run_steps(scene: HighwayScene, frames: list, track: list, n: int) -> None:
    for _ in range(n):
        scene.advance()
        if scene.crashed:
            raise _Rejected("ego crashed")
        frames.append(scene.observe())
        track.append(scene.ego_track())


def _window_before(instant: float, c: HighwayConfig) -> tuple[int, int]:
    """(first, last) step of the T-step window just before ``instant`` (frames[i] is at time i * step; the last
    one strictly before the instant); rejects a window that overlaps the warm-up."""
    last = int(math.floor(instant / c.step_seconds + 1e-9))
    if instant - last * c.step_seconds < 1e-9:
        last -= 1
    first = last - c.steps + 1
    if first < c.warmup_steps:
        raise _Rejected("window overlaps the warm-up")
    return first, last


def _highway_episode(scene: HighwayScene, maneuver: str, seed: int, rng: np.random.Generator) -> HighwayEpisode:
    c = scene.config
    T, step = c.steps, c.step_seconds
    direction = {"end_action": 0, "lchange": -1, "rchange": +1}[maneuver]
    lanes = range(max(0, -direction), c.lanes - max(0, direction))
    initial = int(rng.choice(list(lanes)))
    scene.reset(seed, initial_lane=initial, ego_speed=float(rng.uniform(22.0, 28.0)))
    frames = [scene.observe()]
    track = [scene.ego_track()]
    start_lane = scene.ego.lane_index
    if direction == 0:
        _run_steps(scene, frames, track, c.warmup_steps + T - 1)
        window = frames[c.warmup_steps: c.warmup_steps + T]
        end_time = track[c.warmup_steps + T - 1][0] + step
        _run_steps(scene, frames, track, int(math.ceil(c.lookahead / step)))
        lanes_seen = {li for _, li in scene.lane_history}
        if lanes_seen != {start_lane}:
            raise _Rejected("ego left its lane")
        ttm = (T - np.arange(T)) * step
        meta = {"start_lane": start_lane[2], "end_lane": scene.ego.lane_index[2], "maneuver_time": float(end_time)}
    else:
        # keep the lane for the warm-up, the whole window and a random extra delay, then wait for a safe gap
        _run_steps(scene, frames, track, c.warmup_steps + T - 1 + int(rng.integers(0, 4)))
        max_wait = int(math.ceil(c.lookahead / step))
        for _ in range(max_wait):
            if scene.command_lane_change(direction):
                break
            _run_steps(scene, frames, track, 1)
        else:
            raise _Rejected("no safe gap")
        command_step = len(frames) - 1
        command_time = scene.time
        cross_time = None
        for _ in range(max_wait):
            _run_steps(scene, frames, track, 1)
            changed = [t for t, li in scene.lane_history if t > command_time and li != start_lane]
            if changed:
                cross_time = changed[0]
                break
        if cross_time is None:
            raise _Rejected("lane change not completed")
        new_lane = [li for t, li in scene.lane_history if t == cross_time][0]
        if new_lane[:2] != start_lane[:2] or new_lane[2] - start_lane[2] != direction:
            raise _Rejected("wrong lane reached")
        # settle in the new lane (verification data for the track), then cut the window before the crossing
        _run_steps(scene, frames, track, int(math.ceil(c.lane_change_seconds / step)))
        first, last = _window_before(cross_time, c)
        window = frames[first: last + 1]
        ttm = cross_time - np.arange(first, last + 1) * step
        meta = {"start_lane": start_lane[2], "end_lane": scene.ego.lane_index[2], "maneuver_time": float(cross_time),
                "command_time": float(command_time), "command_step": command_step, "window_start": first}
    meta["track"] = np.asarray(track, dtype=np.float64)
    return HighwayEpisode(window, MANEUVERS.index(maneuver), np.asarray(ttm, dtype=np.float64), meta)


def _intersection_episode(scene: HighwayScene, maneuver: str, seed: int) -> HighwayEpisode:
    c = scene.config
    T, step = c.steps, c.step_seconds
    destination = _TURN_DESTINATION[maneuver]
    scene.reset(seed, destination=destination)
    frames = [scene.observe()]
    track = [scene.ego_track()]
    max_steps = c.warmup_steps + T + int(math.ceil(c.lookahead / step)) + 10
    enter_time = exit_lane = None
    for _ in range(max_steps):
        _run_steps(scene, frames, track, 1)
        if enter_time is None:
            inside = [t for t, li in scene.lane_history if li[0] == "ir0"]
            if inside:
                enter_time = inside[0]
        if enter_time is not None and scene.ego.lane_index[0].startswith("il"):
            exit_lane = scene.ego.lane_index
            _run_steps(scene, frames, track, 2)  # drive out a little: the heading after the turn
            break
    if enter_time is None:
        raise _Rejected("ego never entered the intersection")
    if exit_lane is None:
        raise _Rejected("ego never left the intersection")
    if exit_lane[1] != destination:
        raise _Rejected("wrong exit")
    first, last = _window_before(enter_time, c)
    ttm = enter_time - np.arange(first, last + 1) * step
    meta = {"entry": "o0", "exit": exit_lane[1], "maneuver_time": float(enter_time), "window_start": first,
            "track": np.asarray(track, dtype=np.float64)}
    return HighwayEpisode(frames[first: last + 1], MANEUVERS.index(maneuver), np.asarray(ttm, dtype=np.float64), meta)
