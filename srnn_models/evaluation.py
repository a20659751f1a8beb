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
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from . import registry
from .registry import PredictorEntry, PredictorRequest, RegistryError

__all__ = ["Evaluation", "EvaluateCommand", "Resolved", "add_common_arguments", "run_evaluate_command"]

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


def add_common_arguments(p: argparse.ArgumentParser, command: EvaluateCommand) -> None:
    p.add_argument("--data-root", default=None, help=command.data_root_help)
    p.add_argument(
        "--predictor", action="append", type=_request, default=None, metavar="NAME[=CHECKPOINT]",
        help="a predictor to evaluate (repeat the flag to compare several; a checkpoint file or run folder after '='); "
        f"default: {' '.join(command.default_predictors)}; --list-predictors lists them",
    )
    p.add_argument("--list-predictors", action="store_true", help="print the task's predictors and exit")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    p.add_argument("--no-progress", action="store_true", help="no progress bars or lines on stderr")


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
    if args.list_predictors:
        print(registry.describe(task))
        return 0
    requests = args.predictor or [PredictorRequest(n) for n in command.default_predictors]
    try:
        resolved = registry.resolve(task, requests)
    except RegistryError as err:
        p.error(str(err))
    evaluation = command.run(args, resolved)
    if evaluation.table:
        print(evaluation.table)
    if args.json:
        print(json.dumps(evaluation.to_json()))
    sys.stdout.flush()
    return 0
