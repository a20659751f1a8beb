"""Per-task glue for the `srnn` command: each module registers its sub-commands (train, evaluate, data check, ...)
and its predictors (:mod:`srnn_models.registry`).

A task module defines ``register(subparsers_by_command)``: ``subparsers_by_command`` maps a command name
("train", "evaluate", "data", "generate", "render") to that command's ``--task`` registry, a dict
task name -> (add_arguments(parser), run(args) -> int). See :mod:`srnn_models.cli`.
"""

from __future__ import annotations

import importlib
from types import ModuleType

TASK_MODULES = ("synthetic", "mocap", "mocap_skeleton", "cad120", "brain4cars", "highway", "graph")


def load_task_modules() -> list[ModuleType]:
    """Import every task module that is present (importing one registers its predictors); a module whose own file
    is absent is left out, any other import error propagates."""
    mods = []
    for name in TASK_MODULES:
        try:
            mods.append(importlib.import_module(f"{__name__}.{name}"))
        except ModuleNotFoundError as err:
            if err.name == f"{__name__}.{name}":
                continue
            raise
    return mods
