"""Sine-sweep excitation signals with tapered ends (paper, section II-B).

A sweep is r(t) = a·w(t)·sin φ(t) with the instantaneous frequency
f(t) = φ'(t)/2π rising from ``f_start_hz`` to ``f_stop_hz``:

* linear:       f(t) = f0 + (f1 − f0)·t/T,       φ(t) = 2π (f0 t + (f1 − f0) t²/(2T))
* logarithmic:  f(t) = f0·(f1/f0)^(t/T),         φ(t) = 2π f0 T (k^(t/T) − 1)/ln k, k = f1/f0

and w(t) a raised-cosine taper over ``taper_fraction``·T at each end (1 in
between), so the excitation starts and stops with zero value and slope. The
first and second time derivatives are evaluated analytically, so a rig that
knows its reference trajectory can feed exact θ̇p,ref and θ̈p,ref forward.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sysid.errors import ParameterError

SWEEP_KINDS = ("log", "linear")


@dataclass(frozen=True)
class Sweep:
    """A tapered sine sweep.

    Parameters
    ----------
    f_start_hz, f_stop_hz : float
        Instantaneous frequency at t = 0 and t = duration, Hz (0 < f_start < f_stop).
    duration_s : float
        Sweep length T, s.
    amplitude : float
        Peak value a, in the unit of the excited signal (N·m for a motor torque,
        rad for a pinion-angle reference).
    kind : {"log", "linear"}
        Frequency law (see module docstring).
    taper_fraction : float
        Fraction of T tapered with a raised cosine at each end, in [0, 0.5].

    References
    ----------
    Section II-B: EPAS 0.01–20 Hz, 0.4 N·m; FFb 0.01–15 Hz, 1° peak.

    Examples
    --------
    >>> s = Sweep(0.1, 10.0, 20.0, 0.4)
    >>> round(float(s.frequency_hz(np.array([0.0, 20.0]))[1]), 9)
    10.0
    >>> float(abs(s.evaluate(np.array([0.0]))[0][0]))
    0.0
    """

    f_start_hz: float
    f_stop_hz: float
    duration_s: float
    amplitude: float
    kind: str = "log"
    taper_fraction: float = 0.02

    def __post_init__(self) -> None:
        for name in ("f_start_hz", "f_stop_hz", "duration_s", "amplitude", "taper_fraction"):
            try:
                value = float(getattr(self, name))
            except (TypeError, ValueError):
                raise ParameterError(f"sweep {name}: expected a number") from None
            if not math.isfinite(value):
                raise ParameterError(f"sweep {name}: expected a finite number, got {value!r}")
            object.__setattr__(self, name, value)
        if not 0.0 < self.f_start_hz < self.f_stop_hz:
            raise ParameterError(
                f"sweep: expected 0 < f_start_hz < f_stop_hz, got {self.f_start_hz} and "
                f"{self.f_stop_hz}"
            )
        if self.duration_s <= 0.0:
            raise ParameterError(f"sweep duration_s: expected > 0 s, got {self.duration_s}")
        if self.amplitude < 0.0:
            raise ParameterError(f"sweep amplitude: expected >= 0, got {self.amplitude}")
        if not 0.0 <= self.taper_fraction <= 0.5:
            raise ParameterError(
                f"sweep taper_fraction: expected a value in [0, 0.5], got {self.taper_fraction}"
            )
        if self.kind not in SWEEP_KINDS:
            raise ParameterError(f"sweep kind: expected one of {SWEEP_KINDS}, got {self.kind!r}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict of the settings."""
        return asdict(self)

    # -- frequency law ------------------------------------------------------------------------
    def frequency_hz(self, t: np.ndarray) -> np.ndarray:
        """Instantaneous frequency f(t) = φ'(t)/2π, Hz."""
        t = np.asarray(t, dtype=float)
        f0, f1, T = self.f_start_hz, self.f_stop_hz, self.duration_s
        if self.kind == "linear":
            return f0 + (f1 - f0) * t / T
        return f0 * np.exp(np.log(f1 / f0) * t / T)

    def _phase(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        f0, f1, T = self.f_start_hz, self.f_stop_hz, self.duration_s
        two_pi = 2.0 * np.pi
        if self.kind == "linear":
            rate = (f1 - f0) / T
            phi = two_pi * (f0 * t + 0.5 * rate * t * t)
            dphi = two_pi * (f0 + rate * t)
            ddphi = np.full_like(t, two_pi * rate)
        else:
            lnk = math.log(f1 / f0)
            g = np.exp(lnk * t / T)
            phi = two_pi * f0 * T / lnk * np.expm1(lnk * t / T)
            dphi = two_pi * f0 * g
            ddphi = dphi * lnk / T
        return phi, dphi, ddphi

    def _taper(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T = self.duration_s
        Tt = self.taper_fraction * T
        w = np.ones_like(t)
        dw = np.zeros_like(t)
        ddw = np.zeros_like(t)
        outside = (t < 0.0) | (t > T)
        if Tt > 0.0:
            c = np.pi / Tt
            for mask, tau, sign in (
                ((t >= 0.0) & (t < Tt), t, 1.0),
                ((t > T - Tt) & (t <= T), T - t, -1.0),
            ):
                x = tau[mask]
                w[mask] = 0.5 * (1.0 - np.cos(c * x))
                dw[mask] = sign * 0.5 * c * np.sin(c * x)
                ddw[mask] = 0.5 * c * c * np.cos(c * x)
        w[outside] = 0.0
        dw[outside] = 0.0
        ddw[outside] = 0.0
        return w, dw, ddw

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The sweep and its exact first and second time derivatives at times ``t`` (s).

        Returns
        -------
        r, r_dot, r_ddot : numpy.ndarray
            a·w·sin φ and its derivatives (zero outside [0, T]).
        """
        t = np.asarray(t, dtype=float)
        phi, dphi, ddphi = self._phase(t)
        w, dw, ddw = self._taper(t)
        s, c = np.sin(phi), np.cos(phi)
        a = self.amplitude
        r = a * w * s
        r_dot = a * (dw * s + w * dphi * c)
        r_ddot = a * (ddw * s + 2.0 * dw * dphi * c + w * (ddphi * c - dphi * dphi * s))
        return r, r_dot, r_ddot
