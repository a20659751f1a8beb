"""srnn_envs: spatio-temporal graph problems as Gymnasium environments (no torch needed).

Importing the package registers every env id (lazily, by string entry point). Gymnasium 1.x no longer loads the
``gymnasium.envs`` entry point of installed distributions, so ``gymnasium.make("srnn/...")`` alone fails with
"Namespace srnn not found" unless ``srnn_envs`` was imported; name the module in the id instead, which imports it::

    gymnasium.make("srnn_envs:srnn/SyntheticCoupled-v0")
    gymnasium.make_vec("srnn_envs:srnn/SyntheticCoupled-v0", num_envs=8, vectorization_mode="vector_entry_point")

``spec.max_episode_steps`` is set where every episode has the same length: the registered defaults' length
(:data:`EPISODE_STEPS`). ``gymnasium.make`` then wraps a ``TimeLimit`` of that many steps, which also reports
``truncated=True`` on the last step (where the env terminates); an env made with other lengths (``horizon=``,
``seed_frames=``, ``length=``) keeps that registered limit unless ``gymnasium.make(..., max_episode_steps=N)`` gives
its own (``-1``: none), so pass it for episodes longer than the registered ones. The activity and maneuver envs
play episodes as long as their sequences (videos of 4 to 16 segments; a maneuver data set's steps): no limit.
"""

from __future__ import annotations

from .batches import STSequence, batch_sequences, stack_sequences
from .edge_plan import EdgePlan
from .stgraph import EdgeType, NodeType, STGraph, STGraphError

__all__ = [
    "EdgePlan", "EdgeType", "NodeType", "STGraph", "STGraphError", "STSequence", "batch_sequences", "stack_sequences", "register_envs", "ENV_IDS",
    "EPISODE_STEPS",
]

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

#: ``spec.max_episode_steps`` of the ids whose episodes all have one length with the registered defaults:
#: ``length`` (40), ``seed_frames + horizon - 1`` (50 + 100 - 1; 20 + 10 - 1), ``round(horizon / 0.8 s)`` (5.6 s)
EPISODE_STEPS: dict[str, int] = {
    "srnn/SyntheticCoupled-v0": 40,
    "srnn/MocapForecast-v0": 149,
    "srnn/GraphSequence-v0": 29,
    "srnn/HighwayManeuver-v0": 7,
}


def register_envs() -> None:
    """Register every srnn env id with Gymnasium; calling it again does nothing."""
    from gymnasium.envs.registration import register, registry

    for env_id, (entry, vector_entry, kwargs) in _ENVS.items():
        if env_id in registry:
            continue
        register(id=env_id, entry_point=entry, vector_entry_point=vector_entry, kwargs=dict(kwargs),
                 max_episode_steps=EPISODE_STEPS.get(env_id))


register_envs()
