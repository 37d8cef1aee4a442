"""Classical position PID (eq. 3), with static torque feedback (eq. 5), and the torque PI.

Gains follow the paper's symbols (Table II): β0…β3 of K_θ(s) = β3 s² + β2 s +
β1 + β0/s on the pinion-angle error e = θp,ref − θp, α1' on the measured
torsion-bar torque, α0, α1 of the torque PI on e_M = M_tb,ref − M_tb.

:func:`choose_negative_alpha1p` is the design rule for a negative α1' where
Table II gives none (Proposition 3.1 with the bound of eq. 6).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sysid import analysis, theory
from sysid.controllers.base import Controller, Realization, quote
from sysid.errors import ParameterError
from sysid.system.loops import close_loop
from sysid.system.model import SteeringModel
from sysid.system.parameters import SteeringParameters

#: W_f time constant of Table IV (a 15 Hz first-order derivative filter), s.
DEFAULT_REFERENCE_FILTER_T = 0.0106
#: How an ECU may run the Euler form (:meth:`ClassicalPosition.euler_matrices`).
EULER_METHODS = ("euler", "euler_updated")


def _finite(name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a number, got {quote(value)}") from None
    if not math.isfinite(v):
        raise ParameterError(f"{name}: expected a finite number, got {quote(value)}")
    return v


def _spec_kwargs(cls, spec: Mapping[str, Any]) -> dict[str, Any]:
    fields = cls.__dataclass_fields__
    unknown = [str(k) for k in spec if k != "type" and k not in fields]
    if unknown:
        raise ParameterError(
            f"{cls.spec_type} spec: unknown keys {quote(unknown)}; expected {sorted(fields)}"
        )
    missing = [k for k, f in fields.items() if k not in spec
               and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ParameterError(f"{cls.spec_type} spec: missing {missing}")
    return {k: v for k, v in spec.items() if k != "type"}


@dataclass(frozen=True, kw_only=True)
class ClassicalPosition(Controller):
    """Classical position controller K_θ(s) = β3 s² + β2 s + β1 + β0/s on e = θp,ref − θp (eq. 3).

    Parameters
    ----------
    beta0 : float
        Integral gain, N·m/(rad·s).
    beta1 : float
        Proportional gain, N·m/rad.
    beta2 : float
        Derivative gain, N·m·s/rad.
    beta3 : float
        Second-derivative (acceleration) gain, N·m·s²/rad.
    omega_filter_hz : float or None
        First-order low-pass on the measured ω_p used by the derivative terms
        (the paper's FFb rig: 15 Hz). None: the ideal controller of the paper,
        acting on exactly known error states.
    reference_derivatives : {"ideal", "filtered"}
        "ideal": θ̇p,ref and θ̈p,ref exactly known (feedforward); "filtered":
        taken through W_f(s) = s/(1 + T s) and W_f², as the H∞ controller gets
        them (a fair comparison of the two designs).
    reference_filter_T : float
        T of W_f, s (Table IV: 0.0106).

    References
    ----------
    Eq. (3); Table II; stability bound eq. (4).

    Examples
    --------
    >>> from sysid.system.presets import EPAS_GAINS
    >>> c = ClassicalPosition.from_gains(EPAS_GAINS)
    >>> c.is_proper
    False
    >>> ClassicalPosition.from_gains(EPAS_GAINS, omega_filter_hz=15.0,
    ...                              reference_derivatives="filtered").is_proper
    True
    """

    spec_type = "classical"

    beta0: float
    beta1: float
    beta2: float
    beta3: float
    omega_filter_hz: float | None = None
    reference_derivatives: str = "ideal"
    reference_filter_T: float = DEFAULT_REFERENCE_FILTER_T

    def __post_init__(self) -> None:
        for name in ("beta0", "beta1", "beta2", "beta3"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        if self.omega_filter_hz is not None:
            f = _finite("omega_filter_hz", self.omega_filter_hz)
            if f <= 0:
                raise ParameterError(f"omega_filter_hz: expected > 0 Hz or None, got {f}")
            object.__setattr__(self, "omega_filter_hz", f)
        if self.reference_derivatives not in ("ideal", "filtered"):
            raise ParameterError(
                "reference_derivatives: expected 'ideal' or 'filtered', got "
                f"{quote(repr(self.reference_derivatives))}"
            )
        T = _finite("reference_filter_T", self.reference_filter_T)
        if T <= 0:
            raise ParameterError(f"reference_filter_T: expected > 0 s, got {T}")
        object.__setattr__(self, "reference_filter_T", T)

    @property
    def alpha1p_value(self) -> float:
        return 0.0

    @classmethod
    def from_gains(cls, gains: Mapping[str, float], **options: Any):
        """Build from a Table II gain dict (extra gains such as α0 are ignored).

        Keyword ``options`` set the other fields and override gains of the dict.
        """
        values = {k: gains[k] for k in cls.__dataclass_fields__ if k in gains}
        return cls(**{**values, **options})

    @property
    def label(self) -> str:
        parts = []
        if self.omega_filter_hz is not None:
            parts.append(f"ω_p filter {self.omega_filter_hz:g} Hz")
        if self.reference_derivatives == "filtered":
            parts.append("ref. derivatives via W_f")
        base = "classical" if type(self) is ClassicalPosition else "static torque feedback"
        return base + (f" ({', '.join(parts)})" if parts else "")

    def realization(self) -> Realization:
        b0, b1, b2, b3 = self.beta0, self.beta1, self.beta2, self.beta3
        names = ["int_e"]
        filt = self.omega_filter_hz is not None
        refilt = self.reference_derivatives == "filtered"
        if filt:
            names.append("omega_p_filt")
        if refilt:
            names += ["ref_filt1", "ref_filt2"]
        n = len(names)
        A = np.zeros((n, n))
        B = np.zeros((n, 4))
        C = np.zeros((1, n))
        D0 = np.zeros((1, 4))
        D1 = np.zeros((1, 4))
        D2 = np.zeros((1, 4))
        # integral of the error
        B[0] = [1.0, -1.0, 0.0, 0.0]
        C[0, 0] = b0
        D0[0, :2] += [b1, -b1]
        # feedback derivatives: -beta2 * omega_p_hat - beta3 * d/dt omega_p_hat
        if filt:
            i = names.index("omega_p_filt")
            wf = 2.0 * np.pi * self.omega_filter_hz
            A[i, i] = -wf
            B[i, 2] = wf
            C[0, i] += -b2 + b3 * wf
            D0[0, 2] += -b3 * wf
        else:
            D0[0, 2] += -b2
            D1[0, 2] += -b3
        # reference derivatives
        if refilt:
            T = self.reference_filter_T
            i1, i2 = names.index("ref_filt1"), names.index("ref_filt2")
            A[i1, i1] = -1.0 / T
            B[i1, 0] = 1.0 / T
            A[i2, i1] = -1.0 / T**2
            A[i2, i2] = -1.0 / T
            B[i2, 0] = 1.0 / T**2
            # r_dot_hat = (r - q1)/T ; r_ddot_hat = (r - q1)/T^2 - q2/T
            D0[0, 0] += b2 / T + b3 / T**2
            C[0, i1] += -b2 / T - b3 / T**2
            C[0, i2] += -b3 / T
        else:
            D1[0, 0] += b2
            D2[0, 0] += b3
        D0[0, 3] += self.alpha1p_value
        return Realization(A, B, C, D0, D1, D2, reference="theta_p_ref", state_names=tuple(names))

    def euler_matrices(self, dt: float = 1e-3, method: str = "euler", *,
                       derivative_inputs: bool = False
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A_d, B_d, C_d, D_d) of the controller as an ECU executes it at step ``dt``.

        Inputs [θp,ref, θp, ωp, M_tb] (with ``derivative_inputs`` the exact θ̇p,ref and
        θ̈p,ref after θp,ref), output M_mot; x[k+1] = A_d x[k] + B_d v[k],
        u[k] = C_d x[k] + D_d v[k].

        ``method``:

        * ``"euler"`` — explicit Euler of :meth:`realization` (Remark 3.1): M_mot[k]
          from the states before their update, x[k+1] = x[k] + dt·ẋ[k];
        * ``"euler_updated"`` — the same Euler updates, but the error integral and
          the low-passed ω_p are updated with the current sample before M_mot[k] is
          formed (``I += dt·e; u = β0·I + ...``); the derivative terms (β2 θ̇p,ref,
          β3 θ̈p,ref, β3 d/dt ω̂p) are the same increments. On the output this is
          ``dt·C_l·ẋ[k]`` more, C_l = [β0, −β2] on the integral and the ω̂p state.

        The two differ by one sample on the β0 and β2 paths (7° of phase at 20 Hz,
        1 kHz): fitting a plant through the wrong one biases J_p and b_p by tens of %.

        Raises
        ------
        ParameterError
            An unknown method, a non-positive ``dt``, or a controller without a
            state-space form (:meth:`improper_message`).

        References
        ----------
        Eq. (3); Remark 3.1 (Euler at h = 1 ms).

        Examples
        --------
        >>> from sysid.system.presets import FFB_GAINS
        >>> c = ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0,
        ...                                  reference_derivatives="filtered")
        >>> A, B, C, D = c.euler_matrices(1e-3)
        >>> A2, B2, C2, D2 = c.euler_matrices(1e-3, "euler_updated")
        >>> round(float(D2[0, 0] - D[0, 0]), 12)    # β0·dt more on the reference (the integral)
        0.015
        """
        from sysid.system.loops import euler

        if method not in EULER_METHODS:
            raise ParameterError(f"method: expected one of {EULER_METHODS}, got {method!r}")
        if not dt > 0 or not math.isfinite(dt):
            raise ParameterError(f"dt: expected a positive sample time in s, got {dt!r}")
        A, B, C, D, _ = self._matrices(derivative_inputs)
        Ad, Bd, Cd, Dd = euler(A, B, C, D, dt)
        if method == "euler_updated" and A.size:
            names = self.realization().state_names
            Cl = np.zeros((1, len(names)))
            Cl[0, names.index("int_e")] = self.beta0
            if "omega_p_filt" in names:
                Cl[0, names.index("omega_p_filt")] = -self.beta2
            Cd = Cd + dt * Cl @ A
            Dd = Dd + dt * Cl @ B
        return Ad, Bd, Cd, Dd

    def improper_message(self, *, derivative_inputs: bool) -> str:
        """Why :meth:`state_space` fails, with every option that fixes it, in one message.

        Examples
        --------
        >>> from sysid.system.presets import EPAS_GAINS
        >>> print(ClassicalPosition.from_gains(EPAS_GAINS).improper_message(
        ...     derivative_inputs=True))   # doctest: +NORMALIZE_WHITESPACE
        classical: the ideal PID (eq. 3) differentiates the measured omega_p (beta3 term) and
        has no state-space form; filter it: ClassicalPosition(..., omega_filter_hz=15.0)
        (a first-order low-pass, Hz; 15 Hz is the paper's FFb rig), then
        .state_space(derivative_inputs=True)
        """
        r = self.realization()
        feedback = bool(np.any(r.D1[0, 1:]))
        reference = not derivative_inputs and bool(np.any(r.D1[0, 0]) or np.any(r.D2[0, 0]))
        cls = type(self).__name__
        filt = "omega_filter_hz=15.0"
        note = "(a first-order low-pass, Hz; 15 Hz is the paper's FFb rig)"
        if feedback and reference:
            what = "the measured omega_p (beta3 term) and the reference theta_p_ref"
            fix = (f"either filter both: {cls}(..., {filt}, reference_derivatives='filtered') "
                   f"{note}, then .state_space(); or filter omega_p and take the exact "
                   f"reference derivatives as inputs: {cls}(..., {filt}), then "
                   ".state_space(derivative_inputs=True)")
        elif feedback:
            what = "the measured omega_p (beta3 term)"
            fix = f"filter it: {cls}(..., {filt}) {note}, then " + (
                ".state_space(derivative_inputs=True)" if derivative_inputs else ".state_space()")
        else:
            what = "the reference theta_p_ref"
            fix = (f"either filter it: {cls}(..., reference_derivatives='filtered') (W_f, "
                   f"T = reference_filter_T s), or take the exact reference derivatives as "
                   f"inputs: .state_space(derivative_inputs=True)")
        return f"{self.name}: the ideal PID (eq. 3) differentiates {what} and has no " \
               f"state-space form; {fix}"

    def K_theta(self, freq_hz: np.ndarray) -> np.ndarray:
        """K_θ(jω) = β3 (jω)² + β2 jω + β1 + β0/(jω) of eq. (3) (ideal, unfiltered)."""
        s = 2j * np.pi * np.asarray(freq_hz, dtype=float)
        return self.beta3 * s**2 + self.beta2 * s + self.beta1 + self.beta0 / s

    def to_spec(self) -> dict[str, Any]:
        return {"type": self.spec_type, **asdict(self)}

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any]):
        return cls(**_spec_kwargs(cls, spec))


