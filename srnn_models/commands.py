"""The command plumbing every task shares: one error type and guard, the argument types, the thread policy, the
output checks around a task command, and the table formatter.

A task module under :mod:`srnn_models.tasks` holds only its options and registry entries; what every task's
command does the same way lives here, so :mod:`srnn_models.evaluation` and :mod:`srnn_models.cli` both import it
and neither imports the other's caller.

- :class:`CommandError`: a bad option combination or input, printed as ``srnn COMMAND --task T: error: ...`` with
  exit status 2 by :func:`guard`, which also turns the loaders' format errors (``ValueError`` subclasses naming the
  file and field), a missing file and a ``KeyError`` into that one line.
- :func:`run_task_command`: an ``--out`` folder is created and tested for writing before the command starts
  (:func:`srnn_models.outputs.prepare_out_dir`); an output fault is one line with exit status 2 for a bad path given
  and 1 for a write that failed during the run (:class:`~srnn_models.outputs.OutputError`); a folder created here
  is removed again when the command fails and leaves it empty; one command writes a folder at a time (an OS lock,
  :func:`srnn_models.outputs.lock_out_dir`, which also removes dead writers' temporary files); the library's
  warnings print as one ``warning: ...`` line.
- :func:`set_threads`: torch's intra-op threads, ``--threads`` where a command has it, else ``$SRNN_THREADS``,
  else 1 (the small shared machines this runs on stall with more).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Any, Callable

from .outputs import OutputError, lock_out_dir, prepare_out_dir

__all__ = [
    "CommandError", "guard", "run_task_command", "set_threads", "csv_list", "int_tuple", "number",
    "rate", "add_recipe_arguments",
]


class CommandError(ValueError):
    """A bad option combination or input; printed as ``srnn COMMAND --task T: error: ...`` with exit status 2."""


#: what :func:`guard` reports as the user's input: the loaders' errors are ValueError subclasses (file, field)
USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, FileNotFoundError, KeyError)


def guard(prog: str, fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """``fn`` with the user's errors as one line ``PROG: error: ...`` and exit status 2 (``prog``: ``srnn train
    --task T``). ``srnn evaluate`` needs none: :func:`srnn_models.evaluation.run_evaluate_command` does the same."""

    def run(args: argparse.Namespace) -> int:
        try:
            return fn(args)
        except USER_ERRORS as err:
            print(f"{prog}: error: {error_text(err)}", file=sys.stderr)
            return 2

    return run


def error_text(err: BaseException) -> str:
    """What the one error line says: a KeyError's key as given, not its repr."""
    return str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)


def add_synthetic_argument(p: Any, what: str = "the task's embedded synthetic data") -> None:
    """``--synthetic``, the same on every command of every task (:func:`synthetic_data_root`)."""
    p.add_argument("--synthetic", action="store_true", help=f"{what}, whatever --data-root or the variable say")


def synthetic_data_root(args: argparse.Namespace, root: str | None = "synthetic") -> None:
    """``--synthetic`` means ``--data-root synthetic`` (:func:`srnn_envs.sources.resolve_data_root`'s name of the
    embedded source); ``root`` None where a task's default is already its embedded data (highway's scenes)."""
    if getattr(args, "synthetic", False) is True and hasattr(args, "data_root"):
        args.data_root = root


