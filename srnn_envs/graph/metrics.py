"""Scores of the graph task, from a played rollout (:func:`srnn_envs.graph.protocol.play_windows`).

- Regression: RMSE per forecast step k = 1..H, in the data's units: for every regression node the root of the
  mean squared error over the test windows and the node's features, then the mean over the regression nodes (of
  every regression type). ``rmse_mean`` is the mean over the H steps.
- Classification, per node type: accuracy and macro F1 over every labelled step of every window (seed and
  forecast steps), macro F1 as CAD-120 computes it (mean over the classes that occur in the truth or the
  predictions of per-class F1; :func:`srnn_envs.activity.metrics.macro_scores`).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from ..activity.metrics import confusion_matrix, macro_scores
from ..stgraph import STGraph

__all__ = ["forecast_rmse", "label_scores", "score_rollout", "format_table"]


def forecast_rmse(forecast: Mapping[str, np.ndarray], truth: Mapping[str, np.ndarray]) -> np.ndarray:
    """(H,) RMSE per forecast step: ``forecast[type]``, ``truth[type]`` are (W, H, N, F); per node the root of the
    mean over windows and features, then the mean over all nodes."""
    per_node = []
    for t, f in forecast.items():
        se = (np.asarray(f, np.float64) - np.asarray(truth[t], np.float64)) ** 2  # [W, H, N, F]
        per_node.append(np.sqrt(se.mean(axis=(0, 3))))  # [H, N]
    if not per_node:
        raise ValueError("forecast_rmse: the graph has no regression node type")
    return np.concatenate(per_node, axis=1).mean(axis=1)


def label_scores(labels: np.ndarray, truth: np.ndarray, classes: int) -> dict[str, float]:
    """``{"accuracy", "macro_f1"}`` of predicted ``labels`` against ``truth`` (same shape; truth < 0 unscored)."""
    s = macro_scores(confusion_matrix(truth, labels, classes))
    return {"accuracy": s["accuracy"], "macro_f1": s["f1_mean"]}


def score_rollout(graph: STGraph, rollout: Mapping[str, Any]) -> dict[str, Any]:
    """The metrics of one predictor: ``{"rmse": {"1": x, ..., "H": x}, "rmse_mean": x, "accuracy": {type: a},
    "macro_f1": {type: f}, "windows": W}`` (regression keys only when the graph has regression types, label keys
    only for classification types)."""
    out: dict[str, Any] = {"windows": len(rollout["windows"])}
    if rollout["forecast"]:
        rmse = forecast_rmse(rollout["forecast"], rollout["truth"])
        out["rmse"] = {str(k + 1): float(v) for k, v in enumerate(rmse)}
        out["rmse_mean"] = float(rmse.mean())
    if rollout["labels"]:
        scores = {t: label_scores(rollout["labels"][t], rollout["label_truth"][t], graph.node_type(t).classes)
                  for t in rollout["labels"]}
        out["accuracy"] = {t: s["accuracy"] for t, s in scores.items()}
        out["macro_f1"] = {t: s["macro_f1"] for t, s in scores.items()}
    return out


def format_table(results: Sequence[Mapping[str, Any]], steps: Sequence[int] | None = None) -> str:
    """A text table, one row per ``{"predictor": label, "metrics": score_rollout(...)}``: RMSE at ``steps``
    (default 1, H/2 and H), its mean, and accuracy / macro F1 (%) per classification type."""
    first = results[0]["metrics"]
    H = len(first.get("rmse", {}))
    if steps is None:
        steps = sorted({1, max(1, H // 2), H}) if H else []
    label_types = list(first.get("accuracy", {}))
    head = ["predictor"] + [f"RMSE@{k}" for k in steps] + (["RMSE mean"] if H else [])
    head += [f"{t} acc %" for t in label_types] + [f"{t} F1 %" for t in label_types]
    rows = []
    for r in results:
        m = r["metrics"]
        row = [str(r["predictor"])] + [f"{m['rmse'][str(k)]:.4f}" for k in steps] + ([f"{m['rmse_mean']:.4f}"] if H else [])
        row += [f"{100 * m['accuracy'][t]:.1f}" for t in label_types] + [f"{100 * m['macro_f1'][t]:.1f}" for t in label_types]
        rows.append(row)
    widths = [max(len(x[i]) for x in [head] + rows) for i in range(len(head))]
    line = lambda cells: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))  # noqa: E731
    return "\n".join([line(head), line(["-" * w for w in widths])] + [line(r) for r in rows])
