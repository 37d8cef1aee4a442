"""The paper's H∞ position controller with torque feedback, end to end (section III-B).

:func:`synthesize_hinf`: generalized plant (eq. 16, regularized for synthesis) → K0 of
order 13 with every closed-loop *and controller* eigenvalue in the disc |1 + hλ| ≤ 1 →
balanced residualization (DC matched) to ``order`` states → the implementable controller
on [θp,ref, θp, ωp, M_tb] (integrator and W_f inside) → explicit Euler at h. Every
candidate is verified: γ achieved on the unregularized plant (SLICOT ab13dd), the disc
on the full, reduced and discrete controllers (the integrator exactly at 0 excepted),
closed-loop stability of the full and reduced loops over a J_arm grid to 10 kg·m² and
its p → 0 limit, and the discrete loop against the ZOH plant at h.

The disc is imposed exactly: the problem is solved after λ = μ/(1 − hμ/2), which maps the
disc onto the left half plane (see :mod:`sysid.controllers.riccati`). The closed loop is
then in the disc by construction; the controller's own eigenvalues are not (the optimal
controller of eq. 16 is unstable for FFb), so γ is backed off along a fixed ladder
γ = f·γ*_disc until K0 and the reduced controller satisfy every check.

Where no balanced reduction holds the whole J_arm range (FFb at 5 states; EPAS over
[0, 10] kg·m²), the 5-state K0 is designed directly by the structured fixed-order engine
(:mod:`sysid.controllers.structured`) from those reductions, and verified the same way.

With ``design_plants`` (e.g. plants drawn from a fit's uncertainty) one 5-state K0 is
designed for the nominal plant and all of them: the Riccati ladder and the reductions
(nominal plant only) provide the starts, the structured design minimizes the largest
‖F_l(P0_i, K0)‖∞ over the plants, and every check above is repeated on every plant.
A previous result (``start``) warm-starts that design, for adaptive rounds that add
plants one batch at a time.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.controllers.augmentation import Regularization, generalized_plant
from sysid.controllers.hinf import HinfResult, hinfsyn
from sysid.controllers.lft import Disc, closed_loop_check, hinf_norm
from sysid.controllers.reduction import implementable, reduce
from sysid.controllers.weights import HinfWeights
from sysid.errors import InfeasibleError, ParameterError, SysidError
from sysid.frozen import freeze_fields, read_only
from sysid.options import with_overrides
from sysid.system.loops import closed_loop_p, euler, sampled_loop, zoh_plant
from sysid.system.parameters import SteeringParameters

log = logging.getLogger(__name__)

#: γ back-off ladder (multiples of γ* with the disc).
GAMMA_LADDER = (1.0, 1.02, 1.05, 1.1, 1.2, 1.35, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0, 5.0, 7.0, 10.0)
#: Options of the structured fixed-order design used by :func:`synthesize_hinf` unless given:
#: at J_arm = 0 and 0.057 kg·m² the tracking peak max |θp/θp,ref| is held to 3 dB and the
#: input sensitivity max |1/(1 + L)| of the loop broken at M_mot to 2 (6 dB: gain margin
#: ≥ 6 dB up / 3.5 dB down, phase margin ≥ 29°), and every loop with J_arm ≤ 1 kg·m² decays
#: at ≥ 0.3 rad/s (real integral action): without each, the designs lacked what it holds
#: (measured: docs/hinf-reproduction.md).
STRUCTURED_DEFAULTS = {"tracking_peak": 10 ** (3 / 20), "sensitivity_peak": 2.0,
                       "decay_rate": 0.3, "decay_J_max": 1.0}
#: J_arm grid of the robust-stability check during synthesis (kg·m²), plus p → 0.
J_ARM_CHECK = (0.0, 0.01, 0.03, 0.057, 0.1, 0.3, 1.0, 3.0, 10.0)


@dataclass(frozen=True)
class HinfSynthesis:
    """Result of :func:`synthesize_hinf` (all fields verified before it is returned).

    Attributes
    ----------
    controller : StateSpaceController
        Reduced implementable controller (order + 2 states), continuous.
    controller_full : StateSpaceController
        Full-order implementable controller (13 + 2 states).
    discrete : tuple of ndarray
        (A_d, B_d, C_d, D_d) = Euler of ``controller`` at ``h``.
    K0, K0_reduced : control.StateSpace
        The H∞ controller on ν and its reduction.
    gamma_star : float
        γ* with the disc (bisection).
    gamma_design, gamma_achieved : float
        Design γ (= factor·γ*), and ‖F_l(P, K0)‖∞ on the plant without regularization.
        For a structured design (``info["design"] == "structured"``) both are the exact
        norm of the implemented 5-state K0 on the plant without regularization (the
        full-order controller's is ``info["gamma_full_order"]``). With design plants
        (``info["design_plants"]`` > 0) the largest of those norms over the nominal and
        the design plants (each in ``info["gamma_per_plant"]``, the nominal first).
    gamma_achieved_reduced : float
        Same for the reduced K0.
    gamma_factor : float
    reduction_error, reduction_error_hz : float
        ‖G_c − G_c^a‖∞ of θp/θp,ref at J_arm = 0.03 kg·m² and its frequency (Hz), against
        the full-order controller (for a structured design: the one its start came from).
    h : float
    weights : HinfWeights
    eigenvalues : dict
        ``"K0"``, ``"K0_reduced"``, ``"closed_loop"`` (J_arm = 0, full), ``"discrete"``.
    stable_up_to : dict
        Largest J_arm (of the check grid; inf = including p → 0) with stable loops,
        ``"full"`` and ``"reduced"``. This, ``eigenvalues`` and ``reduction_error`` are of
        the nominal plant; with design plants the reduced loop has passed the same checks
        on each of them (``info["zoh_spectral_radius"]`` is then the largest over the
        plants).
    hinf : HinfResult
        The engine result at γ design.
    solve_time_s : float
    diagnostics : SynthesisDiagnostics
        What the synthesis recorded (also as the read-only mapping :attr:`info`).
    """

    controller: Any
    controller_full: Any
    discrete: tuple
    K0: Any
    K0_reduced: Any
    gamma_star: float
    gamma_design: float
    gamma_achieved: float
    gamma_achieved_reduced: float
    gamma_factor: float
    reduction_error: float
    reduction_error_hz: float
    h: float
    weights: HinfWeights
    eigenvalues: dict
    stable_up_to: dict
    hinf: HinfResult
    solve_time_s: float
    diagnostics: SynthesisDiagnostics

    def __post_init__(self) -> None:
        freeze_fields(self, ("discrete", "eigenvalues", "stable_up_to"))

    @property
    def info(self) -> Mapping[str, Any]:
        """:attr:`diagnostics` as a read-only mapping of its fields."""
        d = self.diagnostics
        return read_only({f.name: getattr(d, f.name) for f in dataclasses.fields(d)})

    @property
    def order(self) -> int:
        return int(self.K0_reduced.nstates)

    @property
    def order_full(self) -> int:
        return int(self.K0.nstates)

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary."""
        return {
            "weights": self.weights.name, "h": self.h, "order": self.order,
            "order_full": self.order_full, "gamma_star": self.gamma_star,
            "gamma_design": self.gamma_design, "gamma_achieved": self.gamma_achieved,
            "gamma_achieved_reduced": self.gamma_achieved_reduced,
            "gamma_factor": self.gamma_factor, "reduction_error": self.reduction_error,
            "reduction_error_hz": self.reduction_error_hz,
            # null: stable over the whole J_arm range checked, J_arm -> infinity included
            "stable_up_to": {k: (None if v == float("inf") else v)
                             for k, v in self.stable_up_to.items()},
            "solve_time_s": self.solve_time_s,
            "design": self.info.get("design", "reduction"),
            "reduction_method": self.info.get("reduction_method"),
            "engine": self.hinf.info.get("engine"),
            "controller_max_disc_distance": float(np.max(
                Disc(self.h).distance(self.eigenvalues["K0"]))),
            "design_plants": int(self.info.get("design_plants", 0)),
            "gamma_per_plant": [float(g) for g in self.info.get("gamma_per_plant",
                                                                (self.gamma_achieved_reduced,))],
        }


def _in_disc(eigs: np.ndarray, h: float, *, allow_zero: int = 0, tol: float = 1e-9) -> bool:
    d = Disc(h).distance(eigs)
    if allow_zero:
        idx = np.argsort(np.abs(eigs))[:allow_zero]
        mask = np.ones(eigs.size, bool)
        mask[idx] = np.abs(eigs[idx]) > 1e-9  # exactly zero ones are allowed
        d = d[mask]
    return bool(np.all(d <= tol))


def reduction_error(params: SteeringParameters, full: tuple, reduced: tuple, *,
                    J_arm: float = 0.03) -> tuple[float, float]:
    """‖G_c − G_c^a‖∞ of θp/θp,ref at ``J_arm`` and its frequency in Hz (ab13dd).

    G_c and G_c^a are the tracking loops (:meth:`ParametrizedLoop.tracking_matrices` of
    :func:`sysid.system.loops.closed_loop_p`, eq. 19) of the full-order and the reduced
    implementable controllers (Remark 3.1: 0.0454 at 9.82 Hz for EPAS, 0.0807 at 2.86 Hz
    for FFb, J_arm = 0.03 kg·m²). inf (and NaN Hz) if either loop is unstable.
    """
    p = 1.0 / (params.J_s + J_arm)
    A1, B1, C1, _ = closed_loop_p(params, full, p).tracking_matrices()
    A2, B2, C2, _ = closed_loop_p(params, reduced, p).tracking_matrices()
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [np.zeros((n2, n1)), A2]])
    B = np.vstack([B1, B2])
    C = np.hstack([C1, -C2])
    if max(np.linalg.eigvals(A).real) >= 0:
        return float("inf"), float("nan")
    g, w = hinf_norm(A, B, C, np.zeros((1, 1)))
    return g, w / (2 * np.pi)


