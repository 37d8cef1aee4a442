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
from typing import Any

import numpy as np
import pandas as pd

from sysid.controllers.base import Controller
from sysid.errors import ParameterError
from sysid.frozen import read_only
from sysid.system.loops import ClosedLoop, close_loop, loop_gain_from_responses
from sysid.system.loops import plant_input_loop_gain as plant_input_loop_gain  # its home
from sysid.system.model import SteeringModel
from sysid.system.parameters import SteeringParameters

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
    """

    phase_margin_deg: float | None
    gain_margin_db: float | None
    gain_crossover_hz: float | None
    phase_crossover_hz: float | None

    def summary(self) -> dict[str, float | None]:
        return asdict(self)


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


def margins(model: SteeringModel, controller: Controller) -> Margins:
    """Phase and gain margins of the loop broken at the plant input M_mot.

    Crossings are bracketed on :data:`MARGIN_GRID_HZ` and solved to rounding
    (:func:`margins_batch`, shared with the sampled plants of :mod:`sysid.robustness`).

    Examples
    --------
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> from sysid.controllers import ClassicalPosition
    >>> m = margins(SteeringModel(EPAS), ClassicalPosition.from_gains(EPAS_GAINS))
    >>> m.phase_margin_deg > 0
    True
    """
    f = MARGIN_GRID_HZ
    out = margins_batch(lambda q, fq: plant_input_loop_gain(model, controller, fq),
                        plant_input_loop_gain(model, controller, f)[None, :], f)
    vals = [float(out[k][0]) for k in ("phase_margin_deg", "gain_margin_db",
                                        "gain_crossover_hz", "phase_crossover_hz")]
    return Margins(*(None if math.isnan(v) else v for v in vals))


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


def compare(
    params: SteeringParameters, controllers: Mapping[str, Controller], J_arm: Sequence[float],
) -> list[dict[str, Any]]:
    """Cut-off, peak and margins per controller and J_arm (the rows of ``sysid compare``)."""
    rows = []
    for name, ctrl in controllers.items():
        for j in J_arm:
            model = SteeringModel(params, J_arm=float(j))
            cl = close_loop(model, ctrl)
            stable = cl.is_stable()
            met = _closed_loop_metrics(cl, ctrl)
            mar = margins(model, ctrl)
            rows.append({
                "controller": name, "label": ctrl.label, "J_arm": float(j),
                "cutoff_hz": met.cutoff_hz if stable else math.nan,
                "peak_db": met.peak_db if stable else math.nan,
                "phase_margin_deg": mar.phase_margin_deg, "gain_margin_db": mar.gain_margin_db,
                "stable": stable,
            })
    return rows
