"""``srnn/ManeuverAnticipation-v0``: driver maneuver anticipation on the Brain4Cars st-graph.

``gymnasium.make("srnn_envs:srnn/ManeuverAnticipation-v0", data_root=None, fold=0, split="train",
folds="stratified")`` plays the sequences of one split of one cross-validation fold; without ``data_root`` (and without
``$SRNN_BRAIN4CARS_ROOT``) a synthetic source with the release's shapes is used. ``make_vector_env(num_envs, ...)``
is the native batched version (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``).

The contract shared with ``srnn/HighwayManeuver-v0`` (same observation keys and action):

- observation: ``spaces.Dict`` in the house layout (:mod:`srnn_envs.core`) of the st-graph of
  :mod:`srnn_envs.driving.graph`: ``node:driver`` (1, 1) = 1, ``node:inside`` (1, F_in), ``node:outside``
  (1, F_out), ``edge:driver-inside`` (1, 1 + F_in), ``edge:driver-outside`` (1, 1 + F_out), and ``node_mask:*`` /
  ``edge_mask:*`` (MultiBinary, all ones). Brain4Cars: F_in = 9, F_out = 4.
- action: ``Box(0, 1, (5,), float32)``, the probability of each maneuver in MANEUVERS order (straight, left lane
  change, right lane change, left turn, right turn). Each in [0, 1] and their sum positive (else a ValueError
  naming the entry: nothing is clipped or made uniform); the env divides by the sum.
- reward: ``reward="correct"`` (default): 1.0 when the most likely maneuver of the action is the sequence's
  maneuver, else 0.0; ``"probability"``: the probability given to it; ``"log_probability"``: its log (floored at
  log 1e-6). Every step is labelled with the sequence's maneuver (the anticipation target).
- info of each step: ``label`` (int, the maneuver index), ``time_to_maneuver`` (seconds from this step to the
  maneuver: ``(T - 1 - t) * step_seconds`` for 0-based step t of a T-step sequence, so the last observation is
  0 s before the maneuver and, for Brain4Cars' T = 7, step t = 1 is 4.0 s), ``correct`` (bool),
  ``probability`` (the normalised probability of the label), ``target:driver`` and ``t``. The reset info has
  ``sequence`` (index in the split), ``id`` (``"<class>:<index in its file>"``), ``label``, ``length``.

One episode is one sequence, one step per observation (0.8 s in the release).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
from gymnasium import spaces

from ..actions import check_probabilities
from ..core import ARRAY_ACTION_KEY, EpisodeState, STGraphTask
from ..entry import refuse_vector_render
from ..render import RENDER_MODES, PictureEnv, figure, figure_rgb
from ..stgraph import STGraphError
from .data import MANEUVERS, ManeuverDataset, load_maneuver_dataset, resolve_root
from .graph import DRIVER, maneuver_graph, maneuver_to_sequence
from .metrics import normalize_probabilities
from .protocol import split_indices
from .synthetic import synthetic_maneuver_dataset

__all__ = [
    "check_flat_action_format",
    "maneuver_probabilities",
    "one_slot_probabilities",
    "ManeuverActionTask",
    "REWARDS",
    "ManeuverTask",
    "ManeuverEnv",
    "make_env",
    "make_vector_env",
]

REWARDS = ("correct", "probability", "log_probability")

_NP_BOOLS = (np.False_, np.True_)  # np.bool_(x) by index: the same objects, without the constructor call


# ------------------------------------------------------------------------------------------ the task
def check_flat_action_format(action_format: str) -> None:
    """The maneuver action is one Box of probabilities, flat already: ``action_format`` can only be "flat"."""
    if action_format != "flat":
        raise ValueError(
            f"action_format={action_format!r}: the maneuver action is one Box of {len(MANEUVERS)} probabilities, "
            "already flat; use action_format='flat' (the default)"
        )


def maneuver_probabilities(action: Mapping[str, np.ndarray], classes: Sequence[str]) -> np.ndarray:
    """A batched maneuver action (:func:`~srnn_envs.core.batch_action` form) -> its probabilities (B, C) float64,
    normalised to sum 1 (:func:`~srnn_envs.driving.metrics.normalize_probabilities`), after
    :func:`~srnn_envs.actions.check_probabilities`: one array of C values in [0, 1] with a positive sum per slot.
    The action contract of ``srnn/ManeuverAnticipation-v0`` and ``srnn/HighwayManeuver-v0``."""
    return checked_probabilities(action, classes)[0]


def checked_probabilities(action: Mapping[str, np.ndarray], classes: Sequence[str]) -> tuple[np.ndarray, list[float] | None]:
    """:func:`maneuver_probabilities` and, where it checked one slot in Python (:func:`one_slot_probabilities`),
    that slot's normalised values as the list they were computed in (else None)."""
    if ARRAY_ACTION_KEY not in action or len(action) != 1:
        raise ValueError(
            f"action: expected one array of {len(classes)} maneuver probabilities, got a dict with keys {sorted(action)}"
        )
    a = action[ARRAY_ACTION_KEY]
    one = one_slot_probabilities(a, len(classes))
    if one is not None:
        return np.array([one]), one
    p = check_probabilities("action", a, len(classes), _ManeuverWords(classes))
    return normalize_probabilities(p, positive=True), None  # checked: every row has a positive sum


