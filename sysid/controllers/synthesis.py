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

import functools
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.controllers.augmentation import Regularization, generalized_plant
from sysid.controllers.hinf import Disc, HinfResult, hinf_norm, hinfsyn
from sysid.controllers.reduction import implementable, reduce
from sysid.controllers.weights import HinfWeights
from sysid.errors import InfeasibleError, ParameterError, SysidError
from sysid.frozen import freeze_fields
from sysid.system.loops import closed_loop_p, euler, sampled_loop, zoh_plant
from sysid.system.parameters import SteeringParameters

log = logging.getLogger(__name__)

#: γ back-off ladder (multiples of γ* with the disc).
GAMMA_LADDER = (1.0, 1.02, 1.05, 1.1, 1.2, 1.35, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0, 5.0, 7.0, 10.0)
#: Options of the structured fixed-order design used by :func:`synthesize_hinf` unless given:
#: at J_arm = 0 and 0.057 kg·m² the tracking peak max |θp/θp,ref| is held to 3 dB (without
#: it the lowest-γ FFb design resonates, +8 dB) and the input sensitivity max |1/(1 + L)|
#: of the loop broken at M_mot to 2 (6 dB: gain margin ≥ 6 dB up / 3.5 dB down, phase
#: margin ≥ 29°; without it FFb designs with higher cut-offs had gain margins < 1 dB);
#: and every loop with J_arm ≤ 1 kg·m² decays at ≥ 0.3 rad/s (real integral action:
#: without it the optimum nearly cancels the integrator, a pole at −5e-5 rad/s for EPAS).
#: See docs/hinf-reproduction.md.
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
    info : dict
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
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        freeze_fields(self, ("discrete", "eigenvalues", "stable_up_to", "info"))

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


