"""Baselines of the S-RNN paper's motion experiments, all behind the StructuralRNN interface.

Every model here is a :class:`srnn_models.base.GraphModel` (``forward(batch, state) -> (outputs, state)``, and from
the base ``step(batch, state)``, ``reset_state(state, keep)``, ``num_parameters()``), like
:class:`srnn_models.srnn.StructuralRNN`: it reads batches in the house data
shape (``{"nodes": {type: (T, B, N, F)}, "node_mask": {type: (B, N)}, ...}``) and emits per-node-type outputs
``{type: (T, B, N, out)}``, so :class:`srnn_models.predictor.ModelPredictor` plays any of them.

- :class:`FrameRNN`: a recurrent network on the whole frame (the concatenation of every node's features, in the
  graph's node-type then node order). Its presets (:meth:`FrameRNNConfig.preset`; the layer stacks at the
  ``paper``, ``small`` and ``tiny`` sizes are rows of :data:`srnn_models.sizes.FRAME_SIZES`) are

  * ``erd``: Fragkiadaki et al., ICCV 2015, as configured in the S-RNN paper's supplementary: encoder FC(500)-FC(500),
    LSTM(1000)-LSTM(1000), decoder FC(500)-FC(100)-FC(out);
  * ``lstm3lr``: three LSTM(1000) layers and a linear output (Fragkiadaki et al.'s LSTM-3LR);
  * both with the LSTMs wired as in the authors' code (``dense``: every LSTM after the first also reads the LSTMs'
    input, and the layer above reads all the LSTMs' outputs concatenated) and an absolute (not residual) output;
  * ``rgru``: Martinez, Black, Romero, CVPR 2017 ("On human motion prediction using recurrent neural networks"):
    one GRU(1024) with a linear output added to the input frame (residual / velocity output). The paper's
    sequence-to-sequence model with a tied encoder and decoder is exactly this cell run over the seed frames and
    then on its own predictions, which is how the forecasting env plays it; it is *trained* on its own predictions
    with :func:`srnn_models.motion.closed_loop_loss`.

- :class:`ZeroVelocity`: predicts the last seen frame (Martinez et al.'s zero-velocity baseline); no parameters.
- :func:`build_model`: every predictor by name (``srnn``, ``srnn-noedge``, ``erd``, ``lstm3lr``, ``rgru``,
  ``zero-velocity``) at the ``paper``, ``small`` or ``tiny`` size, and :func:`model_spec` / :func:`model_from_spec`
  to rebuild one from a checkpoint.

Only :mod:`srnn_envs.stgraph` is imported from the envs: the models work on any st-graph whose regression node types
predict their own next features.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import torch
from torch import Tensor, nn

from srnn_envs.stgraph import STGraph

from .base import GraphModel, State
from .sizes import FRAME_SIZES, check_size, frame_layers, srnn_config
from .srnn import LayerStack, SRNNConfig, StructuralRNN, _parse_layers, check_inputs, input_differences

__all__ = [
    "FrameRNNConfig",
    "FrameRNN",
    "ZeroVelocity",
    "MODEL_NAMES",
    "build_model",
    "model_spec",
    "model_from_spec",
]


# ---------------------------------------------------------------------------------------------------- frame layout
def _frame_layout(graph: STGraph) -> tuple[list[tuple[str, int, int, int]], int, int]:
    """[(node type, N, F, out)] in graph order, total input width, total output width."""
    layout = []
    d_in = d_out = 0
    for t in graph.node_types:
        n = len(graph.nodes_of_type(t.name))
        out = 0 if t.is_classification else (t.output or 0)
        if t.is_classification:
            raise ValueError(
                f"frame models regress node features; node type {t.name!r} is a classification type"
            )
        layout.append((t.name, n, t.features, out))
        d_in += n * t.features
        d_out += n * out
    return layout, d_in, d_out


def _concat_frame(batch: Mapping[str, Mapping[str, Tensor]], layout: Sequence[tuple[str, int, int, int]]) -> Tensor:
    # nodes[type]: [T, B, N, F] -> x: [T, B, sum N*F], padded nodes zeroed
    parts = []
    for name, n, f, _ in layout:
        x = batch["nodes"][name]
        m = batch["node_mask"][name].to(x.dtype)[None, :, :, None]
        parts.append((x * m).reshape(x.shape[0], x.shape[1], n * f))
    return torch.cat(parts, dim=-1)


def _split_frame(
    y: Tensor, batch: Mapping[str, Mapping[str, Tensor]], layout: Sequence[tuple[str, int, int, int]]
) -> dict[str, Tensor]:
    # y: [T, B, sum N*out] -> {type: [T, B, N, out]}, padded nodes zeroed
    out: dict[str, Tensor] = {}
    offset = 0
    T, B = y.shape[:2]
    for name, n, _, o in layout:
        if not o:
            continue
        part = y[..., offset : offset + n * o].reshape(T, B, n, o)
        m = batch["node_mask"][name].to(y.dtype)[None, :, :, None]
        out[name] = part * m
        offset += n * o
    return out


# ---------------------------------------------------------------------------------------------------- FrameRNN
@dataclass(frozen=True)
class FrameRNNConfig:
    """A whole-frame recurrent model: a layer stack (``fc:N`` ReLU, ``lstm:N``, ``gru:N``, ``rnn:N``) and a linear
    output layer.

    Args:
        layers: the stack between the frame and the output layer.
        residual: the output is the input frame plus the predicted change (velocity output).
        dropout: dropout before the output layer.
        kind: a label saved with checkpoints (``erd``, ``lstm3lr``, ``rgru`` or ``frame``).
        dense: every run of consecutive recurrent layers is the authors' multilayer LSTM (each layer after the
            first also reads the run's input; the run outputs all its layers' outputs concatenated:
            ``LayerStack(dense_runs=True)``), as ERD and LSTM-3LR are built in the S-RNN code (RNNexp
            ``trainDRA.py``); the ``erd`` and ``lstm3lr`` presets set it. A checkpoint without the field is a plain
            stack (False).
        inputs: what the stack reads of the frame (:data:`srnn_models.srnn.INPUTS`): ``pose`` the frame,
            ``velocity`` its change since the previous step (0 at the first step; the previous frame kept in the
            state), ``both`` the two concatenated. A residual output is still added to the frame.
    """

    layers: tuple[str, ...] = FRAME_SIZES["lstm3lr"]["paper"]
    residual: bool = False
    dropout: float = 0.0
    kind: str = "frame"
    dense: bool = False
    inputs: str = "pose"

    def __post_init__(self) -> None:
        _parse_layers(self.layers, f"FrameRNNConfig({self.kind})")
        check_inputs(self.inputs, f"FrameRNNConfig({self.kind})")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"FrameRNNConfig: dropout must be in [0, 1), got {self.dropout}")

    @classmethod
    def preset(cls, kind: str, size: str = "paper", **kw: Any) -> "FrameRNNConfig":
        """The ``erd``, ``lstm3lr`` or ``rgru`` stack at ``size`` (:data:`srnn_models.sizes.FRAME_SIZES`); ``kw``
        sets the other fields. The residual GRU defaults to a velocity output (``residual=True``); ERD and LSTM-3LR
        to the authors' dense multilayer LSTM (``dense=True``)."""
        if kind == "rgru":
            kw.setdefault("residual", True)
        else:
            kw.setdefault("dense", True)
        return cls(layers=frame_layers(kind, size), kind=kind, **kw)

    @classmethod
    def erd(cls, size: str = "paper", **kw: Any) -> "FrameRNNConfig":
        """Fragkiadaki's ERD (FC-FC-LSTM-LSTM-FC-FC), by default at the S-RNN paper's sizes."""
        return cls.preset("erd", size, **kw)

    @classmethod
    def lstm3lr(cls, size: str = "paper", **kw: Any) -> "FrameRNNConfig":
        """LSTM-3LR: three LSTM layers."""
        return cls.preset("lstm3lr", size, **kw)

    @classmethod
    def rgru(cls, size: str = "paper", **kw: Any) -> "FrameRNNConfig":
        """Martinez et al.'s residual GRU: one GRU, velocity output."""
        return cls.preset("rgru", size, **kw)

    def to_dict(self) -> dict[str, Any]:
        return {"layers": list(self.layers), "residual": self.residual, "dropout": self.dropout, "kind": self.kind,
                "dense": self.dense, "inputs": self.inputs}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "FrameRNNConfig":
        known = {"layers", "residual", "dropout", "kind", "dense", "inputs"}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"FrameRNNConfig: unknown key(s) {sorted(unknown)}; known keys {sorted(known)}")
        kw = dict(d)
        if "layers" in kw:
            kw["layers"] = tuple(kw["layers"])
        return cls(**kw)


