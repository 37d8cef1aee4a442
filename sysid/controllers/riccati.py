"""Riccati H∞ engine: SLICOT sb10fd / sb10dd behind a verified γ bisection.

Each candidate γ is accepted only if SLICOT returns a controller *and* the closed loop
formed from it is stable with ‖T_zw‖∞ ≤ γ (recomputed by ab13dd). Without that check a
near-singular plant can report a false γ (a study on eq. 16 saw γ* 0.708 instead of 2.25).

With ``region=Disc(h)`` the continuous problem is mapped exactly (in effect) to discrete time by the
Euler map A_d = I + hA, B_d = hB (C, D unchanged): for a controller K_d = (I + hA_k, hB_k,
C_k, D_k) the discrete closed loop is I + hA_cl, so the continuous closed-loop poles lie
in the disc |1 + hλ| < 1 iff the discrete loop is Schur stable, and T_d(z) = T((z − 1)/h).
By the maximum-modulus principle (T analytic outside the disc) the continuous H∞ norm is at
most the discrete one: γ_continuous ≤ γ_design. The controller is mapped back
A_k = (A_kd − I)/h, B_k = B_kd/h.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from sysid.controllers.lft import closed_loop_check
from sysid.errors import InfeasibleError

log = logging.getLogger(__name__)


def _slycot_call(P, nmeas: int, ncon: int, gamma: float, dt: float | None):
    import control
    import slycot

    A, B, C, D = (np.array(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
    n, m = B.shape
    p = C.shape[0]
    D22 = D[p - nmeas:, m - ncon:].copy()
    D[p - nmeas:, m - ncon:] = 0.0  # SLICOT formulas for D22 = 0; loop-shifted below
    if dt is None:
        Ak, Bk, Ck, Dk, rcond = slycot.sb10fd(n, m, p, ncon, nmeas, gamma, A, B, C, D)
    else:
        out = slycot.sb10dd(n, m, p, ncon, nmeas, gamma, A, B, C, D)
        # slycot 0.7: (gamma, Ak, Bk, Ck, Dk, X, Z, rcond)
        Ak, Bk, Ck, Dk = out[1:5]
        rcond = out[-1]
    K = control.ss(Ak, Bk, Ck, Dk, dt=0 if dt is None else dt)
    if np.any(D22):
        # u = K0 (y - D22 u)  =>  u = (I + K0 D22)^-1 K0 y
        K = control.feedback(K, control.ss([], [], [], D22, dt=K.dt), sign=-1)
    return K, np.atleast_1d(rcond)


#: sb10fd / sb10dd INFO codes that depend on γ (6: controller not admissible, γ too small;
#: 7, 8: the X or Y Riccati equation not solved). The others (1–5, 9: rank conditions on
#: the plant, an SVD failure) hold whatever γ: such a refusal says nothing of γ*.
GAMMA_CODES = frozenset({6, 7, 8})


def refused_for_plant(why: str) -> bool:
    """Whether a refusal reason from :func:`try_gamma` is a property of the plant, not of γ."""
    return why.startswith("slycot (plant")


def try_gamma(P, nmeas: int, ncon: int, gamma: float, dt: float | None):
    """SLICOT's controller at ``gamma``, classified by its own verified closed loop.

    Returns ``(K, g, rcond)`` for any *stabilizing* controller, with g = ‖F_l(P, K)‖∞
    recomputed by ab13dd (g may exceed ``gamma`` by rounding near γ*), or ``None`` and the
    reason: a refusal (``"slycot (gamma|plant, info k): …"``, see :data:`GAMMA_CODES`), a
    non-finite controller or a loop that is not stable.
    """
    try:
        K, rcond = _slycot_call(P, nmeas, ncon, gamma, dt)
    except Exception as exc:  # slycot raises SlycotArithmeticError / ValueError per info code
        code = getattr(exc, "info", None)
        kind = "gamma" if code in GAMMA_CODES else "plant"
        first = str(exc).strip().partition("\n")[0]
        return None, f"slycot ({kind}, info {code}): {first[:120]}"
    if not np.all(np.isfinite(np.asarray(K.A))):
        return None, "non-finite controller"
    try:
        g, margin, _ = closed_loop_check(P, K, nmeas, ncon, dt=dt)
    except Exception as exc:  # noqa: BLE001 - any failure of the check rejects the candidate
        return None, f"check failed: {exc}"
    if not margin < 0:
        return None, f"closed loop unstable ({margin:.3g})"
    if not np.isfinite(g):
        return None, "closed-loop norm not finite"
    return (K, g, rcond), "ok"


def disc_to_lhp(P, h: float):
    """Substitute λ = μ/(1 − hμ/2): the disc |1 + hλ| < 1 becomes Re μ < 0.

    For a realization (A, B, C, D) in λ, the system in μ is (M⁻¹A, M⁻¹B, C(I − hM⁻¹A/2),
    D − (h/2)·C M⁻¹B), M = I + hA/2 (requires no eigenvalue of A at −2/h). The inverse
    substitution is ``disc_to_lhp(·, −h)``. This is the Tustin image of the Euler
    discretization, computed in one step without passing through |z| ≈ 1.
    """
    import control

    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (P.A, P.B, P.C, P.D))
    n = A.shape[0] if P.nstates else 0
    if n == 0:
        return control.ss([], [], [], D)
    M = np.eye(n) + 0.5 * h * A
    At = np.linalg.solve(M, A)
    Bt = np.linalg.solve(M, B)
    Ct = C @ (np.eye(n) - 0.5 * h * At)
    Dt = D - 0.5 * h * C @ Bt
    return control.ss(At, Bt, Ct, Dt)


def riccati_hinf(P, nmeas: int, ncon: int, *, region=None, rtol: float = 1e-4,
                 gamma_max: float = 1e7, gamma: float | None = None,
                 gamma_factor: float = 1.0) -> tuple[Any, float, dict]:
    """γ search over SLICOT's (sub)optimal controller formulas, on verified norms.

    Near γ* SLICOT's answer is not monotone in γ: at a trial γ slightly above γ* it
    can return a *stable* controller whose recomputed norm exceeds γ by rounding (5e-5
    relative on the FFb plant of eq. 16), and slightly below γ* it can return a
    destabilizing controller instead of refusing. A bisection that reads a failed
    verification as infeasibility therefore stops high (0.4 % on FFb) and wherever rounding
    puts it. The rule here:

    - every stabilizing candidate counts at its own verified norm ‖F_l(P, K)‖∞ (ab13dd),
      and the smallest is kept: γ* reported = that norm, an upper bound by construction;
    - a stabilizing candidate moves the search below the trial γ;
    - only a refusal or a loop that is not stable raises the lower bound.

    Where SLICOT's test passes below the γ its controllers meet (the search's pointer
    ends below the best verified norm by more than ``rtol``), a second bisection over
    [pointer, best norm] finds the smallest γ whose controller meets it up to rounding
    (:data:`ROUNDING_SLACK`).

    The search stops when the bracket [lower bound, trial pointer] is narrower than
    ``rtol``; ``info["gamma_bracket"]`` = (lower bound, γ*) is what was proven. With
    SLICOT's refusals a numerical (not certified) lower bound, the accuracy stated is that
    γ* is within ``rtol`` of the smallest γ at which SLICOT still stabilizes.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant (continuous, or discrete with numeric dt).
    nmeas, ncon : int
    region : Disc, optional
        Solve on the exact image of the disc (see module docstring).
    rtol : float
        Relative width of the final bracket.
    gamma_max : float
    gamma : float, optional
        Solve at this γ only (no search); the controller must verify at ≤ γ.
    gamma_factor : float, default 1
        After the search, return the controller at ``gamma_factor``·γ* (≥ 1).

    Returns
    -------
    (K, gamma_design, info)
    """
    dt = None if P.dt in (0, None) else float(P.dt)
    Pw = P
    if region is not None:
        Pw = disc_to_lhp(P, region.h)
    info: dict[str, Any] = {"engine": "slycot.sb10fd" if dt is None else "slycot.sb10dd"}
    if region is not None:
        info["engine"] = "slycot.sb10fd after lambda = mu/(1 - h mu/2) (exact disc)"
    if gamma is not None:
        res, why = try_gamma(Pw, nmeas, ncon, float(gamma), dt)
        if res is not None and not res[1] <= float(gamma) * (1 + 1e-6):
            res, why = None, f"norm {res[1]:.6g} > gamma"
        if res is None:
            raise InfeasibleError(f"riccati: gamma={gamma:.6g} not achievable ({why})")
        K, g, rcond = res
        info.update(status="fixed gamma", gamma_star=None, steps=1)
        return _finish(K, float(gamma), region, info, rcond)
    search = _Search(lambda g: try_gamma(Pw, nmeas, ncon, g, dt))
    # bracket: up from 1 by factors of 4 until a stabilizing candidate, else down from 1
    trial = 1.0
    while search.best is None and trial <= gamma_max:
        search.probe(trial)
        trial *= 4.0
    if search.best is None:
        raise InfeasibleError(f"riccati: no admissible controller for gamma <= {gamma_max:g}")
    trial = search.hi
    while search.lo == 0.0 and trial > 1e-6:
        trial /= 4.0
        search.probe(trial)
    while search.lo > 0 and search.hi / search.lo - 1 > rtol:
        search.probe(math.sqrt(search.lo * search.hi))
    lower = search.lo  # what SLICOT's refusals and unstable loops say
    if search.best[0] > search.hi * (1 + rtol):
        # SLICOT's test passed down to hi, but its controllers there miss their γ (a
        # random 3-state plant: pointer 3.054, best norm 3.274, LMI optimum 3.2398):
        # bisect [hi, best norm] for the smallest γ whose controller meets it
        search.strict, search.lo, search.hi = True, search.hi, search.best[0]
        while search.hi / search.lo - 1 > rtol:
            search.probe(math.sqrt(search.lo * search.hi))
    gstar, K, rcond = search.best
    info.update(status="optimal", gamma_star=gstar, gamma_lower=lower,
                gamma_bracket=(lower, gstar), steps=search.steps)
    if gamma_factor != 1.0:
        target = gstar * gamma_factor
        res, why = try_gamma(Pw, nmeas, ncon, target, dt)
        if res is None:
            raise InfeasibleError(f"riccati: {gamma_factor}·gamma* not achievable ({why})")
        K, g, rcond = res
        gstar = max(target, g)
        info["status"] = f"suboptimal ({gamma_factor:g} gamma*)"
    return _finish(K, gstar, region, info, rcond)


#: In the second bisection a stabilizing candidate within this relative excess over its
#: trial γ counts as meeting it: rounding near γ* (measured: docs/hinf-reproduction.md).
ROUNDING_SLACK = 1e-3


class _Search:
    """State of the γ search: lower bound, trial pointer and best verified candidate."""

    def __init__(self, attempt) -> None:
        self.attempt = attempt
        self.lo = 0.0
        self.hi = math.inf
        self.best: tuple[float, Any, np.ndarray] | None = None
        self.steps = 0
        self.strict = False  # phase 2: a candidate must also meet its trial γ

    def probe(self, gamma: float) -> None:
        self.steps += 1
        res, why = self.attempt(gamma)
        if res is None:
            log.debug("riccati: gamma %.8g rejected (%s)", gamma, why)
            self.lo = max(self.lo, gamma)
            return
        K, g, rcond = res
        if self.best is None or g < self.best[0]:
            self.best = (g, K, rcond)
        if not self.strict or g <= gamma * (1 + ROUNDING_SLACK):
            self.hi = min(self.hi, gamma)
        else:
            log.debug("riccati: gamma %.8g gives norm %.8g", gamma, g)
            self.lo = max(self.lo, gamma)


def _finish(K, gamma: float, region, info: dict, rcond: np.ndarray):
    info["rcond_min"] = float(np.min(rcond)) if rcond.size else float("nan")
    if region is not None:
        K = disc_to_lhp(K, -region.h)
    return K, gamma, info
