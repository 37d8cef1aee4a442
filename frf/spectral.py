"""Welch auto/cross spectra and the H1/H2/Hv estimators that share them.

Conventions are scipy's: ``scipy.signal.csd(x, y)`` is ``E[conj(X) Y]``, one-sided,
``scaling="density"``, ``average="mean"``, segments of ``nperseg`` samples with
``noverlap`` shared samples (default ``nperseg // 2``), each detrended and
windowed (a named window is built by ``scipy.signal.get_window``, i.e. the
periodic/DFT-even form). With u the input and y the outputs:

* ``G_uu = welch(u)``, ``G_yy = welch(y)``, ``G_uy = csd(u, y)``,
* H1 = G_uy / G_uu (unbiased under output noise),
* H2 = G_yy / G_yu, G_yu = conj(G_uy) (unbiased under input noise),
* Hv = (G_yy − G_uu + sqrt((G_uu − G_yy)² + 4 |G_uy|²)) / (2 G_yu), the total
  least-squares estimate for equal noise on u and y,
* γ² = |G_uy|² / (G_uu G_yy).

Every segment FFT is computed once; u and all outputs are transformed in blocks
of segments so that the working memory stays a small multiple of one block.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.fft

from frf.errors import (
    ConstantInputError,
    ConstantSignalError,
    NonFiniteError,
    SegmentLengthError,
    ShapeError,
)
from frf.frequency_response import FRF
from frf.grid import default_nperseg, get_window
from frf.inputs import as_input, as_outputs, as_record, detrender, signal_names
from frf.uncertainty import bin_correlation, effective_averages, response_variance

__all__ = [
    "ESTIMATORS", "Spectra", "SweepNodes", "cross_spectra", "estimate", "from_spectra",
    "sweep_kernel_hz", "sweep_nodes", "sweep_ratios", "sweep_response",
]

ESTIMATORS = ("H1", "H2", "Hv", "sweep")

#: Target number of float64 samples per block of segments (u and all outputs).
_BLOCK_SAMPLES = 1 << 20


@dataclass(frozen=True, eq=False)
class Spectra:
    """One-sided auto and cross spectral densities of one input and k outputs.

    Attributes
    ----------
    freq_hz : ndarray, shape (n_freq,)
    G_uu : ndarray, shape (n_freq,)
        Input auto-spectrum (``welch(u)``), in unit(u)²/Hz.
    G_yy : ndarray, shape (k, n_freq)
        Output auto-spectra.
    G_uy : ndarray, shape (k, n_freq)
        Cross spectra ``csd(u, y_i) = E[conj(U) Y_i]``.
    n_segments : int
        Segments averaged.
    n_independent : ndarray, shape (n_freq,)
        Equivalent independent averages n_d (overlap and merged bins counted).
    bins_merged : ndarray of int, shape (n_freq,)
        Raw DFT bins averaged into each frequency (1 on the linear grid).
    fs : float
        Sampling rate in Hz.
    settings : dict
        nperseg, noverlap, window, detrend (and the grid if merged).
    bin_rho2 : ndarray
        Squared correlation of neighbouring bins (used when merging bins).
    """

    freq_hz: np.ndarray
    G_uu: np.ndarray
    G_yy: np.ndarray
    G_uy: np.ndarray
    n_segments: int
    n_independent: np.ndarray
    bins_merged: np.ndarray
    fs: float
    settings: dict[str, Any] = field(default_factory=dict)
    bin_rho2: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def G_yu(self) -> np.ndarray:
        """``csd(y, u) = conj(G_uy)``."""
        return np.conj(self.G_uy)

    @property
    def coherence(self) -> np.ndarray:
        """Magnitude-squared coherence ``|G_uy|² / (G_uu G_yy)``, shape (k, n_freq)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.abs(self.G_uy) ** 2 / (self.G_uu[None, :] * self.G_yy)
        return np.where(np.isfinite(c), c, np.nan)


# ---------------------------------------------------------------- validation


