"""The live highway-env scene (:class:`HighwayScene`): highway-env's own scenes with an IDM ego whose lane changes
and turns we command, simulated step by step; its st-graph comes from :class:`~.graph.SceneGraphExtraction`."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from .config import HighwayConfig
from .graph import SceneGraphExtraction, highway_graph

__all__ = ["HighwayScene"]


def _highway_env():
    """Import highway-env lazily: it is the optional ``highway`` extra."""
    try:
        import highway_env  # noqa: F401  (registers highway-env's ids)
        from highway_env.envs.highway_env import HighwayEnvFast
        from highway_env.envs.intersection_env import IntersectionEnv
        from highway_env.vehicle.behavior import IDMVehicle
    except ImportError as err:  # pragma: no cover - depends on the installation
        raise ImportError(
            "srnn/HighwayManeuver-v0 needs highway-env 1.12: install the highway extra "
            "(pip install 'srnn-gym[highway]')"
        ) from err
    return HighwayEnvFast, IntersectionEnv, IDMVehicle


_CLASS_CACHE: dict[str, type] = {}


def _ego_class() -> type:
    """IDMVehicle whose lateral gain is an instance attribute (a human-paced lane change)."""
    if "ego" not in _CLASS_CACHE:
        _, _, IDMVehicle = _highway_env()

        from highway_env import utils

        class EgoIDMVehicle(IDMVehicle):
            """highway-env's IDM vehicle as the ego: IDM braking, no MOBIL (lane changes are commanded), and a
            lateral target ``lateral_bias`` metres off the lane centre (a driver keeping to the side of a turn)."""

            lateral_bias = 0.0

            def steering_control(self, target_lane_index):
                if not self.lateral_bias:
                    return super().steering_control(target_lane_index)
                # ControlledVehicle.steering_control (highway-env 1.12) with the lateral set-point moved
                target_lane = self.road.network.get_lane(target_lane_index)
                lane_coords = target_lane.local_coordinates(self.position)
                lane_next_coords = lane_coords[0] + self.speed * self.TAU_PURSUIT
                lane_future_heading = target_lane.heading_at(lane_next_coords)
                lateral_speed_command = -self.KP_LATERAL * (lane_coords[1] - self.lateral_bias)
                heading_command = np.arcsin(np.clip(lateral_speed_command / utils.not_zero(self.speed), -1, 1))
                heading_ref = lane_future_heading + np.clip(heading_command, -np.pi / 4, np.pi / 4)
                heading_rate_command = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
                slip_angle = np.arcsin(
                    np.clip(self.LENGTH / 2 / utils.not_zero(self.speed) * heading_rate_command, -1, 1)
                )
                steering_angle = np.arctan(2 * np.tan(slip_angle))
                return float(np.clip(steering_angle, -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE))

        _CLASS_CACHE["ego"] = EgoIDMVehicle
    return _CLASS_CACHE["ego"]


def _intersection_vehicle_class() -> type:
    # IntersectionEnv._make_vehicles sets DISTANCE_WANTED / COMFORT_ACC_* on its vehicle *class*; a subclass keeps
    # that change away from IDMVehicle itself (and so from the highway scenes of the same process)
    if "intersection" not in _CLASS_CACHE:
        _, _, IDMVehicle = _highway_env()

        class IntersectionIDMVehicle(IDMVehicle):
            """The intersection scene's traffic."""

        IntersectionIDMVehicle.__module__ = __name__
        _CLASS_CACHE["intersection"] = IntersectionIDMVehicle
    return _CLASS_CACHE["intersection"]


