"""``render_mode="rgb_array"`` for the sequence-backed envs: drawing helpers and the env base that remembers a step.

Pictures are drawn with matplotlib on a bare ``Figure`` with an Agg canvas (no pyplot, no global backend switch,
nothing left open) and returned as (H, W, 3) uint8 arrays, Gymnasium's ``rgb_array`` convention.

:class:`PictureEnv` is an :class:`~srnn_envs.core.STGraphEnv` that, when it renders, keeps every step of the
current episode (the action in its dict form and the step's info) so that :meth:`PictureEnv.render` can draw the
step just scored; an env without ``render_mode`` keeps nothing and steps at the base env's speed. Its default
picture (:func:`graph_step_picture`) shows any st-graph: the observed node features per node type and, once a step
is taken, the prediction beside the target of every node type with an output. Task envs override
:meth:`PictureEnv.picture` with their own (the activity and maneuver envs).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from .core import STGraphEnv, STGraphTask, batch_action
from .stgraph import STGraph, obs_key

__all__ = ["RENDER_MODES", "figure", "figure_rgb", "PictureEnv", "graph_step_picture", "label_table"]

#: the render modes of the envs built on :class:`PictureEnv` (task ``metadata["render_modes"]``)
RENDER_MODES = ["rgb_array"]

#: colours of a correct / wrong / unscored label
OK, WRONG, NONE = "#1e8449", "#c0392b", "#95a5a6"


def figure(width: float = 6.4, height: float = 3.6, dpi: int | None = 80):
    """A bare matplotlib ``Figure`` (``width`` x ``height`` inches at ``dpi``; None: matplotlib's default) on its
    own Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def figure_rgb(fig) -> np.ndarray:
    """Draw ``fig`` and return its pixels, (H, W, 3) uint8 (a copy: the canvas buffer is reused)."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


class PictureEnv(STGraphEnv):
    """An :class:`STGraphEnv` with ``render_mode="rgb_array"``: :meth:`render` draws :meth:`picture`.

    While rendering, ``steps`` holds the current episode's steps so far as ``(action, reward, info)``: the action
    as a dict keyed like :meth:`STGraphTask.action_parts` (a flat action split; a plain array action under
    ``"action"``), arrays without the batch axis, and the reward and info that step returned.
    """

    def __init__(self, task: STGraphTask, render_mode: str | None = None) -> None:
        super().__init__(task, render_mode=render_mode)
        self.steps: list[tuple[dict[str, np.ndarray], float, dict[str, Any]]] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self.steps = []
        return super().reset(seed=seed, options=options)

    _records_steps = True  # STGraphEnv.step hands every valid step to record_step while rendering

    def record_step(self, action: Any, out: tuple) -> None:
        parts = batch_action(action)  # the action was valid: step() checked it
        if self.task._flat_layout is not None:
            parts = self.task.unflatten_action(parts)
        self.steps.append(({k: np.asarray(v)[0] for k, v in parts.items()}, out[1], out[4]))

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return self.picture()

    def episode_title(self) -> str:
        """``"<sequence id>: step k/T"``, k the steps scored so far (0 after a reset)."""
        i = int(self._state.seq[0])
        name = self.task.bank.meta[i].get("id", f"sequence {i}")
        return f"{name}: step {len(self.steps)}/{int(self._state.length[0])}"

    def picture(self) -> np.ndarray:
        """The default picture: :func:`graph_step_picture` of the current observation and the last step."""
        obs = self.task.observe(self._state, 0)
        action, reward, info = self.steps[-1] if self.steps else (None, None, None)
        title = self.episode_title() + ("" if reward is None else f", reward {reward:.3g}")
        return graph_step_picture(self.task.graph, obs, action, info, title)


def graph_step_picture(
    graph: STGraph, obs: Mapping[str, np.ndarray], action: Mapping[str, np.ndarray] | None,
    info: Mapping[str, Any] | None, title: str,
) -> np.ndarray:
    """One st-graph step as a picture, (H, W, 3) uint8.

    Top row, per node type: the observed node features ``obs["node:<type>"]`` (N, F) as a heat map (a masked node's
    row left blank). Bottom row, per node type with an output, once a step is taken (``action`` and ``info``; else
    empty, so every picture of an env has one size): the prediction (dots) beside ``info["target:<type>"]``
    (crosses) for regression, node by node; the predicted and the true label of each node for classification.
    """
    types = graph.node_types
    outputs = [t for t in types if t.output_size]
    rows = 2 if outputs else 1  # the same size every step (a video of the episode needs that)
    fig = figure(max(3.2, 2.6 * len(types)), 2.4 * rows + 0.5)
    for i, t in enumerate(types):
        ax = fig.add_subplot(rows, len(types), i + 1)
        x = np.asarray(obs[obs_key("node", t.name)], dtype=np.float64).copy()
        mask = np.asarray(obs[obs_key("node_mask", t.name)]).astype(bool)
        x[~mask] = np.nan
        ax.imshow(x, aspect="auto", cmap="viridis", interpolation="nearest")
        names = graph.nodes_of_type(t.name)
        if len(names) <= 12:
            ax.set_yticks(range(len(names)), names, fontsize=7)
        ax.set_xlabel("feature", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.set_title(f"{t.name}: observed", fontsize=8)
    for i, t in enumerate(outputs):
        ax = fig.add_subplot(rows, len(outputs), len(outputs) + i + 1)
        ax.set_title(f"{t.name}: prediction of the step", fontsize=8)
        if action is None:
            ax.axis("off")
            ax.text(0.5, 0.5, "no step yet", ha="center", va="center", fontsize=8, color=NONE, transform=ax.transAxes)
            continue
        pred = np.asarray(action[obs_key("node", t.name)])
        target = np.asarray(info[f"target:{t.name}"])
        if t.is_classification:
            ax.axis("off")
            for n, (p, y) in enumerate(zip(pred.reshape(-1), target.reshape(-1))):
                colour = NONE if y < 0 else OK if p == y else WRONG
                ax.text(0.02, 1 - (n + 1) / (len(pred) + 1), f"{graph.nodes_of_type(t.name)[n]}: predicted {int(p)}, "
                        f"true {int(y)}", color=colour, fontsize=7, transform=ax.transAxes)
        else:
            k = np.arange(pred.size)
            ax.plot(k, target.reshape(-1), "kx", ms=5, label="target")
            ax.plot(k, pred.reshape(-1), "o", ms=4, color="#2e86c1", label="prediction")
            ax.set_xlabel("node x feature", fontsize=7)
            ax.tick_params(labelsize=7)
            ax.legend(fontsize=6, loc="best")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return figure_rgb(fig)


def label_table(
    ax, rows: Sequence[str], columns: Sequence[tuple[str, Sequence[str], Sequence[str], Sequence[bool | None]]],
) -> None:
    """A table of labels on ``ax``: one line per entry of ``rows``; per column ``(heading, truths, predictions,
    correct)`` with ``correct`` None for an unscored entry (drawn grey), True / False green / red."""
    ax.axis("off")
    n = len(rows) + 1
    xs = np.linspace(0.0, 1.0, len(columns) + 2)[:-1]
    ax.text(xs[0], 1 - 0.5 / n, "node", fontsize=8, weight="bold", transform=ax.transAxes, va="center")
    for j, (heading, *_rest) in enumerate(columns):
        ax.text(xs[j + 1], 1 - 0.5 / n, heading, fontsize=8, weight="bold", transform=ax.transAxes, va="center")
    for i, name in enumerate(rows):
        y = 1 - (i + 1.5) / n
        ax.text(xs[0], y, name, fontsize=8, transform=ax.transAxes, va="center")
        for j, (_, truths, preds, correct) in enumerate(columns):
            c = correct[i]
            colour = NONE if c is None else OK if c else WRONG
            ax.text(xs[j + 1], y, f"{truths[i]} / {preds[i]}", fontsize=7, color=colour, transform=ax.transAxes,
                    va="center")

