"""highway-env 1.12 scenes as labelled maneuver st-graph sequences (``srnn/HighwayManeuver-v0``).

A synthetic, fully observed counterpart of Brain4Cars: an ego vehicle drives a highway-env scene and performs a
maneuver we choose (so classes are balanced); the st-graph of the scene before the maneuver is the input, the
maneuver is the label of the ego node.

## Scenes
* ``scenario="highway"``: highway-env's ``highway-fast-v0`` scene (``HighwayEnvFast``: 5 Hz simulation, collision
  checks on the ego only), ``lanes`` lanes, ``traffic`` IDM/MOBIL vehicles. Classes ``end_action`` (keep the lane),
  ``lchange``, ``rchange``.
* ``scenario="intersection"``: highway-env's ``intersection-v0`` scene (``IntersectionEnv``, run at the same 5 Hz),
  the ego approaching from the south. Classes ``end_action`` (straight through), ``lturn``, ``rturn``.

The ego is highway-env's own :class:`~highway_env.vehicle.behavior.IDMVehicle` (it brakes for the vehicle ahead
and yields at the intersection; highway-env's default ego does neither), with MOBIL lane changes switched off:
we command its lane change (only when the target lane has a safe gap: the follower brakes less than
``IDMVehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED`` and both gaps exceed a time headway) or plan its route to the exit
of the chosen turn. Like a driver, the ego shows its intent before the maneuver: its lateral controller is slower
than highway-env's (``lane_change_seconds``), and within ``approach_distance`` of a turn it slows to the turn's
speed (``turn_speed`` right, ``left_turn_speed`` left) and keeps ``turn_offset`` metres to that side of its lane.

## Labels and the time axis
One step is ``step_seconds`` (0.8 s, as Brain4Cars). The maneuver instant is measured in the simulation, per
5 Hz frame: for a lane change the first frame at which the ego's lane index (``vehicle.lane_index[2]``) differs
from its lane at the command; for a turn or a straight crossing the first frame on an intersection lane
(``("ir0", "il*", 0)``). A sequence is the ``horizon`` seconds (``T = round(horizon / step_seconds)`` steps) just
before that instant; the label is then *verified* against what the vehicle did after it (the lane index it ended
in, the exit lane it took and its heading change: left turns are about -90 degrees, right turns +90 degrees in
highway-env's y-down frame). ``time_to_maneuver[t]`` is the measured time from step t to the maneuver instant;
for ``end_action`` sequences it is ``(T - t) * step_seconds`` as in the Brain4Cars code. An episode whose ego
crashes, whose lane change finds no safe gap or whose maneuver is not verified is drawn again (counted in
``meta["retries"]``); generated data never holds a crashed ego.

## The st-graph (:func:`highway_graph`)
Node types: ``ego`` (1 node, 5 classes: MANEUVERS), ``vehicle`` (K slots ``v0..v{K-1}``), ``road`` (1 context node:
the lanes and the intersection). Spatial edges: ego-vehicle (K), vehicle-vehicle (K (K - 1) / 2), ego-road (1).
Temporal edges: every node to itself. Slots are stable by vehicle identity: a vehicle keeps its slot while it is
among the K nearest (within ``perception_distance``); a freed slot is masked until a new vehicle takes it. Its
temporal edge then starts afresh (``x(t-1) = x(t)``, as for a sequence's first step).

Features (distances in metres, speeds in m/s, angles in radians; ``lat`` is highway-env's lane-lateral
coordinate, positive to the right of the lane's direction):

* ego (7): speed/30, longitudinal acceleration/5, lateral offset in lane/lane width, lateral speed w.r.t. the
  lane/5, heading w.r.t. the lane, yaw rate, speed/lane speed limit.
* vehicle (7): speed/30, acceleration/5, lateral offset/lane width, lateral speed/5, heading w.r.t. its lane,
  lane offset to the ego's lane/2 (same road, clipped to +-2 lanes, else 0), same road as the ego (0/1).
* road (6): lanes/4, ego lane index/(lanes - 1) (0 = leftmost), a lane to the left (0/1), a lane to the right
  (0/1), intersection scene (0/1), distance to the intersection/100 (1 on the highway, 0 once inside).
* ego-vehicle and vehicle-vehicle edges (7), in the frame of the first end (the ego; the lower slot): dx/20,
  dy/20, dvx/10, dvy/10, distance/50, cos and sin of the heading difference.
* ego-road edge (3): lateral offset/lane width, heading w.r.t. the lane, distance to the intersection/100.
* temporal edges: the concatenation [x(t-1), x(t)] (the house default).

## Data set files (:func:`generate_dataset`, ``srnn generate highway``)
Per class, the Brain4Cars layout of :func:`srnn_envs.driving.brain4cars.save_maneuver_dataset`, one row per
step. Inside features (the ego's own motion, Brain4Cars' face features' place): the 7 ego features. Outside
features: the 6 road features, the 3 ego-road features, then for each of the K slots *sorted by distance*
(nearest first) ``present`` and the 7 ego-vehicle edge features (zeros when absent): F = 7 + 9 + 8 K. The names
are in the files' ``feature_names`` (see :func:`flat_feature_names`).
"""

