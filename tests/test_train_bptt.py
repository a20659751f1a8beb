"""Truncated BPTT cuts every time-major part of a batch with the window, including per-step loss weights."""

from __future__ import annotations

import numpy as np
import torch

from srnn_models.train import TIME_MAJOR_PARTS, _time_slice


def test_time_slice_cuts_time_major_parts_and_keeps_masks():
    T, B = 6, 2
    batch = {
        "nodes": {"a": np.arange(T * B).reshape(T, B, 1, 1).astype(np.float32)},
        "node_mask": {"a": np.ones((B, 1), bool)},
        "time_mask": np.ones((T, B), bool),
        "step_weight": torch.arange(T * B, dtype=torch.float32).reshape(T, B),
        "meta": "kept",
    }
    part = _time_slice(batch, 2, 5)
    assert set(TIME_MAJOR_PARTS) <= set(part)
    assert part["step_weight"].shape == (3, B)
    assert torch.equal(part["step_weight"], batch["step_weight"][2:5])
    assert part["time_mask"].shape == (3, B)
    np.testing.assert_array_equal(part["nodes"]["a"], batch["nodes"]["a"][2:5])
    assert part["node_mask"] is batch["node_mask"] and part["meta"] == "kept"
