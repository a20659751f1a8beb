"""Nothing lost, nothing silent: one test per fault class, each with the exact message the user gets.

Output folders (srnn_models/outputs.py, one check for every task command), the metrics log on --resume, the
loaders' plausible value ranges and float32 casts, and the command line (flags, help, JSON lines, progress)."""

from __future__ import annotations

import errno
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from srnn_models.cli import main
from srnn_models.outputs import OutputError

REPO = Path(__file__).resolve().parents[1]
MOCAP_TINY = ["--preset", "tiny", "--no-progress", "--synthetic", "--actions", "walking", "--validate-every", "0"]
GRAPH_TINY = ["--size", "tiny", "--seed-frames", "4", "--horizon", "3", "--no-progress", "--iterations", "2"]


def mocap_train(out: Path, *extra: str) -> int:
    return main(["train", "--task", "mocap", *MOCAP_TINY, "--out", str(out), *extra])


def write_h36m_root(root: Path, subjects: list[str], actions: list[str], frames: int = 400) -> dict:
    """A root in the real layout from the synthetic source (plausible values in every column)."""
    from srnn_envs.mocap.synthetic import synthetic_h36m

    data = synthetic_h36m(subjects, actions, frames=frames)
    for (s, a, k), x in data.items():
        d = root / "dataset" / s
        d.mkdir(parents=True, exist_ok=True)
        np.savetxt(d / f"{a}_{k}.txt", x, delimiter=",", fmt="%.8f")
    return data


def set_value(path: Path, line: int, column: int, text: str) -> None:
    """Replace the value of 1-based ``line`` and ``column`` of a comma-separated file."""
    lines = path.read_text().splitlines()
    parts = lines[line - 1].split(",")
    parts[column - 1] = text
    lines[line - 1] = ",".join(parts)
    path.write_text("\n".join(lines) + "\n")


