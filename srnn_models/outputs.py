"""Where a command writes: the output folder checked before any long work, and files that are never half-written.

Every ``srnn train|evaluate|render|generate`` command that takes ``--out`` goes through :func:`prepare_out_dir`
before it loads data or trains (:mod:`srnn_models.cli` calls it): the folder is created, must be a folder, must
take a file (a probe file is written and removed), and the run files it may already hold (:data:`RUN_FILES`) must
be files. A fault there is an :class:`OutputError` with exit status 2 (bad input), printed as one line naming the
path and what was expected. A write that fails later (a full disk while saving a checkpoint, a metrics log that
cannot be written) is an :class:`OutputError` with exit status 1 (a runtime fault); :func:`atomic_write` removes its
temporary file first, so nothing half-written is left and the previous file, if any, is untouched.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path
from typing import Any, Callable

__all__ = ["OutputError", "RUN_FILES", "prepare_out_dir", "atomic_write", "write_failure"]

#: the files of a run folder (``srnn train --out``), with what each holds, for the messages
RUN_FILES: dict[str, str] = {
    "checkpoint.pt": "the checkpoint file",
    "metrics.jsonl": "the metrics log file (one JSON line per iteration)",
    "results.json": "the results file",
}


class OutputError(OSError):
    """An output path cannot be written; the message names the path and what was expected.

    ``status``: the command's exit status, 2 when the path was bad before anything ran (bad input), 1 when a write
    failed during the run (a runtime fault such as a full disk).
    """

    def __init__(self, message: str, status: int = 1) -> None:
        super().__init__(message)
        self.status = status

    def __str__(self) -> str:
        return str(self.args[0])


def _reason(err: BaseException) -> str:
    return getattr(err, "strerror", None) or type(err).__name__


def prepare_out_dir(path: str | os.PathLike, flag: str = "--out") -> bool:
    """Create the output folder ``path`` (and its parents) and check that a file can be written in it.

    Returns True when the folder was created here (the caller may remove it again, empty, when the command fails).
    Raises :class:`OutputError` (status 2) naming ``flag`` and the path when it is a file, cannot be created, takes
    no file, or holds one of :data:`RUN_FILES` as something other than a file.
    """
    out = Path(path).expanduser()
    want = "expected a folder that the run can write into"
    if out.exists() and not out.is_dir():
        raise OutputError(f"{flag} {os.fspath(path)}: is a file, not a folder; {want}", status=2)
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        where = f" ({err.filename})" if err.filename and os.fspath(err.filename) != os.fspath(out) else ""
        raise OutputError(f"{flag} {os.fspath(path)}: cannot create the folder{where}: {_reason(err)}; {want}",
                          status=2) from None
    probe = out / f".srnn-write-test-{os.getpid()}"
    try:
        probe.write_bytes(b"")
    except OSError as err:
        raise OutputError(f"{flag} {os.fspath(path)}: cannot write a file in the folder: {_reason(err)}; {want}",
                          status=2) from None
    finally:
        probe.unlink(missing_ok=True)
    for name, what in RUN_FILES.items():
        f = out / name
        if f.exists() and not f.is_file():
            kind = "is a directory, not a file" if f.is_dir() else "is not a regular file (a device, a socket, ...)"
            raise OutputError(f"{f}: {kind}; expected {what} (remove it or choose another {flag})", status=2)
    return created


def write_failure(path: str | os.PathLike, what: str, err: BaseException) -> OutputError:
    """The :class:`OutputError` (status 1) of a write of ``what`` to ``path`` that failed with ``err``: the OS
    reason when there is one, else (torch's writer reports a full disk as an internal ``enforce fail``) the free
    space left on that disk."""
    path = Path(path)
    reason = getattr(err, "strerror", None)
    if not reason:
        try:
            free = shutil.disk_usage(path.parent).free
            reason = f"the write failed with {free} bytes free on that disk"
        except OSError:
            reason = f"the write failed ({type(err).__name__})"
    return OutputError(f"{path}: cannot write {what}: {reason}; expected a writable folder with free space", status=1)


def atomic_write(path: str | os.PathLike, write: Callable[[Path], Any], what: str = "the file") -> Path:
    """``write(tmp)`` a temporary file beside ``path``, then rename it to ``path``: a reader never sees a half file.

    When ``write`` (or the rename) fails, the temporary file is removed and :func:`write_failure`'s
    :class:`OutputError` naming ``path`` and ``what`` is raised; a previous ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except (OSError, RuntimeError) as err:  # torch's writer raises RuntimeError on a short write
        tmp.unlink(missing_ok=True)
        if isinstance(err, OutputError):
            raise
        raise write_failure(path, what, err) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


#: the lock file of a run folder (:func:`lock_out_dir`)
LOCK_FILE = ".srnn.lock"
_TMP = re.compile(r"^\..+\.tmp(\d+)$")  # atomic_write's temporary files: .NAME.tmpPID


class OutLock:
    """An exclusive OS lock on a run folder, held while one command writes there (:func:`lock_out_dir`)."""

    def __init__(self, path: Path, handle: Any) -> None:
        self.path, self._handle = path, handle

    def release(self) -> None:
        if self._handle is not None:
            try:
                self.path.unlink(missing_ok=True)
            finally:
                self._handle.close()  # closing releases the lock
                self._handle = None


def lock_out_dir(path: str | os.PathLike, flag: str = "--out") -> OutLock:
    """One run per output folder at a time: an exclusive, non-blocking OS lock (``flock``) on ``OUT/.srnn.lock``,
    which holds the holder's pid; a second command on the same folder gets :class:`OutputError` (status 2) naming
    the folder and the pid. The kernel drops the lock when its holder dies, so a killed run never blocks the next.
    With the lock held, the temporary files of dead writers (``.NAME.tmpPID`` of a pid that no longer runs, what a
    ``kill -9`` inside a write leaves) are removed. Where the OS has no ``flock`` (Windows), nothing is locked."""
    out = Path(path).expanduser()
    try:
        import fcntl
    except ImportError:
        return OutLock(out / LOCK_FILE, None)
    lock = out / LOCK_FILE
    handle = open(lock, "a+", encoding="utf-8")
    try:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.seek(0)
        holder = handle.read().strip() or "unknown"
        handle.close()
        raise OutputError(f"{flag} {os.fspath(path)}: another srnn command is writing there (pid {holder}); wait for "
                          "it to end, or choose another folder", status=2) from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    for f in out.iterdir():
        m = _TMP.match(f.name)
        if m and int(m[1]) != os.getpid() and not _alive(int(m[1])):
            f.unlink(missing_ok=True)
    return OutLock(lock, handle)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
