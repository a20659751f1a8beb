"""The compiled one-slot step of ``srnn/GraphSequence-v0`` (numba), bit for bit the batched path.

:meth:`~srnn_envs.graph.env.GraphSequenceTask.step_one` scores a single env's action, advances the closed loop and
gathers the next observation in one compiled call (:func:`step_one`) instead of some twenty small numpy calls.
"The same" is checked bit for bit against the batched path (``tests/test_single_step.py``), which fixes every
operation and its order:

* a regression type's score is the default reward's: the float32 differences ``a - y``, squared (``d * d``, what
  ``np.square`` computes), summed in numpy's pairwise order (:func:`pairwise_sum`: numpy's ``pairwise_sum`` of a
  contiguous float32 reduction: below 8 entries a running sum from -0.0, up to 128 eight running sums joined as
  ``((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))`` and the rest added in turn, beyond that the two halves,
  the first a multiple of 8, summed apart and added), float32 throughout, then divided by the float32 count;
* a classification type's score is its number of correct labels;
* the reward starts at 0.0 (float64) and takes each score in the reward's order (minus each mean squared error,
  plus each count);
* the closed loop's advance is :meth:`~srnn_envs.episodes.ClosedLoop.advance` of one slot (the current half becomes
  the previous one; the next one the sequence's row, the fed types' columns the action once past the seed frames),
  the next observation's gather that of :meth:`~srnn_envs.core.EpisodeTables.loop_observation`.

Nothing changes before every part passed the checks of the batched path (finite regression entries, labels in
range): a part that does not is reported and the caller takes the batched path, which words the error.

Where this machine's numpy sums otherwise (:func:`kernel_matches_numpy`, one probe per process), the env takes its
numpy step instead. The kernel is compiled on first use and cached on disk (``cache=True``), as
:mod:`srnn_envs.mocap.kernel`'s.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..compiled import compiled_enabled, numpy_path_note

__all__ = ["pairwise_sum", "step_one", "compiled_step", "kernel_matches_numpy"]

_JIT = dict(nogil=True, cache=True, error_model="numpy")  # IEEE division, as numpy


@njit(**_JIT)
def _block_sum(a, lo, n):
    """numpy's pairwise sum of at most 128 float32 entries ``a[lo : lo + n]``: its leaves (module docstring)."""
    if n < 8:
        res = np.float32(-0.0)
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    stop = n - n % 8
    while i < stop:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(**_JIT)
def pairwise_sum(a, lo, n):
    """The float32 sum of ``a[lo : lo + n]`` (1-D float32) in numpy's pairwise order (module docstring): beyond
    128 entries numpy's recursion (the first half a multiple of 8), walked with an explicit stack (a recursive
    function does not survive numba's disk cache)."""
    if n <= 128:
        return _block_sum(a, lo, n)
    los, ns = np.empty(128, np.int64), np.empty(128, np.int64)
    split = np.zeros(128, np.bool_)  # whether the range's two halves are pending (then summed on the value stack)
    values = np.empty(128, np.float32)
    los[0], ns[0], split[0] = lo, n, False
    top, nv = 1, 0
    while top:
        k = top - 1
        m = ns[k]
        if m <= 128:
            values[nv] = _block_sum(a, los[k], m)
            nv += 1
            top -= 1
        elif split[k]:  # both halves summed: first + second
            values[nv - 2] = values[nv - 2] + values[nv - 1]
            nv -= 1
            top -= 1
        else:
            n2 = m // 2
            n2 -= n2 % 8
            split[k] = True
            los[top], ns[top], split[top] = los[k] + n2, m - n2, False  # the second half, summed after
            los[top + 1], ns[top + 1], split[top + 1] = los[k], n2, False  # the first half, summed first
            top += 2
    return values[0]


