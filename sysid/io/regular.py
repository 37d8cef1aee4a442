"""Only regular files are read: a FIFO, device or socket among the inputs is refused unread.

A FIFO without a writer blocks the reader for ever, ``/dev/zero`` never ends, and a
socket cannot even be opened: a log is a regular file, checked before anything opens
it (:func:`check_regular`: the loaders; :func:`open_regular`, which also opens it
without blocking and checks what it opened: the batch's content hash).
"""

from __future__ import annotations

import os
import stat

from sysid.errors import NotARegularFileError

__all__ = ["check_regular", "open_regular"]

_KINDS = ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISDIR, "a directory"))


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def _refuse_unless_regular(path: str | os.PathLike, st: os.stat_result) -> None:
    if not stat.S_ISREG(st.st_mode):
        raise NotARegularFileError(f"{path}: not a regular file ({_kind(st.st_mode)})")


def check_regular(path: str | os.PathLike) -> None:
    """Refuse ``path`` unless it is (or links to) a regular file; nothing is opened.

    Raises
    ------
    NotARegularFileError
        A FIFO, device, socket or directory, or a link to one ("not a regular file").
    OSError
        The file does not exist or cannot be examined.

    Examples
    --------
    >>> check_regular("/dev/zero")
    Traceback (most recent call last):
    ...
    sysid.errors.NotARegularFileError: /dev/zero: not a regular file (a character device)
    """
    _refuse_unless_regular(path, os.stat(path))


def open_regular(path: str | os.PathLike) -> int:
    """Open ``path`` read-only and return the descriptor, if it is a regular file.

    ``os.stat`` first (a socket cannot be opened), then the file is opened non-blocking
    (a FIFO would block without a writer) and ``fstat`` checks what was opened: a file
    swapped for a FIFO between the two is refused too. The caller closes the descriptor.

    Raises
    ------
    NotARegularFileError
        A FIFO, device, socket or directory, or a link to one ("not a regular file").
    OSError
        The file cannot be opened (FileNotFoundError, PermissionError, ...).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> d = Path(tempfile.mkdtemp()); os.mkfifo(d / "pipe")
    >>> open_regular(d / "pipe")
    Traceback (most recent call last):
    ...
    sysid.errors.NotARegularFileError: ...pipe: not a regular file (a FIFO)
    """
    check_regular(path)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0)
                 | getattr(os, "O_CLOEXEC", 0))
    try:
        _refuse_unless_regular(path, os.fstat(fd))
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd
