"""The base class of every model that reads the house batch layout (:func:`srnn_envs.batches.batch_sequences`).

A :class:`GraphModel` implements ``forward(batch, state=None) -> (outputs, state)`` over a time-major batch
(``nodes[type]``: (T, B, N, F), masks (B, N)) with outputs ``{node type: (T, B, N, out)}``. The base gives it, once
for all models (:class:`~srnn_models.srnn.StructuralRNN` and the baselines of :mod:`srnn_models.baselines`):

- ``step(batch, state)``: one time step of an env loop; ``batch`` has no T axis ((B, N, F) nodes, as
  :func:`srnn_models.srnn.observation_to_batch` returns) and neither do the outputs ((B, N, out));
- ``reset_state(state, keep)``: zero the recurrent state of the batch entries a vector env reset;
- ``num_parameters()``.

A state is ``{name: [per-layer state]}`` where a layer's state is None (FC layers), a tensor or a tuple of tensors
(LSTM's (h, c)), each (1, M, H); M is the batch axis, B rows unless :meth:`GraphModel.state_rows` says otherwise.
"""

from __future__ import annotations

from typing import Any, Mapping

import torch
from torch import Tensor, nn

__all__ = ["GraphModel", "State"]

State = dict[str, list]


def _scale_state(state: Any, m: Tensor) -> Any:
    # m: [1, M, 1] of 0/1, broadcast over a (1, M, H) state tensor or each tensor of a tuple
    if state is None:
        return None
    if isinstance(state, Tensor):
        return state * m.to(device=state.device, dtype=state.dtype)
    return type(state)(_scale_state(s, m) for s in state)


class GraphModel(nn.Module):
    """Base of the house's models: subclasses implement ``forward(batch, state=None) -> (outputs, state)``."""

    def forward(self, batch: Mapping[str, Any], state: State | None = None) -> tuple[dict[str, Tensor], State]:
        raise NotImplementedError

    def step(self, batch: Mapping[str, Mapping[str, Tensor]], state: State | None = None) -> tuple[dict[str, Tensor], State]:
        """One time step: ``batch`` holds (B, N, F) node and (B, E, F) edge tensors (no T axis); the outputs are
        (B, N, out). The same as :meth:`forward` on that step as a T = 1 sequence."""
        lifted = {
            "nodes": {k: v[None] for k, v in batch["nodes"].items()},
            "edges": {k: v[None] for k, v in batch.get("edges", {}).items()},
            "node_mask": batch["node_mask"],
            "edge_mask": batch.get("edge_mask", {}),
        }
        out, state = self.forward(lifted, state)
        return {k: v[0] for k, v in out.items()}, state

    def state_rows(self, key: str, keep: Tensor) -> Tensor:
        """The (M,) row mask of state entry ``key`` from the per-sample ``keep`` (B,); M = B here. A model whose
        state stacks several rows per sample (one per node) overrides this."""
        return keep

    def reset_state(self, state: State | None, keep: Tensor) -> State | None:
        """Zero the recurrent state of batch entries where ``keep`` (B,) is False (a vector-env slot reset)."""
        if state is None:
            return None
        keep = keep.to(torch.float32)
        return {key: [_scale_state(s, self.state_rows(key, keep)[None, :, None]) for s in layers]
                for key, layers in state.items()}

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
