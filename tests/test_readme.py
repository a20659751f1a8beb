"""The README and the user guide run: every ```python block and every shell command of README.md and of each
page of docs/guide/ is executed, in page order.

What runs, and how (the rules are the honest minimum to keep a full suite within minutes):

- A ```python block is executed as it is, in a fresh namespace.
- A ```bash block: each command (``\\`` continuations joined, ``# ...`` comments dropped); in any other fenced block
  (transcripts) the lines that start with ``$ ``. ``srnn ...`` runs in-process through ``srnn_models.cli.main``
  (the same code as the console script, without a process start per line) and must exit 0; ``NAME="..."`` sets a
  shell variable for the block's later lines. ``make T`` runs ``make -n T`` (the target exists and its recipe
  expands; running the set-up and the suite from inside the suite would recurse) and then runs the recipe's
  ``srnn`` lines like any other. ```text blocks are synopses (``[--flag]``), not commands.
- Tiny budgets: every ``srnn train|evaluate|render`` runs with ``--iterations 2 --size tiny`` (replacing the values
  the README gives, or added when it gives none), ``--max-seconds`` dropped, ``srnn generate highway`` with
  ``--episodes 4``. Nothing else of a command is changed.
- Commands run in a scratch folder that links the repository's ``examples`` and ``srnn_envs`` (the paths the README
  names), so ``runs/...`` lands there; ``/tmp/hw`` is mapped into it too.
- Real data: a block that names ``$SRNN_H36M_ROOT``, ``$SRNN_CAD120_ROOT`` or ``$SRNN_BRAIN4CARS_ROOT`` runs with the
  variable set to the conftest's ``real_data_root`` (the variable, else ``../shared/data/<task>``) and is skipped
  with the reason otherwise.
- ``expensive`` (out of the default run, ``-m expensive``), the blocks that cannot be made fast without changing
  what they do (:data:`EXPENSIVE` says why for each): the highway blocks (each simulated episode costs seconds of
  highway-env), the mocap GIF, the real-data blocks that read a whole copy or run every fold of it, and the S11
  figures block (six runs reading the real training files).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
#: the pages whose blocks run: the README, then the user guide
PAGES = [README, *sorted((REPO / "docs" / "guide").glob("*.md"))]
DATA_VARIABLES = {"SRNN_H36M_ROOT": "h36m", "SRNN_CAD120_ROOT": "cad120", "SRNN_BRAIN4CARS_ROOT": "brain4cars"}
TINY = {"--iterations": "2", "--size": "tiny"}
#: blocks kept out of the default run (module docstring): a phrase of the block -> why
EXPENSIVE = {
    "srnn generate highway": "highway-env simulates each episode for seconds",
    'srnn/HighwayManeuver-v0", scenario=': "highway-env resets cost seconds",
    "--model srnn-noedge --residual --own-predictions": "the S11 figures: six runs reading the real training files",
    "srnn render --task mocap": "the GIF draws 150 3-D frames, about 0.3 s each",
    "data check --task mocap": "reads every file of the real copy (138 files, about 20 s)",
    "evaluate --task brain4cars --data-root \"$SRNN_BRAIN4CARS_ROOT\" --split": "every fold and setting of the real set",
    "evaluate --task cad120 --data-root \"$SRNN_CAD120_ROOT\" --iterations": "every fold of the real set, 9 models",
    "srnn train --task mocap --preset quick --data-root": "the quick recipe's training reads every real file (--actions all)",
    "srnn train --task mocap --preset quick --model rgru": "the residual GRU of the quick budget on every real file",
    "srnn hybrid --task mocap": "needs the two walking models of the hybrid experiment (minutes of training each)",
    "srnn cells --task mocap": "needs the trained walking model of the hybrid experiment",
}


def readme_blocks(page: Path = README) -> list[tuple[int, str, str]]:
    """(line of the opening fence, language, text) of every fenced block of ``page``."""
    blocks, lang, start, body = [], None, 0, []
    for n, line in enumerate(page.read_text(encoding="utf-8").splitlines(), start=1):
        if line.startswith("```"):
            if lang is None:
                lang, start, body = line[3:].strip() or "plain", n, []
            else:
                blocks.append((start, lang, "\n".join(body)))
                lang = None
        elif lang is not None:
            body.append(line)
    assert lang is None, f"{page.name}:{start}: unclosed code block"
    return blocks


def shell_commands(lang: str, text: str) -> list[str]:
    """The commands of a block (module docstring): bash lines with continuations joined, transcripts' ``$`` lines."""
    if lang == "bash" and not any(ln.startswith("$ ") for ln in text.splitlines()):
        lines = text.replace("\\\n", " ").splitlines()
    else:
        lines, going = [], False
        for ln in text.splitlines():
            if ln.startswith("$ ") or going:
                lines.append(ln[2:] if ln.startswith("$ ") and not going else ln)
                going = ln.endswith("\\")
        lines = "\n".join(lines).replace("\\\n", " ").splitlines()
    out = []
    for ln in lines:
        ln = re.sub(r"(^|\s)#.*$", "", ln).strip()  # a comment (outside quotes: the README puts none inside)
        if ln:
            out.append(ln)
    return out