def _zoh_check(params: SteeringParameters, disc: tuple, h: float) -> float:
    """Spectral radius of the loop: ZOH plant at h with the discrete (Euler) controller."""
    return sampled_loop(zoh_plant(params, h), disc).spectral_radius()


@dataclass(frozen=True)
class SynthesisOptions:
    """Options of :func:`synthesize_hinf` (each also accepted as a keyword argument).

    Attributes
    ----------
    h : float, default 1e-3
        Euler step of the disc |1 + hλ| ≤ 1 and of the discrete form, s.
    order : int, default 5
        Order of the reduced K0.
    regularization : Regularization, optional
        Synthesis-only regularization (default :class:`Regularization()`).
    gamma_ladder : tuple of float, default :data:`GAMMA_LADDER`
        Back-off factors tried in order.
    J_arm_check : tuple of float, default :data:`J_ARM_CHECK`
        Robust-stability grid (kg·m²); p → 0 is always added.
    require_robust : bool, default False
        If True, raise unless the full and reduced loops are stable on the whole grid and
        its limit. If False, the first factor that holds the whole grid is taken, else the
        one that holds the largest range (reported in ``stable_up_to``).
    max_reduction_error : float, default 0.25
        Largest accepted ‖G_c − G_c^a‖∞ (tracking at J_arm = 0.03) of the reduction.
    reductions : tuple of str, default ("residualization", "truncation")
        Reduction methods tried in order for each γ: balanced ``"residualization"``
        (DC matched, the paper's) then ``"truncation"``.
    structured : {"auto", "never", "always"}, default "auto"
        Fixed-order design of K0 (:func:`sysid.controllers.structured.structured_hinf`):
        ``"auto"`` runs it when no reduction of the ladder holds the whole J_arm grid (or
        when ``design_plants`` or a start is given), starting from the balanced
        reductions of the full-order controllers; ``"always"`` also when one does (the
        better verified γ wins). Its result passes the same checks; the reduction error is
        reported against the full-order controller it started from but not bounded by
        ``max_reduction_error`` (it is a design, not an approximation).
    structured_options : mapping, optional
        Keyword arguments of ``structured_hinf`` (default :data:`STRUCTURED_DEFAULTS`),
        plus ``max_starts`` (default 3); read-only.
    name : str, default "hinf"
        Name of the returned controllers.
    design_plants : tuple of SteeringParameters, default ()
        Further plants the controller must hold on besides ``params`` (``plants`` of
        ``structured_hinf``). The Riccati ladder and its reductions design for ``params``
        only, so with design plants the result is always the structured design: γ design =
        γ achieved = the largest exact ‖F_l(P0_i, K0)‖∞ over ``params`` and the design
        plants, and every check (disc, stability of the reduced loop on the J_arm grid and
        p → 0, eq. 16 loop, ZOH/Euler loop) is made on every plant. No fallback to a
        candidate that is not robust.

    Raises
    ------
    ParameterError
        ``structured`` unknown, or a design plant that is not a SteeringParameters.
    """

    h: float = 1e-3
    order: int = 5
    regularization: Regularization | None = None
    gamma_ladder: tuple[float, ...] = GAMMA_LADDER
    J_arm_check: tuple[float, ...] = J_ARM_CHECK
    require_robust: bool = False
    max_reduction_error: float = 0.25
    reductions: tuple[str, ...] = ("residualization", "truncation")
    structured: str = "auto"
    structured_options: Mapping[str, Any] | None = None
    name: str = "hinf"
    design_plants: tuple[SteeringParameters, ...] = ()

    def __post_init__(self) -> None:
        if self.structured not in ("auto", "never", "always"):
            raise ParameterError(
                f"structured: expected 'auto', 'never' or 'always', got {self.structured!r}")
        for name in ("gamma_ladder", "J_arm_check", "reductions", "design_plants"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        for i, pl in enumerate(self.design_plants):
            if not isinstance(pl, SteeringParameters):
                raise ParameterError(f"design_plants[{i}]: expected SteeringParameters, got "
                                     f"{type(pl).__name__}")
        if self.structured_options is not None:
            object.__setattr__(self, "structured_options",
                               read_only(dict(self.structured_options)))


@dataclass(frozen=True)
class SynthesisDiagnostics:
    """What :func:`synthesize_hinf` recorded about its result (read-only).

    Attributes
    ----------
    failures : tuple of str
        Why each candidate before the result was rejected.
    zoh_spectral_radius : float
        Of the discrete loop with the ZOH plant (with design plants the largest over them).
    reduction_method : str
        ``"residualization"``, ``"truncation"`` or ``"structured"``.
    design : str
        ``"reduction"`` or ``"structured"``.
    gamma_full_order : float
        γ achieved of the full-order K0 of the result's ladder step.
    structured : mapping
        Of a structured design: ``start``, ``gamma``, ``peak_hz``, ``iterations``,
        ``solve_time_s``, ``status``, ``n_plants``, ``gamma_per_plant``; else empty.
    full_order_in_disc : bool
        Every eigenvalue of that full-order K0 is in the disc.
    regularization : str
    design_plants : int
        Number of design plants besides the nominal one.
    gamma_per_plant, zoh_per_plant : tuple of float
        γ achieved of the reduced K0 and the ZOH spectral radius per plant, nominal first.
    """

    failures: tuple[str, ...]
    zoh_spectral_radius: float
    reduction_method: str
    design: str
    gamma_full_order: float
    structured: Mapping[str, Any]
    full_order_in_disc: bool
    regularization: str
    design_plants: int
    gamma_per_plant: tuple[float, ...]
    zoh_per_plant: tuple[float, ...]

    def __post_init__(self) -> None:
        freeze_fields(self, ("failures", "structured", "gamma_per_plant", "zoh_per_plant"))


@dataclass(frozen=True, eq=False)
class _FullOrder:
    """A full-order K0 of the ladder: its factor, the engine result and the controller."""

    f: float
    res: HinfResult
    K0: Any


@dataclass(frozen=True, eq=False)
class _Start:
    """A start of the structured design: the ladder step (factor, engine result,
    full-order K0 and its eigenvalues) it comes from, how it was formed, its K0."""

    f: float
    method: str
    res: HinfResult
    K0: Any
    kp: np.ndarray
    Kr: Any


@dataclass(frozen=True, eq=False)
class _Candidate:
    """A (K0, reduced K0) pair that passed the checks of :func:`_check_candidate`, with
    what they computed (``sw_full`` None where the full-order loop was not checked)."""

    res: HinfResult
    f: float
    K0: Any
    Kr: Any
    kp: np.ndarray
    krp: np.ndarray
    full: tuple
    red: tuple
    disc: tuple
    dp: np.ndarray
    sw_full: Any
    sw_red: Any
    g_red: float
    rho: float
    robust: bool
    method: str
    design: str = "reduction"
    gamma_structured: float | None = None
    structured_info: Mapping[str, Any] = field(default_factory=dict)
    full_order_in_disc: bool = True
    gamma_per_plant: tuple[float, ...] | None = None
    zoh_per_plant: tuple[float, ...] | None = None

    def as_start(self) -> _Start:
        return _Start(self.f, self.method, self.res, self.K0, self.kp, self.Kr)


@dataclass
class _Ladder:
    """What the γ ladder of :func:`synthesize_hinf` found: the robust reduction (if any),
    the best non-robust one with its reach, the full-order K0 in the disc and the others,
    and why each step was rejected."""

    chosen: _Candidate | None = None
    best_partial: tuple[float, _Candidate] | None = None
    stable_K0: list[_FullOrder] = field(default_factory=list)
    other_K0: list[_FullOrder] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)


