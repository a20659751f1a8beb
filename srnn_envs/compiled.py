"""The one switch of the envs' compiled fast paths (numba), and the one note when an env runs without them.

The mocap env's step (:mod:`srnn_envs.mocap.fast`) and the graph env's single step (:mod:`srnn_envs.graph.kernel`)
are compiled where a probe finds that the kernels give numpy's bits on this machine; elsewhere they run the numpy
definition, with the same values. ``SRNN_COMPILED=0`` (or ``false`` / ``no`` / ``off``) turns the compiled paths off
for a process (to compare, or to run the test suite on the numpy paths). Where a probe finds that the kernels
differ, the env says so once per process (a :class:`CompiledPathWarning`); switched off by the variable, it is
silent.
"""

from __future__ import annotations

import os
import warnings

__all__ = ["SWITCH", "compiled_enabled", "numpy_path_note", "CompiledPathWarning"]

#: the environment variable that turns the compiled env steps off
SWITCH = "SRNN_COMPILED"

_NOTED: set[str] = set()


class CompiledPathWarning(UserWarning):
    """An env runs its numpy path because its compiled kernels do not give numpy's bits on this machine."""


def compiled_enabled() -> bool:
    """False when ``$SRNN_COMPILED`` turns the compiled paths off; read at each call (a probe caches its own
    answer, not this)."""
    return os.environ.get(SWITCH, "1").strip().lower() not in ("0", "false", "no", "off")


def numpy_path_note(env: str, why: str) -> None:
    """Say once per process and env that ``env`` runs its numpy path, and why."""
    if env not in _NOTED:
        _NOTED.add(env)
        warnings.warn(f"{env}: the compiled step is not used on this machine ({why}); the numpy path gives the same "
                      "values, slower", CompiledPathWarning, stacklevel=3)
