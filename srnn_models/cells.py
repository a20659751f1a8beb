"""Memory cells that mean something (Section 5.1 and Figure 7 of Jain et al.): the LSTM cells of one nodeRNN,
ranked by how strongly they follow a named quantity of the motion.

:func:`lstm_cell_states` runs an S-RNN over a batch one step at a time and records the memory cells c_t of the
first LSTM layer of one nodeRNN; :func:`rank_cells` orders the cells by the absolute Pearson correlation of their
trace with the quantity; :func:`plot_cells` draws the top cells over time beside the quantity (the paper's figure).
``srnn cells --task mocap`` puts them together with the quantities of :mod:`srnn_envs.mocap.skeleton` (a joint's
angular velocity, the distance between two joints).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from .srnn import StructuralRNN

__all__ = ["lstm_cell_states", "rank_cells", "plot_cells"]


@torch.no_grad()
def lstm_cell_states(model: StructuralRNN, batch: Mapping[str, Any], node_type: str) -> np.ndarray:
    """The memory cells of ``node_type``'s nodeRNN (its first LSTM layer) at every step: (T, B, N, H) float32.

    ``batch``: a tensor batch in the house layout (:func:`srnn_models.srnn.to_batch` of
    :func:`srnn_envs.batches.batch_sequences`), T steps, B samples, N nodes of the type, H the layer's width.
    Step t's cells have read the inputs 0..t (teacher forced: the batch's own node features every step).
    Raises KeyError for an unknown node type, ValueError when the nodeRNN has no LSTM layer.
    """
    if node_type not in model.graph.node_type_names:
        raise KeyError(f"no node type {node_type!r}; the model's node types are {', '.join(model.graph.node_type_names)}")
    stack = model.node_rnns[model._key(node_type)]
    layers = [i for i, (kind, _) in enumerate(stack.specs) if kind == "lstm"]
    if not layers:
        raise ValueError(f"the nodeRNN of {node_type!r} has no LSTM layer ({[f'{k}:{w}' for k, w in stack.specs]}); "
                         "memory cells need one")
    layer = layers[0]
    was = model.training
    model.eval()
    nodes = batch["nodes"]
    T, B, N = nodes[node_type].shape[:3]
    out = []
    state = None
    for t in range(T):
        step = {"nodes": {k: v[t : t + 1] for k, v in nodes.items()},
                "edges": {k: v[t : t + 1] for k, v in batch["edges"].items()},
                "node_mask": batch["node_mask"], "edge_mask": batch["edge_mask"]}
        _, state = model(step, state)
        c = state[f"node:{node_type}"][layer][1]  # (1, B*N, H): nn.LSTM's (h, c), batch-major over the nodes
        out.append(c[0].reshape(B, N, -1).cpu().numpy())
    model.train(was)
    return np.stack(out).astype(np.float32)


def rank_cells(cells: np.ndarray, quantity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(order, r): the cells ordered by |Pearson correlation| with ``quantity``, strongest first, and every
    cell's correlation r (H,) in cell order. ``cells``: (M, H) traces over M time points; ``quantity``: (M,).
    A cell (or a quantity) that never changes has r = 0."""
    cells = np.asarray(cells, dtype=np.float64)
    q = np.asarray(quantity, dtype=np.float64).reshape(-1)
    if cells.ndim != 2 or cells.shape[0] != q.shape[0]:
        raise ValueError(f"rank_cells: cells {cells.shape} must be (M, H) with M = len(quantity) = {q.shape[0]}")
    if q.shape[0] < 2:
        raise ValueError("rank_cells: need at least 2 time points")
    x = cells - cells.mean(axis=0)
    y = q - q.mean()
    den = np.sqrt((x**2).sum(axis=0) * (y**2).sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.where(den > 0, (x * y[:, None]).sum(axis=0) / np.where(den > 0, den, 1.0), 0.0)
    order = np.argsort(-np.abs(r), kind="stable")
    return order, r


def plot_cells(
    path: str | os.PathLike,
    quantity: np.ndarray,
    cells: np.ndarray,
    labels: Sequence[str],
    quantity_label: str,
    rate: float,
    title: str = "",
) -> Path:
    """A PNG in the style of the paper's Figure 7: the quantity (top panel) and each cell's trace over time below
    it. ``quantity``: (T,); ``cells``: (T, k) the chosen cells, ``labels`` their k names; ``rate``: frames per
    second of the time axis. Returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cells = np.asarray(cells)
    q = np.asarray(quantity)
    if cells.ndim != 2 or cells.shape[0] != q.shape[0] or cells.shape[1] != len(labels):
        raise ValueError(f"plot_cells: cells {cells.shape} must be (T={q.shape[0]}, {len(labels)})")
    k = cells.shape[1]
    fig = Figure(figsize=(8.0, 1.6 * (k + 1)))
    FigureCanvasAgg(fig)
    t = np.arange(q.shape[0]) / float(rate)
    axes = fig.subplots(k + 1, 1, sharex=True)
    axes = np.atleast_1d(axes)
    axes[0].plot(t, q, color="#2c3e50")
    axes[0].set_ylabel(quantity_label, fontsize=8)
    for i in range(k):
        axes[i + 1].plot(t, cells[:, i], color="#c0392b")
        axes[i + 1].set_ylabel(labels[i], fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    if title:
        axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=90)
    return path
