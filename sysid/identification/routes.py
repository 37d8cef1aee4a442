"""Closed-loop identification with a known controller (paper section II-B, FFb).

Two routes, both with the controller as the two-degree-of-freedom pair
u = C_r r − C_y·y of :func:`sysid.controllers.base.two_dof_response` (the
discrete controller as executed on the rig, evaluated at z = e^{jωT}):

* **indirect** — the measured closed-loop responses T = y/r are turned into
  plant responses, G = T / (C_r − C_y·T) (u/r = C_r − C_y·T, since
  u = C_r r − C_y y), and the plant channels are fitted as in open loop
  (:func:`indirect_fit_data`);
* **direct** — the model and the known controller form the closed loop,
  y/r = G·C_r / (1 + C_y·G), fitted to the measured T
  (:class:`ClosedLoopGreyBox`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.errors import FitError, ParameterError
from sysid.identification.data import ChannelData, FitData
from sysid.identification.greybox import GreyBoxModel, ParameterSpec, Sampling

__all__ = [
    "STEERING_LOOP_CHANNELS",
    "ClosedLoopGreyBox",
    "NodeRatios",
    "controller_model",
    "controller_pair",
    "controller_residual",
    "indirect_fit_data",
    "indirect_response",
]

#: Closed-loop channel per plant channel of the steering loop (reference θp,ref).
STEERING_LOOP_CHANNELS = {
    "G23": "theta_p/theta_p_ref",
    "G33": "omega_p/theta_p_ref",
    "G43": "M_tb/theta_p_ref",
}
STEERING_INPUT_CHANNEL = "M_mot/theta_p_ref"
#: The routes as recorded in ``FitData.info["route"]`` (with ``info["controller_model"]``).
INDIRECT_ROUTE = "indirect: G = T / (C_r - C_y T)"
DIRECT_ROUTE = "direct: y/r = G C_r / (1 + C_y G)"

ControllerPair = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def controller_pair(controller: Any, dt: float | None = 1e-3, method: str = "euler"
                    ) -> ControllerPair:
    """(C_r, C_y) of a :mod:`sysid.controllers` controller as a function of ``freq_hz``.

    ``dt`` None: the continuous controller; else its discrete form (``method``,
    the rig's explicit Euler by default; ``"euler_updated"``: the Euler form whose
    integral and ω_p low-pass are updated before the output,
    :meth:`~sysid.controllers.ClassicalPosition.euler_matrices`).

    Examples
    --------
    >>> from sysid.controllers import ClassicalPosition
    >>> c = ClassicalPosition(beta0=15, beta1=5, beta2=0.325, beta3=0.00035,
    ...                       omega_filter_hz=15.0, reference_derivatives="filtered")
    >>> f = np.array([1.0, 10.0])
    >>> C_r, C_y = controller_pair(c)(f)
    >>> C_r2, C_y2 = controller_pair(c, method="euler_updated")(f)
    >>> bool(np.allclose(C_r2 - C_r, 15 * 1e-3))  # β0·dt·z/(z-1) - β0·dt/(z-1)
    True
    """
    from sysid.controllers.base import Controller, two_dof_response

    if not isinstance(controller, Controller):
        raise ParameterError(f"controller: expected a sysid controller, got {controller!r}")
    if dt is not None and method == "euler_updated":
        if not hasattr(controller, "euler_matrices"):
            raise ParameterError(
                f"method 'euler_updated': defined for the classical controllers, got "
                f"{controller.name}")

        def updated(freq_hz: np.ndarray):
            return _euler_updated_pair(controller, freq_hz, dt)

        return updated

    def pair(freq_hz: np.ndarray):
        return two_dof_response(controller, freq_hz, dt=dt, method=method)

    return pair


def _euler_updated_pair(controller: Any, freq_hz: np.ndarray, dt: float):
    """(C_r, C_y) of ``controller.euler_matrices(dt, "euler_updated")`` at z = e^{jωdt}."""
    from sysid.system.loops import transfer_matrix
    from sysid.system.model import check_freq_hz

    f = check_freq_hz(freq_hz)
    derivative_inputs = not controller.realization().is_proper
    A, B, C, D = controller.euler_matrices(dt, "euler_updated",
                                           derivative_inputs=derivative_inputs)
    z = np.exp(2j * np.pi * f * dt)
    H = transfer_matrix(A, B, C, D, z)[:, 0].T if A.shape[0] else \
        np.repeat(D.T, f.size, axis=1).astype(complex)
    if derivative_inputs:
        s = 2j * np.pi * f
        return H[0] + s * H[1] + s**2 * H[2], -H[3:]
    return H[0], -H[1:]


def _difference_output(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                       v: np.ndarray) -> np.ndarray:
    """The first output of x[k+1] = A x[k] + B v[k], y[k] = C x[k] + D v[k] from x[0] = 0.

    ``scipy.signal.dlsim``'s loop, written out with its arithmetic (the same products in
    the same order: equal to the bit): dlsim is itself a Python loop, and importing
    ``scipy.signal`` for it cost ≈ 0.4 s of every ``sysid fit`` of a closed-loop log.
    """
    n = v.shape[0]
    x = np.zeros((n, A.shape[0]))
    y = np.zeros((n, C.shape[0]))
    for i in range(n - 1):
        x[i + 1, :] = np.dot(A, x[i, :]) + np.dot(B, v[i, :])
        y[i, :] = np.dot(C, x[i, :]) + np.dot(D, v[i, :])
    y[n - 1, :] = np.dot(C, x[n - 1, :]) + np.dot(D, v[n - 1, :])
    return y[:, 0]


def controller_residual(controller: Any, signals: np.ndarray, m_mot: np.ndarray, dt: float,
                        method: str = "euler") -> float:
    """How well a discrete controller reproduces a logged M_mot: ‖û − u‖ / ‖u‖.

    û is the controller's Euler form (``method``, :func:`controller_pair`) run over the
    logged [θp,ref, θp, ωp, M_tb] from rest; the relative RMS difference is 0 (to
    rounding) when the model is the controller that ran, whatever the plant or the
    noise, since the controller sees exactly what was logged.

    Parameters
    ----------
    controller : ClassicalPosition or StaticTorqueFeedback
        A proper controller (filtered ω_p and reference derivatives).
    signals : ndarray (n, 4)
        θp,ref, θp, ωp, M_tb on the controller's grid.
    m_mot : ndarray (n,)
        The logged motor torque.
    dt : float
        The controller's step, s (the log's sample time).
    method : {"euler", "euler_updated"}

    Returns
    -------
    float
        NaN when the controller has no Euler form to run (improper, or not classical).

    Examples
    --------
    >>> import scipy.signal
    >>> from sysid.controllers import ClassicalPosition
    >>> c = ClassicalPosition(beta0=15, beta1=5, beta2=0.325, beta3=0.00035,
    ...                       omega_filter_hz=15.0, reference_derivatives="filtered")
    >>> v = np.cumsum(np.random.default_rng(0).standard_normal((2000, 4)), axis=0) * 1e-3
    >>> _, u, _ = scipy.signal.dlsim((*c.euler_matrices(1e-3), 1e-3), v)
    >>> controller_residual(c, v, u[:, 0], 1e-3) < 1e-12
    True
    >>> controller_residual(c, v, u[:, 0], 1e-3, "euler_updated") > 1e-4
    True
    """
    if not hasattr(controller, "euler_matrices") or not controller.realization().is_proper:
        return float("nan")
    u = np.asarray(m_mot, dtype=float)
    A, B, C, D = controller.euler_matrices(dt, method)
    if A.shape[0]:
        uh = _difference_output(A, B, C, D, np.asarray(signals, dtype=float))
    else:
        uh = np.asarray(signals, dtype=float) @ D[0]
    norm = float(np.linalg.norm(u))
    return float(np.linalg.norm(uh - u) / norm) if norm > 0 else float("nan")


#: Relative M_mot residual under which a controller model counts as the one that ran.
CONTROLLER_MATCH_TOLERANCE = 1e-6


def controller_model(controller: Any, signals: np.ndarray | None, m_mot: np.ndarray | None,
                     dt: float, method: str, source: str) -> dict[str, Any]:
    """The discrete controller model a closed-loop route takes, checked against M_mot.

    The declared ``method`` is kept when it reproduces the logged M_mot
    (:func:`controller_residual` at most :data:`CONTROLLER_MATCH_TOLERANCE`, or when
    nothing can be checked); otherwise the Euler form that reproduces it best is
    taken, if it does so at least ten times better than the declared one. The
    routes then invert (indirect) or close (direct) the loop with the controller
    that ran: a one-sample difference on the integral and the ω_p low-pass alone
    biased J_p by +36 % and b_p by +22 % on a noise-free FFb sweep.

    Parameters
    ----------
    controller : Controller
    signals : ndarray (n, 4) or None
        Logged θp,ref, θp, ωp, M_tb (None: no check).
    m_mot : ndarray (n,) or None
        Logged M_mot (None: no check).
    dt : float
        Controller step, s; checked only when it is the log's step (the caller's
        ``signals`` are on the controller's grid).
    method : str
        The declared discretization.
    source : str
        Where ``dt`` and ``method`` came from (``"gains file"``, ``"log metadata"``,
        ``"default"``).

    Returns
    -------
    dict
        JSON-safe: ``type``, ``label``, the spec, ``dt``, ``method``,
        ``declared_method``, ``source``, ``m_mot_residual`` per method checked (None
        when not checked), ``matched`` (True/False, None when not checked).

    Examples
    --------
    >>> from sysid.controllers import ClassicalPosition
    >>> c = ClassicalPosition(beta0=15, beta1=5, beta2=0.325, beta3=0.00035)
    >>> m = controller_model(c, None, None, 1e-3, "euler", "default")
    >>> m["method"], m["matched"], m["label"]
    ('euler', None, 'classical')
    """
    from sysid.controllers.classical import EULER_METHODS

    out: dict[str, Any] = {"type": controller.spec_type, "label": controller.label,
                           "spec": controller.to_spec(), "dt": float(dt), "method": method,
                           "declared_method": method, "source": source,
                           "m_mot_residual": None, "matched": None}
    if signals is None or m_mot is None or not hasattr(controller, "euler_matrices") \
            or method not in EULER_METHODS:
        return out
    res = {m: controller_residual(controller, signals, m_mot, dt, m) for m in EULER_METHODS}
    if not all(np.isfinite(v) for v in res.values()):
        return out
    out["m_mot_residual"] = res
    best = min(res, key=res.get)
    if res[method] > CONTROLLER_MATCH_TOLERANCE and res[best] < 0.1 * res[method]:
        out["method"] = best
    out["matched"] = bool(res[out["method"]] <= CONTROLLER_MATCH_TOLERANCE)
    return out


def indirect_response(T: np.ndarray, C_r: np.ndarray, C_y: np.ndarray) -> np.ndarray:
    """Plant responses from closed-loop ones: G = T / (C_r − C_y·T).

    Parameters
    ----------
    T : complex array (m, n)
        Measured y/r for the m controller measurements.
    C_r : complex array (n,)
    C_y : complex array (m, n)

    Returns
    -------
    complex array (m, n): y/u.

    Examples
    --------
    >>> G = np.array([[2.0 + 0j]]); C = np.array([3.0 + 0j])
    >>> T = G * C / (1 + C * G[0])
    >>> bool(np.isclose(indirect_response(T, C, C[None, :])[0, 0], 2.0))
    True
    """
    S = C_r - np.sum(C_y * T, axis=0)
    return T / S


@dataclass(frozen=True)
class NodeRatios:
    """A sweep estimate's ratios Y/U at its kernel's DFT bins (``frf.sweep_ratios``).

    ``ratios[channel]`` is (n, n_taps) over ``nodes_hz`` (n, n_taps) for the points of
    ``grid_hz`` (n,); a point of the estimate is ``Σ_o weight·ratio``.
    """

    grid_hz: np.ndarray
    nodes_hz: np.ndarray
    weight: np.ndarray
    ratios: Mapping[str, np.ndarray]


def indirect_fit_data(
    closed: FitData,
    pair: ControllerPair,
    *,
    loop_channels: dict[str, str] | None = None,
    max_amplification: float | None = 30.0,
    nodes: NodeRatios | None = None,
) -> FitData:
    """Plant FitData (e.g. G23, G33, G43) from closed-loop FitData (y/r channels).

    Every measurement the controller feeds back must be measured (its T
    channel present), on one common grid. The variance is propagated to first
    order by ``frf.closed_loop.indirect_from_frf``.

    ``nodes`` (a sweep estimate's ratios at its DFT bins): the plant is taken out
    of the loop bin by bin, G = T/(C_r − C_y·T) at every bin, and then averaged
    with the estimate's kernel — so the plant estimate is seen through the kernel
    the model is (``Sampling.kernel_hz``). The inversion of the kernel's average
    is not the average of the inversion: the difference, ½σ² of the map's
    curvature, biased c_tb by ~1e-4 (0.5–1 of its standard error) on 120-s sweeps.

    Where the loop gain is high, S = u/r = C_r − C_y·T is a small difference of
    large terms and a relative error ε in T becomes ε·Σ|C_y T|/|S| in G: points
    with that amplification above ``max_amplification`` are left out (the
    integral action makes it large at the lowest frequencies).

    The result keeps ``closed`` (and its ``controller``) for the direct route.

    Raises
    ------
    FitError
        A fed-back response is not measured, the responses are on different
        grids, or every point is amplified beyond ``max_amplification``.
    """
    loop = loop_channels or STEERING_LOOP_CHANNELS
    missing = [c for c in loop.values() if c not in closed.channels]
    if missing:
        raise FitError(
            f"{closed.source}: the indirect route needs every fed-back response "
            f"{list(loop.values())}; missing {missing}"
        )
    parts = [closed.get(c) for c in loop.values()]
    f = parts[0].freq_hz
    for p in parts[1:]:
        if p.freq_hz.shape != f.shape or not np.allclose(p.freq_hz, f, rtol=1e-12):
            raise FitError(f"{closed.source}: the closed-loop responses are on different grids")
    T = np.stack([p.response for p in parts])
    C_r, C_y = pair(f)
    C_y = np.atleast_2d(C_y)
    S = C_r - np.sum(C_y * T, axis=0)
    G, var = _indirect(f, T, parts, C_r, C_y)
    if nodes is not None:
        G = _indirect_by_bin(f, nodes, list(loop.values()), pair, G)
    amp = np.sum(np.abs(C_y * T), axis=0) / np.abs(S)
    keep = np.isfinite(amp) & np.all(np.isfinite(G), axis=0)
    if max_amplification is not None:
        keep &= amp <= max_amplification
    if not keep.any():
        raise FitError(
            f"{closed.source}: the indirect route amplifies closed-loop errors more than "
            f"{max_amplification:g}x at every frequency (min {np.nanmin(amp):.3g}x); "
            "fit the closed-loop responses directly"
        )
    chans = []
    for k, (plant_ch, _) in enumerate(loop.items()):
        v = None if var is None else var[k]
        if v is not None:
            keep &= np.isfinite(v)
        chans.append((plant_ch, G[k], parts[k].coherence, v))
    chans = [ChannelData(ch, f, g, c, v).mask(keep) for ch, g, c, v in chans]
    noise = None if closed.noise is None else _indirect_noise(
        closed.noise, f[keep], T[:, keep], S[keep], np.broadcast_to(C_y, T.shape)[:, keep],
        loop)
    closed = dataclasses.replace(closed, info={**closed.info, "route": DIRECT_ROUTE})
    info = dict(closed.info)
    info["route"] = INDIRECT_ROUTE
    info["indirect_max_amplification"] = max_amplification
    info["indirect_points_dropped"] = int(np.count_nonzero(~keep))
    return FitData(tuple(chans), closed.source, "indirect", closed.sampling,
                   closed.excited_band_hz, info, closed=closed, controller=closed.controller,
                   noise=noise)


def _indirect_noise(noise: Any, f: np.ndarray, T: np.ndarray, S: np.ndarray, C_y: np.ndarray,
                    loop: dict[str, str]) -> Any:
    """The closed loop's noise model through G = T/S, S = C_r − Σ_j C_y,j T_j, to first order.

    ∂G_i/∂T_j = δ_ij/S + T_i C_y,j/S², applied as the noise model's mixing (the closed
    loop's estimates, and so their shared lines, stay its sources).
    """
    n = len(loop)
    J = np.eye(n)[None] / S[:, None, None] + (T.T[:, :, None] * C_y.T[:, None, :]) / (
        S[:, None, None] ** 2)  # (n_f, i, j)
    at = noise.at(f)
    order = [at.channels.index(c) for c in loop.values()]
    M = np.zeros((f.size, n, len(at.channels)), dtype=complex)
    M[:, :, order] = J
    return at.with_mixing(M, channels=tuple(loop))


def _indirect_by_bin(f, nodes: NodeRatios, channels, pair, G):
    """The kernel's average of G = T/(C_r − C_y·T) taken at every DFT bin (see above)."""
    rows = np.searchsorted(nodes.grid_hz, f)
    rows = np.clip(rows, 0, nodes.grid_hz.size - 1)
    if not np.allclose(nodes.grid_hz[rows], f, rtol=1e-12, atol=0):
        raise FitError("indirect route: the bin ratios are not on the closed-loop grid")
    fn = nodes.nodes_hz[rows]
    Tn = np.stack([np.asarray(nodes.ratios[c])[rows] for c in channels])  # (k, n, taps)
    C_r, C_y = pair(fn.ravel())
    C_r = np.asarray(C_r).reshape(fn.shape)
    C_y = np.atleast_2d(C_y).reshape((-1,) + fn.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        Gn = indirect_response(Tn, C_r, C_y)
    Gb = np.sum(nodes.weight[rows][None] * Gn, axis=-1)
    return np.where(np.isfinite(Gb), Gb, G)


def _indirect(f, T, parts, C_r, C_y):
    """G and its first-order variance through ``frf.closed_loop.indirect_from_frf``."""
    import frf
    from frf.closed_loop import indirect_from_frf

    has_var = all(p.variance is not None for p in parts)
    has_coh = all(p.coherence is not None for p in parts)
    T_frf = frf.FRF(
        f, T[:, None, :],
        coherence=np.stack([p.coherence for p in parts])[:, None, :] if has_coh else None,
        response_variance=np.stack([p.variance for p in parts])[:, None, :] if has_var
        else None,
        input_names=["r"], output_names=[f"y{k}" for k in range(T.shape[0])],
    )
    G = indirect_from_frf(T_frf, C_r, C_y, input_name="u")
    var = None if G.response_variance is None else np.asarray(G.response_variance)[:, 0]
    return np.asarray(G.response)[:, 0], var


@dataclass(frozen=True)
class ClosedLoopGreyBox(GreyBoxModel):
    """A plant grey box closed with a known controller: y/r = G C_r / (1 + C_y·G).

    Parameters
    ----------
    plant : GreyBoxModel
        E.g. :class:`~sysid.identification.greybox.SteeringGreyBox`; its parameters are this
        model's parameters.
    pair : callable
        ``freq_hz -> (C_r (n,), C_y (m, n))`` (:func:`controller_pair`).
    measured : tuple of str
        The plant channels the controller feeds back, in the order of C_y's rows
        (steering: G23, G33, G43 for θp, ωp, M_tb).
    names : tuple of str
        Closed-loop channel name of each measured channel (y/r), then the
        name of u/r.
    """

    plant: GreyBoxModel = None  # type: ignore[assignment]
    pair: ControllerPair = None  # type: ignore[assignment]
    measured: tuple[str, ...] = tuple(STEERING_LOOP_CHANNELS)
    names_out: tuple[str, ...] = (*STEERING_LOOP_CHANNELS.values(), STEERING_INPUT_CHANNEL)
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.plant, GreyBoxModel) or not callable(self.pair):
            raise ParameterError("ClosedLoopGreyBox: needs a plant GreyBoxModel and a pair")
        if len(self.names_out) != len(self.measured) + 1:
            raise ParameterError("names_out: one name per measured channel, then u/r")

    @property
    def parameters(self) -> tuple[ParameterSpec, ...]:  # type: ignore[override]
        return self.plant.parameters

    @property
    def channels(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.names_out

    @property
    def sampling(self) -> Sampling | None:  # type: ignore[override]
        return self.plant.sampling

    def with_sampling(self, sampling):
        return dataclasses.replace(self, plant=self.plant.with_sampling(sampling), _cache={})

    def with_specs(self, **changes):
        return dataclasses.replace(self, plant=self.plant.with_specs(**changes))

    def initial_guesses(self, data):
        return self.plant.initial_guesses(data) if set(self.measured) & set(data.channels) \
            else [self.plant.initial_values()]

    def characteristic_frequencies(self, values):
        return self.plant.characteristic_frequencies(values)

    def _controller(self, f: np.ndarray):
        key = (f.size, f.tobytes())
        if key not in self._cache:
            if len(self._cache) > 16:
                self._cache.clear()
            C_r, C_y = self.pair(f)
            self._cache[key] = (np.asarray(C_r), np.atleast_2d(np.asarray(C_y)))
        return self._cache[key]

    def frequency_response(self, values, freq_hz, channels=None):
        from sysid.system.model import check_freq_hz

        f = check_freq_hz(freq_hz)
        chans = self.check_channels(self.channels if channels is None else channels)
        batch = np.ndim(values) == 2

        def loop(ff):
            # the plant sampled, without the estimate's kernel: that acts on y/r itself
            G = self.plant.sampled_response(values, ff, self.measured)
            G = G if G.ndim == 3 else G[None]
            C_r, C_y = self._controller(ff)
            u_r = C_r / (1.0 + np.sum(C_y[None] * G, axis=1))  # (k, n)
            out = []
            for ch in chans:
                i = self.names_out.index(ch)
                out.append(u_r if i == len(self.measured) else G[:, i] * u_r)
            return np.stack(out, axis=1)

        samp = self.plant.sampling
        H = loop(f) if samp is None else samp.through_kernel(loop, f)
        return H if batch else H[0]

