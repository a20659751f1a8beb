"""Strict action checks shared by the envs: an action is rejected, with a message naming its key, unless it is
exactly what the action space holds.

The rule is the mocap env's (:meth:`srnn_envs.mocap.env.MocapForecastTask.check_action`): the keys of a Dict
action are those of the space (none missing, none unknown); every entry has the space's shape (per env slot) and a
numeric dtype of the right kind (integers for labels); values are finite; labels lie in ``[0, classes)`` and
probabilities in ``[0, 1]`` with a positive sum per row. Nothing is clipped, rounded or replaced: a NaN, a label
past the class count or an all-zero probability vector is an error, not a wrong or uniform prediction.

Cost: the valid path is one shape and dtype test, then one or two reductions over the whole array (a sum for
finiteness, a minimum and a maximum for bounds), and builds no message; only the error path looks for the first offending entry and words the error. ``name``
is how a message names the entry: ``"action['node:human']"`` for a Dict entry, ``"action"`` for a plain array, or a
flat action's slice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, NoReturn, Sequence

import numpy as np

__all__ = [
    "entry_name", "check_keys", "check_values", "check_labels", "check_probabilities", "ActionCheck", "part_checks",
    "check_parts", "one_slot_labels",
]


def entry_name(key: str, flat: tuple[int, int] | None = None) -> str:
    """How a message names the action entry ``key``: ``action['node:human']``, or for a flat action (entries
    ``start:stop`` of one array) ``action[0:1] (node:human)``."""
    return f"action[{key!r}]" if flat is None else f"action[{flat[0]}:{flat[1]}] ({key})"


def check_keys(action: Mapping[str, Any], expected: Sequence[str], what: str) -> None:
    """The keys of a Dict action are exactly ``expected`` (in any order); ``what`` says what each entry is."""
    if action.keys() == set(expected):
        return
    unknown = sorted(set(action) - set(expected))
    missing = [k for k in expected if k not in action]
    parts = ([f"unknown key(s) {unknown}"] if unknown else []) + ([f"missing key(s) {missing}"] if missing else [])
    raise ValueError(f"action: {'; '.join(parts)}; the action space has keys {list(expected)} ({what})")


def _first(mask: np.ndarray) -> tuple[int, ...]:
    """Index (without the slot axis when there is one slot) of the first True entry of ``mask``."""
    idx = tuple(int(i) for i in np.argwhere(mask)[0])
    return idx[1:] if mask.shape[0] == 1 else idx


def _at(a: np.ndarray, at: tuple[int, ...]) -> Any:
    return a[(0,) + at] if a.shape[0] == 1 else a[at]


def _form(name: str, a: np.ndarray, shape: tuple[int, ...], kinds: str, what: str) -> None:
    """The shape per slot, then the dtype kind (error path of every check)."""
    if a.shape[1:] != shape:
        raise ValueError(f"{name} has shape {a.shape[1:]}, expected {shape} ({what})")
    if a.dtype.kind in "fc" and not np.isfinite(a).all():
        raise ValueError(f"{name} holds a non-finite value (NaN or inf) at {_first(~np.isfinite(a))}; expected {what}")
    if a.dtype.kind not in kinds:
        raise ValueError(f"{name} has dtype {a.dtype}, expected {what}")


def check_values(name: str, a: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Regression outputs: (B,) + ``shape`` numbers, all finite. Returns them as an array (not copied)."""
    a = np.asarray(a)
    if a.shape[1:] != shape or a.dtype.kind not in "fiu" or not _finite(a):
        _form(name, a, shape, "fiu", "real values")
    return a


def _finite(a: np.ndarray) -> bool:
    """Whether every number of ``a`` is finite: for a few, each Python float in turn; else one sum (a finite sum
    means finite entries, NaN and inf propagate; a sum that overflows has its entries checked by the caller)."""
    if a.size <= _SMALL:
        return all(map(math.isfinite, a.ravel().tolist()))
    return math.isfinite(np.add.reduce(a, axis=None))


def _labels_error(name: str, a: np.ndarray, shape: tuple[int, ...], classes: int) -> NoReturn:
    what = f"integer labels in [0, {classes})"
    _form(name, a, shape, "iu", what)
    at = _first((a < 0) | (a >= classes))
    raise ValueError(f"{name} holds label {int(_at(a, at))} at {at}; expected {what}")


def check_labels(name: str, a: Any, shape: tuple[int, ...], classes: int) -> np.ndarray:
    """Labels: (B,) + ``shape`` integers in ``[0, classes)``. A float array is rejected, even with whole values: a
    label is an index, not a score. Returns them as an array (not copied)."""
    a = np.asarray(a)
    if a.shape[1:] != shape or a.dtype.kind not in "iu" or (a.size and not _in_range(a, classes)):
        _labels_error(name, a, shape, classes)
    return a


#: up to this many labels the range check runs on a Python list (a minimum and a maximum of ints cost less
#: than one numpy reduction's set-up); beyond it one numpy maximum over the unsigned view
_SMALL = 32


#: the unsigned twin of each native integer dtype: viewed as it, a negative label is a huge one
_UNSIGNED = {np.dtype(f"{k}{n}"): np.dtype(f"u{n}") for k in "iu" for n in (1, 2, 4, 8)}


