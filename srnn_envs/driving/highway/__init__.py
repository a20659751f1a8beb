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
Per class, the Brain4Cars layout of :func:`srnn_envs.driving.data.save_maneuver_dataset`, one row per
step. Inside features (the ego's own motion, Brain4Cars' face features' place): the 7 ego features. Outside
features: the 6 road features, the 3 ego-road features, then for each of the K slots *sorted by distance*
(nearest first) ``present`` and the 7 ego-vehicle edge features (zeros when absent): F = 7 + 9 + 8 K. The names
are in the files' ``feature_names`` (see :func:`flat_feature_names`).

Modules: :mod:`.config` (settings, feature names), :mod:`.scene` (the live highway-env scene and its simulation),
:mod:`.graph` (the st-graph and its extraction from the scene), :mod:`.episodes` (labelled, verified maneuver
episodes), :mod:`.env` (``srnn/HighwayManeuver-v0``), :mod:`.dataset` (data sets in the Brain4Cars layout).
The public names are importable from the package itself (``from srnn_envs.driving.highway import HighwayScene``).
"""

from __future__ import annotations

from .config import (
    EGO_FEATURES,
    EGO_ROAD_FEATURES,
    PAIR_FEATURES,
    ROAD_FEATURES,
    VEHICLE_FEATURES,
    HighwayConfig,
    scenario_classes,
)
from .dataset import (
    dataset_order,
    dataset_summary,
    flat_feature_names,
    flatten_frames,
    generate_dataset,
    generate_episodes,
    write_dataset,
)
from .env import HighwayManeuverEnv, make_env
from .episodes import HighwayEpisode, ManeuverGenerationError, generate_episode
from .graph import highway_graph
from .scene import HighwayScene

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