from __future__ import annotations

import math
import time as _time
from collections import deque
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .brain4cars import MANEUVERS, STEP_SECONDS
from ..core import graph_observation_space
from .env import check_flat_action_format
from ..stgraph import NodeType, STGraph, obs_key

__all__ = [
    "HighwayConfig",
    "HighwayScene",
    "HighwayEpisode",
    "HighwayManeuverEnv",
    "ManeuverGenerationError",
    "highway_graph",
    "generate_episode",
    "generate_dataset",
    "generate_episodes",
    "write_dataset",
    "dataset_order",
    "dataset_summary",
    "flatten_frames",
    "flat_feature_names",
    "make_env",
    "scenario_classes",
    "EGO_FEATURES",
    "VEHICLE_FEATURES",
    "ROAD_FEATURES",
    "PAIR_FEATURES",
    "EGO_ROAD_FEATURES",
]

EGO_FEATURES = ("speed", "accel", "lane_offset", "lateral_speed", "heading_to_lane", "yaw_rate", "speed_to_limit")
VEHICLE_FEATURES = ("speed", "accel", "lane_offset", "lateral_speed", "heading_to_lane", "lane_to_ego", "same_road")
ROAD_FEATURES = ("lanes", "ego_lane", "left_lane", "right_lane", "intersection", "intersection_distance")
PAIR_FEATURES = ("dx", "dy", "dvx", "dvy", "distance", "cos_dheading", "sin_dheading")
EGO_ROAD_FEATURES = ("lane_offset", "heading_to_lane", "intersection_distance")

SCENARIOS = ("highway", "intersection")
_SCENARIO_CLASSES = {"highway": ("end_action", "lchange", "rchange"), "intersection": ("end_action", "lturn", "rturn")}
#: the ego enters from the south ("o0"); exits: left = west ("o1"), straight = north ("o2"), right = east ("o3")
_TURN_DESTINATION = {"end_action": "o2", "lturn": "o1", "rturn": "o3"}


def scenario_classes(scenario: str) -> tuple[str, ...]:
    """The maneuver classes a scenario produces (a subset of MANEUVERS)."""
    if scenario not in _SCENARIO_CLASSES:
        raise ValueError(f"scenario must be one of {SCENARIOS}, got {scenario!r}")
    return _SCENARIO_CLASSES[scenario]


class ManeuverGenerationError(RuntimeError):
    """No valid episode (no crash, a safe gap, the maneuver verified) within the allowed tries."""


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


