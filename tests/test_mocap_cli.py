"""`srnn train|evaluate --task mocap` end to end on the synthetic source, tiny configs (seconds each).

Training writes the metrics log and a checkpoint that evaluate rebuilds the model from; resume continues; evaluate
--json gives the documented shape for every predictor, and zero-velocity equals a direct metrics.py computation;
bad arguments give clear errors and exit status 2.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from srnn_models.cli import main

TINY = ["--preset", "tiny", "--no-progress", "--synthetic"]
ACTIONS = ["--actions", "walking,eating"]
HORIZONS = ["80", "160", "320", "400", "560", "1000"]


def train(out: Path, *extra: str) -> int:
    return main(["train", "--task", "mocap", *TINY, *ACTIONS, "--json", "--out", str(out), *extra])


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


# ------------------------------------------------------------------------------------------------------ evaluate
def evaluate(*args: str) -> int:
    return main(["evaluate", "--task", "mocap", "--synthetic", *ACTIONS, *args])


def direct_zero_velocity(actions: list[str]) -> dict[str, dict[str, float]]:
    """The zero-velocity row computed straight from metrics.py and protocol.py."""
    from srnn_envs.mocap.data import NormStats
    from srnn_envs.mocap.synthetic import synthetic_h36m
    from srnn_envs.mocap.metrics import at_horizons, euler_error, evaluation_ground_truth, mean_over_windows
    from srnn_envs.mocap.protocol import protocol_windows

    stats = NormStats.fit(list(synthetic_h36m(["S1", "S6", "S7", "S8", "S9", "S11"], actions).values()))
    test = synthetic_h36m(["S5"], actions)
    out = {}
    for a in actions:
        errs = []
        for w in protocol_windows(test, "S5", a):
            last = evaluation_ground_truth(w.seed[-1:], stats)
            errs.append(euler_error(np.repeat(last, w.target.shape[0], axis=0), evaluation_ground_truth(w.target, stats)))
        out[a] = {str(k): v for k, v in at_horizons(mean_over_windows(errs)).items()}
    return out


def test_zero_velocity_json_equals_direct_computation(capsys) -> None:
    assert evaluate("--predictor", "zero-velocity", "--json") == 0
    out = capsys.readouterr().out
    obj = last_json(out)
    assert obj["task"] == "mocap" and obj["subject"] == "S5"
    (r,) = obj["results"]
    assert set(r) == {"predictor", "metrics"} and r["predictor"] == "zero-velocity"
    errors = r["metrics"]["errors"]
    assert list(errors) == ["walking", "eating"]
    ref = direct_zero_velocity(["walking", "eating"])
    for a, row in ref.items():
        assert list(errors[a]) == HORIZONS
        for ms, v in row.items():
            # the env plays float32 observations; the metric itself is float64
            assert errors[a][ms] == pytest.approx(v, abs=1e-5), (a, ms)
    assert "walking" in out and "1000" in out  # the table is printed above the JSON line


def test_every_predictor_evaluates(trained, capsys) -> None:
    args = ["--predictor", "zero-velocity"]
    for name, ck in trained.items():
        args += ["--predictor", f"{name}={ck}"]
    assert evaluate(*args, "--json") == 0
    obj = last_json(capsys.readouterr().out)
    assert obj["subject"] == "S5"
    assert [r["predictor"] for r in obj["results"]] == ["zero-velocity", *(f"{n}={ck}" for n, ck in trained.items())]
    for r in obj["results"]:
        assert set(r) == {"predictor", "metrics"}
        for a in ("walking", "eating"):
            assert list(r["metrics"]["errors"][a]) == HORIZONS
            assert all(np.isfinite(v) and v >= 0 for v in r["metrics"]["errors"][a].values())
    # trained models predict something other than the last frame
    zv = obj["results"][0]["metrics"]["errors"]["walking"]
    assert any(r["metrics"]["errors"]["walking"] != zv for r in obj["results"][1:])


def test_checkpoint_folder_and_two_checkpoints_of_one_name(trained, capsys) -> None:
    ck = trained["erd"]
    assert evaluate("--predictor", f"erd={ck}", "--predictor", f"erd={ck.parent}", "--json") == 0
    out = capsys.readouterr().out
    a, b = last_json(out)["results"]
    assert a["predictor"] == f"erd={ck}" and b["predictor"] == f"erd={ck.parent}"
    assert a["metrics"] == b["metrics"]
    assert f"erd={ck.parent}" in out  # a name given twice is titled by its checkpoint in the table


def test_trainable_predictor_without_checkpoint_is_trained_first(capsys) -> None:
    assert evaluate("--predictor", "erd", "--preset", "tiny", "--size", "tiny", "--iterations", "2", "--json",
                    "--no-progress") == 0
    (r,) = last_json(capsys.readouterr().out)["results"]
    assert r["predictor"] == "erd" and all(np.isfinite(v) for v in r["metrics"]["errors"]["walking"].values())


@pytest.mark.parametrize(
    "args, message",
    [
        (["--predictor", "gpt"], "unknown predictor 'gpt' for task 'mocap'"),
        (["--predictor", "zero-velocity=x.pt"], "'zero-velocity' takes no checkpoint"),
        (["--predictor", "srnn=/nonexistent/checkpoint.pt"], "no such checkpoint"),
    ],
)
def test_bad_evaluate_arguments(args, message, capsys) -> None:
    try:
        code = evaluate(*args)
    except SystemExit as exit_:  # a bad --predictor is a usage error (argparse)
        code = exit_.code
    assert code == 2
    err = capsys.readouterr().err
    assert "srnn evaluate --task mocap: error:" in err and message in err


def test_checkpoint_of_another_model_is_refused(trained, capsys, tmp_path) -> None:
    assert evaluate("--predictor", f"srnn={trained['erd']}") == 2
    assert "holds a 'erd' model, not 'srnn'" in capsys.readouterr().err
    junk = tmp_path / "junk.pt"
    junk.write_text("not a checkpoint")
    assert evaluate("--predictor", f"srnn={junk}") == 2
    assert "not a readable checkpoint" in capsys.readouterr().err


def test_bad_train_arguments(tmp_path, capsys) -> None:
    assert train(tmp_path / "a", "--train-subjects", "S1,S5") == 2
    assert "is held out" in capsys.readouterr().err
    assert train(tmp_path / "b", "--noise", "lots") == 2
    assert "--noise 'lots'" in capsys.readouterr().err
    assert train(tmp_path / "c", "--model", "erd", "--zero-init") == 2
    assert "--zero-init needs --residual" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train(tmp_path / "d", "--model", "zero-velocity")
    assert "invalid choice" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train(tmp_path / "e", "--iterations", "0")
    assert "expected a value > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train(tmp_path / "e", "--bptt", "-1")
    assert "expected a value >= 0, got '-1'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train(tmp_path / "e", "--lr", "fast")
    assert "expected a float, got 'fast'" in capsys.readouterr().err
    rc = main(["train", "--task", "mocap", "--preset", "tiny", "--data-root", str(tmp_path / "nowhere"), "--out", str(tmp_path / "f")])
    assert rc == 2 and "no such directory" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------- real file format
def write_h36m_root(root: Path, subjects: list[str], actions: list[str]) -> None:
    """A root in the real layout (ROOT/dataset/S{n}/{action}_{k}.txt, 99 comma-separated values per line)."""
    from srnn_envs.mocap.synthetic import synthetic_h36m

    for (s, a, k), frames in synthetic_h36m(subjects, actions, frames=500).items():
        d = root / "dataset" / s
        d.mkdir(parents=True, exist_ok=True)
        np.savetxt(d / f"{a}_{k}.txt", frames, delimiter=",", fmt="%.8f")


def test_real_layout_missing_files_need_skip_missing(tmp_path, capsys) -> None:
    root = tmp_path / "h36m"
    write_h36m_root(root, ["S1", "S5"], ["walking", "eating"])
    write_h36m_root(root, ["S6"], ["walking"])
    base = ["train", "--task", "mocap", "--preset", "tiny", "--no-progress", "--data-root", str(root),
            "--train-subjects", "S1,S6", "--actions", "walking,eating", "--iterations", "2"]
    assert main([*base, "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    # the subactions are whatever files exist: a (subject, action) with no file at all is what is missing
    assert "1 training file(s) missing" in err and "dataset/S6/eating_*.txt" in err and "--skip-missing" in err
    assert main([*base, "--skip-missing", "--out", str(tmp_path / "b")]) == 0
    assert "training without them: dataset/S6/eating_*.txt" in capsys.readouterr().err
    ck = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    assert ck["extra"]["source"] == "h36m" and ck["extra"]["missing"] == [["S6", "eating", None]]
    rc = main(["evaluate", "--task", "mocap", "--data-root", str(root), "--train-subjects", "S1", "--actions",
               "walking,eating", "--predictor", f"srnn={tmp_path / 'b' / 'checkpoint.pt'}", "--json"])
    assert rc == 0 and set(last_json(capsys.readouterr().out)["results"][0]["metrics"]["errors"]) == {"walking", "eating"}
    rc = main(["evaluate", "--task", "mocap", "--data-root", str(root), "--subject", "S11", "--predictor", "zero-velocity",
               "--train-subjects", "S1", "--actions", "walking"])
    assert rc == 2 and "S11/walking_*.txt (expected at least one subaction)" in capsys.readouterr().err


def test_existing_checkpoint_needs_resume(tmp_path, capsys) -> None:
    assert train(tmp_path / "run", "--iterations", "2", "--validate-every", "0") == 0
    assert train(tmp_path / "run", "--iterations", "2", "--validate-every", "0") == 2
    assert "pass --resume" in capsys.readouterr().err


def test_render_writes_gif_and_plots(trained, tmp_path, capsys) -> None:
    from PIL import Image

    rc = main(["render", "--task", "mocap", "--synthetic", "--actions", "walking", "--predictor", "zero-velocity",
               "--predictor", f"rgru={trained['rgru']}", "--seed-frames", "5", "--horizon", "6", "--out", str(tmp_path)])
    assert rc == 0
    gif = tmp_path / "forecast_rgru_S5_walking_0.gif"
    with Image.open(gif) as im:
        assert im.n_frames == 11  # 5 seed frames + 6 forecast frames
    for plot in ("error_vs_horizon_S5.png", "error_vs_horizon_S5_walking.png"):
        with Image.open(tmp_path / plot) as im:
            assert im.format == "PNG" and im.size[0] > 100 and np.asarray(im.convert("L")).std() > 0, plot
    assert not (tmp_path / "forecast_zero-velocity_S5_walking_0.gif").exists()
    assert main(["render", "--task", "mocap", "--synthetic", "--actions", "walking", "--window", "9",
                 "--out", str(tmp_path)]) == 2
    assert "--window must be 0..7" in capsys.readouterr().err


# ------------------------------------------------------------------------- model selection, --actions all, device
def test_training_never_reads_the_test_subject(tmp_path, capsys) -> None:
    # the test subject's files are unreadable: training (statistics, validation) must not open them
    root = tmp_path / "h36m"
    write_h36m_root(root, ["S1", "S6"], ["walking"])
    bad = root / "dataset" / "S5"
    bad.mkdir(parents=True)
    for k in (1, 2):
        (bad / f"walking_{k}.txt").write_text("not, a, motion file\n")
    out = tmp_path / "run"
    rc = main(["train", "--task", "mocap", "--preset", "tiny", "--no-progress", "--data-root", str(root), "--subject", "S5",
               "--train-subjects", "S1,S6", "--actions", "walking", "--iterations", "10", "--validate-every", "5",
               "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    err = capsys.readouterr().err
    assert "from the last 10% of the 4 training files (held out from training)" in err
    rows = [json.loads(ln) for ln in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows if "val_loss" in r] == [5, 10]
    best = torch.load(out / "best.pt", weights_only=False)
    vals = {r["iteration"]: r["val_loss"] for r in rows if "val_loss" in r}
    assert best["iteration"] == min(vals, key=vals.get) and best["val_loss"] == min(vals.values())
    assert best["extra"]["subject"] == "S5" and best["extra"]["train_subjects"] == ["S1", "S6"]
    # evaluation is what reads S5, and says what is wrong with it
    rc = main(["evaluate", "--task", "mocap", "--data-root", str(root), "--subject", "S5", "--actions", "walking",
               "--train-subjects", "S1,S6", "--predictor", f"srnn={out}"])
    assert rc == 2 and "S5/walking_1.txt" in capsys.readouterr().err


def test_a_validation_subject_is_held_out_of_training_and_statistics(tmp_path, capsys) -> None:
    """``--val-subject S7``: S7's files validate (whole, its windows from their start) and are neither trained on
    nor in the normalisation statistics; the test subject stays unread; bad choices are clear errors."""
    from srnn_envs.mocap.data import NormStats, read_h36m_file

    root = tmp_path / "h36m"
    write_h36m_root(root, ["S1", "S6", "S7"], ["walking"])
    out = tmp_path / "run"
    base = ["train", "--task", "mocap", "--preset", "tiny", "--no-progress", "--data-root", str(root), "--subject", "S5",
            "--actions", "walking", "--iterations", "6", "--validate-every", "3"]
    rc = main(base + ["--train-subjects", "S1,S6,S7", "--val-subject", "S7", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    err = capsys.readouterr().err
    assert "windows from the 2 files of validation subject S7 (held out from training)" in err
    best = torch.load(out / "best.pt", weights_only=False)
    extra = best["extra"]
    assert extra["train_subjects"] == ["S1", "S6"] and extra["val_subject"] == "S7" and extra["val_fraction"] is None
    files = [root / "dataset" / s / f"walking_{k}.txt" for s in ("S1", "S6") for k in (1, 2)]
    want = NormStats.fit([read_h36m_file(f) for f in files])
    assert np.array_equal(np.asarray(extra["stats"]["mean"]), want.mean)
    rows = [json.loads(ln) for ln in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows if "val_loss" in r] == [3, 6]
    # a validation subject outside --train-subjects is read for validation only
    assert main(base + ["--train-subjects", "S1,S6", "--val-subject", "7", "--out", str(tmp_path / "r2")]) == 0
    assert torch.load(tmp_path / "r2" / "best.pt", weights_only=False)["extra"]["train_subjects"] == ["S1", "S6"]
    capsys.readouterr()
    for extra_args, message in (
        (["--val-subject", "S5"], "--val-subject S5 is the test subject"),
        (["--train-subjects", "S7", "--val-subject", "S7"], "no training subject left"),
        (["--train-subjects", "S1", "--val-subject", "S9"], "S9/walking_*.txt"),
        (["--train-subjects", "S1", "--val-subject", "S9", "--skip-missing"], "--val-subject S9: no file of actions ['walking']"),
        (["--train-subjects", "S1", "--val-subject", "S7", "--validate-every", "0"], "needs validation"),
    ):
        assert main(base + extra_args + ["--out", str(tmp_path / "bad")]) == 2, extra_args
        assert message in capsys.readouterr().err, extra_args


def test_validation_tail_needs_room(tmp_path, capsys) -> None:
    rc = train(tmp_path / "run", "--iterations", "2", "--validate-every", "1", "--val-horizon", "600")
    assert rc == 2 and "cannot hold a validation tail" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train(tmp_path / "run", "--val-fraction", "0.7")
    assert "expected a fraction in [0, 0.5)" in capsys.readouterr().err


def test_run_folder_means_best_weights(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert train(out, "--iterations", "8", "--validate-every", "2") == 0
    summary = last_json(capsys.readouterr().out)
    assert summary["best"] == str(out / "best.pt") and summary["best_iteration"] in (2, 4, 6, 8)
    rc = main(["evaluate", "--task", "mocap", "--synthetic", *ACTIONS, "--predictor", f"srnn={out}",
               "--predictor", f"srnn={out / 'best.pt'}", "--predictor", f"srnn={out / 'checkpoint.pt'}", "--json"])
    assert rc == 0
    folder, best, last = last_json(capsys.readouterr().out)["results"]
    assert folder["metrics"] == best["metrics"]
    if summary["best_iteration"] != 8:
        assert best["metrics"] != last["metrics"]


def test_actions_all_trains_on_every_file_present_and_evaluates_with_an_average(tmp_path, capsys) -> None:
    root = tmp_path / "h36m"
    write_h36m_root(root, ["S1", "S5"], ["walking", "eating"])
    write_h36m_root(root, ["S6"], ["walking"])
    out = tmp_path / "run"
    rc = main(["train", "--task", "mocap", "--preset", "tiny", "--no-progress", "--data-root", str(root), "--subject",
               "S5", "--train-subjects", "S1,S6", "--actions", "all", "--iterations", "3", "--out", str(out)])
    assert rc == 0
    err = capsys.readouterr().err
    assert "training file(s) missing, training without them" in err and "S6/eating_*" in err and "S1/smoking_*" in err
    ck = torch.load(out / "checkpoint.pt", weights_only=False)
    assert ck["extra"]["actions"] == ["eating", "walking"]
    assert ["S6", "eating", None] in ck["extra"]["missing"]  # no subaction of the pair exists
    rc = main(["evaluate", "--task", "mocap", "--data-root", str(root), "--subject", "S5", "--actions", "all", "--skip-missing",
               "--predictor", "zero-velocity", "--predictor", f"srnn={out}", "--json"])
    assert rc == 0
    captured = capsys.readouterr()
    assert "S5 lacks test files of 13 action(s), not evaluated" in captured.err
    assert "average over 2 actions:" in captured.out
    for r in last_json(captured.out)["results"]:
        errors, average = r["metrics"]["errors"], r["metrics"]["average"]
        assert set(errors) == {"eating", "walking"} and list(average) == HORIZONS
        for ms in HORIZONS:
            assert average[ms] == pytest.approx((errors["eating"][ms] + errors["walking"][ms]) / 2, abs=2e-6)


def test_unknown_action_is_refused(tmp_path, capsys) -> None:
    assert train(tmp_path / "run", "--actions", "walking,dancing") == 2
    assert "--actions: unknown action(s) 'dancing'; the actions of skeleton h36m are" in capsys.readouterr().err


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error without CUDA")
def test_device_cuda_without_cuda_is_a_clear_error(tmp_path, capsys) -> None:
    assert train(tmp_path / "run", "--iterations", "2", "--device", "cuda") == 2
    assert "CUDA is not available" in capsys.readouterr().err
    assert evaluate("--predictor", "zero-velocity", "--device", "cuda") == 2
    assert "CUDA is not available" in capsys.readouterr().err


def test_device_cpu_and_amp_train_and_evaluate(tmp_path, capsys) -> None:
    from srnn_models.train import bf16_autocast_problem

    problem = bf16_autocast_problem(torch.device("cpu"))
    if problem is not None:
        pytest.skip(f"this CPU cannot run bf16 recurrent layers ({problem})")
    out = tmp_path / "run"
    assert train(out, "--iterations", "4", "--validate-every", "2", "--device", "cpu", "--amp") == 0
    summary = last_json(capsys.readouterr().out)
    assert summary["device"] == "cpu" and np.isfinite(summary["train_loss"])
    assert evaluate("--predictor", f"srnn={out}", "--device", "auto", "--json") == 0
    assert np.isfinite(last_json(capsys.readouterr().out)["results"][0]["metrics"]["errors"]["walking"]["80"])


def test_amp_where_bf16_cannot_run_is_one_line_before_the_data(tmp_path, capsys, monkeypatch) -> None:
    import srnn_models.devices as train_mod

    monkeypatch.setitem(train_mod._BF16_PROBES, "cpu", "could not create a primitive descriptor")
    assert train(tmp_path / "run", "--iterations", "4", "--device", "cpu", "--amp") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("srnn train --task mocap: error: --amp: bf16 autocast cannot run here")
    assert not (tmp_path / "run" / "checkpoint.pt").exists()


def test_tail_validator_equals_a_direct_euler_computation() -> None:
    # zero-velocity on the held-out tails: the validator's batched closed loop equals metrics.euler_error per window
    from srnn_envs.mocap.data import NormStats, downsample
    from srnn_envs.mocap.graph import mocap_graph
    from srnn_envs.mocap.metrics import euler_error, evaluation_ground_truth
    from srnn_envs.mocap.synthetic import synthetic_h36m
    from srnn_models.baselines import build_model
    from srnn_envs.mocap.protocol import hold_out_tails
    from srnn_models.motion import tail_validator

    data = synthetic_h36m(["S1", "S6"], ["walking", "eating"], seed=0)
    stats = NormStats.fit(list(data.values()))
    graph = mocap_graph(stats)
    heads, tails = hold_out_tails(data, 0.1, 50 + 25, 49)
    assert all(len(heads[k]) + len(tails[k]) == len(data[k]) for k in data)
    assert all(len(t) >= 150 for t in tails.values())
    validate = tail_validator(tails, stats, graph, 25)
    errors = []
    for frames in tails.values():
        x = downsample(frames)
        for k in range(min(2, len(x) // 75)):
            w = x[k * 75 : (k + 1) * 75]
            last = evaluation_ground_truth(w[49:50], stats)
            errors.append(euler_error(np.repeat(last, 25, axis=0), evaluation_ground_truth(w[50:], stats)))
    assert validate.windows == len(errors) > 0
    assert validate(build_model("zero-velocity", graph)) == pytest.approx(float(np.mean(errors)), rel=1e-6)


def test_tail_validator_per_action_weighs_every_action_the_same() -> None:
    # the per-action score is the mean of the actions' own scores, whatever their number of windows
    from srnn_envs.mocap.data import NormStats
    from srnn_envs.mocap.graph import mocap_graph
    from srnn_envs.mocap.synthetic import synthetic_h36m
    from srnn_models.baselines import build_model
    from srnn_envs.mocap.protocol import hold_out_tails
    from srnn_models.motion import tail_validator

    data = synthetic_h36m(["S1", "S6", "S7"], ["walking"], seed=0)
    data.update(synthetic_h36m(["S1"], ["eating"], seed=1))
    stats = NormStats.fit(list(data.values()))
    graph = mocap_graph(stats)
    _, tails = hold_out_tails(data, 0.1, 50 + 25, 49)
    zv = build_model("zero-velocity", graph)
    per = {a: tail_validator({k: v for k, v in tails.items() if k[1] == a}, stats, graph, 25) for a in ("walking", "eating")}
    assert per["walking"].windows > per["eating"].windows
    balanced = tail_validator(tails, stats, graph, 25, per_action=True)
    assert balanced(zv) == pytest.approx((per["walking"](zv) + per["eating"](zv)) / 2, rel=1e-6)
    np.testing.assert_allclose(balanced(zv, per_frame=True),
                               (per["walking"](zv, per_frame=True) + per["eating"](zv, per_frame=True)) / 2, rtol=1e-6)
    assert tail_validator(tails, stats, graph, 25)(zv) != pytest.approx(balanced(zv), rel=1e-6)


def test_balance_actions_and_weight_decay_reach_the_sampler_and_optimizer(tmp_path) -> None:
    import argparse

    from srnn_models.motion_task import fit
    from srnn_models.tasks.mocap import _add_train_arguments

    p = argparse.ArgumentParser()
    _add_train_arguments(p)
    options = [*TINY, "--actions", "all", "--iterations", "2", "--validate-every", "1"]
    plain = fit(p.parse_args([*options, "--out", str(tmp_path / "a")]))["trainer"]
    r = fit(p.parse_args([*options, "--out", str(tmp_path / "b"), "--balance-actions", "--weight-decay", "1e-3",
                          "--val-score", "actions"]))
    trainer, extra = r["trainer"], r["extra"]
    assert plain.optimizer.param_groups[0]["weight_decay"] == 0.0
    assert trainer.optimizer.param_groups[0]["weight_decay"] == 1e-3
    assert extra["settings"]["balance_actions"] is True and extra["settings"]["val_score"] == "actions"
    # every action's sequences together are drawn equally often (by windows without the flag)
    assert plain.sample_batch.groups is None
    groups = np.array(trainer.sample_batch.groups)
    assert sorted(set(groups)) == sorted(extra["actions"]) and len(extra["actions"]) == 15
    for a in extra["actions"]:
        assert trainer.sample_batch.weights[groups == a].sum() == pytest.approx(1 / 15)
    # the quick preset balances the actions and selects on the per-action mean
    quick = fit(p.parse_args(["--preset", "quick", "--size", "tiny", "--synthetic", "--no-progress", "--iterations", "1",
                              "--out", str(tmp_path / "c")]))
    assert quick["trainer"].sample_batch.groups is not None
    assert quick["extra"]["settings"]["val_score"] == "actions" and quick["extra"]["settings"]["plateau_patience"] == 2


def test_velocity_inputs_train_record_and_evaluate(tmp_path, capsys) -> None:
    """--inputs reaches the model, the checkpoint records it, evaluate rebuilds it from the run folder (the best
    validation weights) and plays it; resuming with other inputs is refused; the presets default to pose but for the
    quick preset's S-RNN, and the frame baselines read the pose whatever the preset."""
    import argparse

    from srnn_models.motion_task import PRESETS, _settings
    from srnn_models.tasks.mocap import _add_train_arguments

    assert {n: p["inputs"] for n, p in PRESETS.items()} == {"paper": "pose", "quick": "velocity", "tiny": "pose"}
    parser = argparse.ArgumentParser()
    _add_train_arguments(parser)
    for model, want in (("srnn", "velocity"), ("srnn-noedge", "velocity"), ("rgru", "pose"), ("erd", "pose")):
        assert _settings(parser.parse_args(["--preset", "quick", "--model", model, "--out", "x"]))["inputs"] == want
    assert _settings(parser.parse_args(["--preset", "quick", "--model", "rgru", "--inputs", "both", "--out", "x"]))[
        "inputs"] == "both"
    out = tmp_path / "vel"
    assert train(out, "--inputs", "velocity", "--residual", "--own-predictions", "--iterations", "4",
                 "--validate-every", "2") == 0
    ck = torch.load(out / "best.pt", weights_only=False)
    assert ck["extra"]["spec"]["config"]["inputs"] == "velocity" and ck["extra"]["settings"]["inputs"] == "velocity"
    capsys.readouterr()
    assert evaluate("--predictor", "zero-velocity", "--predictor", f"srnn={out}", "--json") == 0
    zv, srnn = last_json(capsys.readouterr().out)["results"]
    assert all(np.isfinite(v) for v in srnn["metrics"]["errors"]["walking"].values())
    assert srnn["metrics"]["errors"]["walking"] != zv["metrics"]["errors"]["walking"]
    assert train(out, "--inputs", "both", "--residual", "--own-predictions", "--iterations", "5",
                 "--validate-every", "2", "--resume") == 2
    assert "resume with the options of the first run" in capsys.readouterr().err
    # a run from before the option (its spec has no "inputs") resumes as the pose model it is
    old = tmp_path / "old"
    assert train(old, "--iterations", "2", "--validate-every", "0") == 0
    ck = torch.load(old / "checkpoint.pt", weights_only=False)
    del ck["extra"]["spec"]["config"]["inputs"]
    del ck["extra"]["spec"]["config"]["edge_dropout"]  # and from before --edge-dropout (make run resumes its run)
    torch.save(ck, old / "checkpoint.pt")
    assert train(old, "--iterations", "3", "--validate-every", "0", "--resume") == 0
    assert train(old, "--iterations", "4", "--validate-every", "0", "--resume", "--inputs", "velocity") == 2


