"""Recorded highway scenes replayed as a sequence-backed env: the highway st-graph of episodes already simulated.

:func:`episode_sequences` turns :class:`~.episodes.HighwayEpisode` s into :class:`~srnn_envs.batches.STSequence` s
of :func:`~.graph.highway_graph`; :class:`RecordedManeuverTask` plays them, one episode per sequence, through the
house env base (:class:`~srnn_envs.core.STGraphEnv`, and the native vector env
:class:`~srnn_envs.vector.STGraphVectorEnv`: ``reset(options={"sequences": [...]})`` plays a list of episodes in
one batch), so an evaluation plays the same scenes every time without simulating one (``srnn/HighwayManeuver-v0``
simulates a new scene at every reset, and the flattened Brain4Cars-layout data set drops the vehicle nodes).

Contract (that of ``srnn/ManeuverAnticipation-v0`` and ``srnn/HighwayManeuver-v0``):

- observation: the highway st-graph in the house layout (``node:ego`` (1, 7), ``node:vehicle`` (K, 7),
  ``node:road`` (1, 6), the edge types, ``node_mask:*`` / ``edge_mask:*``). A vehicle slot's mask is "present at
  some step of the episode" (:func:`episode_sequences`); absent steps carry zero features and zero edges.
- action: ``Box(0, 1, (5,), float32)``, the probability of each maneuver in MANEUVERS order, checked and
  normalised by :func:`~srnn_envs.driving.env.maneuver_probabilities` (a value outside [0, 1], a NaN or an
  all-zero vector is a ValueError naming the entry).
- reward: ``"correct"`` (default; 1 when the most likely maneuver is the episode's), ``"probability"`` or
  ``"log_probability"`` (floored at log 1e-6) of the episode's maneuver.
- step info: ``label``, ``time_to_maneuver`` (the episode's measured seconds from this step to the maneuver,
  ``HighwayEpisode.time_to_maneuver``), ``probabilities`` (5,) (the normalised action), ``probability`` (of the
  label), ``correct``, ``target:ego``, ``t``. Reset info: ``sequence``, ``start``, ``length``, ``episode`` (index in
  the given list), ``label``, ``maneuver``, ``seed``, ``retries``.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from ...core import ARRAY_ACTION_KEY, EpisodeState, STGraphEnv
from ...stgraph import STGraph, STGraphError, obs_key
from ...batches import STSequence
from ..data import MANEUVERS
from ..env import REWARDS, ManeuverActionTask, check_flat_action_format
from .episodes import HighwayEpisode
from .graph import highway_graph

__all__ = ["episode_sequences", "RecordedManeuverTask", "make_recorded_env", "make_recorded_vector_env"]

EGO = "ego"


def episode_sequences(eps: Sequence[HighwayEpisode], graph: STGraph) -> list[STSequence]:
    """Episodes -> :class:`~srnn_envs.batches.STSequence` s of the highway st-graph: nodes / edges (T, N, F) from the
    frames, ``targets["ego"]`` (T, 1) the episode's maneuver label at every step, ``meta`` the episode's index in
    ``eps``, label, maneuver, scene seed and redraws.

    A vehicle slot's mask is "present at some step": absent steps already carry zero features and zero edges, and
    the ego's prediction does not read the vehicles' nodeRNN outputs, so for the ego this equals the env's
    per-step masks (what streaming ``StructuralRNN.step`` sees)."""

    def part(ep: HighwayEpisode, kind: str, names: list) -> tuple[dict, dict]:
        x = {n: np.stack([f[obs_key(kind, n)] for f in ep.frames]) for n in names}  # [T, N, F]
        m = {n: np.stack([f[obs_key(kind + "_mask", n)] for f in ep.frames]).any(axis=0) for n in names}
        return x, m

    seqs = []
    for i, ep in enumerate(eps):
        nodes, node_mask = part(ep, "node", list(graph.node_type_names))
        edges, edge_mask = part(ep, "edge", [e.name for e in graph.edge_types])
        label = np.full((len(ep.frames), 1), ep.label, dtype=np.int64)
        meta = {"episode": i, "label": int(ep.label), "maneuver": ep.maneuver, "seed": ep.meta.get("seed"),
                "retries": ep.meta.get("retries")}
        seqs.append(STSequence(nodes, edges, node_mask, edge_mask, {EGO: label}, meta))
    return seqs


class RecordedManeuverTask(ManeuverActionTask):
    """Batched episode logic over recorded highway episodes: one env episode is one :class:`HighwayEpisode`.

    Args:
        episodes: the recorded episodes (all with the same K vehicle slots).
        vehicles: K (default: the first episode's slot count); every episode must have it.
        reward: one of :data:`~srnn_envs.driving.env.REWARDS`.
        action_format: "flat" only (the action is one Box already).
    """

    label_type = EGO

    def __init__(self, episodes: Sequence[HighwayEpisode], vehicles: int | None = None, reward: str = "correct",
                 action_format: str = "flat", source: str = "recorded highway episodes") -> None:
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
        check_flat_action_format(action_format)
        if len(episodes) == 0:
            raise STGraphError(f"{source}: no episode to play")
        K = int(episodes[0].frames[0][obs_key("node_mask", "vehicle")].shape[0]) if vehicles is None else int(vehicles)
        for i, ep in enumerate(episodes):
            k = int(ep.frames[0][obs_key("node_mask", "vehicle")].shape[0])
            if k != K:
                raise STGraphError(f"{source}: episode {i} has {k} vehicle slots, expected {K} (one st-graph for all)")
        self.episodes = list(episodes)
        self.reward_kind = reward
        self.classes = tuple(MANEUVERS)
        graph = highway_graph(K)
        super().__init__(graph, episode_sequences(self.episodes, graph), source=source, action_format="flat")
        self._labels = self.bank.targets[EGO][:, 0, 0].astype(np.int64)
        # the measured seconds to the maneuver, one row per (episode, step) as the feature tables
        ttm = np.zeros(self.bank.targets[EGO].shape[:2], dtype=np.float64)
        for i, ep in enumerate(self.episodes):
            ttm[i, : ep.length] = ep.time_to_maneuver
        self._ttm_rows = ttm.reshape(-1)

    def time_to_maneuver(self, state: EpisodeState) -> np.ndarray:
        return self._ttm_rows[self.rows(state)]  # the episode's measured seconds (rows() clips t to the last step)

    def reward_and_info(
        self, state: EpisodeState, action: Mapping[str, np.ndarray], targets: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The maneuver reward and info (:class:`~srnn_envs.driving.env.ManeuverActionTask`), and
        ``probabilities``: the normalised action (B, 5) float32, as ``srnn/HighwayManeuver-v0`` reports it."""
        reward, info = super().reward_and_info(state, action, targets)
        info["probabilities"] = action[ARRAY_ACTION_KEY].astype(np.float32)
        return reward, info


def make_recorded_env(episodes: Sequence[HighwayEpisode], **kwargs: Any) -> STGraphEnv:
    """A single env replaying ``episodes`` (kwargs of :class:`RecordedManeuverTask`); ``reset(options={"sequence":
    i})`` plays episode i, a plain reset draws one uniformly."""
    return STGraphEnv(RecordedManeuverTask(episodes, **kwargs))


def make_recorded_vector_env(episodes: Sequence[HighwayEpisode], num_envs: int = 1, **kwargs: Any):
    """The native vector env (:class:`~srnn_envs.vector.STGraphVectorEnv`) of ``num_envs`` slots replaying
    ``episodes``; ``reset(options={"sequences": [...]})`` gives each slot its episode."""
    from ...vector import STGraphVectorEnv

    return STGraphVectorEnv(RecordedManeuverTask(episodes, **kwargs), num_envs)