def __getattr__(name: str) -> Any:  # PEP 562: highway-env's class_from_path finds the lazily built class here
    if name == "IntersectionIDMVehicle":
        return _intersection_vehicle_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class HighwayScene(SceneGraphExtraction):
    """A live highway-env scene with an IDM ego and streaming st-graph extraction.

    ``reset(seed, ...)`` builds the scene, ``advance()`` simulates one step (``frames_per_step`` highway-env frames)
    and ``observe()`` extracts the st-graph of the current instant (node/edge features and masks keyed like the
    env's observation, plus ``slot_ids``). ``observe()`` keeps the previous step's node features for the temporal
    edges, so call it once per step. The extraction itself is :class:`~.graph.SceneGraphExtraction`'s.
    """

    def __init__(self, config: HighwayConfig) -> None:
        self.config = config
        self.graph = highway_graph(config.vehicles)
        HighwayEnvFast, IntersectionEnv, _ = _highway_env()
        c = config
        if c.scenario == "highway":
            hw_config = {
                "lanes_count": c.lanes, "vehicles_count": c.traffic, "vehicles_density": c.density,
                "simulation_frequency": c.simulation_frequency, "duration": 10_000, "initial_lane_id": None,
            }
            self.env = HighwayEnvFast(config=hw_config)
        else:
            hw_config = {
                "simulation_frequency": c.simulation_frequency, "duration": 10_000,
                "initial_vehicle_count": max(c.traffic, 1), "spawn_probability": c.spawn_probability,
                "other_vehicles_type": f"{__name__}.IntersectionIDMVehicle",
            }
            self.env = IntersectionEnv(config=hw_config)
        K = c.vehicles
        self._pair_i, self._pair_j = np.triu_indices(K, k=1)
        self.ego = None
        self.slot_ids = np.full(K, -1, dtype=np.int64)
        # (time, lane index) per frame, bounded so a long streaming run does not grow; it spans a whole episode
        steps_kept = c.warmup_steps + c.steps + 3 * int(math.ceil(c.lookahead / c.step_seconds)) + 16
        self.lane_history: deque[tuple[float, Any]] = deque(maxlen=steps_kept * c.frames_per_step)
        self._clear_tracking()

    def _clear_tracking(self) -> None:
        """Clock, vehicle ids, slots and the previous step's features: empty (at construction and each reset)."""
        self.time = 0.0
        self.frames = 0
        self._next_id = 0
        self.slot_ids[:] = -1
        self._slot_vehicle: list[Any] = [None] * self.config.vehicles
        self._prev_nodes: dict[str, np.ndarray] | None = None
        self._prev_slot_ids = self.slot_ids.copy()
        self._prev_speed: dict[int, float] = {}
        self.lane_history.clear()

    # -------------------------------------------------------------- scene set-up
    @property
    def road(self):
        return self.env.road

    def reset(self, seed: int, initial_lane: int | None = None, destination: str | None = None,
              ego_speed: float | None = None) -> None:
        """New scene from highway-env's generator with ``seed``; the ego is replaced by an IDM ego."""
        c = self.config
        if c.scenario == "highway":
            self.env.config["initial_lane_id"] = initial_lane
        self.env.reset(seed=int(seed))
        Ego = _ego_class()
        old = self.env.vehicle
        if c.scenario == "highway":
            ego = Ego.create_from(old)
            ego.target_speed = float(ego_speed if ego_speed is not None else old.speed)
        else:
            lane = self.road.network.get_lane(("o0", "ir0", 0))
            s0 = max(5.0, lane.length - self._approach_length())
            ego = Ego(self.road, lane.position(s0, 0.0), heading=lane.heading_at(s0), speed=lane.speed_limit * 0.9)
            ego.target_speed = lane.speed_limit
            ego.plan_route_to(destination or "o2")
            for v in list(self.road.vehicles):  # as highway-env does for its ego: no vehicle right at the start
                if v is not old and np.linalg.norm(v.position - ego.position) < 20:
                    self.road.vehicles.remove(v)
        ego.enable_lane_change = False
        ego.KP_LATERAL = 1.0 / c.lane_change_seconds
        self.road.vehicles[self.road.vehicles.index(old)] = ego
        self.env.controlled_vehicles = [ego]
        self.ego = ego
        self._clear_tracking()
        self._ego_prev = (float(ego.speed), float(ego.heading))
        self.lane_history.append((0.0, ego.lane_index))

    def _approach_length(self) -> float:
        c = self.config
        return 9.0 * (c.warmup_steps + c.steps + 1.5) * c.step_seconds + 5.0

    # -------------------------------------------------------------- simulation
    def advance(self) -> None:
        """Simulate one step: ``frames_per_step`` highway-env frames (road.act, road.step), traffic spawning at the
        intersection; records the ego's lane index per frame in ``lane_history``."""
        c = self.config
        dt = 1.0 / c.simulation_frequency
        self._ego_prev = (float(self.ego.speed), float(self.ego.heading))
        self._remember_speeds()
        for _ in range(c.frames_per_step):
            if c.scenario == "intersection":
                self._approach_speed()
            self.road.act()
            self.road.step(dt)
            self.frames += 1
            self.time = self.frames * dt
            self.lane_history.append((self.time, self.ego.lane_index))
            if self.ego.crashed:
                break
        self.env.time = self.time
        if c.scenario == "intersection":
            # IntersectionEnv.step's traffic management, without its ego action and observation
            self.env._clear_vehicles()
            self.env._spawn_vehicle(spawn_probability=c.spawn_probability)

    def _approach_speed(self) -> None:
        """Before a turn the ego slows to its turn's speed and keeps to that side of its lane (the cues a driver
        gives); inside the intersection it follows the lane centre at that speed."""
        ego, c = self.ego, self.config
        exits = {r[1] for r in (ego.route or [])}
        turn = "right" if "il3" in exits or "o3" in exits else "left" if "il1" in exits or "o1" in exits else None
        speed = {"right": c.turn_speed, "left": c.left_turn_speed, None: None}[turn]
        yielding = getattr(ego, "is_yielding", False)
        if ego.lane_index[0] == "o0":
            remaining = ego.lane.length - ego.lane.local_coordinates(ego.position)[0]
            if turn is not None and remaining < c.approach_distance:
                ego.lateral_bias = c.turn_offset if turn == "right" else -c.turn_offset
                if not yielding:
                    ego.target_speed = min(ego.target_speed, speed)
        else:
            ego.lateral_bias = 0.0
            if ego.lane_index[0] == "ir0" and not yielding:
                ego.target_speed = min(ego.lane.speed_limit, speed) if speed is not None else ego.lane.speed_limit

    def _remember_speeds(self) -> None:
        self._prev_speed = {getattr(v, "_srnn_id", -1): float(v.speed) for v in self._slot_vehicle if v is not None}

    @property
    def crashed(self) -> bool:
        return bool(self.ego.crashed)

    # -------------------------------------------------------------- lane changes
    def side_lane(self, direction: int):
        """The lane index ``direction`` (-1 left, +1 right) of the ego's lane, or None."""
        _from, _to, _id = self.ego.lane_index
        n = len(self.road.network.graph[_from][_to])
        j = _id + direction
        return (_from, _to, j) if 0 <= j < n else None

    def lane_change_safe(self, lane_index) -> bool:
        """MOBIL's safety criterion plus time-headway gaps in the target lane, and no other vehicle merging there."""
        ego = self.ego
        _, _, IDMVehicle = _highway_env()
        lane = self.road.network.get_lane(lane_index)
        if not lane.is_reachable_from(ego.position):
            return False
        front, rear = self.road.neighbour_vehicles(ego, lane_index)
        if front is not None:
            gap = ego.lane_distance_to(front, lane) - ego.LENGTH
            if gap < 8.0 + 1.0 * ego.speed or ego.acceleration(ego, front) < -1.0:
                return False
        if rear is not None:
            gap = rear.lane_distance_to(ego, lane) - ego.LENGTH
            if gap < 8.0 + 1.0 * rear.speed:
                return False
            if ego.acceleration(ego_vehicle=rear, front_vehicle=ego) < -IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED:
                return False
        for v in self.road.vehicles:
            if v is ego or getattr(v, "target_lane_index", None) != lane_index or v.lane_index == lane_index:
                continue
            if abs(lane.local_coordinates(v.position)[0] - lane.local_coordinates(ego.position)[0]) < 40:
                return False
        return True

    def command_lane_change(self, direction: int) -> bool:
        """Command a lane change (-1 left, +1 right) when the target lane is safe; returns whether it was given."""
        target = self.side_lane(direction)
        if target is None or not self.lane_change_safe(target):
            return False
        self.ego.target_lane_index = target
        return True

    def ego_track(self) -> tuple[float, float, float, float, float]:
        """(time, x, y, heading, speed) of the ego now."""
        e = self.ego
        return (self.time, float(e.position[0]), float(e.position[1]), float(e.heading), float(e.speed))