def one_slot_probabilities(a: Any, classes: int) -> list[float] | None:
    """One slot's action of fewer than 8 probabilities, checked and normalised in plain Python: the values
    :func:`maneuver_probabilities` gives for a (1, C) array, bit for bit (the bounds in float64; the sum in
    numpy's order, which below 8 values adds them one after the other from 0.0; one division each). None where
    it does not apply: another shape or dtype, 8 classes or more, or a value to reject (the numpy path then
    words the error). A step of one slot costs a few list operations instead of about ten numpy calls."""
    if type(a) is not np.ndarray or a.shape != (1, classes) or classes >= 8 or a.dtype.kind not in "fiu":
        return None
    return _normalised(a.tolist()[0])  # exact: every float32 / float16 / small integer is a float64


def _normalised(values: list[float]) -> list[float] | None:
    """:func:`one_slot_probabilities` on the values as Python numbers (fewer than 8)."""
    total = 0.0
    for x in values:
        if not 0.0 <= x <= 1.0:  # NaN fails both comparisons
            return None
        total += x
    if not total > 0.0:  # entries >= 0: the sum is positive iff one entry is
        return None
    return [x / total for x in values]


class _ManeuverWords:
    """"maneuver probabilities (end_action, ...)", worded only when a message is (the valid path builds no text)."""

    def __init__(self, classes: Sequence[str]) -> None:
        self.classes = classes

    def __format__(self, spec: str) -> str:
        return f"maneuver probabilities ({', '.join(self.classes)})"


