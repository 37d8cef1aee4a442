"""Controller reduction and discretization (section III-B, Remark 3.1).

* :func:`balanced_residualization`: balanced residualization with matched DC gain
  (Skogestad & Postlethwaite 2005, sec. 11.4) of a stable controller, via SLICOT ab09ad
  (python-control ``balred(..., method="matchdc")``).
* :func:`implementable`: K0 on ν = [∫e, ė, −(M_tb + d2)] → the controller on
  [θp,ref, θp, ωp, M_tb] with the integrator and W_f inside (order(K0) + 2 states).
* :func:`euler`: A_d = I + hA, B_d = hB (explicit Euler, step h).
"""

from __future__ import annotations

import numpy as np

from sysid.errors import ParameterError, VerificationError


def balanced_truncation(K, order: int):
    """Balanced truncation of a stable ``control.StateSpace`` (square-root algorithm)."""
    import control

    if order >= _check_stable(K, "balanced truncation"):
        return K
    D = np.atleast_2d(np.asarray(K.D, dtype=float))
    Ab, Bb, Cb, _ = _balance(*(np.atleast_2d(np.asarray(m, dtype=float)) for m in (K.A, K.B, K.C)))
    return control.ss(Ab[:order, :order], Bb[:order], Cb[:, :order], D)


def _check_stable(K, what: str) -> int:
    """K's order; VerificationError if K is not stable (balanced reduction needs it)."""
    poles = np.linalg.eigvals(np.asarray(K.A))
    if np.max(poles.real) >= 0:
        raise VerificationError(
            f"{what}: controller not stable (max Re {np.max(poles.real):.3g})")
    return K.nstates


def reduce(K, order: int, method: str = "residualization"):
    """Balanced ``"residualization"`` (DC matched) or ``"truncation"`` to ``order`` states."""
    if method == "residualization":
        return balanced_residualization(K, order)
    if method == "truncation":
        return balanced_truncation(K, order)
    raise ParameterError(f"reduction method: expected 'residualization' or 'truncation', got "
                     f"{method!r}")


def balanced_residualization(K, order: int):
    """Balanced residualization (DC matched) of a stable ``control.StateSpace`` to ``order``.

    Raises
    ------
    VerificationError
        If K is not stable (balanced reduction needs a stable system).
    """
    import control

    if order >= _check_stable(K, "balanced residualization"):
        return K
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (K.A, K.B, K.C, K.D))
    Ab, Bb, Cb, hsv = _balance(A, B, C)
    r = order
    A11, A12, A21, A22 = Ab[:r, :r], Ab[:r, r:], Ab[r:, :r], Ab[r:, r:]
    B1, B2, C1, C2 = Bb[:r], Bb[r:], Cb[:, :r], Cb[:, r:]
    # singular perturbation (x2' = 0): DC gain matched exactly
    S = np.linalg.solve(A22, np.hstack([A21, B2]))
    Ar = A11 - A12 @ S[:, :r]
    Br = B1 - A12 @ S[:, r:]
    Cr = C1 - C2 @ S[:, :r]
    Dr = D - C2 @ S[:, r:]
    return control.ss(Ar, Br, Cr, Dr)


def _balance(A: np.ndarray, B: np.ndarray, C: np.ndarray):
    """Square-root balanced realization (Laub et al.) with Hankel singular values."""
    import scipy.linalg

    # pre-scale the states (diagonal similarity) so the Lyapunov solves are well conditioned
    _, (sc, _p) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    T0 = np.diag(sc)
    T0i = np.diag(1.0 / sc)
    A, B, C = T0i @ A @ T0, T0i @ B, C @ T0
    Wc = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = scipy.linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    Wc, Wo = 0.5 * (Wc + Wc.T), 0.5 * (Wo + Wo.T)
    Lc = _psd_factor(Wc)
    Lo = _psd_factor(Wo)
    U, hsv, Vt = np.linalg.svd(Lo.T @ Lc)
    keep = hsv > hsv[0] * 1e-14
    U, hsv, Vt = U[:, keep], hsv[keep], Vt[keep]
    Sih = np.diag(hsv ** -0.5)
    T = Lc @ Vt.T @ Sih          # x = T xb
    Ti = Sih @ U.T @ Lo.T        # xb = Ti x
    return Ti @ A @ T, Ti @ B, C @ T, hsv


def _psd_factor(W: np.ndarray) -> np.ndarray:
    """L with W ≈ L Lᵀ for a symmetric positive semidefinite W (eigen-decomposition)."""
    w, V = np.linalg.eigh(W)
    w = np.clip(w, 0.0, None)
    return V * np.sqrt(w)


def implementable(K0, T_f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of the controller on [θp,ref, θp, ωp, M_tb] → M_mot.

    States [x_K0, x_int, x_f]: ẋ_int = θp,ref − θp (the integrator on ν1), W_f(s) =
    s/(1 + T_f s) as ẋ_f = (θp,ref − x_f)/T_f with output (θp,ref − x_f)/T_f;
    ν = [x_int, (θp,ref − x_f)/T_f − ωp, −M_tb]; M_mot = K0 ν (u = K ν convention).
    """
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (K0.A, K0.B, K0.C,
                                                                            K0.D))
    nk = K0.nstates
    if nk == 0:
        Ak, Bk, Ck = np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((1, 0))
    As = np.array([[0.0, 0.0], [0.0, -1.0 / T_f]])
    Bs = np.array([[1.0, -1.0, 0.0, 0.0], [1.0 / T_f, 0.0, 0.0, 0.0]])
    Cs = np.array([[1.0, 0.0], [0.0, -1.0 / T_f], [0.0, 0.0]])
    Dn = np.array([[0.0, 0.0, 0.0, 0.0], [1.0 / T_f, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0, -1.0]])
    A = np.block([[Ak, Bk @ Cs], [np.zeros((2, nk)), As]])
    B = np.vstack([Bk @ Dn, Bs])
    C = np.hstack([Ck, Dk @ Cs])
    D = Dk @ Dn
    return A, B, C, D