def synthesize_hinf(params: SteeringParameters, weights: HinfWeights, *,
                    options: SynthesisOptions | None = None, progress: Any = None,
                    start: HinfSynthesis | Any | None = None,
                    **overrides: Any) -> HinfSynthesis:
    """H∞ position controller with torque feedback (paper section III-B), verified.

    Parameters
    ----------
    params : SteeringParameters
    weights : HinfWeights
    options : SynthesisOptions, optional
        Default ``SynthesisOptions()``.
    progress : callable, optional
        Called with a short stage name before each stage (the CLI's progress bar).
    start : HinfSynthesis or control.StateSpace, optional
        Warm start of the structured design: its ``K0_reduced`` (or the K0 on ν itself,
        ``order`` states) is tried before the ladder's starts (in addition to
        ``max_starts``; ``info["structured"]["start"] == "warm start"`` if it is taken).
        Only that K0 is used: the full-order reference of the reported reduction error
        (``controller_full``, ``hinf``, ``gamma_factor``) is the first ladder start's of
        this run (γ*'s if there is none), so that the result describes this plant.
        With ``design_plants`` and a robust nominal reduction from the ladder, that
        reduction is the next start.
    **overrides
        Any field of :class:`SynthesisOptions` (``order=5``, ``design_plants=[...]``, …),
        applied on ``options``.

    Returns
    -------
    HinfSynthesis
        ``diagnostics.design_plants`` and ``diagnostics.gamma_per_plant`` always (0 and
        one value without design plants).

    Raises
    ------
    InfeasibleError
        No factor of the ladder gives a controller that passes every check (with
        ``design_plants``: no structured design passes every check on every plant).
    ParameterError
        An option out of its range or a keyword that names none; ``structured="never"``
        with ``design_plants`` or ``start``; a ``start`` without A, B, C, D or with other
        than ``order`` states.

    References
    ----------
    Chugh et al., eq. (16), Remarks 3.1 and 3.2, eq. (19); Skogestad & Postlethwaite
    (2005) sec. 11.4 (balanced residualization).

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> from sysid.controllers.weights import tuned_weights
    >>> res = synthesize_hinf(EPAS, tuned_weights("epas"))  # doctest: +SKIP
    >>> res.order, res.order_full                           # doctest: +SKIP
    (5, 13)
    """
    t0 = time.perf_counter()
    opts = with_overrides(options, SynthesisOptions, overrides, "synthesize_hinf")
    extra = opts.design_plants
    warm = _warm_start(start, opts.order)
    if opts.structured == "never" and (extra or warm is not None):
        raise ParameterError("structured='never' with design_plants or start: only the "
                             "structured design holds on several plants or takes a start")
    step = progress or (lambda _stage: None)
    step("gamma* (Riccati)")
    reg = Regularization() if opts.regularization is None else opts.regularization
    P = generalized_plant(params, weights, regularization=reg)
    P0 = generalized_plant(params, weights)
    star = hinfsyn(P, 3, 1, method="riccati", region=Disc(opts.h), check_plant=P0)
    ladder = _ladder(params, weights, P, P0, star, opts, step)
    chosen, best_partial, failures = ladder.chosen, ladder.best_partial, ladder.failures
    if opts.structured == "always" or (opts.structured == "auto" and (
            chosen is None or extra or warm is not None)):
        step("structured K0")
        first = [] if warm is None else [warm]
        if extra and chosen is not None:
            # the robust nominal reduction is the natural start for the plant set
            first.append(chosen.as_start())
        cand = _structured_candidate(params, weights, P0, ladder, opts, first=first,
                                     star=star)
        if extra:
            chosen = cand          # the reduction route holds for the nominal plant only
        elif cand is not None and (chosen is None or cand.g_red < chosen.g_red):
            chosen = cand
    if chosen is None and best_partial is not None and not opts.require_robust \
            and not extra:
        chosen = best_partial[1]
    if chosen is not None:
        step("verify")
        return _synthesis(params, weights, chosen, star.gamma_design, reg, failures, opts, t0)
    if extra:
        raise InfeasibleError(
            f"synthesize_hinf ({weights.name}): no structured design passed every check on "
            f"the nominal plant and {len(extra)} design plants; gamma* = "
            f"{star.gamma_design:.4g}; failures: {'; '.join(failures)}")
    raise InfeasibleError(
        f"synthesize_hinf ({weights.name}): no gamma factor in {opts.gamma_ladder} passed "
        f"every check; gamma* = {star.gamma_design:.4g}; failures: {'; '.join(failures)}"
        + (f"; best non-robust candidate stable up to J_arm = {best_partial[0]}"
           if best_partial else ""))


