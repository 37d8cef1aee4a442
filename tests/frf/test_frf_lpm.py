"""The local polynomial estimator against known discrete systems (scipy's exact response)."""

import numpy as np
import pytest
import scipy.fft
import scipy.signal

from frf.errors import ShapeError
from frf.local import record_dft
from frf.lpm import MAX_VARIANCE_INFLATION, local_polynomial, noise_spectrum
from frf.lrm import local_rational

FS = 100.0


def _resonance(f0=5.0, zeta=0.08):
    """A ZOH-discretized second-order resonance: (b, a) and its exact response."""
    w0 = 2 * np.pi * f0
    b, a, _ = scipy.signal.cont2discrete(([w0**2], [1.0, 2 * zeta * w0, w0**2]), 1 / FS,
                                         method="zoh")
    b, a = np.ravel(b), np.ravel(a)
    return b, a, (lambda f: scipy.signal.freqz(b, a, worN=f, fs=FS)[1])


def test_record_cut_mid_motion_has_no_leakage_error():
    b, a, G = _resonance()
    u = np.random.default_rng(0).standard_normal(40_000)
    y = scipy.signal.lfilter(b, a, u)  # the record ends while the plant rings
    est = local_polynomial(u, y, FS, band=(0.5, 20.0))
    f = est.frf.freq_hz
    lpm_err = np.max(np.abs(est.frf.response[0, 0] - G(f)) / np.abs(G(f)))
    k = est.lines
    ratio = scipy.fft.rfft(y)[k] / scipy.fft.rfft(u)[k]  # the plain ratio: O(1/N) leakage
    ratio_err = np.max(np.abs(ratio - G(f)) / np.abs(G(f)))
    # the approximation bound (B_LPM/B_3dB)^(R+2): 25 lines of 0.0025 Hz against 0.8 Hz
    bound = (25 * FS / u.size / (2 * 0.08 * 5.0)) ** 4
    assert lpm_err < 2 * bound < 0.05 * ratio_err
    # the transient is Y - G U, what the plain ratio left in (T̂ also takes the local
    # approximation error of Ĝ·U, so compare its shape, not its last digits)
    T = scipy.fft.rfft(y)[k] - G(f) * scipy.fft.rfft(u)[k]
    similarity = abs(np.vdot(est.transient[0], T)) / (np.linalg.norm(est.transient[0])
                                                      * np.linalg.norm(T))
    assert similarity > 0.99


def test_stopped_sweep_lines_the_transient_hides_are_flagged():
    b, a, G = _resonance(f0=8.0)
    t = np.arange(0.0, 0.93 * 200.0, 1 / FS)
    k = np.log(20.0 / 0.1) / 200.0
    u = np.sin(2 * np.pi * 0.1 * (np.exp(k * t) - 1) / k)  # stopped at 93 %: ends at ~14 Hz
    y = scipy.signal.lfilter(b, a, u)
    est = local_polynomial(u, y, FS, band=(0.2, 19.0))
    h = est.frf
    ok = np.isfinite(h.response_variance[0, 0])
    f_end = 0.1 * np.exp(k * t[-1])
    assert not ok[h.freq_hz > f_end].any()  # nothing excited there, nothing resolved
    # resolved from 8 half-widths above DC (0.52 Hz here) to where the sweep's end hides it
    assert ok[(h.freq_hz > 0.6) & (h.freq_hz < 0.6 * f_end)].all()
    rel = np.abs(h.response[0, 0, ok] / G(h.freq_hz[ok]) - 1)
    assert rel.max() < 1e-4
    assert h.settings["unresolved_lines"] == np.count_nonzero(~ok)
    assert h.settings["max_variance_inflation"] == MAX_VARIANCE_INFLATION


