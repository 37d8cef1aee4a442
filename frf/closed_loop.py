"""Plant FRFs from closed-loop experiments excited through the reference r.

Loop and controller
-------------------
The plant input is u (e.g. M_mot), the measured outputs y = (y_1..y_k) (e.g.
θ_p, ω_p, M_tb), y = G u + n with G the k × 1 plant and n measurement/process
noise. The controller is a two-degree-of-freedom pair

    u = C_r r − C_y y,

C_r scalar and C_y a 1 × k row (C_r = C_y for plain error feedback
``u = C (r − y)``). On the FFb rig, for instance, ω_p is fed back through a
derivative-type filter that r does not see, so C_r ≠ C_y.

Under feedback the noise n reaches u, so the direct H1 from u to y is biased
(towards −1/C_y where the noise dominates). Two unbiased alternatives use r,
which is independent of n:

(a) **Indirect** (:func:`indirect`, :func:`indirect_from_frf`). Estimate the
    closed-loop T = y / r (k × 1). From y = G u and u = C_r r − C_y y,
    T = G C_r / (1 + C_y G), hence (C_r I − T C_y) G = T. By Sherman–Morrison,

        G = T / (C_r − C_y T),    C_y T = Σ_j C_y,j T_j (a scalar),

    i.e. every output's plant FRF is its closed-loop FRF divided by the same
    scalar C_r − Σ_j C_y,j T_j, which equals u / r = C_r / (1 + C_y G). For
    SISO this is the familiar G = T / (C_r − C_y T). The controller must be
    known exactly; errors in it bias G.

    First-order random error: ∂G_i/∂T_j = δ_ij / D + T_i C_y,j / D² with
    D = C_r − C_y T (SISO: C_r / D²), and var G_i = Σ_j |∂G_i/∂T_j|² var T_j,
    treating the errors of the k closed-loop FRFs as uncorrelated (exact for
    SISO).

(b) **Joint input-output** (:func:`joint_io`). Estimate u / r and y / r from
    the same r spectra and divide, G = G_ry / G_ru; no controller model is
    needed (u must be recorded). With e = y − G u (the noise as seen at the
    output) the first-order variance is

        var Ĝ = G_ee / (n_d γ²_ru G_uu),  G_ee = G_yy − 2 Re(G G_yu) + |G|² G_uu.

Both return :class:`frf.FRF` whose input is u (default name ``"u"``), with the
coherence of r → y (the quality of the measured closed-loop response).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from frf.errors import GridMismatchError, LengthMismatchError, ShapeError
from frf.frequency_response import FRF
from frf.spectral import cross_spectra, estimate, from_spectra

__all__ = ["controller_response", "indirect", "indirect_from_frf", "joint_io"]


def controller_response(C: Any, freq_hz: np.ndarray, n: int | None = None) -> np.ndarray:
    """Evaluate a controller element on ``freq_hz``.

    Parameters
    ----------
    C : scalar, array_like, FRF, callable or python-control LTI
        A scalar gain; a complex array whose last axis is the grid (shape
        (n_freq,) or, for a row, (n, n_freq) or (1, n, n_freq)); an
        :class:`frf.FRF` on the same grid; a callable ``C(freq_hz) -> complex``;
        or a python-control system (continuous or discrete; a row with n inputs
        for C_y), evaluated at s = j2πf / z = e^{j2πf dt}.
    n : int, optional
        Expected number of columns (n outputs fed back); None for a scalar element.

    Returns
    -------
    ndarray, shape (n, n_freq) or (n_freq,) if ``n`` is None.
    """
    f = np.asarray(freq_hz, dtype=float)
    if isinstance(C, FRF):
        if C.n_freq != f.size or not np.allclose(C.freq_hz, f, rtol=1e-12):
            raise GridMismatchError("controller FRF is not on the estimate's frequency grid")
        arr = C.response.reshape(-1, f.size)
    elif hasattr(C, "frequency_response") and hasattr(C, "ninputs"):
        resp = C.frequency_response(2.0 * np.pi * f, squeeze=False).complex
        arr = np.asarray(resp).reshape(C.noutputs * C.ninputs, f.size)
    elif callable(C):
        arr = np.asarray(C(f), dtype=complex)
        arr = np.broadcast_to(arr, arr.shape[:-1] + (f.size,)) if arr.ndim else np.full(
            f.size, complex(arr))
        arr = arr.reshape(-1, f.size)
    else:
        arr = np.asarray(C, dtype=complex)
        if arr.ndim == 0:
            arr = np.full((1, f.size), complex(arr))
        elif arr.ndim == 1 and n is not None and n > 1 and arr.size == n and arr.size != f.size:
            arr = np.repeat(arr[:, None], f.size, axis=1)
        else:
            if arr.shape[-1] != f.size:
                raise GridMismatchError(
                    f"controller array: last axis must be the grid (n_freq = {f.size}), "
                    f"got shape {arr.shape}"
                )
            arr = arr.reshape(-1, f.size)
    want = 1 if n is None else n
    if arr.shape[0] != want:
        raise ShapeError(f"controller element: expected {want} column(s), got {arr.shape[0]}")
    return arr[0] if n is None else arr


def _row(C_y: Any, freq_hz: np.ndarray, k: int) -> np.ndarray:
    if isinstance(C_y, list | tuple) and len(C_y) == k and k > 1:
        return np.vstack([controller_response(c, freq_hz) for c in C_y])
    return controller_response(C_y, freq_hz, k)


def indirect_from_frf(
    T: FRF,
    C_r: Any,
    C_y: Any,
    *,
    input_name: str = "u",
    input_unit: str | None = None,
) -> FRF:
    """Plant FRF G = T / (C_r − C_y T) from a measured closed-loop FRF T = y / r.

    Parameters
    ----------
    T : FRF
        Closed-loop FRF from the reference to the k fed-back outputs, shape
        (k, 1, n_freq) (from :func:`frf.estimate` or :func:`frf.estimate_periodic`).
    C_r, C_y
        The controller u = C_r r − C_y y, as accepted by
        :func:`controller_response`; C_y has one entry per output of T, in
        order (a sequence of k elements, a (k, n_freq) array or a 1 × k system).

    Returns
    -------
    FRF
        G from u to the outputs; coherence is that of T, ``response_variance``
        propagated to first order (module notes).
    """
    if T.n_in != 1:
        raise ShapeError(f"indirect: T must have one input (the reference), has {T.n_in}")
    f = T.freq_hz
    k = T.n_out
    cr = controller_response(C_r, f)
    cy = _row(C_y, f, k)
    t = T.response[:, 0, :]
    d = cr - np.sum(cy * t, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = t / d[None, :]
        var = None
        if T.response_variance is not None:
            vt = T.response_variance[:, 0, :]
            jac = np.eye(k)[:, :, None] / d + t[:, None, :] * cy[None, :, :] / d**2
            var = np.sum(np.abs(jac) ** 2 * vt[None, :, :], axis=1)[:, None, :]
    g = np.where(np.isfinite(g), g, np.nan)
    if var is not None:
        var = np.where(np.isfinite(g[:, None, :]), np.nan_to_num(var, nan=np.inf), np.nan)
    settings = dict(T.settings) | {"method": "indirect", "closed_loop_estimator": T.estimator}
    return replace(
        T,
        response=g[:, None, :],
        input_names=(input_name,),
        input_units=(input_unit or "",),
        estimator="indirect",
        settings=settings,
        response_variance=var,
    )


def indirect(
    r: Any,
    y: Any,
    fs: float,
    *,
    C_r: Any,
    C_y: Any,
    nperseg: int | None = None,
    noverlap: int | None = None,
    window: Any = "hann",
    detrend: Any = "constant",
    reference_name: str = "r",
    input_name: str = "u",
    output_names: Sequence[str] | None = None,
    input_unit: str | None = None,
    output_units: Sequence[str] | str | None = None,
    points_per_decade: float | None = None,
    f_min_hz: float | None = None,
    f_max_hz: float | None = None,
    band: Any = None,
) -> FRF:
    """Indirect closed-loop plant FRF from the reference r and the outputs y.

    T = y / r is estimated with H1 (r is noise-free) and converted by
    :func:`indirect_from_frf`. Parameters as for :func:`frf.estimate`.

    Examples
    --------
    A static plant G = 2 under u = 3 r − 3 y: T = 6 / 7, recovered exactly.

    >>> import numpy as np, frf
    >>> r = np.random.default_rng(0).standard_normal(2048)
    >>> y = 6.0 / 7.0 * r
    >>> g = frf.closed_loop.indirect(r, y, 10.0, C_r=3.0, C_y=3.0, nperseg=256)
    >>> bool(np.allclose(g.response, 2.0))
    True
    """
    T = estimate(
        r, y, fs, nperseg=nperseg, noverlap=noverlap, window=window, detrend=detrend,
        estimator="H1", input_name=reference_name, output_names=output_names,
        output_units=output_units, points_per_decade=points_per_decade,
        f_min_hz=f_min_hz, f_max_hz=f_max_hz, band=band,
    )
    return indirect_from_frf(T, C_r, C_y, input_name=input_name, input_unit=input_unit)


def joint_io(
    r: Any,
    u: Any,
    y: Any,
    fs: float,
    *,
    nperseg: int | None = None,
    noverlap: int | None = None,
    window: Any = "hann",
    detrend: Any = "constant",
    input_name: str = "u",
    output_names: Sequence[str] | None = None,
    input_unit: str | None = None,
    output_units: Sequence[str] | str | None = None,
    points_per_decade: float | None = None,
    f_min_hz: float | None = None,
    f_max_hz: float | None = None,
    band: Any = None,
) -> FRF:
    """Joint input-output plant FRF G = G_ry / G_ru from measured r, u and y.

    The r spectra are computed once for u and all outputs. Parameters as for
    :func:`frf.estimate`; ``u`` is the recorded plant input.

    Examples
    --------
    >>> import numpy as np, frf
    >>> r = np.random.default_rng(0).standard_normal(2048)
    >>> u = 3.0 / 7.0 * r                       # G = 2, u = 3 r - 3 y
    >>> g = frf.closed_loop.joint_io(r, u, 2.0 * u, 10.0, nperseg=256)
    >>> bool(np.allclose(g.response, 2.0))
    True
    """
    ya = np.asarray(y, dtype=float)
    ya = ya[:, None] if ya.ndim == 1 else ya
    ua = np.asarray(u, dtype=float).reshape(-1)
    if ua.size != ya.shape[0]:
        raise LengthMismatchError(f"u has {ua.size} samples but y has {ya.shape[0]}")
    k = ya.shape[1]
    names = None
    if output_names is not None:
        names = (output_names,) if isinstance(output_names, str) else tuple(output_names)
    stacked = np.column_stack([ua, ya])
    kw: dict[str, Any] = dict(nperseg=nperseg, noverlap=noverlap, window=window, detrend=detrend)
    s_r = cross_spectra(r, stacked, fs, input_name="r",
                        output_names=(input_name,) + (names or tuple(f"y{i}" for i in range(k))),
                        **kw)
    s_u = cross_spectra(ua, ya, fs, input_name=input_name, output_names=names, **kw)
    if points_per_decade is not None:
        from frf.grid import merge_log

        s_r = merge_log(s_r, points_per_decade, f_min_hz=f_min_hz, f_max_hz=f_max_hz)
        s_u = merge_log(s_u, points_per_decade, f_min_hz=f_min_hz, f_max_hz=f_max_hz)
    g_ru = s_r.G_uy[0]
    g_ry = s_r.G_uy[1:]
    coh_r = s_r.coherence
    with np.errstate(divide="ignore", invalid="ignore"):
        g = g_ry / g_ru[None, :]
        g_ee = s_u.G_yy - 2.0 * np.real(g * np.conj(s_u.G_uy)) + np.abs(g) ** 2 * s_u.G_uu
        var = np.maximum(g_ee, 0.0) / (s_r.n_independent * coh_r[0] * s_u.G_uu)[None, :]
    g = np.where(np.isfinite(g), g, np.nan)
    var = np.where(np.isfinite(g), np.where(np.isfinite(var), var, np.inf), np.nan)
    base = from_spectra(s_r, "H1", input_name="r", band=band)
    settings = dict(base.settings) | {"method": "joint_io"}
    return FRF(
        base.freq_hz,
        g[:, None, :],
        coherence=coh_r[1:, None, :],
        n_averages=base.n_averages,
        input_names=(input_name,),
        output_names=names,
        input_units=None if input_unit is None else (input_unit,),
        output_units=output_units,
        estimator="joint_io",
        settings=settings,
        n_independent=base.n_independent,
        response_variance=var[:, None, :],
        excited=base.excited,
    )