# ---------------------------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class HighwayConfig:
    """Scene and episode settings (validated; unknown keys raise in :meth:`from_kwargs`).

    Attributes:
        scenario: "highway" or "intersection".
        vehicles: K, the vehicle slots of the st-graph (the K nearest vehicles).
        horizon: seconds of observation before the maneuver; T = round(horizon / step_seconds) steps.
        step_seconds: seconds per step (Brain4Cars: 0.8).
        lanes: highway lanes.
        traffic: other vehicles in the scene (highway: ``vehicles_count``, default 20 as highway-fast-v0;
            intersection: ``initial_vehicle_count``, default 10 as intersection-v0).
        density: highway-env's ``vehicles_density`` (highway).
        spawn_probability: new vehicle per step at the intersection.
        simulation_frequency: highway-env frames per second (the fast setting: 5).
        warmup_steps: steps simulated before the observation window may start.
        lookahead: seconds simulated after the window to reach and verify the maneuver.
        lane_change_seconds: time constant of the ego's lateral controller (highway-env's is 0.6 s).
        turn_speed: the ego's target speed (m/s) approaching and taking a right turn (straight: the lane's limit).
        left_turn_speed: the same for a left turn (its radius is larger).
        turn_offset: metres off the lane centre, towards the turn's side, that the ego keeps before a turn.
        approach_distance: metres before the intersection where the ego adapts its speed.
        perception_distance: vehicles farther than this from the ego are not observed.
        max_tries: scene draws per episode before :class:`ManeuverGenerationError`.
    """

    scenario: str = "highway"
    vehicles: int = 5
    horizon: float = 5.6
    step_seconds: float = STEP_SECONDS
    lanes: int = 3
    traffic: int | None = None
    density: float = 1.0
    spawn_probability: float = 0.4
    simulation_frequency: int = 5
    warmup_steps: int = 2
    lookahead: float = 8.0
    lane_change_seconds: float = 3.0
    turn_speed: float = 4.5
    left_turn_speed: float = 6.0
    turn_offset: float = 0.6
    approach_distance: float = 35.0
    perception_distance: float = 100.0
    max_tries: int = 30

    def __post_init__(self) -> None:
        scenario_classes(self.scenario)
        if self.traffic is None:
            object.__setattr__(self, "traffic", 20 if self.scenario == "highway" else 10)
        checks = [
            ("vehicles", self.vehicles >= 1), ("horizon", self.horizon > 0), ("step_seconds", self.step_seconds > 0),
            ("lanes", self.lanes >= 2), ("traffic", self.traffic >= 0), ("density", self.density > 0),
            ("spawn_probability", 0 <= self.spawn_probability <= 1), ("simulation_frequency", self.simulation_frequency >= 1),
            ("warmup_steps", self.warmup_steps >= 0), ("lookahead", self.lookahead > 0),
            ("lane_change_seconds", self.lane_change_seconds > 0), ("turn_speed", self.turn_speed > 0),
            ("left_turn_speed", self.left_turn_speed > 0), ("turn_offset", abs(self.turn_offset) < 1.5),
            ("approach_distance", self.approach_distance >= 0), ("perception_distance", self.perception_distance > 0),
            ("max_tries", self.max_tries >= 1),
        ]
        for name, ok in checks:
            if not ok:
                raise ValueError(f"HighwayConfig: invalid {name}={getattr(self, name)!r}")
        if self.frames_per_step < 1 or abs(self.frames_per_step - self.step_seconds * self.simulation_frequency) > 1e-6:
            raise ValueError(
                f"HighwayConfig: step_seconds={self.step_seconds} must be a whole number of simulation frames "
                f"(simulation_frequency={self.simulation_frequency} Hz)"
            )

    @property
    def frames_per_step(self) -> int:
        return int(round(self.step_seconds * self.simulation_frequency))

    @property
    def steps(self) -> int:
        """T, the steps of one sequence."""
        return max(1, int(round(self.horizon / self.step_seconds)))

    @property
    def classes(self) -> tuple[str, ...]:
        return scenario_classes(self.scenario)

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> "HighwayConfig":
        known = {f.name for f in fields(cls)}
        unknown = set(kwargs) - known
        if unknown:
            raise TypeError(f"HighwayManeuver: unknown argument(s) {sorted(unknown)}; known: {sorted(known)}")
        return cls(**kwargs)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


