"""The lower LFT of a plant with a controller, its H∞ norm, and the disc pole region.

Shared by the H∞ engines (:mod:`sysid.controllers.riccati`, :mod:`sysid.controllers.lmi`),
the one interface :func:`sysid.controllers.hinf.hinfsyn` that verifies their results, and
the structured design. Sign convention: the controller is ``u = K ν`` (positive feedback,
as SLICOT and python-control ``hinfsyn``), the closed loop is ``F_l(P, K)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sysid.errors import ParameterError, VerificationError


@dataclass(frozen=True)
class Disc:
    """LMI region |1 + h λ| ≤ 1 (explicit-Euler stability at step ``h``, Remark 3.1).

    Examples
    --------
    >>> Disc(1e-3).contains(np.array([0.0, -1.0, -2500.0]))
    array([ True,  True, False])
    """

    h: float = 1e-3

    def __post_init__(self) -> None:
        if not (np.isfinite(self.h) and self.h > 0):
            raise ParameterError(f"h: expected a finite step > 0 s, got {self.h!r}")

    def distance(self, eigs: np.ndarray) -> np.ndarray:
        """|1 + h λ| − 1 (≤ 0 inside)."""
        return np.abs(1.0 + self.h * np.asarray(eigs)) - 1.0

    def contains(self, eigs: np.ndarray, tol: float = 1e-12) -> np.ndarray:
        return self.distance(eigs) <= tol


# ---------------------------------------------------------------------------------------------
def lft_matrices(P, K, nmeas: int, ncon: int) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of the lower LFT F_l(P, K) with u = K ν (requires D22 = 0 or Dk = 0)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (K.A, K.B, K.C, K.D))
    nw = B.shape[1] - ncon
    nz = C.shape[0] - nmeas
    B1, B2 = B[:, :nw], B[:, nw:]
    C1, C2 = C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    nk = Ak.shape[0] if K.nstates else 0
    if nk == 0:
        Ak = np.zeros((0, 0))
        Bk = np.zeros((0, nmeas))
        Ck = np.zeros((ncon, 0))
    M = np.eye(ncon) - Dk @ D22
    if np.linalg.cond(M) > 1e12:
        raise VerificationError("closed loop is ill-posed: I - Dk D22 is singular")
    Mi = np.linalg.inv(M)
    # u = Mi (Ck xk + Dk (C2 x + D21 w))
    Nn = np.eye(nmeas) - D22 @ Dk
    Ni = np.linalg.inv(Nn)
    Acl = np.block([
        [A + B2 @ Mi @ Dk @ C2, B2 @ Mi @ Ck],
        [Bk @ Ni @ C2, Ak + Bk @ Ni @ D22 @ Ck],
    ])
    Bcl = np.vstack([B1 + B2 @ Mi @ Dk @ D21, Bk @ Ni @ D21])
    Ccl = np.hstack([C1 + D12 @ Mi @ Dk @ C2, D12 @ Mi @ Ck])
    Dcl = D11 + D12 @ Mi @ Dk @ D21
    return Acl, Bcl, Ccl, Dcl


def hinf_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, *,
              dt: float | None = None, tol: float = 1e-10) -> tuple[float, float]:
    """H∞ norm and peak frequency (rad/s, or rad/sample if discrete) by SLICOT ab13dd.

    The system must be stable (checked by the caller); ``inf`` for a pole on the boundary.
    """
    import slycot

    n = A.shape[0]
    m = B.shape[1]
    p = C.shape[0]
    if n == 0:
        return float(np.linalg.norm(D, 2)), 0.0
    dico = "C" if dt is None else "D"
    gpeak, fpeak = slycot.ab13dd(dico, "I", "N", "D", n, m, p, A, np.eye(n), B, C, D, tol)
    return float(np.ravel(gpeak)[0]), float(np.ravel(fpeak)[0])


def closed_loop_check(P, K, nmeas: int, ncon: int, *, dt: float | None = None
                      ) -> tuple[float, float, np.ndarray]:
    """(‖F_l(P,K)‖∞, max real part (or max |z| − 1 if discrete), closed-loop poles)."""
    Acl, Bcl, Ccl, Dcl = lft_matrices(P, K, nmeas, ncon)
    poles = np.linalg.eigvals(Acl) if Acl.size else np.zeros(0, complex)
    margin = float(np.max(poles.real)) if dt is None else float(np.max(np.abs(poles)) - 1.0)
    if poles.size == 0:
        margin = -np.inf
    if margin >= 0:
        return float("inf"), margin, poles
    g, _ = hinf_norm(Acl, Bcl, Ccl, Dcl, dt=dt)
    return g, margin, poles
