"""Log grid, nperseg trade-off, n_d with overlap and merged bins, Bendat & Piersol bounds."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import frf
from frf.errors import SegmentLengthError, ShapeError
from frf.grid import get_window
from frf.uncertainty import bin_correlation, effective_averages, effective_bins, random_error

FS = 1000.0


# ---------------------------------------------------------------- tier (a)
def test_effective_averages_hand_values():
    w = scipy.signal.get_window("hann", 1000)
    # no overlap: independent
    assert effective_averages(w, 0, 50) == 50.0
    # Hann at 50 %: rho(1) = 1/6 (Welch 1967), n_d = K / (1 + 2 (1 - 1/K) / 36)
    np.testing.assert_allclose(effective_averages(w, 500, 50), 50 / (1 + (1 - 1 / 50) / 18),
                               rtol=1e-12)
    # boxcar at 50 %: rho(1) = 1/2
    np.testing.assert_allclose(effective_averages(np.ones(1000), 500, 10),
                               10 / (1 + 2 * 0.9 * 0.25), rtol=1e-12)
    assert effective_averages(w, 500, 1) == 1.0


def test_bin_correlation_hand_values():
    # Hann: DFT of w^2 at bins 1, 2 relative to bin 0 is 2/3 and 1/6
    rho2 = bin_correlation(scipy.signal.get_window("hann", 64), 4)
    np.testing.assert_allclose(rho2, [4 / 9, 1 / 36, 0, 0], atol=1e-14)
    np.testing.assert_allclose(bin_correlation(np.ones(64), 3), 0.0, atol=0)
    assert effective_bins(10, np.zeros(3)) == 10.0


def test_random_error_formula():
    np.testing.assert_allclose(random_error(0.5, 8), 0.25, rtol=1e-15)
    np.testing.assert_allclose(random_error(1.0, 3), 0.0, atol=0)
    assert np.isinf(random_error(0.0, 3))


def test_effective_averages_match_monte_carlo_psd_variance():
    """Variance of the Welch PSD of white noise is 1/n_d of the mean squared (tier c)."""
    nperseg, noverlap = 128, 96  # 75 % overlap: n_d well below K
    runs = []
    for seed in range(200):
        x = np.random.default_rng(seed).standard_normal(128 * 40)
        runs.append(scipy.signal.welch(x, nperseg=nperseg, noverlap=noverlap)[1][5:60])
    runs = np.array(runs)
    rel_var = np.mean(runs.var(axis=0) / runs.mean(axis=0) ** 2)
    k = (128 * 40 - nperseg) // (nperseg - noverlap) + 1
    n_d = effective_averages(scipy.signal.get_window("hann", nperseg), noverlap, k)
    assert n_d < 0.6 * k
    np.testing.assert_allclose(rel_var * n_d, 1.0, rtol=0.1)


def test_log_grid():
    g = frf.log_grid(0.01, 20.0, 10)
    np.testing.assert_allclose(np.diff(np.log10(g)), 0.1, rtol=1e-12)
    assert g[0] == 0.01 and g[-1] <= 20.0
    with pytest.raises(ShapeError):
        frf.log_grid(0.0, 1.0, 10)


def test_merge_log_averages_spectra_and_counts_bins():
    rng = np.random.default_rng(1)
    u = rng.standard_normal(20_000)
    y = np.column_stack([2.0 * u, u + rng.standard_normal(u.size)])
    s = frf.cross_spectra(u, y, FS, nperseg=20_000, window="boxcar")
    m = frf.merge_log(s, 10)
    assert np.all(np.diff(m.freq_hz) > 0) and m.freq_hz[0] > 0
    assert m.bins_merged.sum() == np.sum(s.freq_hz > 0)  # every non-DC bin used once
    # a merged point is the mean of its bins
    last = slice(s.freq_hz.size - m.bins_merged[-1], None)
    np.testing.assert_allclose(m.G_uy[:, -1], s.G_uy[:, last].mean(axis=1), rtol=1e-12)
    np.testing.assert_allclose(m.freq_hz[-1], s.freq_hz[last].mean(), rtol=1e-12)
    # boxcar bins are uncorrelated: n_d = number of bins
    np.testing.assert_allclose(m.n_independent, m.bins_merged, rtol=1e-12)
    h = frf.from_spectra(m)
    np.testing.assert_allclose(h.response[0, 0], 2.0, rtol=1e-12)
    # the noisy channel: coherence 1/2 on average once many bins are merged
    np.testing.assert_allclose(np.median(h.coherence[1, 0, -10:]), 0.5, rtol=0.1)


def test_merged_bins_of_hann_window_are_correlated():
    rng = np.random.default_rng(2)
    u = rng.standard_normal(8192)
    s = frf.cross_spectra(u, u, FS, nperseg=8192, window="hann")
    m = frf.merge_log(s, 5)
    big = m.bins_merged > 50
    ratio = m.n_independent[big] / m.bins_merged[big]
    np.testing.assert_allclose(ratio, 1 / (1 + 2 * (4 / 9 + 1 / 36)), rtol=0.05)


def test_segment_plan_trade_off():
    p = frf.segment_plan(600_000, FS, f_min_hz=0.5)
    assert p.nperseg == 8000 and p.resolution_hz == 0.125
    assert p.lowest_usable_hz == pytest.approx(0.5, rel=1e-12)
    assert p.n_segments == (600_000 - 8000) // 4000 + 1
    assert p.n_independent < p.n_segments
    np.testing.assert_allclose(p.relative_error(0.9), random_error(0.9, p.n_independent),
                               rtol=1e-15)
    q = frf.segment_plan(600_000, FS, n_averages=20)
    assert q.n_segments >= 20
    assert frf.segment_plan(600_000, FS, nperseg=q.nperseg + 2000).n_segments < 20
    # 0.01 Hz needs 400 s segments at min_bins = 4: a 5-minute record cannot
    with pytest.raises(SegmentLengthError, match="needs nperseg >= 400000"):
        frf.segment_plan(300_000, FS, f_min_hz=0.01)
    with pytest.raises(ShapeError, match="exactly one"):
        frf.segment_plan(1000, FS, f_min_hz=1.0, nperseg=100)


# ------------------------------------------- tier (c): the paper's sweep band
@pytest.fixture(scope="module")
def sweep():
    """0.01-20 Hz log sweep at 1 kHz (the paper's EPAS sweep, sec. II-B) through a resonant
    second-order plant (8 Hz, zeta 0.2) with output noise."""
    T = 600.0
    t = np.arange(0.0, T, 1.0 / FS)
    u = 0.4 * scipy.signal.chirp(t, 0.01, T, 20.0, method="logarithmic", phi=-90)
    wn, zeta = 2 * np.pi * 8.0, 0.2
    b, a = scipy.signal.bilinear([wn**2], [1.0, 2 * zeta * wn, wn**2], FS)
    rng = np.random.default_rng(3)
    y = scipy.signal.lfilter(b, a, u) + 0.002 * rng.standard_normal(t.size)
    return u, y, b, a


def test_sweep_gives_usable_frf_across_band_on_log_grid(sweep):
    u, y, b, a = sweep
    band = frf.sweep_band(u, FS)
    h = frf.estimate(u, y, FS, nperseg=u.size, window="boxcar", points_per_decade=40,
                     band=band)
    assert h.excited is not None and h.excited.sum() >= 120
    inside = h.select(0.012, 18.0)
    assert inside.excited.all()
    assert inside.freq_hz[0] < 0.015  # resolution reaches the bottom of the band
    _, g = scipy.signal.freqz(b, a, worN=inside.freq_hz, fs=FS)
    err = np.abs(inside.response[0, 0] / g - 1.0)
    assert err.max() < 0.01
    assert inside.coherence.min() > 0.99
    # above the band the data say nothing: coherence collapses there
    above = h.select(40.0, 200.0)
    assert not above.excited.any() and np.median(above.coherence) < 0.05
    # many merged bins at the top of the band, few at the bottom
    assert inside.n_independent[-1] > 100 * inside.n_independent[0]


def test_plain_welch_cannot_reach_the_bottom_of_the_sweep(sweep):
    u, y, b, a = sweep
    h = frf.estimate(u, y, FS, nperseg=4096)
    plan = frf.segment_plan(u.size, FS, nperseg=4096)
    assert plan.lowest_usable_hz > 0.9  # a hundred times above the sweep start
    low = h.select(0.0, 0.1)
    assert low.n_freq == 1  # only DC below 0.1 Hz


@pytest.mark.parametrize("n", [2, 3, 7, 256, 1001, 4096, 60000])
def test_hann_window_equals_scipys_to_the_bit(n):
    assert np.array_equal(get_window("hann", n), scipy.signal.get_window("hann", n))


def test_other_windows_come_from_scipy():
    for w in ("hamming", "boxcar", ("tukey", 0.25)):
        assert np.array_equal(get_window(w, 500), scipy.signal.get_window(w, 500))
