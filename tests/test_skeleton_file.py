"""Skeleton files (srnn_envs/mocap/skeleton_file.py): Human3.6M's as data with today's numbers, validation errors
naming the file and the field, and a second, small skeleton with its own data (another column count, node count
and layout) read, trained, evaluated and rendered end to end through the CLI and gymnasium.make."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from srnn_envs.mocap import data as mdata
from srnn_envs.mocap import graph as mgraph
from srnn_envs.mocap.skeleton_file import SKELETON_DIR, SkeletonError, load_skeleton

REPO = Path(__file__).resolve().parents[1]


def last_json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


# ------------------------------------------------------------------------------------------------ Human3.6M
def test_h36m_file_holds_the_facts_the_code_used_to_hard_code():
    sk = load_skeleton()
    assert (sk.name, sk.columns, sk.frame_rate, sk.target_rate, sk.step) == ("h36m", 99, 50, 25, 2)
    assert sk.train_subjects == ("S1", "S6", "S7", "S8", "S9", "S11") and sk.test_subject == "S5"
    assert sk.type_names == ("torso", "arm", "leg") and len(sk.constant_columns) == 45
    assert mgraph.NODE_COLUMNS["right_arm"] == [*range(75, 82), 84, 85, 86]
    assert mgraph.NODE_COLUMNS["left_leg"] == [21, 22, 23, 24, 27, 28, 29, 30]
    assert sk.joints.count == 32 and sk.joints.rotation_columns[5] == 18 and sk.joints.index("head") == 14
    assert mdata.h36m_path("/r", 5, "walking", 2) == Path("/r/dataset/S5/walking_2.txt")
    # the example files are the package's own (package data: an installed package reads them too)
    for name in ("h36m", "h36m_legs"):
        assert (REPO / "examples" / "skeletons" / f"{name}.json").read_bytes() == (SKELETON_DIR / f"{name}.json").read_bytes()
    assert "mocap/skeletons/*.json" in (REPO / "pyproject.toml").read_text()
    legs = load_skeleton("h36m_legs")
    assert legs.type_names == ("torso", "arm", "right_leg", "left_leg") and legs.nodes == sk.nodes


def test_default_skeleton_keeps_todays_zero_velocity_table_and_windows(capsys):
    """The numbers of the synthetic S5 protocol before skeleton files existed (srnn evaluate --task mocap
    --synthetic --predictor zero-velocity --json at commit a51e34b)."""
    from srnn_models.cli import main

    assert main(["evaluate", "--task", "mocap", "--synthetic", "--predictor", "zero-velocity", "--json"]) == 0
    errors = last_json(capsys.readouterr().out)["results"][0]["metrics"]["errors"]
    assert errors["walking"] == {"80": 0.499269, "160": 0.906794, "320": 1.380197, "400": 1.579971, "560": 1.729428,
                                 "1000": 1.095512}
    assert errors["discussion"] == {"80": 0.129817, "160": 0.233824, "320": 0.431021, "400": 0.469216,
                                    "560": 0.463544, "1000": 0.518206}
    from srnn_envs.mocap.env import MocapForecastTask

    task = MocapForecastTask(actions=["walking"], protocol=True)
    assert [(w.subaction, w.draw) for w in task.windows] == list(zip([1, 2] * 4, [402, 374, 63, 156, 323, 305, 443, 121]))


@pytest.mark.realdata
def test_real_s11_table_and_windows_are_todays(real_data_root, capsys):
    from srnn_envs.mocap.env import MocapForecastTask
    from srnn_models.cli import main

    root = real_data_root("SRNN_H36M_ROOT", "h36m")
    if len(load_skeleton().find(root, "S11", "walking")) < 2:
        pytest.skip(f"{root} has no S11 walking files")
    task = MocapForecastTask(data_root=root, subject="S11", actions=["walking"], protocol=True)
    assert [w.draw for w in task.windows] == [402, 374, 63, 156, 305, 121, 332, 414]
    assert main(["evaluate", "--task", "mocap", "--data-root", str(root), "--subject", "S11", "--actions", "walking",
                 "--skip-missing", "--predictor", "zero-velocity", "--json"]) == 0
    errors = last_json(capsys.readouterr().out)["results"][0]["metrics"]["errors"]
    assert errors["walking"] == {"80": 0.480854, "160": 0.764619, "320": 1.173909, "400": 1.269323, "560": 1.33569,
                                 "1000": 1.406922}


# ------------------------------------------------------------------------------------------------ validation
def base_spec() -> dict:
    return json.loads((SKELETON_DIR / "h36m.json").read_text())


def _edit(fn):
    d = base_spec()
    fn(d)
    return d


@pytest.mark.parametrize(
    "edit, field, message",
    [
        (lambda d: d["nodes"]["torso"].update(columns=[[0, 5], [36, 99]]), "nodes.torso.columns", "goes past the 99 columns"),
        (lambda d: d["nodes"]["torso"].update(columns=[]), "nodes.torso.columns", "at least one inclusive column range"),
        (lambda d: d["nodes"]["left_leg"].update(columns=[[21, 24], [12, 12]]), "nodes.left_leg", "column 12 is also in node 'right_leg'"),
        (lambda d: d["spatial_edges"].append(["torso", "tail"]), "spatial_edges", "missing node 'tail'"),
        (lambda d: d["nodes"]["left_arm"].update(columns=[[51, 57], [60, 61]]), "nodes.left_arm.columns",
         "9 columns, but node 'right_arm' of the same type 'arm' has 10"),
        (lambda d: d.update(frame_rate=1e308), "frame_rate", "beyond any capture system; expected at most 100000"),
        (lambda d: d.update(layout="dataset/{subject}/{action}.txt"), "layout", "has no {subaction}"),
        (lambda d: d.update(target_rate=20), "target_rate", "must be a whole number"),
        (lambda d: d["joints"].update(parents=d["joints"]["parents"][:-1]), "joints.offsets", "expected 31 bone offsets"),
        (lambda d: d.update(test_subject="S1"), "test_subject", "also in train_subjects"),
    ],
    ids=["range-past-columns", "no-columns", "overlap", "edge-to-missing-node", "type-widths", "frame-rate", "layout",
         "rates", "joints", "subjects"],
)
def test_bad_skeleton_files_name_the_file_and_the_field(tmp_path, edit, field, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_edit(edit)))
    with pytest.raises(SkeletonError) as err:
        load_skeleton(path)
    assert str(err.value).startswith(f"{path}: {field}: ") and message in str(err.value)


def test_unreadable_and_unknown_skeletons(tmp_path):
    (tmp_path / "x.json").write_text("{\n  \"name\": \"x\",\n  oops\n}")
    with pytest.raises(SkeletonError, match=r"x.json:3: not valid JSON"):
        load_skeleton(tmp_path / "x.json")
    with pytest.raises(SkeletonError, match="no such skeleton file .*shipped skeletons: h36m, h36m_legs"):
        load_skeleton(tmp_path / "none.json")
    d = base_spec()
    d["colour"] = "red"
    with pytest.raises(SkeletonError, match=r"unknown field\(s\) \['colour'\]"):
        load_skeleton(d)


def test_data_files_must_match_the_skeleton(tmp_path):
    sk = small_skeleton(tmp_path)
    write_small_data(tmp_path / "data", sk)
    bad = tmp_path / "data" / "train" / "wave" / "wave_1.txt"
    bad.write_text("\n".join(",".join(["0.1"] * 26) for _ in range(4)))  # 26 values per line, the skeleton has 27
    with pytest.raises(mdata.H36MFormatError, match=rf"{bad}:1: 26 columns, expected 27"):
        mdata.check_h36m(tmp_path / "data", sk)
    # a column in no node that varies in the training data: named
    write_small_data(tmp_path / "data", sk, vary=(7,))
    with pytest.raises(SkeletonError, match=r"small.json: nodes: column\(s\) \[7\] belong to no node but vary"):
        mdata.check_h36m(tmp_path / "data", sk)


# --------------------------------------------------------------------------------------- a second skeleton
SMALL_ACTIONS = ("wave", "hop")


def small_skeleton(tmp_path: Path) -> "object":
    """27 columns (root + 7 joints), 3 nodes of 2 types, a train/test layout with the action as a folder."""
    spec = {
        "name": "small", "columns": 27, "frame_rate": 30, "target_rate": 15,
        "layout": "{subject}/{action}/{action}_{subaction}.txt",
        "actions": list(SMALL_ACTIONS), "train_subjects": ["train"], "test_subject": "test",
        "metric_ignore": [0, 1, 2, 3, 4, 5],
        "nodes": {"body": {"type": "body", "columns": [[0, 5], [9, 11]]},
                  "left": {"type": "limb", "columns": [[12, 14], [18, 19]]},
                  "right": {"type": "limb", "columns": [[15, 17], [21, 22]]}},
        "spatial_edges": [["body", "left"], ["body", "right"]],
        "joints": {"parents": [-1, 0, 1, 1, 2, 3, 4, 5],
                   "offsets": [[0, 0, 0], [0, 100, 0], [-50, 0, 0], [50, 0, 0], [0, -80, 0], [0, -80, 0],
                               [0, -60, 0], [0, -60, 0]],
                   "rotation_columns": "3+3j", "names": ["root", "chest", "l_sh", "r_sh", "l_el", "r_el", "l_ha", "r_ha"]},
    }
    path = tmp_path / "small.json"
    path.write_text(json.dumps(spec, indent=1))
    return load_skeleton(path)


def write_small_data(root: Path, sk, frames: int = 400, vary: tuple[int, ...] = ()) -> None:
    """Coupled sinusoids in the node columns (the right limb follows the left one, delayed), zeros elsewhere;
    the train subject has subactions 1, 2 and 3, the test subject only 1."""
    t = np.arange(frames) / sk.frame_rate
    for subject, subs in (("train", (1, 2, 3)), ("test", (1,))):
        for a, action in enumerate(SMALL_ACTIONS):
            for k in subs:
                rng = np.random.default_rng([a, k, len(subject)])
                phase = 2 * np.pi * (0.6 + 0.3 * a) * t + rng.uniform(0, 6)
                x = np.zeros((frames, sk.columns))
                for j, c in enumerate(sk.nodes["left"]):
                    x[:, c] = 0.4 * np.sin(phase - 0.3 * j) + 0.01 * rng.normal(size=frames)
                for j, c in enumerate(sk.nodes["right"]):
                    x[:, c] = 0.4 * np.sin(phase - 0.3 * j - 1.0) + 0.01 * rng.normal(size=frames)
                for j, c in enumerate(sk.nodes["body"]):
                    x[:, c] = 0.1 * np.sin(0.5 * phase + j) + 0.01 * rng.normal(size=frames)
                for c in vary:
                    x[:, c] = rng.normal(size=frames)
                path = root / sk.path(".", subject, action, k)
                path.parent.mkdir(parents=True, exist_ok=True)
                np.savetxt(path, x, delimiter=",", fmt="%.6f")


def test_a_second_skeleton_trains_evaluates_and_renders_end_to_end(tmp_path, capsys):
    pytest.importorskip("torch")
    import gymnasium as gym

    import srnn_envs  # noqa: F401  (registers the ids)
    from srnn_models.cli import main

    sk = small_skeleton(tmp_path)
    root = tmp_path / "data"
    write_small_data(root, sk)
    skf = str(tmp_path / "small.json")

    assert main(["data", "check", "--task", "mocap", "--data-root", str(root), "--skeleton", skf, "--json",
                 "--no-progress"]) == 0
    s = last_json(capsys.readouterr().out)
    assert s == {"skeleton": "small", "subjects": {"test": {"hop": [1], "wave": [1]}, "train": {"hop": [1, 2, 3], "wave": [1, 2, 3]}},
                 "frames": 8 * 400, "columns": 27, "constant_columns": [6, 7, 8, 20, 23, 24, 25, 26], "missing": []}
    (root / "test" / "hop" / "hop_1.txt").unlink()
    assert main(["data", "check", "--task", "mocap", "--data-root", str(root), "--skeleton", skf, "--json",
                 "--no-progress"]) == 0
    assert last_json(capsys.readouterr().out)["missing"] == ["test/hop/hop_*.txt"]
    write_small_data(root, sk)

    env = gym.make("srnn/MocapForecast-v0", skeleton=skf, data_root=str(root), seed_frames=10, horizon=20, protocol=True)
    obs, _ = env.reset(seed=0)
    task = env.unwrapped.task
    assert obs["node:body"].shape == (1, 9) and obs["node:limb"].shape == (2, 5) and task.subject == "test"
    assert len(task.windows) == 16 and {w.subaction for w in task.windows} == {1}  # the one test file per action
    env.close()

    out = tmp_path / "run"
    base = ["--task", "mocap", "--skeleton", skf, "--data-root", str(root)]
    assert main(["train", *base, "--preset", "tiny", "--iterations", "3", "--no-progress", "--out", str(out)]) == 0
    ck = out / "checkpoint.pt"
    assert main(["evaluate", *base, "--predictor", "zero-velocity", "--predictor", f"srnn={ck}", "--json"]) == 0
    res = last_json(capsys.readouterr().out)
    assert [r["predictor"] for r in res["results"]] == ["zero-velocity", f"srnn={ck}"] and res["subject"] == "test"
    for r in res["results"]:
        assert set(r["metrics"]["errors"]) == set(SMALL_ACTIONS)
        assert all(np.isfinite(v) and v > 0 for e in r["metrics"]["errors"].values() for v in e.values())
    assert main(["render", *base, "--predictor", f"srnn={ck}", "--seed-frames", "10", "--horizon", "10",
                 "--out", str(tmp_path / "pics"), "--no-progress"]) == 0
    assert (tmp_path / "pics" / "forecast_srnn_test_wave_0.gif").stat().st_size > 1000
    # the checkpoint keeps its skeleton: evaluating it on Human3.6M's is an error that says so
    assert main(["evaluate", "--task", "mocap", "--synthetic", "--predictor", f"srnn={ck}"]) == 2
    assert "trained on skeleton 'small'" in capsys.readouterr().err

    # without joints: render says so, everything else works
    spec = sk.to_dict()
    del spec["joints"]
    (tmp_path / "nojoints.json").write_text(json.dumps(spec))
    nj = ["--task", "mocap", "--skeleton", str(tmp_path / "nojoints.json"), "--data-root", str(root)]
    assert main(["render", *nj, "--seed-frames", "10", "--horizon", "10", "--out", str(tmp_path / "nj")]) == 0
    assert "has no joints" in capsys.readouterr().err and not list((tmp_path / "nj").glob("*.gif"))
    assert list((tmp_path / "nj").glob("error_vs_horizon_*.png"))


def test_synthetic_source_follows_any_skeleton(tmp_path):
    from srnn_envs.mocap.env import MocapForecastTask

    sk = small_skeleton(tmp_path)
    task = MocapForecastTask(skeleton=sk, seed_frames=10, horizon=20, synthetic_frames=400)
    assert task.stats.size == len(sk.node_columns) and task.actions == SMALL_ACTIONS
    assert set(task.graph.node_type_names) == {"body", "limb"} and task.ground_truth.shape[-1] == 27
    # the original skeleton's nodes are exactly today's synthetic motion
    from srnn_envs.mocap.synthetic import synthetic_h36m

    a = synthetic_h36m(["S1"], ["walking"], frames=300)
    b = synthetic_h36m(["S1"], ["walking"], frames=300, skeleton="h36m_legs")
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_protocol_windows_on_any_number_of_test_files():
    from srnn_envs.mocap.protocol import test_windows

    two = test_windows(600, 600)
    assert [s for _, s in two] == [402, 374, 63, 156, 323, 305, 443, 121] and [k for k, _ in two] == [1, 2] * 4
    one = test_windows(600)
    assert {k for k, _ in one} == {1} and one[0][1] == 402
    three = test_windows(600, 500, 400)
    assert [k for k, _ in three] == [1, 2, 3, 1, 2, 3, 1, 2]
    with pytest.raises(ValueError, match="T3=100 downsampled frames is too short"):
        test_windows(600, 600, 100)
