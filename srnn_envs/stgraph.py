"""The spatio-temporal graph (st-graph): the problem statement that Structural-RNN turns into a model.

An :class:`STGraph` declares node types (feature size and output), the nodes with their type, the spatial edges
between nodes and the temporal edges (usually a node to itself one step later). Edges are grouped into *semantic
edge types* by the pair of node types they join; spatial and temporal edges never share a type. The graph is pure
data (numpy only): ``srnn_models.architecture`` derives the S-RNN from it.

Edge-type names, which graph files and observation keys use:

- spatial edge between types A and B: ``"A-B"`` with A <= B alphabetically (``"arm-torso"``);
- temporal edge from type A to type B: ``"A/temporal"`` when A == B, else ``"A-B/temporal"``.

Default edge features (when a graph file gives no ``edge_features`` size): the concatenation of the two end nodes'
features. For a spatial edge the end in the alphabetically first type comes first (declaration order breaks ties);
for a temporal edge (u at t-1) -> (v at t) it is ``[x_u(t-1), x_v(t)]``, with ``x(-1) = x(0)``.

The data shape (one sequence, numpy: :class:`srnn_envs.batches.STSequence`; a batch adds B after T, see
:func:`srnn_envs.batches.batch_sequences`):

- ``nodes[node_type]``: (T, N_type, F_type) float32, nodes in declaration order;
- ``edges[edge_type]``: (T, E_type, F_edge) float32, edges in declaration order;
- ``node_mask[node_type]``: (N_type,) bool, ``edge_mask[edge_type]``: (E_type,) bool (an edge is masked when either
  end is masked);
- ``targets[node_type]``: (T, N_type, output) float32 for regression, (T, N_type) int64 for classes.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .edge_plan import EdgePlan

__all__ = [
    "STGraphError",
    "NodeType",
    "EdgeType",
    "STGraph",
    "spatial_edge_type_name",
    "temporal_edge_type_name",
    "EdgePlan",
    "obs_key",
]


def obs_key(part: str, name: str) -> str:
    """Observation key for ``part`` in {node, edge, node_mask, edge_mask} and a node- or edge-type name."""
    return f"{part}:{name}"


class STGraphError(ValueError):
    """A graph specification is invalid. The message names the offending field and what was expected."""


def spatial_edge_type_name(a: str, b: str) -> str:
    """Name of the spatial edge type joining node types ``a`` and ``b`` (unordered)."""
    a, b = sorted((a, b))
    return f"{a}-{b}"


def temporal_edge_type_name(a: str, b: str) -> str:
    """Name of the temporal edge type from node type ``a`` (at t-1) to node type ``b`` (at t)."""
    return f"{a}/temporal" if a == b else f"{a}-{b}/temporal"


@dataclass(frozen=True)
class NodeType:
    """A semantic node type.

    Args:
        name: the type's name (``"human"``, ``"arm"``).
        features: size of each node's feature vector.
        output: regression size (``int``) of the per-node prediction, or ``None`` for a type that predicts nothing.
        classes: number of classes when the node type is labelled (mutually exclusive with ``output``).
    """

    name: str
    features: int
    output: int | None = None
    classes: int | None = None

    def __post_init__(self) -> None:
        where = f"node type {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise STGraphError(f"node type name must be a non-empty string, got {self.name!r}")
        if "/" in self.name or "-" in self.name:
            raise STGraphError(f"{where}: names may not contain '-' or '/' (they build edge-type names)")
        if not _is_pos_int(self.features):
            raise STGraphError(f"{where}: 'features' must be a positive integer, got {self.features!r}")
        for k in ("features", "output", "classes"):
            if getattr(self, k) is not None and _is_pos_int(getattr(self, k)) and getattr(self, k) > MAX_SIZE:
                raise STGraphError(f"{where}: '{k}' {getattr(self, k)} is past the largest size a graph may declare "
                                   f"({MAX_SIZE:,}); the arrays of one step would not fit in memory")
        if self.output is not None and self.classes is not None:
            raise STGraphError(f"{where}: give either a regression 'output' size or 'classes', not both")
        if self.output is not None and not _is_pos_int(self.output):
            raise STGraphError(f"{where}: 'output' must be a positive integer, got {self.output!r}")
        if self.classes is not None and (not _is_pos_int(self.classes) or self.classes < 2):
            raise STGraphError(f"{where}: 'classes' must be an integer >= 2, got {self.classes!r}")

    @property
    def is_classification(self) -> bool:
        return self.classes is not None

    @property
    def output_size(self) -> int:
        """Width of the model's per-node output: the regression size or the number of classes (0 for none)."""
        return self.classes if self.classes is not None else (self.output or 0)

    def to_json(self) -> dict[str, Any]:
        out: Any = {"classes": self.classes} if self.classes is not None else self.output
        return {"features": self.features, "output": out}