# ---------------------------------------------------------------------------------------------- the st-graph
def highway_graph(vehicles: int = 5) -> STGraph:
    """The st-graph of a scene with ``vehicles`` slots (see the module docstring)."""
    if vehicles < 1:
        raise ValueError(f"highway_graph: vehicles must be >= 1, got {vehicles}")
    slots = [f"v{k}" for k in range(vehicles)]
    nodes = [("ego", "ego")] + [(s, "vehicle") for s in slots] + [("road", "road")]
    spatial = [("ego", s) for s in slots]
    spatial += [(slots[i], slots[j]) for i in range(vehicles) for j in range(i + 1, vehicles)]
    spatial += [("ego", "road")]
    temporal = [(n, n) for n, _ in nodes]
    ef = {"ego-vehicle": len(PAIR_FEATURES), "ego-road": len(EGO_ROAD_FEATURES)}
    if vehicles > 1:
        ef["vehicle-vehicle"] = len(PAIR_FEATURES)
    return STGraph(
        [
            NodeType("ego", len(EGO_FEATURES), classes=len(MANEUVERS)),
            NodeType("vehicle", len(VEHICLE_FEATURES)),
            NodeType("road", len(ROAD_FEATURES)),
        ],
        nodes,
        spatial,
        temporal,
        ef,
    )


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# ---------------------------------------------------------------------------------------------- the live scene
class HighwayScene:
    """A live highway-env scene with an IDM ego and streaming st-graph extraction.

    ``reset(seed, ...)`` builds the scene, ``advance()`` simulates one step (``frames_per_step`` highway-env frames)
    and ``observe()`` extracts the st-graph of the current instant (node/edge features and masks keyed like the
    env's observation, plus ``slot_ids``). ``observe()`` keeps the previous step's node features for the temporal
    edges, so call it once per step.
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

    # -------------------------------------------------------------- st-graph extraction
    def _vehicle_id(self, v: Any) -> int:
        vid = getattr(v, "_srnn_id", None)
        if vid is None:
            vid = self._next_id
            self._next_id += 1
            v._srnn_id = vid
        return vid

    def _assign_slots(self) -> None:
        ego, c = self.ego, self.config
        others = [v for v in self.road.vehicles if v is not ego]
        if others:
            pos = np.array([v.position for v in others])
            d = np.linalg.norm(pos - ego.position, axis=1)
            order = np.argsort(d, kind="stable")
            near = [others[i] for i in order[: c.vehicles] if d[i] <= c.perception_distance]
        else:
            near = []
        near_ids = {self._vehicle_id(v): v for v in near}
        for k, vid in enumerate(self.slot_ids):
            if vid >= 0 and vid not in near_ids:
                self.slot_ids[k] = -1
                self._slot_vehicle[k] = None
        taken = set(int(i) for i in self.slot_ids if i >= 0)
        free = [k for k in range(c.vehicles) if self.slot_ids[k] < 0]
        for vid, v in near_ids.items():  # in distance order
            if vid in taken:
                continue
            k = free.pop(0)
            self.slot_ids[k] = vid
            self._slot_vehicle[k] = v

    def _lane_state(self, v: Any) -> tuple[float, float, float, float]:
        """(lateral offset / width, lateral speed, heading to lane, lane width) of ``v`` in its lane."""
        lane = v.lane
        s, lat = lane.local_coordinates(v.position)
        dh = float(_wrap(v.heading - lane.heading_at(s)))
        width = float(lane.width_at(s))
        return lat / width, v.speed * math.sin(dh), dh, width

    def _intersection_distance(self) -> float:
        if self.config.scenario != "intersection":
            return 1.0
        ego = self.ego
        if ego.lane_index[0] == "o0":
            return max(0.0, ego.lane.length - ego.lane.local_coordinates(ego.position)[0]) / 100.0
        return 0.0

    def observe(self) -> dict[str, np.ndarray]:
        """The st-graph at the current instant: ``{obs_key(part, type): array}`` (float32 features, int8 masks) and
        ``"slot_ids"`` (K,) int64 (-1 for an empty slot)."""
        c, ego = self.config, self.ego
        K = c.vehicles
        dt_step = c.step_seconds
        self._assign_slots()
        # ego node
        off, lat_v, dh, _ = self._lane_state(ego)
        prev_speed, prev_heading = self._ego_prev if self.frames else (float(ego.speed), float(ego.heading))
        limit = ego.lane.speed_limit or 30.0
        x_ego = np.array(
            [[ego.speed / 30.0, (ego.speed - prev_speed) / dt_step / 5.0, off, lat_v / 5.0, dh,
              float(_wrap(ego.heading - prev_heading)) / dt_step, ego.speed / limit]], dtype=np.float32
        )
        # road node
        _from, _to, _id = ego.lane_index
        n_lanes = len(self.road.network.graph[_from][_to])
        dist_int = self._intersection_distance()
        x_road = np.array(
            [[n_lanes / 4.0, _id / max(n_lanes - 1, 1), float(_id > 0), float(_id < n_lanes - 1),
              float(c.scenario == "intersection"), dist_int]], dtype=np.float32
        )
        # vehicle slots
        mask = self.slot_ids >= 0
        x_veh = np.zeros((K, len(VEHICLE_FEATURES)), dtype=np.float32)
        pos = np.zeros((K, 2))
        vel = np.zeros((K, 2))
        head = np.zeros(K)
        for k in np.flatnonzero(mask):
            v = self._slot_vehicle[k]
            o, lv, h, _ = self._lane_state(v)
            same = v.lane_index[:2] == ego.lane_index[:2]
            prev = self._prev_speed.get(int(self.slot_ids[k]), float(v.speed))
            x_veh[k] = (v.speed / 30.0, (v.speed - prev) / dt_step / 5.0, o, lv / 5.0, h,
                        np.clip(v.lane_index[2] - _id, -2, 2) / 2.0 if same else 0.0, float(same))
            pos[k], vel[k], head[k] = v.position, v.velocity, v.heading
        # relative (pair) features in the frame of the first end
        ce, se = math.cos(ego.heading), math.sin(ego.heading)
        rel_e = self._pair_features(ego.position[None], ego.velocity[None], np.array([ego.heading]),
                                    np.array([[ce, se]]), pos, vel, head)
        rel_e[~mask] = 0.0
        out: dict[str, np.ndarray] = {}
        out[obs_key("node", "ego")] = x_ego
        out[obs_key("node", "vehicle")] = x_veh
        out[obs_key("node", "road")] = x_road
        out[obs_key("edge", "ego-vehicle")] = rel_e.astype(np.float32)
        if K > 1:
            i, j = self._pair_i, self._pair_j
            rot = np.stack([np.cos(head[i]), np.sin(head[i])], axis=1)
            rel_v = self._pair_features(pos[i], vel[i], head[i], rot, pos[j], vel[j], head[j])
            pm = mask[i] & mask[j]
            rel_v[~pm] = 0.0
            out[obs_key("edge", "vehicle-vehicle")] = rel_v.astype(np.float32)
        out[obs_key("edge", "ego-road")] = np.array([[off, dh, dist_int]], dtype=np.float32)
        # temporal edges by identity: [x(t-1), x(t)], restarted for a slot whose vehicle changed
        nodes = {"ego": x_ego, "vehicle": x_veh, "road": x_road}
        prev = self._prev_nodes or nodes
        prev_veh = np.where((self.slot_ids == self._prev_slot_ids)[:, None], prev["vehicle"], x_veh)
        out[obs_key("edge", "ego/temporal")] = np.concatenate([prev["ego"], x_ego], axis=1)
        out[obs_key("edge", "vehicle/temporal")] = np.concatenate([prev_veh, x_veh], axis=1) * mask[:, None]
        out[obs_key("edge", "road/temporal")] = np.concatenate([prev["road"], x_road], axis=1)
        self._prev_nodes = {k: v.copy() for k, v in nodes.items()}
        self._prev_slot_ids = self.slot_ids.copy()
        # masks
        m8 = mask.astype(np.int8)
        out[obs_key("node_mask", "ego")] = np.ones(1, dtype=np.int8)
        out[obs_key("node_mask", "vehicle")] = m8
        out[obs_key("node_mask", "road")] = np.ones(1, dtype=np.int8)
        out[obs_key("edge_mask", "ego-vehicle")] = m8.copy()
        if K > 1:
            out[obs_key("edge_mask", "vehicle-vehicle")] = (mask[self._pair_i] & mask[self._pair_j]).astype(np.int8)
        out[obs_key("edge_mask", "ego-road")] = np.ones(1, dtype=np.int8)
        out[obs_key("edge_mask", "ego/temporal")] = np.ones(1, dtype=np.int8)
        out[obs_key("edge_mask", "vehicle/temporal")] = m8.copy()
        out[obs_key("edge_mask", "road/temporal")] = np.ones(1, dtype=np.int8)
        out["slot_ids"] = self.slot_ids.copy()
        return out

    @staticmethod
    def _pair_features(p1, v1, h1, rot1, p2, v2, h2) -> np.ndarray:
        """(M, 7) features of pairs (first end 1, second end 2) in the first end's frame; rot1 = (cos h1, sin h1)."""
        c, s = rot1[:, 0], rot1[:, 1]
        d = p2 - p1
        dv = v2 - v1
        dx = c * d[:, 0] + s * d[:, 1]
        dy = -s * d[:, 0] + c * d[:, 1]
        dvx = c * dv[:, 0] + s * dv[:, 1]
        dvy = -s * dv[:, 0] + c * dv[:, 1]
        dist = np.hypot(d[:, 0], d[:, 1])
        dh = h2 - h1
        return np.stack([dx / 20.0, dy / 20.0, dvx / 10.0, dvy / 10.0, dist / 50.0, np.cos(dh), np.sin(dh)], axis=1)

    def ego_track(self) -> tuple[float, float, float, float, float]:
        """(time, x, y, heading, speed) of the ego now."""
        e = self.ego
        return (self.time, float(e.position[0]), float(e.position[1]), float(e.heading), float(e.speed))


