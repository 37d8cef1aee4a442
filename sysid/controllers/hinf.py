"""One interface to the H∞ synthesis engines: ``hinfsyn(P, nmeas, ncon, method=...)``.

Engines
-------
``"riccati"``
    SLICOT (via slycot): γ bisection over ``sb10fd`` (continuous) or ``sb10dd``
    (discrete), each candidate accepted only after its closed loop is re-checked
    (stable, ‖T_zw‖∞ ≤ γ by ``ab13dd``). With ``region=Disc(h)`` the problem is solved
    exactly on the image of the disc under λ = μ/(1 − hμ/2)
    (:func:`sysid.controllers.riccati.disc_to_lhp`).
``"lmi"``
    Gahinet & Apkarian (1994) solved by Clarabel directly, its conic form built by hand
    (:mod:`sysid.controllers.lmi`; cvxpy is not used),
    scaled, re-balanced and checked against the Riccati γ*; the disc through the same
    exact map, or (``region_form="chilali"``) the region LMI of Chilali & Gahinet (1996).

Every result is verified independently: the closed loop is formed again from the
returned controller and the plant given in ``check_plant`` (default ``P``), its poles
are computed and its H∞ norm is recomputed with SLICOT ``ab13dd``. A result that fails
its check raises :class:`~sysid.errors.VerificationError`; it is never returned.

Sign convention: the controller is ``u = K ν`` (positive feedback, as SLICOT and
python-control ``hinfsyn``), the closed loop is the lower LFT ``F_l(P, K)``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.blas import one_blas_thread
from sysid.controllers import lmi, riccati
from sysid.controllers.lft import Disc, closed_loop_check, hinf_norm, lft_matrices
from sysid.errors import ParameterError, VerificationError
from sysid.frozen import freeze_fields

__all__ = ["Disc", "HinfResult", "closed_loop_check", "hinf_norm", "hinfsyn", "lft_matrices"]


@dataclass(frozen=True)
class HinfResult:
    """Verified result of :func:`hinfsyn`.

    Attributes
    ----------
    controller : control.StateSpace
        K with u = K ν (continuous unless ``discrete``).
    gamma_design : float
        γ the engine certified (bisection bound or LMI optimum).
    gamma_achieved : float
        ‖F_l(P_check, K)‖∞ recomputed by SLICOT ab13dd.
    method, status : str
    solve_time_s : float
    closed_loop_poles, controller_poles : ndarray
    region : Disc or None
    discrete_dt : float or None
        Sampling time if the problem was discrete.
    info : Mapping
        Engine details (bisection steps, solver statuses, recovery conditioning, …),
        read-only.
    """

    controller: Any
    gamma_design: float
    gamma_achieved: float
    method: str
    status: str
    solve_time_s: float
    closed_loop_poles: np.ndarray
    controller_poles: np.ndarray
    region: Disc | None = None
    discrete_dt: float | None = None
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        freeze_fields(self, ("closed_loop_poles", "controller_poles", "info"))

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary."""
        cl = self.closed_loop_poles
        return {
            "method": self.method, "status": self.status,
            "gamma_design": float(self.gamma_design),
            "gamma_achieved": float(self.gamma_achieved),
            "solve_time_s": float(self.solve_time_s),
            "order": int(self.controller.nstates),
            "max_real_closed_loop": float(np.max(cl.real)) if cl.size else None,
            "region": None if self.region is None else {"disc_h": self.region.h},
            "info": {k: v for k, v in self.info.items() if _json_scalar(v)},
        }


def _json_scalar(v: Any) -> bool:
    return isinstance(v, str | int | float | bool | type(None))


