"""H∞ weighting functions of the paper (section III-B, Appendix C, Table IV).

:class:`HinfWeights` holds the parameters of

* ``W_f(s)  = s / (1 + T_f s)`` (reference derivative filter, 15 Hz),
* ``W_zd(s) = w_zd (1 + T_zd s) / (1 + T_pd s)`` on ω_s,
* ``W_z1(s) = w_z1 (1 + T_z1 s)² / (1 + T_p1 s)²`` on e_θ,
* ``W_z2(s) = −w_z2 (1 + T_z2 s) / (1 + T_p2 s)`` on M_tb + d_2,
* ``W_zu(s) = w_zu (1 + T_zu s) / (1 + T_pu s)`` on M_mot,
* ``W_d1(s) = w_d1 s / (1 + T_d1 s)``, ``W_d2(s) = w_d2 s / (1 + T_d2 s)`` (sensor noise).

``EPAS_WEIGHTS`` and ``FFB_WEIGHTS`` are Table IV as printed.
:func:`weights_from_classical` is the paper's own procedure: targets from the
classical closed-loop responses of eq. (17), weights = inverse targets.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from sysid.errors import FitError, ParameterError
from sysid.system.parameters import SteeringParameters
from sysid.system.presets import EPAS_WEIGHT_VALUES, FFB_WEIGHT_VALUES, check_system

_TIME_FIELDS = ("T_f", "T_zd", "T_pd", "T_z1", "T_p1", "T_z2", "T_p2", "T_zu", "T_pu",
                "T_d1", "T_d2")
_GAIN_FIELDS = ("w_zd", "w_z1", "w_z2", "w_zu", "w_d1", "w_d2")


@dataclass(frozen=True)
class HinfWeights:
    """Parameters of the H∞ weighting functions, Appendix C (time constants in s).

    Parameters
    ----------
    T_f, T_zd, T_pd, T_z1, T_p1, T_z2, T_p2, T_zu, T_pu, T_d1, T_d2 : float
        Time constants, s (all > 0).
    w_zd : float
        Gain of W_zd, 1/s (weights ω_s in rad/s, so z_d is in rad).
    w_z1 : float
        Gain of W_z1 (on e_θ, rad).
    w_z2, w_zu : float
        Gains of W_z2 and W_zu, rad/(N·m).
    w_d1, w_d2 : float
        Gains of the noise filters W_d1 (θ_p, rad) and W_d2 (M_tb, N·m).
    name : str
        Label used in reports and the CLI (``"paper"``, ``"classical"`` …).
    w_int : float, default 0
        Optional design weight on ∫e (an extra output z_i = w_int·∫e, rad·s); 0 in the
        paper. Not a regularization: it demands integral action (see
        docs/hinf-reproduction.md).

    References
    ----------
    Chugh et al., section III-B and Appendix C, Table IV.

    Examples
    --------
    >>> w = EPAS_WEIGHTS.scaled(w_z1=5.0)
    >>> round(w.w_z1 / EPAS_WEIGHTS.w_z1, 6)
    5.0
    """

    T_f: float
    T_zd: float
    T_pd: float
    T_z1: float
    T_p1: float
    T_z2: float
    T_p2: float
    T_zu: float
    T_pu: float
    T_d1: float
    T_d2: float
    w_zd: float
    w_z1: float
    w_z2: float
    w_zu: float
    w_d1: float
    w_d2: float
    name: str = "custom"
    w_int: float = 0.0

    def __post_init__(self) -> None:
        for key in _TIME_FIELDS + _GAIN_FIELDS:
            value = getattr(self, key)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ParameterError(f"{key}: expected a number, got {value!r}") from None
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(f"{key}: expected a finite value > 0, got {value!r}")
            object.__setattr__(self, key, value)
        w_int = float(self.w_int)
        if not math.isfinite(w_int) or w_int < 0:
            raise ParameterError(f"w_int: expected a finite value >= 0, got {self.w_int!r}")
        object.__setattr__(self, "w_int", w_int)

    # -- construction ------------------------------------------------------------------------
    def replace(self, **changes: Any) -> HinfWeights:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def scaled(self, name: str | None = None, **factors: float) -> HinfWeights:
        """A copy with the named gains multiplied, e.g. ``scaled(w_z1=5, w_z2=0.3)``."""
        changes: dict[str, Any] = {}
        for key, factor in factors.items():
            if key not in _GAIN_FIELDS + _TIME_FIELDS + ("w_int",):
                raise ParameterError(f"{key}: not a weight parameter")
            changes[key] = getattr(self, key) * float(factor)
        if name is not None:
            changes["name"] = name
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """JSON-safe mapping of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, name: str | None = None) -> HinfWeights:
        """Build from a mapping with every field (extra keys are an error)."""
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - fields
        if unknown:
            raise ParameterError(f"weights: unknown keys {sorted(unknown)}")
        missing = set(_TIME_FIELDS + _GAIN_FIELDS) - set(data)
        if missing:
            raise ParameterError(f"weights: missing keys {sorted(missing)}")
        kwargs = dict(data)
        if name is not None:
            kwargs["name"] = name
        return cls(**kwargs)

    # -- transfer functions ------------------------------------------------------------------
    def tf(self, which: str):
        """The named weight as a ``control.TransferFunction``.

        ``which`` is one of ``"W_f", "W_zd", "W_z1", "W_z2", "W_zu", "W_d1", "W_d2"``.
        """
        import control

        num, den = self.coefficients(which)
        return control.tf(num, den)

    def coefficients(self, which: str) -> tuple[list[float], list[float]]:
        """(numerator, denominator) polynomial coefficients of a weight, highest power first."""
        if which == "W_f":
            return [1.0, 0.0], [self.T_f, 1.0]
        if which == "W_zd":
            return [self.w_zd * self.T_zd, self.w_zd], [self.T_pd, 1.0]
        if which == "W_z1":
            n = np.polymul([self.T_z1, 1.0], [self.T_z1, 1.0]) * self.w_z1
            d = np.polymul([self.T_p1, 1.0], [self.T_p1, 1.0])
            return list(n), list(d)
        if which == "W_z2":
            return [-self.w_z2 * self.T_z2, -self.w_z2], [self.T_p2, 1.0]
        if which == "W_zu":
            return [self.w_zu * self.T_zu, self.w_zu], [self.T_pu, 1.0]
        if which == "W_d1":
            return [self.w_d1, 0.0], [self.T_d1, 1.0]
        if which == "W_d2":
            return [self.w_d2, 0.0], [self.T_d2, 1.0]
        raise ParameterError(f"weight: unknown name {which!r}")

    def response(self, which: str, freq_hz: np.ndarray) -> np.ndarray:
        """Complex response of a weight on a frequency grid (Hz)."""
        num, den = self.coefficients(which)
        s = 2j * np.pi * np.asarray(freq_hz, dtype=float)
        return np.polyval(num, s) / np.polyval(den, s)