@dataclass(frozen=True, kw_only=True)
class StaticTorqueFeedback(ClassicalPosition):
    """Classical position controller plus a static torque feedback α1'·M_tb (eq. 5).

    ``alpha1p`` < 0 is the negative torque feedback of Proposition 3.1; the
    stability bounds are eq. (6).

    Examples
    --------
    >>> from sysid.system.presets import EPAS_GAINS
    >>> StaticTorqueFeedback.from_gains(EPAS_GAINS).alpha1p
    -0.0175
    """

    spec_type = "static_torque_feedback"

    alpha1p: float

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "alpha1p", _finite("alpha1p", self.alpha1p))

    @property
    def alpha1p_value(self) -> float:
        return self.alpha1p


@dataclass(frozen=True, kw_only=True)
class TorquePI(Controller):
    """Torque PI M_mot = (α1 + α0/s)(M_tb,ref − M_tb) (section II-C, from Chugh 2021).

    Tracking is M_tb/M_tb,ref. The paper's gains are negative (Table II): more
    motor torque turns the pinion towards the wheel and lowers M_tb.

    Examples
    --------
    >>> from sysid.system.presets import FFB_GAINS
    >>> TorquePI.from_gains(FFB_GAINS).alpha0
    -15.0
    """

    spec_type = "torque_pi"
    reference = "M_tb_ref"

    alpha0: float
    alpha1: float

    def __post_init__(self) -> None:
        for name in ("alpha0", "alpha1"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))

    @classmethod
    def from_gains(cls, gains: Mapping[str, float]) -> TorquePI:
        return cls(alpha0=gains["alpha0"], alpha1=gains["alpha1"])

    @property
    def label(self) -> str:
        return "torque PI"

    def realization(self) -> Realization:
        return Realization(
            A=np.zeros((1, 1)),
            B=np.array([[1.0, 0.0, 0.0, -1.0]]),
            C=np.array([[self.alpha0]]),
            D0=np.array([[self.alpha1, 0.0, 0.0, -self.alpha1]]),
            D1=np.zeros((1, 4)),
            D2=np.zeros((1, 4)),
            reference="M_tb_ref",
            state_names=("int_e_M",),
        )

    def to_spec(self) -> dict[str, Any]:
        return {"type": self.spec_type, **asdict(self)}

    @classmethod
    def from_spec(cls, spec: Mapping[str, Any]) -> TorquePI:
        return cls(**_spec_kwargs(cls, spec))