def synthesize_hinf(params: SteeringParameters, weights: HinfWeights, *, h: float = 1e-3,
                    order: int = 5, regularization: Regularization | None = None,
                    gamma_ladder: tuple[float, ...] = GAMMA_LADDER,
                    J_arm_check: tuple[float, ...] = J_ARM_CHECK,
                    require_robust: bool = False, max_reduction_error: float = 0.25,
                    reductions: tuple[str, ...] = ("residualization", "truncation"),
                    structured: str = "auto", structured_options: dict | None = None,
                    name: str = "hinf", progress: Any = None,
                    design_plants: Sequence[SteeringParameters] = (),
                    start: HinfSynthesis | Any | None = None) -> HinfSynthesis:
    """H∞ position controller with torque feedback (paper section III-B), verified.

    Parameters
    ----------
    params : SteeringParameters
    weights : HinfWeights
    h : float, default 1e-3
        Euler step of the disc |1 + hλ| ≤ 1 and of the discrete form, s.
    order : int, default 5
        Order of the reduced K0.
    regularization : Regularization, optional
        Synthesis-only regularization (default :class:`Regularization()`).
    gamma_ladder : tuple of float
        Back-off factors tried in order.
    J_arm_check : tuple of float
        Robust-stability grid (kg·m²); p → 0 is always added.
    require_robust : bool, default False
        If True, raise unless the full and reduced loops are stable on the whole grid and
        its limit. If False, the first factor that holds the whole grid is taken, else the
        one that holds the largest range (reported in ``stable_up_to``).
    reductions : tuple of str
        Reduction methods tried in order for each γ: balanced ``"residualization"``
        (DC matched, the paper's) then ``"truncation"``.
    max_reduction_error : float, default 0.25
        Largest accepted ‖G_c − G_c^a‖∞ (tracking at J_arm = 0.03) of the reduction.
    structured : {"auto", "never", "always"}
        Fixed-order design of K0 (:func:`sysid.controllers.structured.structured_hinf`):
        ``"auto"`` runs it when no reduction of the ladder holds the whole J_arm grid (or
        when ``design_plants`` or ``start`` is given), starting from the balanced
        reductions of the full-order controllers; ``"always"`` also when one does (the
        better verified γ wins). Its result passes the same checks; the reduction error is
        reported against the full-order controller it started from but not bounded by
        ``max_reduction_error`` (it is a design, not an approximation).
    structured_options : dict, optional
        Keyword arguments of ``structured_hinf`` (default :data:`STRUCTURED_DEFAULTS`),
        plus ``max_starts`` (default 3).
    name : str
        Name of the returned controllers.
    progress : callable, optional
        Called with a short stage name before each stage (the CLI's progress bar).
    design_plants : sequence of SteeringParameters, default ()
        Further plants the controller must hold on besides ``params`` (``plants`` of
        ``structured_hinf``). The Riccati ladder and its reductions design for ``params``
        only, so with design plants the result is always the structured design: γ design =
        γ achieved = the largest exact ‖F_l(P0_i, K0)‖∞ over ``params`` and the design
        plants, and every check (disc, stability of the reduced loop on the J_arm grid and
        p → 0, eq. 16 loop, ZOH/Euler loop) is made on every plant. ``info`` gets
        ``"gamma_per_plant"`` (nominal first) and ``"zoh_per_plant"``; ``"design_plants"``
        is ``len(design_plants)``. No fallback to a candidate that is not robust.
    start : HinfSynthesis or control.StateSpace, optional
        Warm start of the structured design: its ``K0_reduced`` (or the K0 on ν itself,
        ``order`` states) is tried before the ladder's starts (in addition to
        ``max_starts``; ``info["structured"]["start"] == "warm start"`` if it is taken).
        Only that K0 is used: the full-order reference of the reported reduction error
        (``controller_full``, ``hinf``, ``gamma_factor``) is the first ladder start's of
        this run (γ*'s if there is none), so that the result describes this plant.
        With ``design_plants`` and a robust nominal reduction from the ladder, that
        reduction is the next start.

    Returns
    -------
    HinfSynthesis
        ``info["design_plants"]`` and ``info["gamma_per_plant"]`` always (0 and one value
        without design plants).

    Raises
    ------
    InfeasibleError
        No factor of the ladder gives a controller that passes every check (with
        ``design_plants``: no structured design passes every check on every plant).
    ParameterError
        ``structured`` unknown, or ``"never"`` with ``design_plants`` or ``start``; a
        design plant that is not a SteeringParameters; a ``start`` without A, B, C, D or
        with other than ``order`` states.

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
    from sysid.controllers.statespace import StateSpaceController

    t0 = time.perf_counter()
    if structured not in ("auto", "never", "always"):
        raise ParameterError(
            f"structured: expected 'auto', 'never' or 'always', got {structured!r}")
    extra = tuple(design_plants)
    for i, pl in enumerate(extra):
        if not isinstance(pl, SteeringParameters):
            raise ParameterError(f"design_plants[{i}]: expected SteeringParameters, got "
                                 f"{type(pl).__name__}")
    warm = _warm_start(start, order)
    if structured == "never" and (extra or warm is not None):
        raise ParameterError("structured='never' with design_plants or start: only the "
                             "structured design holds on several plants or takes a start")
    step = progress or (lambda _stage: None)
    step("gamma* (Riccati)")
    reg = Regularization() if regularization is None else regularization
    P = generalized_plant(params, weights, regularization=reg)
    P0 = generalized_plant(params, weights)
    region = Disc(h)
    star = hinfsyn(P, 3, 1, method="riccati", region=region, check_plant=P0)
    gstar = star.gamma_design
    failures: list[str] = []
    best_partial = None
    chosen = None
    grid = np.asarray(J_arm_check, dtype=float)
    stable_K0: list[tuple[float, Any, Any]] = []   # (factor, HinfResult, K0) with K0 in the disc
    other_K0: list[tuple[float, Any, Any]] = []    # the others (structured starts of last resort)
    for f in gamma_ladder:
        step(f"gamma = {f:g} gamma*")
        try:
            res = star if f == 1.0 else hinfsyn(P, 3, 1, method="riccati", region=region,
                                                check_plant=P0, gamma=f * gstar)
        except SysidError as exc:
            failures.append(f"{f}: {exc}")
            continue
        K0 = res.controller
        kp = np.linalg.eigvals(np.asarray(K0.A))
        if not _in_disc(kp, h):
            other_K0.append((f, res, K0))
            failures.append(f"{f}: K0 eigenvalue outside the disc "
                            f"({np.max(Disc(h).distance(kp)):.3g})")
            continue
        stable_K0.append((f, res, K0))
        for method in reductions:
            tag = f"{f}/{method}"
            cand = _candidate(params, weights, P0, res, K0, kp, order, method, h, grid,
                              max_reduction_error, failures, tag)
            if cand is None:
                continue
            cand["f"] = f
            reach = min(cand["sw_full"].stable_up_to, cand["sw_red"].stable_up_to)
            if cand["robust"]:
                chosen = cand
                break
            if best_partial is None or reach > best_partial[0]:
                best_partial = (reach, cand)
        if chosen is not None:
            break
    if structured == "always" or (structured == "auto" and (
            chosen is None or extra or warm is not None)):
        step("structured K0")
        first = []
        if warm is not None:
            first.append(warm)
        if extra and chosen is not None:
            # the robust nominal reduction is the natural start for the plant set
            first.append((chosen["f"], chosen["method"], chosen["res"], chosen["K0"],
                          chosen["kp"], chosen["Kr"]))
        cand = _structured_candidate(params, weights, P0, stable_K0, other_K0, best_partial,
                                     order, h, grid, failures, STRUCTURED_DEFAULTS
                                     if structured_options is None else structured_options,
                                     plants=extra, first=first, star=star)
        if extra:
            chosen = cand          # the reduction route holds for the nominal plant only
        elif cand is not None and (chosen is None or cand["g_red"] < chosen["g_red"]):
            chosen = cand
    if chosen is None and best_partial is not None and not require_robust and not extra:
        chosen = best_partial[1]
    if chosen is not None:
        step("verify")
        c = chosen
        res, f, K0, Kr, kp, krp = c["res"], c["f"], c["K0"], c["Kr"], c["kp"], c["krp"]
        full, red, disc, dp = c["full"], c["red"], c["disc"], c["dp"]
        sw_full, sw_red, g_red, rho = c["sw_full"], c["sw_red"], c["g_red"], c["rho"]
        err, err_hz = reduction_error(params, full, red)
        cl0 = sw_full.eigenvalues[0]
        label = f"H-inf ({weights.name} weights, {order} states)"
        ctrl = StateSpaceController(A=red[0], B=red[1], C=red[2], D=red[3], name=name,
                                    label=label)
        ctrl_full = StateSpaceController(A=full[0], B=full[1], C=full[2], D=full[3],
                                         name=f"{name}_full",
                                         label=f"H-inf ({weights.name} weights, full order)")
        design = c.get("design", "reduction")
        if design == "structured":
            # the implemented K0 is the fixed-order design: its γ is the verified exact norm
            g_design, g_ach = c["gamma_structured"], float(g_red)
        else:
            g_design, g_ach = res.gamma_design, res.gamma_achieved
        return HinfSynthesis(
            controller=ctrl, controller_full=ctrl_full, discrete=disc, K0=K0, K0_reduced=Kr,
            gamma_star=float(gstar), gamma_design=float(g_design),
            gamma_achieved=float(g_ach), gamma_achieved_reduced=float(g_red),
            gamma_factor=float(f), reduction_error=float(err),
            reduction_error_hz=float(err_hz), h=float(h), weights=weights,
            eigenvalues={"K0": kp, "K0_reduced": krp, "closed_loop": cl0, "discrete": dp},
            stable_up_to={"full": sw_full.stable_up_to, "reduced": sw_red.stable_up_to},
            hinf=res, solve_time_s=time.perf_counter() - t0,
            info={"failures": failures, "zoh_spectral_radius": rho,
                  "reduction_method": c["method"], "design": design,
                  "gamma_full_order": res.gamma_achieved,
                  "structured": c.get("structured_info", {}),
                  "full_order_in_disc": c.get("full_order_in_disc", True),
                  "regularization": str(reg), "design_plants": len(extra),
                  "gamma_per_plant": c.get("gamma_per_plant", [float(g_red)]),
                  "zoh_per_plant": c.get("zoh_per_plant", [float(rho)])},
        )
    if extra:
        raise InfeasibleError(
            f"synthesize_hinf ({weights.name}): no structured design passed every check on "
            f"the nominal plant and {len(extra)} design plants; gamma* = {gstar:.4g}; "
            f"failures: {'; '.join(failures)}")
    raise InfeasibleError(
        f"synthesize_hinf ({weights.name}): no gamma factor in {gamma_ladder} passed every "
        f"check; gamma* = {gstar:.4g}; failures: {'; '.join(failures)}"
        + (f"; best non-robust candidate stable up to J_arm = {best_partial[0]}"
           if best_partial else ""))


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
               tag):
    """Reduce K0 and run every check; the candidate's data, or None (reason in failures)."""

    try:
        Kr = reduce(K0, order, method)
    except (SysidError, ValueError, np.linalg.LinAlgError) as exc:
        failures.append(f"{tag}: reduction failed ({exc})")
        return None
    return _check_candidate(params, weights, P0, res, K0, kp, Kr, method, h, grid, max_err,
                            failures, tag)


