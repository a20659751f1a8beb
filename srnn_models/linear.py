"""A linear classifier on concatenated features: the SVM-style baseline of the maneuver table.

The baseline sees no structure: at step t its input is the concatenation of every node type's features over a
window of the last ``window`` steps (oldest first; steps before the episode start are zeros), one flat vector,
and a single linear layer maps it to class scores. It is trained as a multinomial logistic regression (softmax
cross-entropy with an L2 penalty, full-batch L-BFGS), so its outputs are probabilities the anticipation metrics
can threshold; the scores are those of a linear SVM-style classifier, the loss is the logistic one.

It depends only on the st-graph (which node types to concatenate, which one is labelled) and plays any env
through the :class:`~srnn_models.predictor.Predictor` interface.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
import torch
from torch import nn

from srnn_envs.stgraph import STGraph, obs_key

from .predictor import Predictor

__all__ = ["LinearClassifier", "LinearPredictor", "window_features"]


def window_features(steps: np.ndarray, window: int) -> np.ndarray:
    """(T, F) per-step features -> (T, window * F): row t concatenates steps t - window + 1 .. t (zeros before 0)."""
    x = np.asarray(steps, dtype=np.float32)
    T, F = x.shape
    padded = np.concatenate([np.zeros((window - 1, F), dtype=np.float32), x], axis=0)
    return np.stack([padded[t : t + window].reshape(-1) for t in range(T)])


class LinearClassifier(nn.Module):
    """Scores = W [x_{t-w+1}; ...; x_t] + b over the concatenated (flattened) features of ``input_types``."""

    def __init__(self, graph: STGraph, label_type: str, window: int = 1, input_types: Sequence[str] | None = None) -> None:
        super().__init__()
        if window < 1:
            raise ValueError(f"LinearClassifier: window must be >= 1, got {window}")
        lt = graph.node_type(label_type)
        if not lt.is_classification:
            raise ValueError(f"LinearClassifier: node type {label_type!r} has no classes")
        self.graph = graph
        self.label_type = label_type
        self.window = int(window)
        self.input_types = tuple(input_types) if input_types is not None else tuple(
            t for t in graph.node_type_names if t != label_type
        )
        self.step_size = sum(graph.node_type(t).features * len(graph.nodes_of_type(t)) for t in self.input_types)
        self.classes = int(lt.classes)
        self.linear = nn.Linear(self.window * self.step_size, self.classes)

    def step_features(self, nodes: Mapping[str, np.ndarray]) -> np.ndarray:
        """Node arrays (..., N, F) per type -> the flat per-step vector (..., step_size)."""
        parts = [np.asarray(nodes[t], dtype=np.float32) for t in self.input_types]
        return np.concatenate([p.reshape(p.shape[:-2] + (-1,)) for p in parts], axis=-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # x: [M, window * step_size] -> scores [M, classes]
        return self.linear(x)

    def fit(
        self, sequences: Sequence[np.ndarray], labels: Sequence[np.ndarray], l2: float = 1e-3, iterations: int = 200,
        seed: int = 0,
    ) -> dict[str, float]:
        """Fit on per-step features (T_k, step_size) with per-step labels (T_k,) (labels < 0 are ignored).

        Returns the final training loss and accuracy.
        """
        X = np.concatenate([window_features(s, self.window) for s in sequences])
        Y = np.concatenate([np.asarray(y, dtype=np.int64) for y in labels])
        keep = Y >= 0
        X_t, Y_t = torch.from_numpy(X[keep]), torch.from_numpy(Y[keep])
        torch.manual_seed(seed)
        nn.init.zeros_(self.linear.weight)
        nn.init.zeros_(self.linear.bias)
        opt = torch.optim.LBFGS(self.parameters(), lr=1.0, max_iter=iterations, history_size=20, line_search_fn="strong_wolfe")

        def closure() -> torch.Tensor:
            opt.zero_grad()
            loss = nn.functional.cross_entropy(self(X_t), Y_t) + l2 * (self.linear.weight**2).sum()
            loss.backward()
            return loss

        opt.step(closure)
        with torch.no_grad():
            scores = self(X_t)
            loss = float(nn.functional.cross_entropy(scores, Y_t))
            acc = float((scores.argmax(1) == Y_t).float().mean())
        return {"loss": loss, "accuracy": acc}


class LinearPredictor(Predictor):
    """Plays an env with a :class:`LinearClassifier`; keeps the last ``window`` steps of every slot.

    ``act`` returns the class probabilities, (C,) for a single env or (B, C) for a vector env (a Box action).
    """

    def __init__(self, model: LinearClassifier, name: str = "linear") -> None:
        self.model = model
        self.name = name
        self.buffer: np.ndarray | None = None

    def reset(self, num_envs: int = 1) -> None:
        self.buffer = None

    def reset_slots(self, done: np.ndarray) -> None:
        if self.buffer is not None:
            self.buffer[np.asarray(done, dtype=bool)] = 0.0

    @torch.no_grad()
    def act(self, observation: Mapping[str, np.ndarray]) -> Any:
        m = self.model
        key0 = obs_key("node", m.input_types[0])
        single = np.asarray(observation[key0]).ndim == 2
        nodes = {t: np.asarray(observation[obs_key("node", t)]) for t in m.input_types}
        if single:
            nodes = {t: v[None] for t, v in nodes.items()}
        x = m.step_features(nodes)  # [B, step_size]
        B = x.shape[0]
        if self.buffer is None or self.buffer.shape[0] != B:
            self.buffer = np.zeros((B, m.window, m.step_size), dtype=np.float32)
        self.buffer[:, :-1] = self.buffer[:, 1:]  # shift the window in place (numpy copies overlapping slices safely)
        self.buffer[:, -1] = x
        p = torch.softmax(m(torch.from_numpy(self.buffer.reshape(B, -1))), dim=-1).numpy().astype(np.float32)
        return p[0] if single else p