def _ladder(params, weights, P, P0, star: HinfResult, opts: SynthesisOptions,
            step) -> _Ladder:
    """The γ back-off ladder: at each factor the Riccati K0, its disc check and its
    reductions, until one reduction holds the whole J_arm grid."""
    h = opts.h
    out = _Ladder()
    grid = np.asarray(opts.J_arm_check, dtype=float)
    for f in opts.gamma_ladder:
        step(f"gamma = {f:g} gamma*")
        try:
            res = star if f == 1.0 else hinfsyn(P, 3, 1, method="riccati", region=Disc(h),
                                                check_plant=P0, gamma=f * star.gamma_design)
        except SysidError as exc:
            out.failures.append(f"{f}: {exc}")
            continue
        K0 = res.controller
        kp = np.linalg.eigvals(np.asarray(K0.A))
        if not _in_disc(kp, h):
            out.other_K0.append(_FullOrder(f, res, K0))
            out.failures.append(f"{f}: K0 eigenvalue outside the disc "
                                f"({np.max(Disc(h).distance(kp)):.3g})")
            continue
        out.stable_K0.append(_FullOrder(f, res, K0))
        for method in opts.reductions:
            cand = _candidate(params, weights, P0, res, K0, kp, opts.order, method, h, grid,
                              opts.max_reduction_error, out.failures, f"{f}/{method}")
            if cand is None:
                continue
            cand = dataclasses.replace(cand, f=f)
            reach = min(cand.sw_full.stable_up_to, cand.sw_red.stable_up_to)
            if cand.robust:
                out.chosen = cand
                return out
            if out.best_partial is None or reach > out.best_partial[0]:
                out.best_partial = (reach, cand)
    return out


