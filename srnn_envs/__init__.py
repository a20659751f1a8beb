"""srnn_envs: spatio-temporal graph problems as Gymnasium environments (no torch needed).

Importing the package registers every env id (lazily, by string entry point); Gymnasium also finds them through
the ``gymnasium.envs`` entry point of this distribution.
"""

from __future__ import annotations

from .stgraph import EdgeType, NodeType, STGraph, STGraphError, STSequence, stack_sequences

__all__ = ["EdgeType", "NodeType", "STGraph", "STGraphError", "STSequence", "stack_sequences", "register_envs", "ENV_IDS"]

#: id -> (entry point, vector entry point, default kwargs)
_ENVS: dict[str, tuple[str, str | None, dict]] = {
    "srnn/SyntheticCoupled-v0": (
        "srnn_envs.synthetic:make_synthetic_env",
        "srnn_envs.synthetic:make_synthetic_vector_env",
        {},
    ),
    "srnn/MocapForecast-v0": ("srnn_envs.mocap.env:make_env", "srnn_envs.mocap.env:make_vector_env", {}),
    "srnn/ActivityAnticipation-v0": ("srnn_envs.activity.env:make_env", "srnn_envs.activity.env:make_vector_env", {}),
    "srnn/ManeuverAnticipation-v0": ("srnn_envs.driving.env:make_env", "srnn_envs.driving.env:make_vector_env", {}),
    "srnn/GraphSequence-v0": ("srnn_envs.graph.env:make_env", "srnn_envs.graph.env:make_vector_env", {"data": None}),
    # a live simulation: no sequence bank to batch, so gymnasium's own vector envs wrap it
    "srnn/HighwayManeuver-v0": ("srnn_envs.driving.highway:make_env", None, {}),
}

ENV_IDS = tuple(_ENVS)


def register_envs() -> None:
    """Register every srnn env id with Gymnasium; calling it again does nothing."""
    from gymnasium.envs.registration import register, registry

    for env_id, (entry, vector_entry, kwargs) in _ENVS.items():
        if env_id in registry:
            continue
        register(id=env_id, entry_point=entry, vector_entry_point=vector_entry, kwargs=dict(kwargs))


register_envs()
