"""Excitation band of a recorded sine sweep, and which kind of excitation a record holds.

The phase of a sweep is read from its zero crossings: a Schmitt trigger with
thresholds ``±hysteresis · A`` (A the 99th percentile of ``|u − mean(u)|``)
turns the signal into alternating half cycles, immune to noise below the
threshold, and crossing i has phase i·π. The crossing phases are fitted with
the two usual sweep laws, linear (φ quadratic in t) and exponential
("logarithmic", φ = a + B e^{kt}); the better one, if no crossing is off by a
quarter period (π/2), gives the instantaneous frequency at the first and last sample where the
sweep exceeds the threshold. This stays right for slow log sweeps whose
frequency changes a lot within their first cycle (0.01 Hz at the start of a
10-minute 0.01–20 Hz sweep). If neither law fits (missed crossings, other
sweep shapes), the edge frequencies are extrapolated from a straight line in
log f through the local estimates ``f(t_i) = 1 / (t_{i+1} − t_{i−1})`` of the
first and last ``edge_cycles`` cycles. Up- and down-sweeps are both
recognized. For a sweep with tapered ends the band is where the amplitude
exceeds the threshold, slightly inside the nominal start and stop frequencies
(the tapered ends are weakly excited anyway).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize

from frf.errors import ConstantInputError, ShapeError
from frf.inputs import as_input, check_finite, check_fs

__all__ = ["ExcitationBand", "ExcitationKind", "excitation_kind", "sweep_band"]


@dataclass(frozen=True)
class ExcitationBand:
    """The frequency range a sweep covered.

    Attributes
    ----------
    f_start_hz, f_stop_hz : float
        Frequency at the start and at the end of the sweep.
    t_start_s, t_stop_s : float
        Time (from the first sample) of the first and last excited sample.
    n_cycles : int
        Full cycles counted.
    law : str
        ``"linear"`` or ``"exponential"`` when the crossing phases fit that sweep
        law (then the edge frequencies come from the fitted law), ``"local"``
        when neither fits and they were extrapolated from the edge cycles.
    """

    f_start_hz: float
    f_stop_hz: float
    t_start_s: float
    t_stop_s: float
    n_cycles: int
    law: str = "local"

    @property
    def f_lo_hz(self) -> float:
        """Lower edge of the band."""
        return min(self.f_start_hz, self.f_stop_hz)

    @property
    def f_hi_hz(self) -> float:
        """Upper edge of the band."""
        return max(self.f_start_hz, self.f_stop_hz)

    @property
    def direction(self) -> str:
        """``"up"`` or ``"down"``."""
        return "up" if self.f_stop_hz >= self.f_start_hz else "down"

    def contains(self, freq_hz: Any, *, margin: float = 0.0) -> np.ndarray:
        """Bool mask: ``f_lo·(1 + margin) <= f <= f_hi·(1 − margin)``."""
        f = np.asarray(freq_hz, dtype=float)
        return (f >= self.f_lo_hz * (1.0 + margin)) & (f <= self.f_hi_hz * (1.0 - margin))

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary."""
        return {
            "f_start_hz": self.f_start_hz,
            "f_stop_hz": self.f_stop_hz,
            "t_start_s": self.t_start_s,
            "t_stop_s": self.t_stop_s,
            "direction": self.direction,
            "n_cycles": self.n_cycles,
            "law": self.law,
        }


def _crossings(x: np.ndarray, thr: float) -> np.ndarray:
    """Sample positions (interpolated) of the zero crossings between Schmitt flips."""
    from frf.stepped import schmitt_passages  # the stepped sine's crossing tools

    a, b = schmitt_passages(x, thr)
    out = np.empty(a.size)
    for n, (i, j) in enumerate(zip(a, b, strict=True)):
        seg = x[i : j + 1]
        sign = np.sign(seg)
        k = np.flatnonzero(sign[1:] != sign[:-1])
        if k.size == 0:
            out[n] = 0.5 * (i + j)
            continue
        k0 = k[0]
        x0, x1 = seg[k0], seg[k0 + 1]
        frac = 0.0 if x1 == x0 else x0 / (x0 - x1)
        out[n] = i + k0 + frac
    return out


