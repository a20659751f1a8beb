"""`srnn generate highway` and `srnn evaluate --task highway` end to end on tiny settings."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("highway_env")

from srnn_envs.driving.data import load_maneuver_dataset  # noqa: E402
from srnn_models.cli import main  # noqa: E402
from srnn_models.sizes import srnn_config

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
    code = main(["evaluate", "--task", "highway", "--episodes", "12", "--predictor", "srnn-graph", "--predictor",
                 "linear", "--k", "2", "--iterations", "30", "--no-progress", "--json", *TINY])
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    summary = json.loads(lines[-1])
    results = {r["predictor"]: r["metrics"] for r in summary["results"]}
    assert summary["task"] == "highway" and summary["settings"] == ["lane"] and list(results) == ["srnn-graph", "linear"]
    for p in ("linear", "srnn-graph"):
        r = results[p]["lane"]
        assert 0 <= r["precision"] <= 1 and 0 <= r["recall"] <= 1
    assert summary["generated"]["class_counts"]["rchange"] == 4
    assert any("Lane" in l or "lane" in l for l in lines[:-1])


def test_evaluate_highway_graph_srnn_needs_the_scenes(tmp_path, capsys):
    assert main(["evaluate", "--task", "highway", "--data-root", str(tmp_path), "--predictor", "srnn-graph"]) == 2
    assert "srnn-graph needs the scenes" in capsys.readouterr().err


def test_graph_srnn_batches_match_the_streaming_env():
    """The batch the graph S-RNN trains on holds the env's observations, step by step, and the model's forward
    over the batch equals its streaming step() over the env's observations (per-step masks)."""
    import numpy as np
    import torch

    from srnn_envs.driving.highway import HighwayConfig, generate_episodes, highway_graph
    from srnn_models.srnn import SRNNConfig, StructuralRNN, observation_to_batch, to_batch
    from srnn_models.maneuver import episodes_batch

    cfg = HighwayConfig(vehicles=3, horizon=2.4, traffic=8, warmup_steps=1, lookahead=4.0)
    eps = generate_episodes(cfg, 2, seed=5, progress=False)
    graph = highway_graph(3)
    batch = episodes_batch(eps, graph)
    assert batch["nodes"]["vehicle"].shape == (cfg.steps, 2, 3, 7)
    assert batch["time_mask"].shape == (cfg.steps, 2) and batch["time_mask"].all()
    np.testing.assert_array_equal(batch["targets"]["ego"][:, :, 0], np.broadcast_to([ep.label for ep in eps], (cfg.steps, 2)))
    for t, f in enumerate(eps[1].frames):  # the batch holds the env's observations
        np.testing.assert_array_equal(batch["nodes"]["ego"][t, 1], f["node:ego"])
    torch.manual_seed(0)
    model = StructuralRNN.from_stgraph(graph, srnn_config("graph", "tiny")).eval()
    with torch.no_grad():
        full = model(to_batch(batch))[0]["ego"][:, 1, 0]  # [T, C] of the second episode
        state, steps = None, []
        for f in eps[1].frames:
            out, state = model.step(observation_to_batch(graph, f), state)
            steps.append(out["ego"][0, 0])
    np.testing.assert_allclose(torch.stack(steps).numpy(), full.numpy(), atol=1e-5)


def test_too_few_generated_episodes_are_named_as_such_never_a_temporary_folder(capsys):
    assert main(["evaluate", "--task", "highway", "--episodes", "4", "--predictor", "linear", "--no-progress",
                 *TINY]) == 2
    err = capsys.readouterr().err
    assert "the 4 generated episodes: " in err and "--episodes 4 is too few for 3 stratified folds" in err
    assert "/tmp" not in err
