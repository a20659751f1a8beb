"""Human motion forecasting on Human3.6M (exp-map): loader, synthetic source, st-graph, protocol, metrics, env.

Modules: :mod:`.data` (file format, loader, normalisation), :mod:`.synthetic` (the embedded synthetic source),
:mod:`.graph` (body-part columns, the st-graph), :mod:`.protocol` (training / test subjects, the standard test
windows), :mod:`.metrics` (Euler-angle error), :mod:`.skeleton` (forward kinematics and pictures), :mod:`.env`
(``srnn/MocapForecast-v0``). No torch here.
"""

from .data import H36MFormatError, NormStats, available_h36m, downsample, load_h36m
from .graph import NODE_COLUMNS, NODE_TYPES, frames_to_sequence, join_nodes, mocap_graph, split_nodes
from .synthetic import synthetic_h36m
from .env import MocapForecastTask, load_source, make_env, make_vector_env
from .evaluate import ProtocolResult, evaluate_protocol
from .skeleton import forward_kinematics, plot_error_vs_horizon, render_gif

__all__ = [
    "NODE_COLUMNS",
    "NODE_TYPES",
    "H36MFormatError",
    "NormStats",
    "available_h36m",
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