#: Table IV, EPAS column, as printed.
EPAS_WEIGHTS = HinfWeights(**EPAS_WEIGHT_VALUES, name="paper")
#: Table IV, FFb column, as printed.
FFB_WEIGHTS = HinfWeights(**FFB_WEIGHT_VALUES, name="paper")

#: Tuned sets (documented in docs/hinf-reproduction.md): gains of Table IV rescaled, and an
#: integral-action weight w_int (0 in the paper).
TUNED_FACTORS: Mapping[str, Mapping[str, float]] = {
    "epas": {"w_z1": 5.0, "w_z2": 0.3},
    "ffb": {"w_z1": 2.0},
}
TUNED_W_INT: Mapping[str, float] = {"epas": 100.0, "ffb": 0.0}


def paper_weights(system: str) -> HinfWeights:
    """Table IV weights of ``"epas"`` or ``"ffb"``."""
    return {"epas": EPAS_WEIGHTS, "ffb": FFB_WEIGHTS}[check_system(system)]


def tuned_weights(system: str) -> HinfWeights:
    """The documented tuned set: Table IV with the gains of :data:`TUNED_FACTORS` rescaled."""
    key = check_system(system)
    return paper_weights(key).scaled(name="tuned", **TUNED_FACTORS[key]).replace(
        w_int=TUNED_W_INT[key])


