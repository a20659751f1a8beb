"""`srnn train|evaluate --task mocap` end to end on the synthetic source, tiny configs (seconds each).

Training writes the metrics log and a checkpoint that evaluate rebuilds the model from; resume continues; evaluate
--json gives the documented shape for every predictor, and zero-velocity equals a direct metrics.py computation;
bad arguments give clear errors and exit status 2.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from srnn_models.cli import main

TINY = ["--config", "tiny", "--no-progress", "--synthetic"]
ACTIONS = ["--actions", "walking,eating"]
HORIZONS = ["80", "160", "320", "400", "560", "1000"]


def train(out: Path, *extra: str) -> int:
    return main(["train", "--task", "mocap", *TINY, *ACTIONS, "--out", str(out), *extra])


def last_json(text: str) -> dict:
    return json.loads(text.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> dict[str, Path]:
    """Every trainable predictor, tiny-trained for a few iterations: name -> checkpoint."""
    root = tmp_path_factory.mktemp("mocap")
    out = {}
    for name in ("srnn", "srnn-noedge", "erd", "lstm3lr", "rgru"):
        extra = ["--residual", "--own-predictions"] if name == "srnn" else []
        assert train(root / name, "--model", name, "--iterations", "3", "--validate-every", "0", *extra) == 0
        out[name] = root / name / "checkpoint.pt"
    return out


def test_train_writes_metrics_and_checkpoint(tmp_path: Path, capsys) -> None:
    assert train(tmp_path / "run", "--iterations", "6", "--validate-every", "3") == 0
    summary = last_json(capsys.readouterr().out)
    assert summary["iterations"] == 6 and summary["model"] == "srnn"
    rows = [json.loads(ln) for ln in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == list(range(1, 7))
    assert all(np.isfinite(r["train_loss"]) for r in rows)
    assert [r["iteration"] for r in rows if "val_loss" in r] == [3, 6]
    ck = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    extra = ck["extra"]
    assert extra["task"] == "mocap" and extra["model"] == "srnn" and extra["source"] == "synthetic"
    assert len(extra["stats"]["dims_to_use"]) == 54
    assert extra["spec"]["class"] == "StructuralRNN" and ck["iteration"] == 6
    assert extra["train_subjects"] == ["S1", "S6", "S7", "S8", "S9", "S11"]


def test_resume_continues(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert train(out, "--iterations", "4", "--validate-every", "0") == 0
    assert train(out, "--iterations", "7", "--validate-every", "0", "--resume") == 0
    summary = last_json(capsys.readouterr().out)
    assert summary["resumed_from"] == 4 and summary["iterations"] == 7
    rows = [json.loads(ln) for ln in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == list(range(1, 8))
    # the same run uninterrupted gives the same weights: the resumed one restored the optimiser and the sampler
    assert train(tmp_path / "straight", "--iterations", "7", "--validate-every", "0") == 0
    a = torch.load(out / "checkpoint.pt", weights_only=False)["model"]
    b = torch.load(tmp_path / "straight" / "checkpoint.pt", weights_only=False)["model"]
    for k in a:
        torch.testing.assert_close(a[k], b[k])


def test_resume_with_other_options_is_refused(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert train(out, "--iterations", "2", "--validate-every", "0") == 0
    assert train(out, "--iterations", "3", "--validate-every", "0", "--resume", "--model", "erd") == 2
    assert "resume with the options of the first run" in capsys.readouterr().err


def test_own_predictions_log_the_closed_loop_loss(tmp_path: Path) -> None:
    assert train(tmp_path / "run", "--model", "rgru", "--iterations", "2", "--validate-every", "0") == 0
    rows = [json.loads(ln) for ln in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert "closed_loss" in rows[0]
    ck = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    assert ck["extra"]["settings"]["own_predictions"] and ck["extra"]["spec"]["config"]["residual"]
