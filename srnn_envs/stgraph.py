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

The data shape (one sequence, numpy; a batch adds B after T, see :func:`stack_sequences`):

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

__all__ = [
    "STGraphError",
    "NodeType",
    "EdgeType",
    "STGraph",
    "STSequence",
    "spatial_edge_type_name",
    "temporal_edge_type_name",
    "stack_sequences",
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
        object.__setattr__(self, "spatial_edges", tuple(_pair(e, "spatial_edges", i) for i, e in enumerate(spatial_edges)))
        object.__setattr__(
            self, "temporal_edges", tuple(_pair(e, "temporal_edges", i) for i, e in enumerate(temporal_edges))
        )
        object.__setattr__(self, "edge_features", dict(edge_features or {}))
        self._validate()
        self._derive()

    # ------------------------------------------------------------------ validation and derived tables
    def _validate(self) -> None:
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
        for field_name, edges in (("spatial_edges", self.spatial_edges), ("temporal_edges", self.temporal_edges)):
            seen_edges: set[tuple[str, str]] = set()
            for i, (a, b) in enumerate(edges):
                for end in (a, b):
                    if end not in seen_nodes:
                        raise STGraphError(f"{field_name}[{i}] = [{a!r}, {b!r}] refers to missing node {end!r}")
                if field_name == "spatial_edges" and a == b:
                    raise STGraphError(f"spatial_edges[{i}] = [{a!r}, {b!r}] is a self loop; use temporal_edges")
                key = tuple(sorted((a, b))) if field_name == "spatial_edges" else (a, b)
                if key in seen_edges:
                    raise STGraphError(f"{field_name}[{i}] = [{a!r}, {b!r}] is a duplicate edge")
                seen_edges.add(key)  # type: ignore[arg-type]

    def _derive(self) -> None:
        types = {t.name: t for t in self.node_types}
        node_type = dict(self.nodes)
        nodes_of: dict[str, list[str]] = {t.name: [] for t in self.node_types}
        for name, tname in self.nodes:
            nodes_of[tname].append(name)
        edge_types: dict[str, EdgeType] = {}
        edges_of: dict[str, list[tuple[str, str]]] = {}
        for kind, edges in (("spatial", self.spatial_edges), ("temporal", self.temporal_edges)):
            for a, b in edges:
                ta, tb = node_type[a], node_type[b]
                if kind == "spatial":
                    name = spatial_edge_type_name(ta, tb)
                    # store ends so that the alphabetically first type comes first (feature layout)
                    if ta > tb:
                        a, b, ta, tb = b, a, tb, ta
                    pair = (ta, tb)
                else:
                    name = temporal_edge_type_name(ta, tb)
                    pair = (ta, tb)
                if name not in edge_types:
                    default = types[ta].features + types[tb].features
                    feats = self.edge_features.get(name, default)
                    edge_types[name] = EdgeType(name, kind, pair, int(feats) if _is_pos_int(feats) else feats)
                    edges_of[name] = []
                edges_of[name].append((a, b))
        for name, size in self.edge_features.items():
            if name not in edge_types:
                raise STGraphError(
                    f"edge_features names edge type {name!r}, which no edge of the graph has; "
                    f"edge types: {sorted(edge_types)}"
                )
            if not _is_pos_int(size):
                raise STGraphError(f"edge_features[{name!r}] must be a positive integer, got {size!r}")
        object.__setattr__(self, "_types", types)
        object.__setattr__(self, "_node_type", node_type)
        object.__setattr__(self, "_nodes_of", {k: tuple(v) for k, v in nodes_of.items()})
        object.__setattr__(self, "_edge_types", edge_types)
        object.__setattr__(self, "_edges_of", {k: tuple(v) for k, v in edges_of.items()})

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

    def edges_of_type(self, edge_type: str) -> tuple[tuple[str, str], ...]:
        """Edges of one type, as (first end, second end) in feature-layout order."""
        return self._edges_of[edge_type]  # type: ignore[attr-defined]

    def incidence(self, edge_type: str, node_type: str) -> np.ndarray:
        """The paper's s: (N_node_type, E_edge_type) 0/1 matrix, 1 where the node is an end of the edge.

        A temporal self edge (v, v) counts once for v.
        """
        nodes = self.nodes_of_type(node_type)
        index = {n: i for i, n in enumerate(nodes)}
        edges = self.edges_of_type(edge_type)
        s = np.zeros((len(nodes), len(edges)), dtype=np.float32)
        for j, (a, b) in enumerate(edges):
            for end in {a, b}:
                if end in index:
                    s[index[end], j] = 1.0
        return s

    def wiring(self) -> list[tuple[str, str]]:
        """(edge type, node type) pairs: edgeRNN E feeds nodeRNN V iff some node of type V touches an edge of E."""
        pairs = []
        for et in self.edge_types:
            for t in self.node_types:
                if t.name in et.node_types:
                    pairs.append((et.name, t.name))
        return pairs

    def edge_types_of(self, node_type: str) -> tuple[str, ...]:
        """Edge types wired into node type ``node_type``'s nodeRNN, in edge-type order."""
        return tuple(e for e, v in self.wiring() if v == node_type)

    def empty_masks(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """All-true node and edge masks."""
        nm = {t: np.ones(len(self.nodes_of_type(t)), dtype=bool) for t in self.node_type_names}
        em = {e.name: np.ones(len(self.edges_of_type(e.name)), dtype=bool) for e in self.edge_types}
        return nm, em

    def edge_mask_from_nodes(self, node_mask: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Edge masks implied by node masks: an edge is present iff both its ends are."""
        present = {}
        for t in self.node_type_names:
            for n, m in zip(self.nodes_of_type(t), np.asarray(node_mask[t], dtype=bool)):
                present[n] = bool(m)
        return {
            e.name: np.array([present[a] and present[b] for a, b in self.edges_of_type(e.name)], dtype=bool)
            for e in self.edge_types
        }

    def default_edge_features(
        self, nodes: Mapping[str, np.ndarray], previous: Mapping[str, np.ndarray] | None = None
    ) -> dict[str, np.ndarray]:
        """Concatenation features for every edge type from node features.

        ``nodes[type]`` is (..., N_type, F_type) (any leading shape, e.g. T or T, B). For temporal edges the previous
        step's features are ``previous`` when given (the streaming case), else the array shifted by one along axis 0
        with ``x(-1) = x(0)``. Raises when an edge type has a declared size other than the concatenation.
        """
        index = {}
        for t in self.node_type_names:
            for i, n in enumerate(self.nodes_of_type(t)):
                index[n] = (t, i)
        out = {}
        for et in self.edge_types:
            default = sum(self.node_type(t).features for t in et.node_types)
            if et.features != default:
                raise STGraphError(
                    f"edge type {et.name!r} declares {et.features} features, not the concatenation ({default}); "
                    "its features must come from the data source"
                )
            cols = []
            for a, b in self.edges_of_type(et.name):
                ta, ia = index[a]
                tb, ib = index[b]
                xb = nodes[tb][..., ib, :]
                if et.kind == "spatial":
                    xa = nodes[ta][..., ia, :]
                elif previous is not None:
                    xa = previous[ta][..., ia, :]
                else:
                    cur = nodes[ta][..., ia, :]
                    xa = np.concatenate([cur[:1], cur[:-1]], axis=0)
                cols.append(np.concatenate([xa, xb], axis=-1))
            out[et.name] = np.stack(cols, axis=-2).astype(np.float32, copy=False)
        return out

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
        path = os.fspath(path)
        try:
            with open(path, encoding="utf-8") as fh:
                spec = json.load(fh)
        except FileNotFoundError:
            raise STGraphError(f"{path}: no such graph file") from None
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


def _pair(e: Sequence[str], field_name: str, i: int) -> tuple[str, str]:
    if isinstance(e, (str, bytes)) or len(e) != 2:
        raise STGraphError(f"{field_name}[{i}]: expected a pair [A, B] of node names, got {e!r}")
    return (str(e[0]), str(e[1]))


@dataclass
class STSequence:
    """One st-graph sequence in the data shape of the module docstring (numpy, no batch axis).

    ``meta`` carries task-specific identifiers (video id, subject, object ids, ...).
    """

    nodes: dict[str, np.ndarray]
    edges: dict[str, np.ndarray]
    node_mask: dict[str, np.ndarray]
    edge_mask: dict[str, np.ndarray]
    targets: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def length(self) -> int:
        return int(next(iter(self.nodes.values())).shape[0])

    def check(self, graph: STGraph, source: str = "sequence") -> "STSequence":
        """Validate shapes against ``graph``; raise :class:`STGraphError` naming the field otherwise."""
        T = self.length
        for t in graph.node_types:
            n = len(graph.nodes_of_type(t.name))
            _expect(self.nodes, t.name, (T, n, t.features), f"{source}: nodes")
            _expect(self.node_mask, t.name, (n,), f"{source}: node_mask")
            if t.output_size:
                shape = (T, n) if t.is_classification else (T, n, t.output_size)
                _expect(self.targets, t.name, shape, f"{source}: targets")
        for e in graph.edge_types:
            m = len(graph.edges_of_type(e.name))
            _expect(self.edges, e.name, (T, m, e.features), f"{source}: edges")
            _expect(self.edge_mask, e.name, (m,), f"{source}: edge_mask")
        return self

    def slice(self, start: int, stop: int) -> "STSequence":
        """Time slice [start, stop)."""
        return STSequence(
            {k: v[start:stop] for k, v in self.nodes.items()},
            {k: v[start:stop] for k, v in self.edges.items()},
            dict(self.node_mask),
            dict(self.edge_mask),
            {k: v[start:stop] for k, v in self.targets.items()},
            dict(self.meta),
        )


def _expect(d: Mapping[str, np.ndarray], key: str, shape: tuple[int, ...], where: str) -> None:
    if key not in d:
        raise STGraphError(f"{where}: missing entry {key!r}")
    got = tuple(np.shape(d[key]))
    if got != shape:
        raise STGraphError(f"{where}[{key!r}]: expected shape {shape}, got {got}")


def stack_sequences(seqs: Sequence[STSequence]) -> dict[str, dict[str, np.ndarray]]:
    """Batch equal-length sequences: time-major arrays (T, B, ...) and masks (B, ...).

    Returns ``{"nodes", "edges", "node_mask", "edge_mask", "targets"}``, each a dict keyed by type name.
    """
    if not seqs:
        raise ValueError("stack_sequences: no sequence given")
    lengths = {s.length for s in seqs}
    if len(lengths) != 1:
        raise ValueError(f"stack_sequences: sequences have different lengths {sorted(lengths)}; slice them first")
    out: dict[str, dict[str, np.ndarray]] = {}
    for part in ("nodes", "edges", "targets"):
        out[part] = {k: np.stack([getattr(s, part)[k] for s in seqs], axis=1) for k in getattr(seqs[0], part)}
    for part in ("node_mask", "edge_mask"):
        out[part] = {k: np.stack([getattr(s, part)[k] for s in seqs], axis=0) for k in getattr(seqs[0], part)}
    return out