def _synthesis(params, weights, c: _Candidate, gstar: float, reg, failures: list[str],
               opts: SynthesisOptions, t0: float) -> HinfSynthesis:
    """The result of the chosen candidate: its controllers, figures and diagnostics."""
    from sysid.controllers.statespace import StateSpaceController

    err, err_hz = reduction_error(params, c.full, c.red)
    label = f"H-inf ({weights.name} weights, {opts.order} states)"
    red, full, name = c.red, c.full, opts.name
    ctrl = StateSpaceController(A=red[0], B=red[1], C=red[2], D=red[3], name=name,
                                label=label)
    ctrl_full = StateSpaceController(A=full[0], B=full[1], C=full[2], D=full[3],
                                     name=f"{name}_full",
                                     label=f"H-inf ({weights.name} weights, full order)")
    if c.design == "structured":
        # the implemented K0 is the fixed-order design: its γ is the verified exact norm
        g_design, g_ach = c.gamma_structured, float(c.g_red)
    else:
        g_design, g_ach = c.res.gamma_design, c.res.gamma_achieved
    diagnostics = SynthesisDiagnostics(
        failures=tuple(failures), zoh_spectral_radius=c.rho, reduction_method=c.method,
        design=c.design, gamma_full_order=c.res.gamma_achieved,
        structured=c.structured_info, full_order_in_disc=c.full_order_in_disc,
        regularization=str(reg), design_plants=len(opts.design_plants),
        gamma_per_plant=(c.gamma_per_plant if c.gamma_per_plant is not None
                         else (float(c.g_red),)),
        zoh_per_plant=(c.zoh_per_plant if c.zoh_per_plant is not None
                       else (float(c.rho),)))
    return HinfSynthesis(
        controller=ctrl, controller_full=ctrl_full, discrete=c.disc, K0=c.K0,
        K0_reduced=c.Kr, gamma_star=float(gstar), gamma_design=float(g_design),
        gamma_achieved=float(g_ach), gamma_achieved_reduced=float(c.g_red),
        gamma_factor=float(c.f), reduction_error=float(err),
        reduction_error_hz=float(err_hz), h=float(opts.h), weights=weights,
        eigenvalues={"K0": c.kp, "K0_reduced": c.krp, "closed_loop": c.sw_full.eigenvalues[0],
                     "discrete": c.dp},
        stable_up_to={"full": c.sw_full.stable_up_to, "reduced": c.sw_red.stable_up_to},
        hinf=c.res, solve_time_s=time.perf_counter() - t0, diagnostics=diagnostics)


