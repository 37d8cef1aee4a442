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


def _try(P, nmeas: int, ncon: int, gamma: float, dt: float | None):

    try:
        K, rcond = _slycot_call(P, nmeas, ncon, gamma, dt)
    except Exception as exc:  # slycot raises SlycotArithmeticError / ValueError per info code
        return None, f"slycot: {str(exc).splitlines()[0][:120]}"
    if not np.all(np.isfinite(np.asarray(K.A))):
        return None, "non-finite controller"
    try:
        g, margin, _ = closed_loop_check(P, K, nmeas, ncon, dt=dt)
    except Exception as exc:  # noqa: BLE001 - any failure of the check rejects the candidate
        return None, f"check failed: {exc}"
    if not margin < 0:
        return None, f"closed loop unstable ({margin:.3g})"
    if not g <= gamma * (1 + 1e-6):
        return None, f"norm {g:.6g} > gamma"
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
    """γ bisection over SLICOT's (sub)optimal controller formulas.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant (continuous, or discrete with numeric dt).
    nmeas, ncon : int
    region : Disc, optional
        Solve on the Euler image (see module docstring).
    rtol : float
        Relative width of the final bisection bracket.
    gamma_max : float
    gamma : float, optional
        Solve at this γ only (no bisection).
    gamma_factor : float, default 1
        After bisection, return the controller at ``gamma_factor``·γ* (≥ 1).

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
        res, why = _try(Pw, nmeas, ncon, float(gamma), dt)
        if res is None:
            raise InfeasibleError(f"riccati: gamma={gamma:.6g} not achievable ({why})")
        K, g, rcond = res
        info.update(status="fixed gamma", gamma_star=None, steps=1)
        return _finish(K, float(gamma), region, info, rcond)
    # bracket
    steps = 0
    lo = 0.0
    hi = 1.0
    best = None
    while hi <= gamma_max:
        steps += 1
        res, why = _try(Pw, nmeas, ncon, hi, dt)
        if res is not None:
            best = (hi, res)
            break
        lo = hi
        hi *= 4.0
    if best is None:
        raise InfeasibleError(f"riccati: no admissible controller for gamma <= {gamma_max:g}")
    if lo == 0.0:
        # go down from 1
        g_try = hi
        while g_try > 1e-6:
            g_try /= 4.0
            steps += 1
            res, why = _try(Pw, nmeas, ncon, g_try, dt)
            if res is None:
                lo = g_try
                break
            best = (g_try, res)
            hi = g_try
        # the achieved norm of the accepted controller bounds gamma* from above as well
    while hi / max(lo, 1e-300) - 1 > rtol and lo > 0:
        mid = math.sqrt(lo * hi)
        steps += 1
        res, why = _try(Pw, nmeas, ncon, mid, dt)
        if res is None:
            lo = mid
        else:
            hi = mid
            best = (mid, res)
    gstar, (K, g, rcond) = best
    info.update(status="optimal", gamma_star=gstar, gamma_lower=lo, steps=steps)
    if gamma_factor != 1.0:
        res, why = _try(Pw, nmeas, ncon, gstar * gamma_factor, dt)
        if res is None:
            raise InfeasibleError(f"riccati: {gamma_factor}·gamma* not achievable ({why})")
        K, g, rcond = res
        gstar = gstar * gamma_factor
        info["status"] = f"suboptimal ({gamma_factor:g} gamma*)"
    return _finish(K, gstar, region, info, rcond)


def _finish(K, gamma: float, region, info: dict, rcond: np.ndarray):
    info["rcond_min"] = float(np.min(rcond)) if rcond.size else float("nan")
    if region is not None:
        K = disc_to_lhp(K, -region.h)
    return K, gamma, info