@pytest.mark.slow  # about 8 s
def test_noise_covariance_is_calibrated_across_outputs():
    """|Ĝ − G|²/var over seeds and lines; the cross term of two outputs sharing noise."""
    b, a, G = _resonance()
    rng = np.random.default_rng(1)
    u = rng.standard_normal(20_000)
    y0 = scipy.signal.lfilter(b, a, u)
    z2, cross, pred = [], [], []
    for _ in range(40):
        common = 0.05 * rng.standard_normal(u.size)
        Y = np.column_stack([y0 + common + 0.05 * rng.standard_normal(u.size),
                             2 * y0 + common + 0.05 * rng.standard_normal(u.size)])
        h = local_polynomial(u, Y, FS, band=(1.0, 30.0)).frf
        sel = slice(0, None, 25)  # estimates 25 lines apart share no line: independent
        g = G(h.freq_hz[sel])
        e0, e1 = h.response[0, 0, sel] - g, h.response[1, 0, sel] - 2 * g
        z2.append(np.abs(e0) ** 2 / h.response_variance[0, 0, sel])
        cross.append(e0 * np.conj(e1))
        pred.append(h.output_covariance[0, 1, sel])
    z2 = np.concatenate(z2)
    dof = float(np.median(h.dof))
    # with a variance estimated on `dof` degrees of freedom, E z² = dof / (dof - 1); z² is
    # about exponential, so its mean over n values has a standard error of 1/√n
    assert abs(z2.mean() - dof / (dof - 1)) < 4.0 / np.sqrt(z2.size)
    # the common noise correlates the two outputs by 1/2: predicted and seen agree
    ratio = np.mean(np.real(np.concatenate(cross))) / np.mean(np.real(np.concatenate(pred)))
    assert abs(ratio - 1.0) < 0.1


def test_a_second_measured_input_is_regressed_out_of_the_noise():
    """Y = G₁ u + G₂ d + v with d a measured load independent of u (no smooth multiple of
    it): regressed on u alone, G₂ d is counted as noise; with d as a second input the
    estimate is the noise's variance N σ² within its accuracy, and on a noise-free record
    far below it. A load that is a smooth multiple of u (collinear columns) keeps the
    regression's rank and is still right."""
    b, a, _ = _resonance()
    b2, a2, _ = _resonance(f0=12.0, zeta=0.2)
    rng = np.random.default_rng(3)
    n, sigma = 20_000, 0.01
    u, d = rng.standard_normal(n), scipy.signal.lfilter([1.0], [1.0, -0.9], rng.standard_normal(n))
    y0 = scipy.signal.lfilter(b, a, u) + 0.3 * scipy.signal.lfilter(b2, a2, d)
    v = sigma * rng.standard_normal(n)
    band = (1.0, 30.0)
    alone = noise_spectrum(u, y0 + v, FS, band=band).covariance[0, 0].real
    both = noise_spectrum(u, y0 + v, FS, band=band, noise_inputs=d)
    free = noise_spectrum(u, y0, FS, band=band, noise_inputs=d).covariance[0, 0].real
    level = n * sigma**2
    # the mean over the band: (lines / (2n + 1)) disjoint windows of q dof each
    q = float(np.median(both.dof)) / 5
    windows = both.lines.size / (2 * both.half_width + 1)
    accuracy = 1.0 / np.sqrt(q * windows)
    assert abs(np.mean(both.covariance[0, 0].real) / level - 1.0) < 4.0 * accuracy
    assert np.median(alone) / level > 10.0
    assert np.max(free) / level < 1e-3
    # q = 2n + 1 - (inputs + 1)(noise order + 1) = 25 - 3·5 per window, pooled over 5
    assert int(np.median(both.dof)) == 5 * 10
    # collinear: the load a filtered copy of u (its own smooth response)
    dc = scipy.signal.lfilter([0.2], [1.0, -0.5], u)
    col = noise_spectrum(u, y0 - 0.3 * scipy.signal.lfilter(b2, a2, d)
                         + scipy.signal.lfilter(b2, a2, dc) + v, FS, band=band, noise_inputs=dc)
    assert abs(np.mean(col.covariance[0, 0].real) / level - 1.0) < 4.0 * accuracy


