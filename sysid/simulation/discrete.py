"""Exact sampled-data simulation: ZOH plant, discrete controller, sensors in the loop.

* :func:`zoh` (the one ZOH of the project, :func:`sysid.system.loops.zoh`, re-exported
  here for the simulation's public namespace) discretizes the continuous plant exactly
  for a zero-order-held input.
* :func:`lsim_modal` runs a discrete LTI system on a whole input record at
  once: in modal coordinates every mode is a first-order recursion, done by
  ``scipy.signal.lfilter`` (compiled), so nothing loops in Python.
* :func:`build_kernel` generates, for one set of matrices, a step loop in plain
  Python with every matrix entry inlined as a constant and zero entries
  dropped. It carries what is not linear — quantizers, the one-sample sensor
  delay, the regularized Coulomb friction — and the discrete controller; it
  runs at a few microseconds per 1 ms step (hundreds of times faster than
  real time).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.signal

from sysid.system.loops import zoh

__all__ = ["MODAL_COND_MAX", "LoopSpec", "build_kernel", "lsim_modal", "zoh"]

#: Largest eigenvector condition number for which the modal recursion is used.
MODAL_COND_MAX = 1e8


def lsim_modal(Ad: np.ndarray, Bd: np.ndarray, u: np.ndarray) -> np.ndarray:
    """States of x[k+1] = Ad x[k] + Bd u[k] from x[0] = 0, for a whole record at once.

    Parameters
    ----------
    Ad, Bd : numpy.ndarray
        (n, n), (n, m).
    u : numpy.ndarray
        (N, m) inputs.

    Returns
    -------
    numpy.ndarray
        (N, n) states x[0] … x[N−1].

    Notes
    -----
    Ad = V Λ V⁻¹; each modal coordinate obeys z[k+1] = λ z[k] + w[k] with
    w = V⁻¹ Bd u, a one-pole filter applied by ``scipy.signal.lfilter``. When
    Ad is close to defective (cond(V) > 1e8) the plain recursion is used.
    """
    Ad = np.asarray(Ad, dtype=float)
    Bd = np.asarray(Bd, dtype=float)
    u = np.asarray(u, dtype=float).reshape(len(u), -1)
    n = Ad.shape[0]
    lam, V = np.linalg.eig(Ad)
    if np.linalg.cond(V) > MODAL_COND_MAX:
        return _lsim_loop(Ad, Bd, u)
    W = u @ np.linalg.solve(V, Bd.astype(complex)).T  # (N, n) modal inputs
    Z = np.empty_like(W)
    for i in range(n):
        Z[:, i] = scipy.signal.lfilter([0.0, 1.0], [1.0, -lam[i]], W[:, i])
    X = Z @ V.T
    return np.ascontiguousarray(X.real)


def _lsim_loop(Ad: np.ndarray, Bd: np.ndarray, u: np.ndarray) -> np.ndarray:
    X = np.zeros((u.shape[0], Ad.shape[0]))
    Bu = u @ Bd.T
    for k in range(u.shape[0] - 1):
        X[k + 1] = Ad @ X[k] + Bu[k]
    return X


# -- generated step loop ------------------------------------------------------------------------


def _lin(coeffs: Sequence[float], names: Sequence[str]) -> str:
    terms = [f"{float(c)!r} * {v}" for c, v in zip(coeffs, names, strict=True) if c != 0.0]
    return " + ".join(terms) if terms else "0.0"


def _quant(expr: str, q: float) -> str:
    return f"round(({expr}) / {q!r}) * {q!r}" if q > 0.0 else f"({expr})"


@dataclass(frozen=True)
class LoopSpec:
    """Everything the generated step loop inlines.

    Plant: x[k+1] = Ad x[k] + Bd [M_arm, M_load, M_mot + M_fric][k], true outputs
    y = C x = [ωs, θp, ωp, M_tb]. Measurements m = Q(y + n) (noise on θp and
    M_tb), optionally one sample late. Controller (if given): inputs
    [r, ṙ, r̈, θp_m, ωp_m, M_tb_m] -> M_mot; otherwise M_mot is the given
    open-loop record. The motor torque is quantized to ``q_u`` and applied.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    q_y: tuple[float, float, float, float]  # ωs, θp, ωp, M_tb
    q_u: float
    delay: bool
    Ak: np.ndarray | None = None
    Bk: np.ndarray | None = None
    Ck: np.ndarray | None = None
    Dk: np.ndarray | None = None
    friction_torque: float = 0.0
    friction_omega_eps: float = 1.0


