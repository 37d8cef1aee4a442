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


def test_zero_extended_record_error_is_the_transient_term():
    """A record cut mid-sweep from a plant not at rest: with ``extend="zero"`` the error is
    exactly the free response from the states at the record's ends and the output's level.

    For x[n+1] = A x[n] + B u[n], y = C x + D u over N samples, then zeros to L: the DFT is
    Y = G U + Φ(z)(v₀ + z⁻ᴺ v₁) + c S(z), Φ(z) = C (zI − A)⁻¹ z, v₀ = x(0), v₁ = −x(N)
    (the zeros cut the plant's free motion from x(N) off), and the output's level c
    (a sensor offset, 0.05 here) times S(z) = (1 − z⁻ᴺ)/(1 − z⁻¹).
    Each point sees it through its nodes (frf.sweep_nodes): the estimate equals that
    sum to rounding.
    """
    b, a = _plant()
    A, B, C, D = scipy.signal.tf2ss(b, a)
    u = _tapered_chirp(40.0)[: 33_333]  # cut before the sweep ends: the plant is moving
    x0 = np.array([0.3, -0.2])
    x = np.empty((u.size + 1, 2))
    x[0] = x0
    for n in range(u.size):
        x[n + 1] = A @ x[n] + B[:, 0] * u[n]
    y = (x[:-1] @ C.T)[:, 0] + D[0, 0] * u + 0.05
    nps = 10_000
    est = sweep_response(u, y[:, None], nps, extend="zero")[0]
    nodes = frf.spectral.sweep_nodes(u, nps, extend="zero")
    N, L = u.size, nodes.n_fft
    v0, v1 = x0, -x[-1]
    z = np.exp(2j * np.pi * nodes.index / L)
    resolvent = np.linalg.inv(z[..., None, None] * np.eye(2) - A)
    phi = np.einsum("i,bkij->bkj", C[0], resolvent) * z[..., None]
    G = np.einsum("i,bkij,j->bk", C[0], resolvent, B[:, 0]) + D[0, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        S = np.where(nodes.index == 0, N, (1 - z ** -N) / (1 - 1 / z))
    T = phi @ v0 + (phi @ v1) * z ** -N + 0.05 * S
    expected = np.sum(nodes.weight * (G + T / nodes.input_dft), axis=-1)
    band = slice(int(0.5 * nps / FS), int(15.0 * nps / FS))
    np.testing.assert_allclose(est[band], expected[band], rtol=1e-9)
    # and the transient is no small error here: the estimate is off by far more without it
    kernel_only = np.sum(nodes.weight * G, axis=-1)
    assert np.max(np.abs(est[band] / kernel_only[band] - 1)) > 1e-3


def test_extend_must_be_hold_or_zero():
    with pytest.raises(ShapeError, match="extend"):
        sweep_response(np.ones(100), np.ones((100, 1)), 50, extend="mirror")
