"""The one shape of ``srnn evaluate``: every task compares predictors the same way.

``srnn evaluate --task T [--data-root R] --predictor NAME[=CHECKPOINT] --predictor ... [--json]``

The command line parts common to every task (``--task``, ``--data-root``, ``--predictor``, ``--list-predictors``,
``--json``, ``--no-progress``) are added here; a task adds only its own options. A task registers an
:class:`EvaluateCommand` under ``registry["evaluate"][T]``; its ``run(args, predictors)`` plays the task's env with
every requested predictor through the :class:`~srnn_models.predictor.Predictor` interface (a predictor with a
checkpoint on the task's test split; a trainable one without a checkpoint trained and tested by the task's
protocol; a training-free one just plays) and returns an :class:`Evaluation`. The command prints its table and,
with ``--json``, one JSON object on the last line::

    {"task": T, "results": [{"predictor": NAME, "metrics": {...}}, ...], ...task extras...}

The flags every task shares mean the same everywhere: :func:`add_folds_argument` (``--folds``: which folds of the
task's protocol) and :func:`add_training_arguments` (``--size`` from :mod:`srnn_models.sizes`, ``--iterations``,
``--seed``: the budget of every trained predictor). :func:`run_protocol` is the one fold loop: per fold and
predictor, obtain it (load its checkpoint, or build it: train a trainable one on the fold's training split), play
the fold's test split and score it with the task's metrics.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from . import registry
from .commands import USER_ERRORS, add_synthetic_argument, error_text, number, rate, run_task_command
from .commands import synthetic_data_root
from .registry import PredictorEntry, PredictorRequest, RegistryError

__all__ = [
    "Evaluation", "EvaluateCommand", "FoldResult", "Resolved", "add_common_arguments", "add_folds_argument",
    "add_training_arguments", "add_device_arguments", "folds_of", "number", "obtain", "rate", "run_evaluate_command", "run_protocol", "stderr_log",
]

Resolved = list[tuple[PredictorRequest, PredictorEntry]]


@dataclass
class Evaluation:
    """What a task's evaluation returns: per predictor its metrics (as the task defines them), a printable table
    and extra top-level JSON fields (the source, the subject, timings, ...)."""

    task: str
    results: list[dict[str, Any]]
    table: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"task": self.task, "results": self.results, **self.extra}


@dataclass(frozen=True)
class EvaluateCommand:
    """A task's ``srnn evaluate``: its own options, its default predictors and the run."""

    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace, Resolved], Evaluation]
    default_predictors: tuple[str, ...]
    data_root_help: str = "the task's data folder (default: the task's environment variable, else the synthetic source)"
    #: exceptions of ``run`` that are the user's input (a bad file, a bad option): printed as one error line, exit 2
    errors: tuple[type[BaseException], ...] = USER_ERRORS
    #: what ``--synthetic`` sets ``--data-root`` to: ``"synthetic"`` (the task's embedded source; the graph task's
    #: shipped example), or None where the default is already embedded data (highway's scenes generated anew)
    synthetic_root: str | None = "synthetic"


def add_common_arguments(p: argparse.ArgumentParser, command: EvaluateCommand) -> None:
    p.add_argument("--data-root", default=None, help=command.data_root_help)
    add_synthetic_argument(p)
    p.add_argument(
        "--predictor", action="append", type=_request, default=None, metavar="NAME[=CHECKPOINT]",
        help="a predictor to evaluate (repeat the flag to compare several; a checkpoint file or run folder after '='); "
        f"default: {' '.join(command.default_predictors)}; --list-predictors lists them",
    )
    p.add_argument("--list-predictors", action="store_true", help="print the task's predictors and exit")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    p.add_argument("--no-progress", action="store_true", help="no progress bars or lines on stderr")
    add_device_arguments(p)


def add_device_arguments(p: argparse.ArgumentParser) -> None:
    """``--device auto|cpu|cuda[:i]`` and ``--amp``: the same two flags on every ``train`` and ``evaluate``
    (:func:`srnn_models.train.resolve_device` reads ``--device``; asking for CUDA without it is an error)."""
    p.add_argument("--device", default="auto", metavar="auto|cpu|cuda[:i]",
                   help="where models and batches live: auto (CUDA when available, default), cpu or cuda")
    p.add_argument("--amp", action="store_true",
                   help="mixed precision: the forward pass under bf16 autocast (training; off by default)")