class FrameRNN(GraphModel):
    """A recurrent network over the whole frame (ERD, LSTM-3LR, residual GRU); see the module docstring.

    ``forward(batch, state=None) -> (outputs, state)``: outputs ``{type: (T, B, N, out)}``; ``state`` is one entry
    per layer of the stack (None for FC layers; the LSTM's (h, c) or the GRU's h, each (1, B, H)).
    """

    def __init__(self, graph: STGraph, config: FrameRNNConfig | None = None) -> None:
        super().__init__()
        self.graph = graph
        self.config = config or FrameRNNConfig()
        self.layout, self.input_size, self.output_size = _frame_layout(graph)
        if self.config.residual and self.input_size != self.output_size:
            raise ValueError(
                f"residual output needs the frame's output size == its feature size ({self.output_size} != "
                f"{self.input_size}); every regression node type must predict its own features"
            )
        if self.config.residual:
            for name, _, f, o in self.layout:
                if o != f:
                    raise ValueError(f"residual output needs output size == feature size for node type {name!r} ({o} != {f})")
        widen = 2 if self.config.inputs == "both" else 1  # both: [frame, its difference]
        self.stack = LayerStack(widen * self.input_size, self.config.layers, where=f"{self.config.kind} stack",
                                dense_runs=self.config.dense)
        self.dropout = nn.Dropout(self.config.dropout)
        self.head = nn.Linear(self.stack.output_size, self.output_size)

    def forward(self, batch: Mapping[str, Mapping[str, Tensor]], state: State | None = None) -> tuple[dict[str, Tensor], State]:
        x = _concat_frame(batch, self.layout)  # [T, B, D_in]
        new_state: State = {}
        z = x
        if self.config.inputs != "pose":
            (z,), new_state["inputs"] = input_differences([x], None if state is None else state["inputs"],
                                                          with_features=self.config.inputs == "both")
        h, new_state["frame"] = self.stack(z, None if state is None else state["frame"])  # [T, B, H]
        y = self.head(self.dropout(h))  # [T, B, D_out]
        if self.config.residual:
            y = y + x
        return _split_frame(y, batch, self.layout), new_state