def _check_candidate(params, weights, P0, res, K0, kp, Kr, method, h, grid, max_err, failures,
                     tag, full_robust: bool = True, reference: bool = True):
    """Every check of a (K0, reduced K0) pair; the candidate's data, or None.

    With ``reference=False`` (a design plant of a structured design: the full-order K0 was
    designed for the nominal plant) only the implemented, reduced controller is checked;
    ``sw_full`` is then None and the reduction error not computed (NaN)."""
    from sysid.controllers.hinf import closed_loop_check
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
    return {"res": res, "f": res.gamma_design, "K0": K0, "Kr": Kr, "kp": kp, "krp": krp,
            "full": full, "red": red, "disc": disc, "dp": dp, "sw_full": sw_full,
            "sw_red": sw_red, "g_red": float(g_red), "rho": rho, "robust": robust,
            "method": method}


def _structured_candidate(params, weights, P0, stable_K0, other_K0, best_partial, order, h,
                          grid, failures, options, *, plants=(), first=(), star=None):
    """Fixed-order K0 from the balanced reductions of the full-order controllers.

    Starts, in order: ``first`` (a warm start: an HinfSynthesis, a K0, or a start tuple);
    the best non-robust reduction of the ladder; balanced truncation and residualization
    of every full-order K0 in the disc; then, as a last resort, of the others (K0 with
    eigenvalues outside the disc: stable ones directly, unstable ones with their unstable
    part kept, python-control ``balred``/SLICOT ab09md) — the modal form moves any start
    pole outside the disc just inside it. The ``first`` starts are tried in addition to
    ``max_starts``. With ``plants`` the design holds on all of them (``structured_hinf``
    ``plants``) and every check is repeated on each (:func:`_check_on_plants`).
    """
    import control

    from sysid.controllers.structured import structured_hinf

    starts = []
    if best_partial is not None:
        c = best_partial[1]
        starts.append((c["f"], c["method"], c["res"], c["K0"], c["kp"], c["Kr"]))
    for f, res, K0 in stable_K0:
        kp = np.linalg.eigvals(np.asarray(K0.A))
        if np.max(kp.real) >= 0:
            continue
        for method in ("truncation", "residualization"):
            try:
                starts.append((f, method, res, K0, kp, reduce(K0, order, method)))
            except (SysidError, ValueError, np.linalg.LinAlgError):
                continue
    for f, res, K0 in other_K0[::-1]:          # the larger γ, the nearer the disc
        kp = np.linalg.eigvals(np.asarray(K0.A))
        for method in ("truncation", "residualization"):
            try:
                if np.max(kp.real) < 0:
                    Kr0 = reduce(K0, order, method)
                else:
                    Kr0 = control.balred(K0, order, method="truncate" if method == "truncation"
                                         else "matchdc")
            except Exception:  # noqa: BLE001 - a start that cannot be formed is skipped
                continue
            starts.append((f, method, res, K0, kp, Kr0))
    warm = [_start_tuple(s, starts, star) for s in first]
    opts = dict(options)
    max_starts = int(opts.pop("max_starts", 3)) + len(warm)
    tried = 0
    for f, method, res, K0, kp, Kr0 in warm + starts:
        if tried >= max_starts:
            break
        tried += 1
        tag = method if method == "warm start" else f"{f}/{method}"
        try:
            st = structured_hinf(params, weights, Kr0, h=h, plants=plants, **opts)
        except (SysidError, ValueError, np.linalg.LinAlgError) as exc:
            # a degenerate start (defective modes, failed solve) is skipped, never returned
            failures.append(f"structured from {tag}: {exc}")
            continue
        cand = _check_on_plants(params, weights, P0, plants, res, K0, kp, st.K0, h, grid,
                                failures, f"structured from {tag}")
        if cand is None:
            continue
        cand.update(f=f, design="structured", full_order_in_disc=bool(_in_disc(kp, h)),
                    gamma_structured=st.gamma,
                    structured_info={"start": tag, "gamma": st.gamma, "peak_hz": st.peak_hz,
                                     "iterations": st.iterations,
                                     "solve_time_s": st.solve_time_s, "status": st.status,
                                     "n_plants": st.info["n_plants"],
                                     "gamma_per_plant": st.info["gamma_per_plant"]})
        return cand
    return None


