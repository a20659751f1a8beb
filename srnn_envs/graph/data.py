"""The graph-task folder format: reading, checking and the errors.

::

    DIR/graph.json              the st-graph (see :mod:`.graph`)
    DIR/sequences/NAME.npz      one file per sequence (numpy's .npz: ``np.savez(path, **arrays)``)
    DIR/splits.json             optional: {"train": [NAME, ...], "val": [...], "test": [...]} (see :mod:`.protocol`)

Arrays of a sequence file, T steps (the same T for every array of the file, T >= 2):

- ``node:<node name>``: (T, F) real numbers, F of the node's type; one for every node of the graph;
- ``label:<node name>``: (T,) integers in [0, C), for every node of a type with ``{"classes": C}`` output;
- ``edge:<a>|<b>``: (T, F_edge), optional for an edge type with the concatenation default (it overrides that one
  edge's features in this file), required for every edge of a type whose graph file declares another size. ``a|b``
  names the spatial edge between a and b (either order) or the temporal edge from a to b; where both exist, write
  ``edge:<a>|<b>/spatial`` or ``edge:<a>|<b>/temporal`` (the suffixes are accepted everywhere).

Plausible values: every feature ``|x| <= 1e15`` (:data:`VALUE_LIMIT`), in whatever units the data has: the
trainer standardises each node and edge type, and larger magnitudes leave float32 (which holds the batches) too
few digits for the deviations that carry the signal; their squares in the statistics head for float32's limit.

Anything else is an error, as is a missing array, a wrong shape or dtype, a NaN or infinite value, a value outside
the plausible range, a label out of range or a file that numpy cannot read: :class:`GraphDataError` names the file, the array and what was expected.
Nothing is skipped: :func:`scan_folder` collects every problem of the folder (``srnn data check``), and
:func:`load_folder` raises them all at once.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..sources import float32_checked, outside_range
from ..stgraph import STGraph, STGraphError
from .graph import GRAPH_FILE, GraphDataError, classification_types, concatenation_graph, read_graph
from .protocol import split_sequences

__all__ = [
    "SEQUENCES_DIR",
    "VALUE_LIMIT",
    "GraphDataError",
    "SequenceFile",
    "GraphData",
    "resolve_data",
    "read_sequence_file",
    "scan_folder",
    "load_folder",
]

SEQUENCES_DIR = "sequences"
#: the plausible magnitude of a feature value (the module docstring)
VALUE_LIMIT = 1e15


@dataclass(frozen=True)
class SequenceFile:
    """One checked sequence file, in the house data shape (numpy, no batch axis), T frames.

    ``nodes[type]``: (T, N, F) float32; ``labels[type]``: (T, N) int64 for classification types; ``edges[etype]``:
    (T, E, F_edge) float32, the ground-truth edge features (the file's ``edge:`` arrays where given, else the
    concatenation default of the true node features); ``given[etype]``: (E,) bool, which edges the file gave.
    """

    name: str
    path: Path
    nodes: dict[str, np.ndarray]
    labels: dict[str, np.ndarray]
    edges: dict[str, np.ndarray]
    given: dict[str, np.ndarray]

    @property
    def length(self) -> int:
        return int(next(iter(self.nodes.values())).shape[0])


def resolve_data(data: str | os.PathLike | None) -> Path:
    """The folder of a graph task by the house rule (:func:`srnn_envs.sources.resolve_data_root`): ``data``, else
    ``$SRNN_GRAPH_ROOT``, else (or for ``"synthetic"``) the example folder shipped with the package. A folder that
    does not exist is an error (never a silent fallback to the example)."""
    from ..sources import DATA_ROOT_VARIABLES, resolve_data_root

    path = resolve_data_root(
        data, DATA_ROOT_VARIABLES["graph"], expected=f"a folder holding {GRAPH_FILE} and {SEQUENCES_DIR}/NAME.npz",
        error=FileNotFoundError,
    )
    if path is None:
        from .synthetic import EXAMPLE_DIR

        return EXAMPLE_DIR
    return path


# ---------------------------------------------------------------------------------------------------- one file
def _edge_keys(graph: STGraph) -> dict[str, tuple[str, int] | None]:
    """``"a|b"`` (and the ``/spatial`` / ``/temporal`` forms) -> (edge type, index in the type); None: ambiguous."""
    keys: dict[str, tuple[str, int] | None] = {}
    for et in graph.edge_types:
        for i, (a, b) in enumerate(graph.edges_of_type(et.name)):
            names = [f"{a}|{b}", f"{b}|{a}"] if et.kind == "spatial" else [f"{a}|{b}"]
            for n in dict.fromkeys(names):
                keys[f"{n}/{et.kind}"] = (et.name, i)
                keys[n] = None if n in keys else (et.name, i)
    return keys


def _real_array(value: np.ndarray, where: str, shape_text: str, problems: list[str]) -> np.ndarray | None:
    if value.dtype.kind not in "fiu":
        problems.append(f"{where}: expected real numbers {shape_text}, got dtype {value.dtype}")
        return None
    a = value.astype(np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        row = int(np.argwhere(bad)[0][0])
        problems.append(f"{where}: holds NaN or inf (first at step {row}); expected finite values {shape_text}")
        return None
    out = outside_range(np.abs(a), 0.0, VALUE_LIMIT)
    if out is not None:
        problems.append(f"{where}: holds {a[out]:.6g} at step {out[0]}, column {out[1]}, outside the plausible range "
                        f"[-{VALUE_LIMIT:g}, {VALUE_LIMIT:g}]; expected values {shape_text} in the data's own units")
        return None
    return float32_checked(a, where, GraphDataError)


def read_sequence_file(path: str | os.PathLike, graph: STGraph, problems: list[str]) -> SequenceFile | None:
    """Read and check one ``NAME.npz`` against ``graph``; every problem found is appended to ``problems`` (each
    naming the file and the array) and None is returned when there is any."""
    path = Path(path)
    start = len(problems)
    try:
        with np.load(path, allow_pickle=False) as z:
            raw = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        problems.append(f"{path}: not a readable .npz archive of arrays ({type(err).__name__}: {err})")
        return None
    types = {n: graph.node_type(t) for n, t in graph.nodes}
    labelled = set(classification_types(graph))
    edge_keys = _edge_keys(graph)
    T: int | None = None
    t_from = ""

    def check_length(key: str, a: np.ndarray) -> bool:
        nonlocal T, t_from
        if a.ndim == 0:
            return True  # the shape check reports it
        if T is None:
            T, t_from = int(a.shape[0]), key
        elif a.shape[0] != T:
            problems.append(f"{path}: array {key!r} has {a.shape[0]} steps, but {t_from!r} has {T}; every array of a "
                            "file has the same number of steps T")
            return False
        return True

    nodes: dict[str, np.ndarray] = {}
    labels: dict[str, np.ndarray] = {}
    edges: dict[tuple[str, int], np.ndarray] = {}
    for key, value in raw.items():
        where = f"{path}: array {key!r}"
        part, _, name = key.partition(":")
        if part == "node" and name in types:
            F = types[name].features
            if value.ndim != 2 or value.shape[1] != F:
                problems.append(f"{where}: expected shape (T, {F}) (node type {types[name].name!r}), got {value.shape}")
                continue
            a = _real_array(value, where, f"of shape (T, {F})", problems)
            if a is not None and check_length(key, a):
                nodes[name] = a
        elif part == "label" and name in types and types[name].name in labelled:
            C = types[name].classes
            if value.ndim != 1:
                problems.append(f"{where}: expected shape (T,) (one label per step), got {value.shape}")
                continue
            if value.dtype.kind not in "iu":
                problems.append(f"{where}: expected integer labels in [0, {C}), got dtype {value.dtype}")
                continue
            out = (value < 0) | (value >= C)
            if out.any():
                row = int(np.flatnonzero(out)[0])
                problems.append(f"{where}: label {int(value[row])} at step {row} is out of range; expected integers "
                                f"in [0, {C}) (node type {types[name].name!r} has {C} classes)")
                continue
            if check_length(key, value):
                labels[name] = value.astype(np.int64)
        elif part == "edge" and name in edge_keys:
            hit = edge_keys[name]
            if hit is None:
                problems.append(f"{where}: ambiguous: {name!r} is both a spatial and a temporal edge; write "
                                f"'edge:{name}/spatial' or 'edge:{name}/temporal'")
                continue
            et = graph.edge_type(hit[0])
            if hit in edges:
                problems.append(f"{where}: gives edge {graph.edges_of_type(et.name)[hit[1]]} of type {et.name!r} a "
                                "second time")
                continue
            if value.ndim != 2 or value.shape[1] != et.features:
                problems.append(f"{where}: expected shape (T, {et.features}) (edge type {et.name!r}), got {value.shape}")
                continue
            a = _real_array(value, where, f"of shape (T, {et.features})", problems)
            if a is not None and check_length(key, a):
                edges[hit] = a
        else:
            problems.append(f"{path}: unknown array {key!r}; a sequence file holds 'node:<node>' for every node, "
                            "'label:<node>' for nodes of classification types and optional 'edge:<a>|<b>' "
                            f"(nodes: {', '.join(n for n, _ in graph.nodes)})")
    # everything the graph asks for
    for n, t in types.items():
        if f"node:{n}" not in raw:
            problems.append(f"{path}: missing array 'node:{n}'; expected shape (T, {t.features}) (node type {t.name!r})")
        if t.name in labelled and f"label:{n}" not in raw:
            problems.append(f"{path}: missing array 'label:{n}'; expected (T,) integers in [0, {t.classes}) "
                            f"(node type {t.name!r} is labelled)")
    concat = concatenation_graph(graph)
    derived = {e.name for e in concat.edge_types} if concat is not None else set()
    for et in graph.edge_types:
        if et.name in derived:
            continue
        for i, (a, b) in enumerate(graph.edges_of_type(et.name)):
            if (et.name, i) not in edges:
                problems.append(f"{path}: missing array 'edge:{a}|{b}'; edge type {et.name!r} declares {et.features} "
                                "features in the graph file (not the concatenation of its nodes'), so every file gives "
                                f"its edges, shape (T, {et.features})")
    if T is not None and T < 2:
        problems.append(f"{path}: {T} step(s); a sequence needs at least 2 (the target of step t is step t + 1)")
    if len(problems) > start:
        return None
    return _assemble(path, graph, concat, nodes, labels, edges)


def _assemble(path: Path, graph: STGraph, concat: STGraph | None, nodes: Mapping[str, np.ndarray],
              labels: Mapping[str, np.ndarray], given: Mapping[tuple[str, int], np.ndarray]) -> SequenceFile:
    by_type = {t: np.stack([nodes[n] for n in graph.nodes_of_type(t)], axis=1) for t in graph.node_type_names}
    label_types = {t: np.stack([labels[n] for n in graph.nodes_of_type(t)], axis=1) for t in classification_types(graph)}
    T = next(iter(by_type.values())).shape[0]
    default = concat.default_edge_features(by_type) if concat is not None else {}
    edges: dict[str, np.ndarray] = {}
    mask: dict[str, np.ndarray] = {}
    for et in graph.edge_types:
        m = len(graph.edges_of_type(et.name))
        e = default[et.name].copy() if et.name in default else np.zeros((T, m, et.features), np.float32)
        g = np.zeros(m, dtype=bool)
        for i in range(m):
            if (et.name, i) in given:
                e[:, i] = given[(et.name, i)]
                g[i] = True
        edges[et.name], mask[et.name] = e, g
    return SequenceFile(path.stem, path, by_type, label_types, edges, mask)


# ---------------------------------------------------------------------------------------------------- a folder
@dataclass
class GraphData:
    """A checked graph-task folder: the st-graph, every sequence by name (sorted) and the splits.

    ``splits``: ``{"train", "val", "test"}`` -> sequence names; ``split_source``: ``DIR/splits.json`` or the seeded
    rule that made them (:func:`srnn_envs.graph.protocol.split_sequences`).
    """

    root: Path
    graph: STGraph
    sequences: dict[str, SequenceFile]
    splits: dict[str, tuple[str, ...]]
    split_source: str

    def split(self, name: str) -> list[SequenceFile]:
        """The sequences of split ``name`` ("train", "val", "test", or "all"), in the split's order."""
        if name == "all":
            return list(self.sequences.values())
        if name not in self.splits:
            raise ValueError(f"unknown split {name!r}; choose from {sorted(self.splits) + ['all']}")
        return [self.sequences[n] for n in self.splits[name]]

    def summary(self) -> dict[str, Any]:
        """What ``srnn data check --task graph`` reports (JSON-able)."""
        g = self.graph
        lengths = [s.length for s in self.sequences.values()]
        kinds = {t.name: ("classification" if t.is_classification else "regression" if t.output else "context")
                 for t in g.node_types}
        concat = concatenation_graph(g)
        derived = {e.name for e in concat.edge_types} if concat is not None else set()
        labels = {}
        for t in classification_types(g):
            counts = np.zeros(g.node_type(t).classes, dtype=np.int64)
            for s in self.sequences.values():
                counts += np.bincount(s.labels[t].reshape(-1), minlength=counts.size)
            labels[t] = counts.tolist()
        return {
            "root": str(self.root),
            "sequences": len(self.sequences),
            "lengths": {n: s.length for n, s in self.sequences.items()},
            "length_range": [int(min(lengths)), int(max(lengths))],
            "node_types": [
                {"name": t.name, "kind": kinds[t.name], "nodes": list(g.nodes_of_type(t.name)), "features": t.features,
                 **({"classes": t.classes} if t.is_classification else {})}
                for t in g.node_types
            ],
            "edge_types": [
                {"name": e.name, "kind": e.kind, "edges": len(g.edges_of_type(e.name)), "features": e.features,
                 "source": "concatenation" if e.name in derived else "data",
                 "given_in_files": int(sum(int(s.given[e.name].sum() > 0) for s in self.sequences.values()))}
                for e in g.edge_types
            ],
            "label_counts": labels,
            "splits": {k: list(v) for k, v in self.splits.items()},
            "split_source": self.split_source,
        }