# ---------------------------------------------------------------------------------------------- episodes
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


# ---------------------------------------------------------------------------------------------- the env
class HighwayManeuverEnv(gym.Env):
    """Maneuver anticipation on live highway-env scenes: ``srnn/HighwayManeuver-v0``.

    ## Description
    Each episode is one maneuver sequence simulated by highway-env (see the module docstring): at reset the scene is
    simulated until the chosen maneuver has happened and been verified, then its T steps before the maneuver are
    played one per step. The agent predicts, at every step, the probability of each of the 5 Brain4Cars maneuvers.

    ## Observation Space
    ``spaces.Dict`` in the house layout: ``"node:ego"`` (1, 7), ``"node:vehicle"`` (K, 7), ``"node:road"`` (1, 6),
    ``"edge:<type>"`` for ego-vehicle (K, 7), vehicle-vehicle (K(K-1)/2, 7), ego-road (1, 3) and the temporal edge
    types, and ``"node_mask:<type>"`` / ``"edge_mask:<type>"`` MultiBinary masks (vehicle slots come and go).

    ## Action Space
    ``Box(0, 1, (5,), float32)``: a score per maneuver in MANEUVERS order (end_action, lchange, rchange, lturn,
    rturn); it is normalised to probabilities (a zero vector counts as uniform).

    ## Rewards
    1 when the most likely maneuver of the action is the episode's label, else 0 (reward = correct prediction).

    ## Episode End
    Terminates after the T-th step (the step just before the maneuver); never truncates.

    ## Arguments
    The fields of :class:`HighwayConfig` (``scenario``, ``vehicles``, ``horizon``, ``traffic``, ...), and
    ``maneuvers``: the classes to draw from (default: all classes of the scenario, uniformly); ``action_format``:
    "flat" only (the action is one Box already, as ``srnn/ManeuverAnticipation-v0``'s).
    ``reset(options={"maneuver": NAME})`` forces one.

    ## Info
    reset: ``maneuver``, ``label``, ``seed``, ``retries``, ``slot_ids``; step: ``label``, ``time_to_maneuver``
    (seconds from this step to the maneuver), ``probabilities``, ``correct``, ``t``, ``slot_ids``.

    ## Version History
    * v0: initial version (highway-env 1.12)
    """

    metadata = {"render_modes": []}

    def __init__(self, maneuvers: Sequence[str] | None = None, render_mode: str | None = None,
                 action_format: str = "flat", **kwargs: Any) -> None:
        check_flat_action_format(action_format)
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported (no rendering; use highway-env directly)")
        self.render_mode = None
        self.config = HighwayConfig.from_kwargs(**kwargs)
        self.maneuvers = tuple(maneuvers) if maneuvers is not None else self.config.classes
        for m in self.maneuvers:
            if m not in self.config.classes:
                raise ValueError(f"maneuvers: {m!r} is not a class of the {self.config.scenario!r} scenario {self.config.classes}")
        self.scene = HighwayScene(self.config)
        self.observation_space = graph_observation_space(self.scene.graph)
        self.action_space = spaces.Box(0.0, 1.0, (len(MANEUVERS),), np.float32)
        self.episode: HighwayEpisode | None = None
        self._t = 0

    @property
    def stgraph(self) -> STGraph:
        return self.scene.graph

    def _obs(self) -> dict[str, np.ndarray]:
        assert self.episode is not None
        frame = self.episode.frames[min(self._t, self.episode.length - 1)]
        return {k: frame[k].copy() for k in self.observation_space.spaces}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options and "maneuver" in options:
            maneuver = str(options["maneuver"])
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
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (len(MANEUVERS),):
            raise ValueError(f"action must hold {len(MANEUVERS)} maneuver scores, got shape {np.shape(action)}")
        a = np.clip(np.nan_to_num(a, nan=0.0), 0.0, None)
        total = a.sum()
        p = a / total if total > 0 else np.full(len(MANEUVERS), 1.0 / len(MANEUVERS))
        ep = self.episode
        t = self._t
        correct = int(np.argmax(p)) == ep.label
        info = {"label": ep.label, "time_to_maneuver": float(ep.time_to_maneuver[t]), "probabilities": p.astype(np.float32),
                "correct": bool(correct), "t": t, "slot_ids": ep.frames[t]["slot_ids"].copy()}
        self._t += 1
        terminated = self._t >= ep.length
        return self._obs(), float(correct), terminated, False, info

    def render(self):
        return None


