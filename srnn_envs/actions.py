"""Strict action checks shared by the envs: an action is rejected, with a message naming its key, unless it is
exactly what the action space holds.

The rule is the mocap env's (:meth:`srnn_envs.mocap.env.MocapForecastTask.check_action`): the keys of a Dict
action are those of the space (none missing, none unknown); every entry has the space's shape (per env slot) and a
numeric dtype of the right kind (integers for labels); values are finite; labels lie in ``[0, classes)`` and
probabilities in ``[0, 1]`` with a positive sum per row. Nothing is clipped, rounded or replaced: a NaN, a label
past the class count or an all-zero probability vector is an error, not a wrong or uniform prediction.

Cost: the valid path is one shape and dtype test, then one reduction over the whole array (a finiteness or bounds
test); only the error path looks for the first offending entry to name it. ``name`` is how the message names the
entry: ``"action['node:human']"`` for a Dict entry, ``"action"`` for a plain array, or a flat action's slice.
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping, Optional, Sequence

import numpy as np

__all__ = [
    "entry_name", "check_keys", "check_shape", "check_values", "check_labels", "check_probabilities", "part_checks",
    "check_parts",
]


def entry_name(key: str, flat: tuple[int, int] | None = None) -> str:
    """How a message names the action entry ``key``: ``action['node:human']``, or for a flat action (entries
    ``start:stop`` of one array) ``action[0:1] (node:human)``."""
    return f"action[{key!r}]" if flat is None else f"action[{flat[0]}:{flat[1]}] ({key})"


def check_keys(action: Mapping[str, Any], expected: Iterable[str], what: str) -> None:
    """The keys of a Dict action are exactly ``expected``; ``what`` says what each entry is (for the message)."""
    expected = list(expected)
    if action.keys() == set(expected):
        return
    unknown = sorted(set(action) - set(expected))
    missing = [k for k in expected if k not in action]
    parts = ([f"unknown key(s) {unknown}"] if unknown else []) + ([f"missing key(s) {missing}"] if missing else [])
    raise ValueError(f"action: {'; '.join(parts)}; the action space has keys {expected} ({what})")


def check_shape(name: str, a: np.ndarray, shape: tuple[int, ...], what: str) -> None:
    """``a`` is (B,) + ``shape``: one entry per env slot (the single env's action has B = 1)."""
    if a.shape[1:] != shape:
        raise ValueError(f"{name} has shape {a.shape[1:]}, expected {shape} ({what})")


def _first(mask: np.ndarray) -> tuple[int, ...]:
    """Index (without the slot axis when there is one slot) of the first True entry of ``mask``."""
    idx = tuple(int(i) for i in np.argwhere(mask)[0])
    return idx[1:] if mask.shape[0] == 1 else idx


def _kind(name: str, a: np.ndarray, kinds: str, what: str) -> None:
    if a.dtype.kind not in kinds:
        raise ValueError(f"{name} has dtype {a.dtype}, expected {what}")


def _refuse_non_finite(name: str, a: np.ndarray, what: str) -> None:
    if not np.isfinite(a).all():
        raise ValueError(f"{name} holds a non-finite value (NaN or inf) at {_first(~np.isfinite(a))}; expected {what}")


def check_values(name: str, a: Any, shape: tuple[int, ...], what: str = "real values") -> np.ndarray:
    """Regression outputs: (B,) + ``shape`` numbers, all finite. Returns them as an array (not copied)."""
    a = np.asarray(a)
    check_shape(name, a, shape, what)
    _kind(name, a, "fiu", what)
    _refuse_non_finite(name, a, what)
    return a


def check_labels(name: str, a: Any, shape: tuple[int, ...], classes: int | np.ndarray) -> np.ndarray:
    """Labels: (B,) + ``shape`` integers in ``[0, classes)`` (``classes`` a count, or one count per entry of
    ``shape``). A float array is rejected, even with whole values: a label is an index, not a score."""
    a = np.asarray(a)
    counts = np.asarray(classes)
    span = f"[0, {int(counts)})" if counts.ndim == 0 else f"[0, nvec) with nvec {counts.tolist()}"
    what = f"integer labels in {span}"
    check_shape(name, a, shape, what)
    if a.dtype.kind not in "iu":
        if a.dtype.kind in "fc":
            _refuse_non_finite(name, a, what)
        raise ValueError(f"{name} has dtype {a.dtype}, expected {what}")
    # one reduction on the valid path: a negative label wraps to a huge unsigned value
    if a.size and not (a.astype(np.uint64, copy=False) < counts.astype(np.uint64)).all():
        at = _first((a < 0) | (a >= counts))
        value = a[(0,) + at] if a.shape[0] == 1 else a[at]
        raise ValueError(f"{name} holds label {int(value)} at {at}; expected {what}")
    return a


def check_probabilities(name: str, a: Any, classes: int, what: str = "probabilities") -> np.ndarray:
    """Probability vectors: (B, ``classes``) numbers in [0, 1] whose rows sum to more than 0. Returns them as
    float64 (not yet normalised: :func:`srnn_envs.driving.metrics.normalize_probabilities` does that)."""
    a = np.asarray(a)
    what = f"{classes} {what} in [0, 1] with a positive sum"
    check_shape(name, a, (classes,), what)
    _kind(name, a, "fiu", what)
    a = a.astype(np.float64, copy=False)
    # NaN fails both comparisons and inf the upper one: one bounds test covers finiteness too
    if not ((a >= 0.0) & (a <= 1.0)).all():
        bad = ~((a >= 0.0) & (a <= 1.0))
        at = _first(bad)
        value = a[(0,) + at] if a.shape[0] == 1 else a[at]
        kind = "a non-finite value (NaN or inf)" if not np.isfinite(value) else f"{float(value)!r}"
        raise ValueError(f"{name} holds {kind} at {at}; expected {what}")
    total = a.sum(axis=-1)
    if not (total > 0.0).all():
        rows = np.flatnonzero(~(total > 0.0)).tolist()
        where = "" if a.shape[0] == 1 else f" in slot(s) {rows}"
        raise ValueError(f"{name} sums to 0{where}; expected {what} (an all-zero vector predicts nothing)")
    return a


#: one entry of :func:`part_checks`: (key, name in messages, shape per slot, class count or None for real values)
PartCheck = tuple[str, str, tuple[int, ...], Optional[int]]


def part_checks(parts: Sequence[tuple[str, Any]], flat_layout: Sequence[tuple] | None = None) -> list[PartCheck]:
    """What :func:`check_parts` checks, from a task's :meth:`~srnn_envs.core.STGraphTask.action_parts` (Box:
    real values; MultiDiscrete: labels of one class count) and, for ``action_format="flat"``, its flat layout (a
    message then names the flat entries)."""
    at = {k: (a, b) for k, _, a, b, _ in flat_layout or ()}
    out: list[PartCheck] = []
    for key, space in parts:
        nvec = getattr(space, "nvec", None)
        out.append((key, entry_name(key, at.get(key)), tuple(space.shape), None if nvec is None else int(nvec.flat[0])))
    return out


def check_parts(action: Mapping[str, Any], checks: Sequence[PartCheck], flat: bool, what: str) -> None:
    """A Dict action (a flat one split by the core already, ``flat=True``: its keys are the layout's) entry by
    entry: the keys, then :func:`check_labels` or :func:`check_values`."""
    if not flat:
        check_keys(action, [c[0] for c in checks], what)
    for key, name, shape, classes in checks:
        if classes is None:
            check_values(name, action[key], shape)
        else:
            check_labels(name, action[key], shape, classes)
