"""Where a task's data comes from, and how every loader reads a text file.

One rule for every task's data folder (:func:`resolve_data_root`):

1. the ``data_root`` argument (``gymnasium.make(..., data_root=...)``, ``--data-root`` on the command line);
2. else the task's environment variable;
3. else None: the task's embedded synthetic source (no download needed).

The string ``"synthetic"`` (:data:`SYNTHETIC`), as the argument or as the variable's value, selects the synthetic
source even when the variable names a folder (a folder literally called ``synthetic`` is reached as
``./synthetic`` or as a :class:`~pathlib.Path`). An empty argument or an empty variable counts as not given. A
named folder that does not exist, or is not a directory, is an error naming the value and where it came from
(``data_root=...`` or ``$VARIABLE=...``): a wrong path is never a silent fallback to the synthetic data.

The environment variables, one per task with a real data set (:data:`DATA_ROOT_VARIABLES`):

=====================  =========================  ===================================================================
variable               task                       layout of the folder
=====================  =========================  ===================================================================
``SRNN_H36M_ROOT``     mocap (Human3.6M exp-map)  ``ROOT/dataset/S{n}/{action}_{1,2}.txt``
``SRNN_CAD120_ROOT``   cad120 (CAD-120 features)  ``ROOT/segments_svm_format/``, ``ROOT/features_binary_svm_format/``,
                                                  ``ROOT/subjects.tsv``
``SRNN_BRAIN4CARS_ROOT``  brain4cars              ``ROOT/features/{class}_f_13_ww_20_df_20.mat``, optional
                                                  ``ROOT/rnn_splits/``
=====================  =========================  ===================================================================

:func:`read_text` is the one way a loader opens a text file (the Human3.6M frames, the CAD-120 SVM-struct files
and segment lists, ``subjects.tsv``): a missing file, a path that is a directory, an unreadable file or bytes that
are not text in the expected encoding raise the loader's own error naming the file; the lines come back numbered
so that every parse error can name ``file:line``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

__all__ = [
    "SYNTHETIC",
    "DATA_ROOT_VARIABLES",
    "DataFormatError",
    "DataRootError",
    "resolve_data_root",
    "TextFile",
    "read_text",
]

#: ``data_root`` value (or variable value) that selects the synthetic source whatever the variable says
SYNTHETIC = "synthetic"

#: task -> the environment variable naming its data folder (the table in the module docstring)
DATA_ROOT_VARIABLES: dict[str, str] = {
    "mocap": "SRNN_H36M_ROOT",
    "cad120": "SRNN_CAD120_ROOT",
    "brain4cars": "SRNN_BRAIN4CARS_ROOT",
}


class DataFormatError(ValueError):
    """A data file is missing or malformed; the message names the file (and the line or field) and what was
    expected. Every task's format error derives from it (``H36MFormatError``, ``CAD120FormatError``,
    ``ManeuverDataError``), so one ``except DataFormatError`` catches bad data of any task."""


class DataRootError(DataFormatError, FileNotFoundError):
    """A named data folder does not exist or is not a directory (also a :class:`FileNotFoundError`)."""


def resolve_data_root(
    data_root: str | os.PathLike | None,
    env_var: str,
    *,
    expected: str = "a data folder",
    error: type[Exception] = DataRootError,
) -> Path | None:
    """The data folder by the rule of the module docstring: ``data_root``, else ``$env_var``, else None.

    Args:
        data_root: the caller's argument; None or ``""`` means not given, the string ``"synthetic"`` means the
            synthetic source (returns None without reading the variable).
        env_var: the task's environment variable (see :data:`DATA_ROOT_VARIABLES`).
        expected: what the folder should be, for the message (``"a Human3.6M folder holding dataset/S*/"``).
        error: the exception class raised for a folder that is missing or not a directory (a task passes its own
            format error so that its callers' ``except`` clauses catch it).

    Returns the folder (``~`` expanded) or None for the synthetic source. Nothing under the folder is checked here:
    the task's loader names what is missing in it.
    """
    if isinstance(data_root, str) and data_root == SYNTHETIC:
        return None
    if data_root is None or (isinstance(data_root, str) and data_root == ""):
        value = os.environ.get(env_var)
        if not value or value == SYNTHETIC:
            return None
        origin = f"${env_var}"
    else:
        value, origin = os.fspath(data_root), "data_root"
    path = Path(value).expanduser()
    if path.is_dir():
        return path
    if path.exists():
        raise error(f"{origin}={value!r}: not a folder ({path} is a file, not a directory); expected {expected}")
    raise error(f"{origin}={value!r}: no such folder (no such directory {path.absolute()}); expected {expected}")


@dataclass(frozen=True)
class TextFile:
    """The lines of one text file, without their line endings (``\\n``, ``\\r\\n`` or ``\\r``, as Python's text
    mode reads them); a final line ending does not start an empty line. ``lines[i]`` is line ``i + 1``."""

    path: str
    lines: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.lines)

    def numbered(self, start: int = 1) -> Iterator[tuple[int, str]]:
        """``(line number, line)`` from line ``start`` (1-based) to the end of the file."""
        for i in range(max(start, 1) - 1, len(self.lines)):
            yield i + 1, self.lines[i]


def read_text(
    path: str | os.PathLike,
    *,
    error: type[Exception] = DataFormatError,
    encoding: str = "utf-8",
    expected: str = "",
) -> TextFile:
    """Read a whole text file for a loader.

    Raises ``error`` (the loader's format error) naming the file when it does not exist ("no such file"), is a
    directory, cannot be read, or holds bytes that are not ``encoding`` text ("not a text file", with the byte
    offset and line of the first bad byte). ``expected`` (what the file should hold) is added to the messages of a
    missing file or a directory.
    """
    name = os.fspath(path)
    want = f" (expected {expected})" if expected else ""
    try:
        with open(name, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise error(f"{name}: no such file{want}") from None
    except IsADirectoryError:
        raise error(f"{name}: is a directory, not a file{want}") from None
    except OSError as err:
        raise error(f"{name}: cannot be read ({err.strerror or type(err).__name__}){want}") from None
    try:
        text = raw.decode(encoding)
    except UnicodeDecodeError as err:
        line = raw.count(b"\n", 0, err.start) + 1
        raise error(
            f"{name}: not a text file (expected {encoding} text; {err.reason} at byte {err.start}, line {line})"
        ) from None
    # universal newlines, as open(..., "r") reads them: \r\n and a lone \r end a line like \n
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    if lines[-1] == "":
        lines.pop()  # the final line ending closes the last line; it does not open an empty one
    return TextFile(name, tuple(lines))
