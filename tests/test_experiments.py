"""The scripts behind docs/results: valid bash, and every ``srnn`` command in them names flags its command has.

They run real data for minutes to hours, so the suite does not run them; it checks what can break silently when
an option is renamed: each flag of each ``srnn`` line is one the command's ``--help`` lists."""

from __future__ import annotations

import re
import shlex
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((REPO / "experiments").glob("*/*.sh"))


def srnn_lines(script: Path) -> list[list[str]]:
    text = script.read_text(encoding="utf-8").replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("srnn "):
            out.append(shlex.split(re.sub(r'\$\{?\w+\}?', "X", line)))
    return out


def test_every_results_page_has_its_script():
    pages = {p.stem for p in (REPO / "docs" / "results").glob("*.md")}
    assert {"mocap", "cad120", "brain4cars", "highway", "graph", "env-step"} <= pages
    for page in (REPO / "docs" / "results").glob("*.md"):
        for link in re.findall(r"\(((?:\.\./)+(?:experiments|benchmarks)/[^)#]+)\)", page.read_text(encoding="utf-8")):
            assert (page.parent / link).resolve().exists(), f"{page.name} links {link}, which does not exist"


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.relative_to(REPO).as_posix())
def test_experiment_script_is_valid_and_its_flags_exist(script: Path, capsys):
    from srnn_models.cli import main

    r = subprocess.run(["bash", "-n", str(script)], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    helps: dict[tuple[str, ...], str] = {}
    for argv in srnn_lines(script):
        head = tuple(argv[1:2] + (["--task", argv[argv.index("--task") + 1]] if "--task" in argv else argv[2:3]))
        if head not in helps:
            with pytest.raises(SystemExit) as done:
                main([*head, "--help"])
            assert done.value.code == 0
            helps[head] = capsys.readouterr().out
        for flag in (a.split("=")[0] for a in argv[2:] if a.startswith("--")):
            assert re.search(rf"(^|[\s\[,]){re.escape(flag)}\b", helps[head]), \
                f"{script.name}: `{flag}` is not an option of `srnn {' '.join(head)}`"
