"""Structural-RNN (Jain, Zamir, Savarese, Saxena, CVPR 2016), vectorised.

:class:`StructuralRNN` is built from an :class:`~srnn_models.architecture.Architecture`: one edgeRNN per semantic
edge type, one nodeRNN per semantic node type, wired as a bipartite graph. For node v and edge type E the edgeRNN
input is the sum of the features of v's incident edges of type E (the paper's s^T F, computed as an index-based
scatter-add over the graph's :class:`~srnn_envs.stgraph.EdgePlan`, so memory is linear in the edge count: no dense
node-by-edge matrix); the nodeRNN reads the concatenation of v's features and the outputs of its edgeRNNs. All
nodes of one type, over the whole batch, go through their nodeRNN in one call; all (node, edge type) pairs of one
edgeRNN likewise. Padded nodes and edges (mask 0) contribute nothing and receive no gradient.

Batches are dicts in the house batch layout (time-major, documented in :func:`srnn_envs.batches.batch_sequences`):
``{"nodes": {type: (T, B, N, F)}, "edges": {etype: (T, B, E, F)}, "node_mask": {type: (B, N)},
"edge_mask": {etype: (B, E)}}``; outputs are ``{type: (T, B, N, out)}`` (logits for classification types).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np
import torch
from torch import Tensor, nn

from srnn_envs.stgraph import STGraph, obs_key

from .architecture import Architecture
from .base import GraphModel, State

__all__ = [
    "SRNNConfig", "LayerStack", "StructuralRNN", "edge_rows", "incident_sum", "to_batch", "observation_to_batch", "State",
    "INPUTS", "check_inputs", "input_differences",
]

#: the defaults of SRNNConfig (what `srnn architecture` builds): LSTM(128) edgeRNNs, LSTM(256) nodeRNNs; the size
#: table srnn_models/sizes.py names them the generic graph's paper size
_DEFAULT = {"edge_layers": ("lstm:128",), "node_layers": ("lstm:256",)}

_LAYER = re.compile(r"^(fc|lstm|gru|rnn):(\d+)$")

#: what a motion model reads of every input tensor: the features as given (``pose``), their change since the
#: previous step (``velocity``: x_t - x_{t-1}, 0 at a sequence's first step), or both concatenated (``both``)
INPUTS = ("pose", "velocity", "both")


def check_inputs(inputs: str, where: str) -> str:
    if inputs not in INPUTS:
        raise ValueError(f"{where}: inputs must be one of {list(INPUTS)}, got {inputs!r}")
    return inputs


def input_differences(xs: Sequence[Tensor], previous: list | None, with_features: bool = False
                      ) -> tuple[list[Tensor], list]:
    """Frame differences of a model's input tensors, streamed: ``xs[k]`` [T, B, ..., F] -> ``x_t - x_{t-1}`` (same
    shape; ``with_features``: ``[x_t, x_t - x_{t-1}]``, [T, B, ..., 2F]), where x_{-1} is the last frame of the
    previous call (``previous``, the state this returns) and the difference at a sequence's first step is 0.

    The state is ``[last_0 (1, B, K_0), ..., last_k, seen (1, B, 1)]`` (each input's last frame flattened, and 1
    where a frame was seen), in the house state layout (batch axis second), so
    :meth:`~srnn_models.base.GraphModel.reset_state` zeroing a slot's rows makes its next difference 0, as at a
    sequence's start. Running a sequence in one call or step by step gives the same differences.
    """
    T, B = xs[0].shape[:2]
    flat = [x.reshape(T, B, -1) for x in xs]
    seen = None if previous is None else previous[-1]
    diffs = []
    for k, (x, f) in enumerate(zip(xs, flat)):
        before = f[:1] if previous is None else previous[k]  # no previous frame: x_0 - x_0 = 0
        d = f - torch.cat([before, f[:-1]], dim=0)
        if seen is not None:  # a reset slot (seen 0) has no previous frame either
            d = torch.cat([d[:1] * seen, d[1:]], dim=0)
        d = d.reshape(x.shape)
        diffs.append(torch.cat([x, d], dim=-1) if with_features else d)
    return diffs, [f[-1:] for f in flat] + [flat[0].new_ones(1, B, 1)]


#: the ways :class:`SRNNConfig` pools a node's incident edges of one type (``edge_pool``)
EDGE_POOLS = ("sum", "mean")


def _parse_layers(layers: Sequence[str], where: str) -> list[tuple[str, int]]:
    out = []
    for spec in layers:
        m = _LAYER.match(str(spec).strip().lower())
        if not m:
            raise ValueError(f"{where}: layer {spec!r} is not of the form fc:N, lstm:N, gru:N or rnn:N")
        out.append((m.group(1), int(m.group(2))))
    if not out:
        raise ValueError(f"{where}: a layer stack needs at least one layer")
    return out


@dataclass(frozen=True)
class SRNNConfig:
    """Layer stacks and options of an S-RNN. Layers are strings ``fc:N``, ``lstm:N``, ``gru:N``, ``rnn:N``.

    Args:
        edge_layers: default stack of every edgeRNN (default: the generic graph's paper size in
            :mod:`srnn_models.sizes`, as ``node_layers``).
        node_layers: default stack of every nodeRNN (an output layer is added after it).
        edge_overrides: per edgeRNN name, a stack that replaces the default.
        node_overrides: per nodeRNN name, a stack that replaces the default.
        skip: skip connections in nodeRNN stacks: every layer after the first also reads the stack's input.
        use_edge_rnns: False gives the paper's "S-RNN without edgeRNNs": the summed edge features of each type go
            straight into the nodeRNN, concatenated with the node features.
        residual: regression outputs are the node's input features plus the predicted change (velocity output);
            needs output size == feature size for those node types.
        dropout: dropout before the output layer.
        edge_dropout: dropout on the edgeRNN outputs where the nodeRNNs read them (training only; no effect
            without edgeRNNs).
        edge_skip: each nodeRNN also reads, beside every edgeRNN output, that edge type's summed features as
            given (what the nodeRNN of S-RNN without edgeRNNs reads in its place); no effect without edgeRNNs.
        edge_pool: how a node's incident edges of one type are pooled into the edgeRNN's input (and, without
            edgeRNNs or with ``edge_skip``, the nodeRNN's): ``sum`` (the paper's s^T F) or ``mean`` (the sum over the
            edges present, mask 1, divided by their number; a node with none reads zeros), so that one edgeRNN
            shared by node types with different numbers of incident edges (CAD-120's human-object edgeRNN: one
            edge per object, up to five per human) reads inputs of one scale.
        split_edge_rnns: an edge type that feeds two node types (a spatial edge between two types: CAD-120's
            human-object) gets one edgeRNN for each instead of the paper's one shared by both ends; the state
            then has one entry per pair (``edge:<edge type>><node type>``). Sharing within a node type stays, so the
            model size still does not grow with the number of nodes. No effect without edgeRNNs.
        inputs: what the edgeRNNs and nodeRNNs read of the node and edge features (:data:`INPUTS`): ``pose`` the
            features as given, ``velocity`` their change since the previous step (computed inside the model, the
            previous step's features kept in the state; 0 at the first step), ``both`` the two concatenated (twice
            the input width). A residual output is still added to the features as given.
    """

    edge_layers: tuple[str, ...] = _DEFAULT["edge_layers"]
    node_layers: tuple[str, ...] = _DEFAULT["node_layers"]
    edge_overrides: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    node_overrides: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    skip: bool = False
    use_edge_rnns: bool = True
    residual: bool = False
    dropout: float = 0.0
    edge_dropout: float = 0.0
    edge_skip: bool = False
    edge_pool: str = "sum"
    split_edge_rnns: bool = False
    inputs: str = "pose"

    def __post_init__(self) -> None:
        check_inputs(self.inputs, "SRNNConfig")
        if self.edge_pool not in EDGE_POOLS:
            raise ValueError(f"SRNNConfig.edge_pool must be one of {EDGE_POOLS}, got {self.edge_pool!r}")
        for name in ("dropout", "edge_dropout"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(f"SRNNConfig.{name} must be in [0, 1), got {getattr(self, name)}")

    def with_(self, **kw: Any) -> "SRNNConfig":
        return replace(self, **kw)

    def to_dict(self) -> dict[str, Any]:
        return {
            "edge_layers": list(self.edge_layers),
            "node_layers": list(self.node_layers),
            "edge_overrides": {k: list(v) for k, v in self.edge_overrides.items()},
            "node_overrides": {k: list(v) for k, v in self.node_overrides.items()},
            "skip": self.skip,
            "use_edge_rnns": self.use_edge_rnns,
            "residual": self.residual,
            "dropout": self.dropout,
            "edge_dropout": self.edge_dropout,
            "edge_skip": self.edge_skip,
            "edge_pool": self.edge_pool,
            "split_edge_rnns": self.split_edge_rnns,
            "inputs": self.inputs,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "SRNNConfig":
        known = set(cls().to_dict())
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"SRNNConfig: unknown key(s) {sorted(unknown)}; known keys {sorted(known)}")
        kw = dict(d)
        for k in ("edge_layers", "node_layers"):
            if k in kw:
                kw[k] = tuple(kw[k])
        for k in ("edge_overrides", "node_overrides"):
            if k in kw:
                kw[k] = {n: tuple(v) for n, v in kw[k].items()}
        return cls(**kw)


class LayerStack(nn.Module):
    """A stack of FC (ReLU) and recurrent layers over (T, M, F) sequences with explicit recurrent state.

    With ``skip``, every layer after the first reads ``[previous output, stack input]``. With ``dense_runs``, every
    run of consecutive recurrent layers is the published motion baselines' multilayer LSTM (RNNexp's
    ``multilayerLSTM(skip_input=True, skip_output=True)``): each layer after the run's first reads ``[previous
    output, run input]``, and the run outputs the concatenation of all its layers' outputs.
    """

    def __init__(self, input_size: int, layers: Sequence[str], skip: bool = False, where: str = "stack",
                 dense_runs: bool = False) -> None:
        super().__init__()
        self.specs = _parse_layers(layers, where)
        if skip and dense_runs:
            raise ValueError(f"{where}: skip and dense_runs are exclusive")
        self.skip = skip
        rec = [kind != "fc" for kind, _ in self.specs]
        # per layer: continues a recurrent run (reads the run input too) / ends one (outputs the run's concatenation)
        self._inside = [dense_runs and r and i > 0 and rec[i - 1] for i, r in enumerate(rec)]
        self._ends = [dense_runs and r and (i + 1 == len(rec) or not rec[i + 1]) for i, r in enumerate(rec)]
        self.layers = nn.ModuleList()
        size = input_size
        run_in = run_out = 0
        for i, (kind, width) in enumerate(self.specs):
            in_size = size + (input_size if skip and i > 0 else 0)
            if dense_runs and rec[i]:
                run_in, run_out = (run_in, run_out + width) if self._inside[i] else (size, width)
                in_size += run_in if self._inside[i] else 0
            if kind == "fc":
                self.layers.append(nn.Linear(in_size, width))
            elif kind == "lstm":
                self.layers.append(nn.LSTM(in_size, width))
            elif kind == "gru":
                self.layers.append(nn.GRU(in_size, width))
            else:
                self.layers.append(nn.RNN(in_size, width, nonlinearity="tanh"))
            size = run_out if self._ends[i] else width
        self.output_size = size

    def forward(self, x: Tensor, state: list | None = None) -> tuple[Tensor, list]:
        # x: [T, M, F] -> y: [T, M, H]; state: one entry per layer (None for FC layers)
        inp = x
        h = x
        new_state: list = []
        run_in, run_outs = h, []
        for i, ((kind, _), layer) in enumerate(zip(self.specs, self.layers)):
            z = torch.cat([h, inp], dim=-1) if self.skip and i > 0 else h
            if self._inside[i]:
                z = torch.cat([h, run_in], dim=-1)
            elif kind != "fc":
                run_in, run_outs = h, []
            if kind == "fc":
                h = torch.relu(layer(z))
                new_state.append(None)
            else:
                s = state[i] if state is not None else None
                h, s = layer(z, s)
                new_state.append(s)
                run_outs.append(h)
            if self._ends[i]:
                h = torch.cat(run_outs, dim=-1)
        return h, new_state


def edge_rows(edges: Tensor, mask: Tensor) -> Tensor:
    """Masked edge features, edge-major: edges [T, B, E, F], mask [B, E] -> rows [E, T, B, F] (one copy).

    Padded edges (mask 0) become zeros, so they add nothing to any sum and receive no gradient. Edge-major rows
    let :func:`incident_sum` add whole contiguous (T*B*F) rows, index_add_'s fast path.
    """
    m = mask.t().to(edges.dtype)[:, None, :, None]  # [E, 1, B, 1]
    xp = edges.permute(2, 0, 1, 3)
    rows = xp.contiguous()
    # in place on the fresh copy; when the permuted view is already contiguous it is the caller's tensor: no in-place
    return rows * m if rows is xp else rows.mul_(m)


def incident_sum(rows: Tensor, blocks: Sequence[tuple[Tensor | None, Tensor]], num_nodes: int) -> Tensor:
    """The paper's s^T F as a scatter-add: ``out[n] = sum of rows[j]`` over the (edge j, node n) incidences.

    rows: [E, ...] (from :func:`edge_rows`) -> [num_nodes, ...]. ``blocks`` are an
    :attr:`srnn_envs.stgraph.EdgePlan.incident` entry as tensors: ``(edge_index or None, node_index)``, None meaning
    every edge in order (no gather). Memory is O((E + N) x row size); a node with no incident edge gets 0.
    """
    flat = rows.reshape(rows.shape[0], -1)
    out = flat.new_zeros(num_nodes, flat.shape[1])
    for edge_index, node_index in blocks:
        out.index_add_(0, node_index, flat if edge_index is None else flat.index_select(0, edge_index))
    return out.reshape((num_nodes,) + rows.shape[1:])


class StructuralRNN(GraphModel):
    """S-RNN from an st-graph. Build with :meth:`from_stgraph`.

    ``forward(batch, state=None) -> (outputs, state)`` runs a whole (T, B, ...) sequence; ``step(obs_batch, state)``
    (from :class:`~srnn_models.base.GraphModel`) runs one time step (T = 1) with explicit state, for env loops.
    Both give the same outputs on the same input.
    """

    def __init__(self, architecture: Architecture, config: SRNNConfig | None = None) -> None:
        super().__init__()
        self.architecture = architecture
        self.graph: STGraph = architecture.graph
        self.config = config or SRNNConfig()
        cfg = self.config
        g = self.graph
        for name in cfg.edge_overrides:
            architecture.edge_rnn(name)  # raises on unknown names
        node_names = {n.name for n in architecture.node_rnns}
        for name in cfg.node_overrides:
            if name not in node_names:
                raise KeyError(f"node_overrides names unknown nodeRNN {name!r}; nodeRNNs: {sorted(node_names)}")
        # the non-zeros of s for every wired pair: the edge plan's (edge index, node index) blocks, as buffers
        # (they follow .to(device)); not persistent, so checkpoints hold only the parameters
        self._wired = list(architecture.wiring)
        self._blocks: dict[tuple[str, str], list[tuple[str | None, str]]] = {}
        for e, v in self._wired:
            names = []
            for k, (edge_idx, node_idx) in enumerate(g.edge_plan.incident[(e, v)]):
                name = self._inc_name(e, v, f"node{k}")
                self.register_buffer(name, torch.from_numpy(node_idx.copy()), persistent=False)
                edge_name = None
                if edge_idx is not None:
                    edge_name = self._inc_name(e, v, f"edge{k}")
                    self.register_buffer(edge_name, torch.from_numpy(edge_idx.copy()), persistent=False)
                names.append((edge_name, name))
            self._blocks[(e, v)] = names
        self.edge_rnns = nn.ModuleDict()
        edge_out: dict[str, int] = {}
        widen = 2 if cfg.inputs == "both" else 1  # both: [features, their differences]
        # the edgeRNN stacks: (edge type, module key, state key, the node types it feeds); one per edge type, or
        # with split_edge_rnns one per (edge type, node type) where an edge type feeds two node types
        self._edge_stacks: list[tuple[str, str, str, tuple[str, ...]]] = []
        for spec in architecture.edge_rnns:
            if cfg.use_edge_rnns:
                fed = architecture.node_types_fed_by(spec.name)
                groups = [(v,) for v in fed] if cfg.split_edge_rnns and len(fed) > 1 else [fed]
                layers = cfg.edge_overrides.get(spec.name, cfg.edge_layers)
                for group in groups:
                    split = len(groups) > 1
                    key = self._key(spec.name) + (f"__for__{self._key(group[0])}" if split else "")
                    where = f"edgeRNN {spec.name}" + (f" (for {group[0]})" if split else "")
                    stack = LayerStack(widen * spec.input_size, layers, where=where)
                    self.edge_rnns[key] = stack
                    self._edge_stacks.append((spec.name, key, f"edge:{spec.name}" + (f">{group[0]}" if split else ""), group))
                edge_out[spec.name] = stack.output_size + (widen * spec.input_size if cfg.edge_skip else 0)
            else:
                edge_out[spec.name] = widen * spec.input_size
        self._state_fed = {state_key: group for _, _, state_key, group in self._edge_stacks}
        self.node_rnns = nn.ModuleDict()
        self.heads = nn.ModuleDict()
        self.dropout = nn.Dropout(cfg.dropout)
        self.edge_dropout = nn.Dropout(cfg.edge_dropout) if cfg.edge_dropout > 0 else None
        for spec in architecture.node_rnns:
            in_size = widen * spec.input_size + sum(edge_out[e] for e in spec.edge_rnns)
            layers = cfg.node_overrides.get(spec.name, cfg.node_layers)
            stack = LayerStack(in_size, layers, skip=cfg.skip, where=f"nodeRNN {spec.name}")
            self.node_rnns[self._key(spec.name)] = stack
            if spec.output_size:
                self.heads[self._key(spec.name)] = nn.Linear(stack.output_size, spec.output_size)
                if cfg.residual and not spec.classification and spec.output_size != spec.input_size:
                    raise ValueError(
                        f"residual output needs output size == feature size for node type {spec.name!r} "
                        f"({spec.output_size} != {spec.input_size})"
                    )

    # names with '/' or '.' cannot be ModuleDict keys
    @staticmethod
    def _key(name: str) -> str:
        return name.replace("/", "__").replace(".", "_").replace("-", "_to_")

    @staticmethod
    def _inc_name(e: str, v: str, part: str) -> str:
        return f"inc_{part}__" + StructuralRNN._key(e) + "__" + StructuralRNN._key(v)

    @classmethod
    def from_stgraph(cls, graph: STGraph, sizes: SRNNConfig | None = None) -> "StructuralRNN":
        return cls(Architecture.from_stgraph(graph), sizes)

    # ------------------------------------------------------------------ forward
    def forward(self, batch: Mapping[str, Mapping[str, Tensor]], state: State | None = None) -> tuple[dict[str, Tensor], State]:
        g = self.graph
        nodes = batch["nodes"]
        node_mask = {k: v.to(nodes[k].dtype) for k, v in batch["node_mask"].items()}
        edges = batch["edges"]
        T, B = next(iter(nodes.values())).shape[:2]
        new_state: State = {}
        if self.config.inputs != "pose":
            nodes, edges, new_state["inputs"] = self._input_features(nodes, edges, None if state is None else state["inputs"])
        # 1) edgeRNN inputs: for each wired (E, V), the sum (edge_pool "mean": the mean) of v's incident edges of type E
        rows: dict[str, Tensor] = {}
        present: dict[str, Tensor] = {}  # edge_pool "mean": the mask of each edge type, edge-major [E, 1, B, 1]
        summed: dict[tuple[str, str], Tensor] = {}
        mean = self.config.edge_pool == "mean"
        for e, v in self._wired:
            if e not in rows:
                rows[e] = edge_rows(edges[e], batch["edge_mask"][e])  # [E, T, B, F], padded edges zero
                if mean:
                    present[e] = batch["edge_mask"][e].t().to(rows[e].dtype)[:, None, :, None]
            blocks = [(None if edge_buf is None else getattr(self, edge_buf), getattr(self, node_buf))
                      for edge_buf, node_buf in self._blocks[(e, v)]]
            pooled = incident_sum(rows[e], blocks, nodes[v].shape[2])  # [N, T, B, F]
            if mean:  # divided by the number of edges present (mask 1) at each node
                pooled = pooled / incident_sum(present[e], blocks, nodes[v].shape[2]).clamp_min(1.0)
            summed[(e, v)] = pooled.permute(1, 2, 0, 3)  # [T, B, N, F]
        # 2) every edgeRNN stack once, over all (node, batch) pairs of all node types it feeds
        # (without edgeRNNs there is no stack: the nodeRNNs read the pooled features themselves)
        edge_outputs: dict[tuple[str, str], Tensor] = {} if self.config.use_edge_rnns else summed
        for e, key, state_key, fed in self._edge_stacks:
            parts = [summed[(e, v)].flatten(1, 2) for v in fed]  # [T, B*N_v, F] (2F with inputs "both")
            x = parts[0] if len(parts) == 1 else torch.cat(parts, dim=1)
            y, st = self.edge_rnns[key](x, None if state is None else state[state_key])
            new_state[state_key] = st
            if self.edge_dropout is not None:
                y = self.edge_dropout(y)
            offset = 0
            for v, p in zip(fed, parts):
                n_v = nodes[v].shape[2]
                out_v = y[:, offset : offset + p.shape[1]].reshape(T, B, n_v, -1)
                if self.config.edge_skip:  # the summed features beside the edgeRNN's output (what w/o edgeRNNs reads)
                    out_v = torch.cat([out_v, summed[(e, v)]], dim=-1)
                edge_outputs[(e, v)] = out_v
                offset += p.shape[1]
        # 3) every nodeRNN once, over all nodes of its type across the batch
        outputs: dict[str, Tensor] = {}
        for spec in self.architecture.node_rnns:
            v = spec.node_type
            xv = nodes[v] * node_mask[v][None, :, :, None]  # [T, B, N, F]
            z = torch.cat([xv] + [edge_outputs[(e, v)] for e in spec.edge_rnns], dim=-1)
            n_v = z.shape[2]
            h, st = self.node_rnns[self._key(v)](z.reshape(T, B * n_v, -1), None if state is None else state[f"node:{v}"])
            new_state[f"node:{v}"] = st
            if not spec.output_size:
                continue
            out = self.heads[self._key(v)](self.dropout(h)).reshape(T, B, n_v, -1)
            if self.config.residual and not spec.classification:
                out = out + (xv if self.config.inputs == "pose" else batch["nodes"][v] * node_mask[v][None, :, :, None])
            outputs[v] = out * node_mask[v][None, :, :, None]  # padded nodes: zero output, no gradient
        return outputs, new_state

    def _input_features(self, nodes: Mapping[str, Tensor], edges: Mapping[str, Tensor], previous: list | None
                        ) -> tuple[dict[str, Tensor], dict[str, Tensor], list]:
        """The node and edge features the stacks read under ``config.inputs`` "velocity" or "both" (each input's
        differences, or [features, differences]), and the new "inputs" state (:func:`input_differences`)."""
        names = [("n", v) for v in self.graph.node_type_names] + [("e", s.name) for s in self.architecture.edge_rnns]
        xs = [nodes[n] if kind == "n" else edges[n] for kind, n in names]
        diffs, st = input_differences(xs, previous, with_features=self.config.inputs == "both")
        out: dict[str, dict[str, Tensor]] = {"n": {}, "e": {}}
        for (kind, n), d in zip(names, diffs):
            out[kind][n] = d
        return out["n"], out["e"], st

    def state_rows(self, key: str, keep: Tensor) -> Tensor:
        if key == "inputs":
            return keep  # input_differences' state: one row per sample
        # the M axis of a stack's state is [B*N_v for v in fed], batch-major within each node type
        kind, name = key.split(":", 1)
        fed = self._state_fed[key] if kind == "edge" else (name,)
        return torch.cat([keep.repeat_interleave(len(self.graph.nodes_of_type(v))) for v in fed])


def to_batch(arrays: Mapping[str, Any], device: torch.device | str | None = None) -> dict[str, Any]:
    """A numpy batch (from :func:`srnn_envs.batches.batch_sequences`) -> the same dict of tensors: masks and
    ``time_mask`` bool, float arrays float32, integer targets as they are."""
    out: dict[str, Any] = {}
    for part, d in arrays.items():
        if part == "time_mask":
            t = torch.as_tensor(d if isinstance(d, Tensor) else np.asarray(d)).bool()
            out[part] = t.to(device) if device is not None else t
            continue
        conv = {}
        for k, v in d.items():
            v = np.asarray(v)
            # a read-only array (the activity env's borrowed rows) is copied: torch shares only writable memory
            t = torch.as_tensor(v if v.flags.writeable else v.copy())
            if part in ("node_mask", "edge_mask"):
                t = t.bool()
            elif t.is_floating_point():
                t = t.float()
            conv[k] = t.to(device) if device is not None else t
        out[part] = conv
    return out


def observation_to_batch(
    graph: STGraph, obs: Mapping[str, Any], device: torch.device | str | None = None
) -> dict[str, dict[str, Tensor]]:
    """An env observation (single: (N, F); vector: (B, N, F)) -> a step batch with a batch axis (B, N, F)."""
    key0 = obs_key("node", graph.node_type_names[0])
    single = np.asarray(obs[key0]).ndim == 2

    def get(part: str, name: str) -> np.ndarray:
        a = np.asarray(obs[obs_key(part, name)])
        return a[None] if single else a

    arrays = {
        "nodes": {t: get("node", t) for t in graph.node_type_names},
        "edges": {e.name: get("edge", e.name) for e in graph.edge_types},
        "node_mask": {t: get("node_mask", t) for t in graph.node_type_names},
        "edge_mask": {e.name: get("edge_mask", e.name) for e in graph.edge_types},
    }
    return to_batch(arrays, device)
