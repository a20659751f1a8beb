"""The st-graph of a highway scene (:func:`highway_graph`) and its extraction from the live scene
(:class:`SceneGraphExtraction`: slots by vehicle identity, node, edge and temporal-edge features, masks)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...stgraph import NodeType, STGraph, obs_key
from ..data import MANEUVERS
from .config import EGO_FEATURES, EGO_ROAD_FEATURES, PAIR_FEATURES, ROAD_FEATURES, VEHICLE_FEATURES

__all__ = ["highway_graph", "SceneGraphExtraction"]


def highway_graph(vehicles: int = 5) -> STGraph:
    """The st-graph of a scene with ``vehicles`` slots (see the package docstring)."""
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


class SceneGraphExtraction:
    """The st-graph extraction of :class:`~.scene.HighwayScene` (a mixin: the methods read the scene's state).

    Reads ``config``, ``ego``, ``road``, ``frames`` and the tracking state the scene keeps (``slot_ids``,
    ``_slot_vehicle``, ``_next_id``, ``_ego_prev``, ``_prev_speed``, ``_prev_nodes``, ``_prev_slot_ids``,
    ``_pair_i`` / ``_pair_j``), which the scene clears at construction and at every reset.
    """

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
