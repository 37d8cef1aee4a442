"""What keeps a batch from losing rows or reading what it should not: the output's lock,
the output kept apart from the inputs, regular files only.

- :class:`OutputLock`: an exclusive ``fcntl.flock`` on ``<output>.lock`` (beside the
  table) for the whole run, so two batches never write one table and its journal. The
  kernel releases it when the holder dies (also by SIGKILL); the file names the holder
  (pid, host, since when) for the message of the batch that finds it taken.
- :func:`check_not_an_input`: the output (or its journal or lock) must not be an input,
  by name or by file (a symlink or a hard link to an input: same device and inode).
- :func:`journal_path`, :func:`lock_path`: the names of the output's journal and lock.
- :func:`is_own_output`: a path that is the output table, its journal or its lock (what
  :func:`sysid.fleet.collect_paths` drops from a glob's matches).
- :func:`open_regular`: open a log for reading only if it is a regular file; a FIFO, a
  device or a socket (or a link to one) is refused before anything reads it.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import logging
import os
import socket
from pathlib import Path
from typing import Any

from sysid.errors import OutputBusyError, ParameterError
from sysid.io.regular import open_regular

try:  # POSIX; elsewhere the batch runs without a lock (a warning says so)
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = ["OutputLock", "check_not_an_input", "is_own_output", "journal_path", "lock_path",
           "open_regular", "own_paths"]

log = logging.getLogger(__name__)

def lock_path(output: str | os.PathLike) -> Path:
    """The lock file beside ``output``: ``<output>.lock``.

    >>> lock_path("out/results.parquet").as_posix()
    'out/results.parquet.lock'
    """
    out = Path(output)
    return out.with_name(out.name + ".lock")


def journal_path(output: str | os.PathLike) -> Path:
    """The journal beside ``output``: ``<output>.partial.jsonl`` (written by
    :class:`sysid.fleet.store.ResultStore`).

    >>> journal_path("out/results.parquet").as_posix()
    'out/results.parquet.partial.jsonl'
    """
    out = Path(output)
    return out.with_name(out.name + ".partial.jsonl")


def own_paths(output: str | os.PathLike) -> tuple[Path, Path, Path]:
    """The files a batch writes for ``output``: the table, its journal, its lock."""
    out = Path(output)
    return out, journal_path(out), lock_path(out)


def _identity(path: str | os.PathLike) -> tuple[Any, ...]:
    """(device, inode) of an existing file (links followed), else its resolved path."""
    try:
        st = os.stat(path)
    except OSError:
        return ("path", os.path.realpath(path))
    return ("inode", st.st_dev, st.st_ino)


def check_not_an_input(paths: list[str], output: str | os.PathLike) -> None:
    """Refuse an ``output`` that is one of the inputs ``paths`` (by name, or by file: a
    symlink or a hard link to an input, same device and inode); its journal and lock too.

    Raises
    ------
    ParameterError
        The output, its journal or its lock file is an input (nothing has been written).

    Examples
    --------
    >>> check_not_an_input(["a.mcap", "b.mcap"], "a.mcap")
    Traceback (most recent call last):
    ...
    sysid.errors.ParameterError: output a.mcap is the input a.mcap: it would be overwritten ...
    """
    own = {_identity(p): p for p in own_paths(output)}
    for p in paths:
        hit = own.get(_identity(p))
        if hit is not None:
            raise ParameterError(
                f"output {output} is the input {p}: it would be overwritten "
                f"({'the table' if hit == Path(output) else hit.name}); give the table "
                "another name")


def is_own_output(path: str | os.PathLike, output: str | os.PathLike) -> bool:
    """``path`` is the output table, its journal or its lock (same file or same name)."""
    ident = _identity(path)
    return any(ident == _identity(p) for p in own_paths(output))


def _holder(fd: int) -> dict[str, Any]:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        data = json.loads(os.read(fd, 4096).decode("utf-8") or "{}")
    except (OSError, ValueError):
        data = {}
    return data if isinstance(data, dict) else {}


def _describe(holder: dict[str, Any]) -> str:
    return (f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}, since "
            f"{holder.get('since', '?')}")


class OutputLock:
    """Hold an exclusive lock on a batch's output (table and journal) while in the block.

    ``fcntl.flock(LOCK_EX)`` on ``<output>.lock``, whose content names the holder (JSON:
    ``pid``, ``host``, ``since`` in UTC). The kernel drops the lock when the holder's
    process ends, however it ends; the file is removed on release. Without ``wait`` a
    lock held elsewhere raises at once; with ``wait`` the block starts once the other
    run has ended. Locks on NFS work where the server supports them (Linux maps flock to
    POSIX locks there).

    Raises
    ------
    OutputBusyError
        Another run holds the lock and ``wait`` is False (the message names it).

    Examples
    --------
    >>> import tempfile
    >>> out = Path(tempfile.mkdtemp()) / "r.parquet"
    >>> with OutputLock(out):
    ...     with OutputLock(out):
    ...         pass
    Traceback (most recent call last):
    ...
    sysid.errors.OutputBusyError: ...r.parquet: another batch is writing this table (pid ...
    >>> lock_path(out).exists()
    False
    """

    def __init__(self, output: str | os.PathLike, *, wait: bool = False) -> None:
        self.output = Path(output)
        self.path = lock_path(self.output)
        self.wait = bool(wait)
        self._fd: int | None = None

    def _open_locked(self) -> int:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _describe(_holder(fd))
                if not self.wait:
                    raise OutputBusyError(
                        f"{self.output}: another batch is writing this table ({holder}); "
                        "give another -o, or --wait to queue behind it") from None
                log.warning("%s: waiting for the batch that writes it (%s)", self.output,
                            holder)
                fcntl.flock(fd, fcntl.LOCK_EX)
        except BaseException:
            os.close(fd)
            raise
        return fd

    def acquire(self) -> None:
        """Take the lock (see the class); a no-op where ``fcntl`` is missing."""
        if fcntl is None:  # pragma: no cover - Windows
            log.warning("%s: no file locks on this platform; run one batch per table",
                        self.output)
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = self._open_locked()
            # the previous holder may have removed the file we locked: lock the one in place
            try:
                st, fst = os.stat(self.path), os.fstat(fd)
            except FileNotFoundError:
                os.close(fd)
                continue
            if (st.st_dev, st.st_ino) == (fst.st_dev, fst.st_ino):
                break
            os.close(fd)
        since = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, (json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                  "since": since}) + "\n").encode("utf-8"))
        self._fd = fd

    def release(self) -> None:
        """Remove the lock file and drop the lock (removed first, while still held)."""
        if self._fd is None:
            return
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> OutputLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