def tiny(argv: list[str]) -> list[str]:
    """The command with the tiny budgets of the module docstring."""
    if len(argv) < 2 or argv[0] != "srnn":
        return argv
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in TINY or a == "--max-seconds" or (argv[1] == "generate" and a == "--episodes"):
            i += 2
            continue
        out.append(a)
        i += 1
    if out[1] in ("train", "evaluate", "render") and "--list-predictors" not in out and "--help" not in out:
        for flag, value in TINY.items():
            out += [flag, value]
    if out[1] == "generate" or (out[1] == "evaluate" and "highway" in out):
        out += ["--episodes", "4"]
    return out


def blocks_to_run() -> list:
    params = []
    for page in PAGES:
        name = page.relative_to(REPO).as_posix()
        for line, lang, text in readme_blocks(page):
            if lang not in ("python", "bash", "plain"):
                continue
            if lang != "python" and not shell_commands(lang, text):
                continue  # an output listing with no command
            marks = [pytest.mark.expensive for phrase in EXPENSIVE if phrase in text][:1]
            params.append(pytest.param(name, lang, text, id=f"{name}:{line}", marks=marks))
    return params


@pytest.fixture(scope="module")
def scratches(tmp_path_factory) -> dict[str, Path]:
    """One scratch folder per page (a page's blocks share theirs, so a later block reads an earlier one's runs)."""
    return {}


@pytest.fixture
def scratch(scratches, tmp_path_factory, request) -> Path:
    page = request.node.callspec.params["page"]
    if page not in scratches:
        d = tmp_path_factory.mktemp("page")
        for name in ("examples", "srnn_envs", "Makefile", "pyproject.toml", "benchmarks"):
            (d / name).symlink_to(REPO / name)
        scratches[page] = d
    return scratches[page]


def test_the_readme_has_blocks_of_each_kind():
    kinds = {lang for _, lang, _ in readme_blocks()}
    assert {"python", "bash", "json", "text"} <= kinds
    assert sum(1 for p in blocks_to_run()) >= 15
    assert len(PAGES) >= 6, "the user guide pages are missing"


def test_the_readme_stays_a_readme():
    # results live in docs/results, the reference in docs/guide: the README is for a first reading
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 400
    for link in re.findall(r"\]\(((?:docs|experiments|benchmarks)/[^)#]+)\)", README.read_text(encoding="utf-8")):
        assert (REPO / link).exists(), f"README links {link}, which does not exist"


def run_srnn(argv: list[str], where: str) -> None:
    from srnn_models.cli import main

    try:
        rc = main(argv[1:])
    except SystemExit as exit_:  # argparse's --help and usage errors
        rc = exit_.code
    assert rc == 0, f"{where}: `{shlex.join(argv)}` exited {rc}"


@pytest.mark.parametrize("page, lang, text", blocks_to_run())
def test_readme_block_runs(page, lang, text, scratch, real_data_root, monkeypatch, capsys):
    monkeypatch.chdir(scratch)
    names = set(re.findall(r"\$\{?(SRNN_\w+_ROOT)", text))
    for var in DATA_VARIABLES:
        monkeypatch.delenv(var, raising=False)  # a block that names no data root runs on the synthetic source
    for var in names:
        monkeypatch.setenv(var, str(real_data_root(var, DATA_VARIABLES[var])))  # skips without the data
    if lang == "python":
        exec(compile(text, "docs-block", "exec"), {"__name__": "__readme__"})
        return
    variables = dict(os.environ)
    for command in shell_commands(lang, text):
        m = re.fullmatch(r"(\w+)=(.*)", command)
        if m:
            variables[m[1]] = " ".join(shlex.split(m[2]))
            continue
        expanded = re.sub(r"\$\{?(\w+)\}?", lambda v: variables.get(v[1], v[0]), command)
        argv = [a.replace("/tmp/hw", str(scratch / "hw")) for a in shlex.split(expanded)]
        if argv[0] == "make":
            r = subprocess.run(["make", "-n", *argv[1:]], cwd=scratch, capture_output=True, text=True, timeout=60)
            assert r.returncode == 0, f"`make -n {' '.join(argv[1:])}`: {r.stderr}"
            recipe = r.stdout.replace("\\\n", " ").splitlines()
            for line in recipe:
                parts = shlex.split(line)
                if parts and parts[0].endswith("/srnn"):
                    run_srnn(tiny(["srnn", *parts[1:]]), f"make {argv[1]}")
            continue
        assert argv[0] == "srnn", f"{page} command `{command}`: only srnn and make commands are written there"
        run_srnn(tiny(argv), command)
        capsys.readouterr()  # keep the captured output of one command from the next one's
