"""What the registry's entry points share: the keyword arguments ``gymnasium.make_vec`` adds for a native vector env.

``gymnasium.make_vec(id, vectorization_mode="vector_entry_point")`` passes the spec's ``max_episode_steps`` to the
vector entry point, and a user may pass ``render_mode``; the native vector envs neither truncate nor render, so
these are checked here (not silently dropped) before the rest goes to the task.
"""

from __future__ import annotations

from typing import Any

__all__ = ["refuse_vector_render", "pop_episode_limit", "check_episode_limit"]


def refuse_vector_render(kwargs: dict[str, Any]) -> None:
    """Drop ``render_mode`` from a vector entry point's kwargs; a mode other than None is an error."""
    mode = kwargs.pop("render_mode", None)
    if mode is not None:
        raise ValueError(f"render_mode={mode!r}: the native vector env does not render; render a single env "
                         "(gymnasium.make(..., render_mode='rgb_array'))")


def pop_episode_limit(kwargs: dict[str, Any]) -> int | None:
    """Take ``max_episode_steps`` (what ``gymnasium.make_vec`` adds from the spec) out of ``kwargs``."""
    return kwargs.pop("max_episode_steps", None)


def check_episode_limit(limit: int | None, length: int, what: str) -> None:
    """A native vector env plays whole episodes of ``length`` steps: a ``max_episode_steps`` below that would cut
    them, which it cannot do (its autoreset follows termination), so it is an error; one at or above is met."""
    if limit is not None and int(limit) < length:
        raise ValueError(
            f"max_episode_steps={limit}: {what} episodes have {length} steps and the native vector env does not "
            "truncate; use vectorization_mode='sync' for a shorter time limit, or the default limit"
        )
