"""Values quoted in the loaders' error messages, spelled plainly.

Numbers written as ``123.0`` rather than numpy's ``np.float64(123.0)``; everything else as
its ``repr`` (strings quoted), cut to one short line.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["plain"]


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