def _warm_start(start, order: int):
    """The K0 on ν of a warm start (:func:`synthesize_hinf` ``start``), or None."""
    if start is None:
        return None
    K = start.K0_reduced if isinstance(start, HinfSynthesis) else start
    if not all(hasattr(K, k) for k in "ABCD"):
        raise ParameterError(f"start: expected an HinfSynthesis or a state-space K0 with A, "
                             f"B, C, D, got {type(start).__name__}")
    n = np.atleast_2d(np.asarray(K.A, dtype=float)).shape[0]
    if n != order:
        raise ParameterError(f"start: K0 has {n} states, expected order = {order}")
    return start


def _candidate(params, weights, P0, res, K0, kp, order, method, h, grid, max_err, failures,
               tag) -> _Candidate | None:
    """Reduce K0 and run every check; the candidate, or None (reason in failures)."""

    try:
        Kr = reduce(K0, order, method)
    except (SysidError, ValueError, np.linalg.LinAlgError) as exc:
        failures.append(f"{tag}: reduction failed ({exc})")
        return None
    return _check_candidate(params, weights, P0, res, K0, kp, Kr, method, h, grid, max_err,
                            failures, tag)


def _check_candidate(params, weights, P0, res, K0, kp, Kr, method, h, grid, max_err, failures,
                     tag, full_robust: bool = True, reference: bool = True
                     ) -> _Candidate | None:
    """Every check of a (K0, reduced K0) pair; the candidate, or None.

    With ``reference=False`` (a design plant of a structured design: the full-order K0 was
    designed for the nominal plant) only the implemented, reduced controller is checked;
    ``sw_full`` is then None and the reduction error not computed (NaN)."""
    from sysid.robustness import arm_inertia_sweep

    krp = np.linalg.eigvals(np.asarray(Kr.A))
    if not _in_disc(krp, h):
        failures.append(f"{tag}: reduced K0 eigenvalue outside the disc")
        return None
    full = implementable(K0, weights.T_f)
    red = implementable(Kr, weights.T_f)
    disc = euler(*red, h)
    # the check grid plus the dense default sweep (0, 1e-4 … 10 kg·m², 61 points): a
    # loop can be stable on a coarse grid and not between its points
    dense = np.union1d(grid, np.concatenate([[0.0], np.geomspace(1e-4, 10.0, 60)]))
    dense = dense[dense <= max(10.0, float(np.max(grid)))]
    sw_full = arm_inertia_sweep(params, full, J_arm=dense) if reference else None
    sw_red = arm_inertia_sweep(params, red, J_arm=dense)
    if not reference and not sw_red.max_real[0] < 0:
        failures.append(f"{tag}: loop unstable at J_arm = 0 ({sw_red.max_real[0]:.3g})")
        return None
    if reference and not (sw_full.max_real[0] < 0 and sw_red.max_real[0] < 0):
        failures.append(f"{tag}: loop unstable at J_arm = 0 (full {sw_full.max_real[0]:.3g}, "
                        f"reduced {sw_red.max_real[0]:.3g})")
        return None
    g_red, m_red, _ = closed_loop_check(P0, Kr, 3, 1)
    if not m_red < 0:
        failures.append(f"{tag}: reduced K0 does not stabilize eq. 16")
        return None
    rho = _zoh_check(params, disc, h)
    if not rho < 1:
        failures.append(f"{tag}: discrete loop with the ZOH plant unstable (rho {rho:.6f})")
        return None
    dp = np.linalg.eigvals(disc[0])
    if not np.all(np.abs(dp) <= 1 + 1e-12):
        failures.append(f"{tag}: discrete controller eigenvalue outside the unit circle")
        return None
    err = reduction_error(params, full, red)[0] if reference else float("nan")
    if reference and not err <= max_err:
        failures.append(f"{tag}: reduction error {err:.3g} > {max_err}")
        return None
    # a structured K0 is a design of its own: the implemented (reduced) loop must be robust,
    # the full-order controller it started from is only the reference of the reported error
    robust = sw_red.robustly_stable and (not reference or sw_full.robustly_stable
                                         or not full_robust)
    if not robust:
        full_reach = f"full up to {sw_full.stable_up_to}, " if reference else ""
        failures.append(f"{tag}: not stable over J_arm ({full_reach}reduced up to "
                        f"{sw_red.stable_up_to})")
    return _Candidate(res=res, f=res.gamma_design, K0=K0, Kr=Kr, kp=kp, krp=krp, full=full,
                      red=red, disc=disc, dp=dp, sw_full=sw_full, sw_red=sw_red,
                      g_red=float(g_red), rho=rho, robust=robust, method=method)