def _start_tuple(start, starts, star):
    """(f, method, HinfResult, full-order K0, its eigenvalues, K0 to start from) of a warm
    start: a start tuple as it is; of an HinfSynthesis its ``K0_reduced``, of a K0 itself,
    with the first ladder start's full-order controller (else γ*'s) as the reference of
    the reported reduction error, so that every field of the result but K0 comes from
    this run's plant."""
    if isinstance(start, tuple):
        return start
    K = start.K0_reduced if isinstance(start, HinfSynthesis) else start
    if starts:
        f, _, res, K0, kp, _ = starts[0]
    else:
        f, res, K0 = 1.0, star, star.controller
        kp = np.linalg.eigvals(np.asarray(K0.A))
    return (f, "warm start", res, K0, kp, K)


def _check_on_plants(params, weights, P0, plants, res, K0, kp, Kr, h, grid, failures, tag):
    """Every check of a structured K0 on the nominal plant and on each of ``plants``; the
    nominal candidate's data with γ, ZOH spectral radius the worst over the plants (and
    the per-plant values), or None (reason in failures)."""
    cand = _check_candidate(params, weights, P0, res, K0, kp, Kr, "structured", h, grid,
                            float("inf"), failures, tag, full_robust=False)
    if cand is None or not cand["robust"]:
        return None
    gammas, rhos = [cand["g_red"]], [float(cand["rho"])]
    for i, pl in enumerate(plants, start=1):
        ci = _check_candidate(pl, weights, generalized_plant(pl, weights), res, K0, kp, Kr,
                              "structured", h, grid, float("inf"), failures,
                              f"{tag} on design plant {i}", full_robust=False, reference=False)
        if ci is None or not ci["robust"]:
            return None
        gammas.append(ci["g_red"])
        rhos.append(float(ci["rho"]))
    cand.update(g_red=float(max(gammas)), rho=float(max(rhos)), gamma_per_plant=gammas,
                zoh_per_plant=rhos)
    return cand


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