def make_env(render_mode: str | None = None, **kwargs: Any) -> HighwayManeuverEnv:
    """Entry point of ``srnn/HighwayManeuver-v0``; kwargs are :class:`HighwayConfig` fields and ``maneuvers``."""
    return HighwayManeuverEnv(render_mode=render_mode, **kwargs)


# ---------------------------------------------------------------------------------------------- data sets
def flat_feature_names(vehicles: int) -> tuple[list[str], int]:
    """(names of the flattened per-step features, number of outside features) for K = ``vehicles``."""
    inside = [f"ego_{n}" for n in EGO_FEATURES]
    outside = [f"road_{n}" for n in ROAD_FEATURES] + [f"ego_road_{n}" for n in EGO_ROAD_FEATURES]
    for k in range(vehicles):
        outside += [f"near{k}_present"] + [f"near{k}_{n}" for n in PAIR_FEATURES]
    return inside + outside, len(outside)


def flatten_frames(frames: Sequence[Mapping[str, np.ndarray]], vehicles: int) -> np.ndarray:
    """(T, F) flat features of a sequence of frames (layout: module docstring, names: :func:`flat_feature_names`)."""
    rows = []
    for f in frames:
        rel = f[obs_key("edge", "ego-vehicle")]
        mask = f[obs_key("edge_mask", "ego-vehicle")].astype(bool)
        order = [k for k in np.argsort(rel[:, 4], kind="stable") if mask[k]]  # nearest first (distance/50)
        near = np.zeros((vehicles, 1 + rel.shape[1]), dtype=np.float32)
        for r, k in enumerate(order):
            near[r, 0] = 1.0
            near[r, 1:] = rel[k]
        rows.append(np.concatenate([
            f[obs_key("node", "ego")][0], f[obs_key("node", "road")][0], f[obs_key("edge", "ego-road")][0], near.ravel(),
        ]))
    return np.asarray(rows, dtype=np.float32)