def _structured_starts(ladder: _Ladder, order: int) -> list[_Start]:
    """The ladder's starts of the structured design, in order: the best non-robust
    reduction; balanced truncation and residualization of every full-order K0 in the
    disc; then, as a last resort, of the others (K0 with eigenvalues outside the disc:
    stable ones directly, unstable ones with their unstable part kept, python-control
    ``balred``/SLICOT ab09md) — the modal form moves any start pole outside the disc just
    inside it."""
    import control

    starts = []
    if ladder.best_partial is not None:
        starts.append(ladder.best_partial[1].as_start())
    for full in ladder.stable_K0:
        kp = np.linalg.eigvals(np.asarray(full.K0.A))
        if np.max(kp.real) >= 0:
            continue
        for method in ("truncation", "residualization"):
            try:
                starts.append(_Start(full.f, method, full.res, full.K0, kp,
                                     reduce(full.K0, order, method)))
            except (SysidError, ValueError, np.linalg.LinAlgError):
                continue
    for full in ladder.other_K0[::-1]:          # the larger γ, the nearer the disc
        kp = np.linalg.eigvals(np.asarray(full.K0.A))
        for method in ("truncation", "residualization"):
            try:
                if np.max(kp.real) < 0:
                    Kr0 = reduce(full.K0, order, method)
                else:
                    Kr0 = control.balred(full.K0, order, method="truncate"
                                         if method == "truncation" else "matchdc")
            except Exception:  # noqa: BLE001 - a start that cannot be formed is skipped
                continue
            starts.append(_Start(full.f, method, full.res, full.K0, kp, Kr0))
    return starts


def _structured_candidate(params, weights, P0, ladder: _Ladder, opts: SynthesisOptions, *,
                          first=(), star=None) -> _Candidate | None:
    """Fixed-order K0 from the balanced reductions of the full-order controllers.

    Starts, in order: ``first`` (a warm start: an HinfSynthesis, a K0, or a
    :class:`_Start`), then :func:`_structured_starts`. The ``first`` starts are tried in
    addition to ``max_starts``. With design plants the design holds on all of them
    (``structured_hinf`` ``plants``) and every check is repeated on each
    (:func:`_check_on_plants`).
    """
    from sysid.controllers.structured import structured_hinf

    h, plants, failures = opts.h, opts.design_plants, ladder.failures
    grid = np.asarray(opts.J_arm_check, dtype=float)
    starts = _structured_starts(ladder, opts.order)
    warm = [_start_of(s, starts, star) for s in first]
    st_opts = dict(STRUCTURED_DEFAULTS if opts.structured_options is None
                   else opts.structured_options)
    max_starts = int(st_opts.pop("max_starts", 3)) + len(warm)
    for s in (warm + starts)[:max_starts]:
        tag = s.method if s.method == "warm start" else f"{s.f}/{s.method}"
        try:
            st = structured_hinf(params, weights, s.Kr, h=h, plants=plants, **st_opts)
        except (SysidError, ValueError, np.linalg.LinAlgError) as exc:
            # a degenerate start (defective modes, failed solve) is skipped, never returned
            failures.append(f"structured from {tag}: {exc}")
            continue
        cand = _check_on_plants(params, weights, P0, plants, s.res, s.K0, s.kp, st.K0, h,
                                grid, failures, f"structured from {tag}")
        if cand is None:
            continue
        return dataclasses.replace(
            cand, f=s.f, design="structured", full_order_in_disc=bool(_in_disc(s.kp, h)),
            gamma_structured=st.gamma,
            structured_info={"start": tag, "gamma": st.gamma, "peak_hz": st.peak_hz,
                             "iterations": st.iterations, "solve_time_s": st.solve_time_s,
                             "status": st.status, "n_plants": st.diagnostics.n_plants,
                             "gamma_per_plant": st.diagnostics.gamma_per_plant})
    return None


