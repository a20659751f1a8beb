"""The one predictor registry: every predictor of every task, by name.

A predictor is registered once with :func:`register`: its name, the tasks it plays (``None``: every task), whether
it is trained, and its builders. ``srnn evaluate --task T --predictor NAME[=CHECKPOINT]`` looks names up here, and
``srnn evaluate --task T --list-predictors`` prints :func:`describe`. A name may be registered separately for
different tasks where the recipe differs (the S-RNN of Brain4Cars trains with the authors' decay loss, the mocap one
closed loop); :func:`get` prefers the task's own entry over an every-task entry of the same name.

Builders take a :class:`FitContext` (what one fold of a task's protocol offers: env factories for its splits, the
st-graph, the size preset and budget) and return a :class:`~srnn_models.predictor.Predictor`:

- ``build(ctx)``: a training-free predictor plays as it is; a trainable one is trained on ``ctx``'s training split
  (validation on its ``"val"`` split) and returned ready to play.
- ``load(ctx, checkpoint)``: a trained predictor from a checkpoint file or run folder.

Builders may be given as ``"module:function"`` strings, imported on first use, so that registering a predictor
whose optional dependency (stable-baselines3, highway-env) is absent costs nothing until it is asked for.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

__all__ = [
    "FitContext", "PredictorEntry", "PredictorRequest", "RegistryError", "register", "get", "names", "describe",
    "parse_request", "resolve",
]


class RegistryError(ValueError):
    """An unknown predictor, a predictor that does not fit the task, or an unavailable optional dependency."""


@dataclass
class FitContext:
    """What a predictor builder gets for one fold of a task's protocol.

    ``make_env(split, **kw)`` returns a single env of the fold's ``split`` ("train", "val", "test"; a task may add
    its own, e.g. Brain4Cars' "fit"); ``make_vector_env(split, num_envs, **kw)`` the native vector env of the same
    split, where the task has one. ``options`` carries the task's own settings (mocap's actions, CAD-120's mode,
    ...); ``train_log`` collects the trainer's history for the caller.
    """

    task: str
    make_env: Callable[..., Any]
    graph: Any = None
    make_vector_env: Callable[..., Any] | None = None
    size: str = "small"
    iterations: int = 100
    seed: int = 0
    fold: Any = None
    progress: bool = False
    out_dir: str | None = None
    device: str = "cpu"
    """where a trained model lives (``--device``: auto, cpu, cuda; :func:`srnn_models.train.resolve_device`)"""
    options: dict[str, Any] = field(default_factory=dict)
    log: Callable[[str], None] = field(default=lambda s: None)
    train_log: list[dict[str, Any]] = field(default_factory=list)


Builder = Callable[[FitContext], Any]
Loader = Callable[[FitContext, str], Any]


@dataclass(frozen=True)
class PredictorEntry:
    """One registered predictor. ``tasks`` None: every task."""

    name: str
    title: str
    trainable: bool
    build: Builder | str
    load: Loader | str | None = None
    tasks: tuple[str, ...] | None = None
    description: str = ""

    def _resolve(self, fn: Callable | str, what: str) -> Callable:
        if not isinstance(fn, str):
            return fn
        mod, _, attr = fn.partition(":")
        try:
            return getattr(importlib.import_module(mod), attr)
        except (ImportError, AttributeError) as err:
            raise RegistryError(f"predictor {self.name!r} needs {fn} for {what} ({type(err).__name__}: {err})") from None

    def builder(self) -> Builder:
        return self._resolve(self.build, "building")

    def loader(self) -> Loader:
        if self.load is None:
            raise RegistryError(f"predictor {self.name!r} takes no checkpoint (it is {'trained' if self.trainable else 'training-free'} here)")
        return self._resolve(self.load, "loading a checkpoint")


#: (task or None, name) -> entry
_ENTRIES: dict[tuple[str | None, str], PredictorEntry] = {}


def register(entry: PredictorEntry) -> PredictorEntry:
    """Add ``entry`` (once per task and name; registering the same entry again does nothing)."""
    keys = [(t, entry.name) for t in entry.tasks] if entry.tasks else [(None, entry.name)]
    for key in keys:
        old = _ENTRIES.get(key)
        if old is not None and old != entry:
            raise RegistryError(f"predictor {entry.name!r} is already registered for {key[0] or 'every task'}")
        _ENTRIES[key] = entry
    return entry


#: the task modules, the one declared list: each registers its predictors on import and its commands through
#: ``register(commands)`` (:mod:`srnn_models.cli`); a module that is absent only removes its tasks
TASK_MODULES = tuple(f"srnn_models.tasks.{name}" for name in (
    "synthetic", "mocap", "mocap_skeleton", "cad120", "brain4cars", "highway", "graph"))


def load_task_modules() -> list[Any]:
    """Import every task module of :data:`TASK_MODULES` that is present; a module whose own file is absent is left
    out, any other import error propagates."""
    mods = []
    for name in TASK_MODULES:
        try:
            mods.append(importlib.import_module(name))
        except ModuleNotFoundError as err:
            if err.name == name:
                continue
            raise
    return mods


def _load_tasks() -> None:
    load_task_modules()


def get(task: str, name: str) -> PredictorEntry:
    """The entry of ``name`` for ``task``; a clear error listing the task's predictors otherwise."""
    _load_tasks()
    entry = _ENTRIES.get((task, name)) or _ENTRIES.get((None, name))
    if entry is None:
        raise RegistryError(f"unknown predictor {name!r} for task {task!r}; known: {', '.join(names(task)) or 'none'}")
    return entry


