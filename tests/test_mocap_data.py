"""srnn_envs.mocap.data: the H3.6M exp-map loader and its errors (hand-written files in the real layout), downsampling,
the normalisation statistics, the paper's body-part columns and st-graph, and the synthetic source (format,
determinism, periodic and aperiodic parts, coupling between body parts). The real-data test reads the training
subjects of ../shared/data/h36m (or $SRNN_H36M_ROOT) and skips without them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from srnn_envs.mocap import data as mdata
from srnn_envs.mocap import graph as mgraph
from srnn_envs.mocap import synthetic as msynthetic
from srnn_envs.mocap.data import H36MFormatError, NormStats
from srnn_envs.mocap.env import load_source
from srnn_envs.mocap.protocol import protocol_windows


def frame_line(values) -> str:
    return ",".join(repr(float(v)) for v in values)


def write_h36m(root: Path, subject: str, action: str, sub: int, lines: list[str], newline_at_end: bool = True) -> Path:
    """A file ``root/dataset/{subject}/{action}_{sub}.txt`` with the given lines (the real layout)."""
    path = root / "dataset" / subject / f"{action}_{sub}.txt"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + ("\n" if newline_at_end else ""), encoding="utf-8")
    return path


def good_lines(n: int, seed: int = 0) -> tuple[np.ndarray, list[str]]:
    """Frames in the plausible ranges of the format (mdata.VALUE_RANGES): the columns outside every node are 0."""
    x = np.random.default_rng(seed).normal(size=(n, 99))
    x[:, list(mgraph.CONSTANT_COLUMNS)] = 0.0
    return x, [frame_line(r) for r in x]


# ------------------------------------------------------------------------------------------------------- loader
def test_a_good_file_reads_to_float64_frames(tmp_path):
    x, lines = good_lines(7)
    path = write_h36m(tmp_path, "S1", "walking", 1, lines)
    got = mdata.read_h36m_file(path)
    assert got.dtype == np.float64 and got.shape == (7, 99)
    np.testing.assert_array_equal(got, x)  # repr() round-trips a float64 exactly
    # no final newline, and a few trailing blank lines, read the same
    write_h36m(tmp_path, "S1", "walking", 2, lines, newline_at_end=False)
    np.testing.assert_array_equal(mdata.read_h36m_file(tmp_path / "dataset" / "S1" / "walking_2.txt"), x)
    write_h36m(tmp_path, "S1", "eating", 1, lines + ["", "  "])
    np.testing.assert_array_equal(mdata.read_h36m_file(tmp_path / "dataset" / "S1" / "eating_1.txt"), x)
    # load_h36m finds the files from the root, subject and action (any subject spelling)
    loaded = mdata.load_h36m(tmp_path, [1], ["walking"])
    assert set(loaded) == {("S1", "walking", 1), ("S1", "walking", 2)}
    np.testing.assert_array_equal(loaded[("S1", "walking", 2)], x)
    assert mdata.h36m_path(tmp_path, "s1", "walking", 2) == tmp_path / "dataset" / "S1" / "walking_2.txt"


@pytest.mark.parametrize(
    "edit, line, message",
    [
        (lambda ls: ls[:1] + [",".join(ls[1].split(",")[:98])] + ls[2:], 2, "98 columns, expected 99"),
        (lambda ls: ls[:2] + [ls[2] + ",0.5"] + ls[3:], 3, "100 columns, expected 99"),
        (lambda ls: ls[:3] + [ls[3].replace(ls[3].split(",")[4], "abc", 1)] + ls[4:], 4, "column 5: 'abc' is not a number"),
        (lambda ls: ls[:1] + ["nan," + ls[1].split(",", 1)[1]] + ls[2:], 2, "column 1: 'nan' is not a finite number"),
        (lambda ls: ls[:4] + [",".join(ls[4].split(",")[:98] + ["inf"])], 5, "column 99: 'inf' is not a finite number"),
        (lambda ls: ls[:2] + [ls[2].replace(",", ";", 1)] + ls[3:], 3, "98 columns"),
        (lambda ls: ls[:2] + [""] + ls[2:], 3, "blank line between frames"),
        (lambda ls: ls[:1] + [",".join(ls[1].split(",")[:98]) + ","] + ls[2:], 2, "column 99: '' is not a number"),
    ],
    ids=["too-few-columns", "too-many-columns", "not-a-number", "nan", "inf", "wrong-separator", "blank-line", "empty-value"],
)
def test_malformed_lines_name_the_file_and_line(tmp_path, edit, line, message):
    _, lines = good_lines(6)
    path = write_h36m(tmp_path, "S1", "walking", 1, edit(lines))
    with pytest.raises(H36MFormatError) as err:
        mdata.read_h36m_file(path)
    assert str(err.value).startswith(f"{path}:{line}: ") and message in str(err.value)
    # the loader passes the same error through, nothing is skipped
    with pytest.raises(H36MFormatError, match=f"walking_1.txt:{line}: "):
        mdata.load_h36m(tmp_path, ["S1"], ["walking"], subactions=[1])


def test_empty_and_missing_files_are_named(tmp_path):
    empty = write_h36m(tmp_path, "S1", "walking", 1, [], newline_at_end=False)
    with pytest.raises(H36MFormatError, match=f"^{empty}: empty file"):
        mdata.read_h36m_file(empty)
    blank = write_h36m(tmp_path, "S1", "walking", 2, ["", " ", ""])
    with pytest.raises(H36MFormatError, match=f"^{blank}: empty file"):
        mdata.read_h36m_file(blank)
    _, lines = good_lines(3)
    write_h36m(tmp_path, "S1", "eating", 1, lines)
    missing = tmp_path / "dataset" / "S1" / "eating_2.txt"
    with pytest.raises(H36MFormatError, match=f"^{missing}: no such file"):
        mdata.load_h36m(tmp_path, ["S1"], ["eating"])  # subaction 2 is missing: an error, not a dropped key
    with pytest.raises(H36MFormatError, match="S6/eating_1.txt: no such file"):
        mdata.load_h36m(tmp_path, ["S1", "S6"], ["eating"], subactions=[1])
    present, absent = mdata.available_h36m(tmp_path, ["S1"], ["eating", "walking"])
    assert present == [("S1", "eating", 1), ("S1", "walking", 1), ("S1", "walking", 2)]
    assert absent == [("S1", "eating", 2)]
    binary = tmp_path / "dataset" / "S1" / "smoking_1.txt"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(H36MFormatError, match=f"^{binary}: not a text file"):
        mdata.read_h36m_file(binary)


def test_roots_are_explicit(tmp_path, monkeypatch):
    monkeypatch.delenv(mdata.ENV_VAR, raising=False)
    assert mdata.resolve_root(None) is None
    with pytest.raises(FileNotFoundError, match="no Human3.6M root"):
        mdata.load_h36m(None, ["S1"], ["walking"])
    with pytest.raises(FileNotFoundError, match="no such directory"):
        mdata.resolve_root(tmp_path / "nope")
    # no root anywhere: the synthetic source; the environment variable switches to the real loader
    synth = load_source(None, ["S1"], ["walking"], subactions=[1], frames=400)
    np.testing.assert_array_equal(synth[("S1", "walking", 1)], msynthetic.synthetic_h36m(["S1"], ["walking"], subactions=[1], frames=400)[("S1", "walking", 1)])
    x, lines = good_lines(4)
    write_h36m(tmp_path, "S1", "walking", 1, lines)
    monkeypatch.setenv(mdata.ENV_VAR, str(tmp_path))
    assert mdata.resolve_root(None) == tmp_path
    np.testing.assert_array_equal(load_source(None, ["S1"], ["walking"], subactions=[1])[("S1", "walking", 1)], x)
    monkeypatch.setenv(mdata.ENV_VAR, str(tmp_path / "wrong"))
    with pytest.raises(FileNotFoundError, match=r"\$SRNN_H36M_ROOT=.*wrong.*no such directory"):
        load_source(None, ["S1"], ["walking"])
    with pytest.raises(ValueError, match="subject 'five'"):
        mdata.subject_name("five")
    assert [mdata.subject_name(s) for s in (5, "5", "s5", "S5", " S11 ")] == ["S5"] * 4 + ["S11"]


def test_too_few_frames_for_the_window(tmp_path):
    # 400 frames at 50 Hz -> 200 at 25 Hz: the standard windows fit (T >= 167); a 200-frame horizon does not
    for sub in (1, 2):
        write_h36m(tmp_path, "S5", "walking", sub, good_lines(400, seed=sub)[1])
    data = mdata.load_h36m(tmp_path, ["S5"], ["walking"])
    assert len(protocol_windows(data, "S5", "walking")) == 8
    with pytest.raises(ValueError, match=r"S5 walking_1 has 200 frames at 25 Hz; window 0 needs frames"):
        protocol_windows(data, "S5", "walking", seed_frames=50, horizon=200)
    # 300 frames at 50 Hz: too short for the standard draws at all
    write_h36m(tmp_path, "S5", "walking", 2, [frame_line(r) for r in np.zeros((300, 99))])
    data = mdata.load_h36m(tmp_path, ["S5"], ["walking"])
    with pytest.raises(ValueError, match=r"T2=150 downsampled frames is too short.*at least 167 frames at 25 Hz"):
        protocol_windows(data, "S5", "walking")
    with pytest.raises(KeyError, match=r"no sequence \('S5', 'eating', 1\)"):
        protocol_windows(data, "S5", "eating")


def test_downsample_even_and_odd_frames():
    x = np.arange(11 * 3, dtype=np.float64).reshape(11, 3)
    even, odd = mdata.downsample(x), mdata.downsample(x, phase=1)
    np.testing.assert_array_equal(even, x[[0, 2, 4, 6, 8, 10]])
    np.testing.assert_array_equal(odd, x[[1, 3, 5, 7, 9]])
    even[0, 0] = -1.0
    assert x[0, 0] == 0.0  # a copy, not a view
    with pytest.raises(ValueError, match="phase must be 0"):
        mdata.downsample(x, phase=2)


# ------------------------------------------------------------------------------------------------ normalisation
def test_normstats_drops_near_constant_dims_and_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    a, b = rng.normal(2.0, 3.0, size=(300, 99)), rng.normal(-1.0, 0.5, size=(200, 99))
    for x in (a, b):
        x[:, 10] = 4.25  # exactly constant
        x[:, 20] = 1.0 + 0.9e-4 * rng.choice([-1.0, 1.0], size=x.shape[0])  # std 0.9e-4 < 1e-4: dropped
        x[:, 30] = -2.0 + 1.1e-4 * rng.choice([-1.0, 1.0], size=x.shape[0])  # std ~1.1e-4: kept
    stats = NormStats.fit([a, b])
    pooled = np.concatenate([a, b])
    assert stats.dims_to_ignore.tolist() == [10, 20] and stats.size == 97
    assert stats.dims_to_use.dtype == np.int64 and stats.meta["frames"] == 500
    np.testing.assert_allclose(stats.mean, pooled.mean(axis=0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(stats.std[stats.dims_to_use], pooled.std(axis=0)[stats.dims_to_use], rtol=1e-12)
    assert stats.std[10] == stats.std[20] == 1.0  # stored as 1, as the published code does

    z = stats.normalize(b)
    assert z.shape == (200, 97) and z.dtype == np.float64
    np.testing.assert_allclose(stats.normalize(pooled).mean(axis=0), 0.0, atol=1e-9)
    np.testing.assert_allclose(stats.normalize(pooled).std(axis=0), 1.0, rtol=1e-9)
    back = stats.unnormalize(z)
    assert back.shape == (200, 99)
    keep = stats.dims_to_use
    np.testing.assert_allclose(back[:, keep], b[:, keep], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(back[:, [10, 20]], np.broadcast_to(stats.mean[[10, 20]], (200, 2)))
    assert stats.unnormalize(stats.normalize(b[0])).shape == (99,)
    with pytest.raises(ValueError, match="expected 99 columns, got 98"):
        stats.normalize(b[:, :98])
    with pytest.raises(ValueError, match="expected 97 normalised dimensions, got 99"):
        stats.unnormalize(b)
    with pytest.raises(ValueError, match="no training frame"):
        NormStats.fit([])

    # save / load: the dict (a checkpoint) and the .npz file give the same statistics back
    d = stats.save(tmp_path / "stats.npz")
    for loaded in (NormStats.load(d), NormStats.load(tmp_path / "stats.npz")):
        assert loaded == stats and loaded.threshold == stats.threshold
        np.testing.assert_array_equal(loaded.unnormalize(loaded.normalize(b)), back)
    assert NormStats.load(d).meta == stats.meta
    assert NormStats(stats.mean, stats.std * 2, stats.dims_to_use) != stats
    with pytest.raises(ValueError, match=r"missing field\(s\) \['std'\]"):
        NormStats.load({"mean": d["mean"], "dims_to_use": d["dims_to_use"]})
    np.savez(tmp_path / "bad.npz", mean=stats.mean)
    with pytest.raises(ValueError, match=r"bad.npz: missing array\(s\) \['dims_to_use', 'std'\]"):
        NormStats.load(tmp_path / "bad.npz")
    with pytest.raises(ValueError, match="strictly increasing"):
        NormStats(stats.mean, stats.std, [3, 2])


def test_real_training_subjects_keep_54_dims(real_data_root):
    root = real_data_root(mdata.ENV_VAR, "h36m")
    present, _ = mdata.available_h36m(root, ["S1", "S6", "S7", "S8", "S9"], ["walking", "eating", "smoking", "discussion"])
    if not present:
        pytest.skip(f"{root} holds none of the training subjects' files")
    frames = [mdata.read_h36m_file(mdata.h36m_path(root, *k)) for k in present]
    assert all(f.dtype == np.float64 and f.shape[1] == 99 for f in frames)
    stats = NormStats.fit(frames)
    assert stats.size == 54 and len(stats.dims_to_ignore) == 45
    assert tuple(stats.dims_to_ignore.tolist()) == mgraph.CONSTANT_COLUMNS
    graph = mgraph.mocap_graph(stats)
    assert {t.name: t.features for t in graph.node_types} == {"torso": 18, "arm": 10, "leg": 8}
    # the 25 Hz frames drop the same dimensions
    assert NormStats.fit([mdata.downsample(f) for f in frames]).dims_to_use.tolist() == stats.dims_to_use.tolist()


# ------------------------------------------------------------------------------------------ body parts, st-graph
def test_node_columns_are_the_issue_lists():
    r = lambda a, b: list(range(a, b + 1))  # noqa: E731  (inclusive ranges, as the issue writes them)
    assert mgraph.NODE_COLUMNS == {
        "torso": r(0, 5) + r(36, 47),
        "right_arm": r(75, 81) + r(84, 86),
        "left_arm": r(51, 57) + r(60, 62),
        "right_leg": r(6, 9) + r(12, 15),
        "left_leg": r(21, 24) + r(27, 30),
    }
    used = [c for cols in mgraph.NODE_COLUMNS.values() for c in cols]
    assert len(used) == len(set(used)) == 54
    assert sorted(set(range(99)) - set(used)) == list(mgraph.CONSTANT_COLUMNS)
    assert mgraph.NODE_TYPES == {"torso": "torso", "right_arm": "arm", "left_arm": "arm", "right_leg": "leg", "left_leg": "leg"}


def synthetic_stats() -> NormStats:
    return NormStats.fit(list(msynthetic.synthetic_h36m(["S1", "S6"], ["walking", "eating"], frames=600).values()))


def test_mocap_graph_is_the_papers():
    stats = synthetic_stats()
    g = mgraph.mocap_graph(stats)
    assert dict(g.nodes) == mgraph.NODE_TYPES
    assert [(t.name, t.features, t.output) for t in g.node_types] == [("torso", 18, 18), ("arm", 10, 10), ("leg", 8, 8)]
    spatial = {frozenset(e) for e in g.spatial_edges}
    assert spatial == {
        frozenset(e) for e in [
            ("torso", "right_arm"), ("torso", "left_arm"), ("torso", "right_leg"), ("torso", "left_leg"),
            ("right_arm", "left_arm"), ("right_leg", "left_leg"),
        ]
    }
    assert sorted(g.temporal_edges) == sorted((n, n) for n in mgraph.NODE_COLUMNS)
    kinds = {t.name: (t.kind, t.features) for t in g.edge_types}
    assert kinds == {
        "arm-torso": ("spatial", 28), "leg-torso": ("spatial", 26), "arm-arm": ("spatial", 20),
        "leg-leg": ("spatial", 16), "torso/temporal": ("temporal", 36), "arm/temporal": ("temporal", 20),
        "leg/temporal": ("temporal", 16),
    }
    assert len(g.edges_of_type("arm-torso")) == 2 and len(g.edges_of_type("leg-torso")) == 2


def test_split_and_join_nodes_round_trip():
    stats = synthetic_stats()
    g = mgraph.mocap_graph(stats)
    x = np.random.default_rng(1).normal(size=(4, 5, stats.size))
    parts = mgraph.split_nodes(x, stats, g)
    assert {k: v.shape for k, v in parts.items()} == {"torso": (4, 5, 1, 18), "arm": (4, 5, 2, 10), "leg": (4, 5, 2, 8)}
    np.testing.assert_array_equal(mgraph.join_nodes(parts, stats, g), x)
    # each node's slice holds exactly its own columns of the 99 (so the 99-column layout is the issue's)
    raw = np.zeros((1, 99))
    raw[0] = np.arange(99)
    per = mgraph.split_nodes((raw - stats.mean) / stats.std @ np.eye(99)[:, stats.dims_to_use], stats, g)
    for t in g.node_type_names:
        for i, n in enumerate(g.nodes_of_type(t)):
            cols = np.asarray(mgraph.NODE_COLUMNS[n])
            np.testing.assert_allclose(per[t][0, i] * stats.std[cols] + stats.mean[cols], cols, atol=1e-9)
    with pytest.raises(ValueError, match="expected 54 normalised dimensions, got 53"):
        mgraph.split_nodes(x[..., :53], stats, g)
    with pytest.raises(ValueError, match=r"node type 'arm' expects \(\.\.\., 2, 10\)"):
        mgraph.join_nodes({**parts, "arm": parts["arm"][..., :9]}, stats, g)


def test_node_indices_reject_statistics_that_break_the_graph():
    from srnn_envs.stgraph import STGraphError

    stats = synthetic_stats()
    lopsided = NormStats(stats.mean, stats.std, [c for c in stats.dims_to_use if c != 75])  # a right-arm column
    with pytest.raises(STGraphError, match="right_arm keeps 9 columns but left_arm keeps 10"):
        mgraph.mocap_graph(lopsided)
    orphan = NormStats(stats.mean, stats.std, sorted([*stats.dims_to_use, 48]))
    with pytest.raises(STGraphError, match=r"kept column\(s\) \[48\] belong to no node"):
        mgraph.node_indices(orphan)


def test_frames_to_sequence_is_next_frame_prediction():
    stats = synthetic_stats()
    g = mgraph.mocap_graph(stats)
    frames = msynthetic.synthetic_h36m(["S7"], ["walking"], subactions=[1], frames=30)[("S7", "walking", 1)]
    seq = mgraph.frames_to_sequence(g, stats, frames, {"key": "S7"})
    assert seq.length == 29 and seq.meta == {"key": "S7"}
    parts = mgraph.split_nodes(stats.normalize(frames), stats, g)
    for t in g.node_type_names:
        assert seq.nodes[t].dtype == np.float32
        np.testing.assert_array_equal(seq.nodes[t], parts[t][:-1].astype(np.float32))
        np.testing.assert_array_equal(seq.targets[t], parts[t][1:].astype(np.float32))
    same = mgraph.frames_to_sequence(g, stats, stats.normalize(frames))
    np.testing.assert_array_equal(same.nodes["leg"], seq.nodes["leg"])
    with pytest.raises(ValueError, match="at least 2 frames"):
        mgraph.frames_to_sequence(g, stats, frames[:1])
    with pytest.raises(ValueError, match="expected 99 or 54 columns, got 60"):
        mgraph.frames_to_sequence(g, stats, frames[:, :60])


# -------------------------------------------------------------------------------------------- synthetic source
def test_synthetic_format_and_determinism():
    a = msynthetic.synthetic_h36m(["S1", 6], ["walking", "eating"], seed=3, frames=500)
    assert sorted(a) == sorted((s, act, sub) for s in ("S1", "S6") for act in ("walking", "eating") for sub in (1, 2))
    for x in a.values():
        assert x.shape == (500, 99) and x.dtype == np.float64 and np.isfinite(x).all()
        assert (x[:, list(mgraph.CONSTANT_COLUMNS)] == 0).all()
        assert (x[:, [c for c in range(99) if c not in mgraph.CONSTANT_COLUMNS]].std(axis=0) > 1e-3).all()
    b = msynthetic.synthetic_h36m(["S1", "S6"], ["walking", "eating"], seed=3, frames=500)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    c = msynthetic.synthetic_h36m(["S1"], ["walking"], seed=4, frames=500)
    assert not np.allclose(c[("S1", "walking", 1)], a[("S1", "walking", 1)])
    assert not np.allclose(a[("S1", "walking", 1)], a[("S1", "walking", 2)])
    assert not np.allclose(a[("S1", "walking", 1)], a[("S6", "walking", 1)])
    # one sequence does not depend on which others were asked for
    alone = msynthetic.synthetic_h36m(["S6"], ["eating"], seed=3, subactions=[2], frames=500)
    np.testing.assert_array_equal(alone[("S6", "eating", 2)], a[("S6", "eating", 2)])
    assert NormStats.fit(list(a.values())).dims_to_use.tolist() == sorted(c for v in mgraph.NODE_COLUMNS.values() for c in v)


def test_synthetic_motion_is_periodic_with_aperiodic_parts():
    x = msynthetic.synthetic_h36m(["S1"], ["walking", "eating"], seed=0, frames=1200)
    peaks = {}
    for action in ("walking", "eating"):
        hip = x[("S1", action, 1)][:, 6] - x[("S1", action, 1)][:, 6].mean()  # right hip, the gait's main angle
        power = np.abs(np.fft.rfft(hip * np.hanning(hip.size))) ** 2
        freq = np.fft.rfftfreq(hip.size, 1 / mdata.FRAME_RATE)
        peaks[action] = freq[np.argmax(power)]
        near = np.abs(freq - peaks[action]) < 0.15
        assert power[near].sum() / power.sum() > 0.4, action  # a dominant rhythm ...
        period = int(round(mdata.FRAME_RATE / peaks[action]))
        lags = range(max(2, period // 2), 2 * period)
        best = max(np.corrcoef(hip[:-k], hip[k:])[0, 1] for k in lags)
        assert 0.5 < best < 0.95, (action, best)  # ... that repeats, but not exactly (drift, perturbations)
    assert 0.7 < peaks["walking"] < 1.3 and peaks["eating"] < 0.5 * peaks["walking"]
    # the eating arm has bursts (hand to mouth) that its own rhythm does not explain: heavy upper tail
    arm = x[("S1", "eating", 1)][:, 77]
    z = (arm - np.median(arm)) / arm.std()
    assert z.max() > 2.0


def _future_error(train: np.ndarray, test: np.ndarray, target: str, others: list[str], lags=(0, 2, 4), ahead=6) -> float:
    """Out-of-sample MSE of a least-squares predictor of the target part ``ahead`` frames on from the past of the
    target part (and of ``others``)."""
    cols = mgraph.NODE_COLUMNS

    def design(x):
        t = np.arange(max(lags), x.shape[0] - ahead)
        feats = [np.ones((t.size, 1))] + [x[t - l][:, cols[n]] for n in [target, *others] for l in lags]
        return np.concatenate(feats, axis=1), x[t + ahead][:, cols[target]]

    A, y = design(train)
    # normal equations rather than lstsq: its threaded LAPACK path is slow on a shared machine, and the problem is tiny
    w = np.linalg.solve(A.T @ A + 1e-9 * np.eye(A.shape[1]), A.T @ y)
    A2, y2 = design(test)
    return float(np.mean((A2 @ w - y2) ** 2))


def test_synthetic_body_parts_are_coupled():
    train = msynthetic.synthetic_h36m(["S1"], ["walking", "eating"], seed=0, frames=1200)
    test = msynthetic.synthetic_h36m(["S6"], ["walking", "eating"], seed=0, frames=1200)

    def ratio(action, target, others):
        tr, te = train[("S1", action, 1)], test[("S6", action, 1)]
        return _future_error(tr, te, target, others) / _future_error(tr, te, target, [])

    # fitted on S1, scored on S6: another part's past predicts a part's future better than its own past alone
    assert ratio("walking", "right_arm", ["left_leg"]) < 0.2  # arms counter-swing with the opposite leg
    assert ratio("walking", "torso", ["right_leg", "left_leg"]) < 0.7  # the torso follows the hips
    assert ratio("eating", "torso", ["right_leg", "left_leg"]) < 0.8
    assert ratio("eating", "left_arm", ["right_arm"]) < 0.9  # the left arm echoes the right arm's bursts
    # and the check can fail: a part that does not drive the legs does not help predict them
    assert ratio("walking", "left_leg", ["right_arm"]) > 0.95


def test_synthetic_root_wins_over_the_environment_variable(tmp_path, monkeypatch):
    from srnn_envs.mocap.data import ENV_VAR, resolve_root
    from srnn_envs.sources import SYNTHETIC

    monkeypatch.setenv(ENV_VAR, str(tmp_path))
    assert resolve_root(None) == tmp_path
    assert resolve_root(SYNTHETIC) is None
    monkeypatch.setenv(ENV_VAR, str(tmp_path / "absent"))
    assert resolve_root(SYNTHETIC) is None  # the variable is not even read
    with pytest.raises(FileNotFoundError, match=ENV_VAR):
        resolve_root(None)


def test_default_training_subjects_leave_out_the_held_out_one_and_s5():
    from srnn_envs.mocap.protocol import TEST_SUBJECT, default_train_subjects

    assert default_train_subjects("S5") == ["S1", "S6", "S7", "S8", "S9", "S11"]
    assert default_train_subjects(11) == ["S1", "S6", "S7", "S8", "S9"]
    assert TEST_SUBJECT not in default_train_subjects("S1")


def test_env_statistics_use_the_training_subjects_of_srnn_train():
    from srnn_envs.mocap.env import make_env

    env = make_env(actions=["walking"], subject="S11", synthetic_frames=400)
    subjects = {f.split()[1] for f in env.unwrapped.task.stats_files}
    assert subjects == {"S1", "S6", "S7", "S8", "S9"}, env.unwrapped.task.stats_files
