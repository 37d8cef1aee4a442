"""The :class:`FRF` data object: a frequency grid and one complex response array.

One canonical array, views derived: ``response`` has shape ``(n_out, n_in, n_freq)``
beside ``freq_hz``; magnitude, phase, dB and the random-error bounds are properties.
The object is frozen and validated on construction; its arrays are read-only.
"""

from __future__ import annotations

import io
import json
import math
import numbers
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from frf._atomic import write_bytes
from frf.errors import GridMismatchError, NonFiniteError, ShapeError

__all__ = ["FRF", "load"]

_FORMAT = "frf-npz/1"


#: The optional arrays of an FRF, as :meth:`FRF.save` writes them.
_OPTIONAL_ARRAYS = ("coherence", "n_independent", "response_variance", "excited",
                    "output_covariance", "dof", "distortion_variance")


def _readonly(a: np.ndarray, copied: bool = False) -> np.ndarray:
    """A read-only array; copies unless ``copied`` says ``a`` is already a private copy."""
    a = a if copied else np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _names(value: Sequence[str] | str | None, n: int, default: str, what: str) -> tuple[str, ...]:
    if value is None:
        return tuple(f"{default}{i}" for i in range(n)) if n > 1 else (default,)
    if isinstance(value, str):
        value = (value,)
    names = tuple(str(v) for v in value)
    if len(names) != n:
        raise ShapeError(f"{what}: expected {n} names, got {len(names)} ({names!r})")
    if len(set(names)) != len(names):
        raise ShapeError(f"{what}: names must be unique, got {names!r}")
    return names


def _units(value: Sequence[str] | str | None, n: int, what: str) -> tuple[str, ...]:
    if value is None:
        return ("",) * n
    if isinstance(value, str):
        value = (value,) * n
    units = tuple(str(v) for v in value)
    if len(units) != n:
        raise ShapeError(f"{what}: expected {n} units, got {len(units)} ({units!r})")
    return units


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, complex):
        return {"re": _json_safe(obj.real), "im": _json_safe(obj.imag)}
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    return repr(obj)


def _frozen(obj: Any) -> Any:
    """JSON-like data read-only all the way down: mappings as mapping proxies, lists as
    tuples (:func:`_json_safe` turns them back into dicts and lists)."""
    if isinstance(obj, Mapping):
        return MappingProxyType({k: _frozen(v) for k, v in obj.items()})
    if isinstance(obj, list | tuple):
        return tuple(_frozen(v) for v in obj)
    return obj