def generate_episodes(
    config: HighwayConfig, episodes: int, seed: int = 0, progress: bool = True, desc: str | None = None,
) -> list[HighwayEpisode]:
    """``episodes`` verified episodes, the scenario's classes in turn (balanced), deterministic given ``seed``."""
    from tqdm.auto import tqdm

    if episodes < 1:
        raise ValueError(f"generate_episodes: episodes must be >= 1, got {episodes}")
    scene = HighwayScene(config)
    rng = np.random.default_rng(seed)
    out = []
    for i in tqdm(range(episodes), disable=not progress, desc=desc or f"highway {config.scenario}", unit="ep"):
        out.append(generate_episode(scene, config.classes[i % len(config.classes)], rng))
    return out


def write_dataset(out: str, episodes: Sequence[HighwayEpisode], vehicles: int, step_seconds: float = STEP_SECONDS) -> list:
    """Write episodes in the Brain4Cars layout (per class, in the given order); returns the paths. The loaded data
    set lists the sequences by class (MANEUVERS order), each class in this order (see :func:`dataset_order`)."""
    from .brain4cars import save_maneuver_dataset

    by_class: dict[str, list[np.ndarray]] = {m: [] for m in MANEUVERS}
    for ep in episodes:
        by_class[ep.maneuver].append(flatten_frames(ep.frames, vehicles))
    names, n_outside = flat_feature_names(vehicles)
    return save_maneuver_dataset(out, by_class, names, n_outside, step_seconds=step_seconds)