class ManeuverActionTask(STGraphTask):
    """The maneuver action, reward and step info over a sequence bank, shared by the maneuver tasks: the action is
    one array of C probabilities per slot, checked and normalised (:func:`maneuver_probabilities`); the reward is
    ``reward_kind`` (one of :data:`REWARDS`) of the sequence's label. A subclass sets ``classes``,
    ``reward_kind``, ``label_type`` (the labelled node type), ``_labels`` (S,) (each sequence's maneuver) and
    implements :meth:`time_to_maneuver`."""

    classes: tuple[str, ...]
    reward_kind: str
    label_type: str
    _labels: np.ndarray
    #: the last checked action's array and, for one slot checked in Python, its values as a list (check_action)
    _one_slot: tuple[np.ndarray | None, list[float] | None] = (None, None)

    def build_action_space(self) -> spaces.Space:
        return spaces.Box(0.0, 1.0, (len(self.classes),), np.float32)

    def check_action(self, action: Mapping[str, np.ndarray], batch: int) -> Mapping[str, np.ndarray]:
        """The action is one array of C probabilities per slot (:func:`~srnn_envs.actions.check_probabilities`:
        each in [0, 1], a positive sum); passed on normalised to sum 1
        (:func:`~srnn_envs.driving.metrics.normalize_probabilities`)."""
        if len(action) == 1 and ARRAY_ACTION_KEY in action:  # the single env's step: one layer less
            values = one_slot_probabilities(action[ARRAY_ACTION_KEY], len(self.classes))
            if values is not None:
                p = np.array([values])
                self._one_slot = (p, values)
                return {ARRAY_ACTION_KEY: p}
        p, values = checked_probabilities(action, self.classes)
        # one slot's values as the list they were checked in, kept with their array: the single env's reward reads
        # the list back only for that very array (a hook may score another)
        self._one_slot = (p, values)
        return {ARRAY_ACTION_KEY: p}

    def time_to_maneuver(self, state: EpisodeState) -> np.ndarray:
        """(B,) seconds from every slot's current step to its maneuver (for a single env's state, ``state.single``,
        slot 0's may come as a scalar)."""
        raise NotImplementedError

    def reward_and_info(
        self, state: EpisodeState, action: Mapping[str, np.ndarray], targets: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        p = action[ARRAY_ACTION_KEY]  # checked and normalised by check_action
        if state.single:
            checked, values = self._one_slot
            if checked is not p or values is None:  # not checked in Python: p's values, if fewer than 8
                values = p[0].tolist() if p.shape[1] < 8 else None
            if values is not None:
                return self._one_slot_reward(state.seq.item(), values, self.time_to_maneuver(state),
                                             targets[self.label_type])
        B = state.seq.shape[0]
        y = self._labels[state.seq]
        p_y = p[np.arange(B), y]
        correct = p.argmax(axis=1) == y
        if self.reward_kind == "correct":
            reward = correct.astype(np.float64)
        elif self.reward_kind == "probability":
            reward = p_y.copy()
        else:
            reward = np.log(np.maximum(p_y, 1e-6))
        info = {
            "label": y, "time_to_maneuver": self.time_to_maneuver(state), "correct": correct, "probability": p_y,
            f"target:{self.label_type}": targets[self.label_type],
        }
        return reward, info


    def _one_slot_reward(
        self, seq: int, p: list[float], time_to_maneuver: Any, target: np.ndarray
    ) -> tuple[float, dict[str, Any]]:
        """:meth:`reward_and_info` of the single env, on sequence ``seq``'s step with the normalised
        probabilities as a list, the step's seconds to the maneuver and its target: the same values and types, as
        slot 0's (the first largest probability, as ``argmax``)."""
        label = self._labels[seq]  # np.int64, as slot 0 of the batched info
        y = int(label)
        p_y = p[y]
        correct = p.index(max(p)) == y  # no NaN here (checked): the first largest, as argmax
        if self.reward_kind == "correct":
            reward = float(correct)
        elif self.reward_kind == "probability":
            reward = p_y
        else:
            reward = float(np.log(np.maximum(p_y, 1e-6)))
        info = {
            "label": label, "time_to_maneuver": time_to_maneuver, "correct": _NP_BOOLS[correct],
            "probability": np.float64(p_y), f"target:{self.label_type}": target,
        }
        return reward, info


class ManeuverTask(ManeuverActionTask):
    """Batched episode logic: one episode is one sequence of ``dataset.subset(indices)``.

    Args:
        dataset: the maneuver data set.
        indices: the sequences to play (default: all).
        stats: (mean, std) arrays (F,) to z-score features with (the env passes training-split statistics).
        reward: one of :data:`REWARDS`.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 2}
    label_type = DRIVER

    def __init__(
        self, dataset: ManeuverDataset, indices: Sequence[int] | np.ndarray | None = None,
        stats: tuple[np.ndarray, np.ndarray] | None = None, reward: str = "correct", action_format: str = "flat",
    ) -> None:
        if reward not in REWARDS:
            raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
        check_flat_action_format(action_format)
        idx = np.arange(len(dataset)) if indices is None else np.asarray(indices, dtype=np.int64)
        if len(idx) == 0:
            raise STGraphError(f"{dataset.source}: the chosen split holds no sequence")
        self.dataset = dataset.subset(idx)
        self.indices = idx
        self.reward_kind = reward
        self.classes = tuple(dataset.classes)
        self.step_seconds = float(dataset.step_seconds)
        self.stats = stats
        graph = maneuver_graph(dataset.n_inside, dataset.n_outside, len(self.classes))
        mean, std = stats if stats is not None else (None, None)
        seqs = [
            maneuver_to_sequence(graph, x, int(y), {"id": sid, "label": int(y)}, mean, std)
            for x, y, sid in zip(self.dataset.features, self.dataset.labels, self.dataset.ids)
        ]
        super().__init__(graph, seqs, source=dataset.source, action_format="flat")
        # per sequence its maneuver (every step carries it); seconds to the maneuver by steps left + 1 (an autoreset
        # step of the vector env has t = length: -1 steps left)
        self._labels = self.bank.targets[DRIVER][:, 0, 0].astype(np.int64)
        self._ttm = np.round(np.arange(-1, int(self.bank.lengths.max())).astype(np.float64) * self.step_seconds, 9)
        # step_one's fused path: one slot's action shape, fewer than 8 classes (one_slot_probabilities), and none
        # of the hooks it stands for overridden by a subclass
        self._action_shape = (len(self.classes),)
        hooks = ("check_action", "reward_and_info", "targets", "time_to_maneuver", "on_step", "observe", "step_batch")
        self._fused = len(self.classes) < 8 and all(getattr(type(self), h) is getattr(ManeuverTask, h) for h in hooks)

    def time_to_maneuver(self, state: EpisodeState) -> np.ndarray:
        if state.single:  # slot 0's, a scalar
            return self._ttm[state.length.item() - state.t.item()]
        return self._ttm[state.length - state.t]  # round((length - 1 - t) * step_seconds, 9), t <= length

    def step_one(self, state: EpisodeState, action: Any) -> tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]:
        """The single env's step in one frame: the check and normalisation of the probabilities in Python
        (:func:`one_slot_probabilities`), :meth:`_one_slot_reward`, the clock and the episode copy's next
        observation, without the batched action dict and its array; the values and types of the batched path
        (:meth:`~srnn_envs.core.STGraphTask.step_one`), which takes any other action (to word its error) and every
        step of a subclass that overrides a hook of the step."""
        ep = state.episode
        if (type(action) is not np.ndarray or action.shape != self._action_shape or action.dtype.kind not in "fiu"
                or ep is None or not self._fused):
            return super().step_one(state, action)
        p = _normalised(action.tolist())
        if p is None:  # a value to reject: the batched path words the error
            return super().step_one(state, action)
        t, n = state.t.item(), ep.length
        target = ep.step_target_rows(t)[self.label_type]  # slot 0's, as the batched path unbatches it
        reward, info = self._one_slot_reward(state.seq.item(), p, self._ttm[n - t], target)
        info["t"] = t
        state.t[0] = t + 1
        done = t + 1 >= n
        return ep.steps[t + 1], reward, done, info  # row length after the final step: the last row again

    def episode_meta(self, state: EpisodeState, b: int) -> dict[str, Any]:
        meta = super().episode_meta(state, b)
        meta["maneuver"] = self.classes[meta["label"]]
        return meta


class ManeuverEnv(PictureEnv):
    """Driver maneuver anticipation on the Brain4Cars st-graph.

    ## Description
    One episode is one maneuver sequence (Brain4Cars: the 7 observations of the 5.6 s before the maneuver, one
    step per 0.8 s). At each step the agent sees the inside (face) and outside (lanes, intersection, speed)
    observations as the driver / inside / outside st-graph and gives the probability of each maneuver. The
    evaluation (:mod:`srnn_envs.driving.metrics`) turns the per-step probabilities into the paper's precision,
    recall and time-to-maneuver.

    ## Observation Space
    ``Dict``: ``node:driver`` Box (1, 1) (the constant 1), ``node:inside`` Box (1, F_in), ``node:outside``
    Box (1, F_out), ``edge:driver-inside`` Box (1, 1 + F_in), ``edge:driver-outside`` Box (1, 1 + F_out), masks
    ``node_mask:*`` / ``edge_mask:*`` MultiBinary (all ones). Features are z-scored with the statistics of the
    fold's training split unless ``normalize=False``.

    ## Action Space
    ``Box(0, 1, (5,), float32)``: the probability of straight, left lane change, right lane change, left turn,
    right turn, each in [0, 1] with a positive sum, normalised by the env to sum 1 (a value outside [0, 1], a NaN
    or an all-zero vector is a ValueError naming the entry). Flat already: ``action_format`` accepts "flat" only.

    ## Rewards
    ``reward="correct"``: 1 when the most likely maneuver is the sequence's, else 0 (``"probability"``,
    ``"log_probability"``: the probability of the true maneuver, its log).

    ## Episode End
    Terminates after the sequence's last observation (the step just before the maneuver); never truncates.

    ## Arguments
    ``data_root`` (None: ``$SRNN_BRAIN4CARS_ROOT`` or the synthetic source), ``fold`` (0-based), ``split``
    (train, test, fit, val, all), ``folds`` ("stratified" k-fold with ``k`` and ``seed``, or "released": the
    authors' split), ``setting`` (all, lane, turns: which classes' sequences), ``reward``, ``normalize``,
    ``val_fraction`` (the validation share of the training split for fit / val), ``synthetic`` (kwargs of
    :func:`~srnn_envs.driving.synthetic.synthetic_maneuver_dataset`), ``dataset`` (a :class:`ManeuverDataset` to use instead of loading),
    ``action_format`` ("flat"), ``render_mode`` ("rgb_array": the sequence so far and the predicted
    probabilities, :meth:`picture`).

    ## Version History
    * v0: initial version
    """

    def picture(self) -> np.ndarray:
        """The sequence so far (its inside and outside features, z-scored, step by step; the steps to come left
        blank) above the probabilities the agent gave at each step taken (stacked, the true maneuver marked)."""
        task: ManeuverTask = self.task
        st = self._state
        i, T = int(st.seq[0]), int(st.length[0])
        seen = min(len(self.steps) + 1, T)  # the observations shown so far (the reset's, then one per step)
        x = np.concatenate([task.bank.nodes[t][i, :T, 0, :] for t in ("inside", "outside")], axis=1).T.astype(float)
        x[:, seen:] = np.nan
        n_in = task.bank.nodes["inside"].shape[-1]
        label = int(task._labels[i])
        fig = figure(6.4, 4.4)
        top = fig.add_subplot(2, 1, 1)
        top.imshow(x, aspect="auto", cmap="coolwarm", vmin=-3, vmax=3, interpolation="nearest")
        top.axhline(n_in - 0.5, color="k", lw=0.8)
        top.set_yticks([(n_in - 1) / 2, n_in + (x.shape[0] - n_in - 1) / 2], ["inside", "outside"], fontsize=8)
        top.set_xticks(range(T), [""] * T)
        top.set_title("observed features (z-scored)", fontsize=8)
        bottom = fig.add_subplot(2, 1, 2)
        bottom.set_xlim(-0.5, T - 0.5)
        bottom.set_ylim(0, 1)
        colours = ["#7f8c8d", "#2e86c1", "#e67e22", "#27ae60", "#8e44ad"]
        if self.steps:
            p = normalize_probabilities(np.stack([a[ARRAY_ACTION_KEY] for a, _, _ in self.steps]))  # (steps, C)
            base = np.zeros(len(p))
            for c, name in enumerate(task.classes):
                bottom.bar(range(len(p)), p[:, c], bottom=base, color=colours[c % 5], label=name, width=0.8)
                base += p[:, c]
            bottom.legend(fontsize=6, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncols=len(task.classes))
        bottom.set_xticks(range(T), [f"{(T - 1 - t) * task.step_seconds:.1f}" for t in range(T)], fontsize=7)
        bottom.set_xlabel("seconds to the maneuver", fontsize=8)
        bottom.set_ylabel("probability", fontsize=8)
        bottom.tick_params(labelsize=7)
        fig.suptitle(f"{task.bank.meta[i]['id']}: {task.classes[label]} (true), step {len(self.steps)}/{T}", fontsize=9)
        fig.tight_layout()
        return figure_rgb(fig)

    @property
    def dataset(self) -> ManeuverDataset:
        return self.task.dataset  # type: ignore[attr-defined]


def _build_task(
    data_root: str | None = None, fold: int = 0, split: str = "train", folds: str = "stratified", k: int = 5,
    seed: int = 0, setting: str = "all", reward: str = "correct", normalize: bool = True, val_fraction: float = 0.2,
    synthetic: Mapping[str, Any] | None = None, dataset: ManeuverDataset | None = None, action_format: str = "flat",
) -> ManeuverTask:
    check_flat_action_format(action_format)
    data = dataset if dataset is not None else load_source(data_root, synthetic)
    kw = dict(fold=fold, folds=folds, k=k, seed=seed, setting=setting, data_root=data_root, val_fraction=val_fraction)
    idx = split_indices(data, split, **kw)
    stats = None
    if normalize:
        # statistics of the fitting sequences only: the training split, less the validation part when the env
        # plays fit / val, so nothing of a held-out sequence leaks into the features
        ref = split_indices(data, "fit" if split in ("fit", "val") else ("all" if split == "all" else "train"), **kw)
        allx = np.concatenate([data.features[i] for i in ref], axis=0).astype(np.float64)
        mean = allx.mean(axis=0)
        std = allx.std(axis=0)
        stats = (mean.astype(np.float32), np.where(std > 1e-8, std, 1.0).astype(np.float32))
    return ManeuverTask(data, idx, stats, reward, action_format)


def make_env(render_mode: str | None = None, **kwargs: Any) -> ManeuverEnv:
    """Entry point of ``srnn/ManeuverAnticipation-v0``; kwargs as in :class:`ManeuverEnv` (Arguments)."""
    return ManeuverEnv(_build_task(**kwargs), render_mode=render_mode)


def make_vector_env(num_envs: int = 1, **kwargs: Any):
    """Vector entry point: :class:`~srnn_envs.vector.STGraphVectorEnv` over the same task."""
    from ..vector import STGraphVectorEnv

    refuse_vector_render(kwargs)
    return STGraphVectorEnv(_build_task(**kwargs), num_envs)


def load_source(data_root: str | None = None, synthetic: Mapping[str, Any] | None = None) -> ManeuverDataset:
    """The real data set under ``data_root`` (or ``$SRNN_BRAIN4CARS_ROOT``), else the synthetic one."""
    root = resolve_root(data_root)
    if root is None:
        return synthetic_maneuver_dataset(**dict(synthetic or {}))
    return load_maneuver_dataset(root)