def sweep_band(
    u: Any,
    fs: float,
    *,
    hysteresis: float = 0.2,
    edge_cycles: int = 3,
) -> ExcitationBand:
    """Start and stop frequency of a sine sweep from the recorded input.

    Parameters
    ----------
    u : array_like, shape (n,)
        The recorded excitation (e.g. M_mot or θ_p,ref).
    fs : float
        Sampling rate in Hz.
    hysteresis : float
        Schmitt-trigger threshold as a fraction of the sweep amplitude; raise it
        for noisy inputs, lower it when the amplitude varies strongly.
    edge_cycles : int
        Cycles at each end used to extrapolate the start and stop frequencies.

    Returns
    -------
    ExcitationBand

    Raises
    ------
    ConstantInputError
        u is constant.
    ShapeError
        Fewer than ``2 · edge_cycles + 2`` cycles were found.

    Examples
    --------
    >>> import numpy as np, scipy.signal
    >>> fs = 200.0
    >>> t = np.arange(0, 60, 1 / fs)
    >>> u = scipy.signal.chirp(t, 0.5, 60, 20, method="logarithmic")
    >>> b = sweep_band(u, fs)
    >>> round(b.f_start_hz, 2), round(b.f_stop_hz, 1), b.direction
    (0.5, 20.0, 'up')
    """
    x = as_input(u, "u")
    fs_ = check_fs(fs)
    check_finite(x, "u")
    if not 0.0 < hysteresis < 1.0:
        raise ShapeError(f"hysteresis: expected a fraction in (0, 1), got {hysteresis}")
    x = x - x.mean()
    amp = float(np.percentile(np.abs(x), 99.0))
    if amp == 0.0:
        raise ConstantInputError("u is constant: no sweep to detect")
    thr = hysteresis * amp
    c = _crossings(x, thr)
    need = 2 * int(edge_cycles) + 2
    if c.size < 2 * need:
        raise ShapeError(
            f"sweep_band: found {c.size // 2} cycles, need at least {need} to read a sweep"
        )
    t = c / fs_
    phase = np.pi * np.arange(t.size)
    active = np.flatnonzero(np.abs(x) > thr)
    t0, t1 = active[0] / fs_, active[-1] / fs_
    law, f0, f1 = _fit_law(t, phase, t0, t1)
    if law == "local":
        f_mid = 1.0 / (t[2:] - t[:-2])
        t_mid = t[1:-1]
        m = 2 * int(edge_cycles)

        def edge(sel: slice, at: float) -> float:
            p = np.polyfit(t_mid[sel] - at, np.log(f_mid[sel]), 1)
            return float(np.exp(p[1]))

        f0, f1 = edge(slice(0, m), t0), edge(slice(-m, None), t1)
    return ExcitationBand(
        f_start_hz=f0, f_stop_hz=f1, t_start_s=float(t0), t_stop_s=float(t1),
        n_cycles=int(c.size // 2), law=law,
    )


def _fit_law(t: np.ndarray, phase: np.ndarray, t0: float, t1: float) -> tuple[str, float, float]:
    """Fit the crossing phases with a linear and an exponential sweep; keep the better.

    Linear: φ = a + b t + c t² (f = (b + 2 c t) / 2π). Exponential: φ = a + B e^{k t}
    (f = B k e^{k t} / 2π), linear in (a, B) for fixed k, k found by a bounded scalar
    search (minimizing the largest residual). A law is accepted if no crossing
    is off by π/2 (a quarter period) or more; otherwise ``("local", nan, nan)``.
    """
    tc = t - t[0]
    span = tc[-1]
    lin = np.polyfit(tc, phase, 2)
    res_lin = float(np.max(np.abs(np.polyval(lin, tc) - phase)))
    f_lin = (lin[1] + 2.0 * lin[0] * (np.array([t0, t1]) - t[0])) / (2.0 * np.pi)

    def fit_exp(k: float) -> tuple[float, np.ndarray]:
        basis = np.column_stack([np.ones_like(tc), np.expm1(k * tc) / k])
        coef, *_ = np.linalg.lstsq(basis, phase, rcond=None)
        return float(np.max(np.abs(basis @ coef - phase))), coef

    # initial rate from the mean frequencies of the first and last tenth of the crossings
    n10 = max(2, t.size // 10)
    fa = (phase[n10] - phase[0]) / (tc[n10] - tc[0])
    fb = (phase[-1] - phase[-1 - n10]) / (tc[-1] - tc[-1 - n10])
    res_exp, f_exp = np.inf, np.array([np.nan, np.nan])
    if fa > 0 and fb > 0 and abs(np.log(fb / fa)) > 1e-6:
        k0 = np.log(fb / fa) / max(span * 0.9, 1e-12)
        lo, hi = sorted((k0 / 4.0, k0 * 4.0))
        opt = scipy.optimize.minimize_scalar(lambda k: fit_exp(k)[0], bounds=(lo, hi),
                                             method="bounded")
        res_exp, coef = fit_exp(float(opt.x))
        k = float(opt.x)
        f_exp = coef[1] * np.exp(k * (np.array([t0, t1]) - t[0])) / (2.0 * np.pi)
    best = min((res_lin, "linear", f_lin), (res_exp, "exponential", f_exp), key=lambda r: r[0])
    if not best[0] < np.pi / 2 or not np.all(best[2] > 0):
        return "local", float("nan"), float("nan")
    return best[1], float(best[2][0]), float(best[2][1])


@dataclass(frozen=True)
class ExcitationKind:
    """What kind of excitation a record holds (see :func:`excitation_kind`).

    Attributes
    ----------
    kind : str
        ``"periodic"``, ``"stepped"``, ``"sweep"`` or ``"random"``.
    period : int or None
        Samples per period (periodic).
    steps : tuple
        The :class:`frf.stepped.Step` s found (stepped; frequencies not refined).
    evidence : dict
        The figures the decision rests on (JSON-safe).
    """

    kind: str
    period: int | None = None
    steps: tuple = ()
    evidence: dict = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary."""
        return {"kind": self.kind, "period": self.period, "n_steps": len(self.steps),
                "evidence": dict(self.evidence)}


def _rank_correlation(a: np.ndarray, b: np.ndarray) -> float:
    ra, rb = np.argsort(np.argsort(a)), np.argsort(np.argsort(b))
    ra, rb = ra - ra.mean(), rb - rb.mean()
    den = float(np.sqrt((ra @ ra) * (rb @ rb)))
    return float(ra @ rb) / den if den > 0 else 0.0


def _coverage(steps: tuple, tc: np.ndarray, fs: float) -> float:
    """The fraction of the record's cycles that lie in ``steps``: their cycles over
    theirs and the cycles (half the crossings ``tc``) outside them."""
    inside = np.zeros(tc.size, dtype=bool)
    cycles = 0.0
    for s in steps:
        inside |= (tc >= s.start) & (tc < s.stop)
        cycles += (s.stop - s.start) * s.freq_hz / fs
    total = cycles + 0.5 * np.count_nonzero(~inside)
    return float(cycles / total) if total > 0 else 0.0


def _distinct(steps: tuple, tol: float = 0.02) -> int:
    """Steps at distinct frequencies: a step within ``tol`` (relative) of an earlier
    step's frequency does not count."""
    seen: list[float] = []
    for s in steps:
        if all(abs(s.freq_hz / f - 1.0) >= tol for f in seen):
            seen.append(s.freq_hz)
    return len(seen)


def excitation_kind(u: Any, fs: float, *, hysteresis: float = 0.2) -> ExcitationKind:
    """Classify a recorded excitation, to choose the FRF estimator.

    **Periodic** when :func:`frf.periodic.detect_period` finds a period that the
    record repeats at least twice — unless the record is a stepped sine that visits
    no frequency twice (a long first step correlates with its own shifted copy);
    **stepped** when :func:`frf.stepped.detect_steps` finds at least two steps at
    distinct frequencies (2 % apart) that hold at least 60 % of the record's cycles
    (their cycles over theirs and half the crossings outside them: a pause between
    steps counts for nothing, a small-amplitude step for its own cycles);
    **sweep** when the per-cycle frequency from the zero crossings (running
    median of 21) is monotonic in time (Spearman rank correlation above 0.9 in
    magnitude) over a span of at least 1.5 : 1; **random** otherwise (also
    for a constant input). A sweep's frequency drifts within every run of
    cycles, so it is never cut into steps; it does not repeat, so it has no
    period. About 50 ms for 120 s at 1 kHz.

    Parameters
    ----------
    u : array_like, shape (n,)
    fs : float
        Sampling rate in Hz.
    hysteresis : float
        Schmitt-trigger threshold of the zero crossings, as a fraction of the
        amplitude.

    Returns
    -------
    ExcitationKind

    Examples
    --------
    >>> import numpy as np, scipy.signal
    >>> fs = 200.0
    >>> t = np.arange(0, 60, 1 / fs)
    >>> excitation_kind(scipy.signal.chirp(t, 0.5, 60, 20, method="logarithmic"), fs).kind
    'sweep'
    >>> excitation_kind(np.random.default_rng(0).standard_normal(t.size), fs).kind
    'random'
    """
    from frf.periodic import detect_period
    from frf.stepped import crossing_threshold, detect_steps, zero_crossings

    x = as_input(u, "u")
    fs_ = check_fs(fs)
    check_finite(x, "u")
    period = detect_period(x, fs_)
    x = x - x.mean()
    thr = crossing_threshold(x, hysteresis)
    if thr == 0.0:
        return ExcitationKind("random", evidence={"reason": "constant input"})
    tc = zero_crossings(x, thr)
    if tc.size < 12 and period is None:
        return ExcitationKind("random", evidence={"n_crossings": int(tc.size)})
    steps = detect_steps(x, fs_, hysteresis=hysteresis, refine=False) if tc.size >= 12 else ()
    evidence: dict[str, Any] = {"n_steps": len(steps), "step_coverage": _coverage(steps, tc, fs_)}
    distinct = _distinct(steps)
    stepped = distinct >= 2 and evidence["step_coverage"] >= 0.6
    if period is not None and not (stepped and distinct == len(steps)):
        # a stepped sine that visits no frequency twice does not repeat: a long first
        # step correlates with its own shifted copy, not the record with its period
        return ExcitationKind("periodic", period=period, evidence={
            "period_s": period / fs_, "n_periods": int(x.size // period)} | evidence)
    if stepped:
        return ExcitationKind("stepped", steps=steps, evidence=evidence)
    f = fs_ / (tc[2:] - tc[:-2])
    pad = np.pad(f, 10, mode="edge")
    med = np.median(np.lib.stride_tricks.sliding_window_view(pad, 21), axis=1)
    rho = _rank_correlation(tc[1:-1], med)
    lo, hi = np.percentile(med, [5.0, 95.0])
    evidence |= {"rank_correlation": rho, "f_p5_hz": float(lo), "f_p95_hz": float(hi)}
    if abs(rho) > 0.9 and hi >= 1.5 * lo:
        return ExcitationKind("sweep", evidence=evidence)
    return ExcitationKind("random", evidence=evidence)
