"""Worker for tests/test_train.py::test_torchrun_replicas_stay_equal (run under torchrun, 2 processes)."""

import os
import sys

import numpy as np
import torch

from srnn_envs.batches import stack_sequences
from srnn_envs.synthetic import generate_coupled_sequences, synthetic_graph
from srnn_models.srnn import SRNNConfig, StructuralRNN
from srnn_models.sizes import srnn_config
from srnn_models.train import TrainConfig, Trainer

out = sys.argv[1]
torch.set_num_threads(1)
rank = int(os.environ["RANK"])
torch.manual_seed(100 + rank)  # different inits on purpose: the trainer must broadcast rank 0's
graph = synthetic_graph(2)
model = StructuralRNN.from_stgraph(graph, srnn_config("graph", "tiny"))
pool = generate_coupled_sequences(graph, 32, 12, seed=0)


def sample(rng: np.random.Generator, noise: float):
    idx = rng.choice(len(pool), size=4, replace=False)
    return stack_sequences([pool[i] for i in idx])


trainer = Trainer(model, TrainConfig(iterations=4, optimizer="adam", lr=1e-2, progress=False, seed=0), sample)
first = sample(np.random.default_rng([0, rank]), 0.0)
trainer.fit()
flat = torch.cat([p.detach().flatten() for p in model.parameters()]).numpy()
np.savez(os.path.join(out, f"rank{rank}.npz"), params=flat, first=first["nodes"]["leaf"])
