"""--device on every train and evaluate: asking for CUDA where torch has none is one clear error line (exit 2)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from srnn_models.cli import main

COMMANDS = {
    "train mocap": ["train", "--task", "mocap", "--preset", "tiny", "--synthetic", "--iterations", "2"],
    "train cad120": ["train", "--task", "cad120", "--size", "tiny", "--iterations", "2", "--fold", "S3"],
    "train brain4cars": ["train", "--task", "brain4cars", "--size", "tiny", "--iterations", "2"],
    "train graph": ["train", "--task", "graph", "--iterations", "2"],
    "evaluate mocap": ["evaluate", "--task", "mocap", "--synthetic", "--predictor", "zero-velocity"],
    "evaluate cad120": ["evaluate", "--task", "cad120", "--size", "tiny", "--iterations", "2", "--folds", "S3"],
    "evaluate brain4cars": ["evaluate", "--task", "brain4cars", "--size", "tiny", "--iterations", "2", "--folds", "0",
                            "--settings", "all", "--predictor", "srnn"],
    "evaluate graph": ["evaluate", "--task", "graph", "--predictor", "srnn", "--iterations", "2"],
}


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error without CUDA")
@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_device_cuda_without_cuda(name: str, tmp_path: Path, capsys) -> None:
    argv = COMMANDS[name] + ["--no-progress", "--device", "cuda"]
    if argv[0] == "train":
        argv += ["--out", str(tmp_path / "run")]
    try:
        rc = main(argv)
    except SystemExit as exit_:  # the graph task's evaluate reports through SystemExit
        rc = exit_.code
    assert rc == 2
    err = capsys.readouterr().err
    assert "device 'cuda': CUDA is not available" in err and "Traceback" not in err
