"""Plain JSON values from results: the one :func:`json_safe` of :mod:`sysid`.

The fit's ``summary()`` and every verb's ``--json`` output go through it, so that numpy
numbers, read-only views (:mod:`sysid.frozen`) and non-finite floats are written one way.
(:mod:`frf`, which never imports :mod:`sysid`, keeps its own for its FRF files and
summaries, in :mod:`frf.frequency_response`.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["json_safe"]


def json_safe(obj: Any) -> Any:
    """``obj`` in the values JSON holds: dicts with str keys, lists, numbers, strings, None.

    Mappings (read-only views too) become dicts with ``str`` keys, lists and tuples lists,
    numpy arrays nested lists, numpy scalars Python ones; a non-finite float (NaN, ±inf)
    becomes None. Anything else is returned as it is (``json.dumps`` then names what it
    cannot write).

    Parameters
    ----------
    obj : any
        Nested mappings, sequences, arrays and scalars.

    Returns
    -------
    any
        The same structure in plain Python values.

    Examples
    --------
    >>> from types import MappingProxyType
    >>> json_safe(MappingProxyType({"a": np.float64("nan"), 1: (np.int64(2),
    ...                                                          np.array([0.5, np.inf]))}))
    {'a': None, '1': [2, [0.5, None]]}
    """
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
