"""The graph task's folder follows the house's one data-root rule (srnn_envs.sources.resolve_data_root)."""

from __future__ import annotations

import pytest

from srnn_envs.graph.data import resolve_data
from srnn_envs.graph.synthetic import EXAMPLE_DIR


def test_argument_then_variable_then_the_shipped_example(tmp_path, monkeypatch):
    monkeypatch.delenv("SRNN_GRAPH_ROOT", raising=False)
    assert resolve_data(None) == EXAMPLE_DIR
    monkeypatch.setenv("SRNN_GRAPH_ROOT", str(tmp_path))
    assert resolve_data(None) == tmp_path
    other = tmp_path / "other"
    other.mkdir()
    assert resolve_data(other) == other  # the argument beats the variable
    assert resolve_data("synthetic") == EXAMPLE_DIR  # forces the embedded default


def test_a_missing_folder_is_named_with_where_it_came_from(tmp_path, monkeypatch):
    monkeypatch.setenv("SRNN_GRAPH_ROOT", str(tmp_path / "nope"))
    with pytest.raises(FileNotFoundError, match=r"\$SRNN_GRAPH_ROOT") as err:
        resolve_data(None)
    assert str(tmp_path / "nope") in str(err.value)
