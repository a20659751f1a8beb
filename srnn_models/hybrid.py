"""Hybrid motion (Section 5.1 of Jain et al.): one body part of one trained S-RNN, the rest of another.

S-RNN gives every node type its own nodeRNN, so the nodeRNN of, say, the left leg can be lifted out of a model
trained on slow walking and put into a model trained on fast walking: the result forecasts a fast walker with a
slow left leg. :func:`swap_node_rnn` does the swap; ``srnn hybrid --task mocap`` plays the result (a GIF and the
error table). Needs a skeleton with that body part as its own node type (``examples/skeletons/h36m_legs.json``).
"""

from __future__ import annotations

import copy

from torch import nn

from .srnn import StructuralRNN

__all__ = ["swap_node_rnn", "swapped_modules"]


def swapped_modules(model: StructuralRNN, node_type: str) -> list[str]:
    """The module names (of ``model.named_modules()``) that :func:`swap_node_rnn` takes from the donor for
    ``node_type``: its nodeRNN, its output layer and the edgeRNNs that feed only that nodeRNN."""
    arch = model.architecture
    if node_type not in model.graph.node_type_names:
        raise KeyError(f"swap_node_rnn: no node type {node_type!r}; the model's node types are "
                       f"{', '.join(model.graph.node_type_names)}")
    key = model._key(node_type)
    names = [f"node_rnns.{key}"]
    if key in model.heads:
        names.append(f"heads.{key}")
    if model.config.use_edge_rnns:
        names += [f"edge_rnns.{model._key(e.name)}" for e in arch.edge_rnns
                  if arch.node_types_fed_by(e.name) == (node_type,)]
    return names


def swap_node_rnn(model_a: nn.Module, model_b: nn.Module, node_type: str) -> StructuralRNN:
    """A new S-RNN with ``model_b``'s nodeRNN for ``node_type`` (its output layer, and the edgeRNNs that feed only
    that nodeRNN, e.g. the node type's temporal edgeRNN) and ``model_a``'s everything else; neither input changes.

    Both models must be :class:`StructuralRNN` of the same st-graph (the same skeleton: node types, nodes, edges,
    feature sizes) and the same sizes (:class:`~srnn_models.srnn.SRNNConfig`), else a ValueError says what differs;
    an unknown ``node_type`` is a KeyError listing the node types. The result is in ``model_a``'s train/eval mode.
    """
    for name, m in (("model_a", model_a), ("model_b", model_b)):
        if not isinstance(m, StructuralRNN):
            raise TypeError(f"swap_node_rnn: {name} is a {type(m).__name__}; only a StructuralRNN has nodeRNNs")
    ga, gb = model_a.graph.to_dict(), model_b.graph.to_dict()
    if ga != gb:
        diff = sorted(k for k in set(ga) | set(gb) if ga.get(k) != gb.get(k))
        raise ValueError(f"swap_node_rnn: the models come from different st-graphs (skeletons): they differ in "
                         f"{', '.join(diff)}; both must be trained on the same skeleton")
    ca, cb = model_a.config.to_dict(), model_b.config.to_dict()
    if ca != cb:
        diff = {k: (ca[k], cb[k]) for k in ca if ca[k] != cb.get(k)}
        raise ValueError(f"swap_node_rnn: the models have different sizes or options (model_a vs model_b): {diff}")
    names = swapped_modules(model_a, node_type)
    out = copy.deepcopy(model_a)
    donor = dict(model_b.named_modules())
    mine = dict(out.named_modules())
    for name in names:
        mine[name].load_state_dict(donor[name].state_dict())
    return out
