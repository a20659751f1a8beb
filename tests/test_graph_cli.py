"""`srnn data check|train|evaluate --task graph` end to end: on a tiny folder the test generates and on the example
shipped with the package (tiny sizes, a few iterations: seconds)."""

from __future__ import annotations

import json

import pytest

from srnn_envs.graph.synthetic import EXAMPLE_DIR, write_example
from srnn_models import registry
from srnn_models.cli import main

from graph_folders import good_folder

TINY = ["--size", "tiny", "--seed-frames", "4", "--horizon", "3", "--no-progress"]


def last_json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.fixture
def folder(tmp_path):
    # 6 oscillator sequences of 14 frames, no splits.json: the seeded split gives 4 train, 1 val, 1 test
    return write_example(tmp_path / "osc", sequences=6, length=14, seed=3, splits=None)


def test_train_then_evaluate_with_json_on_a_generated_folder(folder, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--task", "graph", "--data", str(folder), "--out", str(out), "--iterations", "3", "--json", *TINY]) == 0
    summary = last_json(capsys)
    assert summary["iterations"] == 3 and (out / "checkpoint.pt").exists()
    assert len((out / "metrics.jsonl").read_text().splitlines()) == 3
    argv = ["evaluate", "--task", "graph", "--data", str(folder), "--predictor", "last-value",
            "--predictor", f"srnn={out / 'checkpoint.pt'}", "--predictor", f"srnn={out}",  # a file or its run folder
            "--predictor", "rgru", "--iterations", "2", "--json", *TINY]
    assert main(argv) == 0
    res = last_json(capsys)
    assert res["task"] == "graph" and res["seed_frames"] == 4 and res["horizon"] == 3
    labels = [r["predictor"] for r in res["results"]]
    assert labels == ["last-value", f"srnn={out / 'checkpoint.pt'}", f"srnn={out}", "rgru"]
    for r in res["results"]:
        m = r["metrics"]
        assert list(m["rmse"]) == ["1", "2", "3"] and m["windows"] == 2  # 14 frames: two windows of 7
        assert set(m["accuracy"]) == set(m["macro_f1"]) == {"monitor"}
    # the same checkpoint through a file or its folder: the same numbers
    assert res["results"][1]["metrics"]["rmse"] == res["results"][2]["metrics"]["rmse"]


def test_edge_pool_mean_reaches_the_model_and_plays_back_as_trained(tmp_path, capsys):
    """``--edge-pool mean`` on `train` and `evaluate`: the checkpoint's model spec says mean, the played model reads
    mean-pooled edges (in the shipped example the driver has four driver-mass edges and each mass one, the
    monitor four mass-monitor edges: the same weights forecast otherwise when their spec says sum), and evaluate's own training uses it too."""
    import torch

    runs = {}
    for pool in ("sum", "mean"):
        runs[pool] = out = tmp_path / pool
        assert main(["train", "--task", "graph", "--data", str(EXAMPLE_DIR), "--out", str(out), "--iterations", "2",
                     "--batch-size", "4", "--edge-pool", pool, "--size", "tiny", "--no-progress"]) == 0
        ck = torch.load(out / "checkpoint.pt", weights_only=False)
        assert ck["extra"]["spec"]["config"]["edge_pool"] == pool
    capsys.readouterr()
    ck = torch.load(runs["mean"] / "checkpoint.pt", weights_only=False)  # the same weights, told to sum
    ck["extra"]["spec"]["config"]["edge_pool"] = "sum"
    torch.save(ck, tmp_path / "summed.pt")
    assert main(["evaluate", "--task", "graph", "--data", str(EXAMPLE_DIR), "--predictor", f"srnn={tmp_path / 'summed.pt'}",
                 "--predictor", f"srnn={runs['mean'] / 'checkpoint.pt'}", "--json", "--no-progress"]) == 0
    a, b = (r["metrics"]["rmse"] for r in last_json(capsys)["results"])
    assert a != b
    out = tmp_path / "ev"
    assert main(["evaluate", "--task", "graph", "--data", str(EXAMPLE_DIR), "--predictor", "srnn", "--iterations", "2",
                 "--batch-size", "4", "--size", "tiny", "--edge-pool", "mean", "--out", str(out), "--json",
                 "--no-progress"]) == 0
    capsys.readouterr()
    ck = torch.load(out / "srnn" / "checkpoint.pt", weights_only=False)
    assert ck["extra"]["spec"]["config"]["edge_pool"] == "mean" and not ck["extra"]["spec"]["config"]["split_edge_rnns"]
    split = tmp_path / "split"  # --split-edge-rnns: the driver-mass and mass-monitor edgeRNNs one per end, played back
    assert main(["train", "--task", "graph", "--data", str(EXAMPLE_DIR), "--out", str(split), "--iterations", "2",
                 "--batch-size", "4", "--split-edge-rnns", "--size", "tiny", "--no-progress"]) == 0
    ck = torch.load(split / "checkpoint.pt", weights_only=False)
    assert ck["extra"]["spec"]["config"]["split_edge_rnns"] and any("__for__" in k for k in ck["model"])
    capsys.readouterr()
    assert main(["evaluate", "--task", "graph", "--data", str(EXAMPLE_DIR), "--predictor", f"srnn={split}", "--json",
                 "--no-progress"]) == 0
    assert last_json(capsys)["results"][0]["metrics"]["windows"] == 24
    with pytest.raises(SystemExit):
        main(["train", "--task", "graph", "--out", str(tmp_path / "bad"), "--edge-pool", "max", "--no-progress"])
    assert "choose from 'sum', 'mean'" in capsys.readouterr().err


def test_train_and_evaluate_on_the_shipped_example(tmp_path, capsys):
    out = tmp_path / "ex"
    assert main(["train", "--task", "graph", "--data", str(EXAMPLE_DIR), "--out", str(out), "--model", "srnn-noedge",
                 "--iterations", "2", "--batch-size", "4", "--size", "tiny", "--no-progress"]) == 0
    capsys.readouterr()
    # --data-root is the same option as --data; the example is also the default folder
    assert main(["evaluate", "--task", "graph", "--data-root", str(EXAMPLE_DIR), "--predictor", "last-value",
                 "--predictor", f"srnn-noedge={out}", "--json", "--no-progress"]) == 0
    res = last_json(capsys)
    assert res["data"] == str(EXAMPLE_DIR) and res["split_source"].endswith("splits.json")
    lv = res["results"][0]["metrics"]
    assert lv["windows"] == 24 and list(lv["rmse"]) == [str(k) for k in range(1, 11)]
    assert main(["evaluate", "--task", "graph", "--json", "--no-progress"]) == 0  # default: last-value on the example
    assert last_json(capsys)["results"][0]["metrics"] == lv


def test_data_check_json_reports_sequences_node_types_and_problems(folder, tmp_path, capsys):
    assert main(["data", "check", "--task", "graph", "--data", str(folder), "--seed-frames", "4", "--horizon", "3", "--json"]) == 0
    rep = last_json(capsys)
    assert rep["windows"] == {"train": 8, "val": 2, "test": 2}
    assert rep["sequences"] == 6 and rep["lengths"]["seq-000"] == 14 and rep["problems"] == []
    assert [(t["name"], t["kind"]) for t in rep["node_types"]] == [
        ("mass", "regression"), ("driver", "regression"), ("monitor", "classification")]
    assert {k: len(v) for k, v in rep["splits"].items()} == {"train": 4, "val": 1, "test": 1}
    # too short for the default window (20 + 10 frames): a problem, exit status 2
    assert main(["data", "check", "--task", "graph", "--data", str(folder), "--json"]) == 2
    rep = last_json(capsys)
    assert len(rep["problems"]) == 6 and "seq-000.npz: 14 frames, fewer than a window" in rep["problems"][0]
    bad = good_folder(tmp_path / "bad", count=3, T=6)
    (bad / "sequences" / "s1.npz").write_bytes(b"junk")
    assert main(["data", "check", "--task", "graph", "--data", str(bad), "--json"]) == 2
    rep = last_json(capsys)
    assert len(rep["problems"]) == 1 and str(bad / "sequences" / "s1.npz") in rep["problems"][0]


def test_clear_errors(folder, tmp_path, capsys):
    # sequences too short for the default seed frames and horizon
    assert main(["train", "--task", "graph", "--data", str(folder), "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "seq-" in err and ".npz: 14 frames, but a window of seed_frames=20 + horizon=10 needs 30" in err, err
    # a checkpoint of another st-graph, and of another model
    out = tmp_path / "other"
    other = good_folder(tmp_path / "g", count=3, T=10)
    assert main(["train", "--task", "graph", "--data", str(other), "--out", str(out), "--iterations", "1", *TINY]) == 0
    capsys.readouterr()
    # exit status 2 and one line, as every task's evaluate (no SystemExit of its own)
    assert main(["evaluate", "--task", "graph", "--data", str(folder), "--predictor", f"srnn={out}", *TINY]) == 2
    assert "srnn evaluate --task graph: error: " in (err := capsys.readouterr().err) and "trained on another st-graph" in err
    assert main(["evaluate", "--task", "graph", "--data", str(other), "--predictor", f"rgru={out}", *TINY]) == 2
    assert "holds a 'srnn' model, not 'rgru'" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # a training-free predictor takes no checkpoint
        main(["evaluate", "--task", "graph", "--predictor", f"last-value={out}"])
    assert "takes no checkpoint" in capsys.readouterr().err


def test_predictors_are_registered_for_the_graph_task():
    assert {"srnn", "srnn-noedge", "rgru", "last-value"} <= set(registry.names("graph"))
    assert registry.get("graph", "srnn").trainable and not registry.get("graph", "last-value").trainable