def dataset_order(episodes: Sequence[HighwayEpisode]) -> list[int]:
    """Indices of ``episodes`` in the order :func:`load_maneuver_dataset` lists them after :func:`write_dataset`."""
    return sorted(range(len(episodes)), key=lambda i: (episodes[i].label, i))


def dataset_summary(episodes: Sequence[HighwayEpisode], config: HighwayConfig) -> dict[str, Any]:
    """Class counts, flat feature counts (:func:`flat_feature_names`), steps and scene redraws of ``episodes``
    generated with ``config``."""
    names, n_outside = flat_feature_names(config.vehicles)
    return {
        "class_counts": {m: sum(ep.maneuver == m for ep in episodes) for m in MANEUVERS}, "features": len(names),
        "outside_features": n_outside, "steps": config.steps, "step_seconds": config.step_seconds,
        "retries": int(sum(ep.meta["retries"] for ep in episodes)),
    }


def generate_dataset(
    out: str, episodes: int, scenario: str = "highway", vehicles: int = 5, seed: int = 0, progress: bool = True,
    **kwargs: Any,
) -> dict[str, Any]:
    """Write ``episodes`` sequences, classes of the scenario in turn (balanced), in the Brain4Cars layout under
    ``out`` (readable by :func:`srnn_envs.driving.brain4cars.load_maneuver_dataset`). Returns a summary."""
    if episodes < 1:
        raise ValueError(f"generate_dataset: episodes must be >= 1, got {episodes}")
    cfg = HighwayConfig.from_kwargs(scenario=scenario, vehicles=vehicles, **kwargs)
    t0 = _time.perf_counter()
    eps = generate_episodes(cfg, episodes, seed, progress)
    paths = write_dataset(out, eps, vehicles, cfg.step_seconds)
    return {
        "out": str(out), "scenario": scenario, "episodes": episodes, "vehicles": vehicles, "seed": seed,
        **dataset_summary(eps, cfg), "seconds": round(_time.perf_counter() - t0, 3),
        "files": [str(p) for p in paths], "config": cfg.to_dict(),
    }
