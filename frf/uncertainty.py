"""Random-error bounds of spectral FRF estimates (Bendat & Piersol) and n_d.

For an H1 estimate from ``n_d`` statistically independent averages with
magnitude-squared coherence γ², Bendat & Piersol (*Random Data*, 4th ed.,
eqs. 9.90 and 9.91; *Engineering Applications of Correlation and Spectral
Analysis*, table 9.6) give the normalized random error of the magnitude and the
standard deviation of the phase (in radians) as

    ε[|Ĥ|] ≈ σ[φ̂] ≈ sqrt(1 − γ²) / (|γ| sqrt(2 n_d)).

Half of the complex estimation variance lies along the radius and half along the
tangent, so the variance of the complex estimate is

    E|Ĥ − H|² ≈ |H|² (1 − γ²) / (γ² n_d) = G_nn / (n_d G_uu),

which is what :class:`frf.FRF` stores as ``response_variance``.

The formula is first order: it holds for small errors (ε ≲ 0.1–0.2); beyond,
|Ĥ| is biased upwards by about ε²/2 and its distribution is no longer normal.
With the coherence itself estimated, a ±2σ band covers ≈ 95 % of estimates
(checked by Monte Carlo in ``tests/frf/test_spectral.py``).

How overlap counts in n_d
-------------------------
Overlapping segments are not independent. Welch (1967, eq. 12 there) gives the
variance of an average of K overlapped, windowed periodograms of a Gaussian
process as that of one periodogram times

    (1/K) [1 + 2 Σ_{j=1}^{K−1} (1 − j/K) ρ(j)²],   ρ(j) = Σ_n w[n] w[n + jS] / Σ_n w[n]²,

with S = nperseg − noverlap the hop. The equivalent number of independent
averages is the inverse of that factor, :func:`effective_averages`. For the
periodic Hann window at 50 % overlap ρ(1) = 1/6 and ρ(j ≥ 2) = 0, so
n_d = K / (1 + (1/18)(1 − 1/K)) ≈ 0.947 K; at 75 % overlap n_d ≈ 0.52 K (the
extra segments buy little); without overlap n_d = K.

Merging neighbouring frequency bins (the log grid of :mod:`frf.grid`) averages
m bins whose estimates are correlated through the window's spectral leakage:
the correlation of bins d apart is ρ_f(d) = |Σ_n w[n]² e^{−2πi d n/N}| / Σ_n w[n]²
(Hann: 2/3, 1/6, 0, ...; boxcar: 0). The same formula with ρ_f in place of ρ
gives the equivalent number of independent bins; n_d of a merged bin is taken
as the product of the two factors (an approximation that treats the time and
frequency correlations as separable).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "bin_correlation",
    "effective_averages",
    "effective_bins",
    "random_error",
    "response_variance",
]


def _equivalent(k: int, rho2: np.ndarray) -> float:
    """``k / (1 + 2 Σ_{j=1}^{k−1} (1 − j/k) ρ_j²)`` with ρ_j² = rho2[j − 1] (0 beyond)."""
    if k <= 1:
        return float(max(k, 1))
    j = np.arange(1, k)
    r = np.zeros(k - 1)
    m = min(k - 1, rho2.size)
    r[:m] = rho2[:m]
    return float(k / (1.0 + 2.0 * np.sum((1.0 - j / k) * r)))


def effective_averages(window: np.ndarray, noverlap: int, n_segments: int) -> float:
    """Equivalent number of independent averages of a Welch estimate (Welch 1967).

    Parameters
    ----------
    window : ndarray, shape (nperseg,)
        The window applied to each segment.
    noverlap : int
        Samples shared by consecutive segments.
    n_segments : int
        Number of segments K averaged.

    Returns
    -------
    float
        n_d in ``(0, K]``; K when the segments do not overlap.

    Examples
    --------
    >>> import scipy.signal
    >>> w = scipy.signal.get_window("hann", 1024)
    >>> round(effective_averages(w, 512, 100), 3)  # 100 / (1 + (1/18)(0.99))
    94.787
    >>> effective_averages(w, 0, 100)
    100.0
    """
    w = np.asarray(window, dtype=float)
    nperseg = w.size
    step = nperseg - int(noverlap)
    n_segments = int(n_segments)
    if n_segments <= 1:
        return 1.0
    energy = float(np.dot(w, w))
    lags = np.arange(1, n_segments)
    lags = lags[lags * step < nperseg]
    rho = np.array([np.dot(w[: nperseg - j * step], w[j * step :]) / energy for j in lags])
    return _equivalent(n_segments, rho**2)


def bin_correlation(window: np.ndarray, max_lag: int = 16) -> np.ndarray:
    """Squared correlation ρ_f(d)² of periodogram bins d = 1..max_lag apart.

    ``ρ_f(d) = |DFT_d(w²)| / Σ w²`` (for Gaussian data the correlation of |X_k|²
    and |X_{k+d}|² is the square of that of X_k and X_{k+d}).
    """
    w2 = np.asarray(window, dtype=float) ** 2
    spectrum = np.fft.rfft(w2)
    rho = np.zeros(max_lag)
    m = min(max_lag, spectrum.size - 1)
    rho[:m] = np.abs(spectrum[1 : m + 1]) / w2.sum()
    rho[rho < 1e-12] = 0.0
    return rho**2


def effective_bins(m: int, rho2: np.ndarray) -> float:
    """Equivalent number of independent bins among ``m`` merged neighbours."""
    return _equivalent(int(m), np.asarray(rho2, dtype=float))


def random_error(coherence: np.ndarray, n_d: np.ndarray | float) -> np.ndarray:
    """Bendat & Piersol normalized random error ``sqrt(1 − γ²) / (|γ| sqrt(2 n_d))``.

    The same number is the magnitude's relative standard deviation and the
    phase's standard deviation in radians. Returns inf where γ² = 0.

    Examples
    --------
    >>> float(random_error(0.5, 8))   # sqrt(0.5) / (sqrt(0.5) * 4)
    0.25
    """
    g2 = np.clip(np.asarray(coherence, dtype=float), 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.sqrt(1.0 - g2) / np.sqrt(2.0 * g2 * np.asarray(n_d, dtype=float))


def response_variance(
    response: np.ndarray, coherence: np.ndarray, n_d: np.ndarray | float
) -> np.ndarray:
    """Variance of the complex estimate, ``|H|² (1 − γ²) / (γ² n_d)`` (= 2 |H|² ε²)."""
    g2 = np.clip(np.asarray(coherence, dtype=float), 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.abs(response) ** 2 * (1.0 - g2) / (g2 * np.asarray(n_d, dtype=float))
    return np.where(np.isfinite(v), v, np.where(np.isfinite(response), np.inf, np.nan))
