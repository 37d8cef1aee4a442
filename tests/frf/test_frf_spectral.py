"""frf.estimate: tier (a) hand-derived facts, tier (b) scipy and pyFRF, tier (c) Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

import frf
from frf.errors import (
    ConstantInputError,
    ConstantSignalError,
    FRFError,
    LengthMismatchError,
    NonFiniteError,
    SegmentLengthError,
)

FS = 100.0


def _system():
    """A damped second-order discrete system (resonance near 10 Hz at fs = 100 Hz)."""
    return scipy.signal.butter(2, 0.2)


def _true(freq_hz, b, a):
    _, h = scipy.signal.freqz(b, a, worN=freq_hz, fs=FS)
    return h


# ------------------------------------------------------------------ tier (a)
def test_one_segment_gives_unit_coherence():
    rng = np.random.default_rng(1)
    u = rng.standard_normal(512)
    y = rng.standard_normal((512, 2))  # unrelated to u: still 1 with one segment
    h = frf.estimate(u, y, FS, nperseg=512)
    assert h.n_averages == 1
    np.testing.assert_allclose(h.coherence, 1.0, rtol=0, atol=1e-12)
    # and the error bound is then zero: one average says nothing about noise
    np.testing.assert_allclose(h.magnitude_rel_error, 0.0, rtol=0, atol=1e-5)


def test_coherence_of_signal_with_itself_is_one():
    rng = np.random.default_rng(2)
    x = rng.standard_normal(8192)
    h = frf.estimate(x, x, FS, nperseg=256)
    np.testing.assert_allclose(h.coherence, 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(h.response, 1.0, rtol=1e-12, atol=0)
    for est in ("H2", "Hv"):
        np.testing.assert_allclose(
            frf.estimate(x, x, FS, nperseg=256, estimator=est).response, 1.0, rtol=1e-12
        )


def test_scaled_copy_gives_gain_and_unit_coherence():
    rng = np.random.default_rng(3)
    x = rng.standard_normal(4096)
    h = frf.estimate(x, np.column_stack([2.5 * x, -x]), FS, nperseg=128)
    np.testing.assert_allclose(h.response[0, 0], 2.5, rtol=1e-12)
    np.testing.assert_allclose(h.response[1, 0], -1.0, rtol=1e-12)
    np.testing.assert_allclose(h.coherence, 1.0, atol=1e-12)


def test_shapes_names_and_settings():
    rng = np.random.default_rng(4)
    u = rng.standard_normal(3000)
    y = rng.standard_normal((3000, 3))
    h = frf.estimate(u, y, FS, nperseg=300, noverlap=100, input_name="M_mot",
                     output_names=["theta_p", "omega_p", "M_tb"], input_unit="Nm",
                     output_units=["rad", "rad/s", "Nm"])
    assert h.response.shape == (3, 1, 151)
    assert h.coherence.shape == (3, 1, 151)
    assert h.n_averages == (3000 - 300) // 200 + 1
    assert h.output_names == ("theta_p", "omega_p", "M_tb")
    assert h.units["omega_p"] == "rad/s" and h.units["M_mot"] == "Nm"
    assert h.response_units[2][0] == "Nm/Nm"
    assert h.settings["nperseg"] == 300 and h.settings["noverlap"] == 100
    np.testing.assert_allclose(h.freq_hz[1], FS / 300, rtol=1e-15)


def _monte_carlo(b, a, noise, runs, n, nperseg, eps_max=np.inf):
    """Coverage of the 2-sigma bound (magnitude, phase) and empirical/predicted std ratio."""
    rel, ph, eps = [], [], []
    for seed in range(runs):
        rng = np.random.default_rng(100 + seed)
        u = rng.standard_normal(n)
        y = scipy.signal.lfilter(b, a, u) + noise * rng.standard_normal(n)
        h = frf.estimate(u, y, FS, nperseg=nperseg).select(1.0, FS / 2 - 1.0)
        g = _true(h.freq_hz, b, a)
        rel.append(np.abs(h.response[0, 0]) / np.abs(g) - 1.0)
        ph.append(np.angle(h.response[0, 0] / g))
        eps.append(h.magnitude_rel_error[0, 0])
        np.testing.assert_array_equal(h.phase_std_rad, h.magnitude_rel_error)
    rel, ph, eps = np.array(rel), np.array(ph), np.array(eps)
    use = eps.mean(axis=0) <= eps_max
    rel, ph, eps = rel[:, use], ph[:, use], eps[:, use]
    cover_mag = np.mean(np.abs(rel) <= 2 * eps)
    cover_ph = np.mean(np.abs(ph) <= 2 * eps)
    std_ratio = np.median(rel.std(axis=0) / eps.mean(axis=0))
    return cover_mag, cover_ph, std_ratio, eps


@pytest.mark.slow
def test_white_noise_through_fir_within_error_bound():
    """>= 95 % of (run, bin) pairs within 2 sigma of the true FRF, magnitude and phase."""
    cover_mag, cover_ph, std_ratio, eps = _monte_carlo([1.0, 0.5, 0.25], [1.0], 0.8, 100,
                                                       n=65536, nperseg=256)
    assert eps.shape == (100, 123)
    assert cover_mag >= 0.95 and cover_ph >= 0.95
    # the bound is right, not just wide: its sigma is the observed spread (±10 %)
    np.testing.assert_allclose(std_ratio, 1.0, rtol=0.1)
    assert 0.01 < np.median(eps) < 0.2


@pytest.mark.slow
def test_white_noise_through_second_order_system_within_error_bound():
    """Second-order low pass, where the first-order bound holds (eps <= 0.1; Bendat &
    Piersol's formula is an approximation for small errors): pass band and roll-off."""
    b, a = _system()
    cover_mag, cover_ph, std_ratio, eps = _monte_carlo(b, a, 0.3, 20, n=1 << 17, nperseg=2048,
                                                       eps_max=0.1)
    assert eps.shape[1] >= 300
    assert cover_mag >= 0.95 and cover_ph >= 0.95
    np.testing.assert_allclose(std_ratio, 1.0, rtol=0.1)


def test_input_noise_biases_h1_low_and_leaves_h2_unbiased():
    b, a = _system()
    rng = np.random.default_rng(5)
    n = 1 << 17
    u = rng.standard_normal(n)
    y = scipy.signal.lfilter(b, a, u)
    u_meas = u + 0.5 * rng.standard_normal(n)  # noise/input power 0.25 -> H1 scaled by 0.8
    h1 = frf.estimate(u_meas, y, FS, nperseg=256, estimator="H1").select(1.0, 15.0)
    h2 = frf.estimate(u_meas, y, FS, nperseg=256, estimator="H2").select(1.0, 15.0)
    g = _true(h1.freq_hz, b, a)
    ratio1 = np.abs(h1.response[0, 0]) / np.abs(g)
    ratio2 = np.abs(h2.response[0, 0]) / np.abs(g)
    np.testing.assert_allclose(np.median(ratio1), 0.8, rtol=0.02)
    np.testing.assert_allclose(np.median(ratio2), 1.0, rtol=0.02)


def test_output_noise_biases_h2_high_and_leaves_h1_unbiased():
    b, a = _system()
    rng = np.random.default_rng(6)
    n = 1 << 17
    u = rng.standard_normal(n)
    y0 = scipy.signal.lfilter(b, a, u)
    y = y0 + 0.3 * rng.standard_normal(n)
    h1 = frf.estimate(u, y, FS, nperseg=256, estimator="H1").select(1.0, 15.0)
    h2 = frf.estimate(u, y, FS, nperseg=256, estimator="H2").select(1.0, 15.0)
    g = _true(h1.freq_hz, b, a)
    ratio1 = np.abs(h1.response[0, 0]) / np.abs(g)
    ratio2 = np.abs(h2.response[0, 0]) / np.abs(g)
    np.testing.assert_allclose(np.median(ratio1), 1.0, rtol=0.02)
    # H2 = G (1 + S_nn / S_y0y0) >= G: biased high everywhere
    expected = 1.0 + 0.09 / np.abs(g) ** 2  # S_nn / S_uu = 0.3**2 for white u
    assert np.all(ratio2 > 1.0)
    np.testing.assert_allclose(np.median(ratio2 / expected), 1.0, rtol=0.03)


def test_hv_lies_between_h1_and_h2():
    b, a = _system()
    rng = np.random.default_rng(7)
    n = 1 << 15
    u = rng.standard_normal(n)
    y = scipy.signal.lfilter(b, a, u)
    um, ym = u + 0.3 * rng.standard_normal(n), y + 0.3 * rng.standard_normal(n)
    mags = [np.abs(frf.estimate(um, ym, FS, nperseg=256, estimator=e).response[0, 0, 1:-1])
            for e in ("H1", "Hv", "H2")]
    assert np.all(mags[0] <= mags[1] * (1 + 1e-12))
    assert np.all(mags[1] <= mags[2] * (1 + 1e-12))


# ------------------------------------------------------------------ tier (b)
@pytest.mark.parametrize(
    "kw",
    [
        dict(nperseg=256),
        dict(nperseg=255, noverlap=100),
        dict(nperseg=512, noverlap=0, window=("tukey", 0.25)),
        dict(nperseg=200, window="boxcar", detrend="linear"),
        dict(nperseg=128, noverlap=96, window="hamming", detrend=False),
    ],
)
def test_matches_scipy_csd_welch_coherence(kw):
    rng = np.random.default_rng(8)
    n = 10_000
    u = rng.standard_normal(n) + 0.01 * np.arange(n) / n
    b, a = _system()
    y = np.column_stack([scipy.signal.lfilter(b, a, u) + 0.2 * rng.standard_normal(n),
                         rng.standard_normal(n) + 3.0])
    h = frf.estimate(u, y, FS, **kw)
    sk = {k: v for k, v in kw.items()}
    f, puu = scipy.signal.welch(u, FS, **sk)
    np.testing.assert_allclose(h.freq_hz, f, rtol=1e-12, atol=0)
    # with a boxcar window and detrending the DC bin is rounding noise in both
    k0 = 1 if kw.get("window") == "boxcar" else 0
    for i in range(2):
        _, puy = scipy.signal.csd(u, y[:, i], FS, **sk)
        _, coh = scipy.signal.coherence(u, y[:, i], FS, **sk)
        np.testing.assert_allclose(h.response[i, 0, k0:], (puy / puu)[k0:], rtol=1e-10, atol=0)
        np.testing.assert_allclose(h.coherence[i, 0, k0:], coh[k0:], rtol=1e-10, atol=0)


def test_spectra_match_scipy():
    rng = np.random.default_rng(9)
    u, y = rng.standard_normal(5000), rng.standard_normal((5000, 2))
    s = frf.cross_spectra(u, y, FS, nperseg=500)
    np.testing.assert_allclose(s.G_uu, scipy.signal.welch(u, FS, nperseg=500)[1], rtol=1e-10)
    np.testing.assert_allclose(s.G_yy[1], scipy.signal.welch(y[:, 1], FS, nperseg=500)[1],
                               rtol=1e-10)
    np.testing.assert_allclose(s.G_uy[0], scipy.signal.csd(u, y[:, 0], FS, nperseg=500)[1],
                               rtol=1e-10)


def test_matches_pyfrf_on_same_segments_and_window():
    pyFRF = pytest.importorskip("pyFRF")
    rng = np.random.default_rng(10)
    n, nperseg, noverlap, fs = 20_000, 512, 256, 200
    u = rng.standard_normal(n)
    b, a = _system()
    y = np.vstack([scipy.signal.lfilter(b, a, u) + 0.2 * rng.standard_normal(n),
                   scipy.signal.lfilter([0.3, 0.2], [1.0], u) + 0.5 * rng.standard_normal(n)])
    # pyFRF's "hann" csd window is numpy's symmetric np.hanning; pass the same array here
    ref = pyFRF.FRF(fs, exc=u[None, None, :], resp=y[None, :, :], exc_type="f", resp_type="d",
                    window="hann", nperseg=nperseg, noverlap=noverlap, fft_len=nperseg)
    win = np.hanning(nperseg)
    for est in ("H1", "H2", "Hv"):
        h = frf.estimate(u, y.T, float(fs), nperseg=nperseg, noverlap=noverlap, window=win,
                         estimator=est)
        theirs = getattr(ref, f"get_{est}")()
        np.testing.assert_allclose(h.freq_hz, ref.get_f_axis(), rtol=1e-12)
        np.testing.assert_allclose(h.response[:, :, 1:], theirs[:, :, 1:], rtol=1e-8, atol=0)
    h = frf.estimate(u, y.T, float(fs), nperseg=nperseg, noverlap=noverlap, window=win)
    np.testing.assert_allclose(h.coherence[:, 0, 1:], np.real(ref.get_coherence())[:, 1:],
                               rtol=1e-8)


# ------------------------------------------------------------------ bad input
def test_mismatched_lengths():
    with pytest.raises(LengthMismatchError, match="u has 100 samples but y has 99"):
        frf.estimate(np.ones(100), np.zeros(99), FS, nperseg=32)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite(bad):
    rng = np.random.default_rng(11)
    u, y = rng.standard_normal(200), rng.standard_normal((200, 2))
    u2 = u.copy()
    u2[17] = bad
    with pytest.raises(NonFiniteError, match="u .*index 17"):
        frf.estimate(u2, y, FS, nperseg=64)
    y2 = y.copy()
    y2[40, 1] = bad
    with pytest.raises(NonFiniteError, match="y: .*index 40"):
        frf.estimate(u, y2, FS, nperseg=64)


def test_nperseg_too_long_and_noverlap():
    u = np.random.default_rng(12).standard_normal(100)
    with pytest.raises(SegmentLengthError, match="nperseg = 101 is longer than the signal"):
        frf.estimate(u, u, FS, nperseg=101)
    with pytest.raises(SegmentLengthError, match="noverlap"):
        frf.estimate(u, u, FS, nperseg=50, noverlap=50)
    with pytest.raises(SegmentLengthError, match="window"):
        frf.estimate(u, u, FS, nperseg=50, window=np.ones(49))


def test_constant_input_and_output():
    rng = np.random.default_rng(13)
    with pytest.raises(ConstantInputError, match="'M_mot' is constant"):
        frf.estimate(np.full(200, 0.4), rng.standard_normal(200), FS, nperseg=64,
                     input_name="M_mot")
    with pytest.raises(ConstantSignalError, match="'M_tb' is constant"):
        frf.estimate(rng.standard_normal(200), np.column_stack([rng.standard_normal(200),
                     np.zeros(200)]), FS, nperseg=64, output_names=["theta_p", "M_tb"])


def test_typed_errors_are_value_errors():
    for cls in (LengthMismatchError, NonFiniteError, SegmentLengthError, ConstantInputError):
        assert issubclass(cls, FRFError) and issubclass(cls, ValueError)


def test_unknown_estimator_and_bad_fs():
    u = np.random.default_rng(14).standard_normal(256)
    with pytest.raises(FRFError, match="estimator"):
        frf.estimate(u, u, FS, nperseg=64, estimator="H3")
    with pytest.raises(FRFError, match="fs"):
        frf.estimate(u, u, -1.0, nperseg=64)