def _request(text: str) -> PredictorRequest:
    try:
        return registry.parse_request(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def run_evaluate_command(task: str, command: EvaluateCommand, argv: Sequence[str]) -> int:
    """Parse ``argv`` for ``srnn evaluate --task task`` and run it; returns the exit status."""
    p = argparse.ArgumentParser(prog=f"srnn evaluate --task {task}")
    p.add_argument("--task", required=True)
    add_common_arguments(p, command)
    command.add_arguments(p)
    args = p.parse_args(list(argv))
    synthetic_data_root(args, command.synthetic_root)
    if args.list_predictors:
        print(registry.describe(task))
        return 0
    requests = args.predictor or [PredictorRequest(n) for n in command.default_predictors]
    try:
        resolved = registry.resolve(task, requests)
    except RegistryError as err:  # a bad --predictor is a usage error, like a bad option: argparse's exit 2
        p.error(str(err))

    def run(args: argparse.Namespace) -> Evaluation | int:
        from .devices import check_amp, resolve_device

        try:
            # --device and --amp are checked before any work, whatever the predictors (a training-free one too)
            device = resolve_device(getattr(args, "device", "auto"))
            if getattr(args, "amp", False):
                check_amp(device)
            return command.run(args, resolved)
        except (RegistryError, *command.errors) as err:
            print(f"srnn evaluate --task {task}: error: {error_text(err)}", file=sys.stderr)
            return 2

    evaluation = run_task_command(f"srnn evaluate --task {task}", run, args)
    if isinstance(evaluation, int):
        return evaluation
    if evaluation.table:
        print(evaluation.table)
    if args.json:
        print(json.dumps(evaluation.to_json()))
    sys.stdout.flush()
    return 0


# ------------------------------------------------------------------------------------------------ shared options
def _items(text: str) -> list[str]:
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"expected one or more comma-separated names, got {text!r}")
    return items


def add_folds_argument(p: argparse.ArgumentParser, what: str) -> None:
    """``--folds F [F ...]`` (or comma-separated): which folds of the task's protocol to run; ``what`` says what a
    fold is in this task (CAD-120 subjects, Brain4Cars fold indices, ...). Read it with :func:`folds_of`."""
    p.add_argument("--folds", nargs="+", type=_items, default=None, metavar="FOLD",
                   help=f"the folds to run: {what} (space- or comma-separated; default: every fold)")


def folds_of(args: argparse.Namespace) -> list[str] | None:
    """The ``--folds`` given, flattened, or None (every fold)."""
    return None if args.folds is None else [f for group in args.folds for f in group]


def add_training_arguments(p: argparse.ArgumentParser, task: str, size: str, iterations: int) -> None:
    """``--size`` (a row of :mod:`srnn_models.sizes`), ``--iterations`` and ``--seed``: the budget of every
    predictor trained by the command, the same three flags in every task."""
    from .sizes import SIZES, SRNN_SIZES

    rows = "; ".join(f"{s}: edgeRNNs {list(SRNN_SIZES[task][s]['edge_layers'])}, nodeRNNs "
                     f"{list(SRNN_SIZES[task][s]['node_layers'])}" for s in SIZES) if task in SRNN_SIZES else ""
    p.add_argument("--size", choices=SIZES, default=size, help=f"model size from srnn_models/sizes.py (default {size}; {rows})")
    p.add_argument("--iterations", type=number(int), default=iterations,
                   help=f"training iterations of every trained predictor (default {iterations})")
    p.add_argument("--seed", type=int, default=0, help="seed of the initialisation and the batch order")


def stderr_log(args: argparse.Namespace) -> Callable[[str], None]:
    """Progress lines go to stderr (so that stdout ends with the JSON line); none with ``--no-progress``."""
    if getattr(args, "no_progress", False):
        return lambda s: None
    return lambda s: print(s, file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------------------------ the fold loop
@dataclass
class FoldResult:
    """One predictor on one fold: the task's metrics, the seconds spent building (training) it and its
    training history."""

    fold: Any
    metrics: dict[str, Any]
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    train_log: list[dict[str, Any]] = field(default_factory=list)


def obtain(request: PredictorRequest, entry: PredictorEntry, ctx: Any) -> Any:
    """The predictor of one request for one fold: loaded from its checkpoint, else built (a trainable one is
    trained on ``ctx``'s training split, a training-free one is returned as it is)."""
    if request.checkpoint is not None:
        return entry.loader()(ctx, request.checkpoint)
    return entry.builder()(ctx)


def run_protocol(
    resolved: Resolved,
    folds: Sequence[Any],
    make_context: Callable[[Any], Any],
    score: Callable[[Any, Any, Any], dict[str, Any]],
    log: Callable[[str], None] = lambda s: None,
) -> dict[str, list[FoldResult]]:
    """Every requested predictor on every fold of a task's protocol: obtain it (:func:`obtain`: train or load),
    play the fold's test split and score it (``score(fold, ctx, predictor) -> metrics``, the task's metrics
    module). ``make_context(fold)`` gives the fold's :class:`~srnn_models.registry.FitContext`. Returns label ->
    one :class:`FoldResult` per fold, folds in order."""
    import time

    out: dict[str, list[FoldResult]] = {r.label: [] for r, _ in resolved}
    for fold in folds:
        for request, entry in resolved:
            ctx = make_context(fold)
            what = "loading" if request.checkpoint else ("training" if entry.trainable else "building")
            log(f"fold {fold}: {what} {request.label}")
            t0, c0 = time.perf_counter(), time.process_time()
            predictor = obtain(request, entry, ctx)
            seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
            metrics = score(fold, ctx, predictor)
            out[request.label].append(FoldResult(fold, metrics, round(seconds, 2), round(cpu, 2), list(ctx.train_log)))
    return out