def test_train_without_a_preset_takes_the_quick_recipe_on_a_cpu_and_paper_prints_its_estimate(tmp_path, capsys):
    assert main(["train", "--task", "mocap", "--synthetic", "--size", "tiny", "--iterations", "1", "--validate-every",
                 "0", "--no-progress", "--actions", "walking", "--device", "cpu", "--out", str(tmp_path / "q")]) == 0
    err = capsys.readouterr().err
    assert "no --preset given: the quick recipe for this device" in err
    ck = torch.load(tmp_path / "q" / "checkpoint.pt", weights_only=False)
    assert ck["extra"]["settings"]["branch_guard"] is True  # the quick preset's
    assert main(["train", "--task", "mocap", "--synthetic", "--preset", "paper", "--size", "tiny", "--iterations", "1",
                 "--validate-every", "0", "--no-progress", "--actions", "walking", "--device", "cpu",
                 "--out", str(tmp_path / "p")]) == 0
    assert re.search(r"--preset paper on a CPU: about [0-9.]+ s per iteration here, so about [0-9.]+ (minutes|hours) "
                     r"for 1 iterations", capsys.readouterr().err)


def test_the_paper_estimate_moves_none_of_the_runs_draws(tmp_path, monkeypatch):
    # the estimate's forward passes draw dropout masks; the trained weights are those of a run without it
    import srnn_models.motion_task as mt

    base = ["train", "--task", "mocap", "--synthetic", "--preset", "paper", "--size", "tiny", "--iterations", "2",
            "--validate-every", "0", "--no-progress", "--actions", "walking", "--device", "cpu", "--dropout", "0.3"]
    assert main([*base, "--out", str(tmp_path / "with")]) == 0
    monkeypatch.setattr(mt, "estimate_iteration_seconds", lambda trainer, sampler: None)
    assert main([*base, "--out", str(tmp_path / "without")]) == 0
    a = torch.load(tmp_path / "with" / "checkpoint.pt", weights_only=False)["model"]
    b = torch.load(tmp_path / "without" / "checkpoint.pt", weights_only=False)["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
