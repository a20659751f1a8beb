"""The graph-task folder format: every bad input is an error naming the file, the array and what was expected;
the split rules (splits.json, else a seeded 80/10/10 split by sequence)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from srnn_envs.graph.data import GraphDataError, load_folder, scan_folder
from srnn_envs.graph.protocol import protocol_windows
from srnn_envs.graph.synthetic import EXAMPLE_DIR
from srnn_envs.stgraph import STGraphError

from graph_folders import GRAPH, good_folder, sequence_arrays, write_folder


def broken(tmp_path, change) -> str:
    """The error message of a folder whose sequence s1 was changed by ``change(arrays)``."""
    rng = np.random.default_rng(0)
    seqs = {f"s{i}": sequence_arrays(rng, 10) for i in range(3)}
    change(seqs["s1"])
    write_folder(tmp_path, seqs)
    with pytest.raises(GraphDataError) as err:
        load_folder(tmp_path)
    return str(err.value)


def test_a_good_folder_loads_with_its_shapes(tmp_path):
    data = load_folder(good_folder(tmp_path, count=4, T=12))
    assert list(data.sequences) == ["s0", "s1", "s2", "s3"]
    s = data.sequences["s0"]
    assert s.nodes["body"].shape == (12, 2, 2) and s.nodes["tag"].shape == (12, 1, 1)
    assert s.labels["tag"].shape == (12, 1) and s.labels["tag"].dtype == np.int64
    # body-wall declares its size: both edges given (edge:x|b named in the other order)
    assert s.edges["body-wall"].shape == (12, 2, 5) and s.given["body-wall"].all()
    # concatenation edges: [x_a, x_b] for a spatial edge, [x(t-1), x(t)] with x(-1) = x(0) for a temporal one
    a, b = s.nodes["body"][:, 0], s.nodes["body"][:, 1]
    np.testing.assert_array_equal(s.edges["body-body"][:, 0], np.concatenate([a, b], axis=1))
    np.testing.assert_array_equal(s.edges["body/temporal"][1:, 0], np.concatenate([a[:-1], a[1:]], axis=1))
    np.testing.assert_array_equal(s.edges["body/temporal"][0, 0], np.concatenate([a[0], a[0]]))
    assert not s.given["body-body"].any()


def test_an_edge_array_overrides_one_concatenation_edge(tmp_path):
    rng = np.random.default_rng(1)
    arrays = sequence_arrays(rng, 10)
    arrays["edge:b|a"] = np.full((10, 4), 7.0, np.float32)
    data = load_folder(write_folder(tmp_path, {"s0": arrays, "s1": sequence_arrays(rng, 10)}))
    s = data.sequences["s0"]
    assert (s.edges["body-body"][:, 0] == 7.0).all() and s.given["body-body"].tolist() == [True]
    assert not data.sequences["s1"].given["body-body"].any()


@pytest.mark.parametrize(
    "change, expected",
    [
        (lambda a: a.pop("node:b"), "missing array 'node:b'; expected shape (T, 2)"),
        (lambda a: a.update({"node:a": np.zeros((10, 3), np.float32)}), "array 'node:a': expected shape (T, 2)"),
        (lambda a: a.update({"node:a": np.zeros(10, np.float32)}), "array 'node:a': expected shape (T, 2)"),
        (lambda a: a["node:a"].__setitem__((4, 1), np.nan), "array 'node:a': holds NaN or inf (first at step 4)"),
        (lambda a: a["edge:a|x"].__setitem__((2, 0), np.inf), "array 'edge:a|x': holds NaN or inf (first at step 2)"),
        (lambda a: a.update({"node:a": np.array([["x", "y"]] * 10)}), "array 'node:a': expected real numbers"),
        (lambda a: a.update({"node:zz": np.zeros((10, 2), np.float32)}), "unknown array 'node:zz'"),
        (lambda a: a.update({"speed": np.zeros(10)}), "unknown array 'speed'"),
        (lambda a: a.update({"label:a": np.zeros(10, np.int64)}), "unknown array 'label:a'"),  # a regression node
        (lambda a: a.update({"edge:a|t|x": np.zeros((10, 3))}), "unknown array 'edge:a|t|x'"),
        (lambda a: a.pop("label:t"), "missing array 'label:t'; expected (T,) integers in [0, 3)"),
        (lambda a: a.update({"label:t": np.full(10, 0.0)}), "array 'label:t': expected integer labels in [0, 3)"),
        (lambda a: a["label:t"].__setitem__(6, 3), "array 'label:t': label 3 at step 6 is out of range"),
        (lambda a: a.update({"label:t": np.zeros((10, 1), np.int64)}), "array 'label:t': expected shape (T,)"),
        (lambda a: a.update({"node:b": np.zeros((9, 2), np.float32)}), "has 9 steps, but"),
        (lambda a: a.update({"edge:a|x": np.zeros((10, 3), np.float32)}), "array 'edge:a|x': expected shape (T, 5)"),
        (lambda a: a.pop("edge:x|b"), "missing array 'edge:b|x'; edge type 'body-wall' declares 5 features"),
        (lambda a: a.update({"edge:b|x": a["edge:x|b"]}), "array 'edge:b|x': gives edge ('b', 'x')"),
    ],
)
def test_each_bad_array_is_an_error_naming_the_file_and_the_array(tmp_path, change, expected):
    msg = broken(tmp_path, change)
    assert str(tmp_path / "sequences" / "s1.npz") in msg, msg
    assert expected in msg, msg


def test_every_problem_is_reported_at_once(tmp_path):
    rng = np.random.default_rng(0)
    seqs = {f"s{i}": sequence_arrays(rng, 10) for i in range(3)}
    seqs["s0"].pop("node:a")
    seqs["s2"]["node:b"][0, 0] = np.nan
    write_folder(tmp_path, seqs)
    data, problems = scan_folder(tmp_path)
    assert data is None and len(problems) == 2
    assert "s0.npz: missing array 'node:a'" in problems[0] and "s2.npz: array 'node:b': holds NaN" in problems[1]
    with pytest.raises(GraphDataError, match=r"(?s)s0.npz: missing array 'node:a'.*2 problems in all"):
        load_folder(tmp_path)


def test_a_too_short_sequence_an_unreadable_file_and_a_stray_file(tmp_path):
    rng = np.random.default_rng(0)
    write_folder(tmp_path, {"s0": sequence_arrays(rng, 1), "s1": sequence_arrays(rng, 10), "s2": sequence_arrays(rng, 10)})
    (tmp_path / "sequences" / "s3.npz").write_bytes(b"not a zip")
    (tmp_path / "sequences" / "notes.txt").write_text("hello")
    _, problems = scan_folder(tmp_path)
    text = "\n".join(problems)
    assert "s0.npz: 1 step(s); a sequence needs at least 2" in text
    assert "s3.npz: not a readable .npz archive" in text
    assert "notes.txt: not a sequence file" in text


def test_graph_file_errors_name_the_graph_file(tmp_path):
    bad = json.loads(json.dumps(GRAPH))
    bad["node_types"]["body"]["output"] = 3
    good_folder(tmp_path, graph=bad)
    with pytest.raises(STGraphError, match=r"graph.json: node_types.body: .* 'output' must equal 'features' \(2\), got 3"):
        load_folder(tmp_path)
    (tmp_path / "graph.json").write_text("{\n  \"nodes\": ,\n}")
    with pytest.raises(STGraphError, match="graph.json: line 2"):
        load_folder(tmp_path)


def test_a_missing_folder_is_an_error_not_the_example(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such directory"):
        load_folder(tmp_path / "nope")
    assert load_folder(None).root == EXAMPLE_DIR


# ------------------------------------------------------------------------------------------- splits
def test_seeded_split_is_80_10_10_by_sequence_and_deterministic(tmp_path):
    good_folder(tmp_path, count=20, T=4)
    a, b, c = load_folder(tmp_path), load_folder(tmp_path), load_folder(tmp_path, split_seed=1)
    assert {k: len(v) for k, v in a.splits.items()} == {"train": 16, "val": 2, "test": 2}
    assert sorted(sum(a.splits.values(), ())) == sorted(a.sequences)  # each sequence in exactly one split
    assert a.splits == b.splits and a.splits != c.splits
    assert a.split_source.startswith("seeded 80/10/10")


def test_small_folders_split_too_and_one_sequence_is_an_error(tmp_path):
    good_folder(tmp_path / "two", count=2, T=4)
    assert {k: len(v) for k, v in load_folder(tmp_path / "two").splits.items()} == {"train": 1, "val": 0, "test": 1}
    good_folder(tmp_path / "one", count=1, T=4)
    with pytest.raises(GraphDataError, match="1 sequence.*at least 2"):
        load_folder(tmp_path / "one")


def test_splits_json_names_the_sequences(tmp_path):
    good_folder(tmp_path, count=4, T=4, splits={"train": ["s3", "s0"], "val": [], "test": ["s1", "s2"]})
    data = load_folder(tmp_path)
    assert data.splits == {"train": ("s3", "s0"), "val": (), "test": ("s1", "s2")}
    assert [f.name for f in data.split("train")] == ["s3", "s0"]
    assert data.split_source == str(tmp_path / "splits.json")


@pytest.mark.parametrize(
    "splits, expected",
    [
        ({"train": ["s0", "s1"], "val": [], "test": ["s2", "s9"]}, "'test' names sequence 's9', which does not exist"),
        ({"train": ["s0", "s1"], "val": ["s1"], "test": ["s2"]}, "sequence 's1' is in both 'train' and 'val'"),
        ({"train": ["s0"], "val": [], "test": ["s2"]}, "sequence(s) s1 are in no split"),
        ({"train": ["s0", "s1"], "test": ["s2"]}, "expected an object with exactly the keys"),
        ({"train": [], "val": ["s0", "s1"], "test": ["s2"]}, "'train' is empty"),
        ({"train": "s0", "val": [], "test": ["s1", "s2"]}, "'train' must be a list of sequence names"),
    ],
)
def test_bad_splits_json_is_an_error_naming_it(tmp_path, splits, expected):
    good_folder(tmp_path, count=3, T=4, splits=splits)
    with pytest.raises(GraphDataError) as err:
        load_folder(tmp_path)
    assert str(tmp_path / "splits.json") in str(err.value) and expected in str(err.value), str(err.value)


def test_protocol_windows_cut_each_sequence_from_frame_zero():
    w = protocol_windows([25, 9, 20], ["a", "b", "c"], 10)
    assert [(x.name, x.start) for x in w] == [("a", 0), ("a", 10), ("c", 0), ("c", 10)]
