"""Shared pytest fixtures: the repository paths, the paper's human-object graph, and real-data roots.

Real-data tests call ``real_data_root("SRNN_CAD120_ROOT", "cad120")``: the folder named by the environment
variable, else ``<repo>/../shared/data/<task>`` when it exists, else the test is skipped with the reason.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples" / "graphs"

try:  # the tests share a 2-core machine; one intra-op thread also keeps float sums reproducible run to run
    import torch

    torch.set_num_threads(1)
except ImportError:  # srnn_envs tests run without torch
    pass


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def examples_dir() -> Path:
    return EXAMPLES


@pytest.fixture(scope="session")
def human_object_graph():
    """The paper's Figure 3 st-graph (a human H and two objects u, w), read from examples/graphs/human_object.json."""
    from srnn_envs.stgraph import STGraph

    return STGraph.from_json(EXAMPLES / "human_object.json")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture(scope="session")
def real_data_root() -> Callable[[str, str], Path]:
    """``real_data_root(env_var, task)``: the real data folder for a task, or ``pytest.skip`` when there is none."""

    def find(env_var: str, task: str) -> Path:
        named = os.environ.get(env_var)
        if named:
            path = Path(named)
            if not path.is_dir():  # a variable that is set but wrong is a user error, not a missing data set
                pytest.fail(f"{env_var}={named} is not a directory")
            return path
        fallback = REPO.parent / "shared" / "data" / task
        if fallback.is_dir():
            return fallback
        pytest.skip(f"no real {task} data: set {env_var} or provide {fallback}")

    return find