# ---------------------------------------------------------------------------------------------------- zero velocity
class ZeroVelocity(GraphModel):
    """The zero-velocity baseline: the prediction of the next frame is the current (last seen) frame.

    No parameters are learnt. It keeps one zero-size parameter only so that code asking a model for its device
    (``next(model.parameters()).device``) works; ``num_parameters()`` is 0. Its state is always ``{}``.
    """

    def __init__(self, graph: STGraph) -> None:
        super().__init__()
        self.graph = graph
        self.layout, d_in, d_out = _frame_layout(graph)
        for name, _, f, o in self.layout:
            if o and o != f:
                raise ValueError(f"zero-velocity needs output size == feature size for node type {name!r} ({o} != {f})")
        self._device_anchor = nn.Parameter(torch.zeros(0), requires_grad=False)

    def forward(self, batch: Mapping[str, Mapping[str, Tensor]], state: State | None = None) -> tuple[dict[str, Tensor], State]:
        out = {}
        for name, _, _, o in self.layout:
            if not o:
                continue
            x = batch["nodes"][name]  # [T, B, N, F]
            out[name] = x * batch["node_mask"][name].to(x.dtype)[None, :, :, None]
        return out, {}


# ---------------------------------------------------------------------------------------------------- registry
MODEL_NAMES = ("srnn", "srnn-noedge", "erd", "lstm3lr", "rgru", "zero-velocity")


