"""Stepped-sine excitation: finding the steps and one harmonic estimate per step.

A stepped sine holds one frequency for a while, then jumps to the next. Per
step (Pintelon & Schoukens, *System Identification*, 2nd ed., §2.6):

1. **Finding the steps** (:func:`detect_steps`). Zero crossings between the
   flips of a Schmitt trigger (thresholds ±``hysteresis`` · A, A the 99th
   percentile of |u − mean u|, raised above the noise by
   :func:`crossing_threshold`) give one frequency estimate per two full cycles,
   f_i = 2 fs / (t_{i+4} − t_i), after dropping crossing pairs that noise
   adds around a slow crossing. A running median over five of them is cut where a
   value leaves the mean of its run by more than ``tol`` (relative). A run, less one
   estimate at either end (they may mix in the neighbouring step), is a step's core
   when it is *flat* — its drift over half its length (the median of the differences
   across half of it) below tol / 4; a sweep's runs drift and are never cut into
   steps — and when its whole cycles scatter by less than ``tol`` (1.48 MAD of the log
   periods: noise has no steady period). The step's extent is then read from the
   crossings themselves: its core loses the end cycles that are off its period and
   grows by up to :data:`GROW_CROSSINGS` crossings at either end while whole cycles
   keep its period (within tol, or three times the core's jitter), its last crossing
   dropped, and it must hold ``min_cycles`` cycles. So a step is found however it
   meets its neighbours — a whole number of periods or not, phase-continuous or
   restarted, a pause or a ramp between — and from about 5.5 cycles on. Where the
   part between two steps has less than half the record's amplitude it is searched
   again at its own threshold (:data:`AMPLITUDE_DEPTH` times): an amplitude per step.
   The step's frequency is a straight line through its crossings, refined by a
   least-squares fit of [cos, sin, 1] to the step without its first half period (a
   bounded scalar search over the frequency).
2. **Settling** (:func:`estimate_stepped`). The first ``settle_s`` seconds of
   each step are skipped; by default max(20 % of the step, 3 periods), but at most
   what leaves two whole periods (and at least one period). The
   kept part is cut into its whole periods P (boundaries at rounded multiples
   of fs/f, so a period holds ⌊fs/f⌋ or ⌈fs/f⌉ samples).
3. **Harmonic estimation**. One least-squares fit of the kept part of u and of every
   y: a phasor per period p (cos ωt and sin ωt on that period only; t from the start
   of the kept part, ω = 2πf) beside a level and the decays e^(−t'/τ) of
   :data:`TRANSIENT_TAUS_S` (t' from the step's start), common to the step: they
   take up the free response that the step's start leaves (a level alone left the
   foreign rig's θp 1e-2 off, against 5e-5), and being smooth over the step they take
   little from the sinusoid (a polynomial per period would: a quadratic per period
   raises its cosine term's variance 13-fold). This gives U_p, Y_ip
   (x ≈ Re(X_p e^{jωt}) + …), Ĝ_i = Ȳ_i / Ū, and from the residuals
   R_ip = Y_ip − Ĝ_i U_p the noise covariance across outputs
   Cov(Ĝ_i, Ĝ_j) = Σ_p R_ip conj(R_jp) / ((P − 1) P |Ū|²) with P − 1 degrees of
   freedom (input noise included to first order, as in :mod:`frf.periodic`) when
   P − 1 ≥ :data:`MIN_SCATTER_DOF`. A step of fewer periods (the low frequencies of
   a rig's stepped sine: 2–8 periods) would give a covariance of rank P − 1 < the
   outputs and a variance of 1–7 dof; its covariance comes from the residual e(t)
   of the fit instead: Σ = e eᵀ / ν across [u, y] (ν = n − 2P − the level and
   decays), each signal's part scaled to its level at ω by an AR(1) fit to its
   residual, (1 − ρ²)/|1 − ρ e^{−jω}|² (1 for white noise; AR(1) noise of ρ = 0.95,
   39 times the white level at low frequency, is read within 1.5 times in variance),
   the mean phasor's covariance Σ · (Var ā +
   Var b̄) per unit variance (from the fit's normal matrix, where the shared level
   and decays couple the periods), and Cov(Ĝ) = M Σ Mᴴ / |Ū|² with M = [−Ĝ, I]
   (δĜ_i = (δY_i − Ĝ_i δU)/Ū), dof ν. Steps are independent.
4. **Stationarity check**. The mean residual R_ip of the first and of the second
   half of the periods must agree: |difference|² / its variance (from the pooled
   scatter within the halves, ν = P − 2 complex dof) is F(2, 2ν) without a trend,
   and a step fails above its 0.1 % quantile (and 1e-6 of |Y|): a transient
   left after settling shifts the phasors from one half to the other. A step
   that fails is reported in ``settings`` and logged.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize

from frf.errors import SegmentLengthError, ShapeError
from frf.frequency_response import FRF
from frf.inputs import as_input, as_record, check_finite, check_fs

__all__ = ["Step", "crossing_threshold", "detect_steps", "estimate_stepped", "schmitt_passages",
           "zero_crossings"]

_log = logging.getLogger(__name__)

#: How many times the parts between steps are searched again at their own, smaller amplitude.
AMPLITUDE_DEPTH = 3
#: Crossings a step's extent may grow beyond its core at either end (the core lies about
#: one crossing inside the step at its start, two at its end).
GROW_CROSSINGS = 3
#: Degrees of freedom (periods − 1) from which a step's noise covariance is the scatter of
#: its per-period phasors; below, the residual of the step's fit (module notes, step 3).
MIN_SCATTER_DOF = 8
#: Time constants (s, from a step's start) of the decays fitted beside each step's phasors.
TRANSIENT_TAUS_S = (0.025, 0.05, 0.1, 0.2, 0.4, 0.8, 1.6, 3.2)


@dataclass(frozen=True)
class Step:
    """One step of a stepped sine: samples ``start:stop`` at ``freq_hz``."""

    start: int
    stop: int
    freq_hz: float

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary."""
        return {"start": self.start, "stop": self.stop, "freq_hz": self.freq_hz}


