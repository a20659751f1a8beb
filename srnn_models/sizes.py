"""The one table of model sizes: ``paper`` / ``small`` / ``tiny`` per task, feeding :class:`~srnn_models.srnn.SRNNConfig`
and the frame-level baselines' layer stacks.

- ``paper``: the published sizes (S-RNN paper, its supplementary, and the baselines' own papers).
- ``small``: about a tenth of the parameters, for CPU runs.
- ``tiny``: seconds, for tests and smoke runs.

A user's own graph (task ``graph``) takes the generic S-RNN rows. Nothing else in the project defines a size.
"""

from __future__ import annotations

from typing import Any

from .srnn import SRNNConfig

__all__ = ["SIZES", "SRNN_SIZES", "FRAME_SIZES", "srnn_config", "frame_layers", "check_size"]

SIZES = ("paper", "small", "tiny")

#: task -> size -> SRNNConfig fields (layer stacks and skip connections)
SRNN_SIZES: dict[str, dict[str, dict[str, Any]]] = {
    # FC(256)-FC(256)-LSTM(512) edgeRNNs; LSTM(512)-FC(256)-FC(100)-FC(out) nodeRNNs with skip connections
    "mocap": {
        "paper": dict(edge_layers=("fc:256", "fc:256", "lstm:512"), node_layers=("lstm:512", "fc:256", "fc:100"), skip=True),
        "small": dict(edge_layers=("fc:64", "lstm:64"), node_layers=("lstm:128", "fc:64"), skip=True),
        "tiny": dict(edge_layers=("fc:16", "lstm:16"), node_layers=("lstm:32", "fc:16"), skip=True),
    },
    # CAD-120: LSTM(128) edgeRNNs, LSTM(256) nodeRNNs
    "cad120": {
        "paper": dict(edge_layers=("lstm:128",), node_layers=("lstm:256",)),
        "small": dict(edge_layers=("lstm:64",), node_layers=("lstm:128",)),
        "tiny": dict(edge_layers=("lstm:16",), node_layers=("lstm:32",)),
    },
    # Brain4Cars (and the highway-env maneuver graphs): LSTM(64) edgeRNNs, RNN(64) nodeRNN
    "brain4cars": {
        "paper": dict(edge_layers=("lstm:64",), node_layers=("rnn:64",)),
        "small": dict(edge_layers=("lstm:16",), node_layers=("rnn:16",)),
        "tiny": dict(edge_layers=("lstm:8",), node_layers=("rnn:8",)),
    },
    # a user's own st-graph: the S-RNN defaults
    "graph": {
        "paper": dict(edge_layers=SRNNConfig.edge_layers, node_layers=SRNNConfig.node_layers),
        "small": dict(edge_layers=("lstm:32",), node_layers=("lstm:64",)),
        "tiny": dict(edge_layers=("lstm:16",), node_layers=("lstm:32",)),
    },
}
SRNN_SIZES["highway"] = SRNN_SIZES["brain4cars"]
SRNN_SIZES["synthetic"] = SRNN_SIZES["graph"]

#: frame-level baseline -> size -> layer stack (the whole frame through one network)
FRAME_SIZES: dict[str, dict[str, tuple[str, ...]]] = {
    # ERD (Fragkiadaki et al. 2015): FC(500)-FC(500)-LSTM(1000)-LSTM(1000)-FC(500)-FC(100)
    "erd": {
        "paper": ("fc:500", "fc:500", "lstm:1000", "lstm:1000", "fc:500", "fc:100"),
        "small": ("fc:128", "fc:128", "lstm:256", "lstm:256", "fc:128", "fc:64"),
        "tiny": ("fc:16", "lstm:32", "fc:16"),
    },
    # LSTM-3LR: three LSTM(1000) layers
    "lstm3lr": {"paper": ("lstm:1000",) * 3, "small": ("lstm:256",) * 3, "tiny": ("lstm:24",) * 3},
    # residual GRU (Martinez et al. 2017): one GRU(1024)
    "rgru": {"paper": ("gru:1024",), "small": ("gru:256",), "tiny": ("gru:32",)},
}


def check_size(size: str) -> str:
    if size not in SIZES:
        raise ValueError(f"unknown size {size!r}; choose from {list(SIZES)}")
    return size


def srnn_config(task: str, size: str, **kw: Any) -> SRNNConfig:
    """The :class:`~srnn_models.srnn.SRNNConfig` of ``task`` at ``size`` (``srnn_config("cad120", "paper")``: the
    paper's activity S-RNN; ``srnn_config("graph", "tiny")``: seconds, for tests); ``kw`` sets the other fields
    (``use_edge_rnns``, ``residual``, ``dropout``, ...)."""
    if task not in SRNN_SIZES:
        raise ValueError(f"no S-RNN sizes for task {task!r}; tasks: {sorted(SRNN_SIZES)}")
    return SRNNConfig(**SRNN_SIZES[task][check_size(size)], **kw)


def frame_layers(model: str, size: str) -> tuple[str, ...]:
    """The layer stack of a frame-level baseline (``erd``, ``lstm3lr``, ``rgru``) at ``size``."""
    if model not in FRAME_SIZES:
        raise ValueError(f"no frame-RNN sizes for {model!r}; models: {sorted(FRAME_SIZES)}")
    return FRAME_SIZES[model][check_size(size)]
