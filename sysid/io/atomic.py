"""Atomic file output: write to a temporary file beside the target, then rename.

:func:`atomic_path` and :func:`write_bytes` are :mod:`frf`'s (``frf._atomic``, the one
implementation, kept in :mod:`frf` because :mod:`frf` must not import :mod:`sysid`);
this module is how :mod:`sysid` reaches them, and adds :func:`write_text`.
"""

from __future__ import annotations

import os

from frf._atomic import atomic_path, write_bytes

__all__ = ["atomic_path", "write_bytes", "write_text"]


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> p = Path(tempfile.mkdtemp()) / "sub" / "a.txt"
    >>> write_text(p, "ü")
    >>> p.read_bytes()
    b'\\xc3\\xbc'
    """
    write_bytes(path, text.encode("utf-8"))
