"""Where a model trains: :func:`resolve_device` (the one rule behind every ``--device``) and the bf16 autocast probe
behind ``--amp`` (:func:`check_amp`: refused before any work where the recurrent layers cannot run bf16)."""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["resolve_device", "bf16_autocast_problem", "check_amp"]


def resolve_device(name: str | torch.device = "auto") -> torch.device:
    """``auto`` -> CUDA when available, else CPU; ``cpu``; ``cuda`` / ``cuda:i`` (a ValueError when torch sees no
    CUDA device, naming what it sees). The one rule behind every ``--device``."""
    text = str(name).strip().lower()
    if text == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(text)
    except RuntimeError:
        raise ValueError(f"device {name!r}: expected auto, cpu or cuda[:index]") from None
    if dev.type not in ("cpu", "cuda"):
        raise ValueError(f"device {name!r}: expected auto, cpu or cuda[:index]")
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            why = "this torch build has no CUDA" if torch.version.cuda is None else "no CUDA device is visible"
            raise ValueError(f"device {name!r}: CUDA is not available ({why}, torch {torch.__version__}); "
                             "use --device cpu or --device auto")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(f"device {name!r}: only {torch.cuda.device_count()} CUDA device(s) are visible")
    return dev


_BF16_PROBES: dict[str, str | None] = {}


def bf16_autocast_problem(device: torch.device) -> str | None:
    """None when the recurrent layers run under bf16 autocast on ``device``, else why not (the error they raise).

    Found by running a tiny LSTM and GRU under autocast once per process, not by the CPU's name: on a CPU without
    bf16 instructions (AVX2 only) oneDNN cannot build the bf16 LSTM primitive."""
    key = str(device.type)
    if key not in _BF16_PROBES:
        problem = None
        try:
            x = torch.zeros(2, 1, 3, device=device)
            with torch.no_grad(), torch.autocast(device.type, dtype=torch.bfloat16):
                for layer in (nn.LSTM(3, 4), nn.GRU(3, 4)):
                    layer.to(device)(x)
        except RuntimeError as err:
            problem = str(err).strip().splitlines()[0]
        _BF16_PROBES[key] = problem
    return _BF16_PROBES[key]


def check_amp(device: torch.device) -> None:
    """A ValueError before any training when ``--amp`` (bf16 autocast) cannot run on ``device``."""
    problem = bf16_autocast_problem(device)
    if problem is not None:
        where = "this CPU has no bf16 support for recurrent layers" if device.type == "cpu" else f"on {device}"
        raise ValueError(f"--amp: bf16 autocast cannot run here ({where}: {problem}); train without --amp "
                         "(float32)")
