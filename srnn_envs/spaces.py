"""The spaces of an st-graph env: its Dict observation space, the flat action space of ``action_format="flat"``
(stable-baselines3) and the batching of a single env's action into one slot of the batched step.

Actions: ``action_format="dict"`` (the default of the Dict-action tasks) takes one entry per output key;
``action_format="flat"`` takes the same values as one flat ``Box`` (regression outputs) or one ``MultiDiscrete``
(label outputs), the keys' values raveled one after the other in the task's output order (:meth:`srnn_envs.core.STGraphTask.
action_parts`), which is what stable-baselines3's algorithms accept; a task with both kinds takes one ``Box`` with
a score per class for each label (:func:`flat_action_space`).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
from gymnasium import spaces

from .stgraph import STGraph, STGraphError, obs_key

__all__ = ["ACTION_FORMATS", "ARRAY_ACTION_KEY", "graph_observation_space", "flat_action_space", "batch_action"]


#: ``"dict"``: one action entry per output key; ``"flat"``: one flat Box / MultiDiscrete (see the module docstring)
ACTION_FORMATS = ("dict", "flat")


def graph_observation_space(graph: STGraph) -> spaces.Dict:
    """The observation space of an st-graph: per node type ``node:<type>`` Box (N, F) and ``node_mask:<type>``
    MultiBinary (N); per edge type ``edge:<type>`` Box (E, F) and ``edge_mask:<type>`` MultiBinary (E)."""
    d: dict[str, spaces.Space] = {}
    for t in graph.node_types:
        n = len(graph.nodes_of_type(t.name))
        d[obs_key("node", t.name)] = spaces.Box(-np.inf, np.inf, (n, t.features), np.float32)
        d[obs_key("node_mask", t.name)] = spaces.MultiBinary(n)
    for e in graph.edge_types:
        m = len(graph.edges_of_type(e.name))
        d[obs_key("edge", e.name)] = spaces.Box(-np.inf, np.inf, (m, e.features), np.float32)
        d[obs_key("edge_mask", e.name)] = spaces.MultiBinary(m)
    return spaces.Dict(d)


def flat_action_space(
    parts: Sequence[tuple[str, spaces.Space]]
) -> tuple[spaces.Space, list[tuple[str, tuple[int, ...], int, int, int | None]]]:
    """One flat space for ordered per-key action spaces, and its layout ``(key, shape, start, stop, classes)``.

    Every part a ``Box``: a ``Box`` of the raveled bounds (regression outputs); every part a ``MultiDiscrete``: a
    ``MultiDiscrete`` of the raveled class counts (labels). Mixed parts (a graph with regression and labelled node
    types): one ``Box``, where each label of a ``MultiDiscrete`` part is given as one score in [0, 1] per class
    (``classes`` in the layout; the label is the argmax, the first on ties).
    """
    if not parts:
        raise STGraphError("action_format='flat': the task has no output to act on")
    labels = all(isinstance(sp, spaces.MultiDiscrete) for _, sp in parts)
    if not all(isinstance(sp, (spaces.Box, spaces.MultiDiscrete)) for _, sp in parts):
        raise STGraphError(f"action_format='flat': parts must be Box or MultiDiscrete, got {[type(sp).__name__ for _, sp in parts]}")
    layout, low, high, start = [], [], [], 0
    for key, sp in parts:
        classes = None
        size = int(np.prod(sp.shape))
        if isinstance(sp, spaces.MultiDiscrete) and not labels:
            classes = int(sp.nvec.flat[0])
            if not (sp.nvec == classes).all():
                raise STGraphError(f"action_format='flat': {key!r} mixes class counts {sorted(set(sp.nvec.flat))}")
            size *= classes
            low.append(np.zeros(size, np.float32))
            high.append(np.ones(size, np.float32))
        elif isinstance(sp, spaces.Box):
            low.append(np.ravel(sp.low))
            high.append(np.ravel(sp.high))
        layout.append((key, tuple(sp.shape), start, start + size, classes))
        start += size
    if labels:
        return spaces.MultiDiscrete(np.concatenate([np.ravel(sp.nvec) for _, sp in parts])), layout
    dtype = np.result_type(*[sp.dtype for _, sp in parts if isinstance(sp, spaces.Box)])  # at least one Box here
    return spaces.Box(np.concatenate(low), np.concatenate(high), (start,), dtype), layout


def unbatch_info(tree: dict[str, Any]) -> dict[str, Any]:
    # the task's info arrays are fresh every step, so slot 0's entries are handed out without a copy; an entry
    # that is slot 0's already (a scalar, an int) as it is
    # (an exact type test: the hooks' arrays are plain ndarrays, and isinstance on every scalar costs more)
    # in place: step_batch's info dict is fresh every step (it writes "t" into it), and replacing values while
    # iterating changes no key, so no second dict is built
    for k, v in tree.items():
        if type(v) is _NDARRAY and v.shape:
            tree[k] = v[0]
    return tree


_NDARRAY = np.ndarray


#: key under which a task's hooks receive an action that is a plain array (a Box action space, not a Dict)
ARRAY_ACTION_KEY = "action"


def batch_action(action: Any, batched: bool = False) -> dict[str, np.ndarray]:
    """An env action -> the dict of (B, ...) arrays the task hooks read: a Dict action keeps its keys, an array
    action (Box, Discrete, ...) is passed under :data:`ARRAY_ACTION_KEY`. ``batched``: the action already has B."""
    # the common types first (dict, ndarray): the Mapping ABC check costs microseconds
    if type(action) is _NDARRAY:
        return {ARRAY_ACTION_KEY: action if batched else action[None]}
    if type(action) is not dict and isinstance(action, np.ndarray):
        a = np.asarray(action)  # a subclass as a plain array
        return {ARRAY_ACTION_KEY: a if batched else a[None]}
    if type(action) is dict or isinstance(action, Mapping):
        if batched:
            return {k: np.asarray(v) for k, v in action.items()}
        return {k: v[None] if type(v) is np.ndarray else np.asarray(v)[None] for k, v in action.items()}
    if isinstance(action, (list, tuple, int, float, np.number)):
        a = np.asarray(action)
        return {ARRAY_ACTION_KEY: a if batched else a[None]}
    raise TypeError(f"action must be a dict keyed like the action space or an array, got {type(action).__name__}")
