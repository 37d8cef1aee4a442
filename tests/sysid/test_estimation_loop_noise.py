"""The indirect route's noise model against the Monte Carlo scatter of its own estimates.

One FFb plant under the Table II position loop (the foreign rig of ``tests.foreign``),
the same reference sweep, independent sensor-noise draws: the plant estimate's noise
model (``FitData.noise``, the variance the fit's error bars rest on) is compared per
channel and band with the variance of Ĝ over the draws.
"""

import tempfile
import tomllib

import numpy as np
import pytest

import sysid
from tests.foreign.simulator import (
    FFB_REFERENCE_RAD,
    NOISE_RMS,
    TABLE_II,
    ForeignLog,
    closed_loop_radius,
    draw_plant,
    log_sweep,
    simulate_closed_loop,
    write_log,
)

FS = 1000.0
DRAWS = 16


def _plant():
    rng = np.random.default_rng(0)
    while True:
        plant = draw_plant("ffb", rng)
        if closed_loop_radius(plant, TABLE_II["ffb"], FS, 10) < 1.0 - 1e-9:
            return plant


def _estimate(plant, r, seed):
    rng = np.random.default_rng(1000 + seed)
    noise = {k: rms * rng.standard_normal(r.size) for k, rms in NOISE_RMS.items()}
    signals = simulate_closed_loop(plant, r, TABLE_II["ffb"], noise, FS, 10)
    log = ForeignLog(kind="ffb_indirect", system="ffb", experiment="closed_loop", fs=FS,
                     time_s=np.arange(r.size) / FS, signals=signals, truth=plant, seed=seed,
                     noise_scale=1.0, noise="white", quantize=False, gains=TABLE_II["ffb"],
                     redraws=0, excitation={})
    with tempfile.TemporaryDirectory() as d:
        files = write_log(log, d)
        rec = sysid.load(files.csv, signals=str(files.signals))
        gains = sysid.controllers.from_spec(tomllib.loads(files.gains.read_text()))
        return sysid.estimate(rec, system="ffb", i_mot=plant.i_mot, controller=gains,
                              closed_loop=True)


@pytest.mark.slow
def test_plant_noise_model_matches_the_scatter_of_the_indirect_estimate():
    """In every band the model's Var(Ĝ) is the Monte Carlo's within its accuracy (16
    draws, bands of 80-900 points correlated over 25 lines: ±25 %, ±40 % in the lowest).
    Pooled as the loop's output noise with one Σ_V per window it was 2-7 times too large
    for G23 at 2-4 Hz and 25-54 times at 0.8-2 Hz (G33 3-8 times below 1.5 Hz), the
    error that made c_tb's standard error four times its scatter; the sensors' noise
    with the mixing taken at the window's centre gave 0.3-0.5 of it below 2 Hz, where
    the loop gain turns fastest across an estimate's window."""
    plant = _plant()
    r = log_sweep(0.1, 15.0, 120.0, FFB_REFERENCE_RAD, FS)
    runs = [_estimate(plant, r, s) for s in range(DRAWS)]
    d0 = runs[0]
    f = d0.channel_data[0].freq_hz
    assert all(np.array_equal(d.channel_data[0].freq_hz, f) for d in runs)
    cov = np.mean([np.real(np.einsum("iip->ip", d.noise.at(f).covariance())) for d in runs],
                  axis=0)
    for i, ch in enumerate(d0.noise.channels):
        G = np.array([d.get(ch).response for d in runs])
        mc = np.var(G, axis=0, ddof=1)
        for lo, hi, band in ((0.0, 1.5, (0.6, 1.6)), (1.5, 4.0, (0.75, 1.33)),
                             (4.0, np.inf, (0.75, 1.33))):
            at = (f >= lo) & (f < hi)
            ratio = float(np.mean(cov[i, at]) / np.mean(mc[at]))
            assert band[0] < ratio < band[1], (ch, lo, hi, ratio)