# ---------------------------------------------------------------------------------------------
# weights from the classical design (the paper's procedure, section III-B, eq. 17)
# ---------------------------------------------------------------------------------------------
def classical_targets(params: SteeringParameters, gains: Mapping[str, float],
                      freq_hz: np.ndarray, *, J_arm: float = 0.0) -> dict[str, np.ndarray]:
    """Closed-loop responses of eq. (17) to θ_p,ref under the classical law (eq. 3).

    Returns the complex responses of ω_s, e_θ, M_tb and M_mot per unit θ_p,ref, for the
    classical controller (``"classical"``, Δ = 1) and the static torque feedback
    (``"torque"``, eq. 5 with α1'). The ideal PID of eq. (3) with the torque feedback is
    u = K_θ θp,ref + H_θ θp + H_ω ωp + α1' M_tb with K_θ = β3 s² + β2 s + β1 + β0/s,
    H_θ = −(β1 + β0/s), H_ω = −(β2 + β3 s); with the loop gain at the plant input
    L = −(H_θ G23 + H_ω G33 + α1' G43) (:func:`sysid.system.loops.loop_gain_from_responses`)
    the motor torque is M_mot/θp,ref = K_θ/(1 + L), every other output G_j3 times that, and
    e_θ = 1 − θp/θp,ref = (1 − α1' G43)/(1 + L).
    """
    from sysid.system.loops import loop_gain_from_responses
    from sysid.system.model import SteeringModel

    f = np.asarray(freq_hz, dtype=float)
    s = 2j * np.pi * f
    G = SteeringModel(params, J_arm=J_arm).response_matrix(f)
    G13, G23, G33, G43 = G[0, 2], G[1, 2], G[2, 2], G[3, 2]
    K_theta = gains["beta3"] * s**2 + gains["beta2"] * s + gains["beta1"] + gains["beta0"] / s
    H_theta = -(gains["beta1"] + gains["beta0"] / s)
    H_omega = -(gains["beta2"] + gains["beta3"] * s)
    out: dict[str, np.ndarray] = {}
    for label, a1p in (("classical", 0.0), ("torque", float(gains.get("alpha1p", 0.0)))):
        d = 1.0 + loop_gain_from_responses([H_theta, H_omega, a1p], (G23, G33, G43))
        M_mot = K_theta / d
        out[f"{label}:omega_s"] = G13 * M_mot
        out[f"{label}:e"] = (1.0 - a1p * G43) / d
        out[f"{label}:M_tb"] = G43 * M_mot
        out[f"{label}:M_mot"] = M_mot
    return out


def fit_target(mag: np.ndarray, freq_hz: np.ndarray, order: int, *, cutoff_hz: float = 25.0,
               corner_min_hz: float | None = None) -> tuple[float, float]:
    """Fit the biproper target k·((1 + T_p s)/(1 + T_c s))^order to a magnitude response.

    T_c = 1/(2π·cutoff_hz) is fixed (the paper's 25 Hz target cut-off); (k, T_p) minimize the
    log-magnitude error over the grid. Where the response is ∝ s^order over the whole band,
    only k·T_p^order is determined; T_p is then bounded by the lowest corner
    ``corner_min_hz`` (default: the lowest grid frequency), T_p ≤ 1/(2π·corner_min_hz).

    Returns
    -------
    (k, T_p)
        The target's DC gain and its low-frequency time constant, s.

    Examples
    --------
    >>> f = np.geomspace(0.05, 20, 100)
    >>> s = 2j * np.pi * f
    >>> h = np.abs(0.2 * ((1 + 0.5 * s) / (1 + s / (2 * np.pi * 25))) ** 2)
    >>> k, T_p = fit_target(h, f, 2)
    >>> round(k, 6), round(T_p, 6)
    (0.2, 0.5)
    """
    from scipy.optimize import least_squares

    f = np.asarray(freq_hz, dtype=float)
    mag = np.asarray(mag, dtype=float)
    if mag.shape != f.shape or not np.all(np.isfinite(mag)) or np.any(mag <= 0):
        raise FitError("fit_target: expected finite magnitudes > 0 on the grid")
    s = 2j * np.pi * f
    T_c = 1.0 / (2 * np.pi * cutoff_hz)
    T_max = 1.0 / (2 * np.pi * (f[0] if corner_min_hz is None else corner_min_hz))
    T_min = T_c * 1.0001
    logmag = np.log(mag)

    def model(p: np.ndarray) -> np.ndarray:
        logk, T_p = p
        return logk + order * (np.log(np.abs(1 + T_p * s)) - np.log(np.abs(1 + T_c * s)))

    best = None
    for T0 in np.geomspace(T_min * 2, T_max, 6):
        x0 = np.array([float(np.mean(logmag - model(np.array([0.0, T0])))), T0])
        sol = least_squares(lambda p: model(p) - logmag, x0,
                            bounds=([-np.inf, T_min], [np.inf, T_max]), x_scale=[1.0, T0])
        if best is None or sol.cost < best.cost:
            best = sol
    return float(np.exp(best.x[0])), float(best.x[1])


