"""Motion forecasting on the mocap task, the torch side behind `srnn train|evaluate|render --task mocap`: the
training data of the parsed options, the recipes (:data:`PRESETS`), training (:func:`fit`), loading and playing
forecasters on the protocol's test windows. The command line is :mod:`srnn_models.tasks.mocap`; the generic motion
helpers (windows, closed-loop loss, forecasting, the tail validator) are :mod:`srnn_models.motion`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from srnn_envs.mocap.env import DEFAULT_ACTIONS
from srnn_envs.mocap.protocol import N_WINDOWS

from .evaluation import Resolved, run_protocol
from .commands import CommandError
from .registry import FitContext

__all__ = ["PRESETS", "fit", "load_predictor", "evaluate_predictors", "protocol_env", "skeleton_of", "test_actions"]


#: the S-RNN paper's supplementary recipe (``--preset paper``): every field of a recipe
PAPER_RECIPE: dict[str, Any] = dict(
    size="paper", iterations=10000, batch_size=100, seq_length=100, bptt=100, optimizer="sgd", lr=1e-3,
    momentum=0.9, clip_norm=25.0, clip_value=5.0, lr_decay=0.1, decay_at=(), plateau_patience=5,
    noise="paper", seed_frames=50, train_horizon=25, validate_every=250, val_horizon=25, checkpoint_every=250,
    actions=list(DEFAULT_ACTIONS), residual=False, own_predictions=False, balance_actions=False,
    val_score="windows", weight_decay=0.0, loss_weights="uniform", branch_guard=False, inputs="pose",
)

#: Named training recipes (``--preset``), each the paper's with its own overrides; any explicit option overrides
#: the preset's value.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": PAPER_RECIPE,
    # the best recipe found that trains in 15 CPU minutes on a 2-core CPU, chosen on validation data only
    # (its figures and what it was chosen against: docs/results/mocap.md)
    "quick": {**PAPER_RECIPE, **dict(
        size="small", iterations=800, batch_size=64, seq_length=50, bptt=0, optimizer="adam", clip_norm=5.0,
        clip_value=0.0, lr_decay=0.3, plateau_patience=2, noise="none", seed_frames=25, validate_every=50,
        checkpoint_every=50, actions=["all"], residual=True, own_predictions=True, balance_actions=True,
        val_score="actions", branch_guard=True, inputs="velocity",
    )},
    # seconds on a CPU: for tests and smoke runs
    "tiny": {**PAPER_RECIPE, **dict(
        size="tiny", iterations=10, batch_size=8, seq_length=20, bptt=10, optimizer="adam", lr=3e-3,
        plateau_patience=0, seed_frames=10, train_horizon=5, validate_every=5, val_horizon=10, checkpoint_every=5,
    )},
}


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


def data_root_of(args: argparse.Namespace) -> Path | None:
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
    root = data_root_of(args)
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
    root = data_root_of(args)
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


def default_preset(device: str) -> str:
    """The recipe of ``srnn train --task mocap`` without ``--preset``: one that finishes on the device it runs on
    (``quick`` on a CPU, ``paper`` on CUDA)."""
    from .devices import resolve_device

    return "paper" if resolve_device(device).type == "cuda" else "quick"


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    if args.preset is None:
        args.preset = default_preset(getattr(args, "device", "auto"))
        print(f"mocap train: no --preset given: the {args.preset} recipe for this device (--preset paper is the "
              "authors' configuration, days on a CPU)", file=sys.stderr)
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
    from .srnn import SRNNConfig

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

    from .baselines import build_model, model_spec
    from .motion import MotionWindows, closed_loop_loss
    from .train import TrainConfig, Trainer, check_amp, load_checkpoint, resolve_device
    from srnn_envs.mocap.guard import DEFAULT_JUMP, BranchGuard
    from srnn_envs.mocap.protocol import hold_out_tails

    from .motion import VAL_SEED_FRAMES, tail_validator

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
    if rank0 and args.preset == "paper" and trainer.device.type == "cpu" and trainer.iteration < cfg.iterations:
        per_it = estimate_iteration_seconds(trainer, sampler)
        if per_it is not None:
            left = per_it * (cfg.iterations - trainer.iteration)
            span = f"{left / 3600:.1f} hours" if left >= 3600 else f"{left / 60:.1f} minutes"
            print(f"mocap train: --preset paper on a CPU: about {per_it:.1f} s per iteration here, so about {span} "
                  f"for {cfg.iterations - trainer.iteration} iterations (estimated from slices of one batch; --preset "
                  "quick trains in minutes)", file=sys.stderr)
    t0, c0 = time.perf_counter(), time.process_time()
    history = trainer.fit()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    trainer.restore_best()  # the returned model is the best validation one (OUT/best.pt); checkpoint.pt the last
    return {"model": model, "stats": stats, "graph": graph, "trainer": trainer, "history": history, "extra": extra,
            "start_it": start_it, "wall": wall, "cpu": cpu, "ck_path": ck_path, "out": out, "rank0": rank0}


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

    from .baselines import build_model, model_from_spec
    from .train import checkpoint_file, load_checkpoint, resolve_device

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
    if extra.get("source") == "synthetic" and data_root_of(args) is not None:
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
    from srnn_envs.mocap.evaluate import play_protocol as play

    return play(env, predictor)


def _playing(name: str, model, stats, ctx, extra: Mapping[str, Any] | None = None) -> Any:
    """A :class:`ModelPredictor` of ``model`` on the protocol env of its own statistics (``predictor.env``), with
    the Euler-branch guard when the run was trained with it (``extra["branch_guard"]``) and evaluate was not given
    ``--no-branch-guard``."""
    from .predictor import ModelPredictor
    from srnn_envs.mocap.guard import BranchGuard

    from .motion import BranchGuardPredictor

    env = ctx.make_vector_env("test", stats=stats)
    predictor = ModelPredictor(model, env.task.graph, env.single_action_space, name=name)
    guard = (extra or {}).get("branch_guard")
    if guard and getattr(ctx.options["args"], "branch_guard", True):
        sk = skeleton_of(ctx.options["args"])
        predictor = BranchGuardPredictor(predictor, BranchGuard(stats, sk, jump=guard["jump"], graph=env.task.graph))
    predictor.env = env  # type: ignore[attr-defined]
    return predictor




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


    # data check, hybrid and cells: tasks/mocap_skeleton.py registers them (registry.TASK_MODULES)


def _noise_schedule(spec: str) -> tuple[tuple[int, float], ...]:
    from .train import PAPER_NOISE_SCHEDULE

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


def estimate_iteration_seconds(trainer: Any, sampler: Any) -> float | None:
    """Seconds per training iteration, estimated before training from forward and backward passes on slices of
    one batch (2 x 4 and 8 x 16 sequences x frames, after one pass to warm up), extrapolated linearly to the whole
    batch (batch size x window length); a teacher-forced batch only (None otherwise). The weights and gradients
    and torch's random state are left as they were."""
    import numpy as np
    import torch

    from .srnn import to_batch
    from .train import masked_loss

    batch = sampler(np.random.default_rng(0), 0.0)
    nodes = batch.get("nodes")
    if not isinstance(nodes, Mapping) or "targets" not in batch or set(batch) - {"nodes", "edges", "node_mask", "edge_mask",
                                                                                  "targets", "time_mask"}:
        return None
    T, B = next(iter(nodes.values())).shape[:2]
    model, loss_fn = trainer.model, masked_loss(trainer.model.graph)
    saved = [p.grad for p in model.parameters()]
    rng = torch.get_rng_state()  # the passes draw dropout masks: the run's own draws must not move

    def seconds(b: int, f: int) -> tuple[int, float]:
        b, f = min(b, B), min(f, T)
        small = {k: ({t: (v[:f, :b] if k in ("nodes", "edges", "targets") else v[:b]) for t, v in d.items()}
                     if isinstance(d, Mapping) else d[:f, :b]) for k, d in batch.items()}
        tb = to_batch(small, trainer.device)
        start = time.process_time()
        loss, _, _ = loss_fn(model, tb, None)
        loss.backward()
        return b * f, time.process_time() - start

    try:
        seconds(2, 4)  # warm-up: first-call allocations
        (n1, t1), (n2, t2) = seconds(2, 4), seconds(8, 16)
    finally:
        for p, g in zip(model.parameters(), saved):
            p.grad = g
        torch.set_rng_state(rng)
    slope = max(t2 - t1, 0.0) / max(n2 - n1, 1)
    return t1 + slope * (B * T - n1)