def _in_range(a: np.ndarray, classes: int) -> bool:
    """Every integer of ``a`` in [0, classes): for a few, the minimum and maximum of their Python ints; else one
    maximum over the unsigned view (no copy)."""
    if a.size <= _SMALL:
        v = a.ravel().tolist()
        return min(v) >= 0 and max(v) < classes
    unsigned = _UNSIGNED.get(a.dtype)
    if unsigned is None:  # a non-native byte order
        return bool(np.minimum.reduce(a, axis=None) >= 0 and np.maximum.reduce(a, axis=None) < classes)
    return bool(np.maximum.reduce(a.view(unsigned), axis=None) < classes)


def one_slot_labels(a: Any, shape: tuple[int, ...], classes: int) -> list[int] | None:
    """One slot's labels (``shape``, no slot axis) as a list of Python ints, where :func:`check_labels` would
    pass them (an integer array of that shape, every label in ``[0, classes)``) and they are at most 32; else
    None (the caller then checks the batched way, which words any error)."""
    if type(a) is not np.ndarray or a.shape != shape or a.dtype.kind not in "iu" or a.size > _SMALL:
        return None
    v = a.tolist() if a.ndim == 1 else a.ravel().tolist()
    return v if not v or (min(v) >= 0 and max(v) < classes) else None


def _probabilities_error(name: str, a: np.ndarray, classes: int, what: str) -> NoReturn:
    what = f"{classes} {what} in [0, 1] with a positive sum"
    _form(name, a, (classes,), "fiu", what)
    a = a.astype(np.float64)
    bad = ~((a >= 0.0) & (a <= 1.0))
    if bad.any():
        value = float(_at(a, _first(bad)))
        kind = f"{value!r}" if np.isfinite(value) else "a non-finite value (NaN or inf)"
        raise ValueError(f"{name} holds {kind} at {_first(bad)}; expected {what}")
    rows = np.flatnonzero(~(a.sum(axis=-1) > 0.0)).tolist()
    where = "" if a.shape[0] == 1 else f" in slot(s) {rows}"
    raise ValueError(f"{name} sums to 0{where}; expected {what} (an all-zero vector predicts nothing)")


def check_probabilities(name: str, a: Any, classes: int, what: str = "probabilities") -> np.ndarray:
    """Probability vectors: (B, ``classes``) numbers in [0, 1] whose rows sum to more than 0 (``what``: what they
    are, for the message). Returns them as float64, not yet normalised
    (:func:`srnn_envs.driving.metrics.normalize_probabilities` does that)."""
    a = np.asarray(a)
    if a.shape[1:] != (classes,) or a.dtype.kind not in "fiu":
        _probabilities_error(name, a, classes, what)
    a = a.astype(np.float64, copy=False)
    # entries >= 0: a row sums to more than 0 iff its largest entry is above 0; a NaN makes the minimum NaN, which
    # fails the test, and inf fails the upper bound, so the bounds cover finiteness too
    low = np.minimum.reduce(a, axis=None)
    if a.shape[0] == 1:
        high = np.maximum.reduce(a, axis=None)
        ok = low >= 0.0 and 0.0 < high <= 1.0
    else:
        high = np.maximum.reduce(a, axis=1)
        ok = low >= 0.0 and np.maximum.reduce(high) <= 1.0 and np.minimum.reduce(high) > 0.0
    if not ok:
        _probabilities_error(name, a, classes, what)
    return a


@dataclass(frozen=True)
class ActionCheck:
    """What :func:`check_parts` checks: the Dict action's keys (None for a flat action, split by the core) and per
    entry (key, name in messages, shape per slot, class count or None for real values); ``what`` words an entry."""

    keys: frozenset[str] | None
    entries: tuple[tuple[str, str, tuple[int, ...], int | None], ...]
    what: str


def part_checks(parts: Sequence[tuple[str, Any]], flat_layout: Sequence[tuple] | None, what: str) -> ActionCheck:
    """The :class:`ActionCheck` of a task's :meth:`~srnn_envs.core.STGraphTask.action_parts` (Box: real values;
    MultiDiscrete: labels of one class count) and, for ``action_format="flat"``, its flat layout (a message then
    names the flat entries)."""
    at = {k: (a, b) for k, _, a, b, _ in flat_layout or ()}
    entries = []
    for key, space in parts:
        nvec = getattr(space, "nvec", None)
        entries.append((key, entry_name(key, at.get(key)), tuple(space.shape), None if nvec is None else int(nvec.flat[0])))
    keys = None if flat_layout else frozenset(k for k, _ in parts)
    return ActionCheck(keys, tuple(entries), what)


def check_parts(action: Mapping[str, Any], check: ActionCheck, finite: bool = True) -> None:
    """A Dict action entry by entry: its keys, then :func:`check_labels` or :func:`check_values` per entry.

    ``finite=False``: real values get their shape and dtype checked here and their finiteness later, by a task
    whose reward sums every entry (:meth:`srnn_envs.core.STGraphTask.reward_and_info`: a sum that is not finite
    has the entries checked with :func:`check_values`), which saves one reduction per entry."""
    if check.keys is not None and action.keys() != check.keys:
        check_keys(action, [e[0] for e in check.entries], check.what)
    for key, name, shape, classes in check.entries:
        if classes is not None:
            check_labels(name, action[key], shape, classes)
        elif finite:
            check_values(name, action[key], shape)
        else:
            a = action[key]
            if type(a) is not np.ndarray or a.shape[1:] != shape or a.dtype.kind not in "fiu":
                _form(name, np.asarray(a), shape, "fiu", "real values")
