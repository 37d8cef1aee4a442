"""Robust stability over the coupled arm inertia (paper eq. 19, Remark 3.2, Fig. 6a).

The plant's steering-wheel equation carries p = 1/(J_s + J_arm) ∈ [0, 1/J_s]; the
closed-loop matrix A'_cl(p) of eq. (19) is :func:`sysid.system.loops.closed_loop_p`,
formed with any linear controller on [θp,ref, θp, ωp, M_tb] given as matrices
(A_c, B_c, C_c, D_c) or as an object with ``.A .B .C .D`` (e.g.
:class:`~sysid.controllers.StateSpaceController`). p = 0 is the limit J_arm → ∞ (the
wheel stands still). This module sweeps that loop over J_arm.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sysid.frozen import freeze_fields
from sysid.system.loops import loop_matrix_p
from sysid.system.parameters import SteeringParameters


@dataclass(frozen=True)
class ArmInertiaSweep:
    """Closed-loop eigenvalues over J_arm (eq. 19).

    Attributes
    ----------
    J_arm : ndarray
        kg·m²; the last entry is ``inf`` (p = 0).
    eigenvalues : ndarray
        (len(J_arm), n_cl) complex.
    max_real : ndarray
    stable_up_to : float
        Largest J_arm of the grid up to which every loop is stable: the last grid point
        if all are (``inf`` when the grid ends with the limit p = 0); NaN if unstable at
        J_arm = 0.
    """

    J_arm: np.ndarray
    eigenvalues: np.ndarray
    max_real: np.ndarray
    stable_up_to: float

    def __post_init__(self) -> None:
        freeze_fields(self, ("J_arm", "eigenvalues", "max_real"))

    @property
    def robustly_stable(self) -> bool:
        return bool(np.all(self.max_real < 0))

    def summary(self) -> dict[str, Any]:
        return {"J_arm_max": float(self.J_arm[np.isfinite(self.J_arm)][-1]),
                "stable_up_to": self.stable_up_to,
                "robustly_stable": self.robustly_stable,
                "worst_max_real": float(np.max(self.max_real))}


def arm_inertia_sweep(params: SteeringParameters, controller: Any, *,
                      J_arm: np.ndarray | None = None, include_limit: bool = True,
                      tol: float = 0.0) -> ArmInertiaSweep:
    """Closed-loop eigenvalues on a log grid of J_arm (default 0 and 1e-4 … 10 kg·m²).

    A loop counts as stable if max Re λ < −``tol``; the controller's integrator is part
    of the loop and must be stabilized too. At the limit p = 0 the two wheel eigenvalues
    are at 0 for any controller (Remark 3.2: they converge to the origin); the limit is
    judged by the remaining eigenvalues.

    Parameters
    ----------
    params : SteeringParameters
    controller : tuple or object
        Any controller on [θp,ref, θp, ωp, M_tb]: proper matrices (see
        :func:`sysid.system.loops.controller_matrices`) or a controller object of
        :mod:`sysid.controllers`, the ideal PID of eq. (3) included
        (:func:`sysid.system.loops.loop_matrix_p`).
    J_arm : numpy.ndarray, optional
        Grid, kg·m² (ascending).
    include_limit : bool, default True
        Append J_arm = ∞ (p = 0).
    tol : float, default 0
        Required decay −max Re λ, rad/s.

    Returns
    -------
    ArmInertiaSweep

    References
    ----------
    Eq. (19), Remark 3.2.

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> k = (np.zeros((1, 1)), np.array([[1.0, -1.0, 0, 0]]), np.array([[8.0]]),
    ...      np.array([[5.0, -5.0, -0.48, 0.0]]))
    >>> arm_inertia_sweep(EPAS, k, J_arm=np.array([0.0, 0.057])).max_real.shape
    (3,)
    """
    grid = np.concatenate([[0.0], np.geomspace(1e-4, 10.0, 60)]) if J_arm is None else \
        np.asarray(J_arm, dtype=float)
    values = list(grid) + ([np.inf] if include_limit else [])
    eigs = []
    mr_list = []
    for ja in values:
        p = 0.0 if not np.isfinite(ja) else 1.0 / (params.J_s + ja)
        Acl = loop_matrix_p(params, controller, p)
        if p == 0.0:
            # the wheel block decouples (theta_s' = omega_s, omega_s' = 0): its two
            # eigenvalues sit at 0 for every controller; stability is that of the rest
            rest = np.linalg.eigvals(Acl[2:, 2:])
            eigs.append(np.concatenate([[0.0, 0.0], rest]))
            mr_list.append(float(np.max(rest.real)))
        else:
            e = np.linalg.eigvals(Acl)
            eigs.append(e)
            mr_list.append(float(np.max(e.real)))
    E = np.array(eigs)
    mr = np.array(mr_list)
    stable = mr < -tol
    if not stable[0]:
        up_to = float("nan")
    elif stable.all():
        up_to = float(values[-1])
    else:
        first_bad = int(np.argmin(stable))
        up_to = float(values[first_bad - 1])
    return ArmInertiaSweep(np.array(values), E, mr, up_to)


def driver_port_root_locus(params: SteeringParameters, controller: Any, *,
                           J_arm: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Root-locus data of the driver port ω̇s/M_s over J_arm ∈ [0, ∞) (Fig. 6a).

    The closed-loop poles of the port are the eigenvalues of A'_cl(p); returned with the
    J_arm grid (last entry ``inf``) as ``{"J_arm": (m,), "poles": (m, n) complex}``; the
    branches are sorted per grid point by imaginary part then real part.

    References
    ----------
    Eq. (19), Remark 3.2, Fig. 6a.

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> k = (np.zeros((1, 1)), np.array([[1.0, -1.0, 0, 0]]), np.array([[8.0]]),
    ...      np.array([[5.0, -5.0, -0.48, 0.0]]))
    >>> driver_port_root_locus(EPAS, k, J_arm=np.array([0.0, 0.057]))["poles"].shape
    (3, 5)
    """
    sweep = arm_inertia_sweep(params, controller, J_arm=J_arm)
    poles = np.array([np.sort_complex(e) for e in sweep.eigenvalues])
    return {"J_arm": sweep.J_arm, "poles": poles}
