"""Real measurements nobody here generated (datasets/real/, see ATTRIBUTION.md there)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io

import frf

REAL = Path(__file__).resolve().parents[2] / "datasets" / "real"


def _load(name):
    path = REAL / name
    if not path.exists():
        pytest.skip(f"{path} not present")
    return scipy.io.loadmat(path)


@pytest.fixture(scope="module")
def multisine():
    d = _load("MultisineTypeA.mat")
    fs = float(d["fs"][0, 0])
    period = int(d["nrofs"][0, 0])
    return d, fs, period


def test_two_inertia_bench_multisine(multisine):
    """iq_adx -> theta_mx, periodic averaging with the first period dropped: coherence
    >= 0.95 on every excited line 11..250 Hz, antiresonance near 53 Hz, resonance near 77 Hz."""
    d, fs, period = multisine
    assert (fs, period) == (2500.0, 2500)
    h = frf.estimate_periodic(d["iq_adx"].ravel(), d["theta_mx"].ravel(), fs, period=period,
                              n_transient=1, input_name="iq_adx", output_names=["theta_mx"],
                              input_unit="A", output_units="rad")
    assert h.n_averages == 19
    # the excited lines are found from the measured current alone ...
    np.testing.assert_array_equal(h.freq_hz, np.arange(11.0, 251.0))
    # ... and agree with the designed excitation stored beside it
    h_ref = frf.estimate_periodic(d["iq_adx"].ravel(), d["theta_mx"].ravel(), fs,
                                  period=period, reference=d["ref"].ravel())
    np.testing.assert_array_equal(h_ref.freq_hz, h.freq_hz)
    assert h.coherence.min() >= 0.95
    f, mag = h.freq_hz, h.magnitude[0, 0]
    lo = (f >= 40) & (f <= 65)
    hi = (f >= 65) & (f <= 100)
    f_anti = f[lo][np.argmin(mag[lo])]
    f_res = f[hi][np.argmax(mag[hi])]
    assert abs(f_anti - 53.0) <= 2.0
    assert abs(f_res - 77.0) <= 2.0
    assert mag[f == f_res][0] > 10 * mag[f == f_anti][0]
    # a motor angle per current falls like 1/w^2 away from the modes: two decades per decade
    slope = np.polyfit(np.log10(f[f >= 150]), 20 * np.log10(mag[f >= 150]), 1)[0]
    assert -50 < slope < -30
    # the dropped first period is a transient: keeping it inflates the spread over periods
    h0 = frf.estimate_periodic(d["iq_adx"].ravel(), d["theta_mx"].ravel(), fs, period=period,
                               n_transient=0)
    assert np.median(h0.response_variance / h.response_variance) > 3.0
    # the error bound is small where the coherence is high
    assert np.median(h.magnitude_rel_error) < 0.02


@pytest.fixture(scope="module")
def f16():
    d = _load("F16Data_SineSw_Level3.mat")
    return d["Force"].ravel(), d["Acceleration"][0], float(d["Fs"][0, 0])


def test_f16_sweep_band_detected(f16):
    force, _, fs = f16
    band = frf.sweep_band(force, fs)
    assert band.direction == "down"
    np.testing.assert_allclose(band.f_start_hz, 15.0, rtol=0.02)
    np.testing.assert_allclose(band.f_stop_hz, 2.0, rtol=0.05)


@pytest.mark.parametrize(
    "kw",
    [dict(nperseg=8192), dict(nperseg=None, window="boxcar", points_per_decade=100)],
    ids=["welch-8192", "one-segment-log-grid"],
)
def test_f16_force_to_acceleration_coherence(f16, kw):
    """Force -> Acceleration[0] at 400 Hz: median coherence >= 0.99 over the 2-15 Hz band."""
    force, acc, fs = f16
    kw = dict(kw)
    if kw["nperseg"] is None:
        kw["nperseg"] = force.size
    band = frf.sweep_band(force, fs)
    h = frf.estimate(force, acc, fs, band=band, input_name="Force",
                     output_names=["Acceleration0"], input_unit="N", output_units="m/s^2", **kw)
    inside = h.excited_only()
    assert inside.freq_hz[0] < 2.1 and inside.freq_hz[-1] > 14.5
    assert np.median(inside.coherence) >= 0.99
    assert h.summary()["median_coherence"][0][0] >= 0.99