def crossing_threshold(x: np.ndarray, hysteresis: float) -> float:
    """Schmitt-trigger threshold for a zero-mean signal: ``hysteresis`` · A (A the 99th
    percentile of |x|), raised to 4 σ̂ of white noise (σ̂ from the median absolute second
    difference, which a sine sampled at 10 or more samples per period hardly
    shows), at most 0.8 A; 0 for a constant signal.

    >>> x = np.sin(np.arange(4000) * 2 * np.pi / 200)
    >>> round(crossing_threshold(x, 0.2), 3)
    0.2
    """
    amp = float(np.percentile(np.abs(x), 99.0))
    if x.size < 3 or amp == 0.0:
        return 0.0
    sigma = float(np.median(np.abs(np.diff(x, 2)))) / 0.6745 / math.sqrt(6.0)
    return min(max(hysteresis * amp, 4.0 * sigma), 0.8 * amp)


def schmitt_passages(x: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Where a Schmitt trigger at ±``threshold`` flips: for each flip, the last sample
    beyond the old threshold and the first beyond the new one (they bracket the
    crossing), as two index arrays.

    >>> schmitt_passages(np.array([1.0, 0.2, -0.1, -1.0, 0.0, 1.0]), 0.5)
    (array([0, 3]), array([3, 5]))
    """
    state = np.zeros(x.size, dtype=np.int8)
    state[x > threshold] = 1
    state[x < -threshold] = -1
    idx = np.flatnonzero(state)
    if idx.size < 2:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    flips = np.flatnonzero(state[idx[1:]] != state[idx[:-1]])
    return idx[flips], idx[flips + 1]


def zero_crossings(x: np.ndarray, threshold: float) -> np.ndarray:
    """Sample positions of the zero crossings between Schmitt-trigger flips.

    The trigger flips when ``x`` passes ±``threshold``; the crossing is where a
    least-squares straight line through the samples from the last one beyond
    the old threshold to the first one beyond the new threshold is zero (all
    samples of the passage: noise averages out on slow crossings).

    >>> zero_crossings(np.sin(np.arange(40) * np.pi / 10), 0.5).round(6)
    array([10., 20., 30.])
    """
    a, b = schmitt_passages(x, threshold)
    if a.size == 0:
        return np.zeros(0)
    b = b + 1  # samples a..b-1, at least two
    # sums over the local index m = n − a (closed forms for Σm, Σm²: no cancellation)
    cnt = (b - a).astype(float)
    c_x = np.concatenate([[0.0], np.cumsum(x)])
    c_nx = np.concatenate([[0.0], np.cumsum(np.arange(x.size) * x)])
    s_x = c_x[b] - c_x[a]
    s_mx = (c_nx[b] - c_nx[a]) - a * s_x
    mean_m = (cnt - 1.0) / 2.0
    var_m = (cnt - 1.0) * cnt * (cnt + 1.0) / 12.0  # Σ (m − mean)²
    slope = (s_mx - mean_m * s_x) / var_m
    with np.errstate(divide="ignore", invalid="ignore"):
        root = mean_m - (s_x / cnt) / slope
    root = np.where(np.isfinite(root), root, mean_m)
    return a + np.clip(root, 0.0, cnt - 1.0)


def _clean(tc: np.ndarray) -> np.ndarray:
    """Drop the pairs of crossings that noise adds near a slow crossing: a half cycle
    shorter than 0.3 of the median of its neighbours' removes its two ends."""
    for _ in range(3):
        d = np.diff(tc)
        if d.size < 5:
            return tc
        med = np.median(np.lib.stride_tricks.sliding_window_view(np.pad(d, 2, mode="edge"),
                                                                  5), axis=1)
        short = np.flatnonzero(d < 0.3 * med)
        if short.size == 0:
            return tc
        short = short[np.r_[True, np.diff(short) > 1]]  # one pair at a time
        tc = np.delete(tc, np.unique(np.r_[short, short + 1]))
    return tc


def _runs(logf: np.ndarray, tol: float) -> list[tuple[int, int]]:
    """Index ranges [a, b) over which ``logf`` stays within log(1 + tol) of the run's mean."""
    lim = math.log1p(tol)
    runs, a, total = [], 0, 0.0
    for i, v in enumerate(logf.tolist()):
        if i > a and abs(v - total / (i - a)) > lim:
            runs.append((a, i))
            a, total = i, 0.0
        total += v
    runs.append((a, logf.size))
    return runs


def _refine(x: np.ndarray, fs: float, f0: float, span: float) -> float:
    """Frequency of the least-squares sine fit [cos, sin, 1] of ``x`` within f0 ± span."""
    t = np.arange(x.size) / fs

    def residual(f: float) -> float:
        w = 2.0 * np.pi * f * t
        basis = np.column_stack([np.cos(w), np.sin(w), np.ones_like(w)])
        coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
        return float(np.sum((x - basis @ coef) ** 2))

    opt = scipy.optimize.minimize_scalar(residual, bounds=(f0 - span, f0 + span),
                                         method="bounded", options={"xatol": span * 1e-7})
    return float(opt.x)


def _grow(tc: np.ndarray, i0: int, i1: int, fs: float, f0: float, lim: float) -> tuple[int, int]:
    """Crossing indices of a step grown from its core ``tc[i0..i1]``: a whole cycle (three
    crossings) belongs to the step when it keeps the step's period within ``lim`` (log).
    The core first loses its end cycles that do not, then grows outwards, by at most
    :data:`GROW_CROSSINGS` at either end, while they do; then the last crossing is dropped
    (a cycle that mixes in the next step can pass when the steps are close)."""
    per = math.log(fs / f0)

    def fits(i: int) -> bool:
        return 0 <= i and i + 2 < tc.size and abs(math.log(tc[i + 2] - tc[i]) - per) <= lim

    lo, hi = i0 - GROW_CROSSINGS, i1 + GROW_CROSSINGS
    while i1 - i0 > 2 and not fits(i0):  # the core's own end cycles first
        i0 += 1
    while i1 - i0 > 2 and not fits(i1 - 2):
        i1 -= 1
    while i0 > lo and fits(i0 - 1):
        i0 -= 1
    while i1 < hi and fits(i1 - 1):
        i1 += 1
    return i0, i1 - 1


def _step_runs(tc: np.ndarray, fs: float, tol: float, min_cycles: int) -> list[list[float]]:
    """Flat runs of the per-two-cycle frequency along the crossings ``tc``: [c0, c1, f0] each
    (the first and last crossing kept, the frequency from the crossings between)."""
    if tc.size < 2 * min_cycles + 3:
        return []
    # two full cycles per estimate (crossings j..j+4); median of five against jitter
    logf = np.log(2.0 * fs / (tc[4:] - tc[:-4]))
    logf = np.median(np.lib.stride_tricks.sliding_window_view(np.pad(logf, 2, mode="edge"), 5),
                     axis=1)
    found: list[list[float]] = []
    for a0, b0 in _runs(logf, tol):
        # the median's run [a0, b0) holds the crossings a0 .. b0 + 3 of a step; its first and
        # last estimates may mix in the neighbouring step: one is dropped at either end
        a, b = a0 + 1, b0 - 1
        if b - a < 3:
            continue
        # drift over half the run: the median of the differences across half of it (an
        # estimate that mixes in the next step, within tol, moves it little)
        h = (b - a) // 2
        if abs(float(np.median(logf[a + h : b] - logf[a : b - h]))) > math.log1p(tol / 4.0):
            continue  # drifts: part of a sweep
        f0 = fs * (b + 3 - a) / 2.0 / (tc[b + 3] - tc[a])
        # the step's extent: its core's crossings, grown while whole cycles keep its period
        # (within tol, or three times the jitter of the core's cycles)
        core = np.log(tc[a + 2 : b + 4] - tc[a : b + 2])
        jitter = 1.4826 * float(np.median(np.abs(core - np.median(core))))
        if jitter > tol:
            continue  # its cycles scatter more than tol: not a sine at one frequency
        i0, i1 = _grow(tc, a, b + 3, fs, f0, max(math.log1p(tol), 3.0 * jitter))
        c0, c1 = tc[i0], tc[i1]
        if (c1 - c0) * f0 / fs < min_cycles - 0.25:
            continue
        # a straight line through its crossings but the first (it may mix in the step
        # before): half a period per crossing
        f0 = fs / (2.0 * np.polyfit(np.arange(i1 - i0), tc[i0 + 1 : i1 + 1], 1)[0])
        if found and abs(f0 / found[-1][2] - 1.0) < tol / 2.0 \
                and c0 - found[-1][1] < 4.0 * fs / f0:  # one step cut by a noise spike
            prev = found.pop()
            f0 = (f0 * (c1 - c0) + prev[2] * (prev[1] - prev[0])) / (c1 - prev[0])
            c0 = prev[0]
        found.append([c0, c1, f0])
    return found


def _gaps(found: list[list[float]], n: int, fs: float) -> list[tuple[int, int]]:
    """The sample ranges between the steps ``found`` (and before the first, after the last),
    less 1.5 periods of the neighbouring steps."""
    edges, prev = [], (0.0, None)
    for c0, c1, f0 in [*found, [float(n), float(n), None]]:
        lo = prev[0] + (1.5 * fs / prev[1] if prev[1] else 0.0)
        hi = c0 - (1.5 * fs / f0 if f0 else 0.0)
        edges.append((int(math.ceil(lo)), int(math.floor(hi))))
        prev = (c1, f0)
    return [(a, b) for a, b in edges if b > a]


def _find_steps(x: np.ndarray, fs: float, tol: float, min_cycles: int, hysteresis: float,
                depth: int) -> list[list[float]]:
    """Steps [c0, c1, f0] of zero-mean ``x`` (c0, c1 its first and last crossing).

    Between the steps, a part whose amplitude is below half of the record's is searched
    again at its own threshold (up to ``depth`` times): a step of a smaller amplitude
    than the others has no crossing at the record's threshold.
    """
    thr = crossing_threshold(x, hysteresis)
    if thr == 0.0:
        return []
    found = _step_runs(_clean(zero_crossings(x, thr)), fs, tol, min_cycles)
    if depth == 0:
        return found
    amp = float(np.percentile(np.abs(x), 99.0))
    for a, b in _gaps(found, x.size, fs):
        part = x[a:b] - x[a:b].mean()
        if b - a < 8 or float(np.percentile(np.abs(part), 99.0)) >= 0.5 * amp:
            continue
        sub = _find_steps(part, fs, tol, min_cycles, hysteresis, depth - 1)
        found.extend([c0 + a, c1 + a, f0] for c0, c1, f0 in sub)
    return sorted(found)


def detect_steps(
    u: Any,
    fs: float,
    *,
    tol: float = 0.02,
    min_cycles: int = 4,
    hysteresis: float = 0.2,
    refine: bool = True,
) -> tuple[Step, ...]:
    """The constant-frequency steps of a stepped sine (module notes, step 1).

    Parameters
    ----------
    u : array_like, shape (n,)
    fs : float
        Sampling rate in Hz.
    tol : float
        Relative frequency change that separates two steps (and the flatness
        bound, tol / 3, over a step).
    min_cycles : int
        Full cycles a step must hold between its first and last kept crossing
        (a step loses about one cycle at either end to the detection).
    hysteresis : float
        Schmitt-trigger threshold as a fraction of the amplitude.
    refine : bool
        Refine each step's frequency by the least-squares sine fit.

    Returns
    -------
    tuple of Step
        In time order; empty when u holds no step (a constant, noise, a sweep).

    Examples
    --------
    >>> import numpy as np
    >>> fs = 200.0
    >>> t = np.arange(0, 5, 1 / fs)
    >>> u = np.concatenate([np.sin(2 * np.pi * f * t) for f in (2.0, 5.0, 11.0)])
    >>> [round(s.freq_hz, 4) for s in detect_steps(u, fs)]
    [2.0, 5.0, 11.0]
    """
    x = as_input(u, "u")
    fs_ = check_fs(fs)
    check_finite(x, "u")
    if not 0.0 < hysteresis < 1.0:
        raise ShapeError(f"hysteresis: expected a fraction in (0, 1), got {hysteresis}")
    found = _find_steps(x - x.mean(), fs_, tol, min_cycles, hysteresis, AMPLITUDE_DEPTH)
    steps = []
    for c0, c1, f0 in found:
        # a quarter period inside its first crossing, which may lie a little early
        start, stop = int(math.ceil(c0 + 0.25 * fs_ / f0)), int(math.floor(c1)) + 1
        if refine:  # without its first half period, which may mix in the step before
            first = start + min(int(math.ceil(0.5 * fs_ / f0)), (stop - start) // 4)
            f0 = _refine(x[first:stop], fs_, f0, 0.5 * fs_ / (stop - first))
        steps.append(Step(start=start, stop=stop, freq_hz=float(f0)))
    return tuple(steps)


def _as_steps(steps: Any, n: int) -> list[Step]:
    out = []
    for s in steps:
        st = s if isinstance(s, Step) else Step(int(s[0]), int(s[1]), float(s[2]))
        if not (0 <= st.start < st.stop <= n) or not st.freq_hz > 0:
            raise ShapeError(f"steps: expected 0 <= start < stop <= {n} and freq_hz > 0, "
                             f"got {st}")
        out.append(st)
    return out


def _period_phasors(x: np.ndarray, bounds: np.ndarray, w: float, since: float, fs: float
                    ) -> tuple[np.ndarray, np.ndarray, float, int]:
    """One least-squares fit of the kept part ``x`` (c, n): a phasor per window (cos and
    sin on that window only) beside a level and the decays e^(−t/τ) of
    :data:`TRANSIENT_TAUS_S` (t from the step's start, ``since`` samples before ``x``, w in
    rad per sample;
    decays already below 1e-9 dropped), common to all windows.

    The decays take up the free response the step's start leaves (a level alone left
    the foreign rig's θp 1e-2 off); being smooth over the whole part they take little
    from the sinusoid, where a polynomial per window would (a quadratic per period
    raises the variance of its cosine term 13-fold and makes the phasor's noise
    non-circular). Returns the phasors X = a − jb (c, P), the residuals (c, n),
    Var(ā) + Var(b̄) of the mean phasor per unit white-noise variance and the residuals'
    degrees of freedom.
    """
    n = int(bounds[-1])
    t = np.arange(n) / 1.0
    period = np.repeat(np.arange(bounds.size - 1), np.diff(bounds))
    P, starts = bounds.size - 1, bounds[:-1]
    c, s = np.cos(w * t), np.sin(w * t)
    decays = [np.exp(-(t + since) / (tau * fs)) for tau in TRANSIENT_TAUS_S]
    nuisance = np.column_stack([np.ones(n), *[d for d in decays if d[0] > 1e-9]])
    # an orthonormal basis of the level and the decays (close decays are nearly collinear:
    # directions below 1e-9 of the largest are dropped), projected out of the phasors' fit
    Un, sv, _ = np.linalg.svd(nuisance / np.linalg.norm(nuisance, axis=0), full_matrices=False)
    Un = Un[:, sv > 1e-9 * sv[0]]

    def per_period(v: np.ndarray) -> np.ndarray:  # [Σ_p v cos, Σ_p v sin] interleaved
        out = np.empty((*v.shape[:-1], 2 * P))
        out[..., 0::2] = np.add.reduceat(v * c, starts, axis=-1)
        out[..., 1::2] = np.add.reduceat(v * s, starts, axis=-1)
        return out

    # the phasor columns X (cos and sin on one period each) with the nuisance projected
    # out: X̃ᵀX̃ = XᵀX − (UᵀX)ᵀ(UᵀX), XᵀX block-diagonal by period
    xtx = np.zeros((2 * P, 2 * P))
    i = np.arange(P)
    cs = np.add.reduceat(c * s, starts)
    xtx[2 * i, 2 * i] = np.add.reduceat(c * c, starts)
    xtx[2 * i + 1, 2 * i + 1] = np.add.reduceat(s * s, starts)
    xtx[2 * i, 2 * i + 1] = xtx[2 * i + 1, 2 * i] = cs
    ux = per_period(Un.T)  # (k, 2P)
    gram = xtx - ux.T @ ux
    ux_sig = Un.T @ x.T  # (k, c)
    coef = np.linalg.solve(gram, per_period(x).T - ux.T @ ux_sig)  # (2P, c)
    inv = np.linalg.inv(gram)  # the shared level and decays couple the periods' phasors
    var_mean = (inv[0::2, 0::2].sum() + inv[1::2, 1::2].sum()) / P**2
    on_x = c[:, None] * coef[2 * period] + s[:, None] * coef[2 * period + 1]  # X coef
    res = x.T - Un @ ux_sig - on_x + Un @ (ux @ coef)
    ab = coef.T.reshape(x.shape[0], P, 2)
    return ab[..., 0] - 1j * ab[..., 1], res.T, float(var_mean), n - 2 * P - Un.shape[1]


def _stationary(r: np.ndarray, Y: np.ndarray) -> bool:
    """The check of the module notes (step 4) on the per-period residuals ``r`` (k, P)."""
    n_per = r.shape[1]
    h = n_per // 2
    diff = r[:, h:].mean(axis=1) - r[:, :h].mean(axis=1)
    if n_per < 4:
        return True
    pooled = (np.sum(np.abs(r[:, :h] - r[:, :h].mean(axis=1, keepdims=True)) ** 2, axis=1)
              + np.sum(np.abs(r[:, h:] - r[:, h:].mean(axis=1, keepdims=True)) ** 2,
                       axis=1)) / (n_per - 2)
    nu = n_per - 2
    # |diff|² / se² ~ F(2, 2ν) for Gaussian noise: its 0.1 % quantile ν (α^(−1/ν) − 1)
    se = np.sqrt(pooled * (1.0 / h + 1.0 / (n_per - h)) * nu * (1e-3 ** (-1.0 / nu) - 1))
    floor = 1e-6 * np.abs(Y).mean(axis=1)
    return bool(np.all(np.abs(diff) <= np.maximum(se, floor)))


def _step_estimate(u: np.ndarray, y: np.ndarray, fs: float, st: Step, settle: int
                   ) -> dict[str, Any] | None:
    """Phasor statistics of one step, None when fewer than 2 whole periods remain."""
    s0 = st.start + settle
    spp = fs / st.freq_hz
    n_per = int(math.floor((st.stop - s0) / spp))
    if n_per < 2:
        return None
    bounds = np.round(np.arange(n_per + 1) * spp).astype(int)
    seg = np.vstack([u[s0 : s0 + bounds[-1]], y[s0 : s0 + bounds[-1]].T])
    ph, res, v, res_dof = _period_phasors(seg, bounds, 2.0 * np.pi * st.freq_hz / fs, settle,
                                          fs)
    U, Y = ph[0], ph[1:]
    ubar = U.mean()
    g = Y.mean(axis=1) / ubar
    r = Y - g[:, None] * U[None]
    if n_per - 1 >= MIN_SCATTER_DOF:
        cov = (r @ r.conj().T) / ((n_per - 1) * n_per * abs(ubar) ** 2)
        dof, how = float(n_per - 1), "scatter"
    else:
        # too few periods for their scatter: the residual's noise covariance across the
        # signals, through the least-squares phasor's variance, to first
        # order: δĜ_i = (δY_i − G_i δU) / Ū
        dof = float(res_dof)
        # coloured noise: each signal's white-equivalent level at ω from an AR(1) fit
        # to its residual, (1 − ρ²) / |1 − ρ e^{−jω}|² (1 for white noise)
        e2 = np.sum(res * res, axis=1)
        rho = np.clip(np.sum(res[:, 1:] * res[:, :-1], axis=1) / np.maximum(e2, 1e-300),
                      -0.999, 0.999)
        w = 2.0 * np.pi * st.freq_hz / fs
        col = np.sqrt((1.0 - rho**2) / np.abs(1.0 - rho * np.exp(-1j * w)) ** 2)
        S = (res @ res.T) / dof * v * np.outer(col, col)  # Cov of the mean phasors [U, Y]
        m = np.concatenate([-g[:, None], np.eye(g.size)], axis=1)  # (k, 1 + k)
        cov = (m @ S @ m.conj().T) / abs(ubar) ** 2
        how = "residual"
    return {"g": g, "cov": cov, "n_periods": n_per, "first": s0, "dof": dof,
            "variance": how, "used": int(bounds[-1]), "stationary": _stationary(r, Y),
            "coherence": np.abs((np.conj(U)[None] * Y).sum(axis=1)) ** 2
            / ((np.abs(U) ** 2).sum() * (np.abs(Y) ** 2).sum(axis=1))}


def estimate_stepped(
    u: Any,
    y: Any,
    fs: float,
    *,
    steps: Sequence[Step | tuple[int, int, float]] | None = None,
    settle_s: float | None = None,
    settle_fraction: float = 0.2,
    settle_periods: int = 3,
    input_name: str | None = None,
    output_names: Sequence[str] | None = None,
    input_unit: str | None = None,
    output_units: Sequence[str] | str | None = None,
) -> FRF:
    """FRF of a stepped-sine record: one frequency per step, with its noise covariance.

    Parameters
    ----------
    u : array_like, shape (n,)
    y : array_like, shape (n,) or (n, k)
    fs : float
    steps : sequence of Step or (start, stop, freq_hz), optional
        The steps; None: :func:`detect_steps` on u.
    settle_s : float, optional
        Seconds skipped at the start of every step; None: max(``settle_fraction``
        of the step, ``settle_periods`` periods), shortened, down to one period, where
        it would leave fewer than two whole periods.
    settle_fraction, settle_periods
        The default settling rule.

    Returns
    -------
    FRF
        ``estimator="stepped"``, sorted by frequency; ``response_variance``,
        ``output_covariance``, ``dof`` (periods − 1 per step, or the residual's
        n − 5P for a step of fewer than ``MIN_SCATTER_DOF + 1`` periods), ``n_independent``
        (periods per step); ``settings["steps"]`` lists per step what was used
        and the stationarity check, ``settings["skipped"]`` the steps with fewer
        than two whole periods after settling.

    Raises
    ------
    LengthMismatchError, NonFiniteError
        Lengths differ or non-finite samples.
    SegmentLengthError
        No step holds two whole periods after settling.
    ShapeError
        Steps out of the record or two steps at one frequency.

    Examples
    --------
    >>> import numpy as np, scipy.signal
    >>> fs = 200.0
    >>> t = np.arange(0, 5, 1 / fs)
    >>> u = np.concatenate([np.sin(2 * np.pi * f * t) for f in (2.0, 5.0, 10.0)])
    >>> y = scipy.signal.lfilter([0.1], [1.0, -0.9], u)
    >>> h = estimate_stepped(u, y, fs)
    >>> g = 0.1 / (1 - 0.9 * np.exp(-2j * np.pi * h.freq_hz / fs))
    >>> bool(np.allclose(h.response[0, 0], g, rtol=1e-6)), h.dof.tolist()
    (True, [483.0, 18.0, 38.0])
    >>> [(r["n_periods"], r["variance"]) for r in h.settings["steps"]]
    [(5, 'residual'), (19, 'scatter'), (39, 'scatter')]
    """
    ua, ya, fs_ = as_record(u, y, fs)
    detected = steps is None
    st_list = list(detect_steps(ua, fs_)) if detected else _as_steps(steps, ua.size)
    rows, skipped, results = [], [], []
    for st in st_list:
        n = st.stop - st.start
        if settle_s is not None:
            settle = int(round(settle_s * fs_))
        else:
            spp = fs_ / st.freq_hz
            settle = int(math.ceil(max(settle_fraction * n, settle_periods * spp)))
            # a short step keeps two whole periods, after at least one period's settling
            settle = min(settle, max(int(math.ceil(spp)), int(math.floor(n - 2.0 * spp))))
        est = _step_estimate(ua, ya, fs_, st, settle)
        if est is None:
            skipped.append(st.summary())
            continue
        if not est["stationary"]:
            _log.warning("estimate_stepped: step at %.4g Hz is not stationary after settling",
                         st.freq_hz)
        results.append((st, est))
        rows.append(st.summary() | {"settle_samples": settle, "first_sample": est["first"],
                                    "samples_used": est["used"], "n_periods": est["n_periods"],
                                    "stationary": est["stationary"],
                                    "variance": est["variance"]})
    if not results:
        raise SegmentLengthError(f"estimate_stepped: none of {len(st_list)} step(s) holds two "
                                 "whole periods after settling")
    order = np.argsort([st.freq_hz for st, _ in results])
    freq = np.array([results[i][0].freq_hz for i in order])
    if np.any(np.diff(freq) <= 0):
        raise ShapeError("steps: two steps share one frequency; estimate them apart")
    g = np.stack([results[i][1]["g"] for i in order], axis=-1)  # (k, n_steps)
    cov = np.stack([results[i][1]["cov"] for i in order], axis=-1)
    coh = np.stack([results[i][1]["coherence"] for i in order], axis=-1)
    n_per = np.array([results[i][1]["n_periods"] for i in order], dtype=float)
    dof = np.array([results[i][1]["dof"] for i in order], dtype=float)
    names = None
    if output_names is not None:
        names = (output_names,) if isinstance(output_names, str) else tuple(output_names)
    return FRF(
        freq, g[:, None, :], coherence=np.clip(coh, 0.0, 1.0)[:, None, :],
        n_averages=int(n_per.min()),
        input_names=None if input_name is None else (input_name,), output_names=names,
        input_units=None if input_unit is None else (input_unit,), output_units=output_units,
        estimator="stepped",
        settings={"fs": fs_, "steps_detected": detected, "steps": [rows[i] for i in order],
                  "skipped": skipped, "settle_rule": f"{settle_s} s" if settle_s is not None
                  else f"max({settle_fraction} of the step, {settle_periods} periods), at most "
                       "what leaves 2 periods, at least 1 period",
                  "variance": f"scatter of the per-period phasors (dof = periods - 1) from "
                              f"{MIN_SCATTER_DOF + 1} periods, else the fits' residual"},
        n_independent=n_per, response_variance=np.einsum("iin->in", cov).real[:, None, :],
        excited=np.ones(freq.size, dtype=bool), output_covariance=cov, dof=dof,
    )