#: Orders of the paper's targets (Appendix C): W_zd, W_z2, W_zu first order, W_z1 second.
_TARGETS = {"omega_s": ("w_zd", "T_zd", "T_pd", 1), "e": ("w_z1", "T_z1", "T_p1", 2),
            "M_tb": ("w_z2", "T_z2", "T_p2", 1), "M_mot": ("w_zu", "T_zu", "T_pu", 1)}


def weights_from_classical(params: SteeringParameters, gains: Mapping[str, float], *,
                           cutoff_hz: float = 25.0, template: HinfWeights | None = None,
                           name: str = "classical",
                           band_hz: tuple[float, float] = (0.1, 10.0)) -> HinfWeights:
    """Weights fitted to a plant's classical closed-loop responses (paper, section III-B).

    The targets are the closed-loop responses of eq. (17) to θ_p,ref under the classical
    law (eq. 3, Δ = 1) and the static torque feedback (eq. 5): per channel the envelope
    (the larger magnitude) of the two is fitted over ``band_hz`` by a biproper target of
    the paper's order, k·((1 + T_p s)/(1 + T_c s))^n with n = 1 (ω_s, M_tb, M_mot) or
    2 (e_θ) and the target cut-off T_c = 1/(2π·cutoff_hz) (:func:`fit_target`). Each
    weight is the inverse target: w = 1/k, its zero time constant T_c, its pole T_p — so
    the classical design weighted by them is ≈ 1 in the band.

    Parameters
    ----------
    params : SteeringParameters
        The (fitted) plant.
    gains : mapping
        ``beta0..beta3`` and ``alpha1p`` (Table II layout).
    cutoff_hz : float, default 25
        Cut-off of the targets.
    template : HinfWeights, optional
        Supplies W_f, W_d1, W_d2 (noise filters are measured, not designed); default Table
        IV of the system whose gear ratio is nearer.
    name : str
        Name of the weight set.
    band_hz : (float, float), default (0.1, 10)
        Fit band ("the relevant frequency range"); its lower edge bounds T_p.

    Returns
    -------
    HinfWeights

    Raises
    ------
    FitError
        If a target cannot be fitted (non-finite response).

    References
    ----------
    Chugh et al., eq. (17), Fig. 5 and Appendix C.
    """
    if template is None:
        template = EPAS_WEIGHTS if params.i_mot > 10 else FFB_WEIGHTS
    f = np.geomspace(band_hz[0], band_hz[1], 120)
    tg = classical_targets(params, gains, f)
    out: dict[str, float] = {}
    for channel, (wg, tz, tp, order) in _TARGETS.items():
        h = np.maximum(np.abs(tg[f"classical:{channel}"]), np.abs(tg[f"torque:{channel}"]))
        if not np.all(np.isfinite(h)) or np.any(h <= 0):
            raise FitError(f"weights_from_classical: target {channel} is not finite")
        k, T_p = fit_target(h, f, order, cutoff_hz=cutoff_hz)
        out[wg] = 1.0 / k
        out[tz] = 1.0 / (2 * np.pi * cutoff_hz)
        out[tp] = T_p
    return template.replace(name=name, w_int=0.0, **out)
