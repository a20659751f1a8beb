"""Forward+backward throughput: the vectorised StructuralRNN against a per-node loop, on the motion st-graph.

The graph is ``examples/graphs/h36m.json`` (5 nodes, 3 node types, 7 edge types, the feature sizes of the 54-dim
normalised Human3.6M data; ``tests/test_examples.py`` checks it equals ``srnn_envs.mocap.graph.mocap_graph`` of the
real statistics). Both implementations share one set of parameters:

* ``vectorised``: :class:`srnn_models.srnn.StructuralRNN` itself: every edgeRNN runs once over all (sample, node)
  pairs of all node types it feeds, every nodeRNN once over all nodes of its type, incident-edge sums by an
  index-based scatter-add over the graph's edge plan (``srnn_envs.stgraph.EdgePlan``, no dense incidence matrix);
* ``per-node``: ``tests/srnn_reference.py:per_node_forward``, the loop the original code ran: for each node and
  each edge type wired into it, the incident edges are summed one by one and the edgeRNN runs on that node alone,
  then the nodeRNN on that node alone.

One iteration = forward over (steps, batch) + a mean-squared loss + backward, on one intra-op thread. The first
iteration of each implementation (a 2-step warm-up) is not timed; the timed iterations alternate between the two
implementations. Wall time and process CPU time are both reported: on a shared machine the CPU time is the steadier
figure. Prints a table, then one JSON line (last): ``ratio`` is per-node / vectorised wall time, ``cpu_ratio`` the
same for CPU time.

    .venv/bin/python benchmarks/forward_throughput.py                      # the issue's setting (paper sizes)
    .venv/bin/python benchmarks/forward_throughput.py --size small --steps 25 --repeats 2   # a quick look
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

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # the per-node reference lives with the tests that check it

from srnn_reference import per_node_forward, random_batch  # noqa: E402

from _args import parse_dataclass_args  # noqa: E402

from srnn_envs.stgraph import STGraph  # noqa: E402
from srnn_models.sizes import SIZES, srnn_config  # noqa: E402
from srnn_models.srnn import StructuralRNN  # noqa: E402


@dataclass
class Args:
    graph: str = str(REPO / "examples" / "graphs" / "h36m.json")
    """the st-graph file (default: the motion graph)"""
    size: str = "paper"
    """layer sizes: the motion rows of srnn_models/sizes.py (paper: the paper's motion S-RNN; small; tiny)"""
    batch: int = 100
    """sequences per batch"""
    steps: int = 100
    """time steps per sequence"""
    repeats: int = 3
    """timed iterations per implementation (the table gives mean and min)"""
    threads: int = 1
    """torch intra-op threads"""
    seed: int = 0
    """seed of the parameters and the random batch"""


def parse_args(argv: list[str] | None = None) -> Args:
    args, _ = parse_dataclass_args(Args, __doc__.splitlines()[0], argv, choices={"size": list(SIZES)},
                                   positive=("batch", "steps", "repeats", "threads"))
    return args


def vectorised_forward(model: StructuralRNN, batch) -> dict[str, torch.Tensor]:
    return model(batch)[0]


def one_iteration(model: StructuralRNN, forward, batch) -> tuple[float, float]:
    """(wall seconds, process CPU seconds) for forward + loss + backward."""
    model.zero_grad(set_to_none=True)
    t0, c0 = time.perf_counter(), time.process_time()
    out = forward(model, batch)
    loss = sum((y**2).mean() for y in out.values())
    loss.backward()
    return time.perf_counter() - t0, time.process_time() - c0


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    # -- derived values
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    graph = STGraph.from_json(args.graph)
    model = StructuralRNN.from_stgraph(graph, srnn_config("mocap", args.size))
    rng = np.random.default_rng(args.seed)
    batch = random_batch(graph, args.steps, args.batch, rng)
    warm = random_batch(graph, 2, args.batch, rng)
    impls = {"vectorised": vectorised_forward, "per-node": per_node_forward}

    # -- the two implementations agree (same parameters)
    with torch.no_grad():
        a, b = vectorised_forward(model, warm), per_node_forward(model, warm)
    max_diff = max(float((a[k] - b[k]).abs().max()) for k in a)

    # -- timing: the two implementations alternate, so a machine whose load changes treats them alike
    wall: dict[str, list[float]] = {name: [] for name in impls}
    cpu: dict[str, list[float]] = {name: [] for name in impls}
    for name, fwd in impls.items():
        one_iteration(model, fwd, warm)  # warm-up: allocator, kernels
    for r in range(args.repeats):
        for name, fwd in impls.items():
            w, c = one_iteration(model, fwd, batch)
            wall[name].append(w)
            cpu[name].append(c)
            print(f"repeat {r + 1}/{args.repeats} {name}: {w:.2f} s wall, {c:.2f} s CPU", file=sys.stderr, flush=True)

    mean = {k: statistics.fmean(v) for k, v in wall.items()}
    cpu_mean = {k: statistics.fmean(v) for k, v in cpu.items()}
    ratio = mean["per-node"] / mean["vectorised"]
    cpu_ratio = cpu_mean["per-node"] / cpu_mean["vectorised"]
    work = args.batch * args.steps
    print(f"S-RNN forward+backward, graph {Path(args.graph).name}: {len(graph.nodes)} nodes, "
          f"{len(graph.node_types)} node types, {len(graph.edge_types)} edge types; size {args.size} "
          f"({model.num_parameters():,} parameters); batch {args.batch} x {args.steps} steps; "
          f"{args.threads} thread(s); {args.repeats} timed iteration(s) each; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPU(s), load average {os.getloadavg()[0]:.1f}")
    print(f"max |vectorised - per-node| output difference: {max_diff:.2e}")
    print()
    print(f"{'implementation':<15}{'wall s/iter':>12}{'min wall':>10}{'CPU s/iter':>12}{'node-steps/s':>14}"
          f"{'speed-up wall':>15}{'speed-up CPU':>14}")
    for name in impls:
        print(f"{name:<15}{mean[name]:>12.3f}{min(wall[name]):>10.3f}{cpu_mean[name]:>12.3f}"
              f"{work * len(graph.nodes) / mean[name]:>14.0f}{mean['per-node'] / mean[name]:>14.2f}x"
              f"{cpu_mean['per-node'] / cpu_mean[name]:>13.2f}x")
    print(json.dumps({
        "benchmark": "forward_throughput", "graph": Path(args.graph).name, "size": args.size,
        "parameters": model.num_parameters(), "batch": args.batch, "steps": args.steps, "repeats": args.repeats,
        "threads": args.threads, "vectorised_s": round(mean["vectorised"], 4), "per_node_s": round(mean["per-node"], 4),
        "vectorised_min_s": round(min(wall["vectorised"]), 4), "per_node_min_s": round(min(wall["per-node"]), 4),
        "vectorised_cpu_s": round(cpu_mean["vectorised"], 4), "per_node_cpu_s": round(cpu_mean["per-node"], 4),
        "ratio": round(ratio, 3), "cpu_ratio": round(cpu_ratio, 3), "max_abs_diff": max_diff,
        "load_average": round(os.getloadavg()[0], 2), "torch": torch.__version__,
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
