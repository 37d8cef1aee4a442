"""The sweep estimator (the whole record's response) against a known filter and against H1."""

import numpy as np
import pytest
import scipy.signal

import frf
from frf.errors import ShapeError
from frf.spectral import sweep_kernel_hz, sweep_response

FS = 1000.0


def _tapered_chirp(duration_s, f0=0.2, f1=20.0):
    t = np.arange(0.0, duration_s, 1 / FS)
    u = scipy.signal.chirp(t, f0, duration_s, f1, method="logarithmic")
    ramp = np.clip(np.minimum(t, duration_s - t) / 1.0, 0.0, 1.0)
    return u * ramp


def _plant():
    # a lightly damped resonance at 5 Hz (ζ = 0.05) and a slow pole: H'' is large
    b, a = scipy.signal.bilinear([0.0, 0.0, (2 * np.pi * 5) ** 2],
                                 [1.0, 2 * 0.05 * 2 * np.pi * 5, (2 * np.pi * 5) ** 2], FS)
    return b, a


def test_exact_on_a_complete_sweep_where_welch_h1_is_biased():
    """Noise-free, the record holds the whole response: Y/U is the response itself.

    The only error left is the average over the k fine bins (a kernel of standard
    deviation σ = sweep_kernel_hz): ½σ²H″/H, below 1e-4 of the response except at the
    resonance peak; Welch H1 with Hann segments is off by percent there.
    """
    u = _tapered_chirp(60.0)
    pad = np.zeros(10_000)
    u = np.concatenate([pad, u, pad])
    b, a = _plant()
    y = scipy.signal.lfilter(b, a, u)
    nps = 20_000
    sweep = frf.estimate(u, y, FS, nperseg=nps, estimator="sweep").select(0.5, 15.0)
    h1 = frf.estimate(u, y, FS, nperseg=nps, estimator="H1").select(0.5, 15.0)
    _, H = scipy.signal.freqz(b, a, worN=sweep.freq_hz, fs=FS)
    err_sweep = np.abs(sweep.response[0, 0] / H - 1)
    err_h1 = np.abs(h1.response[0, 0] / H - 1)
    assert sweep.estimator == "sweep" and sweep.settings["kernel_hz"] > 0
    assert np.median(err_sweep) < 1e-4
    assert np.max(err_h1) > 10 * np.max(err_sweep)
    # the remaining error is the kernel's: the average of H over the fine bins
    k = -(-u.size // nps)
    fine = FS / (k * nps)
    offsets = np.arange(-(k // 2), k // 2 + 1)
    taps = np.ones(offsets.size)
    if k % 2 == 0:
        taps[0] = taps[-1] = 0.5
    taps /= taps.sum()
    avg = sum(w * scipy.signal.freqz(b, a, worN=sweep.freq_hz + r * fine, fs=FS)[1]
              for r, w in zip(offsets, taps, strict=True))
    np.testing.assert_allclose(sweep.response[0, 0], avg, rtol=1e-6)
    assert sweep.settings["kernel_hz"] == pytest.approx(fine * np.sqrt(np.sum(taps * offsets**2)))


def test_noise_averages_like_welch():
    """Output noise: the sweep estimate's scatter is of the order of the H1 random error."""
    rng = np.random.default_rng(3)
    u = np.concatenate([np.zeros(5000), _tapered_chirp(60.0), np.zeros(5000)])
    b, a = _plant()
    y0 = scipy.signal.lfilter(b, a, u)
    errs = []
    for _ in range(20):
        y = y0 + 0.01 * rng.standard_normal(u.size)
        h = frf.estimate(u, y, FS, nperseg=14_000, estimator="sweep").select(1.0, 15.0)
        _, H = scipy.signal.freqz(b, a, worN=h.freq_hz, fs=FS)
        errs.append(h.response[0, 0] - H)
    sd = np.std(np.array(errs), axis=0)
    bound = np.sqrt(h.response_variance[0, 0])
    ratio = np.median(sd / bound)
    assert 0.3 < ratio < 3.0, ratio


def test_sweep_needs_the_linear_grid_and_spectra_cannot_give_it():
    u = _tapered_chirp(10.0)
    with pytest.raises(ShapeError, match="linear"):
        frf.estimate(u, u, FS, nperseg=2000, estimator="sweep", points_per_decade=20)
    spectra = frf.cross_spectra(u, u, FS, nperseg=2000)
    with pytest.raises(ShapeError, match="sweep"):
        frf.from_spectra(spectra, "sweep")


def test_kernel_hz_by_hand():
    # k = 4: taps 1/8, 1/4, 1/4, 1/4, 1/8 on offsets -2..2: second moment 1.5 fine bins²
    assert sweep_kernel_hz(160_000, 40_000, 1000.0) == pytest.approx(
        1000.0 / 160_000 * np.sqrt(1.5))
    # k = 3: three equal taps on -1..1 (fine bins of 90 Hz / 90 = 1 Hz): second moment 2/3
    assert sweep_kernel_hz(90, 30, 90.0) == pytest.approx(np.sqrt(2 / 3))
    # identity: one segment is the whole record, one bin each
    u = _tapered_chirp(5.0)
    r = sweep_response(u, u[:, None], u.size)
    assert np.allclose(r[0, 1:100], 1.0)