# ---------------------------------------------------------------------------------------------
# the one interface
# ---------------------------------------------------------------------------------------------
def hinfsyn(P, nmeas: int, ncon: int, *, method: str = "lmi", region: Disc | None = None,
            check_plant=None, gamma_rtol: float = 1e-4, gamma_max: float = 1e7,
            verify_rtol: float = 1e-3, **options: Any) -> HinfResult:
    """H∞ (sub)optimal output-feedback synthesis with an independent re-check.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant, inputs [w, u], outputs [z, ν]; continuous (``P.dt == 0``) or
        discrete.
    nmeas, ncon : int
        Number of measurements ν (last outputs) and controls u (last inputs).
    method : {"lmi", "riccati"}
        Engine (see module docstring).
    region : Disc, optional
        Closed-loop pole region |1 + hλ| ≤ 1 (continuous plants only).
    check_plant : control.StateSpace, optional
        Plant on which γ achieved is recomputed (e.g. eq. 16 without regularization:
        same states and control/measurement channels, a subset of w and z).
        Default ``P``.
    gamma_rtol : float
        Relative accuracy of the γ search.
    gamma_max : float
        Largest γ tried before :class:`InfeasibleError`.
    verify_rtol : float
        Accept when γ achieved on ``P`` ≤ γ design·(1 + verify_rtol).
    **options
        Engine options (LMI: ``options=LmiOptions(...)`` or its fields as keywords,
        ``backoff``, ``scale``, ``solver_opts``, …; see :func:`sysid.controllers.lmi.lmi_hinf`).

    Returns
    -------
    HinfResult

    Raises
    ------
    InfeasibleError
        No stabilizing controller with γ ≤ ``gamma_max`` was found / the solver failed.
    VerificationError
        The controller failed its independent check (unstable, or norm above γ design).

    References
    ----------
    Glover & Doyle (1988); Gahinet & Apkarian (1994); Chilali & Gahinet (1996).

    Examples
    --------
    >>> import control
    >>> g = control.tf([200], [0.025, 1.01, 10.1, 1])  # noqa: doctest small
    >>> P = control.augw(g, control.tf([1/1.5, 10], [1, 1e-3]), control.tf([1], [1]))
    >>> res = hinfsyn(P, 1, 1, method="riccati")
    >>> round(res.gamma_achieved, 2) <= round(res.gamma_design, 2) + 0.01
    True
    """
    t0 = time.perf_counter()
    dt = None if (P.dt in (0, None) or P.dt is False) else float(P.dt)
    if dt is not None and P.dt is True:
        raise ParameterError("P.dt: a discrete plant needs a numeric sampling time")
    if region is not None and dt is not None:
        raise ParameterError("region: only for continuous plants")
    if method not in ("lmi", "riccati"):
        raise ParameterError(f"method: expected 'lmi' or 'riccati', got {method!r}")
    # One BLAS thread: these matrices are small (n ≲ 30), where threads only add
    # synchronization (measured: docs/hinf-reproduction.md), and the rounding, hence γ,
    # then does not depend on the thread count.
    with one_blas_thread(slycot=True):
        if method == "riccati":
            K, gamma, info = riccati.riccati_hinf(P, nmeas, ncon, region=region,
                                                  rtol=gamma_rtol, gamma_max=gamma_max,
                                                  **options)
        else:
            K, gamma, info = lmi.lmi_hinf(P, nmeas, ncon, region=region, gamma_max=gamma_max,
                                          **options)
        elapsed = time.perf_counter() - t0
        return _verified(P, K, gamma, info, nmeas, ncon, method, region, dt, check_plant,
                         verify_rtol, elapsed)


def _verified(P, K, gamma, info, nmeas, ncon, method, region, dt, check_plant, verify_rtol,
              elapsed) -> HinfResult:
    """The independent check of :func:`hinfsyn`: raise, or wrap the result."""
    g_syn, margin, poles = closed_loop_check(P, K, nmeas, ncon, dt=dt)
    if not margin < 0:
        raise VerificationError(
            f"{method}: closed loop not stable (max {'Re' if dt is None else '|z|-1'} "
            f"{margin:.3g}); controller rejected")
    if not g_syn <= gamma * (1 + verify_rtol):
        raise VerificationError(
            f"{method}: recomputed norm {g_syn:.6g} exceeds design gamma {gamma:.6g}")
    if region is not None and not np.all(region.contains(poles, tol=1e-9)):
        worst = float(np.max(region.distance(poles)))
        raise VerificationError(f"{method}: closed-loop pole outside the disc by {worst:.3g}")
    Pc = P if check_plant is None else check_plant
    if Pc is P:
        g_ach, poles_c = g_syn, poles
    else:
        g_ach, margin_c, poles_c = closed_loop_check(Pc, K, nmeas, ncon, dt=dt)
        if not margin_c < 0:
            raise VerificationError(
                f"{method}: closed loop on check_plant not stable (max Re {margin_c:.3g})")
        if not g_ach <= gamma * (1 + verify_rtol):
            raise VerificationError(
                f"{method}: norm on check_plant {g_ach:.6g} exceeds design gamma {gamma:.6g}")
    info = dict(info)
    info["gamma_on_synthesis_plant"] = g_syn
    kp = np.linalg.eigvals(np.asarray(K.A)) if K.nstates else np.zeros(0, complex)
    return HinfResult(
        controller=K, gamma_design=float(gamma), gamma_achieved=float(g_ach), method=method,
        status=str(info.get("status", "verified")), solve_time_s=elapsed,
        closed_loop_poles=poles_c, controller_poles=kp, region=region, discrete_dt=dt,
        info=info,
    )

