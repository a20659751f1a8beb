"""srnn_models: Structural-RNN and its baselines, built from any st-graph (depends on srnn_envs.stgraph only)."""

from .architecture import Architecture, EdgeRNNSpec, NodeRNNSpec
from .base import GraphModel
from .srnn import LayerStack, SRNNConfig, StructuralRNN, observation_to_batch, to_batch

__all__ = [
    "Architecture",
    "EdgeRNNSpec",
    "NodeRNNSpec",
    "GraphModel",
    "LayerStack",
    "SRNNConfig",
    "StructuralRNN",
    "observation_to_batch",
    "to_batch",
]
