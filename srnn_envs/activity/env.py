"""CAD-120 activity detection and anticipation as a Gymnasium env: ``srnn/ActivityAnticipation-v0``
(``gymnasium.make("srnn_envs:srnn/ActivityAnticipation-v0", mode="anticipation")``).

Built on :class:`~srnn_envs.core.STGraphTask` (one video = one episode, one segment = one step), so the single env
(:class:`ActivityEnv`) and the native batched vector env (:class:`ActivityVectorEnv`) share one episode logic.
No torch here.

Sources: the real release read by :func:`~srnn_envs.activity.data.load_cad120` when ``data_root`` (or the
``SRNN_CAD120_ROOT`` environment variable) names a folder, else the synthetic videos of
:func:`~srnn_envs.activity.synthetic.generate_videos` (the default: no download needed).

Leave-one-subject-out: ``fold`` names the held-out subject (its name, e.g. ``"S3"``, or its index in the sorted
subject list); ``split="test"`` plays that subject's videos, ``split="train"`` every other subject's; with
``fold=None`` the split must be ``"all"`` (every video).
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
from gymnasium import spaces

from ..actions import check_parts, one_slot_labels, part_checks
from ..core import BorrowedEpisode, EpisodeState, STGraphTask, fresh
from ..entry import refuse_vector_render
from ..render import RENDER_MODES, PictureEnv, figure, figure_rgb, label_table
from ..stgraph import obs_key
from ..batches import STSequence
from ..vector import STGraphVectorEnv
from .graph import MODES, NEXT_SUFFIX, activity_graph, video_to_sequence
from .data import AFFORDANCES, SUB_ACTIVITIES, Video, load_cad120, resolve_root
from .protocol import select_fold
from .synthetic import generate_videos

__all__ = [
    "ACTION_FORMATS",
    "ActivityTask",
    "ActivityEnv",
    "ActivityVectorEnv",
    "make_env",
    "make_vector_env",
]

#: "flat" is one MultiDiscrete of every label (see :mod:`srnn_envs.core`); "multidiscrete" is its older name
ACTION_FORMATS = ("dict", "flat", "multidiscrete")
class ActivityTask(STGraphTask):
    """Detection / anticipation / multitask labelling of CAD-120 videos over the human-object st-graph.

    Targets per mode are those of :func:`~srnn_envs.activity.graph.video_to_sequence`; a label of -1 (padded
    object slot, or the next-segment label of a video's last segment) is never scored.
    """

    metadata: dict[str, Any] = {"render_modes": RENDER_MODES, "render_fps": 2}
    #: a segment's observation is about 5,900 floats (23 KB): the single env hands out read-only row views of the
    #: tables instead of copying each video's rows at every reset (:class:`~srnn_envs.core.BorrowedEpisode`)
    borrow_rows = True

    def __init__(
        self,
        videos: Sequence[Video],
        mode: str = "detection",
        max_objects: int = 5,
        action_format: str = "dict",
        source: str = "cad120",
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if action_format not in ACTION_FORMATS:
            raise ValueError(f"action_format must be one of {ACTION_FORMATS}, got {action_format!r}")
        self.mode = mode
        self.max_objects = int(max_objects)
        graph = activity_graph(max_objects)
        seqs = [video_to_sequence(v, graph, mode) for v in videos]
        self.sequences: list[STSequence] = seqs
        # (action key, target key, node type) of every labelled output
        self.outputs: list[tuple[str, str, str]] = []
        suffixes = {"detection": [""], "anticipation": [""], "multitask": ["", NEXT_SUFFIX]}[mode]
        for suffix in suffixes:
            for t in ("human", "object"):
                self.outputs.append((obs_key("node", t + suffix), t + suffix, t))
        self._slots = {t: len(graph.nodes_of_type(t)) for t in ("human", "object")}
        flat = action_format in ("flat", "multidiscrete")
        super().__init__(graph, seqs, source=source, action_format="flat" if flat else "dict")
        # (S, M) file object id per slot of every sequence, read by each step's info
        self._object_ids = np.stack([m["object_ids"] for m in self.bank.meta])
        self._checks = part_checks(self.action_parts(), self._flat_layout, "per output one label per node")
        # (S*T, N) per output: the target where the label counts (unmasked node, target >= 0), else -1, which no
        # checked action label equals (labels are in [0, classes)); and the number of labels that count per row
        self._scoring_rows = {}
        for _, tkey, t in self.outputs:
            y = self._target_rows[tkey]
            valid = np.repeat(self.bank.node_mask[t], self._steps_per_row, axis=0) & (y >= 0)
            self._scoring_rows[tkey] = (np.where(valid, y, -1), valid.sum(axis=1))
        #: per output (action key, target key, and its info keys: target, correct, scored)
        self._info_keys = [(a, k, f"target:{k}", f"correct:{k}", f"scored:{k}") for a, k, _ in self.outputs]
        # the single env's step compares Python ints: each scoring row as a list, once; its counts as numpy int64
        # scalars (immutable: handed out as they are), the scored ones per row and every count of correct labels
        self._scoring_lists = {k: scoring.tolist() for k, (scoring, _) in self._scoring_rows.items()}
        self._scored_lists = {k: list(scored) for k, (_, scored) in self._scoring_rows.items()}
        self._counts = tuple(np.int64(i) for i in range(max(s.shape[1] for s, _ in self._scoring_rows.values()) + 1))
        # (S*T) read-only (M,) rows of every (sequence, step)'s object ids: the info of a borrowed episode's step
        rows = np.repeat(self._object_ids, self._steps_per_row, axis=0)
        rows.flags.writeable = False
        self._object_id_rows = list(rows)
        # step_one's fused path: a Dict action of at most 32 labels a key (one_slot_labels), and none of the hooks
        # it stands for overridden by a subclass
        hooks = ("check_action", "reward_and_info", "targets", "on_step", "observe", "step_batch")
        small = all(int(np.prod(shape)) <= 32 for _, _, shape, _ in self._checks.entries)
        self._fused = (self._flat_layout is None and small
                       and all(getattr(type(self), h) is getattr(ActivityTask, h) for h in hooks))

    # ------------------------------------------------------------------ spaces
    def build_observation_space(self) -> spaces.Dict:
        """The base Dict; feature Boxes get the bounds [0, 1] when every feature of the source lies there (the
        release's features are binary), else they stay unbounded."""
        base = super().build_observation_space()
        parts = list(self.bank.nodes.values()) + list(self.bank.edges.values())
        if not all(float(a.min(initial=0.0)) >= 0.0 and float(a.max(initial=0.0)) <= 1.0 for a in parts):
            return base
        d = {}
        for k, sp in base.spaces.items():
            d[k] = spaces.Box(0.0, 1.0, sp.shape, np.float32) if isinstance(sp, spaces.Box) else sp
        return spaces.Dict(d)

    def action_parts(self) -> list[tuple[str, spaces.Space]]:
        """One MultiDiscrete of labels per output, in output order (human, object, then the ``:next`` ones)."""
        n = self._slots
        classes = {"human": len(SUB_ACTIVITIES), "object": len(AFFORDANCES)}
        return [(k, spaces.MultiDiscrete(np.full(n[t], classes[t], dtype=np.int64))) for k, _, t in self.outputs]

    def check_action(self, action: Mapping[str, np.ndarray], batch: int) -> Mapping[str, np.ndarray]:
        """Every output's labels (:func:`~srnn_envs.actions.check_labels`): the keys of the space, (B, N) integers
        in [0, classes) (a padded slot's label too: it is ignored, but it must be a label). A flat action has been
        split by the core already; messages name its entries."""
        check_parts(action, self._checks)
        return action

    # ------------------------------------------------------------------ reward
    def reward_and_info(
        self, state: EpisodeState, action: Mapping[str, np.ndarray], targets: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reward = number of correct labels (unmasked nodes with a target >= 0) over every output of the mode.

        Info per output ``<key>`` in {human, object, human:next, object:next}: ``target:<key>`` (B, N) labels,
        ``correct:<key>`` and ``scored:<key>`` counts; ``object_ids`` (B, M) the file object id in each slot
        (-1 for padding), stable over the episode. A flat action has been split into the dict form by the core.
        """
        B = state.seq.shape[0]
        if state.single:
            labels = [np.asarray(action[akey]).ravel().tolist() for akey, *_ in self._info_keys]
            s = state.seq.item()
            return self._one_slot_reward(self.row(state, 0), labels, targets, self._object_ids[s : s + 1].copy())
        rows = self.step_rows(state)
        reward = np.zeros(B, dtype=np.float64)
        info: dict[str, np.ndarray] = {}
        for akey, tkey, t in self.outputs:
            y = targets[tkey]
            scoring, scored = self._scoring_rows[tkey]
            # labels in [0, classes) (check_action): equal to a scoring target only where the label counts
            correct = np.add.reduce(np.asarray(action[akey]) == scoring[rows], axis=1)
            reward += correct
            info[f"target:{tkey}"] = y  # the bank's rows taken by fancy indexing: already a fresh array
            info[f"correct:{tkey}"] = correct
            info[f"scored:{tkey}"] = fresh(scored, rows)
        info["object_ids"] = self._object_ids[state.seq]
        return reward, info

    def _one_slot_reward(
        self, r: int, labels: Sequence[list[int]], targets: Mapping[str, np.ndarray], object_ids: np.ndarray
    ) -> tuple[float, dict[str, Any]]:
        """:meth:`reward_and_info` of the single env at table row ``r`` of sequence ``s``, the action's labels a
        list of Python ints per output (checked): the same values and types, as slot 0's (the counts as numpy
        int64 scalars). Python ints compare faster than one numpy comparison of arrays this small and its count.
        ``unbatched``: the info's arrays without the slot axis (targets ``(1, N)`` taken at 0), as the env hands
        them out."""
        reward = 0
        info: dict[str, Any] = {}
        for (akey, tkey, target_key, correct_key, scored_key), v in zip(self._info_keys, labels):
            hits = sum(map(int.__eq__, v, self._scoring_lists[tkey][r]))
            reward += hits
            info[target_key] = targets[tkey]
            info[correct_key] = self._counts[hits]
            info[scored_key] = self._scored_lists[tkey][r]
        info["object_ids"] = object_ids
        return float(reward), info

    def step_one(self, state: EpisodeState, action: Any) -> tuple[dict[str, np.ndarray], float, bool, dict[str, Any]]:
        """The single env's step in one frame: each output's labels checked as Python ints
        (:func:`~srnn_envs.actions.one_slot_labels`), :meth:`_one_slot_reward`, the clock and the episode copy's
        next observation, without the batched action dict; the values and types of the batched path
        (:meth:`~srnn_envs.core.STGraphTask.step_one`), which takes any other action (to word its error) and every
        step of a subclass that overrides a hook of the step."""
        ep = state.episode
        # the space's keys: as many, each present (get: None is no array, which one_slot_labels refuses)
        if type(action) is not dict or ep is None or not self._fused or len(action) != len(self._checks.entries):
            return super().step_one(state, action)
        labels = []
        for key, _, shape, classes in self._checks.entries:
            v = one_slot_labels(action.get(key), shape, classes)
            if v is None:  # not one slot's valid labels: the batched path checks (and words the error)
                return super().step_one(state, action)
            labels.append(v)
        t, n, s = state.t.item(), ep.length, state.seq.item()
        r = s * self._steps_per_row + state.start.item() + t
        # a borrowed episode's targets and object ids are read-only rows (prebuilt views), as its observations
        borrowed = type(ep) is BorrowedEpisode
        reward, info = self._one_slot_reward(r, labels, ep.step_target_rows(t),
                                             self._object_id_rows[r] if borrowed else self._object_ids[s].copy())
        info["t"] = t
        state.t[0] = t + 1
        return ep.steps[t + 1], reward, t + 1 >= n, info  # row length after the final step: the last row again

    def episode_meta(self, state: EpisodeState, b: int) -> dict[str, Any]:
        meta = super().episode_meta(state, b)
        meta["object_ids"] = np.array(meta["object_ids"], copy=True)
        return meta


class ActivityEnv(PictureEnv):
    """CAD-120 activity detection / anticipation: one episode is one video, one step is one segment.

    ## Description
    The paper's human-object st-graph (Jain et al., CVPR 2016, Figure 3; Koppula et al.'s features): a human node
    and up to ``max_objects`` object nodes. At step t the agent sees segment t's features and labels the human's
    sub-activity (10 classes) and every object's affordance (12 classes): those of segment t (``detection``), of
    segment t+1 (``anticipation``), or both (``multitask``).

    ## Observation Space
    ``Dict``: ``node:human`` (1, 630), ``node:object`` (M, 180), ``edge:human-object`` (M, 400),
    ``edge:object-object`` (M(M-1)/2, 200; absent when M = 1; the mean of the two directed release vectors),
    ``edge:human/temporal`` (1, 160), ``edge:object/temporal`` (M, 40) (segment t-1 to t; zeros at t = 0), and a
    ``node_mask:``/``edge_mask:`` MultiBinary per type. Objects fill the first slots in increasing file id;
    padded slots are zeros with mask 0. A step's observation and info targets are read-only views of the env's
    tables (nothing is copied per video; copy an array to write into it); the reset's observation is a fresh copy.

    ## Action Space
    ``action_format="dict"``: ``node:human`` MultiDiscrete([10]), ``node:object`` MultiDiscrete([12] * M);
    multitask adds ``node:human:next`` and ``node:object:next`` (the next segment's labels).
    ``action_format="flat"`` (or its older name ``"multidiscrete"``): the same labels flattened in that order into
    one MultiDiscrete (what stable-baselines3's algorithms accept). Labels of padded slots are ignored.

    ## Rewards
    The number of correct labels of the step over every scored node (unmasked, target >= 0).

    ## Episode End
    Terminates after the video's last segment; never truncates. In anticipation the last segment has no next
    segment: it is still a step, with nothing scored (reward 0).

    ## Arguments
    ``mode`` ("detection" | "anticipation" | "multitask"), ``data_root`` (None: ``SRNN_CAD120_ROOT`` or the
    synthetic source), ``fold`` (held-out subject name or index, None for all videos), ``split`` ("all" | "train"
    | "test"), ``max_objects`` (object slots, default 5; a video with more objects is an error, nothing is
    dropped), ``action_format``, ``include_unlisted`` (the release's unlisted segments, see the loader),
    ``synthetic`` (options of the synthetic source), ``videos`` (pre-loaded videos instead of a source).

    Info: reset gives ``video_id``, ``subject``, ``object_ids`` (stable file ids per slot, -1 = padding),
    ``num_objects``; every step gives ``target:<key>``, ``correct:<key>``, ``scored:<key>``, ``object_ids``.

    ``render_mode="rgb_array"``: :meth:`render` draws the segment's labels, true / predicted per node and output,
    and the object slots (file id, or empty).

    ## Version History
    * v0: initial version
    """

    def picture(self) -> np.ndarray:
        """The segment just scored (after a reset: the first segment, nothing predicted yet): one line per node
        (the human, each object slot with its file id, or empty), per labelled segment (this one, the next one)
        the true / predicted labels, green when right, red when wrong, grey when not scored (a padded slot, no
        next segment)."""
        task: ActivityTask = self.task
        st = self._state
        meta = task.episode_meta(st, 0)
        if self.steps:
            action, reward, info = self.steps[-1]
            truth = {tkey: np.asarray(info[f"target:{tkey}"]) for _, tkey, _ in task.outputs}
        else:
            action, reward = None, None
            truth = {k: v[0] for k, v in task.targets(st).items()}
        ids = meta["object_ids"]
        rows = ["human"] + [f"object {k} (id {int(i)})" if i >= 0 else f"slot {k} (empty)" for k, i in enumerate(ids)]
        names = {"human": SUB_ACTIVITIES, "object": AFFORDANCES}
        columns = []
        for i in range(0, len(task.outputs), 2):  # (human, object) per labelled segment
            truths, preds, correct = [], [], []
            for akey, tkey, t in task.outputs[i : i + 2]:
                for n, y in enumerate(truth[tkey]):
                    present = t == "human" or ids[n] >= 0
                    truths.append(names[t][int(y)] if y >= 0 else "-")
                    p = None if action is None or not present else int(action[akey][n])
                    preds.append("-" if p is None else names[t][p])
                    correct.append(None if p is None or y < 0 else p == int(y))
            nxt = task.outputs[i][1].endswith(NEXT_SUFFIX) or task.mode == "anticipation"
            columns.append(("next segment" if nxt else "this segment", truths, preds, correct))
        fig = figure(7.2, 0.6 + 0.3 * (len(rows) + 1))
        label_table(fig.add_axes((0.02, 0.02, 0.96, 0.78)), rows, columns)
        score = "" if reward is None else f", reward {reward:g}"
        fig.suptitle(f"{meta['video_id']} ({meta['subject']}), {task.mode}: segment {max(len(self.steps), 1)}/"
                     f"{meta['length']}{score} (true / predicted)", fontsize=9)
        return figure_rgb(fig)


class ActivityVectorEnv(STGraphVectorEnv):
    """B slots of one :class:`ActivityTask`, stepped together (NEXT_STEP autoreset)."""


def _task(
    mode: str = "detection",
    data_root: str | None = None,
    fold: str | int | None = None,
    split: str = "all",
    max_objects: int = 5,
    action_format: str = "dict",
    include_unlisted: bool = False,
    synthetic: Mapping[str, Any] | None = None,
    videos: Sequence[Video] | None = None,
) -> ActivityTask:
    if videos is not None and (data_root is not None or synthetic):
        raise ValueError("give either videos= or a source (data_root= / synthetic=), not both")
    pool = list(videos) if videos is not None else load_videos(data_root, synthetic, include_unlisted)
    root = resolve_root(data_root) if videos is None else None
    chosen = select_fold(pool, fold, split)
    source = f"cad120 {root}" if root else "cad120 synthetic"
    return ActivityTask(chosen, mode=mode, max_objects=max_objects, action_format=action_format, source=source)


def make_env(render_mode: str | None = None, **kwargs: Any) -> ActivityEnv:
    """Entry point of ``srnn/ActivityAnticipation-v0``; keyword arguments in :class:`ActivityEnv`'s docstring."""
    return ActivityEnv(_task(**kwargs), render_mode=render_mode)


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> ActivityVectorEnv:
    """Vector entry point: ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``."""
    refuse_vector_render(kwargs)
    return ActivityVectorEnv(_task(**kwargs), num_envs)


#: the options of the synthetic source (keyword arguments of generate_videos)
_SYNTHETIC_KEYS = {"subjects", "videos_per_subject", "seed", "signal", "informative", "world_seed"}


def load_videos(data_root: str | None = None, synthetic: Mapping[str, Any] | None = None,
                include_unlisted: bool = False) -> list[Video]:
    """The real videos under ``data_root`` (or ``SRNN_CAD120_ROOT``), else the synthetic ones (``synthetic`` are
    keyword arguments of :func:`~srnn_envs.activity.synthetic.generate_videos`)."""
    root = resolve_root(data_root)
    if root is not None:
        if synthetic:
            raise ValueError("synthetic= options apply to the synthetic source only; a data_root was given")
        return load_cad120(root, include_unlisted=include_unlisted).videos
    syn = dict(synthetic or {})
    unknown = set(syn) - _SYNTHETIC_KEYS
    if unknown:
        raise ValueError(f"synthetic: unknown option(s) {sorted(unknown)}; known {sorted(_SYNTHETIC_KEYS)}")
    return generate_videos(**syn)
