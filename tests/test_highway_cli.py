"""`srnn generate highway` and `srnn evaluate --task highway` end to end on tiny settings."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("highway_env")

from srnn_envs.driving.brain4cars import load_maneuver_dataset  # noqa: E402
from srnn_models.cli import main  # noqa: E402

TINY = ["--vehicles", "2", "--horizon", "1.6", "--traffic", "5", "--seed", "2"]


def test_generate_highway_writes_a_brain4cars_data_set(tmp_path, capsys):
    out = tmp_path / "hw"
    assert main(["generate", "highway", "--episodes", "3", "--out", str(out), "--no-progress", "--json", *TINY]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["class_counts"] == {"end_action": 1, "lchange": 1, "rchange": 1, "lturn": 0, "rturn": 0}
    ds = load_maneuver_dataset(out)
    assert len(ds) == 3 and ds.n_features == summary["features"] == 7 + 9 + 8 * 2
    # the Brain4Cars data check reads it
    assert main(["data", "check", "--task", "brain4cars", "--data-root", str(out), "--json"]) == 0
    check = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert check["class_counts"]["lchange"] == 1


def test_generate_highway_rejects_bad_arguments(tmp_path, capsys):
    assert main(["generate", "highway", "--episodes", "0", "--out", str(tmp_path)]) == 2
    assert "--episodes" in capsys.readouterr().err
    assert main(["generate", "highway", "--episodes", "1", "--out", str(tmp_path), "--horizon", "-1"]) == 2
    assert "horizon" in capsys.readouterr().err


def test_evaluate_highway_prints_the_table_and_json(capsys):
    pytest.importorskip("torch")
    code = main(["evaluate", "--task", "highway", "--episodes", "12", "--predictors", "linear", "--k", "2",
                 "--iterations", "20", "--no-progress", "--json", *TINY])
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(lines[-1])
    assert summary["settings"] == ["lane"] and "linear" in summary["results"]
    assert summary["generated"]["class_counts"]["rchange"] == 4
    assert any("Lane" in l or "lane" in l for l in lines[:-1])