# ------------------------------------------------------------------------------------------------ argument types
def csv_list(value: str) -> list[str]:
    """argparse type: a comma-separated list of at least one item."""
    items = [v.strip() for v in value.split(",") if v.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {value!r}")
    return items


def int_tuple(value: str) -> tuple[int, ...]:
    """argparse type: comma-separated integers (iteration numbers)."""
    try:
        return tuple(int(v) for v in csv_list(value))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated iteration numbers, got {value!r}") from None


def number(kind: type, zero_ok: bool = False) -> Callable[[str], Any]:
    """argparse type: a ``kind`` number > 0 (>= 0 with ``zero_ok``), with a message naming the bad value."""

    def parse(value: str):
        try:
            x = kind(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {kind.__name__}, got {value!r}") from None
        if not math.isfinite(x):
            raise argparse.ArgumentTypeError(f"expected a finite number, got {value!r}")
        if x < 0 or (x == 0 and not zero_ok):
            raise argparse.ArgumentTypeError(f"expected a value {'>=' if zero_ok else '>'} 0, got {value!r}")
        return x

    return parse


def rate(value: str) -> float:
    """argparse type: a rate in [0, 1) (a dropout probability), with a message naming the bad value."""
    x = number(float, zero_ok=True)(value)
    if x >= 1:
        raise argparse.ArgumentTypeError(f"expected a rate in [0, 1), got {value!r}")
    return x


def add_recipe_arguments(p: Any, recipe: Any) -> None:
    """One flag per field of a recipe dataclass instance, its value the default: ``--field-name``, the help text
    from the field's ``metadata["help"]`` (and ``"type"`` / ``"choices"`` / ``"metavar"`` where given); a bool is
    ``--x / --no-x``, a tuple takes one or more values. A new hyperparameter of a recipe is one field, so one line."""
    import dataclasses

    for f in dataclasses.fields(recipe):
        meta, value = f.metadata, getattr(recipe, f.name)
        flag = "--" + f.name.replace("_", "-")
        shown = ("on" if value else "off") if isinstance(value, bool) else (" ".join(value) or "none") \
            if isinstance(value, tuple) else value
        help_ = f"{meta.get('help', f.name)} (default {shown})"
        if isinstance(value, bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=value, help=help_)
        elif isinstance(value, tuple):
            p.add_argument(flag, nargs="+", default=list(value), metavar=meta.get("metavar", "VALUE"), help=help_)
        else:
            p.add_argument(flag, type=meta.get("type", type(value)), choices=meta.get("choices"), default=value,
                           metavar=meta.get("metavar"), help=help_)


# ------------------------------------------------------------------------------------------------ thread policy
def set_threads(threads: int | None = None) -> int:
    """Set torch's intra-op threads: ``threads`` when given, else ``$SRNN_THREADS``, else 1; returns the count."""
    import torch

    if threads is None:
        text = os.environ.get("SRNN_THREADS", "1")
        try:
            threads = int(text)
        except ValueError:
            raise CommandError(f"$SRNN_THREADS={text!r}: expected a positive integer") from None
    if threads < 1:
        raise CommandError(f"threads: expected a positive integer, got {threads}")
    torch.set_num_threads(threads)
    return threads


# ------------------------------------------------------------------------------------------------ output checks
def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr if file is None else file)


def run_task_command(prog: str, run: Callable[[argparse.Namespace], Any], args: argparse.Namespace) -> Any:
    """``run(args)`` with the output checks of the module docstring; ``prog`` (``srnn train --task T``) starts
    the error line. Returns what ``run`` returns (an exit status or an evaluation), or the status of an
    :class:`~srnn_models.outputs.OutputError`."""
    import warnings

    out = getattr(args, "out", None)
    created, lock = False, None
    with warnings.catch_warnings():
        warnings.showwarning = _warning_line
        try:
            if out is not None:
                created = prepare_out_dir(out)
                if int(os.environ.get("RANK", "0")) == 0:  # torchrun: rank 0 writes the run folder
                    lock = lock_out_dir(out)
            result = run(args)
        except OutputError as err:
            print(f"{prog}: error: {err}", file=sys.stderr)
            result = err.status
        except BaseException:
            _release(lock)
            _remove_if_empty(out, created)
            raise
    _release(lock)
    if isinstance(result, int) and result != 0:
        _remove_if_empty(out, created)
    return result


def _release(lock: Any) -> None:
    if lock is not None:
        lock.release()


def _remove_if_empty(out: Any, created: bool) -> None:
    """A failed command leaves no empty output folder that it created itself."""
    if created:
        try:
            os.rmdir(out)
        except OSError:
            pass  # not empty (the run wrote something worth keeping) or already gone
