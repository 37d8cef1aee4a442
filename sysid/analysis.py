"""Closed-loop analysis of the steering controllers (paper sections II-C, III, IV).

Definitions (docs/architecture.md):

- Tracking cut-off: the lowest frequency at which |θp/θp,ref| falls through
  1/√2 (−3 dB), searched on a dense log grid from 0.1 Hz; resonant peaks above
  0 dB before it are ignored and reported separately as the peak. For the
  torque PI the same on |M_tb/M_tb,ref|. Free steering wheel, c_p = 0.
- Margins: the loop broken at the plant input M_mot (all feedback paths cut
  there); phase margin = the minimum over gain crossings; gain margin signed in
  dB, the smallest in magnitude, None if there is no phase crossing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.controllers.base import Controller
from sysid.errors import ParameterError
from sysid.frozen import read_only
from sysid.jsonsafe import json_safe
from sysid.system.loops import (
    ClosedLoop,
    close_loop,
    euler,
    loop_gain_from_responses,
    sampled_loop,
    transfer_matrix,
    uses_theta_p,
    zoh_plant,
)
from sysid.system.loops import plant_input_loop_gain as plant_input_loop_gain  # its home
from sysid.system.model import SteeringModel
from sysid.system.parameters import SteeringParameters

if TYPE_CHECKING:  # the sweeps' tables; pandas is imported when a sweep runs (a fit's
    # worker imports this module with a controller, and needs no pandas)
    import pandas as pd

#: |T| at the cut-off: −3 dB.
HALF_POWER = 1.0 / math.sqrt(2.0)
#: Grid on which margin crossings are bracketed (Hz; 1500 points per decade); each is then
#: solved to rounding.
MARGIN_GRID_HZ = np.logspace(-3, np.log10(2000.0), 9500)
#: Dense search grid of the cut-off definition (Hz): the part of :data:`MARGIN_GRID_HZ` from
#: 0.1 to 500 Hz, so that many loops are evaluated on one grid (:mod:`sysid.robustness`).
CUTOFF_GRID_HZ = MARGIN_GRID_HZ[(MARGIN_GRID_HZ >= 0.1) & (MARGIN_GRID_HZ <= 500.0)]
#: Roots in log10 f are solved to this bracket width or step (decades; 2e-14 decades is
#: a relative 5e-14 in f) within at most this many steps.
_ROOT_XTOL = 2e-14
_ROOT_MAX_STEPS = 120
#: Bracket width (decades) to which a peak of the disk margin is located.
_PEAK_XTOL = 1e-10


def _tracked_output(controller: Controller) -> str:
    return "M_tb" if controller.reference == "M_tb_ref" else "theta_p"


def tracking_response(model: SteeringModel, controller: Controller, freq_hz) -> np.ndarray:
    """θp/θp,ref(jω) (M_tb/M_tb,ref for the torque PI), exact, shape (n_freq,)."""
    cl = close_loop(model, controller)
    return cl.frequency_response(freq_hz, _tracked_output(controller), controller.reference)[0, 0]


def tracking(model: SteeringModel, controller: Controller):
    """The tracking transfer θp/θp,ref (M_tb/M_tb,ref for the torque PI) as ``control.StateSpace``.

    With the ideal PID of eq. (3) the loop gain K_θ·G23 is biproper, so the
    tracking response is biproper too and has a state-space form (it levels off
    at high frequency).

    Examples
    --------
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> from sysid.controllers import ClassicalPosition
    >>> T = tracking(SteeringModel(EPAS), ClassicalPosition.from_gains(EPAS_GAINS))
    >>> round(float(abs(T(1e-6j))), 6)
    1.0
    """
    cl = close_loop(model, controller)
    return cl.state_space(_tracked_output(controller), controller.reference)


@dataclass(frozen=True)
class TrackingMetrics:
    """Cut-off and peak of a tracking response (definitions in docs/architecture.md)."""

    cutoff_hz: float
    peak_db: float
    peak_hz: float

    def summary(self) -> dict[str, float]:
        return asdict(self)


def _as_response_function(system: Any) -> Callable[[np.ndarray], np.ndarray] | None:
    """A callable f_hz -> complex SISO response for the kinds of input cutoff_hz accepts."""
    if callable(getattr(system, "frequency_response", None)) and isinstance(system, ClosedLoop):
        raise ParameterError("cutoff_hz: pass a SISO system, not a whole ClosedLoop")
    import control

    if isinstance(system, control.LTI):
        if system.ninputs != 1 or system.noutputs != 1:
            raise ParameterError(
                f"cutoff_hz: expected a SISO system, got {system.noutputs}x{system.ninputs}"
            )
        if isinstance(system, control.FrequencyResponseData):
            return None

        def response(f: np.ndarray) -> np.ndarray:
            return np.asarray(system(2j * np.pi * np.asarray(f)), dtype=complex).reshape(-1)

        return response
    if callable(system):
        return lambda f: np.asarray(system(np.asarray(f)), dtype=complex).reshape(-1)
    return None


def tracking_metrics(system: Any, *, f_min_hz: float = 0.1) -> TrackingMetrics:
    """Cut-off (first fall through −3 dB from ``f_min_hz``) and peak of a tracking response.

    Parameters
    ----------
    system : control.LTI (SISO), frf.FRF (SISO), (freq_hz, response) tuple, or a
        callable freq_hz -> complex response.

    Returns
    -------
    TrackingMetrics
        ``cutoff_hz`` is NaN if the response never falls through −3 dB on the
        grid (or is already below it at ``f_min_hz``).
    """
    func = _as_response_function(system)
    if func is not None:
        f = CUTOFF_GRID_HZ[CUTOFF_GRID_HZ >= f_min_hz]
        mag = np.abs(func(f))
    else:
        f, resp = _sampled_response(system)
        keep = f >= f_min_hz
        f, mag = f[keep], np.abs(resp[keep])
        if f.size < 2:
            raise ParameterError(f"cutoff_hz: fewer than 2 frequencies above {f_min_hz} Hz")
    peak_i = int(np.argmax(mag))
    peak_db, peak_hz = 20.0 * np.log10(mag[peak_i]), float(f[peak_i])
    below = mag < HALF_POWER
    if below[0] or not below.any():
        return TrackingMetrics(math.nan, float(peak_db), peak_hz)
    i = int(np.argmax(below))  # first grid point below -3 dB; i >= 1
    if func is not None:
        from scipy.optimize import brentq

        lf = brentq(
            lambda x: abs(func(np.array([10.0**x]))[0]) - HALF_POWER,
            np.log10(f[i - 1]), np.log10(f[i]), xtol=1e-12,
        )
        cutoff = 10.0**lf
    else:  # interpolate the magnitude in dB over log frequency
        x0, x1 = np.log10(f[i - 1]), np.log10(f[i])
        y0, y1 = 20 * np.log10(mag[i - 1]), 20 * np.log10(mag[i])
        target = 20 * np.log10(HALF_POWER)
        cutoff = 10.0 ** (x0 + (target - y0) * (x1 - x0) / (y1 - y0))
    return TrackingMetrics(float(cutoff), float(peak_db), peak_hz)


def _sampled_response(system: Any) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(system, tuple) and len(system) == 2:
        f, resp = (np.asarray(a) for a in system)
        return f.astype(float).reshape(-1), resp.astype(complex).reshape(-1)
    freq = getattr(system, "freq_hz", None)
    resp = getattr(system, "response", None)
    if freq is not None and resp is not None:  # frf.FRF
        resp = np.asarray(resp)
        if resp.ndim == 3 and resp.shape[:2] != (1, 1):
            raise ParameterError(f"cutoff_hz: expected a SISO FRF, got shape {resp.shape[:2]}")
        return np.asarray(freq, dtype=float), resp.reshape(-1)
    import control

    if isinstance(system, control.FrequencyResponseData):
        return system.omega / (2 * np.pi), np.asarray(system.fresp).reshape(-1)
    raise ParameterError(
        f"cutoff_hz: expected a SISO control system, an FRF, (freq_hz, response) or a callable, "
        f"got {type(system).__name__}"
    )


def cutoff_hz(system: Any, *, f_min_hz: float = 0.1) -> float:
    """Tracking cut-off frequency in Hz (see :func:`tracking_metrics`).

    Examples
    --------
    >>> import control
    >>> round(cutoff_hz(control.tf([1.0], [1 / (2 * 3.14159265 * 5.0), 1.0])), 3)
    5.0
    """
    return tracking_metrics(system, f_min_hz=f_min_hz).cutoff_hz


def controller_metrics(model: SteeringModel, controller: Controller) -> TrackingMetrics:
    """Cut-off and peak of ``controller`` on ``model`` (exact closed loop)."""
    return _closed_loop_metrics(close_loop(model, controller), controller)


def _closed_loop_metrics(cl: ClosedLoop, controller: Controller) -> TrackingMetrics:
    out, ref = _tracked_output(controller), controller.reference
    return tracking_metrics(lambda f: cl.frequency_response(f, out, ref)[0, 0])


# -- loop gains and margins ----------------------------------------------------------------
def loop_gains(model: SteeringModel, controller: Controller, freq_hz) -> dict[str, np.ndarray]:
    """The position-loop gains of section III-A: L0 = K_θ G23, Δ, and L1 = L0 Δ.

    For any controller u = H_r r + H_θ θp + H_ω ωp + H_M M_tb the position part is
    K_θ G23 = −(H_θ G23 + H_ω G33) and the torque loop Δ = (1 − H_M G43)⁻¹
    (eq. 7 and Appendix B for the static gain H_M = α1'); L1 = K_θ G23 Δ is
    L1,H∞ for the H∞ controller (Fig. 6b–c).

    Returns
    -------
    dict with keys "L0", "Delta", "L1", "L_input" (the plant-input loop gain).
    """
    H = controller.realization().response(freq_hz)
    G = model.frequency_response(freq_hz, ("G23", "G33", "G43"))
    L0 = loop_gain_from_responses((H[1], H[2], 0.0), G)      # the torque path open
    delta = 1.0 / (1.0 - H[3] * G[2])
    return {"L0": L0, "Delta": delta, "L1": L0 * delta, "L_input": loop_gain_from_responses(H, G)}


@dataclass(frozen=True)
class Margins:
    """Stability margins at the plant input (docs/architecture.md).

    ``phase_margin_deg`` is, over all gain crossings, the smallest phase change
    (lag or lead) that puts the Nyquist curve through −1: min |180° + ∠L| with
    the angle wrapped to (−180°, 180°] (None without a gain crossing);
    ``gain_margin_db`` the phase-crossing margin smallest in magnitude, signed
    (positive: the gain may rise by that much), None without a phase crossing.

    The disk margin (Seiler, Packard and Gahinet 2020; MATLAB's ``diskmargin``,
    python-control's ``disk_margins``): ``disk_margin`` is
    α = 1 / sup_ω |S + (σ − 1)/2|, S = 1/(1 + L), σ = ``disk_skew`` (0: balanced,
    |S − T|/2), and 0 when the closed loop is unstable. Every gain factor in
    [``disk_gain_margin_low_db``, ``disk_gain_margin_high_db``] and every phase
    change within ±``disk_phase_margin_deg`` (and any combination inside the disk
    of :func:`disk_gain_phase`) keeps the loop stable. ``disk_margin_hz`` is where
    the supremum is attained (inf: as f → ∞). An unbounded end of the gain
    interval is ∓inf (None in :meth:`summary`, as every non-finite value). The
    disk fields are None where a Margins was built without them.
    """

    phase_margin_deg: float | None
    gain_margin_db: float | None
    gain_crossover_hz: float | None
    phase_crossover_hz: float | None
    disk_margin: float | None = None
    disk_gain_margin_low_db: float | None = None
    disk_gain_margin_high_db: float | None = None
    disk_phase_margin_deg: float | None = None
    disk_margin_hz: float | None = None
    disk_skew: float | None = None

    def summary(self) -> dict[str, float | None]:
        return json_safe(asdict(self))


def bisect_log_frequency(func: Callable[[np.ndarray, np.ndarray], np.ndarray], idx: np.ndarray,
                         lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Roots in log10 f of many real functions at once, each bracketed by a sign change.

    ``func(idx, f_hz)`` evaluates function ``idx[q]`` at ``f_hz[q]`` for every q; entry q's
    root lies in [lo[q], hi[q]] (log10 Hz) with func of opposite signs at the two ends.
    The Illinois variant of regula falsi, vectorized over the entries (scipy's root
    finders take one function at a time, and thousands of loops are solved together
    here); the bracket is kept, so it never leaves it, and where six steps did not quarter
    the bracket the next is a bisection. Solved until the bracket or the last step is
    below :data:`_ROOT_XTOL` decades (f to ≈ 5e-14 relative).
    """
    a, b = np.array(lo, dtype=float), np.array(hi, dtype=float)
    if a.size == 0:
        return a
    fa, fb = func(idx, 10.0**a), func(idx, 10.0**b)
    side = np.zeros(a.size, dtype=int)            # which end moved last (Illinois)
    last = np.full(a.size, np.nan)                # the previous iterate
    width0 = b - a                                # bracket at the last safeguard check
    todo = np.ones(a.size, dtype=bool)
    for step in range(_ROOT_MAX_STEPS):
        q = np.nonzero(todo)[0]
        if q.size == 0:
            break
        with np.errstate(invalid="ignore", divide="ignore"):
            x = b[q] - fb[q] * (b[q] - a[q]) / (fb[q] - fa[q])
        bad = ~np.isfinite(x) | (x <= a[q]) | (x >= b[q])
        if step % 6 == 5:   # safeguard: bisect where six steps did not quarter the bracket
            bad |= (b[q] - a[q]) > 0.25 * width0[q]
            width0[q] = b[q] - a[q]
        x = np.where(bad, 0.5 * (a[q] + b[q]), x)
        fx = func(idx[q], 10.0**x)
        left = np.sign(fx) == np.sign(fa[q])      # the root is in [x, b]
        # Illinois: halve the stale end's value when the same end is kept twice
        fb[q[left & (side[q] == 1)]] *= 0.5
        fa[q[~left & (side[q] == -1)]] *= 0.5
        qa, qb = q[left], q[~left]
        a[qa], fa[qa], side[qa] = x[left], fx[left], 1
        b[qb], fb[qb], side[qb] = x[~left], fx[~left], -1
        # converged: bracket closed, or the iterate stopped moving (superlinear steps)
        done = (b[q] - a[q] <= _ROOT_XTOL) | (np.abs(x - last[q]) <= _ROOT_XTOL) | (fx == 0)
        last[q] = x
        a[q[done]] = b[q[done]] = x[done]
        todo[q[done]] = False
    return 0.5 * (a + b)


def _per_loop_min(loop: np.ndarray, key: np.ndarray, values: tuple[np.ndarray, ...], m: int
                  ) -> list[np.ndarray]:
    """For each of m loops, ``values`` at the entry of smallest ``key`` (NaN if none)."""
    out = [np.full(m, np.nan) for _ in values]
    if loop.size:
        order = np.lexsort((key, loop))
        first = order[np.unique(loop[order], return_index=True)[1]]
        for o, v in zip(out, values, strict=True):
            o[loop[first]] = v[first]
    return out


def margins_batch(loop_gain: Callable[[np.ndarray, np.ndarray], np.ndarray],
                  L_grid: np.ndarray, f_grid: np.ndarray = MARGIN_GRID_HZ) -> dict[str, np.ndarray]:
    """Phase and gain margins of many loops at once (definitions of :class:`Margins`).

    Parameters
    ----------
    loop_gain : callable
        ``loop_gain(idx, f_hz)`` → L of loop ``idx[q]`` at ``f_hz[q]`` (complex).
    L_grid : numpy.ndarray
        (m, n_f) loop gains on ``f_grid``: crossings are bracketed there and then
        solved to rounding (:func:`bisect_log_frequency`).
    f_grid : numpy.ndarray
        Ascending grid, Hz.

    Returns
    -------
    dict of (m,) arrays
        ``phase_margin_deg``, ``gain_margin_db``, ``gain_crossover_hz``,
        ``phase_crossover_hz``; NaN where a loop has no such crossing.
    """
    L_grid = np.atleast_2d(L_grid)
    m = L_grid.shape[0]
    x = np.log10(np.asarray(f_grid, dtype=float))
    with np.errstate(divide="ignore"):
        lm = np.log(np.abs(L_grid))
    # gain crossings |L| = 1, every one: the phase margin is the smallest over them
    loop, i = np.nonzero(np.sign(lm[:, :-1]) * np.sign(lm[:, 1:]) < 0)
    xc = bisect_log_frequency(lambda q, f: np.log(np.abs(loop_gain(q, f))), loop, x[i], x[i + 1])
    Lc = loop_gain(loop, 10.0**xc) if loop.size else np.zeros(0, complex)
    pm = np.abs(np.degrees(np.angle(-Lc)))          # |180° + ∠L| wrapped to [0, 180]
    pm_min, wc = _per_loop_min(loop, pm, (pm, 10.0**xc), m)
    # phase crossings Im L = 0 on the negative real axis: the margin smallest in magnitude
    loop, i = np.nonzero(np.sign(L_grid.imag[:, :-1]) * np.sign(L_grid.imag[:, 1:]) < 0)
    xp = bisect_log_frequency(lambda q, f: loop_gain(q, f).imag, loop, x[i], x[i + 1])
    Lp = loop_gain(loop, 10.0**xp) if loop.size else np.zeros(0, complex)
    neg = Lp.real < 0
    loop, xp, Lp = loop[neg], xp[neg], Lp[neg]
    gm = -20.0 * np.log10(np.abs(Lp.real))
    gm_min, wp = _per_loop_min(loop, np.abs(gm), (gm, 10.0**xp), m)
    return {"phase_margin_deg": pm_min, "gain_margin_db": gm_min, "gain_crossover_hz": wc,
            "phase_crossover_hz": wp}


#: The disk-margin fields of :class:`Margins` (the keys of :func:`disk_margins_batch`).
DISK_KEYS = ("disk_margin", "disk_gain_margin_low_db", "disk_gain_margin_high_db",
             "disk_phase_margin_deg", "disk_margin_hz")


def disk_gain_phase(alpha: Any, skew: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The gain interval and the phase margin that a disk margin α at skew σ guarantees.

    The disk of multiplicative factors f = (1 + (1 − σ)/2 · δ) / (1 − (1 + σ)/2 · δ),
    |δ| ≤ α (Seiler, Packard and Gahinet 2020, eq. 7) meets the real axis at

        γ_min = (2 − α(1 − σ)) / (2 + α(1 + σ)),   γ_max = (2 + α(1 − σ)) / (2 − α(1 + σ))

    and the unit circle at ±φ, cos φ = (1 + γ_min γ_max) / (γ_min + γ_max).

    Parameters
    ----------
    alpha : float or array_like
        Disk margins (≥ 0).
    skew : float, default 0
        σ: 0 balanced, 1 the sensitivity S, −1 the complementary sensitivity T.

    Returns
    -------
    low_db, high_db : numpy.ndarray
        20 log10 γ_min and 20 log10 γ_max; −inf (+inf) where the disk reaches gain
        0 (∞), i.e. γ_min ≤ 0 (α(1 + σ) ≥ 2).
    phase_deg : numpy.ndarray
        φ in degrees (180 where the whole unit circle lies in the disk).

    Examples
    --------
    α = 1, balanced: gains [1/3, 3] (±9.54 dB), phase 2·atan(1/2) = 53.13°:

    >>> lo, hi, ph = disk_gain_phase(1.0)
    >>> round(float(lo), 2), round(float(hi), 2), round(float(ph), 2)
    (-9.54, 9.54, 53.13)
    """
    a = np.asarray(alpha, dtype=float)
    s = float(skew)
    with np.errstate(divide="ignore", invalid="ignore"):
        gmin = (2.0 - a * (1.0 - s)) / (2.0 + a * (1.0 + s))
        den = 2.0 - a * (1.0 + s)
        gmax = (2.0 + a * (1.0 - s)) / den
        cos = np.where(den == 0.0, gmin, (1.0 + gmin * gmax) / (gmin + gmax))
        low_db = np.where(gmin > 0.0, 20.0 * np.log10(np.where(gmin > 0.0, gmin, 1.0)), -np.inf)
        high_db = np.where(den > 0.0, 20.0 * np.log10(np.where(den > 0.0, gmax, 1.0)), np.inf)
    phase = np.where(np.abs(cos) <= 1.0, np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))), 180.0)
    return low_db, high_db, phase


def _golden_max(func: Callable[[np.ndarray, np.ndarray], np.ndarray], idx: np.ndarray,
                lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Maxima in log10 f of many functions at once, golden-section search in [lo, hi].

    ``func(idx, f_hz)`` as in :func:`bisect_log_frequency`; solved to
    :data:`_PEAK_XTOL` decades (a smooth maximum's value is then exact to rounding, its
    place to ≈ 2e-10 relative: no search places it better than √eps). Returns (x, func at x).
    """
    r = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = np.array(lo, dtype=float), np.array(hi, dtype=float)
    c, d = b - r * (b - a), a + r * (b - a)
    fc, fd = func(idx, 10.0**c), func(idx, 10.0**d)
    for _ in range(_ROOT_MAX_STEPS):
        if a.size == 0 or np.all(b - a <= _PEAK_XTOL):
            break
        left = fc >= fd                     # the maximum lies in [a, d]: d becomes c
        a, b = np.where(left, a, c), np.where(left, d, b)
        c_old, fc_old, fd_old = c, fc, fd
        c = np.where(left, b - r * (b - a), d)
        d = np.where(left, c_old, a + r * (b - a))
        fc, fd = fd_old.copy(), fc_old.copy()
        for q, x, fx in ((np.nonzero(left)[0], c, fc), (np.nonzero(~left)[0], d, fd)):
            if q.size:
                fx[q] = func(idx[q], 10.0**x[q])
    x = np.where(fc >= fd, c, d)
    return x, np.maximum(fc, fd)


def disk_margins_batch(loop_gain: Callable[[np.ndarray, np.ndarray], np.ndarray],
                       L_grid: np.ndarray, f_grid: np.ndarray = MARGIN_GRID_HZ, *,
                       skew: float = 0.0, L_limit: np.ndarray | None = None,
                       L_zero: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Disk margins of many loops at once (definitions of :class:`Margins`).

    The peak of |S + (σ − 1)/2| is located on ``f_grid`` and refined between the grid
    points beside it by a golden-section search in log f (solved to rounding).

    Parameters
    ----------
    loop_gain : callable
        ``loop_gain(idx, f_hz)`` → L of loop ``idx[q]`` at ``f_hz[q]`` (complex).
    L_grid : numpy.ndarray
        (m, n_f) loop gains on ``f_grid`` (ascending, Hz). For a sampled loop the grid
        ends at the Nyquist frequency.
    skew : float, default 0
        σ (:func:`disk_gain_phase`).
    L_limit, L_zero : numpy.ndarray, optional
        (m,) loop gains as f → ∞ (continuous loops) and as f → 0 (inf for an
        integrating loop): the supremum may lie at either end, beyond the grid.

    Returns
    -------
    dict of (m,) arrays
        ``disk_margin`` (α), ``disk_gain_margin_low_db``, ``disk_gain_margin_high_db``,
        ``disk_phase_margin_deg``, ``disk_margin_hz`` (inf or 0 where the supremum is
        the limit f → ∞ or f → 0). The nominal closed loops are taken as stable: α is 0 for an
        unstable one only through :func:`margins`.
    """
    if not math.isfinite(skew):
        raise ParameterError(f"skew: expected a finite real sigma, got {skew!r}")
    shift = (skew - 1.0) / 2.0
    L_grid = np.atleast_2d(L_grid)
    m, n = L_grid.shape
    x = np.log10(np.asarray(f_grid, dtype=float))

    def value(q: np.ndarray, f: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.abs(1.0 / (1.0 + loop_gain(q, f)) + shift)

    with np.errstate(divide="ignore", invalid="ignore"):
        V = np.abs(1.0 / (1.0 + L_grid) + shift)
    V = np.where(np.isnan(V), np.inf, V)
    i = np.argmax(V, axis=1)
    rows = np.arange(m)
    peak, xpk = V[rows, i], x[i]
    xs, vs = _golden_max(value, rows, x[np.maximum(i - 1, 0)], x[np.minimum(i + 1, n - 1)])
    better = np.isfinite(vs) & (vs > peak)
    peak, xpk = np.where(better, vs, peak), np.where(better, xs, xpk)
    f_peak = 10.0**xpk
    for end, f_end in ((L_limit, np.inf), (L_zero, 0.0)):
        if end is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                lim = np.abs(1.0 / (1.0 + np.asarray(end, dtype=complex)) + shift)
            there = lim > peak
            peak, f_peak = np.where(there, lim, peak), np.where(there, f_end, f_peak)
    with np.errstate(divide="ignore"):
        alpha = 1.0 / peak
    low, high, phase = disk_gain_phase(alpha, skew)
    return {"disk_margin": alpha, "disk_gain_margin_low_db": low,
            "disk_gain_margin_high_db": high, "disk_phase_margin_deg": phase,
            "disk_margin_hz": f_peak}


#: Sample time of the rig's controller (1 kHz, Remark 3.1), s: the sampled loop's default.
SAMPLE_TIME_S = 1e-3
#: Stand-ins for f → ∞ (continuous loops) and f → 0 in the disk margin, Hz: the loop gain
#: there is its limit to rounding (the plant is strictly proper, every controller's feedback
#: at most biproper or, the ideal PID's β3 d/dt ωp, of relative degree 0 with G33; at f → 0
#: an integrating loop's gain grows without bound, S → 0).
LIMIT_HZ = 1e9
ZERO_HZ = 1e-9


def sampled_loop_gain(model: SteeringModel, controller: Controller, freq_hz,
                      *, dt: float = SAMPLE_TIME_S) -> np.ndarray:
    """Loop gain at the plant input of the sampled loop: ZOH plant, Euler controller.

    L(z) = −(H_θ G23 + H_ω G33 + H_M G43)(z), z = e^{j2πf·dt}, with G the plant of
    eq. (2) under a zero-order hold (:func:`sysid.system.loops.zoh_plant`) and H the
    controller's feedback part as the rig executes it, explicit Euler at ``dt``
    (Remark 3.1: A_d = I + dt·A, B_d = dt·B). The loop of
    :func:`sysid.system.loops.sampled_loop` cut at M_mot: 1 + L(z) vanishes at its poles.

    Raises
    ------
    ParameterError
        For a controller whose feedback differentiates a measurement (the ideal PID's
        β3 term on ωp has no discrete form; give it ``omega_filter_hz``).

    Examples
    --------
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> from sysid.controllers import ClassicalPosition
    >>> k = ClassicalPosition.from_gains(EPAS_GAINS, omega_filter_hz=15.0)
    >>> Ld = sampled_loop_gain(SteeringModel(EPAS), k, [1.0])
    >>> L = plant_input_loop_gain(SteeringModel(EPAS), k, [1.0])
    >>> bool(abs(Ld[0] - L[0]) < 0.02 * abs(L[0]))       # close to the continuous loop at 1 Hz
    True
    """
    return _sampled_loop(model, controller, dt)(np.asarray(freq_hz, dtype=float).reshape(-1))


def _sampled_loop(model: SteeringModel, controller: Controller, dt: float
                  ) -> Callable[[np.ndarray], np.ndarray]:
    """f_hz -> L(e^{j2πf·dt}) of :func:`sampled_loop_gain`, the ZOH plant computed once."""
    r = controller.realization()
    if np.any(r.D1[0, 1:]) or np.any(r.D2[0, 1:]):
        raise ParameterError(controller.improper_message(derivative_inputs=True)
                             + " (needed for the sampled loop)")
    if not (dt > 0 and math.isfinite(dt)):
        raise ParameterError(f"dt: expected a positive sample time in s, got {dt!r}")
    plant = zoh_plant(model.params, dt, J_arm=model.J_arm, c_p=model.c_p)
    Ad, Bd, Cd, Dd = euler(r.A, r.B[:, 1:], r.C, r.D0[:, 1:], dt)

    def loop(f: np.ndarray) -> np.ndarray:
        z = np.exp(2j * np.pi * f * dt)
        G = transfer_matrix(plant.Ad, plant.Bd, plant.C[1:], np.zeros((3, 1)), z)[:, :, 0].T
        if r.order:
            H = transfer_matrix(Ad, Bd, Cd, Dd, z)[:, 0].T
        else:
            H = np.repeat(Dd[0, :, None], f.size, axis=1).astype(complex)
        return loop_gain_from_responses(H, G)

    return loop


def _sampled_stable(model: SteeringModel, controller: Controller, dt: float) -> bool:
    """Whether the sampled loop is stable; a controller that does not read θp leaves the
    free rotation (z = 1, c_p = 0) out of the loop, as the continuous loop does."""
    r = controller.realization()
    k = euler(r.A, r.B[:, 1:], r.C, r.D0[:, 1:], dt)
    zero = np.zeros((r.order, 1))
    plant = zoh_plant(model.params, dt, J_arm=model.J_arm, c_p=model.c_p)
    A = sampled_loop(plant, (k[0], np.hstack([zero, k[1]]), k[2],
                             np.hstack([[[0.0]], k[3]]))).A
    if model.c_p == 0.0 and not uses_theta_p(r):
        # x = T z, z = [θs − θp, ωs, θp, ωp, xk]: θp's column is then the unit pole alone
        T = np.eye(A.shape[0])
        T[0, 2] = 1.0
        keep = [i for i in range(A.shape[0]) if i != 2]
        A = (np.linalg.solve(T, A) @ T)[np.ix_(keep, keep)]
    return bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0)


def margins(model: SteeringModel, controller: Controller, *, dt: float | None = None,
            skew: float = 0.0) -> Margins:
    """Phase, gain and disk margins of the loop broken at the plant input M_mot.

    Crossings are bracketed on :data:`MARGIN_GRID_HZ` and solved to rounding
    (:func:`margins_batch`, shared with the sampled plants of :mod:`sysid.robustness`);
    the disk margin's peak is found there and refined (:func:`disk_margins_batch`).

    Parameters
    ----------
    model : SteeringModel
    controller : Controller
    dt : float, optional
        None: the continuous loop (the disk margin's supremum includes f → ∞; f → 0
        in both). A sample
        time (e.g. :data:`SAMPLE_TIME_S`, the rig's 1 kHz): the sampled loop of
        :func:`sampled_loop_gain`, on the grid up to the Nyquist frequency 1/(2 dt).
    skew : float, default 0
        σ of the disk margin: 0 balanced, 1 the sensitivity S, −1 T.

    Returns
    -------
    Margins
        With the disk fields; α = 0 (and its gain interval and phase 0) when the
        closed loop is unstable.

    Examples
    --------
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> from sysid.controllers import ClassicalPosition
    >>> m = margins(SteeringModel(EPAS), ClassicalPosition.from_gains(EPAS_GAINS))
    >>> m.phase_margin_deg > m.disk_phase_margin_deg > 0
    True
    """
    if dt is None:
        f = MARGIN_GRID_HZ

        def at(q: np.ndarray, fq: np.ndarray) -> np.ndarray:
            return plant_input_loop_gain(model, controller, fq)

        L_limit = at(np.zeros(1, int), np.array([LIMIT_HZ]))
        stable = close_loop(model, controller).is_stable()
    else:
        loop = _sampled_loop(model, controller, dt)
        nyquist = 0.5 / dt
        f = np.append(MARGIN_GRID_HZ[MARGIN_GRID_HZ < nyquist], nyquist)

        def at(q: np.ndarray, fq: np.ndarray) -> np.ndarray:
            return loop(fq)

        L_limit = None
        stable = _sampled_stable(model, controller, dt)
    L = at(np.zeros(f.size, int), f)[None, :]
    out = margins_batch(at, L, f)
    disk = disk_margins_batch(at, L, f, skew=skew, L_limit=L_limit,
                              L_zero=at(np.zeros(1, int), np.array([ZERO_HZ])))
    if not stable:
        disk = {**disk, "disk_margin": np.zeros(1), "disk_gain_margin_low_db": np.zeros(1),
                "disk_gain_margin_high_db": np.zeros(1), "disk_phase_margin_deg": np.zeros(1),
                "disk_margin_hz": np.full(1, np.nan)}
    vals = [float(out[k][0]) for k in ("phase_margin_deg", "gain_margin_db",
                                        "gain_crossover_hz", "phase_crossover_hz")]
    vals = [None if math.isnan(v) else v for v in vals]
    dvals = [float(disk[k][0]) for k in DISK_KEYS]
    return Margins(*vals, *(None if math.isnan(v) else v for v in dvals), disk_skew=float(skew))


# -- other closed-loop responses -----------------------------------------------------------
def closed_loop_responses(
    model: SteeringModel, controller: Controller, freq_hz,
    outputs: Sequence[str] = ("omega_s", "e", "M_tb", "M_mot"),
) -> dict[str, np.ndarray]:
    """Responses of eq. (17) per unit reference: ωs, e_θ, M_tb, M_mot over θp,ref."""
    cl = close_loop(model, controller)
    H = cl.frequency_response(freq_hz, list(outputs), controller.reference)
    return {name: H[k, 0] for k, name in enumerate(outputs)}


def control_effort(model: SteeringModel, controller: Controller, freq_hz) -> np.ndarray:
    """M_mot/θp,ref(jω): the motor torque per unit reference (check against a torque limit)."""
    return closed_loop_responses(model, controller, freq_hz, ("M_mot",))["M_mot"]


@dataclass(frozen=True)
class StepResponse:
    """A unit-step tracking response with its time-domain figures."""

    time_s: np.ndarray
    output: np.ndarray
    rise_time_s: float
    overshoot_pct: float
    settling_time_s: float
    final_value: float

    def __post_init__(self) -> None:
        for name in ("time_s", "output"):
            object.__setattr__(self, name, read_only(np.asarray(getattr(self, name))))

    def summary(self) -> dict[str, float]:
        return {k: float(getattr(self, k)) for k in
                ("rise_time_s", "overshoot_pct", "settling_time_s", "final_value")}


def step_response(
    model: SteeringModel, controller: Controller, *, t_end_s: float = 1.0, dt_s: float = 1e-4,
    settling_band: float = 0.02,
) -> StepResponse:
    """Unit-step response of the tracking loop with rise (10–90 %), overshoot and settling time.

    The ideal PID's exact reference derivatives make the response start with a
    jump (its biproper tracking transfer function); a filtered controller starts at 0.
    """
    import control

    T = tracking(model, controller)
    t = np.arange(0.0, t_end_s + dt_s / 2, dt_s)
    res = control.step_response(T, T=t)
    y = np.asarray(res.outputs).reshape(-1)
    final = float(np.real(T(0.0))) if np.isfinite(abs(T(0.0))) else 1.0
    info = control.step_info(y, t, yfinal=final, SettlingTimeThreshold=settling_band)
    return StepResponse(
        time_s=t, output=y, rise_time_s=float(info["RiseTime"]),
        overshoot_pct=float(info["Overshoot"]), settling_time_s=float(info["SettlingTime"]),
        final_value=final,
    )


# -- sweeps over the uncertain couplings (Fig. 3) ------------------------------------------
def _sweep(
    params: SteeringParameters, controllers: Mapping[str, Controller], values: Sequence[float],
    key: str,
) -> pd.DataFrame:
    rows = []
    for name, ctrl in controllers.items():
        base = None
        for v in values:
            model = SteeringModel(params, **{key: float(v)})
            cl = close_loop(model, ctrl)
            stable = cl.is_stable()
            met = _closed_loop_metrics(cl, ctrl) if stable else TrackingMetrics(
                math.nan, math.nan, math.nan)
            if base is None:
                base = met.cutoff_hz
            rows.append({
                "controller": name, key: float(v), "cutoff_hz": met.cutoff_hz,
                "peak_db": met.peak_db, "stable": stable,
                "max_real_pole": cl.max_real_pole(),
                "cutoff_change_pct": 100.0 * (met.cutoff_hz - base) / base,
            })
    import pandas as pd

    return pd.DataFrame(rows)


def sweep_arm_inertia(
    params: SteeringParameters, controllers: Mapping[str, Controller],
    J_arm: Sequence[float] = tuple(np.linspace(0.0, 0.1, 21)),
) -> pd.DataFrame:
    """%Δω_c/ω_c0 over J_arm (Fig. 3b) as a tidy DataFrame.

    Columns: controller, J_arm, cutoff_hz, peak_db, stable, max_real_pole,
    cutoff_change_pct (relative to the first J_arm of the grid).
    """
    return _sweep(params, controllers, J_arm, "J_arm")


def sweep_rack_stiffness(
    params: SteeringParameters, controllers: Mapping[str, Controller],
    c_p: Sequence[float] = tuple(np.linspace(0.0, 200.0, 21)),
) -> pd.DataFrame:
    """%Δω_c/ω_c0 over the rack coupling stiffness c_p (Fig. 3a), tidy DataFrame."""
    return _sweep(params, controllers, c_p, "c_p")


#: The keys of the sampled loop's margins in the rows of :func:`compare`: "sampled_" and
#: the :class:`Margins` field (None where the controller has no discrete feedback form).
SAMPLED_KEYS = tuple(f"sampled_{k}" for k in ("phase_margin_deg", "gain_margin_db", *DISK_KEYS))


def compare(
    params: SteeringParameters, controllers: Mapping[str, Controller], J_arm: Sequence[float],
    *, dt: float | None = SAMPLE_TIME_S, skew: float = 0.0,
) -> list[dict[str, Any]]:
    """Cut-off, peak and margins per controller and J_arm (the rows of ``sysid compare``).

    Each row holds the continuous loop's margins (:func:`margins`, the disk fields by
    their :class:`Margins` names, at ``skew``) and, with ``dt``, the sampled loop's under
    :data:`SAMPLED_KEYS` (None for a controller whose feedback has no discrete form, the
    ideal PID; all None with ``dt=None``).
    """
    rows = []
    for name, ctrl in controllers.items():
        for j in J_arm:
            model = SteeringModel(params, J_arm=float(j))
            cl = close_loop(model, ctrl)
            stable = cl.is_stable()
            met = _closed_loop_metrics(cl, ctrl)
            mar = margins(model, ctrl, skew=skew)
            rows.append({
                "controller": name, "label": ctrl.label, "J_arm": float(j),
                "cutoff_hz": met.cutoff_hz if stable else math.nan,
                "peak_db": met.peak_db if stable else math.nan,
                "phase_margin_deg": mar.phase_margin_deg, "gain_margin_db": mar.gain_margin_db,
                "stable": stable,
                **{k: getattr(mar, k) for k in (*DISK_KEYS, "disk_skew")},
                **_sampled_row(model, ctrl, dt, skew),
            })
    return rows


def _sampled_row(model: SteeringModel, ctrl: Controller, dt: float | None, skew: float
                 ) -> dict[str, float | None]:
    r = ctrl.realization()
    if dt is None or np.any(r.D1[0, 1:]) or np.any(r.D2[0, 1:]):
        return dict.fromkeys(SAMPLED_KEYS)
    m = margins(model, ctrl, dt=dt, skew=skew)
    return {k: getattr(m, k.removeprefix("sampled_")) for k in SAMPLED_KEYS}
