"""Sequences and batches in the house data shape: :class:`STSequence` (one sequence of an st-graph) and
:func:`batch_sequences`, THE batch builder (its docstring is the batch layout every model and trainer reads).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .stgraph import STGraph, STGraphError

__all__ = ["STSequence", "batch_sequences", "stack_sequences", "BATCH_PARTS"]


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
            m = graph.num_edges(e.name)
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


BATCH_PARTS = ("nodes", "edges", "node_mask", "edge_mask", "targets", "time_mask")


def batch_sequences(seqs: Sequence[STSequence], pad: bool = True) -> dict[str, Any]:
    """Batch st-graph sequences into the house batch layout, the one data shape every model and trainer reads.

    The batch is time-major; B = ``len(seqs)``, T = the longest sequence's length, N_type / E_type the node and edge
    counts of a type (padding slots included), F its feature size::

        {
          "nodes":     {node type: (T, B, N_type, F_type) float32},     zeros past a sequence's end
          "edges":     {edge type: (T, B, E_type, F_edge) float32},     zeros past a sequence's end
          "node_mask": {node type: (B, N_type) bool},                    False: a padded node slot
          "edge_mask": {edge type: (B, E_type) bool},                    False: a padded edge (either end padded)
          "targets":   {key: (T, B, N_type, out) float32 | (T, B, N_type) int64},
          "time_mask": (T, B) bool,                                      True on a sequence's own steps
        }

    ``targets`` keys are those of the sequences (node-type names, plus task keys such as ``"human:next"``); past a
    sequence's end integer targets (class labels) are -1, the house's "no label, never scored", and float targets
    are 0. A slot is real at step t of sample b iff ``node_mask[type][b, n]`` and ``time_mask[t, b]``; masks are
    per sample, not per step (a node absent at some steps carries zero features there). Losses
    (:func:`srnn_models.train.masked_loss`) count exactly those entries; the models give padded nodes zero output
    and no gradient. ``srnn_models.srnn.to_batch`` turns this dict into tensors, and an env observation is the
    same layout without the T axis (``srnn_models.srnn.observation_to_batch``).

    Args:
        seqs: the sequences, all with the same node, edge and target keys and per-step shapes.
        pad: False requires equal lengths (a ValueError otherwise) and gives an all-true ``time_mask``.
    """
    if not seqs:
        raise ValueError("batch_sequences: no sequence given")
    lengths = np.array([s.length for s in seqs], dtype=np.int64)
    if not pad and (lengths != lengths[0]).any():
        raise ValueError(
            f"batch_sequences(pad=False): sequences have different lengths {sorted(set(lengths.tolist()))}; "
            "slice them first or pad"
        )
    T, B = int(lengths.max()), len(seqs)

    def stack(part: str, key: str) -> np.ndarray:
        arrays = []
        for b, s in enumerate(seqs):
            d = getattr(s, part)
            if key not in d:
                raise ValueError(f"batch_sequences: sequence {b} has no {part}[{key!r}] (sequence 0 has)")
            arrays.append(np.asarray(d[key]))
        first = arrays[0]
        per_step = part in ("nodes", "edges", "targets")
        dtype = np.float32 if part in ("nodes", "edges") else (bool if not per_step else first.dtype)
        if per_step:
            fill = -1 if np.issubdtype(dtype, np.integer) else 0
            out = np.full((T, B) + first.shape[1:], fill, dtype=dtype)
        else:
            out = np.empty((B,) + first.shape, dtype=dtype)
        for b, a in enumerate(arrays):
            want = first.shape[1:] if per_step else first.shape
            got = a.shape[1:] if per_step else a.shape
            if got != want:
                raise ValueError(
                    f"batch_sequences: sequence {b} {part}[{key!r}] has {'per-step ' if per_step else ''}shape "
                    f"{got}; sequence 0 has {want}"
                )
            if per_step:
                out[: a.shape[0], b] = a
            else:
                out[b] = a
        return out

    batch: dict[str, Any] = {
        part: {k: stack(part, k) for k in getattr(seqs[0], part)} for part in BATCH_PARTS if part != "time_mask"
    }
    batch["time_mask"] = np.arange(T)[:, None] < lengths[None, :]
    return batch


def stack_sequences(seqs: Sequence[STSequence]) -> dict[str, Any]:
    """Batch equal-length sequences: :func:`batch_sequences` with ``pad=False`` (the same layout, all-true
    ``time_mask``). Raises ValueError on different lengths."""
    return batch_sequences(seqs, pad=False)
