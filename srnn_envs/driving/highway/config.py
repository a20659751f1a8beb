"""Scene and episode settings of the highway scenes (:class:`HighwayConfig`), the scenarios' classes and the
feature names of the st-graph's node and edge types (the meaning of each: the package docstring)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from ..data import STEP_SECONDS

__all__ = [
    "EGO_FEATURES",
    "VEHICLE_FEATURES",
    "ROAD_FEATURES",
    "PAIR_FEATURES",
    "EGO_ROAD_FEATURES",
    "SCENARIOS",
    "scenario_classes",
    "HighwayConfig",
]

EGO_FEATURES = ("speed", "accel", "lane_offset", "lateral_speed", "heading_to_lane", "yaw_rate", "speed_to_limit")
VEHICLE_FEATURES = ("speed", "accel", "lane_offset", "lateral_speed", "heading_to_lane", "lane_to_ego", "same_road")
ROAD_FEATURES = ("lanes", "ego_lane", "left_lane", "right_lane", "intersection", "intersection_distance")
PAIR_FEATURES = ("dx", "dy", "dvx", "dvy", "distance", "cos_dheading", "sin_dheading")
EGO_ROAD_FEATURES = ("lane_offset", "heading_to_lane", "intersection_distance")

SCENARIOS = ("highway", "intersection")
_SCENARIO_CLASSES = {"highway": ("end_action", "lchange", "rchange"), "intersection": ("end_action", "lturn", "rturn")}


def scenario_classes(scenario: str) -> tuple[str, ...]:
    """The maneuver classes a scenario produces (a subset of MANEUVERS)."""
    if scenario not in _SCENARIO_CLASSES:
        raise ValueError(f"scenario must be one of {SCENARIOS}, got {scenario!r}")
    return _SCENARIO_CLASSES[scenario]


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
