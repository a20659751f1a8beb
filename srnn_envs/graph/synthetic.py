"""The embedded default source of the graph task: the example folder shipped in the package, and the generator
that wrote it (``examples/make_graph_example.py`` calls :func:`write_example`).

The example, ``oscillators``: a ring of four coupled masses pushed by a driver, watched by a monitor.

- node type ``mass`` (regression, 2 features: position, velocity), nodes ``m0`` .. ``m3`` on a ring: each mass is a
  damped oscillator with its own frequency, pulled by springs towards its two ring neighbours and towards the
  driver;
- node type ``driver`` (regression, 2 features: position, velocity), node ``d``: a sinusoid of its own amplitude,
  frequency and phase per sequence, that no mass influences;
- node type ``monitor`` (3 classes, 1 feature that is pure noise), node ``w``: its label says whether the masses'
  mean position is below ``-threshold`` (0), within (1) or above ``threshold`` (2);
- spatial edges mass-mass (the ring), driver-mass and mass-monitor; a temporal self edge on every node; every edge
  feature is the concatenation default.

A mass's next state depends on its neighbours' and the driver's positions, and the monitor's label on every mass, so
the spatial edges carry the information a predictor needs; frequencies and coupling vary per sequence, so the seed
frames must be read to forecast. Observations carry small Gaussian noise.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Mapping

import numpy as np

__all__ = ["EXAMPLE_NAME", "EXAMPLE_DIR", "example_graph_spec", "generate_oscillators", "write_npz", "write_example"]

EXAMPLE_NAME = "oscillators"
#: the example folder shipped with the package: ``gymnasium.make("srnn/GraphSequence-v0")`` plays it
EXAMPLE_DIR = Path(__file__).resolve().parent / "examples" / EXAMPLE_NAME

MASSES = ("m0", "m1", "m2", "m3")
DT = 0.3  # integration step: a mass's period is about 20 steps
THRESHOLD = 0.25  # of the masses' mean position, for the monitor's label


def example_graph_spec() -> dict:
    """The example's graph.json as a dictionary."""
    ring = [[MASSES[i], MASSES[(i + 1) % len(MASSES)]] for i in range(len(MASSES))]
    return {
        "node_types": {
            "mass": {"features": 2, "output": 2},
            "driver": {"features": 2, "output": 2},
            "monitor": {"features": 1, "output": {"classes": 3}},
        },
        "nodes": {**{m: "mass" for m in MASSES}, "d": "driver", "w": "monitor"},
        "spatial_edges": ring + [["d", m] for m in MASSES] + [[m, "w"] for m in MASSES],
        "temporal_edges": [[n, n] for n in (*MASSES, "d", "w")],
    }


def generate_oscillators(rng: np.random.Generator, length: int, noise: float = 0.01) -> dict[str, np.ndarray]:
    """One sequence of ``length`` frames as the arrays of a sequence file (``node:<name>``, ``label:w``)."""
    n = len(MASSES)
    omega = rng.uniform(0.8, 1.4, size=n)  # own frequencies
    k = rng.uniform(0.3, 0.8)  # ring spring
    c = rng.uniform(0.3, 0.7)  # pull towards the driver
    gamma = 0.05
    amp, big_omega, phase = rng.uniform(0.5, 1.5), rng.uniform(0.3, 0.6), rng.uniform(0, 2 * np.pi)
    p, v = rng.normal(0, 0.7, size=n), rng.normal(0, 0.7, size=n)
    pos = np.zeros((length, n))
    vel = np.zeros((length, n))
    drv = np.zeros((length, 2))
    for t in range(length):
        tau = t * DT
        pd = amp * np.sin(big_omega * tau + phase)
        drv[t] = pd, amp * big_omega * np.cos(big_omega * tau + phase)
        pos[t], vel[t] = p, v
        a = -(omega**2) * p + k * (np.roll(p, 1) + np.roll(p, -1) - 2 * p) + c * (pd - p) - gamma * v
        v = v + DT * a  # semi-implicit Euler: stable for oscillators
        p = p + DT * v
    mean = pos.mean(axis=1)
    label = np.where(mean < -THRESHOLD, 0, np.where(mean > THRESHOLD, 2, 1)).astype(np.int64)
    out: dict[str, np.ndarray] = {}
    for i, m in enumerate(MASSES):
        x = np.stack([pos[:, i], vel[:, i]], axis=1)
        out[f"node:{m}"] = (x + noise * rng.normal(size=x.shape)).astype(np.float32)
    out["node:d"] = (drv + noise * rng.normal(size=drv.shape)).astype(np.float32)
    out["node:w"] = rng.normal(size=(length, 1)).astype(np.float32)
    out["label:w"] = label
    return out


def write_npz(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> None:
    """``np.savez_compressed`` with fixed zip timestamps, so the same arrays give the same bytes (a reproducible
    example folder); ``np.load`` reads it like any .npz."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key, a in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            with zf.open(info, "w") as fh:
                np.lib.format.write_array(fh, np.ascontiguousarray(a), allow_pickle=False)


def write_example(out: str | os.PathLike, sequences: int = 60, length: int = 60, seed: int = 0,
                  splits: tuple[int, int, int] | None = (40, 8, 12)) -> Path:
    """Write the oscillators folder: ``graph.json``, ``sequences/seq-NNN.npz`` and, unless ``splits`` is None,
    ``splits.json`` with (train, val, test) counts of sequences in name order. Deterministic given ``seed``."""
    out = Path(out)
    if splits is not None and sum(splits) != sequences:
        raise ValueError(f"splits {splits} do not add up to sequences={sequences}")
    seq_dir = out / "sequences"
    seq_dir.mkdir(parents=True, exist_ok=True)
    for old in seq_dir.glob("*.npz"):
        old.unlink()
    (out / "graph.json").write_text(json.dumps(example_graph_spec(), indent=2) + "\n", encoding="utf-8")
    rng = np.random.default_rng(seed)
    names = [f"seq-{i:03d}" for i in range(sequences)]
    for name in names:
        write_npz(seq_dir / f"{name}.npz", generate_oscillators(rng, length))
    if splits is not None:
        a, b, _ = splits
        spec = {"train": names[:a], "val": names[a : a + b], "test": names[a + b :]}
        (out / "splits.json").write_text(json.dumps(spec, indent=1) + "\n", encoding="utf-8")
    elif (out / "splits.json").exists():
        (out / "splits.json").unlink()
    return out
