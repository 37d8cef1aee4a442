"""How far a log may inflate: the bound every reader checks before it allocates.

A log file names sizes inside itself (an MCAP chunk's uncompressed size, a MAT variable's
byte count, an HDF5 dataset's shape, a Parquet column chunk's uncompressed size, an MDF4
data block's original size).  A corrupt or hostile file can name sizes far beyond what it
holds (a *decompression bomb*), so each reader checks every declared size against an
:class:`InflateLimit` before it inflates or allocates, and inflates no further than the part's
own header declares:

* a part (one chunk, variable, dataset, column chunk or data block) may inflate to at most
  ``max(64 x file size, 256 MiB)`` bytes;
* the whole file may inflate to the same number of bytes in all, and hold at most that
  number divided by 8 samples (one float64 each).

``max_inflate_bytes=`` of :func:`sysid.load` / :func:`sysid.io.load_many`, or the
environment variable ``SYSID_MAX_INFLATE`` (bytes; suffixes ``K``, ``M``, ``G``, ``T``
in powers of 1024), sets the limit explicitly for logs that legitimately inflate more.
A size over the limit raises a one-line :class:`~sysid.errors.LogFormatError` naming the
part, its declared size and the limit.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

from sysid.errors import LogFormatError, ParameterError

__all__ = ["ENV_VAR", "Budget", "InflateLimit", "inflate_limit", "parse_size"]

#: Environment variable that sets the limit when no keyword does.
ENV_VAR = "SYSID_MAX_INFLATE"
#: Default per-part limit: this many times the file's size ...
RATIO = 64
#: ... but never below this many bytes.
FLOOR_BYTES = 256 << 20

_SIZE = re.compile(r"^\s*(\d+)\s*([KMGT]?)(?:i?B)?\s*$", re.IGNORECASE)


def parse_size(text: str | int, where: str = ENV_VAR) -> int:
    """Bytes from ``"2G"``, ``"512M"``, ``"1048576"`` (suffixes in powers of 1024).

    >>> parse_size("2G"), parse_size("512 MiB"), parse_size(4096)
    (2147483648, 536870912, 4096)
    """
    if isinstance(text, int) and not isinstance(text, bool):
        value = text
    else:
        m = _SIZE.match(str(text))
        if m is None:
            raise ParameterError(f"{where}: {text!r} is not a size; expected bytes, e.g. "
                                 f"1073741824 or 1G")
        value = int(m.group(1)) << (10 * " KMGT".index((m.group(2) or " ").upper()))
    if value <= 0:
        raise ParameterError(f"{where}: {text!r}; expected a positive number of bytes")
    return value


def _mib(n: int) -> str:
    return f" ({n / (1 << 20):.1f} MiB)" if n >= 1 << 20 else ""


@dataclass(frozen=True)
class InflateLimit:
    """Bounds for one file: per part and in total, in bytes and samples.

    Attributes
    ----------
    path : str
        The file the bound is for (named in every refusal).
    part_bytes : int
        Most bytes any one part may inflate to.
    total_bytes : int
        Most bytes all parts together may inflate to.
    total_samples : int
        Most samples (values of all signals) the file may yield.
    explicit : bool
        Whether the limit was set by the caller (keyword or environment variable).

    Examples
    --------
    >>> lim = InflateLimit("x.mcap", 1000, 1000, 125)
    >>> lim.check_part("chunk at byte 8", 999)
    >>> try:
    ...     lim.check_part("chunk at byte 8", 4096)
    ... except LogFormatError as exc:
    ...     print(str(exc)[:70])
    x.mcap: chunk at byte 8 declares 4096 bytes inflated; the limit is 100
    """

    path: str
    part_bytes: int
    total_bytes: int
    total_samples: int
    explicit: bool = False

    def refusal(self, what: str, size: int, verb: str = "declares", *,
                limit: int | None = None) -> LogFormatError:
        """The one-line error for ``what`` having ``size`` bytes over the limit."""
        limit = self.part_bytes if limit is None else limit
        how = ("set by max_inflate_bytes= or SYSID_MAX_INFLATE" if self.explicit else
               f"a part may inflate to max({RATIO} x file size, 256 MiB); raise it with "
               f"max_inflate_bytes= or {ENV_VAR}")
        return LogFormatError(f"{self.path}: {what} {verb} {size} bytes inflated"
                              f"{_mib(size)}; the limit is {limit} bytes{_mib(limit)} ({how})")

    def check_part(self, what: str, declared: int) -> None:
        """Raise when one part declares more than :attr:`part_bytes`."""
        if declared > self.part_bytes:
            raise self.refusal(what, int(declared))


def inflate_limit(path: str | os.PathLike, max_inflate_bytes: int | str | None = None
                  ) -> InflateLimit:
    """The limit for ``path``: the keyword, else ``SYSID_MAX_INFLATE``, else the default.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "x.csv"
    >>> _ = p.write_bytes(b"t,x\\n0,1\\n")
    >>> inflate_limit(p).part_bytes == 256 << 20, inflate_limit(p, "1G").part_bytes
    (True, 1073741824)
    """
    path = os.fspath(path)
    explicit = True
    if max_inflate_bytes is not None:
        part = parse_size(max_inflate_bytes, "max_inflate_bytes")
    elif os.environ.get(ENV_VAR):
        part = parse_size(os.environ[ENV_VAR], ENV_VAR)
    else:
        explicit = False
        try:
            size = os.path.getsize(path)
        except OSError:
            size = 0
        part = max(RATIO * size, FLOOR_BYTES)
    return InflateLimit(path, part, part, part // 8, explicit)


class Budget:
    """Running totals of one file's inflated bytes and samples against its limit.

    Examples
    --------
    >>> b = Budget(InflateLimit("x.mat", 100, 100, 10))
    >>> b.add_bytes("variable 'a'", 60)
    >>> try:
    ...     b.add_bytes("variable 'b'", 60)
    ... except LogFormatError as exc:
    ...     print(str(exc)[:72])
    x.mat: variable 'b' brings the file's total to 120 bytes inflated; the l
    """

    def __init__(self, limit: InflateLimit) -> None:
        self.limit = limit
        self.bytes = 0
        self.samples = 0

    def add_bytes(self, what: str, n: int) -> None:
        """Count ``n`` more inflated bytes of ``what`` (checking the part limit too)."""
        self.limit.check_part(what, n)
        self.bytes += int(n)
        if self.bytes > self.limit.total_bytes:
            raise self.limit.refusal(what, self.bytes, "brings the file's total to",
                                     limit=self.limit.total_bytes)

    def add_samples(self, what: str, n: int) -> None:
        """Count ``n`` more samples of ``what``."""
        self.samples += int(n)
        if self.samples > self.limit.total_samples:
            raise LogFormatError(
                f"{self.limit.path}: {what} brings the file's total to {self.samples} "
                f"samples; the limit is {self.limit.total_samples} samples (the inflate limit "
                f"/ 8; raise it with max_inflate_bytes= or {ENV_VAR})")
