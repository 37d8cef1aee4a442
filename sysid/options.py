"""Keyword arguments onto the frozen option objects of the solvers: one rule for all four.

:func:`sysid.fit` (:class:`~sysid.identification.options.FitSettings`),
:func:`sysid.controllers.lmi.lmi_hinf`, :func:`sysid.controllers.structured.structured_hinf`
and :func:`sysid.controllers.synthesis.synthesize_hinf` take a frozen options object and
still accept each option as a keyword argument: the keywords are applied on top of the
object by :func:`dataclasses.replace`, and a keyword that names no option is a
:class:`~sysid.errors.ParameterError`, not silently ignored.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

from sysid.errors import ParameterError

__all__ = ["with_overrides"]

T = TypeVar("T")


def with_overrides(options: T | None, cls: type[T], overrides: Mapping[str, Any],
                   what: str) -> T:
    """``options`` (default ``cls()``) with the keyword ``overrides`` applied.

    Parameters
    ----------
    options : cls instance or None
    cls : type
        The frozen options dataclass.
    overrides : mapping
        Option names and values (the solver's ``**kwargs``).
    what : str
        The solver's name, for the error message (``"fit"`` reads ``fit(): ...``).

    Returns
    -------
    cls instance

    Raises
    ------
    ParameterError
        ``options`` is not a ``cls``, or a keyword names no field of ``cls``.

    Examples
    --------
    >>> @dataclasses.dataclass(frozen=True)
    ... class Opts:
    ...     rtol: float = 1e-3
    >>> with_overrides(None, Opts, {"rtol": 1e-4}, "solver")
    Opts(rtol=0.0001)
    >>> with_overrides(None, Opts, {"rtl": 1e-4}, "solver")
    Traceback (most recent call last):
    ...
    sysid.errors.ParameterError: solver(): unknown option 'rtl': expected a field of Opts (rtol)
    """
    if options is None:
        options = cls()
    elif not isinstance(options, cls):
        raise ParameterError(f"{what}(): options: expected a {cls.__name__}, got "
                             f"{type(options).__name__}")
    if not overrides:
        return options
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = [key for key in overrides if key not in names]
    if unknown:
        many = len(unknown) > 1
        raise ParameterError(f"{what}(): unknown option{'s' if many else ''} "
                             f"{', '.join(repr(k) for k in unknown)}: expected "
                             f"{'fields' if many else 'a field'} of {cls.__name__} "
                             f"({', '.join(names)})")
    return dataclasses.replace(options, **overrides)