def _start_of(start, starts: list[_Start], star: HinfResult) -> _Start:
    """The :class:`_Start` of a warm start: a _Start as it is; of an HinfSynthesis its
    ``K0_reduced``, of a K0 itself, with the first ladder start's full-order controller
    (else γ*'s) as the reference of the reported reduction error, so that every field of
    the result but K0 comes from this run's plant."""
    if isinstance(start, _Start):
        return start
    K = start.K0_reduced if isinstance(start, HinfSynthesis) else start
    if starts:
        s = starts[0]
        return _Start(s.f, "warm start", s.res, s.K0, s.kp, K)
    kp = np.linalg.eigvals(np.asarray(star.controller.A))
    return _Start(1.0, "warm start", star, star.controller, kp, K)


def _check_on_plants(params, weights, P0, plants, res, K0, kp, Kr, h, grid, failures,
                     tag) -> _Candidate | None:
    """Every check of a structured K0 on the nominal plant and on each of ``plants``; the
    nominal candidate with γ, ZOH spectral radius the worst over the plants (and the
    per-plant values), or None (reason in failures)."""
    cand = _check_candidate(params, weights, P0, res, K0, kp, Kr, "structured", h, grid,
                            float("inf"), failures, tag, full_robust=False)
    if cand is None or not cand.robust:
        return None
    gammas, rhos = [cand.g_red], [float(cand.rho)]
    for i, pl in enumerate(plants, start=1):
        ci = _check_candidate(pl, weights, generalized_plant(pl, weights), res, K0, kp, Kr,
                              "structured", h, grid, float("inf"), failures,
                              f"{tag} on design plant {i}", full_robust=False, reference=False)
        if ci is None or not ci.robust:
            return None
        gammas.append(ci.g_red)
        rhos.append(float(ci.rho))
    return dataclasses.replace(cand, g_red=float(max(gammas)), rho=float(max(rhos)),
                               gamma_per_plant=tuple(gammas), zoh_per_plant=tuple(rhos))


#: Default reduced order of K0 per system: 5 as in the paper. For FFb no balanced reduction
#: of a disc-constrained K0 to 5 states passes the checks; the structured fixed-order design
#: (``structured="auto"``) does (docs/hinf-reproduction.md).
DEFAULT_ORDER = {"epas": 5, "ffb": 5}


@functools.lru_cache(maxsize=8)
def cached_synthesis(system: str, params: SteeringParameters, weights: HinfWeights
                     ) -> HinfSynthesis:
    """:func:`synthesize_hinf` at the defaults (h = 1 ms, :data:`DEFAULT_ORDER`), cached.

    ``sysid synth``, ``sysid compare`` and the report share one synthesis per
    (system, plant, weights) within a process.

    Parameters
    ----------
    system : {"epas", "ffb"}
    params : SteeringParameters
    weights : HinfWeights

    Returns
    -------
    HinfSynthesis
    """
    return synthesize_hinf(params, weights, order=DEFAULT_ORDER[system])


def default_weights(system: str) -> HinfWeights:
    """Default weights of ``sysid synth``/``compare``: the documented tuned set."""
    from sysid.controllers.weights import tuned_weights

    return tuned_weights(system)


def default_hinf_controller(system: str, params: SteeringParameters | None = None):
    """The reduced implementable H∞ controller with the default weights (cached per plant).

    Parameters
    ----------
    system : {"epas", "ffb"}
    params : SteeringParameters, optional
        Default Table I of ``system``.

    Returns
    -------
    StateSpaceController
    """
    from sysid.system.presets import parameters_for

    key = str(system).lower()
    p = parameters_for(key) if params is None else params
    return cached_synthesis(key, p, default_weights(key)).controller


def default_hinf_synthesis(system: str, params: SteeringParameters | None = None
                           ) -> HinfSynthesis:
    """The full :class:`HinfSynthesis` behind :func:`default_hinf_controller` (cached)."""
    from sysid.system.presets import parameters_for

    key = str(system).lower()
    p = parameters_for(key) if params is None else params
    return cached_synthesis(key, p, default_weights(key))
