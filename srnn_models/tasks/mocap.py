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
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from srnn_envs.mocap.protocol import N_WINDOWS

from ..commands import CommandError, add_synthetic_argument, csv_list, guard, int_tuple, set_threads
from ..evaluation import EvaluateCommand, Evaluation, Resolved, add_device_arguments, add_training_arguments, stderr_log
from ..evaluation import number as _number
from ..motion_task import (
    PRESETS, data_root_of, evaluate_predictors, fit, load_predictor, skeleton_of, test_actions, _playing,
)
from ..registry import PredictorEntry, PredictorRequest, parse_request, resolve
from ..registry import register as register_predictor
from ..srnn import INPUTS

__all__ = ["register", "MODELS"]


#: the trainable predictors of the task (registry names; the zero-velocity baseline is training-free)
MODELS = ("srnn", "srnn-noedge", "erd", "lstm3lr", "rgru")


_TITLES = {"srnn": "S-RNN", "srnn-noedge": "S-RNN w/o edgeRNNs", "erd": "ERD (Fragkiadaki et al. 2015)",
           "lstm3lr": "LSTM-3LR", "rgru": "residual GRU (Martinez et al. 2017)", "zero-velocity": "zero-velocity"}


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
        add_synthetic_argument(g)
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


# -------------------------------------------------------------------------------------------------------- train
def _add_train_arguments(p: argparse.ArgumentParser) -> None:
    p.description = "Train a motion forecaster on Human3.6M exp-map data (or the synthetic source)."
    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="named recipe: paper (the S-RNN supplementary: days on a CPU, its estimated time is printed "
                        "first), quick (the best recipe found that trains in 15 CPU minutes: docs/results/mocap.md) or "
                        "tiny (seconds); default: quick on a CPU, paper on CUDA; every option below overrides it")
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
                        "than pi/2 in one frame keeps its last values; srnn_envs.mocap.guard): validation "
                        "uses it, the checkpoint records it and evaluate plays it (default: on for --preset quick)")
    g.add_argument("--checkpoint-every", type=_number(int, zero_ok=True), default=None, help="iterations between checkpoints")
    g.add_argument("--max-seconds", type=_number(float, zero_ok=True), default=0.0, help="stop after this wall time (0: no limit)")
    g.add_argument("--seed", type=int, default=0, help="seed of the initialisation and the window sampler")


def _fraction(value: str) -> float:
    x = _number(float, zero_ok=True)(value)
    if x >= 0.5:
        raise argparse.ArgumentTypeError(f"expected a fraction in [0, 0.5), got {value!r}")
    return x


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
    source = "synthetic" if data_root_of(args) is None else str(data_root_of(args))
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


for _name in (*MODELS, "zero-velocity"):
    register_predictor(PredictorEntry(
        _name, _TITLES[_name], trainable=_name != "zero-velocity", tasks=("mocap",), build=_fit_entry(_name),
        load=_load_entry(_name) if _name != "zero-velocity" else None,
        description="predicts the last seen frame" if _name == "zero-velocity" else "",
    ))
