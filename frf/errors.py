"""Typed errors of :mod:`frf`.

Every error subclasses :class:`FRFError`, itself a :class:`ValueError`, so that
callers may catch either. Messages name the offending argument and say what was
expected and what was found.
"""

from __future__ import annotations

__all__ = [
    "ConstantInputError",
    "ConstantSignalError",
    "FRFError",
    "GridMismatchError",
    "LengthMismatchError",
    "NonFiniteError",
    "SegmentLengthError",
    "ShapeError",
]


class FRFError(ValueError):
    """Base class of every error raised by :mod:`frf`."""


class ShapeError(FRFError):
    """An array has the wrong number of dimensions or the wrong shape."""


class LengthMismatchError(ShapeError):
    """Two signals that must share one time grid have different lengths."""


class NonFiniteError(FRFError):
    """A signal or an array contains NaN or infinite values."""


class SegmentLengthError(FRFError):
    """``nperseg``/``noverlap``/the period do not fit the signal (too long, too short)."""


class ConstantSignalError(FRFError):
    """A signal has no variation at all, so a spectrum ratio is undefined."""


class ConstantInputError(ConstantSignalError):
    """The input (excitation) signal is constant: it carries no excitation."""


class GridMismatchError(FRFError):
    """Two FRFs (or an FRF and an array) are not on the same frequency grid or shape."""
