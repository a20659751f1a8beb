"""srnn_envs.sources: the one data-root rule (argument, then variable, then synthetic; "synthetic" forces it; a wrong
folder is an error naming it and where it came from) for every task, and the one text reader of every loader."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from srnn_envs.activity.data import CAD120FormatError, parse_segment_file, read_subjects
from srnn_envs.activity.data import resolve_root as cad120_root
from srnn_envs.driving.data import ManeuverDataError
from srnn_envs.driving.data import resolve_root as brain4cars_root
from srnn_envs.mocap.data import H36MFormatError, load_h36m, read_h36m_file
from srnn_envs.mocap.data import resolve_root as mocap_root
from srnn_envs.sources import (
    DATA_ROOT_VARIABLES,
    SYNTHETIC,
    DataFormatError,
    DataRootError,
    read_text,
    resolve_data_root,
)

VAR = "SRNN_TEST_SOURCES_ROOT"


# ------------------------------------------------------------------------------------------------------ resolver
def test_argument_beats_variable_and_variable_beats_synthetic(tmp_path, monkeypatch):
    arg, env = tmp_path / "arg", tmp_path / "env"
    arg.mkdir()
    env.mkdir()
    monkeypatch.delenv(VAR, raising=False)
    assert resolve_data_root(None, VAR) is None  # nothing anywhere: the synthetic default
    assert resolve_data_root("", VAR) is None
    assert resolve_data_root(arg, VAR) == arg
    monkeypatch.setenv(VAR, str(env))
    assert resolve_data_root(None, VAR) == env  # the variable beats the synthetic default
    assert resolve_data_root("", VAR) == env  # an empty argument counts as not given
    assert resolve_data_root(arg, VAR) == arg  # the argument beats the variable
    assert resolve_data_root(str(arg), VAR) == arg
    monkeypatch.setenv(VAR, "")
    assert resolve_data_root(None, VAR) is None  # an empty variable counts as unset


def test_synthetic_forces_the_synthetic_source(tmp_path, monkeypatch):
    monkeypatch.setenv(VAR, str(tmp_path))
    assert resolve_data_root(SYNTHETIC, VAR) is None
    monkeypatch.setenv(VAR, str(tmp_path / "absent"))
    assert resolve_data_root("synthetic", VAR) is None  # the variable is not even read
    monkeypatch.setenv(VAR, "synthetic")
    assert resolve_data_root(None, VAR) is None  # also as the variable's value
    # a folder called "synthetic" is still reachable as a path
    (tmp_path / "synthetic").mkdir()
    monkeypatch.chdir(tmp_path)
    assert resolve_data_root(Path("synthetic"), VAR) == Path("synthetic")
    assert resolve_data_root("./synthetic", VAR) == Path("synthetic")


def test_missing_folder_and_file_are_errors_naming_the_source(tmp_path, monkeypatch):
    monkeypatch.delenv(VAR, raising=False)
    missing = tmp_path / "nope"
    with pytest.raises(DataRootError, match=rf"^data_root='{re.escape(str(missing))}': no such folder .*expected X$"):
        resolve_data_root(missing, VAR, expected="X")
    monkeypatch.setenv(VAR, str(missing))
    with pytest.raises(FileNotFoundError, match=rf"^\${VAR}='{re.escape(str(missing))}': no such folder"):
        resolve_data_root(None, VAR)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    with pytest.raises(DataRootError, match=rf"^data_root='{re.escape(str(a_file))}': not a folder \(.* is a file"):
        resolve_data_root(a_file, VAR)
    monkeypatch.setenv(VAR, str(a_file))
    with pytest.raises(DataRootError, match=rf"^\${VAR}=.*file\.txt': not a folder"):
        resolve_data_root(None, VAR)
    # a task passes its own error class, so its callers' except clauses catch it
    with pytest.raises(ManeuverDataError, match="not a folder"):
        resolve_data_root(None, VAR, error=ManeuverDataError)
    assert issubclass(DataRootError, DataFormatError) and issubclass(DataRootError, FileNotFoundError)


@pytest.mark.parametrize(
    "task, resolve, error",
    [("mocap", mocap_root, FileNotFoundError), ("cad120", cad120_root, CAD120FormatError),
     ("brain4cars", brain4cars_root, ManeuverDataError)],
)
def test_every_task_follows_the_one_rule(tmp_path, monkeypatch, task, resolve, error):
    var = DATA_ROOT_VARIABLES[task]
    monkeypatch.delenv(var, raising=False)
    assert resolve(None) is None
    monkeypatch.setenv(var, str(tmp_path))
    assert Path(resolve(None)) == tmp_path
    assert resolve(SYNTHETIC) is None
    other = tmp_path / "other"
    other.mkdir()
    assert Path(resolve(other)) == other
    monkeypatch.setenv(var, str(tmp_path / "wrong"))
    assert resolve(SYNTHETIC) is None
    with pytest.raises(error, match=rf"\${var}=.*wrong.*no such folder"):
        resolve(None)
    with pytest.raises(error, match=r"data_root=.*missing.*no such folder"):
        resolve(tmp_path / "missing")
    assert issubclass(error, (DataFormatError, FileNotFoundError))


def test_the_cad120_and_brain4cars_envs_take_synthetic_whatever_the_variable_says(tmp_path, monkeypatch):
    from srnn_envs.activity.env import load_videos
    from srnn_envs.driving.env import load_source

    monkeypatch.setenv("SRNN_CAD120_ROOT", str(tmp_path / "absent"))
    monkeypatch.setenv("SRNN_BRAIN4CARS_ROOT", str(tmp_path / "absent"))
    assert len(load_videos(SYNTHETIC, {"subjects": 2, "videos_per_subject": 2})) == 4
    assert load_source(SYNTHETIC, {"sequences": 20}).source.startswith("synthetic")
    with pytest.raises(CAD120FormatError, match="SRNN_CAD120_ROOT=.*absent.*no such folder"):
        load_videos(None)
    with pytest.raises(ManeuverDataError, match="SRNN_BRAIN4CARS_ROOT=.*absent.*no such folder"):
        load_source(None)


# --------------------------------------------------------------------------------------------------- text reader
def test_lines_are_numbered_and_line_endings_dropped(tmp_path):
    p = tmp_path / "a.txt"
    p.write_bytes(b"one\ntwo\r\nthree\rfour\n")
    text = read_text(p)
    assert text.path == str(p) and text.lines == ("one", "two", "three", "four") and len(text) == 4
    assert list(text.numbered()) == [(1, "one"), (2, "two"), (3, "three"), (4, "four")]
    assert list(text.numbered(start=3)) == [(3, "three"), (4, "four")]
    p.write_bytes(b"one\n\n")  # one final line ending closes the line; a second one is an empty line
    assert read_text(p).lines == ("one", "")
    p.write_bytes(b"no final newline")
    assert read_text(p).lines == ("no final newline",)
    p.write_bytes(b"")
    assert read_text(p).lines == ()


def _names(path: Path, rest: str) -> str:
    """A pattern for a message that starts with ``path: `` and goes on with the regex ``rest``."""
    return rf"^{re.escape(str(path))}: {rest}"


def test_missing_file_directory_and_bad_bytes_name_the_file(tmp_path):
    missing = tmp_path / "missing.txt"
    with pytest.raises(DataFormatError, match=_names(missing, r"no such file \(expected rows\)$")):
        read_text(missing, expected="rows")
    with pytest.raises(DataFormatError, match=_names(tmp_path, "is a directory, not a file$")):
        read_text(tmp_path)
    bad = tmp_path / "bad.txt"
    bad.write_bytes(b"fine\nalso fine\nbad \xff here\n")
    pattern = r"not a text file \(expected utf-8 text; invalid start byte at byte 19, line 3\)$"
    with pytest.raises(DataFormatError, match=_names(bad, pattern)):
        read_text(bad)
    accent = tmp_path / "accent.txt"
    accent.write_text("caf\u00e9\n", encoding="utf-8")
    assert read_text(accent).lines == ("caf\u00e9",)
    with pytest.raises(ValueError, match=_names(accent, r"not a text file \(expected ascii text; .* at byte 3, line 1")):
        read_text(accent, encoding="ascii", error=ValueError)


def test_the_loaders_raise_their_own_error_for_a_directory_or_bad_bytes(tmp_path):
    # an action file that is a directory: an H36MFormatError naming it, not a leaked IsADirectoryError
    action = tmp_path / "dataset" / "S1" / "walking_1.txt"
    action.mkdir(parents=True)
    with pytest.raises(H36MFormatError, match=_names(action, r"is a directory, not a file \(expected 99")):
        read_h36m_file(action)
    with pytest.raises(H36MFormatError, match=r"S1/walking_1\.txt: is a directory"):
        load_h36m(tmp_path, ["S1"], ["walking"], subactions=[1])
    seg = tmp_path / "1001_1.txt"
    seg.mkdir()
    with pytest.raises(CAD120FormatError, match=_names(seg, "is a directory, not a file")):
        parse_segment_file(seg)
    tsv = tmp_path / "subjects.tsv"
    tsv.write_bytes(b"video_id\tsubject\n1001\tS\xe91\n")
    with pytest.raises(CAD120FormatError, match=_names(tsv, r"not a text file \(expected ascii text; .* at byte 23, line 2\)")):
        read_subjects(tsv)
