"""Per-task glue for the `srnn` command: each module registers its sub-commands (train, evaluate, data check, ...).

A task module defines ``register(subparsers_by_command)``: ``subparsers_by_command`` maps a command name
("train", "evaluate", "data", "generate", "render") to that command's ``--task`` registry, a dict
task name -> (add_arguments(parser), run(args) -> int). See :mod:`srnn_models.cli`.
"""

TASK_MODULES = ("synthetic", "mocap", "cad120", "brain4cars", "highway")
