"""Human motion forecasting on Human3.6M (exp-map): loader, synthetic source, st-graph, protocol, metrics, env.

Modules: :mod:`.data` (loader, normalisation, st-graph, synthetic source), :mod:`.protocol` (the standard test
windows), :mod:`.metrics` (Euler-angle error), :mod:`.skeleton` (forward kinematics and pictures), :mod:`.env`
(``srnn/MocapForecast-v0``). No torch here.
"""

from .data import (
    NODE_COLUMNS,
    NODE_TYPES,
    H36MFormatError,
    NormStats,
    downsample,
    frames_to_sequence,
    join_nodes,
    load_h36m,
    load_source,
    mocap_graph,
    split_nodes,
    synthetic_h36m,
)
from .env import MocapForecastTask, ProtocolResult, evaluate_protocol, make_env, make_vector_env
from .skeleton import forward_kinematics, plot_error_vs_horizon, render_gif

__all__ = [
    "NODE_COLUMNS",
    "NODE_TYPES",
    "H36MFormatError",
    "NormStats",
    "downsample",
    "frames_to_sequence",
    "join_nodes",
    "load_h36m",
    "load_source",
    "mocap_graph",
    "split_nodes",
    "synthetic_h36m",
    "MocapForecastTask",
    "ProtocolResult",
    "evaluate_protocol",
    "make_env",
    "make_vector_env",
    "forward_kinematics",
    "plot_error_vs_horizon",
    "render_gif",
]
