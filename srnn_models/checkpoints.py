"""Run folders and checkpoints, the one format of every task: ``OUT/checkpoint.pt`` (the resumable last state),
``OUT/best.pt`` (the best validation weights) and ``OUT/metrics.jsonl`` (one JSON row per iteration), written
atomically; :func:`checkpoint_file` is the one rule of every loader (a run folder means its ``best.pt``), and
:func:`load_checkpoint` the one loader: ``weights_only=True``, so a file that holds code is refused, never run.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import warnings
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from .outputs import atomic_write

__all__ = ["BEST", "CHECKPOINT", "atomic_save", "checkpoint_file", "load_checkpoint", "read_metrics_log", "TornLogWarning"]

#: file names inside a run folder: the best validation weights, the resumable last state
BEST, CHECKPOINT = "best.pt", "checkpoint.pt"


def atomic_save(obj: Any, path: str | os.PathLike) -> None:
    """torch.save to a temporary file in the same folder, then rename: a crash never leaves a half checkpoint.
    A failed write (a full disk) removes the temporary file and raises :class:`~srnn_models.outputs.OutputError`
    naming ``path`` (:func:`~srnn_models.outputs.atomic_write`)."""
    atomic_write(path, lambda tmp: torch.save(obj, tmp), "the checkpoint")


def checkpoint_file(path: str | os.PathLike) -> Path:
    """The weights a user names: ``path`` itself when it is a file; for a run folder (the ``--out`` of ``srnn
    train``) its ``best.pt`` (the best validation weights) when it has one, else its ``checkpoint.pt`` (a run
    without validation)."""
    path = Path(path)
    if path.is_dir():
        return path / BEST if (path / BEST).is_file() else path / CHECKPOINT
    return path


def _safe_globals() -> list[Any]:
    """The non-tensor types a project checkpoint may hold besides plain containers and numbers: numpy arrays and
    scalars (normalisation statistics, a data generator's state). Nothing else is unpickled."""
    try:
        from numpy._core import multiarray  # numpy >= 2: the module its pickles name
    except ImportError:  # numpy 1.x
        from numpy.core import multiarray  # type: ignore[no-redef]

    dtypes = [type(np.dtype(t)) for t in ("float16", "float32", "float64", "int8", "int16", "int32", "int64",
                                          "uint8", "uint16", "uint32", "uint64", "bool")]
    return [multiarray._reconstruct, multiarray.scalar, np.ndarray, np.dtype, *dtypes]


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """The checkpoint dictionary of a file or a run folder (:func:`checkpoint_file`), on the CPU.

    Loaded with ``weights_only=True``: a file that holds code or objects other than tensors, containers, numbers,
    strings and numpy arrays is refused, never run. A file that is not a dictionary with ``model`` weights is a
    ValueError naming the file and what was expected."""
    path = checkpoint_file(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    try:
        with torch.serialization.safe_globals(_safe_globals()):
            ck = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        found = re.search(r"(unsupported GLOBAL [^\n]*?)(?: whose module| because|\.?\n|$)", str(err), re.IGNORECASE)
        if found is None:  # not a pickle torch can read at all (a text file, a torn write)
            raise ValueError(f"{path}: not a readable checkpoint (not a file torch.save wrote)") from None
        raise ValueError(f"{path}: not a srnn-gym checkpoint: it holds objects that are not weights, numbers or "
                         f"arrays, and is not unpickled ({found[1]})") from None
    except Exception as err:  # torch raises several kinds on a corrupt file
        raise ValueError(f"{path}: not a readable checkpoint ({err})") from None
    if not isinstance(ck, dict) or not isinstance(ck.get("model"), Mapping):
        what = type(ck).__name__ if not isinstance(ck, dict) else f"a dict with keys {sorted(map(str, ck))[:8]}"
        raise ValueError(f"{path}: not a srnn-gym checkpoint: expected a dict with 'model' weights (as `srnn train` "
                         f"writes), got {what}")
    return ck


class TornLogWarning(UserWarning):
    """A resume met a half-written last line in ``metrics.jsonl`` (a run stopped mid-write) and dropped it."""


def read_metrics_log(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of a ``metrics.jsonl`` (one JSON object per line, each with ``iteration``).

    A last line that is not a whole JSON object is what a run stopped mid-write leaves: it is dropped with a
    :class:`TornLogWarning` naming the file. Any other bad line raises :class:`ValueError` naming ``file:line``.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: cannot be read as the metrics log ({getattr(err, 'strerror', None) or err})") from None
    rows: list[dict[str, Any]] = []
    for n, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            ok = isinstance(row, dict) and isinstance(row.get("iteration"), int)
        except json.JSONDecodeError:
            row, ok = None, False
        if ok:
            rows.append(row)
        elif n == len(lines):
            warnings.warn(f"{path}:{n}: the last line is not a whole JSON log row (a run stopped while writing it); "
                          "dropped it", TornLogWarning, stacklevel=2)
        else:
            raise ValueError(f"{path}:{n}: not a JSON object with an integer 'iteration'; expected one JSON row per "
                             "line (only a torn last line is dropped on --resume)")
    return rows
