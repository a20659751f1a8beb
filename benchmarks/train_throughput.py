"""Training throughput of the motion predictors, beside the plain recurrent layers they are made of.

For S-RNN, S-RNN without edgeRNNs, ERD, LSTM-3LR and the residual GRU (:func:`srnn_models.baselines.build_model`,
sizes from :mod:`srnn_models.sizes`) on the motion st-graph (``examples/graphs/h36m.json``, the 54-dim Human3.6M
layout), one *iteration* is what the house :class:`~srnn_models.train.Trainer` does per step (``train_step``):
forward over a teacher-forced batch of ``--batch`` windows x ``--steps`` frames (the paper's recipe: 100 x 100), the
masked squared-error loss, backward, element-wise and L2 clipping, the optimiser step (SGD, momentum 0.9).

Beside every model the *recurrent floor* is timed in the same run, interleaved with it: every recurrent layer call
the model makes in one forward (captured by hooks: its kind, input shape (T, B', F) and width) replayed as a plain
``torch.nn.LSTM`` (``nn.GRU`` for the GRU, ``nn.RNN`` for tanh RNNs) of the same shapes, forward + backward. The
floor is what the model cannot beat while it runs those layers through torch; ``floor share`` = floor time / model
time says how much of an iteration is the recurrent layers themselves, the rest being the model's own work (the
fully connected layers, gathers and scatter sums of the st-graph, the loss, clipping and the optimiser).

GFLOP/s: multiply-adds of the recurrent and fully connected layers counted from the captured shapes (an LSTM of
width H on input F: 2 * 4H(F + H) per sample-step; a Linear: 2 * in * out per row), forward x 3 for forward +
backward, divided by the process CPU time (one intra-op thread by default, so CPU time is the time the work ran;
on a shared machine it is the steadier figure; the wall-time figures are in the JSON line too). ``floor share`` is
on CPU time as well. Prints a table, then one JSON line (last).

    .venv/bin/python benchmarks/train_throughput.py                        # paper (1 iteration) and small (3)
    .venv/bin/python benchmarks/train_throughput.py --sizes small --repeats-small 2 --steps 50   # a quick look
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # random_batch lives with the tests that check the model on it

from srnn_reference import random_batch  # noqa: E402

from _args import parse_dataclass_args  # noqa: E402

from srnn_envs.stgraph import STGraph  # noqa: E402
from srnn_models.baselines import build_model  # noqa: E402
from srnn_models.train import TrainConfig, Trainer  # noqa: E402

MODELS = ("srnn", "srnn-noedge", "erd", "lstm3lr", "rgru")
_GATES = {nn.LSTM: 4, nn.GRU: 3, nn.RNN: 1}


@dataclass
class Args:
    graph: str = str(REPO / "examples" / "graphs" / "h36m.json")
    """the st-graph file (default: the motion graph)"""
    sizes: str = "paper,small"
    """comma-separated sizes of srnn_models/sizes.py"""
    models: str = ",".join(MODELS)
    """comma-separated models"""
    batch: int = 100
    """windows per batch (the paper's 100)"""
    steps: int = 100
    """frames per window (the paper's 100)"""
    repeats_paper: int = 1
    """timed iterations per model at paper size (one takes tens of seconds on a CPU)"""
    repeats_small: int = 3
    """timed iterations per model at the other sizes"""
    threads: int = 1
    """torch intra-op threads"""
    seed: int = 0
    """seed of the parameters and the random batch"""


def parse_args(argv: list[str] | None = None) -> Args:
    args, p = parse_dataclass_args(Args, __doc__.splitlines()[0], argv,
                                   positive=("batch", "steps", "repeats_paper", "repeats_small", "threads"))
    bad = [m for m in args.models.split(",") if m not in MODELS]
    if bad:
        p.error(f"--models: unknown {bad}; choose from {list(MODELS)}")
    return args


def capture_layers(model: nn.Module, batch) -> tuple[list[tuple[type, int, tuple[int, ...]]], float]:
    """The recurrent calls of one forward (kind, width, input shape) and the forward multiply-add FLOPs of the
    recurrent and Linear layers."""
    calls: list[tuple[type, int, tuple[int, ...]]] = []
    flops = [0.0]

    def rec_hook(mod, inp, out):
        x = inp[0]
        T, B, F = x.shape
        H = mod.hidden_size
        calls.append((type(mod), H, (T, B, F)))
        flops[0] += 2.0 * _GATES[type(mod)] * H * (F + H) * T * B

    def lin_hook(mod, inp, out):
        flops[0] += 2.0 * mod.in_features * mod.out_features * inp[0].numel() / inp[0].shape[-1]

    hooks = []
    for m in model.modules():
        if type(m) in _GATES:
            hooks.append(m.register_forward_hook(rec_hook))
        elif isinstance(m, nn.Linear):
            hooks.append(m.register_forward_hook(lin_hook))
    with torch.no_grad():
        model(batch)
    for h in hooks:
        h.remove()
    return calls, flops[0]


class RecurrentFloor:
    """The captured recurrent calls replayed by plain torch modules of the same shapes (forward + backward)."""

    def __init__(self, calls: list[tuple[type, int, tuple[int, ...]]]) -> None:
        self.parts = []
        for kind, H, (T, B, F) in calls:
            mod = kind(F, H) if kind is not nn.RNN else nn.RNN(F, H, nonlinearity="tanh")
            self.parts.append((mod, torch.randn(T, B, F)))

    def __call__(self) -> None:
        for mod, x in self.parts:
            mod.zero_grad(set_to_none=True)
            y, _ = mod(x)
            y.square().mean().backward()


def timed(fn) -> tuple[float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    graph = STGraph.from_json(args.graph)
    rng = np.random.default_rng(args.seed)
    data = random_batch(graph, args.steps, args.batch, rng)
    data["targets"] = {t.name: torch.randn_like(data["nodes"][t.name]) for t in graph.node_types if t.output_size}
    warm = random_batch(graph, 2, args.batch, rng)
    warm["targets"] = {k: v[:2] for k, v in data["targets"].items()}
    rows = []
    for size in args.sizes.split(","):
        repeats = args.repeats_paper if size == "paper" else args.repeats_small
        for name in args.models.split(","):
            torch.manual_seed(args.seed)
            model = build_model(name, graph, size)
            cfg = TrainConfig(iterations=1, batch_size=args.batch, optimizer="sgd", lr=1e-5, bptt=0, progress=False,
                              device="cpu")
            trainer = Trainer(model, cfg, lambda r, n: data)
            calls, fwd_flops = capture_layers(model, {k: v for k, v in data.items() if k != "targets"})
            floor = RecurrentFloor(calls)
            rec_flops = sum(2.0 * _GATES[k] * H * (F + H) * T * B for k, H, (T, B, F) in calls)
            trainer.train_step(warm)  # warm-up: allocator, kernels
            floor()
            wall = {"model": [], "floor": []}
            cpu = {"model": [], "floor": []}
            for r in range(repeats):  # interleaved: a machine whose load changes treats both alike
                for part, fn in (("model", lambda: trainer.train_step(data)), ("floor", floor)):
                    w, c = timed(fn)
                    wall[part].append(w)
                    cpu[part].append(c)
                print(f"{size} {name} {r + 1}/{repeats}: model {wall['model'][-1]:.2f} s, recurrent floor "
                      f"{wall['floor'][-1]:.2f} s", file=sys.stderr, flush=True)
            m, f = statistics.fmean(wall["model"]), statistics.fmean(wall["floor"])
            mc, fc = statistics.fmean(cpu["model"]), statistics.fmean(cpu["floor"])
            rows.append({
                "model": name, "size": size, "parameters": sum(p.numel() for p in model.parameters()),
                "repeats": repeats, "iteration_s": round(m, 4), "iteration_cpu_s": round(mc, 4),
                "iterations_per_cpu_s": round(1.0 / mc, 4), "frames_per_cpu_s": round(args.batch * args.steps / mc, 1),
                "iterations_per_s": round(1.0 / m, 4), "frames_per_s": round(args.batch * args.steps / m, 1),
                "gflops_per_iteration": round(3 * fwd_flops / 1e9, 3), "gflop_per_cpu_s": round(3 * fwd_flops / mc / 1e9, 3),
                "gflop_per_s": round(3 * fwd_flops / m / 1e9, 3),
                "floor_s": round(f, 4), "floor_cpu_s": round(fc, 4),
                "floor_gflop_per_cpu_s": round(3 * rec_flops / fc / 1e9, 3), "floor_share": round(fc / mc, 4),
                "floor_share_wall": round(f / m, 4),
                "recurrent_calls": len(calls),
            })
    print(f"training throughput, graph {Path(args.graph).name}; batch {args.batch} x {args.steps} frames, "
          f"teacher forced, SGD; {args.threads} thread(s); {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPU(s), load average {os.getloadavg()[0]:.1f}")
    print()
    head = (f"{'model':<12}{'size':<7}{'params':>10}{'wall s':>8}{'CPU s':>8}{'it/CPU-s':>9}{'frames/CPU-s':>13}"
            f"{'GFLOP/CPU-s':>12}{'floor CPU s':>12}{'floor GFLOP/CPU-s':>18}{'floor share':>12}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['model']:<12}{r['size']:<7}{r['parameters']:>10,}{r['iteration_s']:>8.2f}{r['iteration_cpu_s']:>8.2f}"
              f"{r['iterations_per_cpu_s']:>9.3f}{r['frames_per_cpu_s']:>13.0f}{r['gflop_per_cpu_s']:>12.2f}"
              f"{r['floor_cpu_s']:>12.3f}{r['floor_gflop_per_cpu_s']:>18.2f}{100 * r['floor_share']:>11.0f}%")
    print(json.dumps({"benchmark": "train_throughput", "graph": Path(args.graph).name, "batch": args.batch,
                      "steps": args.steps, "threads": args.threads, "results": rows,
                      "load_average": round(os.getloadavg()[0], 2), "torch": torch.__version__}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