def build_kernel(spec: LoopSpec):
    """Generate and compile the step loop for ``spec``.

    Returns
    -------
    callable
        ``kernel(N, ext, load, n_th, n_tb)`` with ``ext`` the list of
        open-loop motor torques (open loop) or a tuple of three lists (r, ṙ, r̈)
        (closed loop), ``load`` the rack-load list, ``n_th``/``n_tb`` the sensor
        noise lists; returns lists (u, m_ws, m_th, m_wp, m_tb, y_ws, y_th, y_wp, y_tb).
    """
    n = spec.Ad.shape[0]
    xs = [f"x{i}" for i in range(n)]
    closed = spec.Ak is not None
    lines = [
        "def kernel(N, ext, load, n_th, n_tb):",
        "    tanh = _tanh",
    ]
    lines.append("    " + " = ".join(xs) + " = 0.0")
    if closed:
        nk = spec.Ak.shape[0]
        ks = [f"k{i}" for i in range(nk)]
        if nk:
            lines.append("    " + " = ".join(ks) + " = 0.0")
        lines.append("    r_l, rd_l, rdd_l = ext")
    else:
        nk, ks = 0, []
        lines.append("    u_l = ext")
    lines.append("    p0 = p1 = p2 = p3 = 0.0")
    outs = ["o_u", "o_m0", "o_m1", "o_m2", "o_m3", "o_y0", "o_y1", "o_y2", "o_y3"]
    lines.append("    " + "; ".join(f"{o} = [0.0] * N" for o in outs))
    lines.append("    for i in range(N):")
    body = []
    for j in range(4):
        body.append(f"y{j} = {_lin(spec.C[j], xs)}")
    noise = {1: "n_th[i]", 3: "n_tb[i]"}
    for j in range(4):
        arg = f"y{j} + {noise[j]}" if j in noise else f"y{j}"
        body.append(f"m{j} = {_quant(arg, spec.q_y[j])}")
    if spec.delay:
        body.append("m0, p0 = p0, m0")
        body.append("m1, p1 = p1, m1")
        body.append("m2, p2 = p2, m2")
        body.append("m3, p3 = p3, m3")
    if closed:
        v = ["r_l[i]", "rd_l[i]", "rdd_l[i]", "m1", "m2", "m3"]
        u_expr = _lin(list(spec.Ck[0]) + list(spec.Dk[0]), ks + v)
        body.append(f"u = {_quant(u_expr, spec.q_u)}")
        for i in range(nk):
            body.append(f"kn{i} = {_lin(list(spec.Ak[i]) + list(spec.Bk[i]), ks + v)}")
        if nk:
            body.append(", ".join(ks) + " = " + ", ".join(f"kn{i}" for i in range(nk)))
    else:
        body.append("u = u_l[i]")
    if spec.friction_torque > 0.0:
        body.append(
            f"ua = u - {spec.friction_torque!r} * tanh(y2 / {spec.friction_omega_eps!r})"
        )
    else:
        body.append("ua = u")
    inputs = ["load[i]", "ua"]  # M_arm = 0: free wheel or an arm inertia without arm torque
    for i in range(n):
        body.append(f"xn{i} = {_lin(list(spec.Ad[i]) + list(spec.Bd[i, 1:]), xs + inputs)}")
    body.append(", ".join(xs) + " = " + ", ".join(f"xn{i}" for i in range(n)))
    body.append("o_u[i] = u")
    for j in range(4):
        body.append(f"o_m{j}[i] = m{j}; o_y{j}[i] = y{j}")
    lines += ["        " + b for b in body]
    lines.append("    return " + ", ".join(outs))
    source = "\n".join(lines) + "\n"
    namespace: dict = {"_tanh": math.tanh}
    exec(compile(source, "<sysid.simulation kernel>", "exec"), namespace)  # noqa: S102
    kernel = namespace["kernel"]
    kernel.source = source
    return kernel