def _segments(n: int, nperseg: Any, noverlap: Any) -> tuple[int, int, int]:
    if nperseg is None:
        nperseg = default_nperseg(n)
    if isinstance(nperseg, bool) or not isinstance(nperseg, numbers.Integral):
        raise SegmentLengthError(f"nperseg: expected an integer, got {nperseg!r}")
    nperseg = int(nperseg)
    if nperseg < 2:
        raise SegmentLengthError(f"nperseg: expected >= 2, got {nperseg}")
    if nperseg > n:
        raise SegmentLengthError(
            f"nperseg = {nperseg} is longer than the signal ({n} samples)"
        )
    if noverlap is None:
        noverlap = nperseg // 2
    if isinstance(noverlap, bool) or not isinstance(noverlap, numbers.Integral):
        raise SegmentLengthError(f"noverlap: expected an integer, got {noverlap!r}")
    noverlap = int(noverlap)
    if not 0 <= noverlap < nperseg:
        raise SegmentLengthError(f"noverlap = {noverlap} must be in [0, nperseg = {nperseg})")
    step = nperseg - noverlap
    n_seg = (n - nperseg) // step + 1
    return nperseg, noverlap, n_seg


def _window(window: Any, nperseg: int) -> tuple[np.ndarray, Any]:
    if isinstance(window, str | tuple):
        return get_window(window, nperseg), window
    w = np.asarray(window, dtype=float)
    if w.ndim != 1 or w.size != nperseg:
        raise SegmentLengthError(
            f"window: an array window must have length nperseg = {nperseg}, got shape {w.shape}"
        )
    if not np.all(np.isfinite(w)) or not np.any(w):
        raise NonFiniteError("window: must be finite and not all zero")
    return w, "array"


def _prepare(
    u: Any, y: Any, fs: Any, nperseg: Any, noverlap: Any, input_name: str, output_names: Sequence
) -> tuple[np.ndarray, np.ndarray, float, int, int, int]:
    ua, ya, fs_ = as_record(u, y, fs, input_name)
    nperseg_, noverlap_, n_seg = _segments(ua.size, nperseg, noverlap)
    if np.ptp(ua) == 0:
        raise ConstantInputError(
            f"input {input_name!r} is constant ({ua[0]!r}): it carries no excitation"
        )
    const = np.flatnonzero(np.ptp(ya, axis=0) == 0)
    if const.size:
        name = output_names[const[0]] if output_names else f"y[:, {const[0]}]"
        raise ConstantSignalError(f"output {name!r} is constant: its coherence is undefined")
    return ua, ya, fs_, nperseg_, noverlap_, n_seg


