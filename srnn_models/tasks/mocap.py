"""`srnn train|evaluate|render --task mocap`: human motion forecasting on Human3.6M exp-map data.

The data is the real distribution under ``--data-root`` (or ``$SRNN_H36M_ROOT``), else the synthetic source in
the same 99-column format (``--synthetic`` forces it). ``--subject`` is the test subject: training never reads
it (not for the statistics, not for validation); the training subjects default to the standard ones (S1, S6, S7,
S8, S9, S11) minus that subject. ``--actions all`` means every action of the skeleton (Human3.6M's 15): training
uses every file present (the missing subject/action files are listed, as ``--skip-missing`` does), evaluation
every action whose test files the test subject has (the others listed), with an "average" row.
``--skeleton FILE`` (or a shipped name such as ``h36m_legs``) reads another data set described by a skeleton file
(:mod:`srnn_envs.mocap.skeleton_file`: columns, nodes, layout, subjects, actions); without it, Human3.6M's.
A checkpoint keeps its skeleton, and evaluating it on another one is an error.

train
    ``--preset paper`` (the default) is the S-RNN paper's supplementary recipe: SGD with momentum 0.9, step size
    1e-3 decayed by 0.1 on a validation plateau or at ``--decay-at`` iterations, gradient L2 norm clipped to 25 and
    each element to [-5, 5], truncated BPTT of 100 steps on windows of 100 frames, batches of 100 windows, the
    Gaussian noise curriculum (std 0.01 .. 0.7 from iteration 250 .. 3300, on the normalised inputs of half of the
    frames, as the authors' code: :class:`~srnn_models.motion.MotionWindows`). ``--preset quick`` is the recipe that
    trains in 15 CPU minutes (:data:`PRESETS`); ``--preset tiny`` runs in seconds.
    ``--own-predictions`` trains closed loop (Martinez et al.): ``--seed-frames`` teacher-forced frames, then
    ``--train-horizon`` frames each fed back from the model's own prediction; the residual GRU trains so by default.
    Validation (every ``--validate-every`` iterations) uses the last part of every training sequence, held out
    from training (``--val-fraction`` of its frames, at least one window): the mean Euler-angle error of the
    model forecasting ``--val-horizon`` frames from 50 seed frames on up to two windows per held-out part
    (:func:`tail_validator`; ``--val-score actions``: the mean over the actions of each action's mean). It drives
    the plateau decay and chooses the kept weights. ``--balance-actions`` draws every action's training windows
    equally often (by default every window is equally likely, so the actions with long files dominate);
    ``--weight-decay`` is the optimiser's L2 decay. ``--inputs velocity`` feeds the model each frame's change since
    the previous one instead of the pose (``both``: the two; the default ``pose`` is the paper's), computed inside
    the model (:func:`~srnn_models.srnn.input_differences`), so the edge features are those of the differences;
    a residual output still adds the change to the pose, and the checkpoint's model spec records the option.
    ``OUT/metrics.jsonl`` has one line per iteration, ``OUT/checkpoint.pt`` (written atomically) holds the last
    state (weights, optimiser, model spec, normalisation statistics) for ``--resume``, ``OUT/best.pt`` the weights
    of the best validation score (what ``evaluate`` uses for a run folder). Under ``torchrun --nproc_per_node=N``
    training is data parallel. ``--device auto|cpu|cuda`` and ``--amp`` (bf16 autocast) as every train command.

evaluate
    Every predictor (``--predictor NAME[=CHECKPOINT]``, repeatable: ``zero-velocity`` is training-free; a trainable
    one is loaded from its checkpoint (a run folder means its ``best.pt``), or without one trained here first by
    the ``train`` recipe with ``--preset``,
    ``--size``, ``--iterations``, ``--seed``) plays ``srnn/MocapForecast-v0`` (its native vector env, protocol
    replay: one slot per standard test window) through :class:`~srnn_models.predictor.ModelPredictor`, closed
    loop after the seed frames, and the paper-style table (one per action, and their average with ``--actions
    all`` or several actions) (Euler-angle error at 80, 160, 320, 400, 560, 1000 ms)
    is printed. ``--json``: the last line is ``{"task": "mocap", "results": [{"predictor": P, "metrics":
    {"errors": {action: {"80": x, ...}}}}, ...], "subject": S}``.

render
    A GIF of one window's forecast beside the ground truth (for every trained predictor given) and a plot of the
    error against the horizon for every predictor.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from srnn_envs.mocap.env import DEFAULT_ACTIONS
from srnn_envs.mocap.protocol import N_WINDOWS

from ..evaluation import (
    EvaluateCommand, Evaluation, Resolved, add_device_arguments, add_training_arguments, run_protocol, stderr_log,
)
from ..commands import CommandError, csv_list, guard, int_tuple, set_threads
from ..evaluation import number as _number
from ..registry import FitContext, PredictorEntry, PredictorRequest, parse_request, resolve
from ..registry import register as register_predictor
from ..srnn import INPUTS

__all__ = ["register", "PRESETS", "MODELS", "load_predictor", "evaluate_predictors", "tail_validator", "hold_out_tails"]

#: the trainable predictors of the task (registry names; the zero-velocity baseline is training-free)
MODELS = ("srnn", "srnn-noedge", "erd", "lstm3lr", "rgru")
_TITLES = {"srnn": "S-RNN", "srnn-noedge": "S-RNN w/o edgeRNNs", "erd": "ERD (Fragkiadaki et al. 2015)",
           "lstm3lr": "LSTM-3LR", "rgru": "residual GRU (Martinez et al. 2017)", "zero-velocity": "zero-velocity"}

#: Named training recipes (``--preset``); any explicit option overrides the preset's value.
PRESETS: dict[str, dict[str, Any]] = {
    # the S-RNN paper's supplementary
    "paper": dict(
        size="paper", iterations=10000, batch_size=100, seq_length=100, bptt=100, optimizer="sgd", lr=1e-3,
        momentum=0.9, clip_norm=25.0, clip_value=5.0, lr_decay=0.1, decay_at=(), plateau_patience=5,
        noise="paper", seed_frames=50, train_horizon=25, validate_every=250, val_horizon=25, checkpoint_every=250,
        actions=list(DEFAULT_ACTIONS), residual=False, own_predictions=False, balance_actions=False,
        val_score="windows", weight_decay=0.0, loss_weights="uniform", branch_guard=False, inputs="pose",
    ),
    # the best recipe found that trains in 15 CPU minutes (one thread, a 2-core box; README "S11 figures"), chosen on
    # the validation tails only (the per-action mean, so that posing weighs like walking): multi-action with every
    # action's windows drawn equally often, residual, closed loop (25 + 25 frames), batches of 64, Adam 1e-3
    # decayed by 0.3 after two validations without improvement, the best validation weights kept, forecasts decoded
    # with the Euler-branch guard (mocap_guard; validation per action 1.468 -> 1.439 on the run without it), 800
    # iterations (validation, two seeds: 1.437 at 400, 1.425 at 800), and the S-RNN reads velocities (--inputs
    # velocity): chosen on a validation SUBJECT, S8 held out of training (S1, S6, S7, S9 trained, 400 iterations; S8's
    # 14-action average at 80 .. 1000 ms 0.259 0.480 0.775 0.875 1.066 1.514 against pose 0.288 0.528 0.869 0.988
    # 1.194 1.579 and zero-velocity 0.285 0.528 0.842 0.949 1.160 1.562). The validation tails of the training files
    # rank them the other way (pose 1.443, both 1.430, velocity 1.446 at 400; pose and both level at 800): a tail is
    # the same person as its training head, so reading the absolute pose pays there and not on a new subject
    "quick": dict(
        size="small", iterations=800, batch_size=64, seq_length=50, bptt=0, optimizer="adam", lr=1e-3,
        momentum=0.9, clip_norm=5.0, clip_value=0.0, lr_decay=0.3, decay_at=(), plateau_patience=2,
        noise="none", seed_frames=25, train_horizon=25, validate_every=50, val_horizon=25, checkpoint_every=50,
        actions=["all"], residual=True, own_predictions=True, balance_actions=True, val_score="actions",
        weight_decay=0.0, loss_weights="uniform", branch_guard=True, inputs="velocity",
    ),
    # seconds on a CPU: for tests and smoke runs
    "tiny": dict(
        size="tiny", iterations=10, batch_size=8, seq_length=20, bptt=10, optimizer="adam", lr=3e-3,
        momentum=0.9, clip_norm=25.0, clip_value=5.0, lr_decay=0.1, decay_at=(), plateau_patience=0,
        noise="paper", seed_frames=10, train_horizon=5, validate_every=5, val_horizon=10, checkpoint_every=5,
        actions=list(DEFAULT_ACTIONS), residual=False, own_predictions=False, balance_actions=False,
        val_score="windows", weight_decay=0.0, loss_weights="uniform", branch_guard=False, inputs="pose",
    ),
}


# ------------------------------------------------------------------------------------------------------ arguments
def _actions(value: str) -> list[str]:
    """``all`` or comma-separated action names (checked against the skeleton's actions by :func:`_skeleton`)."""
    return csv_list(value)


def _subject(value: str) -> str:
    from srnn_envs.mocap.skeleton_file import canonical_subject

    try:
        return canonical_subject(value)  # a skeleton's own subject rule is applied by skeleton_of(args)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _subjects(value: str) -> list[str]:
    return [_subject(v) for v in csv_list(value)]


def add_data_arguments(p: argparse.ArgumentParser, data_root: bool = True) -> None:
    g = p.add_argument_group("data")
    if data_root:
        g.add_argument("--data-root", default=None,
                       help="Human3.6M exp-map root (holding dataset/S*/ACTION_N.txt); default $SRNN_H36M_ROOT, "
                            "else the synthetic source")
    g.add_argument("--synthetic", action="store_true", help="use the synthetic source even when a root is set")
    g.add_argument("--skeleton", default=None, metavar="FILE",
                   help="skeleton file of the data set (columns, body-part nodes, layout, subjects; see "
                        "examples/skeletons/), or a shipped name: h36m (default), h36m_legs")
    g.add_argument("--data-seed", type=int, default=0, help="seed of the synthetic source")
    g.add_argument("--subject", type=_subject, default=None,
                   help="test subject, never read by training (default: the skeleton's test_subject, S5)")
    g.add_argument("--train-subjects", type=_subjects, default=None,
                   help="comma-separated training subjects (default S1,S6,S7,S8,S9,S11 minus --subject); they "
                        "also give the normalisation statistics")
    g.add_argument("--actions", type=_actions, default=None,
                   help="comma-separated actions, or 'all' (every action of the skeleton; files a subject lacks are "
                        "listed and skipped); default walking,eating,smoking,discussion (train: the --preset's; "
                        "another skeleton: all of its actions)")
    g.add_argument("--skip-missing", action="store_true",
                   help="train on the training files present and list the missing ones (default: a missing "
                        "training file is an error)")


# ---------------------------------------------------------------------------------------------------------- data
def skeleton_of(args: argparse.Namespace):
    """The :class:`~srnn_envs.mocap.skeleton_file.Skeleton` of ``--skeleton`` (Human3.6M's without it); the first
    call fills in ``--subject`` (its test subject) and ``--actions`` (the paper's four, or all of the skeleton's)
    when they were not given, and checks them against it."""
    from srnn_envs.mocap.skeleton_file import load_skeleton

    sk = getattr(args, "_skeleton", None)
    if sk is not None:
        return sk
    sk = load_skeleton(getattr(args, "skeleton", None))
    try:
        args.subject = sk.test_subject if args.subject is None else sk.subject(args.subject)
        if args.train_subjects is not None:
            args.train_subjects = [sk.subject(x) for x in args.train_subjects]
    except ValueError as err:
        raise CommandError(str(err)) from None
    if args.actions is None:
        args.actions = list(DEFAULT_ACTIONS) if set(DEFAULT_ACTIONS) <= set(sk.actions) else list(sk.actions)
    unknown = [a for a in args.actions if a not in sk.actions] if args.actions != ["all"] else []
    if unknown:
        raise CommandError(f"--actions: unknown action(s) {', '.join(map(repr, unknown))}; the actions of skeleton "
                            f"{sk.name} are {', '.join(sk.actions)}")
    args._skeleton = sk
    return sk


def _root(args: argparse.Namespace) -> Path | None:
    from srnn_envs.mocap.data import resolve_root

    return None if args.synthetic else resolve_root(args.data_root)


def _train_subjects(args: argparse.Namespace) -> list[str]:
    from srnn_envs.mocap.protocol import default_train_subjects

    sk = skeleton_of(args)
    subjects = args.train_subjects if args.train_subjects is not None else default_train_subjects(args.subject, sk)
    if args.subject in subjects:
        raise CommandError(f"--subject {args.subject} is held out; it cannot also be in --train-subjects {','.join(subjects)}")
    if not subjects:
        raise CommandError("no training subject left (check --train-subjects and --subject)")
    return list(subjects)


def _val_subject(args: argparse.Namespace, subjects: Sequence[str]) -> str | None:
    """``--val-subject`` (train only) checked against the skeleton, the test subject and the training subjects
    (one must be left to train on); None without it."""
    val = getattr(args, "val_subject", None)
    if val is None:
        return None
    sk = skeleton_of(args)
    try:
        val = sk.subject(val)
    except ValueError as err:
        raise CommandError(f"--val-subject: {err}") from None
    if val == args.subject:
        raise CommandError(f"--val-subject {val} is the test subject (--subject): validation never reads it; "
                            "name another subject")
    if not [x for x in subjects if x != val]:
        raise CommandError(f"--val-subject {val}: no training subject left (training subjects {','.join(subjects)})")
    return val


def test_actions(args: argparse.Namespace, log=lambda s: None) -> list[str]:
    """The actions evaluated on ``args.subject``: the named ones (default the four of the S-RNN paper), or for
    ``all`` every action of the skeleton for which the subject has test files (the others logged)."""
    from srnn_envs.mocap.data import available_h36m, missing_path

    sk = skeleton_of(args)
    if args.actions is None:
        return list(DEFAULT_ACTIONS)
    if args.actions != ["all"]:
        return list(args.actions)
    root = _root(args)
    if root is None:
        return list(sk.actions)
    _, missing = available_h36m(root, [args.subject], sk.actions, None, sk)  # whatever subactions exist
    lacking = sorted({a for _, a, _ in missing})
    if lacking:
        log(f"note: {args.subject} lacks test files of {len(lacking)} action(s), not evaluated: "
            + ", ".join(str(missing_path(root, k, sk).relative_to(root)) for k in missing))
    actions = [a for a in sk.actions if a not in lacking]
    if not actions:
        raise CommandError(f"{root}: {args.subject} has the test files of no action")
    return actions


def load_training_frames(args: argparse.Namespace, quiet: bool = False) -> tuple[dict[tuple[str, str, int], np.ndarray], dict[str, Any]]:
    """The training subjects' 50 Hz frames and a description of the source (for the checkpoint).

    ``args.actions`` ``["all"]``: every action of the skeleton, every file present (the missing files listed;
    an action with no training file at all is left out and named)."""
    from srnn_envs.mocap.data import available_h36m, h36m_path, missing_path, read_h36m_file
    from srnn_envs.mocap.synthetic import synthetic_h36m

    sk = skeleton_of(args)
    training = _train_subjects(args)
    val = _val_subject(args, training)
    held = {} if val is None else {"val_subject": val}
    if val is not None:  # read with the training subjects, held out of training whole (fit splits it off)
        training = [x for x in training if x != val]
    subjects = training + ([] if val is None else [val])  # the subjects read
    root = _root(args)
    every = args.actions == ["all"]
    actions = list(sk.actions) if every else list(args.actions or DEFAULT_ACTIONS)
    if root is None:
        data = synthetic_h36m(subjects, actions, seed=args.data_seed, skeleton=sk)
        return data, {"source": "synthetic", "data_seed": args.data_seed, "train_subjects": training, "missing": [],
                      "actions": actions, **held}
    present, missing = available_h36m(root, subjects, actions, None, sk)  # every subaction that exists
    if missing and not (args.skip_missing or every):
        names = ", ".join(str(missing_path(root, k, sk)) for k in missing)
        raise CommandError(
            f"{len(missing)} training file(s) missing under {root}: {names}; pass --skip-missing to use the "
            f"{len(present)} present, or name --train-subjects / --actions that the copy holds"
        )
    if not present:
        raise CommandError(f"no training file of subjects {subjects} and actions {actions} under {root}")
    if val is not None and not any(k[0] == val for k in present):
        raise CommandError(f"--val-subject {val}: no file of actions {actions} under {root}")
    if val is not None and all(k[0] == val for k in present):
        raise CommandError(f"no training file of subjects {training} and actions {actions} under {root} "
                            f"(--val-subject {val} is held out of training)")
    if missing and not quiet:
        print(f"note: {len(missing)} training file(s) missing, training without them: "
              + ", ".join(str(missing_path(root, k, sk).relative_to(root)) for k in missing), file=sys.stderr)
    from tqdm.auto import tqdm

    data = {k: read_h36m_file(h36m_path(root, *k, skeleton=sk), sk)
            for k in tqdm(present, desc=sk.name, unit="file", disable=quiet or getattr(args, "no_progress", False))}
    sk.check_constant_columns(data)
    covered = {a for _, a, _ in present}
    lacking = [a for a in actions if a not in covered]
    if lacking and not every:
        raise CommandError(f"no training file at all for action(s) {lacking} under {root}")
    if lacking and not quiet:
        print(f"note: no training file at all for action(s) {lacking}; training on the others", file=sys.stderr)
    return data, {"source": "h36m", "data_root": str(root), "train_subjects": training,
                  "missing": [list(k) for k in missing], "actions": [a for a in actions if a in covered], **held}


def motion_sequences(data: Mapping[Any, np.ndarray], stats, graph, odd_phase: bool, skeleton=None,
                     keys: list | None = None) -> list[dict[str, np.ndarray]]:
    """Normalised 25 Hz motion sequences ``{type: (T, N, F)}`` float32 (even frames, and odd ones when asked; a
    skeleton that downsamples by n: phase 0, and every phase 0..n-1 when asked). ``keys``: a list that gets the
    ``data`` key of every returned sequence appended, in order."""
    from srnn_envs.mocap.data import H36MFormatError, downsample
    from srnn_envs.mocap.graph import split_nodes
    from srnn_envs.mocap.skeleton_file import load_skeleton
    from srnn_envs.sources import float32_checked

    step = load_skeleton(skeleton).step
    out = []
    for key, frames in data.items():
        for phase in range(step) if odd_phase else (0,):
            x = stats.normalize(downsample(frames, phase, step))
            if keys is not None:
                keys.append(key)
            out.append({k: float32_checked(v, f"normalised frames of {key} ({k})", H36MFormatError)
                        for k, v in split_nodes(x, stats, graph, skeleton).items()})
    return out


#: validation seed frames (those of the standard test windows) and windows per held-out part
VAL_SEED_FRAMES, VAL_WINDOWS = 50, 2


def hold_out_tails(
    data: Mapping[tuple[str, str, int], np.ndarray], fraction: float, window: int, train_window: int
) -> tuple[dict[tuple[str, str, int], np.ndarray], dict[tuple[str, str, int], np.ndarray]]:
    """Split every training file (50 Hz frames) into a training head and a held-out validation tail.

    The tail is the last ``fraction`` of the frames, at least ``2 * window`` (one validation window of ``window``
    frames at 25 Hz); the head must keep a training window (``train_window`` + 1 frames at 25 Hz). A file too short
    for both is an error naming it. ``fraction`` 0: no tail (``({...all}, {})``)."""
    if fraction == 0:
        return dict(data), {}
    heads, tails = {}, {}
    for key, frames in data.items():
        T = frames.shape[0]
        n = max(int(np.ceil(fraction * T)), 2 * window)
        if T - n < 2 * (train_window + 1):
            raise CommandError(
                f"{'/'.join(map(str, key))}: {T} frames (50 Hz) cannot hold a validation tail of {n} frames and a "
                f"training window of {train_window + 1} frames at 25 Hz; lower --val-fraction / --val-horizon or "
                f"pass --val-fraction 0 (no validation)")
        heads[key], tails[key] = frames[: T - n], frames[T - n :]
    return heads, tails


def tail_validator(tails: Mapping[Any, np.ndarray], stats, graph, horizon: int, seed_frames: int = VAL_SEED_FRAMES,
                   windows: int = VAL_WINDOWS, skeleton=None, per_action: bool = False, guard=None):
    """``validate(model) -> float``: the mean Euler-angle error (the protocol's metric, per forecast frame, over
    the columns that move in the window) of ``model`` forecasting ``horizon`` frames closed loop after
    ``seed_frames`` teacher-forced ones, on up to ``windows`` consecutive windows of every held-out tail (25 Hz,
    even frames; ``skeleton``: another skeleton file's columns, nodes and rate). ``per_action``: the mean over the
    actions (``key[1]`` of the ``(subject, action, subaction)`` keys) of each action's mean, so that an action with
    few or short files weighs like one with many; else the mean over the windows. ``guard``: a
    :class:`~srnn_models.tasks.mocap_guard.BranchGuard` applied to every forecast frame (as the evaluation plays a
    model trained with it). Never reads the test subject: ``tails`` come from :func:`hold_out_tails` of the
    training files."""
    import torch

    from srnn_envs.mocap.skeleton_file import load_skeleton

    from srnn_envs.mocap.data import downsample
    from srnn_envs.mocap.graph import join_nodes, split_nodes
    from srnn_envs.mocap.metrics import euler_columns, evaluation_ground_truth, expmap_to_euler
    from srnn_envs.stgraph import STSequence, batch_sequences

    from ..motion import EdgeFeatureBuilder, forecast
    from ..srnn import to_batch

    L = seed_frames + horizon
    seeds, truths, groups = [], [], []
    step = load_skeleton(skeleton).step
    for key, frames in tails.items():
        x = downsample(frames, 0, step)
        for k in range(min(windows, x.shape[0] // L)):
            w = x[k * L : (k + 1) * L]
            seeds.append(stats.normalize(w[:seed_frames]))
            truths.append(evaluation_ground_truth(w[seed_frames:], stats))
            groups.append(key[1] if per_action else None)
    if not seeds:
        raise CommandError(f"no held-out tail holds a validation window of {L} frames at 25 Hz")
    nm, em = graph.empty_masks()
    seqs = [STSequence({t: v.astype(np.float32) for t, v in split_nodes(s, stats, graph, skeleton).items()}, {}, nm, em, {})
            for s in seeds]
    batch = batch_sequences(seqs, pad=False)
    gt_euler = expmap_to_euler(np.stack(truths))  # (W, H, 99)
    ignore = list(load_skeleton(skeleton).metric_ignore)
    gt_euler[..., ignore] = 0.0
    columns = np.zeros(gt_euler.shape[::2], dtype=bool)  # (W, 99): the columns scored per window
    for i, g in enumerate(gt_euler):
        columns[i, euler_columns(g, ignore=ignore)] = True
    builder = EdgeFeatureBuilder(graph)
    feedback = None if guard is None else guard.feedback()
    size = Counter(groups)  # the weight of a window: 1 / (groups x windows of its group)
    weight = np.array([1.0 / (len(size) * size[g]) for g in groups])

    def validate(model, per_frame: bool = False):
        """The (weighted) mean error (float), or with ``per_frame`` the (horizon,) mean over windows per forecast
        frame."""
        device = next(model.parameters()).device
        b = to_batch({"nodes": batch["nodes"], "node_mask": batch["node_mask"]}, device)
        with torch.no_grad():
            _, preds, _ = forecast(model, b["nodes"], b["node_mask"], horizon, builder, feedback=feedback)
        raw = stats.unnormalize(join_nodes({t: v.float().cpu().numpy().transpose(1, 0, 2, 3) for t, v in preds.items()},
                                           stats, graph, skeleton))  # (W, H, columns)
        pe = expmap_to_euler(raw)
        pe[..., ignore] = 0.0
        err = np.sqrt((((pe - gt_euler) ** 2) * columns[:, None, :]).sum(-1))  # (W, H)
        per = (err * weight[:, None]).sum(0)
        return per if per_frame else float(per.mean())

    validate.windows = len(seeds)  # type: ignore[attr-defined]
    return validate


# -------------------------------------------------------------------------------------------------------- train
def _add_train_arguments(p: argparse.ArgumentParser) -> None:
    p.description = "Train a motion forecaster on Human3.6M exp-map data (or the synthetic source)."
    p.add_argument("--preset", choices=sorted(PRESETS), default="paper",
                   help="named recipe: paper (the S-RNN supplementary, default), quick (the best recipe found that "
                        "trains in 15 CPU minutes: README) or tiny (seconds); every option below overrides it")
    p.add_argument("--model", choices=MODELS, default="srnn", help="predictor to train (default srnn)")
    p.add_argument("--size", choices=("paper", "small", "tiny"), default=None, help="model size (default: the config's)")
    p.add_argument("--residual", action=argparse.BooleanOptionalAction, default=None,
                   help="velocity (residual) output; default on for rgru and --preset quick, off otherwise")
    p.add_argument("--own-predictions", action=argparse.BooleanOptionalAction, default=None,
                   help="train closed loop on the model's own predictions; default on for rgru and --preset quick")
    p.add_argument("--dropout", type=float, default=0.0, help="dropout before the output layer")
    p.add_argument("--inputs", choices=INPUTS, default=None,
                   help="what the model reads of every frame: pose (the features; the default, and the frame "
                        "baselines' whatever the preset), velocity (their change since the previous frame, computed "
                        "inside the model; 0 at the first frame; the S-RNN's with --preset quick) or both "
                        "(concatenated); a residual output is still added to the pose; the checkpoint records it")
    p.add_argument("--zero-init", action=argparse.BooleanOptionalAction, default=None,
                   help="residual models: initialise the output layer to zero, so training starts from the "
                        "zero-velocity baseline (default on with --residual)")
    p.add_argument("--out", required=True, help="output folder: metrics.jsonl, checkpoint.pt (last state), best.pt")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object (the run's summary) on the last line")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt when it exists")
    add_data_arguments(p)
    p.add_argument("--odd-phase", action=argparse.BooleanOptionalAction, default=True,
                   help="add the odd-frame 25 Hz sequences to the training data (the S-RNN code does; default on)")
    add_device_arguments(p)
    g = p.add_argument_group("optimisation (defaults: the --preset's values)")
    g.add_argument("--iterations", type=_number(int), default=None, help="total optimiser steps")
    g.add_argument("--batch-size", type=_number(int), default=None, help="windows per batch")
    g.add_argument("--seq-length", type=_number(int), default=None, help="teacher-forced window length in frames")
    g.add_argument("--bptt", type=_number(int, zero_ok=True), default=None, help="truncated BPTT steps (0: whole window)")
    g.add_argument("--seed-frames", type=_number(int), default=None, help="closed-loop training: teacher-forced frames")
    g.add_argument("--train-horizon", type=_number(int), default=None, help="closed-loop training: fed-back frames")
    g.add_argument("--optimizer", choices=("sgd", "adam"), default=None)
    g.add_argument("--lr", type=_number(float), default=None, help="initial step size")
    g.add_argument("--momentum", type=_number(float, zero_ok=True), default=None)
    g.add_argument("--clip-norm", type=_number(float, zero_ok=True), default=None, help="gradient L2-norm clip (0: off)")
    g.add_argument("--clip-value", type=_number(float, zero_ok=True), default=None, help="element-wise gradient clip (0: off)")
    g.add_argument("--lr-decay", type=_number(float), default=None, help="decay factor")
    g.add_argument("--decay-at", type=int_tuple, default=None, help="comma-separated iterations to decay the step size at")
    g.add_argument("--plateau-patience", type=_number(int, zero_ok=True), default=None,
                   help="validations without improvement before a decay (0: off)")
    g.add_argument("--noise", default=None,
                   help="input noise curriculum: 'paper', 'none' or ITER:STD,ITER:STD,...")
    g.add_argument("--validate-every", type=_number(int, zero_ok=True), default=None, help="iterations between validations (0: never)")
    g.add_argument("--val-horizon", type=_number(int), default=None, help="forecast frames scored in validation")
    g.add_argument("--val-fraction", type=_fraction, default=0.1,
                   help="the last part of every training file held out for validation (default 0.1; at least one "
                        "window; 0: none, and no validation)")
    g.add_argument("--val-subject", default=None, metavar="S",
                   help="validate on this subject's files instead (read whole, held out of training and of the "
                        "normalisation statistics; not the test subject): model selection on a person the model "
                        "was not trained on; --val-fraction is then not used")
    g.add_argument("--val-score", choices=("windows", "actions"), default=None,
                   help="validation score: the mean over the held-out windows, or over the actions of each action's "
                        "mean (every action weighs the same)")
    g.add_argument("--balance-actions", action=argparse.BooleanOptionalAction, default=None,
                   help="draw every action's training windows equally often (default: every window equally "
                        "likely, so the long files dominate)")
    g.add_argument("--weight-decay", type=_number(float, zero_ok=True), default=None, help="L2 weight decay")
    g.add_argument("--loss-weights", choices=("uniform", "variance"), default=None,
                   help="closed-loop training: every normalised dimension's squared error alike (uniform, default), "
                        "or times its training variance (the squared error in radians, the metric's units)")
    g.add_argument("--branch-guard", action=argparse.BooleanOptionalAction, default=None,
                   help="decode forecasts with the Euler-branch guard (a joint whose Euler angles would jump by more "
                        "than pi/2 in one frame keeps its last values; srnn_models.tasks.mocap_guard): validation "
                        "uses it, the checkpoint records it and evaluate plays it (default: on for --preset quick)")
    g.add_argument("--checkpoint-every", type=_number(int, zero_ok=True), default=None, help="iterations between checkpoints")
    g.add_argument("--max-seconds", type=_number(float, zero_ok=True), default=0.0, help="stop after this wall time (0: no limit)")
    g.add_argument("--seed", type=int, default=0, help="seed of the initialisation and the window sampler")


def _fraction(value: str) -> float:
    x = _number(float, zero_ok=True)(value)
    if x >= 0.5:
        raise argparse.ArgumentTypeError(f"expected a fraction in [0, 0.5), got {value!r}")
    return x


def _noise_schedule(spec: str) -> tuple[tuple[int, float], ...]:
    from ..train import PAPER_NOISE_SCHEDULE

    if spec == "paper":
        return PAPER_NOISE_SCHEDULE
    if spec == "none":
        return ()
    out = []
    for item in spec.split(","):
        try:
            it, std = item.split(":")
            out.append((int(it), float(std)))
        except ValueError:
            raise CommandError(f"--noise {spec!r}: expected 'paper', 'none' or ITER:STD,... (bad item {item!r})") from None
    return tuple(out)


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    s = dict(PRESETS[args.preset])
    for key in list(s):
        v = getattr(args, key, None)
        if v is not None:
            s[key] = v
    # the residual GRU is residual and closed loop by its paper, whatever the preset; the frame baselines (ERD,
    # LSTM-3LR, residual GRU) read the pose as in their papers unless --inputs says otherwise (a preset's inputs
    # are the S-RNN's recipe)
    if args.inputs is None and args.model not in ("srnn", "srnn-noedge"):
        s["inputs"] = "pose"
    s["residual"] = bool(s["residual"] or args.model == "rgru") if args.residual is None else bool(args.residual)
    s["own_predictions"] = (bool(s["own_predictions"] or args.model == "rgru") if args.own_predictions is None
                            else bool(args.own_predictions))
    s["zero_init"] = s["residual"] if args.zero_init is None else bool(args.zero_init)
    if s["zero_init"] and not s["residual"]:
        raise CommandError("--zero-init needs --residual (a zero output layer predicts the input frame only then)")
    if s["loss_weights"] != "uniform" and not s["own_predictions"]:
        raise CommandError(f"--loss-weights {s['loss_weights']} needs --own-predictions (closed-loop training)")
    if args.bptt is not None and s["own_predictions"]:
        raise CommandError(f"--bptt {args.bptt} has no effect with --own-predictions (the closed-loop window of "
                            "--seed-frames + --train-horizon frames is one chunk); leave it out")
    if args.bptt is not None and args.bptt > s["seq_length"]:
        raise CommandError(f"--bptt {args.bptt} is longer than the window (--seq-length {s['seq_length']}); expected "
                            f"--bptt <= {s['seq_length']} (0: the whole window)")
    s["noise_schedule"] = _noise_schedule(s.pop("noise"))
    if not 0.0 <= args.dropout < 1.0:
        raise CommandError(f"--dropout must be in [0, 1), got {args.dropout}")
    return s


def zero_output_layers(model) -> None:
    """Zero the output layer(s) of a residual model: its first forecast is the zero-velocity baseline's."""
    import torch

    heads = list(model.heads.values()) if hasattr(model, "heads") else [model.head]
    with torch.no_grad():
        for h in heads:
            h.weight.zero_()
            h.bias.zero_()


def _spec_summary(spec: Mapping[str, Any]) -> dict[str, Any]:
    """What a resumed run must match: the model class and its config, a field that an older checkpoint does not
    hold at the default that version built (before ``--inputs``: a pose model; before ``edge_dropout``: none)."""
    from ..srnn import SRNNConfig

    config = dict(spec["config"])
    if spec["class"] == "StructuralRNN":
        config = SRNNConfig.from_dict(config).to_dict()
    return {"class": spec["class"], "config": {"inputs": "pose", **config}}


def fit(args: argparse.Namespace) -> dict[str, Any]:
    """Train ``args.model`` by the ``train`` recipe (the options of ``srnn train --task mocap``): returns the
    trained model, its statistics and graph, the trainer and its history, and what the summary prints."""
    import torch

    from srnn_envs.mocap.data import NormStats
    from srnn_envs.mocap.graph import mocap_graph, split_nodes

    from ..baselines import build_model, model_spec
    from ..motion import MotionWindows, closed_loop_loss
    from ..train import TrainConfig, Trainer, check_amp, load_checkpoint, resolve_device
    from .mocap_guard import DEFAULT_JUMP, BranchGuard

    s = _settings(args)
    given = args.actions is not None
    sk = skeleton_of(args)  # fills in this skeleton's default actions when none were given
    device = resolve_device(args.device)
    if args.amp:
        check_amp(device)  # before any data is read
    if not given and set(s["actions"]) <= set(sk.actions) | {"all"}:
        args.actions = list(s["actions"])  # the preset's actions
    rank0 = int(os.environ.get("RANK", "0")) == 0
    out = Path(args.out)
    ck_path = out / "checkpoint.pt"
    resuming = bool(args.resume and ck_path.exists())
    if ck_path.exists() and not args.resume:
        raise CommandError(f"{ck_path} exists: pass --resume to continue that run, or choose another --out")

    data, source = load_training_frames(args, quiet=not rank0)
    val_subject = source.get("val_subject")
    held: dict = {}
    if val_subject is not None:  # the validation subject's files: not trained on, not in the statistics
        if not s["validate_every"]:
            raise CommandError(f"--val-subject {val_subject} needs validation; --validate-every is 0")
        held = {k: v for k, v in data.items() if k[0] == val_subject}
        data = {k: v for k, v in data.items() if k[0] != val_subject}
    if resuming:
        previous = load_checkpoint(ck_path)
        extra = previous.get("extra", {})
        if extra.get("task") != "mocap":
            raise CommandError(f"{ck_path}: not a mocap checkpoint (task {extra.get('task')!r})")
        _same_skeleton(ck_path, extra, sk)
        stats = NormStats.load(extra["stats"])
    else:
        stats = NormStats.fit(list(data.values()))
    graph = mocap_graph(stats, sk)
    torch.manual_seed(args.seed)
    model = build_model(args.model, graph, s["size"], residual=s["residual"], dropout=args.dropout, inputs=s["inputs"])
    if s["zero_init"]:
        zero_output_layers(model)
    spec = model_spec(model)
    if resuming and _spec_summary(extra["spec"]) != _spec_summary(spec):
        raise CommandError(
            f"{ck_path} holds a {extra.get('model')} {_spec_summary(extra['spec'])}, but the options ask for "
            f"{args.model} {_spec_summary(spec)}; resume with the options of the first run (a --preset's defaults "
            f"change between versions: name them), or start afresh in another --out or after removing {ck_path.parent}"
        )
    if s["own_predictions"]:
        length = s["seed_frames"] + s["train_horizon"] - 1
        weights = None
        if s["loss_weights"] == "variance":
            var = stats.std[stats.dims_to_use] ** 2
            weights = split_nodes(var / var.mean(), stats, graph, sk)
        loss_fn = closed_loop_loss(graph, s["seed_frames"], weights=weights)
        bptt = 0  # the closed-loop window is one chunk
    else:
        length, loss_fn, bptt = s["seq_length"], None, s["bptt"]
    validate = None
    if s["validate_every"] and (held or args.val_fraction > 0):
        # model selection on the last part of every training file, or on a validation subject's files: the test
        # subject is never read
        if held:
            tails = held
        else:
            data, tails = hold_out_tails(data, args.val_fraction, VAL_SEED_FRAMES + s["val_horizon"], length)
        validate = tail_validator(tails, stats, graph, s["val_horizon"], skeleton=sk,
                                  per_action=s["val_score"] == "actions",
                                  guard=BranchGuard(stats, sk, graph=graph) if s["branch_guard"] else None)
        if rank0:
            zv = validate(build_model("zero-velocity", graph))
            where = (f"the {len(tails)} files of validation subject {val_subject}" if held else
                     f"the last {args.val_fraction:.0%} of the {len(tails)} training files")
            print(f"mocap train: validation = mean Euler error ({s['val_score']} mean) over {s['val_horizon']} "
                  f"forecast frames of {validate.windows} windows from {where} (held out from training); "
                  f"zero-velocity gives {zv:.4f}", file=sys.stderr)
    keys: list = []
    seqs = motion_sequences(data, stats, graph, args.odd_phase, sk, keys=keys)
    sampler = MotionWindows(graph, seqs, length, s["batch_size"], source=source["source"],
                            groups=[k[1] for k in keys] if s["balance_actions"] else None)
    cfg = TrainConfig(
        iterations=s["iterations"], batch_size=s["batch_size"], optimizer=s["optimizer"], lr=s["lr"],
        momentum=s["momentum"], weight_decay=s["weight_decay"], clip_norm=s["clip_norm"], clip_value=s["clip_value"],
        lr_decay=s["lr_decay"],
        decay_at=tuple(s["decay_at"]), plateau_patience=s["plateau_patience"], noise_schedule=s["noise_schedule"],
        bptt=bptt, validate_every=s["validate_every"], checkpoint_every=s["checkpoint_every"], out_dir=str(out),
        seed=args.seed, progress=not args.no_progress and rank0, resume=bool(args.resume), max_seconds=args.max_seconds,
        device=str(device), amp=bool(args.amp),
    )
    settings = {k: (list(v) if isinstance(v, tuple) else v) for k, v in s.items()}
    settings["noise_schedule"] = [list(p) for p in s["noise_schedule"]]
    extra = {
        "task": "mocap", "model": args.model, "spec": spec, "stats": stats.to_dict(), "subject": args.subject,
        "odd_phase": bool(args.odd_phase), "settings": settings,
        "val_fraction": None if val_subject is not None else args.val_fraction, **source,
        "skeleton": sk.to_dict(), "branch_guard": {"jump": DEFAULT_JUMP} if s["branch_guard"] else None,
    }
    if rank0:
        n_params = sum(p.numel() for p in model.parameters())
        print(f"mocap train: {args.model} ({s['size']}, inputs={s['inputs']}, residual={s['residual']}, own predictions="
              f"{s['own_predictions']}), {n_params} parameters; {len(seqs)} training sequences from "
              f"{source['source']} subjects {','.join(source['train_subjects'])}, held out {args.subject}; "
              f"{stats.size} normalised dimensions; windows of {length} frames, batch {s['batch_size']}, "
              f"{cfg.optimizer} lr {cfg.lr}", file=sys.stderr)
    trainer = Trainer(model, cfg, sampler, loss_fn=loss_fn, validate=validate, extra=extra)
    start_it = trainer.iteration
    t0, c0 = time.perf_counter(), time.process_time()
    history = trainer.fit()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    trainer.restore_best()  # the returned model is the best validation one (OUT/best.pt); checkpoint.pt the last
    return {"model": model, "stats": stats, "graph": graph, "trainer": trainer, "history": history, "extra": extra,
            "start_it": start_it, "wall": wall, "cpu": cpu, "ck_path": ck_path, "out": out, "rank0": rank0}


def run_train(args: argparse.Namespace) -> int:
    set_threads()
    r = fit(args)
    trainer, history, start_it, wall, cpu = r["trainer"], r["history"], r["start_it"], r["wall"], r["cpu"]
    ck_path, out = r["ck_path"], r["out"]
    if r["rank0"]:
        vals = [r["val_loss"] for r in history if "val_loss" in r]
        last = history[-1] if history else {}
        summary = {
            "model": args.model, "iterations": trainer.iteration, "resumed_from": start_it,
            "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "train_loss": last.get("train_loss"),
            "val_loss": vals[-1] if vals else None, "best_val_loss": min(vals) if vals else None,
            "best_iteration": trainer.best_iteration if vals else None,
            "checkpoint": str(ck_path), "best": str(out / "best.pt") if (out / "best.pt").exists() else None,
            "metrics": str(out / "metrics.jsonl"), "device": str(trainer.device),
        }
        print(f"mocap train: {trainer.iteration} iterations ({trainer.iteration - start_it} this run, {wall:.1f} s), "
              f"checkpoint {ck_path}")
        if args.json:
            print(json.dumps(summary))
    return 0


# ----------------------------------------------------------------------------------------------------- predictors
def _training_stats(args: argparse.Namespace, cache: dict):
    """Normalisation statistics fitted on the training subjects of the data source (cached)."""
    from srnn_envs.mocap.data import NormStats

    if "stats" not in cache:
        data, _ = load_training_frames(args, quiet=bool(getattr(args, "no_progress", False)))
        cache["stats"] = NormStats.fit(list(data.values()))
    return cache["stats"]


def load_predictor(name: str, checkpoint: str | None, args: argparse.Namespace, cache: dict) -> tuple[Any, Any, dict]:
    """(model, NormStats, checkpoint extra) for one predictor: from its checkpoint (a file or a run folder), or
    (zero-velocity) with statistics fitted on the training subjects of the data source."""
    from srnn_envs.mocap.data import NormStats
    from srnn_envs.mocap.graph import mocap_graph

    from ..baselines import build_model, model_from_spec
    from ..train import checkpoint_file, load_checkpoint, resolve_device

    sk = skeleton_of(args)
    device = resolve_device(getattr(args, "device", "cpu"))
    if checkpoint is None:
        stats = _training_stats(args, cache)
        return build_model(name, mocap_graph(stats, sk)).to(device).eval(), stats, {}
    checkpoint = str(checkpoint_file(checkpoint))
    ck = load_checkpoint(checkpoint)
    extra = ck.get("extra") or {}
    if extra.get("task") != "mocap" or "spec" not in extra or "stats" not in extra:
        raise CommandError(f"{checkpoint}: not a checkpoint of `srnn train --task mocap` (no mocap model spec)")
    if extra.get("model") != name:
        raise CommandError(f"{checkpoint}: holds a {extra.get('model')!r} model, not {name!r}")
    _same_skeleton(checkpoint, extra, sk)
    stats = NormStats.load(extra["stats"])
    model = model_from_spec(extra["spec"])
    model.load_state_dict(ck["model"])
    model.to(device)
    if extra.get("source") == "synthetic" and _root(args) is not None:
        print(f"note: {checkpoint} was trained on the synthetic source; evaluating on real data", file=sys.stderr)
    return model.eval(), stats, extra


def _same_skeleton(checkpoint, extra: Mapping[str, Any], sk) -> None:
    """A checkpoint is used on the skeleton it was trained on (one from before skeleton files: Human3.6M's)."""
    from srnn_envs.mocap.skeleton_file import load_skeleton

    theirs = load_skeleton(extra.get("skeleton"))
    if not theirs.same_as(sk):
        raise CommandError(f"{checkpoint}: trained on skeleton {theirs.name!r}, but the data is read with skeleton "
                            f"{sk.name!r} ({sk.source}); pass the --skeleton it was trained with")


def protocol_env(args: argparse.Namespace, stats, seed_frames: int | None = None, horizon: int | None = None):
    """The native vector env of ``srnn/MocapForecast-v0`` replaying the standard test windows, one slot each
    (``seed_frames`` / ``horizon``: default ``args``')."""
    from srnn_envs.sources import SYNTHETIC
    from srnn_envs.mocap.env import make_vector_env

    kwargs = dict(
        actions=list(args.actions), data_root=SYNTHETIC if args.synthetic else args.data_root, subject=args.subject,
        seed_frames=seed_frames or args.seed_frames, horizon=horizon or args.horizon, protocol=True, stats=stats,
        source_seed=args.data_seed, skeleton=skeleton_of(args),
    )
    return make_vector_env(num_envs=N_WINDOWS * len(args.actions), **kwargs)


def play_protocol(env, predictor) -> dict[str, Any]:
    """:func:`srnn_envs.mocap.env.play_protocol`: every window of a protocol vector env played once."""
    from srnn_envs.mocap.env import play_protocol as play

    return play(env, predictor)


def _playing(name: str, model, stats, ctx, extra: Mapping[str, Any] | None = None) -> Any:
    """A :class:`ModelPredictor` of ``model`` on the protocol env of its own statistics (``predictor.env``), with
    the Euler-branch guard when the run was trained with it (``extra["branch_guard"]``) and evaluate was not given
    ``--no-branch-guard``."""
    from ..predictor import ModelPredictor
    from .mocap_guard import BranchGuard, BranchGuardPredictor

    env = ctx.make_vector_env("test", stats=stats)
    predictor = ModelPredictor(model, env.task.graph, env.single_action_space, name=name)
    guard = (extra or {}).get("branch_guard")
    if guard and getattr(ctx.options["args"], "branch_guard", True):
        sk = skeleton_of(ctx.options["args"])
        predictor = BranchGuardPredictor(predictor, BranchGuard(stats, sk, jump=guard["jump"], graph=env.task.graph))
    predictor.env = env  # type: ignore[attr-defined]
    return predictor


def _load_entry(name: str):
    def load(ctx, checkpoint: str):
        model, stats, extra = load_predictor(name, checkpoint, ctx.options["args"], ctx.options["cache"])
        return _playing(name, model, stats, ctx, extra)

    return load


def _fit_entry(name: str):
    def build(ctx):
        """Train by the ``train`` recipe (``--preset``, its actions, with ``--size``, ``--iterations``, ``--seed``,
        ``--device``) on the training subjects, in a temporary run folder; the best validation weights (held-out
        tails of the training files) are the ones played."""
        import tempfile

        if name == "zero-velocity":
            model, stats, _ = load_predictor(name, None, ctx.options["args"], ctx.options["cache"])
            return _playing(name, model, stats, ctx)
        ev = ctx.options["args"]
        p = argparse.ArgumentParser()
        _add_train_arguments(p)
        with tempfile.TemporaryDirectory() as tmp:
            targs = p.parse_args(["--model", name, "--out", tmp, "--preset", ev.preset, "--device", ev.device])
            for key in ("data_root", "synthetic", "data_seed", "subject", "train_subjects", "skip_missing", "amp",
                        "skeleton", "_skeleton"):
                setattr(targs, key, getattr(ev, key, None))
            targs.size, targs.iterations, targs.seed, targs.no_progress = ctx.size, ctx.iterations, ctx.seed, not ctx.progress
            ctx.log(f"mocap evaluate: training {name} ({ev.preset} recipe, size {ctx.size}, {ctx.iterations} iterations)")
            r = fit(targs)
        ctx.train_log.extend(r["history"])
        return _playing(name, r["model"].eval(), r["stats"], ctx, r["extra"])

    return build


for _name in (*MODELS, "zero-velocity"):
    register_predictor(PredictorEntry(
        _name, _TITLES[_name], trainable=_name != "zero-velocity", tasks=("mocap",), build=_fit_entry(_name),
        load=_load_entry(_name) if _name != "zero-velocity" else None,
        description="predicts the last seen frame" if _name == "zero-velocity" else "",
    ))


def _context(args: argparse.Namespace, progress: bool = False, log=lambda s: None) -> FitContext:
    return FitContext(
        task="mocap", make_env=None, make_vector_env=lambda split, stats: protocol_env(args, stats),
        size=args.size, iterations=args.iterations, seed=args.seed, fold=args.subject, progress=progress, log=log,
        options={"args": args, "cache": {}},
    )


def evaluate_predictors(args: argparse.Namespace, resolved: Resolved, log=lambda s: None) -> list[dict[str, Any]]:
    """Every predictor plays ``srnn/MocapForecast-v0`` (protocol replay, closed loop) through
    :class:`~srnn_models.predictor.ModelPredictor`, obtained and played by
    :func:`~srnn_models.evaluation.run_protocol` (one fold: the held-out subject): ``[{"predictor", "label",
    "checkpoint", "mean": {action: (H,)}, "play": play_protocol's dict}]``."""
    from srnn_envs.mocap.metrics import mean_over_windows

    def score(fold, ctx, predictor):
        play = play_protocol(predictor.env, predictor)
        predictor.env.close()
        actions = np.asarray(play["actions"])
        return {"mean": {a: mean_over_windows(play["errors"][actions == a]) for a in args.actions}, "play": play}

    per = run_protocol(resolved, [args.subject], lambda fold: _context(args, log=log), score, log=log)
    return [{"predictor": r.name, "label": r.label, "checkpoint": r.checkpoint, **per[r.label][0].metrics}
            for r, _ in resolved]


# ----------------------------------------------------------------------------------------------------- evaluate
def _add_eval_common(p: argparse.ArgumentParser, data_root: bool = True) -> None:
    """The options of evaluate and render (``data_root``: also --data-root, which evaluate's front end adds)."""
    add_data_arguments(p, data_root=data_root)
    p.add_argument("--seed-frames", type=_number(int), default=50, help="seed frames per window (default 50)")
    p.add_argument("--horizon", type=_number(int), default=100, help="forecast frames per window (default 100)")
    g = p.add_argument_group("a trainable predictor given without a checkpoint is trained first, by the train recipe")
    g.add_argument("--preset", choices=sorted(PRESETS), default="paper", help="the train --preset (default paper)")
    add_training_arguments(g, "mocap", "small", 200)
    p.add_argument("--branch-guard", action=argparse.BooleanOptionalAction, default=True,
                   help="play a run trained with the Euler-branch guard with it (default); --no-branch-guard plays "
                        "its raw forecasts")


def _add_evaluate_arguments(p: argparse.ArgumentParser) -> None:
    p.description = "Evaluate motion forecasters on the standard Human3.6M test windows (Euler-angle error)."
    _add_eval_common(p, data_root=False)


def _errors_json(mean: Mapping[str, np.ndarray], rate: float = 25.0) -> dict[str, dict[str, float]]:
    from srnn_envs.mocap.metrics import at_horizons

    return {a: {str(ms): round(v, 6) for ms, v in at_horizons(e, rate=rate).items()} for a, e in mean.items()}


def _average(mean: Mapping[str, np.ndarray], rate: float = 25.0) -> dict[int, float]:
    """``{ms: error}`` averaged over the actions of one predictor (the "average" row); ``rate``: the skeleton's
    target rate (the forecast frames' spacing)."""
    from srnn_envs.mocap.metrics import at_horizons

    per = [at_horizons(e, rate=rate) for e in mean.values()]
    return {ms: float(np.mean([p[ms] for p in per])) for ms in per[0]}


def _titles(results: Sequence[Mapping[str, Any]]) -> list[str]:
    """Table titles: the predictor's name, or NAME=CHECKPOINT where a name is given twice."""
    counts = Counter(r["predictor"] for r in results)
    return [r["predictor"] if counts[r["predictor"]] == 1 else r["label"] for r in results]


def run_evaluate(args: argparse.Namespace, resolved: Resolved) -> Evaluation:
    from srnn_envs.mocap.metrics import at_horizons, format_table

    set_threads()
    rate = float(skeleton_of(args).target_rate)
    t0 = time.perf_counter()
    args.actions = test_actions(args, log=stderr_log(args))
    results = evaluate_predictors(args, resolved, log=stderr_log(args))
    source = "synthetic" if _root(args) is None else str(_root(args))
    lines = [f"mocap evaluate: subject {args.subject}, {source}, {len(results[0]['play']['actions'])} windows "
             f"({args.seed_frames} seed frames, {args.horizon} forecast), {time.perf_counter() - t0:.1f} s"]
    titles = _titles(results)
    average = [_average(r["mean"], rate) for r in results]  # the mean over actions, per horizon
    several = len(args.actions) > 1
    if len(results) == 1:
        table = {a: at_horizons(e, rate=rate) for a, e in results[0]["mean"].items()}
        lines.append(format_table({**table, **({"average": average[0]} if several else {})}, title=titles[0]))
    else:
        for a in args.actions:
            lines += ["", format_table({t: at_horizons(r["mean"][a], rate=rate) for t, r in zip(titles, results)}, title=a)]
        if several:
            lines += ["", f"average over {len(args.actions)} actions:",
                      format_table(dict(zip(titles, average)), title="average")]
    rows = [{"predictor": r["label"], "metrics": {"errors": _errors_json(r["mean"], rate),
                                                   "average": {str(ms): round(v, 6) for ms, v in avg.items()}}}
            for r, avg in zip(results, average)]
    return Evaluation("mocap", rows, "\n".join(lines), {"subject": args.subject, "source": source})


# ------------------------------------------------------------------------------------------------------- render
def _add_render_arguments(p: argparse.ArgumentParser) -> None:
    p.description = "A forecast GIF beside the ground truth and an error-vs-horizon plot."
    p.add_argument("--predictor", action="append", type=parse_request, default=None, metavar="NAME[=CHECKPOINT]",
                   help="a predictor, repeatable (as in srnn evaluate --task mocap); default zero-velocity")
    _add_eval_common(p)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--gif-action", default=None, help="action of the GIF window (default: the first of --actions)")
    p.add_argument("--window", type=int, default=0, help="index (0-7) of the GIF's test window within the action")
    p.add_argument("--no-progress", action="store_true", help="no progress lines")
    add_device_arguments(p)


def run_render(args: argparse.Namespace) -> int:
    from srnn_envs.mocap import skeleton
    from srnn_envs.mocap.metrics import at_horizons

    set_threads()
    resolved = resolve("mocap", args.predictor or [PredictorRequest("zero-velocity")])
    sk = skeleton_of(args)
    args.actions = test_actions(args, log=stderr_log(args))
    action = args.gif_action or args.actions[0]
    if action not in args.actions:
        raise CommandError(f"--gif-action {action!r} is not among --actions {args.actions}")
    if not 0 <= args.window < N_WINDOWS:
        raise CommandError(f"--window must be 0..{N_WINDOWS - 1} (the {N_WINDOWS} standard windows of an action), "
                            f"got {args.window}")
    results = evaluate_predictors(args, resolved, log=stderr_log(args))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plot = out / f"error_vs_horizon_{args.subject}.png"
    titles = _titles(results)
    rate = float(sk.target_rate)
    curves = {t: {ms: float(np.mean([at_horizons(r["mean"][a], rate=rate)[ms] for a in args.actions]))
                  for ms in at_horizons(r["mean"][args.actions[0]], rate=rate)} for t, r in zip(titles, results)}
    skeleton.plot_error_vs_horizon(curves, plot, title=f"{args.subject}, mean over {', '.join(args.actions)}")
    print(f"wrote {plot}")
    for a in args.actions:
        p = out / f"error_vs_horizon_{args.subject}_{a}.png"
        skeleton.plot_error_vs_horizon({t: at_horizons(r["mean"][a], rate=rate) for t, r in zip(titles, results)}, p,
                                       title=f"{args.subject} {a}")
        print(f"wrote {p}")
    if sk.joints is None:
        print(f"note: skeleton {sk.name} ({sk.source}) has no joints (forward-kinematics tree): no forecast GIF",
              file=sys.stderr)
        return 0
    for t, r in zip(titles, results):
        if r["predictor"] == "zero-velocity" and len(results) > 1:
            continue  # zero-velocity's GIF is a frozen pose; draw it only when it is the only predictor
        play = r["play"]
        idx = [i for i, a in enumerate(play["actions"]) if a == action][args.window]
        path = out / f"forecast_{t.replace('=', '_').replace('/', '_')}_{args.subject}_{action}_{args.window}.gif"
        skeleton.render_gif(play["forecasts"][idx], play["truth"][idx], path, seed_frames=play["seed"][idx],
                            title=f"{t} {args.subject} {action} #{args.window}", skeleton=sk, fps=round(sk.target_rate),
                            progress=not args.no_progress)
        print(f"wrote {path}")
    return 0


# ----------------------------------------------------------------------------------------------------- register
def _guard(command: str, fn):
    return guard(f"srnn {command} --task mocap", fn)


EVALUATE = EvaluateCommand(
    _add_evaluate_arguments, run_evaluate, default_predictors=("zero-velocity",),
    data_root_help="Human3.6M exp-map root (holding dataset/S*/ACTION_N.txt); default $SRNN_H36M_ROOT, else the "
                   "synthetic source",
)


def register(registry: dict) -> None:
    registry["train"]["mocap"] = (_add_train_arguments, _guard("train", run_train))
    registry["evaluate"]["mocap"] = EVALUATE
    registry["render"]["mocap"] = (_add_render_arguments, _guard("render", run_render))
    # data check, hybrid and cells: tasks/mocap_skeleton.py registers them (registry.TASK_MODULES)
