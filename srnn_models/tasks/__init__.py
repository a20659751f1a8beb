"""Per-task glue for the `srnn` command: each module registers its sub-commands (train, evaluate, data check, ...)
and its predictors (:mod:`srnn_models.registry`).

A task module defines ``register(commands)``: ``commands`` maps a command name ("train", "evaluate", "data check",
"generate", "render", ...) to that command's ``--task`` table, a dict task name -> (add_arguments(parser),
run(args) -> int). The modules are listed once, in :data:`srnn_models.registry.TASK_MODULES`; see
:mod:`srnn_models.cli`.
"""