# ---------------------------------------------------------------- spectra
def _welch_sums(
    u: np.ndarray,
    y: np.ndarray,
    win: np.ndarray,
    nperseg: int,
    step: int,
    n_seg: int,
    detrend: Callable[[np.ndarray], np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    k = y.shape[1]
    n_freq = nperseg // 2 + 1
    s_uu = np.zeros(n_freq)
    s_yy = np.zeros((k, n_freq))
    s_uy = np.zeros((k, n_freq), dtype=complex)
    view_u = np.lib.stride_tricks.sliding_window_view(u, nperseg)[::step]
    view_y = np.lib.stride_tricks.sliding_window_view(y, nperseg, axis=0)[::step]
    # one block of segments of u and of one output at a time: the working memory is a few
    # blocks (about 4 * _BLOCK_SAMPLES doubles), whatever nperseg and the number of outputs
    block = max(1, _BLOCK_SAMPLES // (2 * nperseg))
    for start in range(0, n_seg, block):
        stop = min(start + block, n_seg)
        su = detrend(view_u[start:stop])
        su *= win
        fu = scipy.fft.rfft(su, axis=-1)
        del su
        s_uu += np.einsum("cf,cf->f", fu.real, fu.real) + np.einsum("cf,cf->f", fu.imag, fu.imag)
        np.conjugate(fu, out=fu)
        for i in range(k):
            sy = detrend(view_y[start:stop, i])
            sy *= win
            fy = scipy.fft.rfft(sy, axis=-1)
            del sy
            s_yy[i] += np.einsum("cf,cf->f", fy.real, fy.real)
            s_yy[i] += np.einsum("cf,cf->f", fy.imag, fy.imag)
            s_uy[i] += np.einsum("cf,cf->f", fu, fy)
            del fy
    return s_uu, s_yy, s_uy


def cross_spectra(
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
) -> Spectra:
    """Welch auto and cross spectral densities of an input and several outputs.

    Parameters
    ----------
    u : array_like, shape (n,)
        Input (excitation) signal.
    y : array_like, shape (n,) or (n, k)
        Output signals on the same time grid.
    fs : float
        Sampling rate in Hz.
    nperseg : int, optional
        Segment length in samples; resolution ``fs / nperseg``. Default
        :func:`frf.grid.default_nperseg` of the record (a power of two near n/8,
        at least 256 samples, at most the record).
    noverlap : int, optional
        Overlap in samples, default ``nperseg // 2``.
    window : str, tuple or array_like
        Window as for ``scipy.signal.get_window`` or an array of length nperseg.
    detrend : {"constant", "linear", False} or callable
        Per-segment detrending, as in scipy.

    Returns
    -------
    Spectra
        ``G_uu``, ``G_yy``, ``G_uy`` equal to ``scipy.signal.welch``/``csd`` with
        the same arguments.

    Raises
    ------
    LengthMismatchError, NonFiniteError, SegmentLengthError, ConstantInputError,
    ConstantSignalError, ShapeError
    """
    ua, ya, fs_, nperseg_, noverlap_, n_seg = _prepare(
        u, y, fs, nperseg, noverlap, input_name, output_names or ()
    )
    win, win_desc = _window(window, nperseg_)
    step = nperseg_ - noverlap_
    s_uu, s_yy, s_uy = _welch_sums(ua, ya, win, nperseg_, step, n_seg, detrender(detrend,
                                                                                     nperseg_))
    scale = np.full(nperseg_ // 2 + 1, 2.0 / (fs_ * float(win @ win) * n_seg))
    scale[0] /= 2.0
    if nperseg_ % 2 == 0:
        scale[-1] /= 2.0
    n_d = effective_averages(win, noverlap_, n_seg)
    n_freq = scale.size
    s_uu *= scale
    s_yy *= scale
    s_uy *= scale
    return Spectra(
        freq_hz=scipy.fft.rfftfreq(nperseg_, 1.0 / fs_),
        G_uu=s_uu,
        G_yy=s_yy,
        G_uy=s_uy,
        n_segments=n_seg,
        n_independent=np.full(n_freq, n_d),
        bins_merged=np.ones(n_freq, dtype=int),
        fs=fs_,
        settings={
            "fs": fs_,
            "nperseg": nperseg_,
            "noverlap": noverlap_,
            "window": win_desc if not isinstance(win_desc, tuple) else list(win_desc),
            "detrend": detrend if isinstance(detrend, str) or detrend is False or detrend is None
            else "callable",
            "n_samples": int(ua.size),
            "resolution_hz": fs_ / nperseg_,
        },
        bin_rho2=bin_correlation(win),
    )


# ---------------------------------------------------------------- estimators
def _estimator(spectra: Spectra, estimator: str) -> np.ndarray:
    g_uu = spectra.G_uu[None, :]
    g_yy, g_uy = spectra.G_yy, spectra.G_uy
    with np.errstate(divide="ignore", invalid="ignore"):
        if estimator == "H1":
            h = g_uy / g_uu
        elif estimator == "H2":
            h = g_yy / np.conj(g_uy)
        elif estimator == "Hv":
            d = g_yy - g_uu
            h = (d + np.sqrt(d**2 + 4.0 * np.abs(g_uy) ** 2)) / (2.0 * np.conj(g_uy))
        else:
            raise ShapeError(f"estimator: expected one of {ESTIMATORS[:3]} for spectra "
                             f"(\"sweep\" needs the signals: frf.estimate), got {estimator!r}")
    h[~np.isfinite(h)] = np.nan
    return h


def _sweep_taps(n: int, nperseg: int) -> tuple[int, np.ndarray, np.ndarray]:
    """(k, offsets, weights) of the kernel that averages k fine bins onto the Welch grid."""
    k = -(-n // nperseg)
    half = k // 2
    offsets = np.arange(-half, half + 1)
    taps = np.ones(offsets.size)
    if k % 2 == 0:  # k + 1 taps, the two end taps at one half: the kernels tile the fine grid
        taps[0] = taps[-1] = 0.5
    return k, offsets, taps / taps.sum()


def sweep_kernel_hz(n: int, nperseg: int, fs: float) -> float:
    """Standard deviation, Hz, of the frequency kernel of :func:`sweep_response`.

    A model compared with the estimate is seen through this kernel: the average
    is ``H + ½ σ² H″`` to second order (``σ`` in the same unit as the derivative's
    variable), about 1e-3 of the response at the steering's slow mode unless
    accounted for.

    Examples
    --------
    >>> round(sweep_kernel_hz(160_000, 40_000, 1000.0), 6)   # four bins of 1/160 Hz
    0.007655
    """
    k, offsets, taps = _sweep_taps(int(n), int(nperseg))
    fine_hz = float(fs) / (k * int(nperseg))
    return fine_hz * math.sqrt(float(np.sum(taps * offsets**2)))


def sweep_response(u: Any, y: Any, nperseg: int, *, extend: str = "hold") -> np.ndarray:
    """The full-record response of a transient excitation, averaged onto the Welch grid.

    One DFT of the whole record (each signal less its mean, extended to ``k·nperseg``
    samples, ``k = ceil(n / nperseg)``, with its last value or with zeros), the ratio ``Y_i/U_i``
    on every fine bin, and its average over the ``k`` fine bins around each bin of
    the Welch grid ``m·fs/nperseg`` (trapezoid weights, :func:`sweep_kernel_hz`).
    The ratios are averaged, not the spectra: weights of ``|U_i|²`` would make the
    kernel lean towards the stronger neighbour (a log sweep's ``|U|²`` falls as
    1/f), a first-order bias ``σ² H′ (|U|²)′/|U|²`` the model could not follow.

    Why by hand: scipy has no such estimator. Welch segments bias H1 on a sweep: a
    windowed segment does not commute with the system, and the error of the
    estimate is a series in the window's derivatives; with Hann at 50 % overlap its
    first term, ``j H′(ω) Σ_k w_k w_k′ / Σ_k w_k²`` at the time the sweep passes ω,
    does not vanish, and the second, ``½ H″(ω) Σ_k w_k′² / Σ_k w_k²``, never does —
    0.1–1 % on the parameters of the simulated steering sweeps, more than their
    random error. A record that holds the whole response (the system at rest at
    both ends, e.g. a tapered sweep) needs no window: ``Y/U`` is then exact up to
    the noise, and the average over k bins is a known kernel.

    Parameters
    ----------
    u : ndarray (n,)
    y : ndarray (n, k_out)
    nperseg : int
        The Welch segment whose grid the result is on.
    extend : {"hold", "zero"}
        How the record is extended to ``k·nperseg`` samples. "hold": with the last
        values (exact when the system rests at both ends). "zero": with zeros — the
        form whose error, when the system does not rest at the ends at zero, is a
        known linear family: the plant's free responses from the record's first and
        last states and a step per output (the transient term of Pintelon,
        Schoukens & Vandersteen, IEEE Trans. Autom. Control 42(12), 1997;
        :func:`sweep_nodes` gives what a model needs to fit them).

    Returns
    -------
    ndarray (k_out, nperseg // 2 + 1), complex

    References
    ----------
    Pintelon & Schoukens, *System Identification: A Frequency Domain Approach*,
    2nd ed., §2.4 (the empirical transfer function estimate of a transient
    record) and §2.6 (leakage of windowed segments).
    """
    nodes = _read(u, y, nperseg, extend)
    return np.sum(nodes.weight[None] * nodes.ratios, axis=-1)


def _extended(u: np.ndarray, y: np.ndarray, nperseg: int, extend: str):
    n = u.size
    k = -(-n // nperseg)
    ext = k * nperseg - n
    if extend == "hold":
        uu = np.concatenate([u, np.repeat(u[-1:], ext)]) - u.mean()
        yy = np.concatenate([y, np.repeat(y[-1:], ext, axis=0)], axis=0) - y.mean(axis=0)
    elif extend == "zero":
        # the input's mean is taken off the whole extended record (the DC bin only): a
        # mean taken off the record alone would be an input the plant never had
        uu = np.concatenate([u, np.zeros(ext)])
        uu = uu - uu.mean()
        # the outputs as they are: a level (an offset, a plant at rest off zero) is then the
        # step c·S(z) of the transient term, zero for a plant at rest at zero
        yy = np.concatenate([y, np.zeros((ext, y.shape[1]))], axis=0)
    else:
        raise ShapeError(f"extend: expected 'hold' or 'zero', got {extend!r}")
    return uu, yy


@dataclass(frozen=True)
class SweepNodes:
    """Where :func:`sweep_response` reads each bin of the Welch grid on the record's DFT.

    Bin ``m`` of the result is ``Σ_o weight[m, o] · Y[index[m, o]] / U[index[m, o]]``
    over the ``n_fft``-point DFT of the extended record (``rfft`` bins).

    Attributes
    ----------
    index : ndarray (n_bins, n_taps), int
        Fine DFT bins (clipped into range where the weight is 0).
    weight : ndarray (n_bins, n_taps)
        Kernel weights, summing to 1 over each row.
    n_fft : int
        Length of the extended record.
    input_dft : ndarray (n_bins, n_taps), complex
        ``U`` at those bins (the input's DFT as :func:`sweep_response` divides by it).
    ratios : ndarray (k_out, n_bins, n_taps), complex, or None
        ``Y/U`` at those bins (:func:`sweep_ratios`; None from :func:`sweep_nodes`).
    """

    index: np.ndarray
    weight: np.ndarray
    n_fft: int
    input_dft: np.ndarray
    ratios: np.ndarray | None = None


def _read(u: Any, y: Any, nperseg: int, extend: str) -> SweepNodes:
    """The nodes of the extended record's DFT, U there, and Y/U there when ``y`` is given."""
    u = np.asarray(u, dtype=float).ravel()
    nperseg = int(nperseg)
    if y is not None:
        y = np.asarray(y, dtype=float)
        y = y[:, None] if y.ndim == 1 else y
    uu, yy = _extended(u, u[:, None] if y is None else y, nperseg, extend)
    U = scipy.fft.rfft(uu)
    k, offsets, taps = _sweep_taps(u.size, nperseg)
    j = k * np.arange(nperseg // 2 + 1)[:, None] + offsets[None, :]
    ok = (j >= 0) & (j < U.size)
    w = np.where(ok, taps[None, :], 0.0)
    index = np.clip(j, 0, U.size - 1)
    ratios = None
    if y is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            ratios = scipy.fft.rfft(yy, axis=0).T[:, index] / U[index][None]
    return SweepNodes(index, w / w.sum(axis=1, keepdims=True), k * nperseg, U[index], ratios)


def sweep_ratios(u: Any, y: Any, nperseg: int, *, extend: str = "hold") -> SweepNodes:
    """:func:`sweep_nodes` with ``Y/U`` at the nodes (``ratios``, (k_out, n_bins, n_taps)).

    :func:`sweep_response` is their weighted sum over the last axis; a correction
    that varies across a bin's nodes (e.g. one that depends on another measured
    ratio) is applied to them, node by node, before that sum.
    """
    return _read(u, y, nperseg, extend)


def sweep_nodes(u: Any, nperseg: int, *, extend: str = "hold") -> SweepNodes:
    """The fine DFT bins and weights behind each bin of :func:`sweep_response`.

    A model of the record's transient (the free response from the states at the
    record's ends, which a log of a plant that does not rest there holds) is
    seen in the estimate through these: ``Σ_o weight · T(z_o) / U(z_o)``.

    Examples
    --------
    >>> nodes = sweep_nodes(np.sin(np.arange(1000) / 7.0), 250)
    >>> nodes.index.shape, nodes.n_fft, bool(np.allclose(nodes.weight.sum(axis=1), 1.0))
    ((126, 5), 1000, True)
    """
    return _read(u, None, nperseg, extend)


def _band_mask(freq_hz: np.ndarray, band: Any) -> np.ndarray | None:
    if band is None:
        return None
    if hasattr(band, "contains"):
        return np.asarray(band.contains(freq_hz), dtype=bool)
    lo, hi = band
    return (freq_hz >= float(lo)) & (freq_hz <= float(hi))


def from_spectra(
    spectra: Spectra,
    estimator: str = "H1",
    *,
    input_name: str | None = None,
    output_names: Sequence[str] | None = None,
    input_unit: str | None = None,
    output_units: Sequence[str] | str | None = None,
    band: Any = None,
) -> FRF:
    """The FRF (H1, H2 or Hv), coherence and random-error variance from spectra.

    ``response_variance`` is Bendat & Piersol's ``|H|² (1 − γ²) / (γ² n_d)``
    (:mod:`frf.uncertainty`), applied to H2 and Hv as well (it is derived for H1;
    for high coherence all three agree).
    """
    h = _estimator(spectra, estimator)[:, None, :]
    coh = spectra.coherence[:, None, :]
    var = response_variance(h, coh, spectra.n_independent[None, None, :])
    settings = dict(spectra.settings)
    settings["estimator"] = estimator
    return FRF(
        spectra.freq_hz,
        h,
        coherence=coh,
        n_averages=spectra.n_segments,
        input_names=None if input_name is None else (input_name,),
        output_names=output_names,
        input_units=None if input_unit is None else (input_unit,),
        output_units=output_units,
        estimator=estimator,
        settings=settings,
        n_independent=spectra.n_independent,
        response_variance=var,
        excited=_band_mask(spectra.freq_hz, band),
    )


def estimate(
    u: Any,
    y: Any,
    fs: float,
    *,
    nperseg: int | None = None,
    noverlap: int | None = None,
    window: Any = "hann",
    detrend: Any = "constant",
    estimator: str = "H1",
    input_name: str | None = None,
    output_names: Sequence[str] | None = None,
    input_unit: str | None = None,
    output_units: Sequence[str] | str | None = None,
    points_per_decade: float | None = None,
    f_min_hz: float | None = None,
    f_max_hz: float | None = None,
    band: Any = None,
) -> FRF:
    """Estimate the FRF from one input to one or several outputs (Welch averaging).

    Parameters
    ----------
    u : array_like, shape (n,)
        Input signal (e.g. the motor torque M_mot).
    y : array_like, shape (n,) or (n, k)
        Outputs (e.g. θ_p, ω_p, M_tb, giving G23, G33, G43 at once).
    fs : float
        Sampling rate in Hz.
    nperseg : int, optional
        Segment length in samples (resolution ``fs / nperseg``). Default
        :func:`frf.grid.default_nperseg`: the power of two nearest to n/8 (about
        15 Hann segments at 50 % overlap), at least 256 samples (scipy's default)
        and at most the record. A sweep from a low frequency wants longer segments;
        see :func:`frf.grid.segment_plan` for the trade-off between resolution,
        lowest frequency and number of averages. The value used is in
        ``FRF.settings["nperseg"]``.
    noverlap, window, detrend
        As in ``scipy.signal.csd`` (default ``nperseg // 2``, Hann, constant).
    estimator : {"H1", "H2", "Hv", "sweep"}
        H1 for noise on the output, H2 for noise on the input, Hv (total least
        squares) for equal noise on both. "sweep": the response of the whole
        record (:func:`sweep_response`, for a transient excitation such as a
        tapered sweep, where Welch segments bias H1) on the Welch grid, with the
        Welch coherence and the H1 random-error variance of that grid; not with
        ``points_per_decade``.
    input_name, output_names, input_unit, output_units
        Signal names and units carried by the FRF. Names default to those of
        pandas inputs (a ``Series``' name, a ``DataFrame``'s columns), else
        ``"u"`` and ``"y"``/``"y0"``, ``"y1"``, ….
    points_per_decade : float, optional
        Merge neighbouring bins onto a log-spaced grid with this density
        (:func:`frf.grid.merge_log`); spectra are averaged, not the FRF.
    f_min_hz, f_max_hz : float, optional
        Range of the log grid (default: the first non-zero bin to Nyquist).
    band : (f_lo, f_hi) or ExcitationBand, optional
        Marks ``FRF.excited`` (e.g. from :func:`frf.excitation.sweep_band`).

    Returns
    -------
    FRF
        ``response`` of shape (k, 1, n_freq), coherence, ``n_averages`` (the
        number of segments), ``n_independent`` and ``response_variance``.

    Raises
    ------
    LengthMismatchError
        u and y differ in length.
    NonFiniteError
        NaN or inf in u or y.
    SegmentLengthError
        nperseg longer than the signal, or an invalid noverlap.
    ConstantInputError
        u is constant.
    ConstantSignalError
        An output is constant (coherence undefined).

    References
    ----------
    Bendat & Piersol, *Random Data*, 4th ed., §9.2 (H1, coherence), eq. 9.90
    (random error). The steering sweep of the paper (sec. II-B) excites M_mot
    from 0.01 to 20 Hz and records θ_p, ω_p and M_tb at 1 kHz.

    Examples
    --------
    >>> import numpy as np, scipy.signal, frf
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(4096)
    >>> y = scipy.signal.lfilter([0.5, 0.5], [1.0], u)     # known FIR
    >>> h = frf.estimate(u, y, 100.0, nperseg=256).select(1.0, 45.0)   # DC is detrended away
    >>> true = 0.5 + 0.5 * np.exp(-2j * np.pi * h.freq_hz / 100.0)
    >>> bool(np.allclose(h.response[0, 0], true, atol=1e-2))
    True
    >>> float(h.coherence.min()) > 0.99
    True
    """
    if input_name is None:
        found = signal_names(u)
        input_name = found[0] if found is not None and len(found) == 1 else "u"
    input_name = str(input_name)
    if output_names is None:
        names = signal_names(y)
    else:
        names = (output_names,) if isinstance(output_names, str) else tuple(output_names)
    spectra = cross_spectra(
        u, y, fs, nperseg=nperseg, noverlap=noverlap, window=window, detrend=detrend,
        input_name=input_name, output_names=names,
    )
    sweep = estimator == "sweep"
    if sweep and points_per_decade is not None:
        raise ShapeError("estimator='sweep' is on the linear Welch grid; leave points_per_decade "
                         f"unset (got {points_per_decade!r})")
    if points_per_decade is not None:
        from frf.grid import merge_log

        spectra = merge_log(spectra, points_per_decade, f_min_hz=f_min_hz, f_max_hz=f_max_hz)
    elif f_min_hz is not None or f_max_hz is not None:
        raise ShapeError("f_min_hz/f_max_hz need points_per_decade; use FRF.select() otherwise")
    h = from_spectra(
        spectra, "H1" if sweep else estimator, input_name=input_name, output_names=names,
        input_unit=input_unit, output_units=output_units, band=band,
    )
    if not sweep:
        return h
    ua = as_input(u, "u")
    nperseg_ = int(spectra.settings["nperseg"])
    resp = sweep_response(ua, as_outputs(y, "y"), nperseg_)[:, None, :]
    var = response_variance(resp, h.coherence, spectra.n_independent[None, None, :])
    kernel = sweep_kernel_hz(ua.size, nperseg_, float(fs))
    return dataclasses.replace(h, response=resp, response_variance=var, estimator="sweep",
                               settings={**h.settings, "estimator": "sweep", "kernel_hz": kernel})