@njit(**_JIT)
def step_one(values, labels, ints, floats, loop, rows, block, shown, nxt, closed):
    """One slot's step; returns ``(code, reward)``.

    ``values``: per regression type its (N, F) float32 action part (C-contiguous), then as many targets in the same
    order; ``labels``: per classification type its (N,) int64 labels, then their targets (each tuple padded with
    two unused entries when there are none). ``ints`` (int64): ``[V, L, G, order (V + L: the reward's order, k >=
    0 regression type k, -1 - j classification type j), classes (L), fed starts (V: the type's first column in the
    buffer, -1 not fed), gather (G), correct (L, out)]``; ``floats`` (float32): ``[count (V),
    mse (V, out), scratch (at least the largest N * F)]``. The closed loop: ``loop`` the (1, 2D) [previous |
    current] buffer of the slot, ``rows`` the sequence rows, ``nxt`` the next step's row (-1: none, every column is
    fed), ``closed`` whether the fed types show the action, ``block`` the episode copy's (rows, G) block of gathered
    features and ``shown`` the row the next observation's gather goes to (-1: none).

    ``code``: 0 the step was taken; 1 + k regression part k holds a non-finite entry; -1 - j classification part j
    holds a label out of range (then nothing was changed but the outputs and the scratch)."""
    # (a C-contiguous part's reshape(-1) is a view; numba's ravel() copies it)
    V, L, G = ints[0], ints[1], ints[2]
    o_order, o_classes = 3, 3 + V + L
    o_fed = o_classes + L
    o_gather = o_fed + V
    o_correct = o_gather + G
    buf = loop[0]
    for k in range(V):
        a = values[k].reshape(-1)
        for i in range(a.size):
            if not np.isfinite(a[i]):
                return 1 + k, 0.0
    for j in range(L):
        a = labels[j]
        c = ints[o_classes + j]
        for i in range(a.size):
            if a[i] < 0 or a[i] >= c:
                return -1 - j, 0.0
    o_scratch = 2 * V
    for k in range(V):
        a = values[k].reshape(-1)
        y = values[V + k].reshape(-1)
        n = a.size
        for i in range(n):
            d = a[i] - y[i]
            floats[o_scratch + i] = d * d
        floats[V + k] = pairwise_sum(floats, o_scratch, n) / floats[k]
    for j in range(L):
        a = labels[j]
        y = labels[L + j]
        hits = 0
        for i in range(a.size):
            if a[i] == y[i]:
                hits += 1
        ints[o_correct + j] = hits
    reward = 0.0
    for m in range(V + L):
        o = ints[o_order + m]
        if o >= 0:
            reward -= np.float64(floats[V + o])
        else:
            reward += np.float64(ints[o_correct - 1 - o])
    D = buf.size // 2
    for i in range(D):
        buf[i] = buf[D + i]
    if nxt >= 0:
        for i in range(D):
            buf[D + i] = rows[nxt, i]
    if closed:
        for k in range(V):
            s = ints[o_fed + k]
            if s < 0:
                continue
            a = values[k].reshape(-1)
            for i in range(a.size):
                buf[s + i] = a[i]
    if shown >= 0:
        out = block[shown]
        for i in range(G):
            out[i] = buf[ints[o_gather + i]]
    return 0, reward


#: compiled_step's entries, per key (the env reads it directly: a dict lookup is cheaper than a call)
ENTRIES: dict = {}


def compiled_step(key, args):
    """:func:`step_one`'s compiled entry for arguments of the types of ``args`` (compiled, or loaded from numba's
    disk cache, for their types; nothing is run here), kept in :data:`ENTRIES` per ``key``: the caller's name for
    the types of every argument.

    The entry is the compiled function's own wrapper (``overloads[types].entry_point``), which unboxes its
    arguments without the dispatcher's type resolution: it trusts them to have
    the types it was compiled for, so the caller hands it only arguments it checked (dtype, number of dimensions,
    C-contiguous, aligned, writeable) against ``key``. Where numba keeps no such entry the dispatcher itself is
    returned."""
    entry = ENTRIES.get(key)
    if entry is None:
        try:
            types = tuple(map(step_one.typeof_pyval, args))
            step_one.compile(types)  # compiled, or loaded from the disk cache; not run
            entry = step_one.overloads[types].entry_point
        except (AttributeError, KeyError, TypeError):  # another numba's internals: the dispatcher, as it is
            entry = step_one
        ENTRIES[key] = entry
    return entry


_MATCHES: list[bool] = []  # kernel_matches_numpy's answer, once per process


def kernel_matches_numpy() -> bool:
    """Whether :func:`pairwise_sum` gives numpy's float32 sums on this machine (probed once per process: squares
    of random float32 numbers of many magnitudes, 1 to 600 entries, against ``np.add.reduce``); False where
    ``$SRNN_COMPILED`` switches the compiled paths off (:mod:`srnn_envs.compiled`)."""
    if not compiled_enabled():
        return False
    if not _MATCHES:
        rng = np.random.default_rng(0)
        ok = True
        for n in list(range(1, 140)) + [200, 255, 256, 257, 300, 513, 600]:
            a = np.square((rng.normal(size=n) * 10.0 ** rng.integers(-6, 7)).astype(np.float32))
            if np.float32(pairwise_sum(a, 0, n)).tobytes() != np.add.reduce(a, None).tobytes():
                ok = False
                break
        _MATCHES.append(ok)
        if not ok:
            numpy_path_note("srnn/GraphSequence-v0", "its float32 sums differ from numpy's pairwise order here")
    return _MATCHES[0]