def names(task: str) -> list[str]:
    """The predictor names ``task`` knows, sorted."""
    _load_tasks()
    return sorted({n for (t, n) in _ENTRIES if t in (task, None)})


def describe(task: str) -> str:
    """One line per predictor of ``task``: name, trained or not, checkpoint or not, title."""
    rows = []
    for n in names(task):
        e = get(task, n)
        kind = "trained" if e.trainable else "training-free"
        ckpt = "NAME=CHECKPOINT" if e.load is not None else ""
        rows.append(f"  {n:16s} {kind:14s} {ckpt:16s} {e.title}{' - ' + e.description if e.description else ''}")
    return f"predictors of task {task}:\n" + "\n".join(rows)


@dataclass(frozen=True)
class PredictorRequest:
    """One ``--predictor NAME[=CHECKPOINT]`` of the command line."""

    name: str
    checkpoint: str | None = None

    @property
    def label(self) -> str:
        return self.name if self.checkpoint is None else f"{self.name}={self.checkpoint}"


def parse_request(text: str) -> PredictorRequest:
    """``"NAME"`` or ``"NAME=CHECKPOINT"`` -> :class:`PredictorRequest` (argparse type)."""
    name, sep, ckpt = text.partition("=")
    name = name.strip()
    if not name or (sep and not ckpt.strip()):
        raise ValueError(f"expected NAME or NAME=CHECKPOINT, got {text!r}")
    return PredictorRequest(name, ckpt.strip() or None)


def resolve(task: str, requests: Sequence[PredictorRequest]) -> list[tuple[PredictorRequest, PredictorEntry]]:
    """Check every request against the registry before any work starts (unknown names, checkpoints given to a
    predictor that takes none, duplicates)."""
    seen: set[str] = set()
    out = []
    for r in requests:
        if r.label in seen:
            raise RegistryError(f"predictor {r.label!r} is given twice")
        seen.add(r.label)
        e = get(task, r.name)
        if r.checkpoint is not None:
            e.loader()
        out.append((r, e))
    return out


def entries(task: str) -> Mapping[str, PredictorEntry]:
    """name -> entry for ``task``."""
    return {n: get(task, n) for n in names(task)}
