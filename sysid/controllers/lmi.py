"""LMI H∞ engine (Gahinet & Apkarian 1994; change of variables of Scherer, Gahinet & Chilali
1997) with cvxpy + Clarabel, optionally with the disc region |1 + hλ| ≤ 1.

Variables X, Y (n×n), Â, B̂, Ĉ, D̂, γ. Bounded-real LMI of the closed loop in the
linearizing variables, positivity [[Y, I], [I, X]] ≻ 0, and for the disc (Chilali &
Gahinet 1996, centre −1/h, radius 1/h) the congruent O(1) form

    [[−X_v, √h·A_v], [√h·A_vᵀ, A_v + A_vᵀ]] ⪯ 0,
    X_v = [[Y, I], [I, X]],  A_v = [[AY + B₂Ĉ, A + B₂D̂C₂], [Â, XA + B̂C₂]],

which is the textbook [[−X_v, X_v + hA_v], [·, −X_v]] ⪯ 0 after the congruence
[[I, 0], [I, I]] and a 1/√h scaling: its information is O(1), not O(h) buried in an
O(1) cancellation.

Steps (each measured; see docs/hinf-reproduction.md): (1) diagonal state scaling of
the plant (``scale``); (2) minimize γ with ‖X‖, ‖Y‖ ≤ ``bound``; (3) re-solve at
(1 + ``backoff``)·γ maximizing t with [[Y, I], [I, X]] ⪰ tI (conditioning of I − XY);
(4) recovery with N Mᵀ = I − XY split by an SVD and linear solves.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from sysid.errors import InfeasibleError

log = logging.getLogger(__name__)


def _sym(M):
    return 0.5 * (M + M.T)


def _blocks(P, nmeas: int, ncon: int) -> dict[str, np.ndarray]:
    from sysid.controllers.augmentation import partition

    return partition(P, nmeas, ncon)


def _solve(problem, solver_opts: dict[str, Any]) -> str:
    import cvxpy as cp

    opts = {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "max_iter": 500}
    opts.update(solver_opts)
    fallback = {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7, "max_iter": 500,
                "static_regularization_constant": 1e-7, "chordal_decomposition_enable": False}
    fallback.update(solver_opts)
    for attempt in (opts, fallback):
        try:
            problem.solve(solver=cp.CLARABEL, **attempt)
        except cp.error.SolverError as exc:
            status = f"solver_error: {str(exc).splitlines()[0][:100]}"
            continue
        status = str(problem.status)
        if status in ("optimal", "optimal_inaccurate"):
            return status
    return status


def lmi_hinf(P, nmeas: int, ncon: int, *, region=None, gamma_max: float = 1e7,
             backoff: float = 0.005, bound: float | None = None, scale: bool = True,
             balance_passes: int = 3,
             conditioning: bool = True, solver_opts: dict[str, Any] | None = None,
             strict: float = 1e-8, freq_scale: float | None = None) -> tuple[Any, float, dict]:
    """LMI synthesis; returns (K, γ_design, info) with u = K ν (D22 handled by a loop shift).

    Parameters
    ----------
    P : control.StateSpace
        Continuous generalized plant.
    nmeas, ncon : int
    region : Disc, optional
        Closed-loop poles in |1 + hλ| ≤ 1 (congruent form, see module docstring).
    gamma_max : float
    backoff : float, default 0.01
        Relative γ back-off of the conditioning step; γ_design = (1 + backoff)·γ_min.
    bound : float
        Bound on X and Y (in scaled coordinates).
    scale : bool
        Diagonal (Osborne) state scaling of A before the solve.
    conditioning : bool
        Run the second, conditioning solve.
    solver_opts : dict
        Extra Clarabel settings.
    strict : float
        Relative strictness margin of the LMIs.
    freq_scale : float, optional
        Solve for G(ω0·s) instead of G(s), ω0 = ``freq_scale`` rad/s (A/ω0, B/√ω0,
        C/√ω0: the H∞ norm is unchanged) and map the controller back. Brings the plant's
        rates to O(1): what makes the FFb plant of eq. 16 solvable (ω0 = 300: γ 1.4232 vs
        Riccati 1.3251; unscaled Clarabel fails; docs/hinf-reproduction.md).

    Raises
    ------
    InfeasibleError
        Solver failure, infeasibility, or γ above ``gamma_max``.
    """
    import control

    t0 = time.perf_counter()
    if P.dt not in (0, None):
        raise InfeasibleError("lmi: only continuous plants are supported")
    if freq_scale is not None:
        if region is not None:
            raise InfeasibleError("lmi: freq_scale with a region is not supported")
        w0 = float(freq_scale)
        r0 = np.sqrt(w0)
        A, B, C, D = (np.asarray(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
        Ks, gamma, info = lmi_hinf(control.ss(A / w0, B / r0, C / r0, D), nmeas, ncon,
                                   gamma_max=gamma_max, backoff=backoff, bound=bound,
                                   scale=scale, balance_passes=balance_passes,
                                   conditioning=conditioning, solver_opts=solver_opts,
                                   strict=strict)
        Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(m, dtype=float)) for m in
                          (Ks.A, Ks.B, Ks.C, Ks.D))
        info["freq_scale"] = w0
        return control.ss(Ak * w0, Bk * r0, Ck * r0, Dk), gamma, info
    b = _blocks(P, nmeas, ncon)
    A, B1, B2, C1, C2 = b["A"], b["B1"], b["B2"], b["C1"], b["C2"]
    D11, D12, D21, D22 = b["D11"], b["D12"], b["D21"], b["D22"]
    n = A.shape[0]
    solver_opts = dict(solver_opts or {})
    info: dict[str, Any] = {"engine": "cvxpy+clarabel", "scaled": bool(scale)}
    t_diag = np.ones(n)
    passes = balance_passes if scale else 0
    history = []
    last = None
    for k in range(passes + 1):
        Ts = np.diag(t_diag)
        Tsi = np.diag(1.0 / t_diag)
        res = _core(Tsi @ A @ Ts, Tsi @ B1, Tsi @ B2, C1 @ Ts, C2 @ Ts, D11, D12, D21,
                    region, bound, strict, solver_opts, backoff if k == passes else None,
                    conditioning and k == passes)
        history.append((res["status"], res.get("gamma_min")))
        if res.get("K") is None and k > 0 and last is not None:
            res = last  # a balancing pass failed: keep the previous solution
            break
        last = res
        if k == passes or res.get("X") is None:
            break
        # balance diag(X) against diag(Y): x_ii t^2 = y_ii / t^2 in the new coordinates
        xd = np.abs(np.diag(res["X"]))
        yd = np.abs(np.diag(res["Y"]))
        ratio = (np.maximum(yd, 1e-300) / np.maximum(xd, 1e-300)) ** 0.25
        ratio = np.clip(ratio, 1e-4, 1e4)
        t_diag = t_diag * ratio
        if np.max(ratio) / np.min(ratio) < 3.0:
            passes = k + 1  # one final (conditioning) pass
    info["balance_history"] = str(history)
    info["state_scaling_spread"] = float(np.max(t_diag) / np.min(t_diag))
    st = res["status"]
    info["status"] = st
    if res.get("K") is None:
        raise InfeasibleError(f"lmi: solve failed ({st})")
    gamma = res["gamma"]
    if gamma > gamma_max:
        raise InfeasibleError(f"lmi: gamma {gamma:.4g} above gamma_max {gamma_max:g}")
    for key in ("gamma_min", "recovery_cond", "X_norm", "Y_norm", "t_conditioning"):
        if key in res:
            info[key] = res[key]
    Ak, Bk, Ck, Dk = res["K"]
    # the controller maps nu -> u; the plant state scaling does not enter it
    K = control.ss(Ak, Bk, Ck, Dk)
    if np.any(D22):
        K = control.feedback(K, control.ss([], [], [], D22), sign=-1)
    info["solve_time_s"] = time.perf_counter() - t0
    return K, float(gamma), info


def _core(A, B1, B2, C1, C2, D11, D12, D21, region, bound, strict, solver_opts,
          backoff, conditioning) -> dict[str, Any]:
    import cvxpy as cp

    n = A.shape[0]
    nw, nz = B1.shape[1], C1.shape[0]
    nu, ny = B2.shape[1], C2.shape[0]

    X = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((n, n), symmetric=True)
    Ah = cp.Variable((n, n))
    Bh = cp.Variable((n, ny))
    Ch = cp.Variable((nu, n))
    Dh = cp.Variable((nu, ny))
    g = cp.Variable(nonneg=True)
    In = np.eye(n)

    M11 = A @ Y + Y @ A.T + B2 @ Ch + (B2 @ Ch).T
    M21 = Ah + (A + B2 @ Dh @ C2).T
    M22 = A.T @ X + X @ A + Bh @ C2 + (Bh @ C2).T
    M31 = (B1 + B2 @ Dh @ D21).T
    M32 = (X @ B1 + Bh @ D21).T
    M41 = C1 @ Y + D12 @ Ch
    M42 = C1 + D12 @ Dh @ C2
    M43 = D11 + D12 @ Dh @ D21
    big = cp.bmat([
        [M11, M21.T, M31.T, M41.T],
        [M21, M22, M32.T, M42.T],
        [M31, M32, -g * np.eye(nw), M43.T],
        [M41, M42, M43, -g * np.eye(nz)],
    ])
    Xv = cp.bmat([[Y, In], [In, X]])
    eps = strict
    cons = [_sym(big) << -eps * np.eye(big.shape[0]), _sym(Xv) >> eps * np.eye(2 * n)]
    if bound is not None:
        cons += [X << bound * In, Y << bound * In]
    if region is not None:
        h = region.h
        Av = cp.bmat([[A @ Y + B2 @ Ch, A + B2 @ Dh @ C2], [Ah, X @ A + Bh @ C2]])
        D = cp.bmat([[-Xv, np.sqrt(h) * Av], [np.sqrt(h) * Av.T, Av + Av.T]])
        cons.append(_sym(D) << 0)
    prob = cp.Problem(cp.Minimize(g), cons)
    status1 = _solve(prob, solver_opts)
    info: dict[str, Any] = {"status": status1}
    if status1 not in ("optimal", "optimal_inaccurate") or g.value is None:
        return info
    gmin = float(g.value)
    info["gamma_min"] = gmin
    gamma = gmin
    status = status1
    if conditioning:
        gamma = gmin * (1 + backoff)
        t = cp.Variable()
        cons2 = [c for c in cons] + [g <= gamma, _sym(Xv) >> t * np.eye(2 * n)]
        prob2 = cp.Problem(cp.Maximize(t), cons2)
        status = _solve(prob2, solver_opts)
        if status not in ("optimal", "optimal_inaccurate"):
            info["status"] = f"conditioning {status}"
            return info
        info["t_conditioning"] = float(t.value)
    info["status"] = status
    info["gamma"] = gamma
    Xn, Yn = _sym(X.value), _sym(Y.value)
    info["X"], info["Y"] = Xn, Yn
    Ahn, Bhn, Chn, Dhn = Ah.value, Bh.value, Ch.value, Dh.value
    # recovery: N M^T = I - X Y
    R = In - Xn @ Yn
    U, sv, Vt = np.linalg.svd(R)
    info["recovery_cond"] = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    N = U * np.sqrt(sv)
    Mt = (np.sqrt(sv)[:, None] * Vt)  # M^T
    Dk = Dhn
    Ck = np.linalg.solve(Mt.T, (Chn - Dk @ C2 @ Yn).T).T  # (Ĉ - Dk C2 Y) M^-T
    Bk = np.linalg.solve(N, Bhn - Xn @ B2 @ Dk)
    inner = Ahn - N @ Bk @ C2 @ Yn - Xn @ B2 @ Ck @ Mt - Xn @ (A + B2 @ Dk @ C2) @ Yn
    Ak = np.linalg.solve(Mt.T, np.linalg.solve(N, inner).T).T
    info["K"] = (Ak, Bk, Ck, Dk)
    info["X_norm"] = float(np.linalg.norm(Xn, 2))
    info["Y_norm"] = float(np.linalg.norm(Yn, 2))
    return info
