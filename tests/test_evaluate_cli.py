"""The one shape of `srnn evaluate` across tasks: --list-predictors, the --json last line
{"task", "results": [{"predictor", "metrics"}]}, and clear errors for unknown predictors and misplaced checkpoints."""

from __future__ import annotations

import importlib.util
import json

import pytest

from srnn_models import registry
from srnn_models.cli import main

HAS_HIGHWAY = importlib.util.find_spec("highway_env") is not None
TASKS = ["mocap", "cad120", "brain4cars", "highway", "graph"]

#: per task: predictors its list must show, and the cheapest run of one predictor (tiny budgets, synthetic data)
CASES = {
    "mocap": (["zero-velocity", "srnn", "srnn-noedge", "erd", "lstm3lr", "rgru"],
              ["--synthetic", "--actions", "walking", "--predictor", "zero-velocity"]),
    "cad120": (["srnn", "srnn-noedge", "multitask"],
               ["--size", "tiny", "--iterations", "2", "--batch-size", "4", "--folds", "S1", "--predictor", "srnn-noedge"]),
    "brain4cars": (["srnn", "srnn-noedge", "linear", "ppo"],
                   ["--synthetic-sequences", "60", "--iterations", "5", "--folds", "0", "--settings", "all",
                    "--predictor", "linear"]),
    "highway": (["srnn-graph", "srnn", "srnn-noedge", "linear", "ppo"],
                ["--episodes", "12", "--k", "2", "--vehicles", "2", "--horizon", "1.6", "--traffic", "5", "--seed", "2",
                 "--iterations", "5", "--predictor", "linear"]),
    # a user's own st-graph: the example folder that ships with the package (the default --data)
    "graph": (["last-value", "srnn", "srnn-noedge", "rgru"], ["--predictor", "last-value"]),
}


@pytest.fixture(autouse=True)
def _no_data_env(monkeypatch):
    for var in ("SRNN_H36M_ROOT", "SRNN_CAD120_ROOT", "SRNN_BRAIN4CARS_ROOT"):
        monkeypatch.delenv(var, raising=False)


def status(argv: list[str]) -> int:
    """The exit status of `srnn ARGV` (usage errors, a bad --predictor included, exit through argparse)."""
    try:
        return main(argv)
    except SystemExit as exit_:
        return int(exit_.code)


@pytest.mark.parametrize("task", TASKS)
def test_list_predictors_lists_the_tasks_predictors(task, capsys):
    assert main(["evaluate", "--task", task, "--list-predictors"]) == 0
    out = capsys.readouterr().out
    listed = [line.split()[0] for line in out.splitlines()[1:]]
    assert listed == registry.names(task)
    assert set(CASES[task][0]) <= set(listed)
    assert "training-free" in out if task in ("mocap", "graph") else "trained" in out


@pytest.mark.parametrize("task", TASKS)
def test_json_last_line_has_the_common_shape(task, tmp_path, capsys):
    if task == "highway" and not HAS_HIGHWAY:
        pytest.skip("highway-env is not installed")
    extra = ["--out", str(tmp_path)] if task == "cad120" else []
    assert main(["evaluate", "--task", task, *CASES[task][1], *extra, "--json", "--no-progress"]) == 0
    obj = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert obj["task"] == task
    (r,) = obj["results"]
    assert set(r) == {"predictor", "metrics"} and r["predictor"] == CASES[task][1][-1]
    assert isinstance(r["metrics"], dict) and r["metrics"]


@pytest.mark.parametrize("task", TASKS)
def test_unknown_predictor_is_a_clear_error(task, capsys):
    assert status(["evaluate", "--task", task, "--predictor", "nope"]) == 2
    err = capsys.readouterr().err
    assert f"srnn evaluate --task {task}: error: unknown predictor 'nope' for task '{task}'" in err
    assert CASES[task][0][0] in err  # the message lists the known ones


@pytest.mark.parametrize(
    "task, name", [("mocap", "zero-velocity"), ("brain4cars", "linear"), ("highway", "srnn-graph"), ("graph", "last-value")]
)
def test_checkpoint_for_a_predictor_that_takes_none_is_a_clear_error(task, name, capsys):
    assert status(["evaluate", "--task", task, "--predictor", f"{name}=model.pt"]) == 2
    assert f"predictor {name!r} takes no checkpoint" in capsys.readouterr().err


def test_bad_predictor_requests(capsys):
    with pytest.raises(SystemExit):
        main(["evaluate", "--task", "mocap", "--predictor", "srnn="])
    assert "expected NAME or NAME=CHECKPOINT" in capsys.readouterr().err
    assert status(["evaluate", "--task", "mocap", "--predictor", "zero-velocity", "--predictor", "zero-velocity"]) == 2
    assert "'zero-velocity' is given twice" in capsys.readouterr().err


def test_one_name_per_predictor_across_tasks():
    """The S-RNN without edgeRNNs has one name everywhere; a task's own entry is what get() returns for it."""
    for task in TASKS:
        e = registry.get(task, "srnn-noedge")
        assert e.trainable and task in e.tasks
    assert "no-edge" not in registry.names("cad120")
    assert registry.get("cad120", "srnn") is not registry.get("brain4cars", "srnn")
    assert registry.get("brain4cars", "srnn") is registry.get("highway", "srnn")