def build_model(name: str, graph: STGraph, size: str = "paper", residual: bool | None = None, dropout: float = 0.0,
                inputs: str = "pose") -> nn.Module:
    """A predictor by name for ``graph`` at one of :data:`srnn_models.sizes.SIZES` (task ``mocap``'s rows).

    Args:
        name: one of :data:`MODEL_NAMES`.
        size: ``paper`` (the published sizes), ``small`` (about a tenth of the parameters, for CPU runs) or
            ``tiny`` (seconds, for tests); the layer stacks are those of :mod:`srnn_models.sizes`.
        residual: velocity output; default False for S-RNN, ERD and LSTM-3LR, True for the residual GRU.
        dropout: dropout before the output layer.
        inputs: what a trainable model reads (:data:`srnn_models.srnn.INPUTS`: ``pose``, ``velocity``, ``both``);
            zero-velocity takes only ``pose``.
    """
    if name not in MODEL_NAMES:
        raise ValueError(f"unknown model {name!r}; choose from {list(MODEL_NAMES)}")
    check_size(size)
    check_inputs(inputs, f"build_model({name!r})")
    if name == "zero-velocity":
        if inputs != "pose":
            raise ValueError(f"zero-velocity reads the pose only; inputs {inputs!r} does not apply to it")
        return ZeroVelocity(graph)
    if name in ("srnn", "srnn-noedge"):
        cfg = srnn_config("mocap", size, use_edge_rnns=(name == "srnn"), residual=bool(residual), dropout=dropout,
                          inputs=inputs)
        return StructuralRNN.from_stgraph(graph, cfg)
    kw = {} if residual is None else {"residual": bool(residual)}
    return FrameRNN(graph, FrameRNNConfig.preset(name, size, dropout=dropout, inputs=inputs, **kw))


def model_spec(model: nn.Module) -> dict[str, Any]:
    """A JSON-able description from which :func:`model_from_spec` rebuilds the (untrained) model."""
    if isinstance(model, StructuralRNN):
        return {"class": "StructuralRNN", "config": model.config.to_dict(), "graph": model.graph.to_dict()}
    if isinstance(model, FrameRNN):
        return {"class": "FrameRNN", "config": model.config.to_dict(), "graph": model.graph.to_dict()}
    if isinstance(model, ZeroVelocity):
        return {"class": "ZeroVelocity", "config": {}, "graph": model.graph.to_dict()}
    raise TypeError(f"model_spec: unsupported model class {type(model).__name__}")


def model_from_spec(spec: Mapping[str, Any]) -> nn.Module:
    """Rebuild a model from :func:`model_spec`'s dictionary (weights are loaded separately)."""
    for key in ("class", "config", "graph"):
        if key not in spec:
            raise ValueError(f"model spec: missing field {key!r}; expected 'class', 'config' and 'graph'")
    graph = STGraph.from_dict(spec["graph"], source="model spec graph")
    cls = spec["class"]
    if cls == "StructuralRNN":
        return StructuralRNN.from_stgraph(graph, SRNNConfig.from_dict(spec["config"]))
    if cls == "FrameRNN":
        return FrameRNN(graph, FrameRNNConfig.from_dict(spec["config"]))
    if cls == "ZeroVelocity":
        return ZeroVelocity(graph)
    raise ValueError(f"model spec: unknown class {cls!r}; expected StructuralRNN, FrameRNN or ZeroVelocity")
