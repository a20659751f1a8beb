"""The `srnn` command.

``srnn architecture GRAPH.json [--json]``, ``srnn demo``, ``srnn train --task T ...``, ``srnn evaluate --task T ...``,
``srnn render --task T ...``, ``srnn data check --task T ...``, ``srnn generate NAME ...``.

Task-specific commands live in :mod:`srnn_models.tasks` modules; each defines ``register(registry)`` and fills
``registry[command][task] = (add_arguments(parser), run(args) -> int)``. A task module that is absent only removes
its tasks from the choices.

Every task command runs through :func:`srnn_models.commands.run_task_command` (the output checks every task
command shares).
"""

from __future__ import annotations

import argparse
import sys
from typing import Callable

from .commands import run_task_command, synthetic_data_root
from .evaluation import EvaluateCommand, run_evaluate_command
from .registry import load_task_modules

#: (add_arguments(parser), run(args) -> exit status); ``evaluate`` handlers may instead be an
#: :class:`~srnn_models.evaluation.EvaluateCommand` (the common ``--predictor`` road)
Handler = tuple[Callable[[argparse.ArgumentParser], None], Callable[[argparse.Namespace], int]]
TASK_COMMANDS = ("train", "evaluate", "render", "data check", "generate", "hybrid", "cells")


def load_registry() -> dict[str, dict[str, Handler]]:
    registry: dict[str, dict[str, Handler]] = {c: {} for c in TASK_COMMANDS}
    for mod in load_task_modules():
        mod.register(registry)
    return registry


def _cmd_architecture(argv: list[str]) -> int:
    from srnn_envs.stgraph import STGraph, STGraphError

    from .architecture import Architecture
    from .srnn import SRNNConfig, StructuralRNN

    p = argparse.ArgumentParser(prog="srnn architecture", description="print the S-RNN that Algorithm 1 derives")
    p.add_argument("graph", help="graph JSON file (see README: the graph file)")
    p.add_argument("--json", action="store_true", help="print one JSON object on the last line")
    args = p.parse_args(argv)
    try:
        graph = STGraph.from_json(args.graph)
    except STGraphError as err:
        print(f"srnn architecture: {err}", file=sys.stderr)
        return 2
    arch = Architecture.from_stgraph(graph)
    cfg = SRNNConfig()
    params = StructuralRNN(arch, cfg).num_parameters()
    print(arch.describe())
    print(f"\nparameters with default sizes (edgeRNN {list(cfg.edge_layers)}, nodeRNN {list(cfg.node_layers)}): {params}")
    if args.json:
        print(arch.to_json(params))
    return 0


def _cmd_demo(argv: list[str]) -> int:
    from . import demo

    return int(demo.main(argv) or 0)


USAGE = """usage: srnn COMMAND ...

commands:
  architecture GRAPH.json [--json]   the S-RNN that Algorithm 1 derives from a graph file
  demo                               synthetic human-object demo (architecture, a few seconds of training)
  train --task T ...                 train a predictor on a task
  evaluate --task T --predictor NAME[=CHECKPOINT] ... [--json]
                                     compare predictors on a task (--list-predictors lists them)
  render --task T ...                pictures (forecast GIFs, plots)
  data check --task T ...            read a data set and report what it holds
  generate NAME ...                  write a synthetic data set (e.g. highway)
  hybrid --task mocap ...            forecast with one model's nodeRNN put into another (hybrid motion)
  cells --task mocap ...             rank a nodeRNN's memory cells by a quantity of the motion (Figure 7)

`srnn COMMAND --task T --help` lists a task's options; tasks: {tasks}
"""


def main(argv: list[str] | None = None) -> int:
    """The ``srnn`` command; returns its exit status. SIGINT / SIGTERM during training stop it at the end of an
    iteration with the checkpoint written: one line, status 130 / 143 (:class:`~srnn_models.train.TrainingStopped`)."""
    import signal

    stop_on_term = signal.getsignal(signal.SIGTERM)
    try:
        signal.signal(signal.SIGTERM, _terminate)  # outside training: stop as SIGINT does, with status 143
    except ValueError:  # not the main thread
        stop_on_term = None
    try:
        return _main(argv)
    except KeyboardInterrupt as err:
        status = getattr(err, "status", 130)
        ck = getattr(err, "checkpoint", None)
        where = (f" at iteration {err.iteration}; {ck} holds the last state (--resume continues)"
                 if hasattr(err, "iteration") and ck is not None else "")
        name = getattr(err, "name", "SIGTERM" if status == 143 else "SIGINT")
        print(f"srnn: stopped by {name}{where}", file=sys.stderr)
        return status
    finally:
        if stop_on_term is not None:
            signal.signal(signal.SIGTERM, stop_on_term)


class _Terminated(KeyboardInterrupt):
    status, name = 143, "SIGTERM"


def _terminate(signum, frame) -> None:
    raise _Terminated()


def _main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        reg = load_registry()
        tasks = sorted({t for c in reg.values() for t in c})
        print(USAGE.format(tasks=", ".join(tasks)))
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    if cmd == "architecture":
        return _cmd_architecture(rest)
    if cmd == "demo":
        return _cmd_demo(rest)
    if cmd == "data":
        if not rest or rest[0] != "check":
            print("usage: srnn data check --task T ...", file=sys.stderr)
            return 2
        cmd, rest = "data check", rest[1:]
    registry = load_registry()
    if cmd == "generate":
        handlers = registry["generate"]
        if not rest or rest[0] not in handlers:
            print(f"usage: srnn generate NAME ...; NAME one of {sorted(handlers)}", file=sys.stderr)
            return 2
        name, rest = rest[0], rest[1:]
        add, run = handlers[name]
        p = argparse.ArgumentParser(prog=f"srnn generate {name}")
        add(p)
        return int(run_task_command(f"srnn generate {name}", run, p.parse_args(rest)) or 0)
    if cmd not in registry:
        print(f"srnn: unknown command {cmd!r}\n" + USAGE.format(tasks=""), file=sys.stderr)
        return 2
    handlers = registry[cmd]
    pre = argparse.ArgumentParser(prog=f"srnn {cmd}", add_help=False)
    pre.add_argument("--task", choices=sorted(handlers), required=True)
    if {"-h", "--help"} & set(rest) and not any(a == "--task" or a.startswith("--task=") for a in rest):
        print(f"usage: srnn {cmd} --task T [options]\n\ntasks: {', '.join(sorted(handlers))}\n\n"
              f"`srnn {cmd} --task T --help` lists a task's options")
        return 0
    known, _ = pre.parse_known_args(rest)
    handler = handlers[known.task]
    if cmd == "evaluate" and isinstance(handler, EvaluateCommand):
        return run_evaluate_command(known.task, handler, rest)
    add, run = handler
    p = argparse.ArgumentParser(prog=f"srnn {cmd} --task {known.task}")
    p.add_argument("--task", choices=sorted(handlers), required=True)
    add(p)
    args = p.parse_args(rest)
    synthetic_data_root(args)
    return int(run_task_command(f"srnn {cmd} --task {known.task}", run, args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