# ------------------------------------------------------------------------------------------------- output folders
def test_out_naming_an_existing_file_is_one_line_before_the_data_loads(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("x")
    # the data root does not exist either: the --out check comes first, before any data is read
    rc = main(["train", "--task", "mocap", "--preset", "tiny", "--data-root", str(tmp_path / "nowhere"), "--out", str(f)])
    assert rc == 2
    assert capsys.readouterr().err == (f"srnn train --task mocap: error: --out {f}: is a file, not a folder; expected a "
                                       "folder that the run can write into\n")
    rc = main(["evaluate", "--task", "cad120", "--predictor", "srnn", "--out", str(f)])
    assert rc == 2 and capsys.readouterr().err.endswith(f"srnn evaluate --task cad120: error: --out {f}: is a file, "
                                                         "not a folder; expected a folder that the run can write into\n")


def read_only_place(tmp_path: Path) -> tuple[Path, str]:
    """A folder path that cannot be created, and the OS reason: a read-only parent (or /sys when running as root,
    where permissions do not stop writes)."""
    parent = tmp_path / "ro"
    parent.mkdir()
    parent.chmod(0o555)
    target = parent / "run"
    if os.access(parent, os.W_OK):
        target = Path("/sys/srnn-faults-test/run")
    try:
        target.mkdir(parents=True)
    except OSError as err:
        return target, err.strerror
    target.rmdir()
    pytest.skip("no read-only place to test on this machine")


def test_out_in_a_read_only_place(tmp_path, capsys):
    target, reason = read_only_place(tmp_path)
    rc = mocap_train(target)
    err = capsys.readouterr().err
    assert rc == 2
    assert re.fullmatch(rf"srnn train --task mocap: error: --out {re.escape(str(target))}: cannot create the folder"
                        rf"( \([^)]*\))?: {re.escape(reason)}; expected a folder that the run can write into\n", err), err


def test_a_full_disk_while_saving_a_checkpoint_is_exit_1_and_leaves_no_temporary_file(tmp_path, capsys, monkeypatch):
    real_save = torch.save

    def save_on_a_full_disk(obj, f, *args, **kwargs):
        Path(f).write_bytes(b"PK\x03\x04 the first bytes")  # torch.save had started the file
        return real_save(obj, "/dev/full", *args, **kwargs)  # the disk is full: torch's writer fails as it does

    monkeypatch.setattr(torch, "save", save_on_a_full_disk)
    out = tmp_path / "run"
    rc = main(["train", "--task", "graph", *GRAPH_TINY, "--out", str(out)])
    err = capsys.readouterr().err.splitlines()[-1]
    assert rc == 1
    # the first checkpoint written (best.pt, the best validation weights, or checkpoint.pt) fails and is named
    assert re.fullmatch(rf"srnn train --task graph: error: {re.escape(str(out))}/(best|checkpoint)\.pt: cannot write the "
                        r"checkpoint: the write failed with \d+ bytes free on that disk; expected a writable folder with "
                        r"free space", err), err
    assert sorted(p.name for p in out.iterdir()) == ["metrics.jsonl"]  # no .checkpoint.pt.tmp<pid>, no checkpoint


def test_a_metrics_log_that_cannot_be_written(tmp_path, capsys):
    out = tmp_path / "run"
    (out / "metrics.jsonl").mkdir(parents=True)
    assert mocap_train(out) == 2
    assert capsys.readouterr().err == (
        f"srnn train --task mocap: error: {out / 'metrics.jsonl'}: is a directory, not a file; expected the metrics "
        "log file (one JSON line per iteration) (remove it or choose another --out)\n")
    # a write that fails during the run (here: the log is the full device) is a runtime fault, exit status 1
    from srnn_envs.graph.data import load_folder
    from srnn_models.graph_task import train_predictor

    run = tmp_path / "full"
    run.mkdir()
    (run / "metrics.jsonl").symlink_to("/dev/full")
    assert main(["train", "--task", "graph", *GRAPH_TINY, "--out", str(run)]) == 2  # found up front, too
    assert capsys.readouterr().err.endswith(f"{run / 'metrics.jsonl'}: is not a regular file (a device, a socket, "
                                            "...); expected the metrics log file (one JSON line per iteration) "
                                            "(remove it or choose another --out)\n")
    with pytest.raises(OutputError) as info:  # the library's Trainer, which no up-front check guards
        train_predictor("srnn", load_folder(None), run, size="tiny", iterations=2, seed_frames=4, horizon=3)
    assert info.value.status == 1
    assert str(info.value) == (f"{run / 'metrics.jsonl'}: cannot write the metrics log: {os.strerror(errno.ENOSPC)}; "
                               "expected a writable folder with free space")


# ---------------------------------------------------------------------------------------------------- the log
def test_resume_drops_a_torn_last_log_line_with_a_warning_and_continues_elapsed_s(tmp_path, capsys):
    out = tmp_path / "run"
    assert mocap_train(out, "--iterations", "4", "--checkpoint-every", "4") == 0
    log = out / "metrics.jsonl"
    before = [json.loads(ln) for ln in log.read_text().splitlines()]
    log.write_text(log.read_text() + '{"iteration": 5, "lr": 0.00')  # a crash while writing the next row
    capsys.readouterr()
    assert mocap_train(out, "--iterations", "6", "--resume") == 0
    err = capsys.readouterr().err
    assert (f"warning: {log}:5: the last line is not a whole JSON log row (a run stopped while writing it); "
            "dropped it\n") in err
    rows = [json.loads(ln) for ln in log.read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4, 5, 6]
    assert rows[:4] == before
    assert rows[4]["elapsed_s"] >= before[-1]["elapsed_s"]  # elapsed_s continues; it does not restart at 0
    # a bad line that is not the last one is corruption, not a torn write: an error naming the file and line
    log.write_text("not json\n" + log.read_text())
    assert mocap_train(out, "--iterations", "7", "--resume") == 2
    assert capsys.readouterr().err.endswith(
        f"srnn train --task mocap: error: {log}:1: not a JSON object with an integer 'iteration'; expected one JSON "
        "row per line (only a torn last line is dropped on --resume)\n")


# ---------------------------------------------------------------------------------------------------- data values
def test_an_absurd_finite_value_in_a_mocap_file_names_the_file_line_and_column(tmp_path, capsys):
    root = tmp_path / "h36m"
    write_h36m_root(root, ["S1", "S5"], ["walking"])
    f = root / "dataset" / "S1" / "walking_1.txt"
    set_value(f, 7, 40, "1e30")  # a joint's exp-map component
    base = ["train", "--task", "mocap", "--preset", "tiny", "--no-progress", "--data-root", str(root),
            "--train-subjects", "S1", "--actions", "walking"]
    assert main([*base, "--out", str(tmp_path / "a")]) == 2
    assert capsys.readouterr().err.endswith(
        f"srnn train --task mocap: error: {f}:7: column 40: '1e30' is outside the plausible range [-6.28319, 6.28319] "
        "of a exp-map rotation column (srnn_envs.mocap.data.VALUE_RANGES)\n")
    # a value that overflows float32 is reported here, at loading, not later as a non-finite action of the agent
    set_value(f, 7, 40, "1e39")
    assert main([*base, "--out", str(tmp_path / "b")]) == 2
    assert "walking_1.txt:7: column 40: '1e39' is outside the plausible range" in capsys.readouterr().err
    # a large value in a column that is constant in the distribution (column 11, 0-based 10)
    set_value(f, 7, 40, "0.1")
    set_value(f, 9, 11, "5.0")
    assert main([*base, "--out", str(tmp_path / "c")]) == 2
    assert capsys.readouterr().err.endswith(
        f"srnn train --task mocap: error: {f}:9: column 11: '5.0' is outside the plausible range [-0.0001, 0.0001] "
        "of a constant column (srnn_envs.mocap.data.VALUE_RANGES)\n")
    assert not (tmp_path / "a").exists()  # the failed runs leave no empty folder behind


def test_the_other_loaders_reject_values_outside_their_range(tmp_path):
    from srnn_envs.activity.data import CAD120FormatError, _features
    from srnn_envs.driving.data import ManeuverDataError, _matrix
    from srnn_envs.graph.data import read_sequence_file
    from srnn_envs.graph.synthetic import EXAMPLE_DIR
    from srnn_envs.graph.graph import read_graph

    with pytest.raises(CAD120FormatError) as info:
        _features(["1:0", "2:1", "3:7.5"], 3, "v_1.txt", 4, "object")
    assert str(info.value) == ("v_1.txt: line 4: object feature 3: value '7.5' is outside the plausible range [0, 1] "
                               "of the binary feature release")
    with pytest.raises(ManeuverDataError) as info:
        _matrix(np.array([[0.5, 0.2], [3e6, 0.1]]), Path("lchange_f_13.mat"), "data{1,3}")
    assert str(info.value) == ("lchange_f_13.mat: data{1,3} holds 3e+06 at row 2, column 1, outside the plausible "
                               "range [-10000, 10000] of a maneuver feature")
    graph = read_graph(EXAMPLE_DIR)
    src = sorted((EXAMPLE_DIR / "sequences").glob("*.npz"))[0]
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    key = next(k for k in arrays if k.startswith("node:"))
    arrays[key] = arrays[key].astype(np.float64)
    arrays[key][3, 0] = 1e39  # finite in float64, inf in float32
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    problems: list[str] = []
    assert read_sequence_file(bad, graph, problems) is None
    assert problems == [f"{bad}: array {key!r}: holds 1e+39 at step 3, column 0, outside the plausible range "
                        f"[-1e+15, 1e+15]; expected values of shape (T, {arrays[key].shape[1]}) in the data's own units"]


def test_the_float32_cast_is_checked_where_it_happens():
    from srnn_envs.sources import DataFormatError, float32_checked

    assert float32_checked(np.array([1.0, -2.5]), "x").dtype == np.float32
    with pytest.raises(DataFormatError) as info:
        float32_checked(np.array([[0.0, 1e39]]), "file.mat: data{1,2}")
    assert str(info.value) == ("file.mat: data{1,2}: value 1e+39 at index [0, 1] does not fit float32 (|x| <= 3.4e+38); "
                               "expected a value in the data's plausible range")


def test_an_unknown_action_with_a_real_root_is_named_as_such(tmp_path, capsys):
    root = tmp_path / "h36m"
    write_h36m_root(root, ["S1"], ["walking"], frames=200)
    rc = main(["train", "--task", "mocap", "--preset", "tiny", "--data-root", str(root), "--train-subjects", "S1",
               "--actions", "walkin", "--out", str(tmp_path / "o")])
    from srnn_envs.mocap.data import ACTIONS

    assert rc == 2
    assert capsys.readouterr().err == (f"srnn train --task mocap: error: --actions: unknown action(s) 'walkin'; the "
                                       f"actions of skeleton h36m are {', '.join(ACTIONS)}\n")


def test_a_directory_in_place_of_a_file(tmp_path, capsys):
    root = tmp_path / "h36m"
    write_h36m_root(root, ["S1", "S5"], ["walking"], frames=400)  # S5: the default held-out subject
    f = root / "dataset" / "S1" / "walking_2.txt"
    f.unlink()
    f.mkdir()
    rc = main(["train", "--task", "mocap", "--preset", "tiny", "--no-progress", "--data-root", str(root),
               "--train-subjects", "S1", "--actions", "walking", "--out", str(tmp_path / "o")])
    assert rc == 2
    assert capsys.readouterr().err == (f"srnn train --task mocap: error: {f}: is a directory, not a file (expected 99 "
                                       "comma-separated values per line)\n")
    g = tmp_path / "graph.json"
    g.mkdir()
    assert main(["architecture", str(g)]) == 2
    assert capsys.readouterr().err == f"srnn architecture: {g}: is a directory, not a file (expected a graph JSON file)\n"


# ---------------------------------------------------------------------------------------------------- the CLI
def test_bad_numbers_name_the_flag(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        mocap_train(tmp_path / "a", "--lr", "nan")
    assert exit_.value.code == 2
    assert capsys.readouterr().err.endswith("srnn train --task mocap: error: argument --lr: expected a finite number, "
                                            "got 'nan'\n")
    assert mocap_train(tmp_path / "b", "--seq-length", "20", "--bptt", "50") == 2
    assert capsys.readouterr().err == ("srnn train --task mocap: error: --bptt 50 is longer than the window "
                                       "(--seq-length 20); expected --bptt <= 20 (0: the whole window)\n")


def test_help_without_a_task_lists_the_tasks(capsys):
    assert main(["train", "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: srnn train --task T [options]\n\ntasks: brain4cars, cad120, graph, mocap\n")
    assert main(["data", "check", "-h"]) == 0
    assert "tasks: brain4cars, cad120, graph, mocap" in capsys.readouterr().out


def test_python_dash_m_srnn_models_is_the_srnn_command():
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    r = subprocess.run([sys.executable, "-m", "srnn_models", "train", "--help"], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 0 and r.stdout.startswith("usage: srnn train --task T [options]"), r.stderr


def test_every_train_command_ends_with_one_json_line(tmp_path, capsys):
    runs = {
        "mocap": ["--preset", "tiny", "--synthetic", "--actions", "walking", "--iterations", "2", "--validate-every", "0"],
        "graph": ["--size", "tiny", "--seed-frames", "4", "--horizon", "3", "--iterations", "2"],
        "cad120": ["--size", "tiny", "--iterations", "2"],
        "brain4cars": ["--synthetic-sequences", "40", "--size", "tiny", "--iterations", "2"],
    }
    for task, argv in runs.items():
        assert main(["train", "--task", task, *argv, "--no-progress", "--json", "--out", str(tmp_path / task)]) == 0
        last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert isinstance(last, dict) and last, task
        assert main(["train", "--task", task, *argv, "--no-progress", "--out", str(tmp_path / f"{task}-2")]) == 0
        with pytest.raises(json.JSONDecodeError):  # without --json the last line is the human summary
            json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_render_shows_progress(tmp_path, capsys):
    rc = main(["render", "--task", "mocap", "--synthetic", "--actions", "walking", "--seed-frames", "2", "--horizon",
               "3", "--out", str(tmp_path / "pics")])
    assert rc == 0
    err = capsys.readouterr().err
    assert "fold S5: building zero-velocity" in err
    assert "forecast_zero-velocity_S5_walking_0.gif" in err and "5/5" in err  # the GIF's bar over its 5 frames
    from srnn_envs.mocap.skeleton import plot_error_vs_horizon
    import inspect

    assert inspect.signature(plot_error_vs_horizon).parameters["ylabel"].default == "mean Euler angle error (rad)"


def test_data_check_mocap_reports_the_copy(tmp_path, capsys):
    root = tmp_path / "h36m"
    data = write_h36m_root(root, ["S1", "S7"], ["walking", "eating"], frames=120)
    (root / "dataset" / "S7" / "eating_2.txt").unlink()
    assert main(["data", "check", "--task", "mocap", "--data-root", str(root), "--json", "--no-progress"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    from srnn_envs.mocap.data import ACTIONS
    from srnn_envs.mocap.graph import CONSTANT_COLUMNS

    assert list(report) == ["skeleton", "subjects", "frames", "columns", "constant_columns", "missing"]
    assert report["skeleton"] == "h36m"
    assert report["subjects"] == {"S1": {"eating": [1, 2], "walking": [1, 2]}, "S7": {"eating": [1], "walking": [1, 2]}}
    assert report["frames"] == 120 * (len(data) - 1) and report["columns"] == 99
    assert report["constant_columns"] == list(CONSTANT_COLUMNS)
    # subactions are whatever files exist: S7 eating is present (subaction 1); every other action of S1 and S7 and
    # every action of the skeleton's other subjects is missing
    others = [a for a in ACTIONS if a not in ("walking", "eating")]
    assert [f"dataset/S1/{a}_*.txt" for a in others] == [m for m in report["missing"] if m.startswith("dataset/S1/")]
    assert [f"dataset/S7/{a}_*.txt" for a in others] == [m for m in report["missing"] if m.startswith("dataset/S7/")]
    assert "dataset/S11/walking_*.txt" in report["missing"]
    assert main(["data", "check", "--task", "mocap", "--data-root", str(tmp_path / "none")]) == 2
    assert "no such folder" in capsys.readouterr().err


def test_a_folder_named_like_a_shipped_skeleton_in_the_working_folder_is_not_read(tmp_path, monkeypatch):
    # a user's data folder called h36m (or h36m_legs) beside them: the shipped names still mean the shipped files
    (tmp_path / "h36m").mkdir()
    (tmp_path / "h36m_legs").write_text("not a skeleton")
    monkeypatch.chdir(tmp_path)
    res = subprocess.run([sys.executable, "-c", "from srnn_envs.mocap.skeleton_file import load_skeleton as l;"
                          "print(l('h36m').name, l('h36m_legs').name)"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split() == ["h36m", "h36m_legs"]
    from srnn_envs.mocap.skeleton_file import SkeletonError, load_skeleton

    with pytest.raises(SkeletonError, match="no shipped skeleton of that name .*a file path needs a separator or .json"):
        load_skeleton("h36m_arms")


class _Evil:
    def __reduce__(self):
        return (os.system, ("touch PWNED",))


def test_a_checkpoint_holding_code_is_refused_not_run(tmp_path, monkeypatch):
    from srnn_models.train import load_checkpoint

    monkeypatch.chdir(tmp_path)
    bad = tmp_path / "evil.pt"
    torch.save({"model": {}, "payload": _Evil()}, bad)
    with pytest.raises(ValueError, match=r"evil.pt: not a srnn-gym checkpoint: it holds objects that are not weights"):
        load_checkpoint(bad)
    assert not (tmp_path / "PWNED").exists()
    for name, obj, what in (("list.pt", [1, 2], "got list"), ("tensor.pt", torch.zeros(3), "got Tensor"),
                            ("nomodel.pt", {"weights": 1}, "got a dict with keys \\['weights'\\]")):
        torch.save(obj, tmp_path / name)
        with pytest.raises(ValueError, match=f"{name}: not a srnn-gym checkpoint: expected a dict with 'model' "
                                             f"weights .*{what}"):
            load_checkpoint(tmp_path / name)


def test_a_checkpoint_with_numpy_arrays_still_loads(tmp_path):
    from srnn_models.train import load_checkpoint

    torch.save({"model": {"w": torch.ones(2)}, "extra": {"mean": np.arange(3.0), "n": np.int64(4)}}, tmp_path / "ok.pt")
    ck = load_checkpoint(tmp_path / "ok.pt")
    np.testing.assert_array_equal(ck["extra"]["mean"], np.arange(3.0))
    assert ck["extra"]["n"] == 4


def test_a_foreign_checkpoint_given_to_evaluate_names_the_file(tmp_path, capsys):
    torch.save([1, 2, 3], tmp_path / "foreign.pt")
    rc = main(["evaluate", "--task", "mocap", "--synthetic", "--actions", "walking", "--no-progress",
               "--predictor", f"srnn={tmp_path / 'foreign.pt'}"])
    assert rc == 2
    assert "foreign.pt: not a srnn-gym checkpoint: expected a dict with 'model' weights" in capsys.readouterr().err


@pytest.mark.parametrize("signame, status", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_stops_training_at_the_iteration_end_with_the_checkpoint_and_one_line(tmp_path, capsys, monkeypatch,
                                                                                       signame, status):
    import signal

    from srnn_models.train import Trainer

    real = Trainer.train_step

    def step(self, batch):
        out = real(self, batch)
        if self.iteration == 2:  # the third iteration is under way: the signal arrives mid-iteration
            os.kill(os.getpid(), getattr(signal, signame))
        return out

    monkeypatch.setattr(Trainer, "train_step", step)
    rc = mocap_train(tmp_path / "run", "--iterations", "50", "--checkpoint-every", "0")
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == status
    assert err[-1] == (f"srnn: stopped by {signame} at iteration 3; {tmp_path / 'run' / 'checkpoint.pt'} holds the "
                       "last state (--resume continues)")
    assert "Traceback" not in "\n".join(err)
    ck = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    assert ck["iteration"] == 3
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back


def test_resume_refuses_another_recipe_and_fewer_iterations_and_applies_more(tmp_path, capsys):
    out = tmp_path / "run"
    assert mocap_train(out, "--iterations", "5") == 0
    capsys.readouterr()
    assert mocap_train(out, "--iterations", "5", "--resume", "--lr", "0.5") == 2
    err = capsys.readouterr().err
    assert "was trained with another recipe (lr 0.003 -> 0.5)" in err and "start a new --out" in err
    assert mocap_train(out, "--iterations", "3", "--resume") == 2
    assert "has done 5 iterations already; --iterations 3 is below that" in capsys.readouterr().err
    assert mocap_train(out, "--iterations", "7", "--resume") == 0
    assert "warning: --resume: iterations changed from 5 to 7 (5 done)" in capsys.readouterr().err
    assert torch.load(out / "checkpoint.pt", weights_only=False)["iteration"] == 7


def test_a_second_graph_training_into_a_finished_run_is_refused(tmp_path, capsys):
    out = tmp_path / "g"
    assert main(["train", "--task", "graph", *GRAPH_TINY, "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["train", "--task", "graph", *GRAPH_TINY, "--out", str(out)]) == 2
    assert "checkpoint.pt exists: pass --resume to continue that run" in capsys.readouterr().err
    assert main(["train", "--task", "graph", *GRAPH_TINY, "--iterations", "3", "--out", str(out), "--resume"]) == 0


def test_one_command_per_out_folder_at_a_time_and_dead_writers_temporary_files_go(tmp_path, capsys):
    import fcntl

    out = tmp_path / "run"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = out / f".checkpoint.pt.tmp{int(dead.stdout)}"  # what a kill -9 inside a write leaves
    stale.write_bytes(b"")
    holder = open(out / ".srnn.lock", "a+")
    fcntl.flock(holder.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    holder.write("4242\n")
    holder.flush()
    try:
        assert mocap_train(out, "--iterations", "2") == 2
        err = capsys.readouterr().err
        assert f"--out {out}: another srnn command is writing there (pid 4242)" in err
        assert not (out / "checkpoint.pt").exists()
    finally:
        holder.close()
    assert mocap_train(out, "--iterations", "2") == 0
    assert not stale.exists() and not (out / ".srnn.lock").exists()
    assert (out / "checkpoint.pt").exists()


@pytest.mark.parametrize("task, predictor", [("graph", "last-value"), ("mocap", "zero-velocity")])
def test_every_evaluate_checks_the_device_before_any_work(task, predictor, capsys):
    rc = main(["evaluate", "--task", task, "--predictor", predictor, "--device", "tpu", "--no-progress"]
              + (["--synthetic", "--actions", "walking"] if task == "mocap" else []))
    assert rc == 2
    assert "device 'tpu': expected auto, cpu or cuda[:index]" in capsys.readouterr().err


def test_a_graph_file_declaring_a_giant_feature_size_names_the_file_and_allocates_nothing(tmp_path, capsys):
    g = {"node_types": {"a": {"features": 1000000000, "output": 2}}, "nodes": {"x": "a"}, "spatial_edges": [],
         "temporal_edges": [["x", "x"]]}
    (tmp_path / "big.json").write_text(json.dumps(g))
    assert main(["architecture", str(tmp_path / "big.json")]) == 2
    assert (f"{tmp_path / 'big.json'}: node type 'a': 'features' 1000000000 is past the largest size a graph may "
            "declare (1,000,000)") in capsys.readouterr().err


@pytest.mark.parametrize("task, variable, first_line", [
    ("cad120", "SRNN_CAD120_ROOT", "CAD-120 source: synthetic"),
    ("brain4cars", "SRNN_BRAIN4CARS_ROOT", "source: synthetic"),
    ("graph", "SRNN_GRAPH_ROOT", "graph source: "),
])
def test_synthetic_means_the_embedded_data_on_every_task(task, variable, first_line, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(variable, str(tmp_path / "nowhere"))  # a root that does not exist: --synthetic wins
    assert main(["data", "check", "--task", task, "--synthetic"]) == 0
    assert capsys.readouterr().out.startswith(first_line)
    if task == "graph":  # evaluate takes the same flag (the common options of every task)
        assert main(["evaluate", "--task", "graph", "--synthetic", "--predictor", "last-value", "--json"]) == 0
        assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["data"].endswith("oscillators")
