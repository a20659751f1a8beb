"""The CAD-120 SVM-struct parser on small hand-written files: layout, labels, the release's two quirks, each error.

The files are written here in the release's format (the sizes of FEATURE_SIZES, dense ``i:v`` features); each
error test breaks one thing and checks that the message names the file and the line.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from srnn_envs.activity.data import (
    FEATURE_SIZES,
    CAD120FormatError,
    load_cad120,
    parse_segment_file,
    parse_temporal_file,
    read_subjects,
)


def _feat(values) -> str:
    return " ".join(f"{i + 1}:{v:g}" for i, v in enumerate(values))


def _code(size: int, *seed: int) -> np.ndarray:
    return np.random.default_rng(list(seed)).integers(0, 2, size).astype(float)


def write_video(root: Path, vid: str, sub: list[int], aff: list[list[int]], obj_ids: list[int] | None = None,
                extra_temporal: int = 0, unlisted: int = 0) -> None:
    """Write a video in the release layout. ``sub`` (T,) and ``aff`` (T, n) are 1-based file labels.

    ``extra_temporal`` temporal files past the last segment (quirk 1); ``unlisted`` segment files (with their
    temporal file) beyond the list's end (quirk 2).
    """
    feat = root / "features_binary_svm_format"
    lists = root / "segments_svm_format"
    feat.mkdir(parents=True, exist_ok=True)
    lists.mkdir(parents=True, exist_ok=True)
    T, n = len(sub), len(aff[0])
    ids = obj_ids or list(range(1, n + 1))
    total = T + unlisted
    sub_all = list(sub) + [sub[-1]] * unlisted
    aff_all = [list(a) for a in aff] + [list(aff[-1]) for _ in range(unlisted)]
    for k in range(1, total + 1):
        s, a = sub_all[k - 1], aff_all[k - 1]
        lines = [f"{n} {n * (n - 1)} {n} 12 10 {k}"]
        for j, oid in enumerate(ids):
            lines.append(f"{a[j]} {oid} " + _feat(_code(180, k, oid)))
        lines.append(f"{s} 1 " + _feat(_code(630, k)))
        for ja, ia in enumerate(ids):
            for jb, ib in enumerate(ids):
                if ia != ib:
                    lines.append(f"{a[ja]} {a[jb]} {ia} {ib} " + _feat(_code(200, k, ia, ib)))
        for j, oid in enumerate(ids):
            lines.append(f"{a[j]} {s} {oid} " + _feat(_code(400, k, oid, 7)))
        (feat / f"{vid}_{k}.txt").write_text("\n".join(lines) + "\n")
    for k in range(1, total + extra_temporal):
        s0, s1 = sub_all[min(k - 1, total - 1)], sub_all[min(k, total - 1)]
        a0, a1 = aff_all[min(k - 1, total - 1)], aff_all[min(k, total - 1)]
        lines = [f"{n} 1 {k} {k + 1}"]
        for j, oid in enumerate(ids):
            lines.append(f"{a0[j]} {a1[j]} {oid} " + _feat(_code(40, k, oid, 9)))
        lines.append(f"{s0} {s1} 1 " + _feat(_code(160, k, 9)))
        (feat / f"{vid}_{k}_{k + 1}.txt").write_text("\n".join(lines) + "\n")
    names = [f"/path_to_file/{vid}_{k}.txt" for k in range(1, T + 1)]
    names += [f"/path_to_file/{vid}_{k}_{k + 1}.txt" for k in range(1, T)]
    (lists / f"{vid}.txt").write_text(f"{T} {T - 1}\n" + "\n".join(names) + "\n")


def write_subjects(root: Path, mapping: dict[str, str]) -> None:
    (root / "subjects.tsv").write_text("video_id\tsubject\n" + "".join(f"{v}\t{s}\n" for v, s in mapping.items()))


@pytest.fixture
def small_root(tmp_path: Path) -> Path:
    write_video(tmp_path, "1001", [1, 2, 7], [[3, 2], [2, 2], [9, 2]], obj_ids=[2, 1])
    write_video(tmp_path, "1002", [9, 1], [[2], [2]])
    write_subjects(tmp_path, {"1001": "S1", "1002": "S2"})
    return tmp_path


def _line_of(path: Path, lineno: int) -> list[str]:
    return path.read_text().split("\n")[lineno - 1].split()


def _set_line(path: Path, lineno: int, tokens: list[str]) -> None:
    lines = path.read_text().split("\n")
    lines[lineno - 1] = " ".join(tokens)
    path.write_text("\n".join(lines))


# ---------------------------------------------------------------------------------------------------- reading
def test_reads_layout_labels_and_object_order(small_root: Path):
    data = load_cad120(small_root)
    assert [v.video_id for v in data.videos] == ["1001", "1002"]
    v = data.videos[0]
    assert v.length == 3 and v.num_objects == 2
    assert v.object_ids == (1, 2)  # increasing file id, whatever the file order
    assert v.sub_activity.tolist() == [0, 1, 6]  # 1-based in the file, 0-based here
    # file order was ids [2, 1] with affordances [3, 2] at segment 1: after sorting, object 1 has 2, object 2 has 3
    assert v.affordance.tolist() == [[1, 2], [1, 1], [1, 8]]
    assert v.human.shape == (3, 630) and v.objects.shape == (3, 2, 180)
    assert v.human_object.shape == (3, 2, 400) and v.object_object.shape == (3, 2, 2, 200)
    assert v.human_temporal.shape == (2, 160) and v.object_temporal.shape == (2, 2, 40)
    np.testing.assert_array_equal(v.objects[0, 0], _code(180, 1, 1))
    np.testing.assert_array_equal(v.object_object[1, 1, 0], _code(200, 2, 2, 1))  # directed 2 -> 1
    np.testing.assert_array_equal(v.object_object[1, 0, 0], 0)  # no self edge
    np.testing.assert_array_equal(v.object_temporal[1, 0], _code(40, 2, 1, 9))
    assert v.subject == "S1" and data.subjects == ("S1", "S2")
    assert data.videos[1].num_objects == 1 and data.videos[1].object_object.shape == (2, 1, 1, 200)
    s = data.summary()
    assert s["videos"] == 2 and s["segments"] == 5 and s["objects_histogram"] == {"1": 1, "2": 1}
    assert s["sub_activity_counts"]["null"] == 1 and s["affordance_counts"]["stationary"] == 6
    assert s["quirks"] == {"temporal_past_last_segment": 0, "unlisted_segments": 0, "subjects_without_video": 0}


def test_quirk_temporal_past_last_segment(tmp_path: Path):
    write_video(tmp_path, "2001", [1, 2, 3], [[1], [1], [1]], extra_temporal=2)
    assert (tmp_path / "features_binary_svm_format" / "2001_4_5.txt").exists()
    data = load_cad120(tmp_path)
    assert data.videos[0].length == 3
    assert data.quirks["temporal_past_last_segment"] == ["2001_3_4.txt", "2001_4_5.txt"]


def test_quirk_unlisted_segments(tmp_path: Path):
    write_video(tmp_path, "3001", [1, 2, 3], [[1, 2]] * 3, unlisted=2)
    data = load_cad120(tmp_path)
    assert data.videos[0].length == 3  # the list defines the video
    assert data.quirks["unlisted_segments"] == ["3001_4.txt", "3001_5.txt"]
    assert data.quirks["temporal_past_last_segment"] == []
    both = load_cad120(tmp_path, include_unlisted=True)
    assert both.videos[0].length == 5 and both.videos[0].human_temporal.shape == (4, 160)
    assert both.quirks["unlisted_segments"] == ["3001_4.txt", "3001_5.txt"]


def test_files_that_are_not_read_are_reported(small_root: Path):
    feat = small_root / "features_binary_svm_format"
    (feat / "README.txt").write_text("notes\n")
    write_video(small_root / "other", "5001", [1, 2], [[1], [1]])
    for f in (small_root / "other" / "features_binary_svm_format").iterdir():
        (feat / f.name).write_text(f.read_text())  # features of a video with no list file
    data = load_cad120(small_root)
    assert [v.video_id for v in data.videos] == ["1001", "1002"]
    assert data.quirks["files_not_read"] == ["README.txt", "5001_1.txt", "5001_1_2.txt", "5001_2.txt"]
    assert data.summary()["quirks"]["files_not_read"] == 4


def test_unlisted_segment_that_breaks_the_chain_is_an_error(tmp_path: Path):
    write_video(tmp_path, "3002", [1, 2, 3], [[1]] * 3, unlisted=1)
    (tmp_path / "features_binary_svm_format" / "3002_3_4.txt").unlink()
    with pytest.raises(CAD120FormatError, match=r"3002_4\.txt: unlisted segment 4 does not continue"):
        load_cad120(tmp_path)


def test_subjects_file(small_root: Path):
    assert read_subjects(small_root / "subjects.tsv") == {"1001": "S1", "1002": "S2"}
    write_subjects(small_root, {"1001": "S1", "1002": "S2", "9999": "S3"})
    assert load_cad120(small_root).quirks["subjects_without_video"] == ["9999"]
    write_subjects(small_root, {"1001": "S1"})
    with pytest.raises(CAD120FormatError, match=r"subjects\.tsv: no line for video '1002'"):
        load_cad120(small_root)
    (small_root / "subjects.tsv").write_text("video_id\tsubject\n1001 S1\n")
    with pytest.raises(CAD120FormatError, match=r"subjects\.tsv: line 2: expected 'video_id<TAB>subject'"):
        read_subjects(small_root / "subjects.tsv")


# ---------------------------------------------------------------------------------------------------- errors
def _seg(root: Path, name: str = "1001_2.txt") -> Path:
    return root / "features_binary_svm_format" / name


def _expect(root: Path, pattern: str) -> None:
    with pytest.raises(CAD120FormatError, match=pattern):
        load_cad120(root)


def test_error_wrong_header_counts(small_root: Path):
    p = _seg(small_root)
    _set_line(p, 1, ["2", "1", "2", "12", "10", "2"])
    _expect(small_root, re.escape(str(p)) + r": line 1: header declares 1 object-object edges, expected nObj\*\(nObj-1\) = 2")


def test_error_empty_file_and_header_field_count(small_root: Path):
    """Both file kinds: an empty file and a header with the wrong number of fields name the file, line 1 and the
    expected header; a header field that is not an integer too."""
    seg, tmp = _seg(small_root), _seg(small_root, "1001_1_2.txt")
    for p, parse, layout in ((seg, parse_segment_file, "nObj nObjObj nSkelObj 12 10 k"),
                             (tmp, parse_temporal_file, "nObj nSkel k k+1")):
        body = p.read_text()
        head = _line_of(p, 1)
        _set_line(p, 1, head + ["7"])
        with pytest.raises(CAD120FormatError, match=re.escape(
                f"{p}: line 1: header has {len(head) + 1} fields, expected {len(head)} '{layout}'")):
            parse(p)
        _set_line(p, 1, ["x"] + head[1:])
        with pytest.raises(CAD120FormatError, match=re.escape(f"{p}: line 1: expected integer header counts")):
            parse(p)
        p.write_text("")
        with pytest.raises(CAD120FormatError, match=re.escape(f"{p}: line 1: empty file, expected the header '{layout}'")):
            parse(p)
        p.write_text(body)
        parse(p)


def test_error_wrong_line_count(small_root: Path):
    p = _seg(small_root)
    p.write_text("\n".join(p.read_text().rstrip("\n").split("\n")[:-1]) + "\n")
    _expect(small_root, re.escape(str(p)) + r": has 7 lines, expected 8")


def test_error_wrong_feature_count(small_root: Path):
    p = _seg(small_root)
    tok = _line_of(p, 4)  # the skeleton line
    _set_line(p, 4, tok[:-1])
    _expect(small_root, re.escape(str(p)) + r": line 4: skeleton line has 629 features, expected 630")


def test_error_wrong_list_count(small_root: Path):
    p = small_root / "segments_svm_format" / "1002.txt"
    p.write_text("3 2\n/x/1002_1.txt\n/x/1002_2.txt\n/x/1002_1_2.txt\n")
    _expect(small_root, re.escape(str(p)) + r": has 3 file names after line 1, expected nSeg\+nTemp = 5")


def test_error_label_out_of_range(small_root: Path):
    p = _seg(small_root)
    tok = _line_of(p, 4)
    tok[0] = "11"  # 10 sub-activities
    _set_line(p, 4, tok)
    _expect(small_root, re.escape(str(p)) + r": line 4: sub-activity label 11 out of range 1\.\.10")
    q = _seg(small_root, "1001_1_2.txt")
    tok = _line_of(q, 2)
    tok[1] = "13"  # 12 affordances
    _set_line(q, 2, tok)
    with pytest.raises(CAD120FormatError, match=re.escape(str(q)) + r": line 2: affordance label 13 out of range"):
        parse_temporal_file(q)


def test_error_labels_that_disagree(small_root: Path):
    p = _seg(small_root)
    tok = _line_of(p, 7)  # first human-object line: its labels must repeat the node lines'
    tok[1] = "5"
    _set_line(p, 7, tok)
    _expect(small_root, re.escape(str(p)) + r": line 7: human-object edge labels \(\d+, 5\) disagree")
    write_video(small_root, "1001", [1, 2, 7], [[3, 2], [2, 2], [9, 2]], obj_ids=[2, 1])
    tok = _line_of(p, 5)  # an object-object line
    tok[0] = "5"
    _set_line(p, 5, tok)
    _expect(small_root, re.escape(str(p)) + r": line 5: object-object edge gives object \d affordance 5")


def test_error_non_number(small_root: Path):
    p = _seg(small_root)
    tok = _line_of(p, 2)
    tok[5] = "4:abc"
    _set_line(p, 2, tok)
    _expect(small_root, re.escape(str(p)) + r": line 2: object feature 4: value 'abc' is not a number")
    write_video(small_root, "1001", [1, 2, 7], [[3, 2], [2, 2], [9, 2]], obj_ids=[2, 1])
    tok = _line_of(p, 3)
    tok[0] = "x"
    _set_line(p, 3, tok)
    _expect(small_root, re.escape(str(p)) + r": line 3: expected integer object label and id, got 'x 1'")
    write_video(small_root, "1001", [1, 2, 7], [[3, 2], [2, 2], [9, 2]], obj_ids=[2, 1])
    tok = _line_of(p, 4)
    tok[2] = "2:1"  # feature index out of order
    _set_line(p, 4, tok)
    _expect(small_root, re.escape(str(p)) + r": line 4: skeleton feature 1: expected '1:value', got '2:1'")


def test_error_missing_file(small_root: Path):
    p = _seg(small_root, "1001_3.txt")
    p.unlink()
    _expect(small_root, re.escape(str(p)) + ": no such file")
    write_video(small_root, "1001", [1, 2, 7], [[3, 2], [2, 2], [9, 2]], obj_ids=[2, 1])
    q = _seg(small_root, "1002_1_2.txt")
    q.unlink()
    _expect(small_root, re.escape(str(q)) + ": no such file")
    with pytest.raises(CAD120FormatError, match="segments_svm_format: no such folder"):
        load_cad120(small_root / "nowhere")


def test_error_segment_number_and_objects(small_root: Path):
    p = _seg(small_root)
    with pytest.raises(CAD120FormatError, match=re.escape(str(p)) + r": line 1: header names segment 2, expected 3"):
        parse_segment_file(p, segment=3)
    # the second segment loses an object: the video's objects must not change over its segments
    write_video(small_root, "1003", [1, 2], [[1, 2], [1, 2]])
    write_video(small_root / "tmp", "1003", [1, 2], [[1], [1]])
    (small_root / "features_binary_svm_format" / "1003_2.txt").write_text(
        (small_root / "tmp" / "features_binary_svm_format" / "1003_2.txt").read_text()
    )
    write_subjects(small_root, {"1001": "S1", "1002": "S2", "1003": "S1"})
    _expect(small_root, r"1003_2\.txt: objects \[1\] differ from segment 1's \[1, 2\]")


def test_real_layout_feature_sizes_match_the_release():
    assert FEATURE_SIZES == {"human": 630, "object": 180, "object-object": 200, "human-object": 400,
                             "object/temporal": 40, "human/temporal": 160}


# ---------------------------------------------------------------------------------------------------- data check
def test_cli_data_check_on_hand_written_files(tmp_path: Path, capsys):
    from srnn_models.cli import main

    write_video(tmp_path, "4001", [1, 2, 3], [[1, 2, 2]] * 3, extra_temporal=1)
    write_video(tmp_path, "4002", [1, 2, 3], [[1]] * 3, unlisted=1)
    write_subjects(tmp_path, {"4001": "S1", "4002": "S3"})
    assert main(["data", "check", "--task", "cad120", "--data-root", str(tmp_path), "--json", "--no-progress"]) == 0
    out = capsys.readouterr().out.strip().split("\n")
    d = json.loads(out[-1])
    assert d["videos"] == 2 and d["segments"] == 6 and d["objects_histogram"] == {"1": 1, "3": 1}
    assert d["quirks"]["temporal_past_last_segment"] == 1 and d["quirks"]["unlisted_segments"] == 1
    text = "\n".join(out)
    assert "temporal_past_last_segment: 1  (4001_3_4.txt)" in text and "4002_4.txt" in text
    # a broken file: exit 2 and the error names the file and the line
    p = tmp_path / "features_binary_svm_format" / "4001_1.txt"
    _set_line(p, 1, ["3", "6", "3", "12", "10"])
    assert main(["data", "check", "--task", "cad120", "--data-root", str(tmp_path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"{p}: line 1: header has 5 fields" in err
    # a data root that does not exist: exit 2 and the error names it and where it came from
    assert main(["data", "check", "--task", "cad120", "--data-root", str(tmp_path / "absent"), "--no-progress"]) == 2
    assert f"data_root='{tmp_path / 'absent'}': no such folder" in capsys.readouterr().err
