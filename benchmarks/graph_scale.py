"""Memory and S-RNN time against graph size: peak RSS of building an st-graph and its S-RNN, forward and step time.

The graphs are synthetic and banded: ``n`` nodes alternating between node type ``a`` (6 features) and ``b`` (4
features), node i joined by a spatial edge to nodes i+1 .. i+band, a temporal self edge on every node; 5 edge types
(a-a, a-b, b-b, a/temporal, b/temporal). With the default band of 100, n = 2000 gives 194,950 spatial edges, the
case of the issue "One road for every task" (the dense incidence matrices of the old model took 1.1 GB there).

Every size runs in a fresh Python subprocess, so peak RSS figures do not mix: the child imports torch and the
library (the *floor*: the interpreter, numpy and torch), reads the graph file with ``STGraph.from_json`` and builds
``StructuralRNN`` (the work ``srnn architecture GRAPH.json`` does) and reports its peak RSS (``ru_maxrss``) after
each stage. A 3-node graph is the first size: its build peak is the baseline the others are compared with
(``over_floor_mb`` = build peak - the 3-node build peak, measured in the same run). Then, on a random batch of
``--batch`` sequences of ``--steps`` steps (all nodes present; ``batch_mb`` is the peak once it exists), it times
``forward`` (no gradient) and ``step`` (one step, the env loop) and reports the peak after them (``run_mb``). Times are the minimum over ``--repeats`` after one
warm-up, on ``--threads`` intra-op threads; ``node_step_us`` is forward time per (node x sample x step).

``--pythonpath DIR`` runs the children on another checkout's code; ``--baseline DIR`` runs every size on a second
checkout too (e.g. ``/work/main``, the code before a change), interleaved with the first size by size, and prints
code / baseline ratios. The child uses only API that has existed since the first release (``STGraph.from_json``,
``StructuralRNN.from_stgraph``, ``forward``, ``step``).

    .venv/bin/python benchmarks/graph_scale.py                               # 3, 10, 100, 500, 2000 nodes
    .venv/bin/python benchmarks/graph_scale.py --nodes 3,100 --repeats 1     # a quick look
    .venv/bin/python benchmarks/graph_scale.py --baseline ../main             # against the code before a change
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _args import parse_dataclass_args  # noqa: E402

SIZES = ("default", "tiny")  # SRNNConfig() (what `srnn architecture` builds) or srnn_config("graph", "tiny")


@dataclass
class Args:
    nodes: str = "3,10,100,500,2000"
    """comma-separated node counts, one graph each (the first is the floor the others are compared with)"""
    band: int = 100
    """each node is joined to the next `band` nodes (2000 nodes, band 100: 194,950 spatial edges)"""
    size: str = "default"
    """layer sizes: default (SRNNConfig(): lstm:128 edgeRNNs, lstm:256 nodeRNNs, as `srnn architecture`) or tiny"""
    batch: int = 4
    """sequences per batch for the timing"""
    steps: int = 8
    """time steps of the timed forward (step() is timed over the same steps, one at a time)"""
    repeats: int = 3
    """timed repeats per size (the minimum is reported), after one warm-up"""
    threads: int = 1
    """torch intra-op threads"""
    seed: int = 0
    """seed of the parameters and the random batch"""
    pythonpath: str = ""
    """run the children on the code in this folder (default: this checkout)"""
    baseline: str = ""
    """also run every size on the code in this folder (e.g. /work/main, the code before a change), alternating
    with --pythonpath size by size, and print the ratios"""
    child: str = ""
    """(internal) measure one graph file and print a JSON line"""


def parse_args(argv: list[str] | None = None) -> Args:
    args, p = parse_dataclass_args(Args, __doc__.splitlines()[0], argv, choices={"size": list(SIZES)},
                                   positive=("band", "batch", "steps", "repeats", "threads"))
    try:
        counts = [int(x) for x in args.nodes.split(",")]
    except ValueError:
        p.error(f"--nodes must be comma-separated integers, got {args.nodes!r}")
    if any(n < 2 for n in counts):
        p.error(f"--nodes: every graph needs at least 2 nodes, got {args.nodes!r}")
    return args


def banded_graph(n: int, band: int) -> dict:
    """The graph-file dictionary of the banded two-type graph (see the module docstring)."""
    names = [f"n{i}" for i in range(n)]
    return {
        "node_types": {"a": {"features": 6, "output": 6}, "b": {"features": 4, "output": 4}},
        "nodes": {x: "ab"[i % 2] for i, x in enumerate(names)},
        "spatial_edges": [[names[i], names[j]] for i in range(n) for j in range(i + 1, min(n, i + band + 1))],
        "temporal_edges": [[x, x] for x in names],
    }


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def child(args: Args) -> int:
    """Measure one graph file (run in a fresh process); prints one JSON line."""
    import numpy as np
    import torch

    from srnn_envs.stgraph import STGraph
    from srnn_models.sizes import srnn_config
    from srnn_models.srnn import SRNNConfig, StructuralRNN

    torch.set_num_threads(args.threads)
    floor = _peak_mb()
    t0 = time.perf_counter()
    graph = STGraph.from_json(args.child)
    graph_mb = _peak_mb()
    torch.manual_seed(args.seed)
    model = StructuralRNN.from_stgraph(graph, SRNNConfig() if args.size == "default" else srnn_config("graph", "tiny")).eval()
    build_s = time.perf_counter() - t0
    build_mb = _peak_mb()

    # -- a random batch, every node and edge present
    rng = np.random.default_rng(args.seed)
    T, B = args.steps, args.batch
    counts = {t.name: len(graph.nodes_of_type(t.name)) for t in graph.node_types}
    edge_counts = {e.name: len(graph.edges_of_type(e.name)) for e in graph.edge_types}

    def normal(*shape: int) -> torch.Tensor:
        return torch.from_numpy(rng.standard_normal(shape, dtype=np.float32))  # no float64 copy of the batch

    batch = {
        "nodes": {t.name: normal(T, B, counts[t.name], t.features) for t in graph.node_types},
        "edges": {e.name: normal(T, B, edge_counts[e.name], e.features) for e in graph.edge_types},
        "node_mask": {t: torch.ones(B, n, dtype=torch.bool) for t, n in counts.items()},
        "edge_mask": {e: torch.ones(B, n, dtype=torch.bool) for e, n in edge_counts.items()},
    }
    batch_mb = _peak_mb()

    def forward() -> None:
        model(batch)

    def steps() -> None:
        state = None
        for t in range(T):
            _, state = model.step({"nodes": {k: v[t] for k, v in batch["nodes"].items()},
                                   "edges": {k: v[t] for k, v in batch["edges"].items()},
                                   "node_mask": batch["node_mask"], "edge_mask": batch["edge_mask"]}, state)

    times: dict[str, list[float]] = {"forward": [], "step": []}
    with torch.no_grad():
        forward(), steps()  # warm-up
        for _ in range(args.repeats):
            for name, fn in (("forward", forward), ("step", steps)):
                t1 = time.perf_counter()
                fn()
                times[name].append(time.perf_counter() - t1)
    fwd, stp = min(times["forward"]), min(times["step"]) / T
    print(json.dumps({
        "nodes": len(graph.nodes), "spatial_edges": len(graph.spatial_edges), "temporal_edges": len(graph.temporal_edges),
        "edge_types": len(graph.edge_types), "parameters": model.num_parameters(),
        "floor_mb": round(floor, 1), "graph_mb": round(graph_mb, 1), "build_mb": round(build_mb, 1),
        "batch_mb": round(batch_mb, 1), "run_mb": round(_peak_mb(), 1), "build_s": round(build_s, 3),
        "forward_ms": round(1e3 * fwd, 3), "step_ms": round(1e3 * stp, 3),
        "node_step_us": round(1e6 * fwd / (len(graph.nodes) * B * T), 4),
    }))
    return 0


def run_child(path: Path, code: str, args: Args) -> dict:
    """One size on the code in folder ``code``, in a fresh process."""
    env = dict(os.environ, PYTHONPATH=code, OPENBLAS_NUM_THREADS=str(args.threads))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(path), "--size", args.size, "--batch",
           str(args.batch), "--steps", str(args.steps), "--repeats", str(args.repeats), "--threads", str(args.threads),
           "--seed", str(args.seed)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        print(proc.stderr, file=sys.stderr)
        raise SystemExit(f"graph_scale: the child for {path.name} on {code} failed (exit {proc.returncode})")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def print_table(title: str, rows: list[dict]) -> None:
    print(title)
    print(f"{'nodes':>6}{'spatial edges':>14}{'params':>10}{'import MB':>11}{'graph MB':>10}{'build MB':>10}"
          f"{'over floor':>12}{'batch MB':>10}{'run MB':>9}{'build s':>9}{'forward ms':>12}{'step ms':>9}"
          f"{'us/node-step':>14}")
    for r in rows:
        print(f"{r['nodes']:>6}{r['spatial_edges']:>14,}{r['parameters']:>10,}{r['floor_mb']:>11.0f}"
              f"{r['graph_mb']:>10.0f}{r['build_mb']:>10.0f}{r['over_floor_mb']:>12.0f}{r['batch_mb']:>10.0f}"
              f"{r['run_mb']:>9.0f}{r['build_s']:>9.2f}{r['forward_ms']:>12.1f}{r['step_ms']:>9.1f}"
              f"{r['node_step_us']:>14.3f}")
    print()


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.child:
        return child(args)
    # -- derived values
    counts = [int(x) for x in args.nodes.split(",")]
    codes = {"code": args.pythonpath or str(REPO)}
    if args.baseline:
        codes["baseline"] = args.baseline

    # -- one fresh process per graph and code; the codes alternate size by size, so load changes hit both alike
    rows: dict[str, list[dict]] = {k: [] for k in codes}
    with tempfile.TemporaryDirectory() as tmp:
        for n in counts:
            path = Path(tmp) / f"banded_{n}.json"
            path.write_text(json.dumps(banded_graph(n, args.band)))
            for key, code in codes.items():
                row = run_child(path, code, args)
                rows[key].append(row)
                print(f"{key}: {n} nodes: build peak {row['build_mb']:.0f} MB, forward {row['forward_ms']:.1f} ms",
                      file=sys.stderr, flush=True)
    for key in rows:
        floor = rows[key][0]["build_mb"]
        for row in rows[key]:
            row["over_floor_mb"] = round(row["build_mb"] - floor, 1)

    print(f"S-RNN build memory and time, banded graphs (band {args.band}, 2 node types), size {args.size}; batch "
          f"{args.batch} x {args.steps} steps; {args.threads} thread(s); min of {args.repeats}; "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPU(s), load average "
          f"{os.getloadavg()[0]:.1f}")
    print()
    for key, code in codes.items():
        print_table(f"{key}: {code}", rows[key])
    ratios = []
    if args.baseline:
        print(f"{'nodes':>6}{'build MB code/baseline':>24}{'forward code/baseline':>23}{'step code/baseline':>20}")
        for c, b in zip(rows["code"], rows["baseline"]):
            ratios.append({"nodes": c["nodes"], "build_mb": round(c["build_mb"] / b["build_mb"], 3),
                           "forward": round(c["forward_ms"] / b["forward_ms"], 3),
                           "step": round(c["step_ms"] / b["step_ms"], 3)})
            r = ratios[-1]
            print(f"{r['nodes']:>6}{r['build_mb']:>24.3f}{r['forward']:>23.3f}{r['step']:>20.3f}")
    print(json.dumps({
        "benchmark": "graph_scale", "band": args.band, "size": args.size, "batch": args.batch, "steps": args.steps,
        "repeats": args.repeats, "threads": args.threads, "code": codes["code"], "rows": rows["code"],
        "floor_build_mb": rows["code"][0]["build_mb"], "baseline": codes.get("baseline"),
        "baseline_rows": rows.get("baseline"), "ratios": ratios or None,
        "load_average": round(os.getloadavg()[0], 2), "python": platform.python_version(),
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
