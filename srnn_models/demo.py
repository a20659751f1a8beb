"""`srnn demo`: the paper's human-object st-graph (Figure 3), its S-RNN, and a few seconds of training.

A human and two objects: node types human and object, spatial edges human-object and object-object, temporal
edges on every node. The synthetic sequences are labelled: the human's activity follows a Markov chain; each object's
affordance depends on the activity and on whether the human is near it, and a node's features are noisy cues of the
labels, so both the temporal edges (the chain) and the spatial edges (human-object nearness) carry information.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from srnn_envs.stgraph import NodeType, STGraph
from srnn_envs.batches import STSequence, batch_sequences

from .architecture import Architecture
from .sizes import srnn_config
from .srnn import StructuralRNN
from .train import TrainConfig, Trainer

ACTIVITIES = 3
AFFORDANCES = 2


def human_object_graph(objects: int = 2) -> STGraph:
    """The paper's Figure 3 example with ``objects`` object nodes."""
    names = ["u", "w"] + [f"o{i}" for i in range(2, objects)]
    obj = names[:objects]
    nodes = {"human": "human", **{o: "object" for o in obj}}
    spatial = [("human", o) for o in obj] + [(a, b) for i, a in enumerate(obj) for b in obj[i + 1 :]]
    temporal = [(n, n) for n in nodes]
    return STGraph(
        [NodeType("human", 4, classes=ACTIVITIES), NodeType("object", 3, classes=AFFORDANCES)], nodes, spatial, temporal
    )


def synthetic_sequences(graph: STGraph, count: int, length: int, rng: np.random.Generator) -> list[STSequence]:
    n_obj = len(graph.nodes_of_type("object"))
    trans = np.array([[0.8, 0.15, 0.05], [0.05, 0.8, 0.15], [0.15, 0.05, 0.8]])
    out = []
    for _ in range(count):
        act = np.zeros(length, dtype=np.int64)
        act[0] = rng.integers(ACTIVITIES)
        for t in range(1, length):
            act[t] = rng.choice(ACTIVITIES, p=trans[act[t - 1]])
        near = rng.integers(n_obj, size=length)  # which object the human is near
        aff = np.zeros((length, n_obj), dtype=np.int64)
        aff[np.arange(length), near] = (act != 0).astype(np.int64)  # "in use" unless idle
        # weak per-step cues: the chain and the spatial coupling have to fill in the rest
        xh = rng.normal(0, 1.0, (length, 1, 4)).astype(np.float32)
        xh[:, 0, :ACTIVITIES] += 0.8 * np.eye(ACTIVITIES)[act]
        xo = rng.normal(0, 1.0, (length, n_obj, 3)).astype(np.float32)
        xo[np.arange(length), near, 0] += 1.5  # nearness cue on the object
        xo[:, :, 1] += 0.5 * aff
        nodes = {"human": xh, "object": xo}
        nm, em = graph.empty_masks()
        out.append(STSequence(nodes, graph.default_edge_features(nodes), nm, em, {"human": act[:, None], "object": aff}))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="srnn demo", description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="training time budget in seconds")
    p.add_argument("--iterations", type=int, default=300, help="at most this many iterations")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.manual_seed(args.seed)
    graph = human_object_graph()
    arch = Architecture.from_stgraph(graph)
    print(arch.describe())
    model = StructuralRNN(arch, srnn_config("synthetic", "tiny"))
    print(f"\nS-RNN parameters: {model.num_parameters()}")
    for t in graph.node_type_names:
        for e in graph.edge_types_of(t):
            print(f"incidence s[{e} -> {t}] = {graph.incidence(e, t).tolist()}")
    rng = np.random.default_rng(args.seed)
    val = batch_sequences(synthetic_sequences(graph, 64, 20, rng), pad=False)

    def sample(r: np.random.Generator, noise: float):
        return batch_sequences(synthetic_sequences(graph, 32, 20, r), pad=False)

    def accuracy(m: torch.nn.Module) -> dict[str, float]:
        from .srnn import to_batch

        b = to_batch(val)
        with torch.no_grad():
            out, _ = m(b)
        return {t: float((out[t].argmax(-1) == b["targets"][t]).float().mean()) for t in out}

    print(f"\nvalidation accuracy before training: {accuracy(model)}")
    cfg = TrainConfig(iterations=args.iterations, optimizer="adam", lr=3e-3, bptt=0, progress=False,
                      max_seconds=args.seconds, seed=args.seed)
    trainer = Trainer(model, cfg, sample)
    history = trainer.fit()
    print("\niteration  train loss")
    step = max(1, len(history) // 10)
    for row in history[::step] + ([history[-1]] if (len(history) - 1) % step else []):
        print(f"{row['iteration']:>9}  {row['train_loss']:.4f}")
    print(f"\nvalidation accuracy after {len(history)} iterations ({history[-1]['elapsed_s']:.1f} s): {accuracy(model)}")
    return 0