# -- the choice of a negative static torque feedback (Proposition 3.1) -----------------------
#: Arm inertias at which :func:`choose_negative_alpha1p` requires a stable loop, kg·m²
#: (free wheel, and the 0.057 kg·m² estimate of the driver's arm used in Fig. 9).
ALPHA1P_CHECK_J_ARM = (0.0, 0.057)


@dataclass(frozen=True)
class Alpha1pChoice:
    """A negative static torque-feedback gain α1' and where it comes from.

    Attributes
    ----------
    value : float
        α1' < 0 (eq. 5).
    source : {"Table II", "Proposition 3.1", "given"}
        Table II of the paper, :func:`choose_negative_alpha1p`, or given by the user.
    interval : (float, float)
        Proposition 3.1's interval (−1/i_mot, 0).
    eq6_min : float
        Lower bound of eq. (6) over the checked arm inertias (NaN unless chosen).
    delta0 : float
        Low-frequency gain Δ0 = 1/(1 + α1' i_mot) of the torque-feedback loop (eq. 7).
    phase_margin_deg, classical_phase_margin_deg : float or None
        Nominal phase margins (loop broken at M_mot) with α1' and with the classical
        controller (None unless chosen).
    J_arm_checked : tuple of float
        Arm inertias at which the loop was required to be stable, kg·m².

    References
    ----------
    Section III-A, Proposition 3.1, eq. (5)–(7).

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> c = Alpha1pChoice.fixed(-0.0175, EPAS, "Table II")
    >>> round(c.delta0, 4), c.sentence("epas").endswith("Table II.")
    (1.7778, True)
    """

    value: float
    source: str
    interval: tuple[float, float]
    eq6_min: float
    delta0: float
    phase_margin_deg: float | None
    classical_phase_margin_deg: float | None
    J_arm_checked: tuple[float, ...] = ALPHA1P_CHECK_J_ARM

    @classmethod
    def fixed(cls, alpha1p: float, params: SteeringParameters, source: str) -> Alpha1pChoice:
        """A choice that was not made by the rule (``source`` "Table II" or "given")."""
        i = params.i_mot
        return cls(alpha1p, source, (-1.0 / i, 0.0), math.nan, 1.0 / (1.0 + alpha1p * i),
                   None, None)

    def sentence(self, system: str) -> str:
        """One sentence stating α1', Δ0 and the reason, for captions and notes."""
        lo, hi = self.interval
        base = (f"{system.upper()} static torque feedback: alpha1' = {self.value:.4g} "
                f"(Delta0 = 1/(1 + alpha1' i_mot) = {self.delta0:.3f}); ")
        if self.source == "Table II":
            return base + "Table II."
        if self.source == "given":
            return base + "given by the user."
        pm = "" if self.phase_margin_deg is None else (
            f"; nominal phase margin {self.phase_margin_deg:.1f} deg against "
            f"{self.classical_phase_margin_deg:.1f} deg classical")
        at = " and ".join(f"{j:g}" for j in self.J_arm_checked)
        return base + (
            "not given in the paper; chosen by Proposition 3.1 as the most negative value "
            f"on a grid of fractions of -1/i_mot inside ({lo:.4g}, {hi:g}) and above eq. (6)'s "
            f"bound {self.eq6_min:.4g} that keeps the nominal phase margin within 10 % of the "
            f"classical one and the loop stable at J_arm = {at} kg m^2" + pm + ".")