@dataclass(frozen=True)
class EdgeType:
    """A semantic edge type: all edges of one kind (spatial/temporal) joining the same pair of node types."""

    name: str
    kind: str  # "spatial" or "temporal"
    node_types: tuple[str, str]
    features: int

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind, "node_types": list(self.node_types), "features": self.features}


#: the largest feature, output or class count a graph may declare (a bigger one is a typo, not a problem)
MAX_SIZE = 1_000_000


def _is_pos_int(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool) and x > 0


@dataclass(frozen=True)
class STGraph:
    """A validated st-graph. Build it with the constructor, :meth:`from_dict` or :meth:`from_json`.

    Args:
        node_types: the semantic node types.
        nodes: ``(node name, node type name)`` pairs in order (a mapping is accepted too).
        spatial_edges: ``(a, b)`` node-name pairs, undirected.
        temporal_edges: ``(a, b)`` pairs: node a at t-1 to node b at t (``(v, v)`` for the usual self edge).
        edge_features: feature size per edge-type name; types not named get the concatenation default.

    Validation and derivation work on integer index arrays, so they cost time and memory linear in the number of
    edges (a 2000-node graph with 195k spatial edges builds in well under a second); the per-type index arrays are
    kept in :attr:`edge_plan`.
    """

    node_types: tuple[NodeType, ...]
    nodes: tuple[tuple[str, str], ...]
    spatial_edges: tuple[tuple[str, str], ...] = ()
    temporal_edges: tuple[tuple[str, str], ...] = ()
    edge_features: Mapping[str, int] = field(default_factory=dict)

    def __init__(
        self,
        node_types: Iterable[NodeType],
        nodes: Mapping[str, str] | Iterable[tuple[str, str]],
        spatial_edges: Iterable[Sequence[str]] = (),
        temporal_edges: Iterable[Sequence[str]] = (),
        edge_features: Mapping[str, int] | None = None,
    ) -> None:
        nt = tuple(node_types)
        node_items = list(nodes.items()) if isinstance(nodes, Mapping) else [tuple(p) for p in nodes]
        object.__setattr__(self, "node_types", nt)
        object.__setattr__(self, "nodes", tuple((str(a), str(b)) for a, b in node_items))
        object.__setattr__(self, "edge_features", dict(edge_features or {}))
        raw = {"spatial_edges": _edge_list(spatial_edges), "temporal_edges": _edge_list(temporal_edges)}
        for field_name, edges in raw.items():
            for i, e in enumerate(edges):
                _check_pair(e, field_name, i)
        self._validate_nodes()
        node_index = {name: i for i, (name, _) in enumerate(self.nodes)}
        index = {k: self._edge_index(edges, k, node_index) for k, edges in raw.items()}
        # the stored pairs reuse the node-name strings, so the caller's (e.g. a parsed JSON file's) can be freed
        names = [n for n, _ in self.nodes]
        for field_name, idx in index.items():
            pairs = tuple(zip([names[i] for i in idx[:, 0].tolist()], [names[i] for i in idx[:, 1].tolist()]))
            object.__setattr__(self, field_name, pairs)
        self._derive(index["spatial_edges"], index["temporal_edges"])

    # ------------------------------------------------------------------ validation and derived tables
    def _validate_nodes(self) -> None:
        if not self.node_types:
            raise STGraphError("empty graph: 'node_types' declares no node type")
        if not self.nodes:
            raise STGraphError("empty graph: 'nodes' declares no node")
        seen_types: set[str] = set()
        for t in self.node_types:
            if not isinstance(t, NodeType):
                raise STGraphError(f"node_types must hold NodeType objects, got {type(t).__name__}")
            if t.name in seen_types:
                raise STGraphError(f"duplicate node type {t.name!r} in 'node_types'")
            seen_types.add(t.name)
        seen_nodes: set[str] = set()
        for name, tname in self.nodes:
            if name in seen_nodes:
                raise STGraphError(f"duplicate node {name!r} in 'nodes'")
            if tname not in seen_types:
                raise STGraphError(
                    f"node {name!r} has unknown node type {tname!r}; declared node types: {sorted(seen_types)}"
                )
            seen_nodes.add(name)

    def _edge_index(self, edges: Sequence[Sequence[Any]], field_name: str, node_index: Mapping[str, int]) -> np.ndarray:
        """(E, 2) int64 node indices (into ``self.nodes``) of validated edges; raises on the first bad edge."""
        E = len(edges)
        idx = np.empty((E, 2), dtype=np.int64)
        for k in (0, 1):
            idx[:, k] = np.fromiter((node_index.get(str(e[k]), -1) for e in edges), dtype=np.int64, count=E)
        missing = (idx < 0).any(axis=1)
        if field_name == "spatial_edges":
            self_loop = idx[:, 0] == idx[:, 1]
            key = np.sort(idx, axis=1)  # undirected: {a, b} == {b, a}
        else:
            self_loop = np.zeros(E, dtype=bool)
            key = idx
        duplicate = np.ones(E, dtype=bool)
        duplicate[np.unique(key[:, 0] * len(self.nodes) + key[:, 1], return_index=True)[1]] = False
        bad = np.flatnonzero(missing | self_loop | duplicate)
        if bad.size:
            i = int(bad[0])  # the first bad edge in declaration order, as a reader scanning the file finds it
            a, b = (str(x) for x in edges[i])
            if missing[i]:
                end = a if idx[i, 0] < 0 else b
                raise STGraphError(f"{field_name}[{i}] = [{a!r}, {b!r}] refers to missing node {end!r}")
            if self_loop[i]:
                raise STGraphError(f"{field_name}[{i}] = [{a!r}, {b!r}] is a self loop; use temporal_edges")
            raise STGraphError(f"{field_name}[{i}] = [{a!r}, {b!r}] is a duplicate edge")
        return idx

    def _derive(self, spatial: np.ndarray, temporal: np.ndarray) -> None:
        types = {t.name: t for t in self.node_types}
        names = [t.name for t in self.node_types]
        node_type = dict(self.nodes)
        nodes_of: dict[str, list[str]] = {t.name: [] for t in self.node_types}
        for name, tname in self.nodes:
            nodes_of[tname].append(name)
        K = len(names)
        type_id = np.array([names.index(t) for _, t in self.nodes], dtype=np.int64)  # (N,)
        local = np.empty(len(self.nodes), dtype=np.int64)  # (N,) index of each node within its type
        for k in range(K):
            sel = type_id == k
            local[sel] = np.arange(int(sel.sum()))
        alpha = np.argsort(np.argsort(np.array(names, dtype=object)))  # rank of each type name, alphabetically
        edge_types: dict[str, EdgeType] = {}
        ends: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for kind, idx in (("spatial", spatial), ("temporal", temporal)):
            a, b = idx[:, 0], idx[:, 1]
            if kind == "spatial":
                # store ends so that the alphabetically first type comes first (feature layout)
                swap = alpha[type_id[a]] > alpha[type_id[b]]
                a, b = np.where(swap, b, a), np.where(swap, a, b)
            code = type_id[a] * K + type_id[b]
            codes, first = np.unique(code, return_index=True)
            order = np.argsort(code, kind="stable")  # stable: edges keep declaration order within a type
            groups = np.split(order, np.searchsorted(code[order], codes)[1:])
            for g in np.argsort(first):  # edge types in order of first appearance
                ta, tb = names[int(codes[g]) // K], names[int(codes[g]) % K]
                name = spatial_edge_type_name(ta, tb) if kind == "spatial" else temporal_edge_type_name(ta, tb)
                default = types[ta].features + types[tb].features
                feats = self.edge_features.get(name, default)
                edge_types[name] = EdgeType(name, kind, (ta, tb), int(feats) if _is_pos_int(feats) else feats)
                ends[name] = (local[a[groups[g]]], local[b[groups[g]]])
        for name, size in self.edge_features.items():
            if name not in edge_types:
                raise STGraphError(
                    f"edge_features names edge type {name!r}, which no edge of the graph has; "
                    f"edge types: {sorted(edge_types)}"
                )
            if not _is_pos_int(size):
                raise STGraphError(f"edge_features[{name!r}] must be a positive integer, got {size!r}")
            if size > MAX_SIZE:
                raise STGraphError(f"edge_features[{name!r}] {size} is past the largest size a graph may declare "
                                   f"({MAX_SIZE:,}); the arrays of one step would not fit in memory")
        object.__setattr__(self, "_types", types)
        object.__setattr__(self, "_node_type", node_type)
        object.__setattr__(self, "_nodes_of", {k: tuple(v) for k, v in nodes_of.items()})
        object.__setattr__(self, "_edge_types", edge_types)
        object.__setattr__(self, "_edges_of", {})  # edges_of_type's name pairs, built on first request
        wiring = [(e.name, t) for e in edge_types.values() for t in names if t in e.node_types]
        object.__setattr__(self, "_plan", EdgePlan.build(
            {t: len(v) for t, v in nodes_of.items()}, edge_types, ends, wiring))

    # ------------------------------------------------------------------ queries
    @property
    def node_type_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.node_types)

    def node_type(self, name: str) -> NodeType:
        try:
            return self._types[name]  # type: ignore[attr-defined]
        except KeyError:
            raise STGraphError(f"unknown node type {name!r}; node types: {list(self._types)}") from None  # type: ignore[attr-defined]

    def type_of(self, node: str) -> str:
        """The node type name of node ``node``."""
        try:
            return self._node_type[node]  # type: ignore[attr-defined]
        except KeyError:
            raise STGraphError(f"unknown node {node!r}") from None

    def nodes_of_type(self, node_type: str) -> tuple[str, ...]:
        return self._nodes_of[node_type]  # type: ignore[attr-defined]

    @property
    def edge_types(self) -> tuple[EdgeType, ...]:
        """Semantic edge types: spatial ones first (in order of first appearance), then temporal ones."""
        return tuple(self._edge_types.values())  # type: ignore[attr-defined]

    def edge_type(self, name: str) -> EdgeType:
        try:
            return self._edge_types[name]  # type: ignore[attr-defined]
        except KeyError:
            raise STGraphError(f"unknown edge type {name!r}; edge types: {list(self._edge_types)}") from None  # type: ignore[attr-defined]

    @property
    def edge_plan(self) -> EdgePlan:
        """The graph's :class:`EdgePlan` (index arrays of every edge type and wired pair), built once."""
        return self._plan  # type: ignore[attr-defined]

    def num_edges(self, edge_type: str) -> int:
        """E_type, the number of edges of one type (no per-edge structure is built)."""
        self.edge_type(edge_type)  # raises on unknown names
        return self.edge_plan.edge_counts[edge_type]

    def edges_of_type(self, edge_type: str) -> tuple[tuple[str, str], ...]:
        """Edges of one type, as (first end, second end) node names in feature-layout order.

        Built from :attr:`edge_plan` on the first request and cached; code that only needs indices or counts reads
        :attr:`edge_plan` / :meth:`num_edges` instead.
        """
        cache = self._edges_of  # type: ignore[attr-defined]
        if edge_type not in cache:
            et = self.edge_type(edge_type)
            first, second = self.edge_plan.ends[edge_type]
            na, nb = self.nodes_of_type(et.node_types[0]), self.nodes_of_type(et.node_types[1])
            cache[edge_type] = tuple(zip([na[i] for i in first.tolist()], [nb[i] for i in second.tolist()]))
        return cache[edge_type]

    def incidence(self, edge_type: str, node_type: str) -> np.ndarray:
        """The paper's s: (N_node_type, E_edge_type) 0/1 matrix, 1 where the node is an end of the edge.

        A temporal self edge (v, v) counts once for v. A dense view built on demand from :attr:`edge_plan` (for
        display and tests: it takes N x E memory; the model sums with the plan's index arrays instead).
        """
        self.edge_type(edge_type), self.node_type(node_type)  # raise on unknown names
        return self.edge_plan.incidence(edge_type, node_type)

    def wiring(self) -> list[tuple[str, str]]:
        """(edge type, node type) pairs: edgeRNN E feeds nodeRNN V iff some node of type V touches an edge of E."""
        return list(self.edge_plan.incident)

    def edge_types_of(self, node_type: str) -> tuple[str, ...]:
        """Edge types wired into node type ``node_type``'s nodeRNN, in edge-type order."""
        return tuple(e for e, v in self.wiring() if v == node_type)

    def empty_masks(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """All-true node and edge masks."""
        plan = self.edge_plan
        nm = {t: np.ones(plan.node_counts[t], dtype=bool) for t in self.node_type_names}
        em = {e.name: np.ones(plan.edge_counts[e.name], dtype=bool) for e in self.edge_types}
        return nm, em

    def edge_mask_from_nodes(self, node_mask: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Edge masks implied by node masks: an edge is present iff both its ends are.

        ``node_mask[type]`` is (..., N_type) (any leading shape, e.g. none or B); returns ``{edge type: (..., E)}``
        bool, in one gather per edge type.
        """
        masks = {t: np.asarray(node_mask[t], dtype=bool) for t in self.node_type_names}
        for t, m in masks.items():
            if m.ndim < 1 or m.shape[-1] != self.edge_plan.node_counts[t]:
                raise STGraphError(
                    f"edge_mask_from_nodes: node_mask[{t!r}] has shape {m.shape}; expected (..., "
                    f"{self.edge_plan.node_counts[t]})"
                )
        out = {}
        for et in self.edge_types:
            first, second = self.edge_plan.ends[et.name]
            ta, tb = et.node_types
            out[et.name] = masks[ta][..., first] & masks[tb][..., second]
        return out

    def default_edge_features(
        self,
        nodes: Mapping[str, np.ndarray],
        previous: Mapping[str, np.ndarray] | None = None,
        out: Mapping[str, np.ndarray] | None = None,
    ) -> dict[str, np.ndarray]:
        """Concatenation features for every edge type from node features, one vectorised gather per edge end.

        ``nodes[type]`` is (..., N_type, F_type) (any leading shape L, e.g. T or T, B, the same for every type).
        For temporal edges the previous step's features are ``previous`` (shaped like ``nodes``) when given (the
        streaming case), else the array shifted by one along axis 0 with ``x(-1) = x(0)``. Returns
        ``{edge type: (*L, E, F_edge)}`` float32. With ``out`` (``{edge type: float32 array of that shape}``,
        e.g. buffers preallocated once per env) the features are written into those arrays, which are returned;
        no other array is allocated per edge type. Raises when an edge type has a declared size other than the
        concatenation, or when a shape does not fit the graph.
        """
        plan = self.edge_plan
        lead: tuple[int, ...] | None = None
        for source, arrays in (("nodes", nodes), ("previous", previous)):
            if arrays is None:
                continue
            for t in self.node_types:
                shape = np.shape(arrays[t.name])
                if len(shape) < 2 or shape[-2:] != (plan.node_counts[t.name], t.features):
                    raise STGraphError(
                        f"default_edge_features: {source}[{t.name!r}] has shape {shape}; expected "
                        f"(..., {plan.node_counts[t.name]}, {t.features})"
                    )
                if lead is None:
                    lead = shape[:-2]
                elif shape[:-2] != lead:
                    raise STGraphError(
                        f"default_edge_features: {source}[{t.name!r}] has leading shape {shape[:-2]}, others {lead}"
                    )
        assert lead is not None
        if previous is None and any(e.kind == "temporal" for e in self.edge_types) and not lead:
            raise STGraphError("default_edge_features: temporal edges need a time axis (or `previous`)")
        result: dict[str, np.ndarray] = {}
        for et in self.edge_types:
            ta, tb = et.node_types
            fa = self.node_type(ta).features
            default = fa + self.node_type(tb).features
            if et.features != default:
                raise STGraphError(
                    f"edge type {et.name!r} declares {et.features} features, not the concatenation ({default}); "
                    "its features must come from the data source"
                )
            shape = lead + (plan.edge_counts[et.name], et.features)
            if out is None:
                dst = np.empty(shape, dtype=np.float32)
            else:
                if et.name not in out:
                    raise STGraphError(f"default_edge_features: out has no array for edge type {et.name!r}")
                dst = out[et.name]
                if not isinstance(dst, np.ndarray) or dst.shape != shape or dst.dtype != np.float32:
                    raise STGraphError(
                        f"default_edge_features: out[{et.name!r}] must be a float32 array of shape {shape}, got "
                        f"{getattr(dst, 'dtype', type(dst).__name__)} {np.shape(dst)}"
                    )
            first, second = plan.ends[et.name]
            # indices are in range by construction (shapes checked above), so no bounds buffering ("clip")
            np.take(nodes[tb], second, axis=-2, out=dst[..., fa:], mode="clip")
            if et.kind == "spatial":
                np.take(nodes[ta], first, axis=-2, out=dst[..., :fa], mode="clip")
            elif previous is not None:
                np.take(previous[ta], first, axis=-2, out=dst[..., :fa], mode="clip")
            else:
                src = np.asarray(nodes[ta])
                np.take(src[:-1], first, axis=-2, out=dst[1:, ..., :fa], mode="clip")
                np.take(src[:1], first, axis=-2, out=dst[:1, ..., :fa], mode="clip")
            result[et.name] = dst
        return result

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        return {
            "node_types": {t.name: t.to_json() for t in self.node_types},
            "nodes": dict(self.nodes),
            "spatial_edges": [list(e) for e in self.spatial_edges],
            "temporal_edges": [list(e) for e in self.temporal_edges],
            "edge_features": {e.name: e.features for e in self.edge_types},
        }

    def to_json(self, path: str | os.PathLike | None = None, indent: int = 2) -> str:
        text = json.dumps(self.to_dict(), indent=indent)
        if path is not None:
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")
        return text

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any], source: str = "graph") -> "STGraph":
        """Build from the graph-file dictionary; errors name ``source`` and the field."""
        if not isinstance(spec, Mapping):
            raise STGraphError(f"{source}: expected a JSON object at the top level, got {type(spec).__name__}")
        allowed = {"node_types", "nodes", "spatial_edges", "temporal_edges", "edge_features"}
        unknown = set(spec) - allowed
        if unknown:
            raise STGraphError(f"{source}: unknown field(s) {sorted(unknown)}; expected fields {sorted(allowed)}")
        for req in ("node_types", "nodes"):
            if req not in spec:
                raise STGraphError(f"{source}: missing required field {req!r}")
        raw_types = spec["node_types"]
        if not isinstance(raw_types, Mapping):
            raise STGraphError(f"{source}: 'node_types' must be an object NAME -> {{features, output}}")
        types = []
        for name, t in raw_types.items():
            where = f"{source}: node_types.{name}"
            if not isinstance(t, Mapping):
                raise STGraphError(f"{where}: expected an object with 'features' and 'output'")
            extra = set(t) - {"features", "output"}
            if extra:
                raise STGraphError(f"{where}: unknown field(s) {sorted(extra)}; expected 'features', 'output'")
            if "features" not in t:
                raise STGraphError(f"{where}: missing 'features' (an integer)")
            out = t.get("output")
            try:
                if isinstance(out, Mapping):
                    if set(out) != {"classes"}:
                        raise STGraphError(f"{where}.output: expected {{\"classes\": INT}}, got {dict(out)!r}")
                    types.append(NodeType(name, t["features"], classes=out["classes"]))
                else:
                    types.append(NodeType(name, t["features"], output=out))
            except STGraphError as err:
                raise STGraphError(f"{source}: {err}") from None
        nodes = spec["nodes"]
        if not isinstance(nodes, Mapping):
            raise STGraphError(f"{source}: 'nodes' must be an object NODE_NAME -> NODE_TYPE")
        for key in ("spatial_edges", "temporal_edges"):
            val = spec.get(key, [])
            if not isinstance(val, list):
                raise STGraphError(f"{source}: {key!r} must be a list of [A, B] pairs")
        ef = spec.get("edge_features", {}) or {}
        if not isinstance(ef, Mapping):
            raise STGraphError(f"{source}: 'edge_features' must be an object EDGE_TYPE -> INT")
        try:
            return cls(types, nodes, spec.get("spatial_edges", []), spec.get("temporal_edges", []), ef)
        except STGraphError as err:
            raise STGraphError(f"{source}: {err}") from None

    @classmethod
    def from_json(cls, path: str | os.PathLike) -> "STGraph":
        """Read a graph file (see the module docstring and README for the format)."""
        from .sources import read_text  # a directory, an unreadable file or non-UTF-8 bytes: one line naming the file

        path = os.fspath(path)
        if not os.path.exists(path):
            raise STGraphError(f"{path}: no such graph file")
        text = "\n".join(read_text(path, error=STGraphError, expected="a graph JSON file").lines)
        try:
            spec = json.loads(text)
        except json.JSONDecodeError as err:
            raise STGraphError(f"{path}: line {err.lineno} column {err.colno}: invalid JSON: {err.msg}") from None
        return cls.from_dict(spec, source=path)

    def __repr__(self) -> str:
        return (
            f"STGraph(node_types={list(self.node_type_names)}, nodes={len(self.nodes)}, "
            f"edge_types={[e.name for e in self.edge_types]})"
        )

    def __eq__(self, other: object) -> bool:
        return isinstance(other, STGraph) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(json.dumps(self.to_dict(), sort_keys=True))


def _edge_list(edges: Iterable[Sequence[str]]) -> Sequence[Sequence[Any]]:
    return edges if isinstance(edges, (list, tuple)) else list(edges)


def _check_pair(e: Any, field_name: str, i: int) -> None:
    try:
        ok = not isinstance(e, (str, bytes)) and len(e) == 2
    except TypeError:  # no len(): not a pair either
        ok = False
    if not ok:
        raise STGraphError(f"{field_name}[{i}]: expected a pair [A, B] of node names, got {e!r}")