def test_one_records_dfts_made_once_give_the_same_estimates():
    """An estimate from the record's DFTs made before (record_dft) is the estimate that
    makes them itself, to the bit, for the LPM, its noise spectrum and the LRM (the DFTs
    are the same function of the same arrays); the DFTs of another record are refused,
    whether another output, a differenced copy or a missing further input."""
    b, a, _ = _resonance()
    rng = np.random.default_rng(5)
    n = 6_007  # a prime: a length whose DFT is slow, the case the shared DFTs are for
    u, d = rng.standard_normal(n), rng.standard_normal(n)
    y = np.column_stack([scipy.signal.lfilter(b, a, u), 2.0 * u]) \
        + 0.01 * rng.standard_normal((n, 2))
    band = (2.0, 20.0)
    dft = record_dft(u, y, FS, d)
    pairs = [
        (local_polynomial(u, y, FS, band=band, noise_inputs=d),
         local_polynomial(u, y, FS, band=band, noise_inputs=d, dft=dft)),
        (local_rational(u, y, FS, band=band, noise_inputs=d),
         local_rational(u, y, FS, band=band, noise_inputs=d, dft=dft)),
    ]
    for own, shared in pairs:
        for field in ("response", "response_variance", "output_covariance", "coherence"):
            assert np.array_equal(getattr(own.frf, field), getattr(shared.frf, field),
                                  equal_nan=True), field
    own = noise_spectrum(u, y, FS, band=band, noise_inputs=d)
    shared = noise_spectrum(u, y, FS, band=band, noise_inputs=d, dft=dft)
    assert np.array_equal(own.covariance, shared.covariance)
    assert np.array_equal(own.dof, shared.dof)
    with pytest.raises(ShapeError, match="not the DFTs of this record"):
        local_polynomial(u, y[:, ::-1], FS, band=band, noise_inputs=d, dft=dft)
    with pytest.raises(ShapeError, match="not the DFTs of this record"):
        noise_spectrum(u, np.diff(y, axis=0, prepend=0.0), FS, band=band, noise_inputs=d,
                       dft=dft)
    with pytest.raises(ShapeError, match="not the DFTs of this record"):
        local_polynomial(u, y, FS, band=band, dft=dft)


def test_a_known_part_of_the_outputs_is_taken_out_before_the_noise_regression():
    """Y = G u + W + v with W a known spectrum that is no smooth multiple of u (a load's
    response computed elsewhere): given as ``known``, the estimate is the noise's
    variance N σ² within its accuracy; without it W counts as noise. A known part that
    is a smooth multiple of u (G·U itself) leaves the estimate as it was (to 1e-5 here:
    the resonance is not quite a polynomial across a window)."""
    b, a, G = _resonance()
    rng = np.random.default_rng(4)
    n, sigma = 20_000, 0.01
    u, load = rng.standard_normal(n), 0.3 * rng.standard_normal(n)
    v = sigma * rng.standard_normal(n)
    y = scipy.signal.lfilter(b, a, u) + load + v
    band = (1.0, 30.0)
    plain = noise_spectrum(u, y, FS, band=band)
    m = plain.half_width
    lines = np.arange(plain.lines[0] - m, plain.lines[-1] + m + 1)
    W = scipy.fft.rfft(load)[lines][None, :]
    given = noise_spectrum(u, y, FS, band=band, known=W)
    level = n * sigma**2
    q = float(np.median(given.dof)) / 5
    accuracy = 1.0 / np.sqrt(q * given.lines.size / (2 * m + 1))
    assert abs(np.mean(given.covariance[0, 0].real) / level - 1.0) < 4.0 * accuracy
    assert np.median(plain.covariance[0, 0].real) / level > 100.0
    GU = (G(lines * FS / n) * scipy.fft.rfft(u)[lines])[None, :]
    same = noise_spectrum(u, y, FS, band=band, known=GU)
    np.testing.assert_allclose(same.covariance, plain.covariance, rtol=1e-3)
    with pytest.raises(ShapeError, match="known"):
        noise_spectrum(u, y, FS, band=band, known=W[:, 1:])


def test_bad_windows_and_bands_are_refused():
    u = np.random.default_rng(0).standard_normal(1000)
    with pytest.raises(ShapeError, match="cannot carry"):
        local_polynomial(u, u, FS, order=2, half_width=2)
    with pytest.raises(ShapeError, match="no line of the band"):
        local_polynomial(u, u, FS, band=(60.0, 70.0))