def choose_negative_alpha1p(params: SteeringParameters, gains: Mapping[str, float], *,
                            pm_loss: float = 0.10,
                            fractions: Sequence[float] = tuple(np.arange(0.05, 0.951, 0.05)),
                            J_arm: Sequence[float] = ALPHA1P_CHECK_J_ARM,
                            ) -> Alpha1pChoice:
    """Choose a negative static torque-feedback gain α1' by Proposition 3.1 and eq. (6).

    Proposition 3.1: α1' ∈ (−1/i_mot, 0) improves tracking without compromising the
    nominal phase margin; eq. (6) bounds α1' from below. Candidates are
    α1' = −k/i_mot for k in ``fractions``, in increasing k; kept, as long as each
    next one is, are those above eq. (6)'s bound whose loop is stable at every
    ``J_arm`` and whose nominal phase margin (plant input) is at least
    (1 − ``pm_loss``) times the classical one. The most negative kept (the largest
    low-frequency gain Δ0 = 1/(1 + α1' i_mot)) is returned, rounded to 4 decimals.

    Parameters
    ----------
    params : SteeringParameters
    gains : mapping
        β0…β3 (Table II layout).
    pm_loss : float
        Allowed relative loss of nominal phase margin.
    fractions : sequence of float
        Candidate fractions k of −1/i_mot, in (0, 1).
    J_arm : sequence of float
        Arm inertias at which the loop must be stable, kg·m².

    Returns
    -------
    Alpha1pChoice

    Raises
    ------
    ParameterError
        If no candidate qualifies.

    References
    ----------
    Section III-A, Proposition 3.1, eq. (6)–(8).

    Examples
    --------
    >>> from sysid.system.presets import FFB, FFB_GAINS
    >>> round(choose_negative_alpha1p(FFB, FFB_GAINS).value, 4)
    -0.05
    """
    i = params.i_mot
    J_checked = tuple(float(j) for j in J_arm)
    model0 = SteeringModel(params)
    classical = ClassicalPosition.from_gains(gains)
    pm0 = analysis.margins(model0, classical).phase_margin_deg
    eq6 = min(theory.static_feedback_bounds(params, {**gains, "alpha1p": 0.0}, J_arm=j)
              .alpha1p_min for j in J_checked)
    best = None
    for k in sorted(float(x) for x in fractions):
        a = -k / i
        if not a > eq6:
            break
        ctrl = StaticTorqueFeedback.from_gains(gains, alpha1p=a)
        if not all(close_loop(SteeringModel(params, J_arm=j), ctrl).is_stable()
                   for j in J_checked):
            break
        pm = analysis.margins(model0, ctrl).phase_margin_deg
        if pm0 is not None and (pm is None or pm < (1.0 - pm_loss) * pm0):
            break
        best = (a, pm)
    if best is None:
        raise ParameterError(
            "alpha1p: no negative static torque feedback in (-1/i_mot, 0) keeps the phase "
            "margin and stability; give one explicitly")
    a, pm = round(best[0], 4), best[1]
    return Alpha1pChoice(a, "Proposition 3.1", (-1.0 / i, 0.0), eq6, 1.0 / (1.0 + a * i), pm,
                         pm0, J_checked)
