"""Values quoted in the loaders' error messages, spelled plainly; truncation named first.

Numbers written as ``123.0`` rather than numpy's ``np.float64(123.0)``; everything else as
its ``repr`` (strings quoted), cut to one short line.  An error that follows the recovery of
a truncated log (its metadata lost with the tail, say) names the truncation before its own
reason: :func:`after_truncation`, :func:`names_truncation_first`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np

from sysid.errors import SysidError

__all__ = ["after_truncation", "names_truncation_first", "one_line", "one_line_error", "plain",
           "truncation_note"]

#: How every truncation warning of the loaders begins, after ``"<path>: "``.
TRUNCATED = "truncated at byte "

F = TypeVar("F", bound=Callable[..., Any])


def plain(value: Any, limit: int = 60) -> str:
    """``value`` for an error message: numpy scalars and arrays as plain Python values.

    Parameters
    ----------
    value : object
    limit : int
        Longest text returned; longer ones end in ``...``.

    Returns
    -------
    str

    Examples
    --------
    >>> plain(np.float64(123.0)), plain(np.int64(-2)), plain("a"), plain(np.array([1.5, 2.0]))
    ('123.0', '-2', "'a'", '[1.5, 2.0]')
    """
    if isinstance(value, np.generic | np.ndarray):
        value = value.tolist()
    elif isinstance(value, list | tuple):
        value = type(value)(v.tolist() if isinstance(v, np.generic) else v for v in value)
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def truncation_note(warnings: Sequence[str], source: str) -> str | None:
    """The truncation among a recording's ``warnings`` (None when the file was complete).

    >>> truncation_note(["f.mcap: truncated at byte 90 (recovered 1 chunk); 4 bytes dropped"],
    ...                 "f.mcap")
    'truncated at byte 90 (recovered 1 chunk)'
    """
    head = f"{source}: {TRUNCATED}"
    for w in warnings:
        if w.startswith(head):
            return w[len(source) + 2:].split("; ")[0]
    return None


def after_truncation(exc: SysidError, source: str, note: str | None) -> SysidError:
    """``exc`` again (same type), its message naming the truncation ``note`` first.

    >>> from sysid.errors import FitError
    >>> str(after_truncation(FitError("f.mcap: no system; pass --system"), "f.mcap",
    ...                      "truncated at byte 90 (recovered 1 chunk)"))
    'f.mcap: truncated at byte 90 (recovered 1 chunk); after that: no system; pass --system'
    """
    text = str(exc)
    if not note or TRUNCATED in text:
        return exc
    rest = text[len(source) + 2:] if text.startswith(f"{source}: ") else text
    try:
        new = type(exc)(f"{source}: {note}; after that: {rest}")
    except TypeError:  # an error class with another constructor: keep it as it is
        return exc
    return new


def names_truncation_first(func: F) -> F:
    """Decorate a function of a Recording (first argument) so its typed errors name the
    recording's truncation first, when the loader recovered it from a truncated file."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except SysidError as exc:
            rec = args[0] if args else kwargs.get("recording")
            meta = getattr(rec, "metadata", None)
            if meta is None:
                raise
            source = str(getattr(meta, "source", ""))
            note = truncation_note(tuple(getattr(meta, "warnings", ())), source)
            new = after_truncation(exc, source, note)
            if new is exc:
                raise
            raise new from None

    return wrapper  # type: ignore[return-value]


def one_line(text: str, limit: int = 2000) -> str:
    """``text`` with every run of whitespace (newlines included) as one space, cut to
    ``limit`` characters.

    >>> one_line("Error tokenizing data.\\n  line 5\\n")
    'Error tokenizing data. line 5'
    """
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def one_line_error(exc: SysidError) -> SysidError:
    """``exc`` itself when its message is one line, else the same type on one line."""
    text = str(exc)
    if "\n" not in text and "\r" not in text and text.strip():
        return exc
    try:
        return type(exc)(one_line(text) or f"{type(exc).__name__} without a message")
    except TypeError:
        return exc