def scan_folder(data: str | os.PathLike | None, split_seed: int = 0) -> tuple[GraphData | None, list[str]]:
    """Read every file of the folder and collect every problem: ``(data, [])`` when the folder is good, else
    ``(None, problems)``, each problem naming its file (and array or field)."""

    root = resolve_data(data)
    try:
        graph = read_graph(root)
    except STGraphError as err:
        return None, [str(err)]
    seq_dir = root / SEQUENCES_DIR
    if not seq_dir.is_dir():
        return None, [f"{seq_dir}: no such directory (expected one NAME.npz file per sequence)"]
    problems: list[str] = []
    files = []
    for p in sorted(seq_dir.iterdir()):
        if p.name.startswith("."):
            continue  # hidden files (.DS_Store, editor swap files) are not data
        if p.suffix != ".npz" or not p.is_file():
            problems.append(f"{p}: not a sequence file; {seq_dir} holds only NAME.npz files")
        else:
            files.append(p)
    if not files and not problems:
        problems.append(f"{seq_dir}: holds no NAME.npz sequence file")
    sequences: dict[str, SequenceFile] = {}
    for p in files:
        s = read_sequence_file(p, graph, problems)
        if s is not None:
            sequences[s.name] = s
    try:
        splits, source = split_sequences(root, [p.stem for p in files], split_seed)
    except GraphDataError as err:
        problems.append(str(err))
    if problems:
        return None, problems
    return GraphData(root, graph, sequences, splits, source), []


def load_folder(data: str | os.PathLike | None, split_seed: int = 0) -> GraphData:
    """:func:`scan_folder`, raising :class:`GraphDataError` with every problem (the first one on the first line)."""
    loaded, problems = scan_folder(data, split_seed)
    if problems:
        more = f"\n({len(problems)} problems in all:\n  " + "\n  ".join(problems) + ")" if len(problems) > 1 else ""
        raise GraphDataError(problems[0] + more)
    assert loaded is not None
    return loaded