@dataclass(frozen=True, eq=False)
class FRF:
    """Frequency-response function estimate on a frequency grid.

    Parameters
    ----------
    freq_hz : array_like, shape (n_freq,)
        Frequencies in Hz, finite, non-negative and strictly increasing.
    response : array_like, shape (n_out, n_in, n_freq)
        Complex response ``output / input``. A 1-D array is read as SISO. Bins
        where the input carried no power at all may be NaN; nothing else may be.
    coherence : array_like or None, shape (n_out, n_in, n_freq)
        Magnitude-squared coherence in [0, 1], or None when not defined.
    n_averages : int
        Number of segments (Welch) or periods (periodic averaging) averaged.
    input_names, output_names : sequence of str
        Unique signal names; defaults ``"u"``/``"u0"...`` and ``"y"``/``"y0"...``.
    input_units, output_units : sequence of str or str
        Unit of each signal (SI, e.g. ``"Nm"``, ``"rad"``); the response of
        output i to input j is in ``output_units[i] / input_units[j]``.
    estimator : str
        ``"H1"``, ``"H2"``, ``"Hv"``, ``"periodic"``, ``"indirect"``,
        ``"joint_io"``, ``"model"`` or ``"arithmetic"``.
    settings : mapping
        JSON-safe description of how the estimate was made (fs, nperseg, ...); kept as a
        read-only copy (mappings as :class:`types.MappingProxyType`, lists as tuples).
    n_independent : array_like or None, shape (n_freq,)
        Equivalent number of statistically independent averages n_d behind each
        frequency (see :func:`frf.uncertainty.effective_averages`).
    response_variance : array_like or None, shape (n_out, n_in, n_freq)
        Variance E|Ĥ − H|² of the complex estimate (first-order random error;
        inf where the data carry no information), the canonical array behind
        :attr:`magnitude_rel_error` and :attr:`phase_std_rad`.
    excited : array_like of bool or None, shape (n_freq,)
        True where the excitation covered the frequency (see
        :func:`frf.excitation.sweep_band`); None when unknown.
    output_covariance : array_like or None, shape (n_out, n_out, n_freq)
        Single-input FRFs only: the noise covariance of the estimate across outputs,
        E[(Ĥ_i − H_i) conj(Ĥ_j − H_j)] per frequency (Hermitian; its diagonal is
        ``response_variance``). Outputs measured through one input share its noise
        (the three steering channels): the fit needs the cross terms.
    dof : array_like or None, shape (n_freq,)
        Degrees of freedom of the (co)variance estimate per frequency: the residual
        degrees of freedom of a local polynomial model, M − 1 for M periods, ...
        (the spread of a variance estimate is about √(2/dof) of it); None when the
        variance is not estimated from residuals or repetitions.
    distortion_variance : array_like or None, shape (n_out, n_in, n_freq)
        Periodic excitation: the variance of the nonlinear distortions of the best
        linear approximation (from the non-excited lines), reported apart from the
        noise variance ``response_variance``; None when not estimated.

    Raises
    ------
    ShapeError
        Shapes or names do not agree.
    NonFiniteError
        ``freq_hz`` is not finite, the response holds infinities, or a
        variance/coherence is non-finite where the response is finite.

    Examples
    --------
    >>> import numpy as np, frf
    >>> h = frf.FRF([1.0, 2.0], [1 + 1j, 2j], input_names=["M_mot"], output_names=["omega_p"])
    >>> h.response.shape, h["omega_p"].output_names
    ((1, 1, 2), ('omega_p',))
    >>> np.round(h.magnitude_db[0, 0], 3)
    array([3.01 , 6.021])
    """

    freq_hz: np.ndarray
    response: np.ndarray
    coherence: np.ndarray | None = None
    n_averages: int = 1
    input_names: tuple[str, ...] | None = None
    output_names: tuple[str, ...] | None = None
    input_units: tuple[str, ...] | None = None
    output_units: tuple[str, ...] | None = None
    estimator: str = "H1"
    settings: Mapping[str, Any] = field(default_factory=dict)
    n_independent: np.ndarray | None = None
    response_variance: np.ndarray | None = None
    excited: np.ndarray | None = None
    output_covariance: np.ndarray | None = None
    dof: np.ndarray | None = None
    distortion_variance: np.ndarray | None = None

    def __post_init__(self) -> None:
        f = np.asarray(self.freq_hz, dtype=float)
        if f.ndim != 1 or f.size == 0:
            raise ShapeError(f"freq_hz: expected a non-empty 1-D array, got shape {f.shape}")
        if not np.all(np.isfinite(f)):
            raise NonFiniteError("freq_hz: contains NaN or inf")
        if f[0] < 0 or np.any(np.diff(f) <= 0):
            raise ShapeError("freq_hz: must be non-negative and strictly increasing")
        r = np.asarray(self.response)
        if r.ndim == 1:
            r = r[None, None, :]
        if r.ndim != 3 or r.shape[2] != f.size:
            raise ShapeError(
                f"response: expected shape (n_out, n_in, {f.size}), got {np.shape(self.response)}"
            )
        r = np.array(r, dtype=complex, copy=True)
        if np.any(np.isinf(r)):
            raise NonFiniteError("response: contains inf")
        n_out, n_in, _ = r.shape
        finite = np.isfinite(r)
        set_ = object.__setattr__
        set_(self, "freq_hz", _readonly(f))
        set_(self, "response", _readonly(r, copied=True))
        if self.coherence is not None:
            c = np.asarray(self.coherence, dtype=float)
            if c.ndim == 1 and r.shape[:2] == (1, 1):
                c = c[None, None, :]
            if c.shape != r.shape:
                raise ShapeError(f"coherence: expected shape {r.shape}, got {c.shape}")
            ok = c[finite]
            if not np.all(np.isfinite(ok)):
                raise NonFiniteError("coherence: NaN or inf where the response is finite")
            if ok.size and (ok.min() < -1e-9 or ok.max() > 1 + 1e-9):
                raise ShapeError(
                    f"coherence: must lie in [0, 1], found [{ok.min():.3g}, {ok.max():.3g}]"
                )
            set_(self, "coherence", _readonly(c))
        if isinstance(self.n_averages, bool) or not isinstance(self.n_averages, numbers.Integral):
            raise ShapeError(f"n_averages: expected an integer, got {self.n_averages!r}")
        if self.n_averages < 1:
            raise ShapeError(f"n_averages: expected >= 1, got {self.n_averages}")
        set_(self, "n_averages", int(self.n_averages))
        set_(self, "input_names", _names(self.input_names, n_in, "u", "input_names"))
        set_(self, "output_names", _names(self.output_names, n_out, "y", "output_names"))
        set_(self, "input_units", _units(self.input_units, n_in, "input_units"))
        set_(self, "output_units", _units(self.output_units, n_out, "output_units"))
        set_(self, "estimator", str(self.estimator))
        set_(self, "settings", _frozen(_json_safe(dict(self.settings))))
        if self.n_independent is not None:
            nd = np.asarray(self.n_independent, dtype=float)
            if nd.ndim == 0:
                nd = np.full(f.size, float(nd))
            if nd.shape != f.shape:
                raise ShapeError(f"n_independent: expected shape {f.shape}, got {nd.shape}")
            if not np.all(np.isfinite(nd)) or np.any(nd <= 0):
                raise ShapeError("n_independent: must be finite and positive")
            set_(self, "n_independent", _readonly(nd))
        if self.response_variance is not None:
            v = np.asarray(self.response_variance, dtype=float)
            if v.shape != r.shape:
                raise ShapeError(f"response_variance: expected shape {r.shape}, got {v.shape}")
            vf = v[finite]
            if np.any(np.isnan(vf)) or np.any(vf < 0):
                raise NonFiniteError(
                    "response_variance: must be >= 0 (inf allowed: no information) where the "
                    "response is finite"
                )
            set_(self, "response_variance", _readonly(v))
        if self.excited is not None:
            e = np.asarray(self.excited)
            if e.shape != f.shape or e.dtype != bool:
                raise ShapeError(f"excited: expected a bool array of shape {f.shape}")
            set_(self, "excited", _readonly(e))
        self._check_noise_fields(r.shape, finite)

    def _check_noise_fields(self, shape: tuple[int, int, int], finite: np.ndarray) -> None:
        """Validate and freeze ``output_covariance``, ``dof`` and ``distortion_variance``."""
        n_out, n_in, n_freq = shape
        set_ = object.__setattr__
        if self.output_covariance is not None:
            c = np.array(self.output_covariance, dtype=complex)
            if n_in != 1 or c.shape != (n_out, n_out, n_freq):
                raise ShapeError(f"output_covariance: expected shape {(n_out, n_out, n_freq)} "
                                 f"(single-input FRFs only), got {c.shape}")
            ok = np.all(finite[:, 0, :], axis=0)
            if np.any(np.isnan(c[..., ok])):
                raise NonFiniteError("output_covariance: NaN where the response is finite")
            set_(self, "output_covariance", _readonly(c))
        if self.dof is not None:
            d = np.asarray(self.dof, dtype=float)
            if d.ndim == 0:
                d = np.full(n_freq, float(d))
            if d.shape != (n_freq,) or np.any(np.isnan(d)) or np.any(d <= 0):
                raise ShapeError(f"dof: expected positive values of shape {(n_freq,)}")
            set_(self, "dof", _readonly(d))
        if self.distortion_variance is not None:
            v = np.asarray(self.distortion_variance, dtype=float)
            if v.shape != shape:
                raise ShapeError(f"distortion_variance: expected shape {shape}, got {v.shape}")
            if np.any(np.isnan(v[finite])) or np.any(v[finite] < 0):
                raise NonFiniteError("distortion_variance: must be >= 0 where the response "
                                     "is finite")
            set_(self, "distortion_variance", _readonly(v))

    # ------------------------------------------------------------------ shape
    @property
    def n_freq(self) -> int:
        """Number of frequencies."""
        return int(self.freq_hz.size)

    @property
    def n_out(self) -> int:
        """Number of outputs."""
        return int(self.response.shape[0])

    @property
    def n_in(self) -> int:
        """Number of inputs."""
        return int(self.response.shape[1])

    @property
    def omega_rad_s(self) -> np.ndarray:
        """Angular frequencies 2π·freq_hz in rad/s."""
        return 2.0 * np.pi * self.freq_hz

    @property
    def units(self) -> dict[str, str]:
        """Unit of every signal, ``{name: unit}`` (outputs and inputs)."""
        out = dict(zip(self.output_names, self.output_units, strict=True))
        out.update(zip(self.input_names, self.input_units, strict=True))
        return out

    @property
    def response_units(self) -> tuple[tuple[str, ...], ...]:
        """Unit of each response entry, ``"<output unit>/<input unit>"``, shape (n_out, n_in)."""
        return tuple(
            tuple(f"{yo}/{ui}" if (yo or ui) else "" for ui in self.input_units)
            for yo in self.output_units
        )

    # ------------------------------------------------------------------ views
    @property
    def magnitude(self) -> np.ndarray:
        """``|response|``, shape (n_out, n_in, n_freq)."""
        return np.abs(self.response)

    @property
    def magnitude_db(self) -> np.ndarray:
        """``20 log10 |response|`` in dB."""
        with np.errstate(divide="ignore"):
            return 20.0 * np.log10(self.magnitude)

    @property
    def phase(self) -> np.ndarray:
        """Phase in rad, unwrapped along frequency."""
        ph = np.angle(self.response)
        ok = np.isfinite(ph)
        if ok.all():
            return np.unwrap(ph, axis=-1)
        out = np.full_like(ph, np.nan)
        for idx in np.ndindex(ph.shape[:2]):
            m = ok[idx]
            out[idx][m] = np.unwrap(ph[idx][m])
        return out

    @property
    def phase_deg(self) -> np.ndarray:
        """Unwrapped phase in degrees."""
        return np.degrees(self.phase)

    # ------------------------------------------------------------ error bounds
    @property
    def magnitude_rel_error(self) -> np.ndarray | None:
        """Normalized random error of ``|H|``, ε = σ(|Ĥ|)/|H|, or None if unknown.

        For Welch estimates this is Bendat & Piersol's
        ``sqrt(1 − γ²) / (|γ| sqrt(2 n_d))`` (:mod:`frf.uncertainty`); in general
        ``sqrt(response_variance / 2) / |H|`` (half the complex variance lies
        along the radius).
        """
        if self.response_variance is None:
            return None
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.sqrt(self.response_variance / 2.0) / self.magnitude

    @property
    def phase_std_rad(self) -> np.ndarray | None:
        """Standard deviation of the phase in rad (≈ :attr:`magnitude_rel_error`)."""
        return self.magnitude_rel_error

    @property
    def response_std(self) -> np.ndarray | None:
        """Standard deviation of the complex estimate, ``sqrt(response_variance)``.

        Inverse weights for a complex least-squares fit: ``w = 1 / response_std``.
        """
        if self.response_variance is None:
            return None
        return np.sqrt(self.response_variance)

    # --------------------------------------------------------------- indexing
    def _index(self, key: int | str | slice | Sequence, names: tuple[str, ...], what: str) -> list:
        n = len(names)
        if isinstance(key, slice):
            return list(range(n))[key]
        if isinstance(key, str | numbers.Integral):
            key = [key]
        out = []
        for k in key:
            if isinstance(k, str):
                if k not in names:
                    raise KeyError(f"{what} {k!r} not in {names!r}")
                out.append(names.index(k))
            elif isinstance(k, numbers.Integral) and not isinstance(k, bool):
                if not -n <= int(k) < n:
                    raise IndexError(f"{what} index {k} out of range for {n}")
                out.append(int(k) % n)
            else:
                raise KeyError(f"{what}: cannot index by {k!r}")
        return out

    def __getitem__(self, key: Any) -> FRF:
        """Sub-FRF by output (and input) name or index: ``h["M_tb"]``, ``h["M_tb", "M_mot"]``."""
        if isinstance(key, tuple) and len(key) == 2:
            out_key, in_key = key
        else:
            out_key, in_key = key, slice(None)
        io_ = self._index(out_key, self.output_names, "output")
        ii = self._index(in_key, self.input_names, "input")
        sel = np.ix_(io_, ii, np.arange(self.n_freq))
        return replace(
            self,
            response=self.response[sel],
            coherence=None if self.coherence is None else self.coherence[sel],
            response_variance=None
            if self.response_variance is None
            else self.response_variance[sel],
            output_covariance=None
            if self.output_covariance is None or len(ii) != 1
            else self.output_covariance[np.ix_(io_, io_, np.arange(self.n_freq))],
            distortion_variance=None
            if self.distortion_variance is None
            else self.distortion_variance[sel],
            output_names=tuple(self.output_names[i] for i in io_),
            output_units=tuple(self.output_units[i] for i in io_),
            input_names=tuple(self.input_names[i] for i in ii),
            input_units=tuple(self.input_units[i] for i in ii),
        )

    def channel(self, output: int | str = 0, input: int | str = 0) -> np.ndarray:  # noqa: A002
        """The 1-D complex response of one output to one input."""
        i = self._index(output, self.output_names, "output")[0]
        j = self._index(input, self.input_names, "input")[0]
        return self.response[i, j]

    def _take(self, mask: np.ndarray) -> FRF:
        return replace(
            self,
            freq_hz=self.freq_hz[mask],
            response=self.response[..., mask],
            coherence=None if self.coherence is None else self.coherence[..., mask],
            n_independent=None if self.n_independent is None else self.n_independent[mask],
            response_variance=None
            if self.response_variance is None
            else self.response_variance[..., mask],
            excited=None if self.excited is None else self.excited[mask],
            output_covariance=None
            if self.output_covariance is None
            else self.output_covariance[..., mask],
            dof=None if self.dof is None else self.dof[mask],
            distortion_variance=None
            if self.distortion_variance is None
            else self.distortion_variance[..., mask],
        )

    def select(self, f_min: float | None = None, f_max: float | None = None) -> FRF:
        """The FRF restricted to ``f_min <= freq_hz <= f_max`` (Hz; None = open end).

        Raises
        ------
        ShapeError
            No frequency lies in the range.
        """
        lo = -np.inf if f_min is None else float(f_min)
        hi = np.inf if f_max is None else float(f_max)
        mask = (self.freq_hz >= lo) & (self.freq_hz <= hi)
        if not mask.any():
            raise ShapeError(
                f"select: no frequency in [{lo}, {hi}] Hz (grid "
                f"{self.freq_hz[0]:.4g}..{self.freq_hz[-1]:.4g} Hz)"
            )
        return self._take(mask)

    def excited_only(self) -> FRF:
        """The FRF at the frequencies marked as excited (see :attr:`excited`)."""
        if self.excited is None:
            raise ShapeError("excited_only: this FRF carries no excitation mask")
        if not self.excited.any():
            raise ShapeError("excited_only: no frequency is marked as excited")
        return self._take(self.excited)

    def with_excited(self, excited: np.ndarray) -> FRF:
        """A copy with the excitation mask replaced (bool array of shape (n_freq,))."""
        return replace(self, excited=np.asarray(excited, dtype=bool))

    # ------------------------------------------------------------- arithmetic
    def _check_grid(self, other: FRF) -> None:
        if other.freq_hz.shape != self.freq_hz.shape or not np.allclose(
            other.freq_hz, self.freq_hz, rtol=1e-12, atol=0.0
        ):
            raise GridMismatchError(
                f"frequency grids differ: {self.n_freq} points "
                f"{self.freq_hz[0]:.6g}..{self.freq_hz[-1]:.6g} Hz vs {other.n_freq} points "
                f"{other.freq_hz[0]:.6g}..{other.freq_hz[-1]:.6g} Hz"
            )

    def _operand(self, other: Any) -> tuple[np.ndarray, FRF | None]:
        if isinstance(other, FRF):
            self._check_grid(other)
            return other.response, other
        arr = np.asarray(other)
        if arr.ndim == 0:
            return arr.astype(complex), None
        if arr.shape[-1] != self.n_freq:
            raise GridMismatchError(
                f"array operand: last axis must have n_freq = {self.n_freq}, got {arr.shape}"
            )
        return arr.astype(complex), None

    def _combine(self, other: Any, op: str, reverse: bool = False) -> FRF:
        arr, o = self._operand(other)
        a, b = (arr, self.response) if reverse else (self.response, arr)
        try:
            shape = np.broadcast_shapes(np.shape(a), np.shape(b))
        except ValueError:
            raise GridMismatchError(
                f"cannot combine responses of shapes {np.shape(a)} and {np.shape(b)}"
            ) from None
        if shape != self.response.shape:
            raise GridMismatchError(
                f"result shape {shape} differs from this FRF's {self.response.shape}"
            )
        with np.errstate(divide="ignore", invalid="ignore"):
            res = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}[op](a, b)
        # a division by an exact zero has no finite value: it is stored as NaN
        res = np.where(np.isinf(res), np.nan, res)

        def names(mine: tuple[str, ...], theirs: tuple[str, ...]) -> tuple[str, ...]:
            if mine == theirs:
                return mine
            left, right = (theirs, mine) if reverse else (mine, theirs)
            return tuple(f"({x}{op}{y})" for x, y in zip(left, right, strict=True))

        out_names, in_names = self.output_names, self.input_names
        out_units, in_units = self.output_units, self.input_units
        if o is not None and o.response.shape == self.response.shape:
            out_names = names(self.output_names, o.output_names)
            in_names = names(self.input_names, o.input_names)
            if op in "+-":
                if o.output_units != out_units or o.input_units != in_units:
                    out_units = ("",) * self.n_out
                    in_units = ("",) * self.n_in
            else:
                out_units = ("",) * self.n_out
                in_units = ("",) * self.n_in
        elif op in "*/":
            out_units = ("",) * self.n_out
            in_units = ("",) * self.n_in
        return FRF(
            self.freq_hz,
            res,
            n_averages=self.n_averages,
            input_names=in_names,
            output_names=out_names,
            input_units=in_units,
            output_units=out_units,
            estimator="arithmetic",
            settings={"op": op},
            excited=self.excited
            if o is None or o.excited is None or self.excited is None
            else self.excited & o.excited,
        )

    def __add__(self, other: Any) -> FRF:
        return self._combine(other, "+")

    def __radd__(self, other: Any) -> FRF:
        return self._combine(other, "+", reverse=True)

    def __sub__(self, other: Any) -> FRF:
        return self._combine(other, "-")

    def __rsub__(self, other: Any) -> FRF:
        return self._combine(other, "-", reverse=True)

    def __mul__(self, other: Any) -> FRF:
        return self._combine(other, "*")

    def __rmul__(self, other: Any) -> FRF:
        return self._combine(other, "*", reverse=True)

    def __truediv__(self, other: Any) -> FRF:
        return self._combine(other, "/")

    def __rtruediv__(self, other: Any) -> FRF:
        return self._combine(other, "/", reverse=True)

    def __neg__(self) -> FRF:
        return self._combine(-1.0, "*")

    # ------------------------------------------------------- python-control
    def to_control(self, name: str | None = None) -> Any:
        """This FRF as a named :class:`control.FrequencyResponseData` (ω in rad/s).

        ``control`` is imported here only. The FRD's ``omega`` is
        :attr:`omega_rad_s`, its response this FRF's ``response`` (same shape),
        its input/output labels the signal names; it is named (python-control's
        plots title a figure with the system's name and fail on an unnamed FRD).

        Parameters
        ----------
        name : str, optional
            The system's name; default ``"<outputs>/<inputs>"``, the signal names
            joined by commas (``"omega_p/M_mot"``, ``"theta_p,omega_p/M_mot"``).

        Returns
        -------
        control.FrequencyResponseData

        Examples
        --------
        >>> import frf
        >>> h = frf.FRF([1.0, 2.0], [1 + 1j, 2j], input_names=["M_mot"], output_names=["omega_p"])
        >>> sys = h.to_control()
        >>> sys.name, sys.input_labels, sys.output_labels
        ('omega_p/M_mot', ['M_mot'], ['omega_p'])
        """
        import control

        label = (f"{','.join(self.output_names)}/{','.join(self.input_names)}"
                 if name is None else str(name))
        return control.FrequencyResponseData(
            np.array(self.response),
            self.omega_rad_s,
            inputs=list(self.input_names),
            outputs=list(self.output_names),
            name=label,
        )

    @classmethod
    def from_control(
        cls,
        sys: Any,
        freq_hz: np.ndarray | None = None,
        *,
        input_units: Sequence[str] | str | None = None,
        output_units: Sequence[str] | str | None = None,
    ) -> FRF:
        """An FRF from a python-control system.

        Parameters
        ----------
        sys : control.LTI
            A ``FrequencyResponseData`` (its own grid is used when ``freq_hz``
            is None) or any LTI system (``freq_hz`` required; discrete-time
            systems are evaluated on the unit circle by python-control).
        freq_hz : array_like, optional
            Grid in Hz on which to evaluate ``sys``.
        """
        import control

        if freq_hz is None:
            if not isinstance(sys, control.FrequencyResponseData):
                raise ShapeError("from_control: freq_hz is required for a non-FRD system")
            omega = np.asarray(sys.omega, dtype=float)
            resp = np.asarray(getattr(sys, "frdata", None) if hasattr(sys, "frdata") else sys.fresp)
        else:
            omega = 2.0 * np.pi * np.asarray(freq_hz, dtype=float)
            resp = np.asarray(sys.frequency_response(omega, squeeze=False).complex)
            resp = resp.reshape(sys.noutputs, sys.ninputs, omega.size)
        inputs = list(getattr(sys, "input_labels", [])) or None
        outputs = list(getattr(sys, "output_labels", [])) or None
        return cls(
            omega / (2.0 * np.pi),
            resp,
            input_names=inputs,
            output_names=outputs,
            input_units=input_units,
            output_units=output_units,
            estimator="model",
            settings={"source": type(sys).__name__},
        )

    # ---------------------------------------------------------------- summary
    def summary(self) -> dict[str, Any]:
        """JSON-safe summary: names, units, grid, estimator, settings, coherence statistics."""
        out: dict[str, Any] = {
            "estimator": self.estimator,
            "inputs": list(self.input_names),
            "outputs": list(self.output_names),
            "units": self.units,
            "n_freq": self.n_freq,
            "f_min_hz": float(self.freq_hz[0]),
            "f_max_hz": float(self.freq_hz[-1]),
            "n_averages": self.n_averages,
            "settings": dict(self.settings),
        }
        if self.coherence is not None:
            c = self.coherence if self.excited is None else self.coherence[..., self.excited]
            with np.errstate(invalid="ignore"):
                out["median_coherence"] = (
                    np.nanmedian(c, axis=-1).tolist() if c.shape[-1] else None
                )
        if self.excited is not None and self.excited.any():
            f = self.freq_hz[self.excited]
            out["excited_hz"] = [float(f[0]), float(f[-1])]
        return _json_safe(out)

    # -------------------------------------------------------------- save/load
    def save(self, path: str | os.PathLike) -> None:
        """Write this FRF to ``path`` as ``.npz`` (arrays + JSON metadata), atomically.

        The file holds no pickled objects; :meth:`load` reads it back exactly.
        """
        meta = {
            "format": _FORMAT,
            "n_averages": self.n_averages,
            "input_names": list(self.input_names),
            "output_names": list(self.output_names),
            "input_units": list(self.input_units),
            "output_units": list(self.output_units),
            "estimator": self.estimator,
            "settings": _json_safe(self.settings),
        }
        arrays: dict[str, np.ndarray] = {
            "freq_hz": self.freq_hz,
            "response": self.response,
            "metadata": np.array(json.dumps(meta, allow_nan=False)),
        }
        for name in _OPTIONAL_ARRAYS:
            value = getattr(self, name)
            if value is not None:
                arrays[name] = value
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | os.PathLike) -> FRF:
        """Read an FRF written by :meth:`save`.

        Raises
        ------
        ShapeError
            The file is not an FRF file of a known format.
        """
        with np.load(path, allow_pickle=False) as z:
            if "metadata" not in z.files:
                raise ShapeError(f"{os.fspath(path)}: not an FRF file (no metadata)")
            meta = json.loads(str(z["metadata"]))
            if meta.get("format") != _FORMAT:
                raise ShapeError(
                    f"{os.fspath(path)}: unknown format {meta.get('format')!r}, expected {_FORMAT}"
                )
            opt = {k: z[k] for k in _OPTIONAL_ARRAYS if k in z.files}
            return cls(
                z["freq_hz"],
                z["response"],
                n_averages=int(meta["n_averages"]),
                input_names=meta["input_names"],
                output_names=meta["output_names"],
                input_units=meta["input_units"],
                output_units=meta["output_units"],
                estimator=meta["estimator"],
                settings=meta["settings"],
                **opt,
            )

    def __getstate__(self) -> dict[str, Any]:
        # a mappingproxy does not pickle (nor deep-copy): its contents as a dict instead
        return {**self.__dict__, "settings": _json_safe(self.settings)}

    def __setstate__(self, state: dict[str, Any]) -> None:
        for value in state.values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)  # unpickled arrays are fresh, writable copies
        self.__dict__.update(state, settings=_frozen(state["settings"]))

    def __repr__(self) -> str:
        return (
            f"FRF({self.estimator}, outputs={list(self.output_names)}, "
            f"inputs={list(self.input_names)}, n_freq={self.n_freq}, "
            f"{self.freq_hz[0]:.4g}..{self.freq_hz[-1]:.4g} Hz, n_averages={self.n_averages})"
        )


def load(path: str | os.PathLike) -> FRF:
    """Read an FRF file written by :meth:`FRF.save`."""
    return FRF.load(path)
