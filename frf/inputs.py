"""Checks and conversions of the signals every estimator takes (shared by the estimators)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from frf.errors import LengthMismatchError, NonFiniteError, ShapeError

__all__ = ["as_input", "as_outputs", "as_record", "check_finite", "check_fs", "detrender",
           "signal_names"]


def signal_names(x: Any) -> tuple[str, ...] | None:
    """The names a pandas signal carries: a ``DataFrame``'s columns, a named ``Series``.

    Duck-typed (pandas is not imported); None for arrays and unnamed series.

    >>> import pandas as pd
    >>> signal_names(pd.Series([1.0, 2.0], name="M_mot")), signal_names([1.0, 2.0])
    (('M_mot',), None)
    """
    columns = getattr(x, "columns", None)
    if columns is not None:
        return tuple(str(c) for c in columns)
    name = getattr(x, "name", None)
    if name is not None and getattr(x, "ndim", None) == 1:
        return (str(name),)
    return None


def as_input(u: Any, name: str) -> np.ndarray:
    """A real 1-D signal as contiguous float64; an (n, 1) column is accepted."""
    a = np.asarray(u)
    if a.ndim == 2 and a.shape[1] == 1:
        a = a[:, 0]
    if a.ndim != 1:
        raise ShapeError(f"{name}: expected shape (n,), got {np.shape(u)}")
    if np.iscomplexobj(a):
        raise ShapeError(f"{name}: expected a real signal, got dtype {a.dtype}")
    return np.ascontiguousarray(a, dtype=float)


def as_outputs(y: Any, name: str) -> np.ndarray:
    """Real signals as float64 of shape (n, k); a 1-D signal becomes (n, 1)."""
    a = np.asarray(y)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ShapeError(f"{name}: expected shape (n,) or (n, k), got {np.shape(y)}")
    if np.iscomplexobj(a):
        raise ShapeError(f"{name}: expected real signals, got dtype {a.dtype}")
    return np.asarray(a, dtype=float)


def check_finite(a: np.ndarray, name: str) -> None:
    """Raise :class:`~frf.errors.NonFiniteError` naming the first non-finite sample."""
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1))
        raise NonFiniteError(
            f"{name}: contains NaN or inf ({bad.size} samples, first at index {bad[0]})"
        )


def check_fs(fs: Any) -> float:
    """The sampling rate as a positive finite float, Hz."""
    try:
        value = float(fs)
    except (TypeError, ValueError):
        raise ShapeError(f"fs: expected a positive number, got {fs!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise ShapeError(f"fs: expected a positive finite sampling rate, got {fs!r}")
    return value


def detrender(detrend: Any, nperseg: int) -> Callable[[np.ndarray], np.ndarray]:
    """Segment detrending as a function: ``False``/``None``, ``"constant"``, ``"linear"``
    (scipy's vocabulary) or a callable."""
    if detrend is False or detrend is None:
        return lambda seg: np.array(seg, dtype=float)
    if detrend == "constant":
        return lambda seg: seg - seg.mean(axis=-1, keepdims=True)
    if detrend == "linear":
        t = np.arange(nperseg, dtype=float)
        t -= t.mean()
        tt = float(t @ t)

        def linear(seg: np.ndarray) -> np.ndarray:
            out = seg - seg.mean(axis=-1, keepdims=True)
            slope = (out @ t) / tt
            out -= slope[..., None] * t
            return out

        return linear
    if callable(detrend):
        return lambda seg: np.asarray(detrend(np.array(seg)), dtype=float)
    raise ShapeError(
        f"detrend: expected 'constant', 'linear', False or a callable, got {detrend!r}"
    )


def as_record(u: Any, y: Any, fs: Any, input_name: str | None = None
              ) -> tuple[np.ndarray, np.ndarray, float]:
    """One input (n,), its outputs (n, k) and the rate, checked: one grid, finite, fs > 0.

    Raises
    ------
    LengthMismatchError
        u and y differ in length.
    NonFiniteError, ShapeError
        As :func:`as_input`, :func:`as_outputs`, :func:`check_finite`, :func:`check_fs`.
    """
    ua = as_input(u, "u")
    ya = as_outputs(y, "y")
    if ya.shape[0] != ua.size:
        raise LengthMismatchError(
            f"u has {ua.size} samples but y has {ya.shape[0]}; they must share one time grid"
        )
    fs_ = check_fs(fs)
    check_finite(ua, "u" if input_name is None else f"u ({input_name})")
    check_finite(ya, "y")
    return ua, ya, fs_
