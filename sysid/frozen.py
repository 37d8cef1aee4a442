"""Read-only views for the fields of frozen results (STYLE: immutable, validated data).

A frozen dataclass only stops re-binding its fields; a ``dict`` or an array inside
it can still be changed in place. :func:`read_only` makes the contents read-only
too, so a result is read-only all the way down.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = ["freeze_fields", "read_only", "thawed"]


def read_only(value: Any) -> Any:
    """A read-only equivalent of ``value``, recursively.

    Mappings become :class:`types.MappingProxyType` over a new dict, lists and tuples
    become tuples, numpy arrays become read-only copies; anything else is returned
    as it is.

    Examples
    --------
    >>> v = read_only({"rmse": {"G23": 1.0}, "band": [0.1, 20.0]})
    >>> v["band"]
    (0.1, 20.0)
    >>> v["rmse"]["G23"] = 2.0
    Traceback (most recent call last):
    ...
    TypeError: 'mappingproxy' object does not support item assignment
    """
    if isinstance(value, Mapping):
        return MappingProxyType({k: read_only(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(read_only(v) for v in value)
    if isinstance(value, np.ndarray):
        out = np.array(value, copy=True)
        out.setflags(write=False)
        return out
    return value


def freeze_fields(result: Any, names: Iterable[str] | None = None) -> None:
    """Replace fields of a frozen dataclass by their :func:`read_only` form, in place.

    Meant for ``__post_init__``; ``names`` defaults to every field (values that are no
    container stay as they are).

    Examples
    --------
    >>> @dataclasses.dataclass(frozen=True)
    ... class Result:
    ...     poles: np.ndarray
    ...     def __post_init__(self):
    ...         freeze_fields(self)
    >>> Result(np.zeros(2)).poles.flags.writeable
    False
    """
    if names is None:
        names = [f.name for f in dataclasses.fields(result)]
    for name in names:
        object.__setattr__(result, name, read_only(getattr(result, name)))


def thawed(value: Any) -> Any:
    """Plain, writable Python containers from :func:`read_only` output (for JSON, TOML).

    >>> thawed(read_only({"a": (1, 2)}))
    {'a': [1, 2]}
    """
    if isinstance(value, Mapping):
        return {k: thawed(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [thawed(v) for v in value]
    return value
