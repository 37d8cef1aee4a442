"""The sweep estimate's noise model (``FitData.noise`` of the record's response) against the
noise a simulated EPAS log actually puts into the estimate.

Each seed is simulated twice with the same plant, excitation and rack load (the
simulator's streams are separate): once with the default sensors (noise and
quantization) and once without either. The difference of the two estimates is the
error the sensor noise made; the noise model must predict its variance, and on the
noise-free log it must be far below it (what is left there is the local polynomial
regression's approximation error, not noise).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.fft

from frf.lpm import DEFAULT_HALF_WIDTH, DEFAULT_NOISE_WINDOWS
from sysid.estimation import estimate
from sysid.simulation import recording_from_simulation, simulate_for_fit
from sysid.simulation.sensors import SensorSpec

SEEDS = (11, 12)
REGIONS_HZ = ((0.0, 2.0), (2.0, 10.0), (10.0, 21.0))
NOISE_FREE = dataclasses.replace(SensorSpec(), theta_p_noise_std=0.0, M_tb_noise_std=0.0,
                                 theta_p_quantum=0.0, omega_p_quantum=0.0, M_tb_quantum=0.0)
OUTPUTS = {"G23": "theta_p", "G33": "omega_p", "G43": "M_tb"}


@pytest.fixture(scope="module")
def pairs():
    out = []
    for seed in SEEDS:
        _, noisy = simulate_for_fit("epas", seed)
        _, clean = simulate_for_fit("epas", seed, sensors=NOISE_FREE)
        out.append((noisy, clean, estimate(recording_from_simulation(noisy)),
                    estimate(recording_from_simulation(clean))))
    return out


def _variances(data):
    f = data.channel_data[0].freq_hz
    return data.noise.at(f).covariance()


@pytest.mark.slow
def test_sweep_noise_model_predicts_the_error_the_noise_makes(pairs):
    """mean |ΔĜ|²/σ̂² per channel and frequency region is 1 within its statistical accuracy.

    |ΔĜ_p|²/σ_p² is exponential (a complex Gaussian error): over n points its mean has a
    relative standard error 1/√n. σ̂² is estimated with q residual degrees of freedom per
    window of 2n + 1 lines, and a region of L record lines holds L/(2n + 1) disjoint
    windows: a relative standard error 1/√(q·L/(2n + 1)) of the region's level. Within
    4 of the two combined. (Before the rack torque was regressed out of the noise, the
    ratio was 0.01-0.06 for θp below 2 Hz and for ωp; before the kernel's influence was
    carried onto the record's independent lines, 0.7-0.8 at 2-10 Hz.)
    """
    for name in OUTPUTS:
        for lo, hi in REGIONS_HZ:
            z2, n_pts, dof = [], 0, 0.0
            for noisy, _, dn, dc in pairs:
                i = dn.channels.index(name)
                a, b = dn.channel_data[i], dc.channel_data[i]
                m = (a.freq_hz >= lo) & (a.freq_hz < hi)
                var = _variances(dn)[i, i].real[m]
                z2.append(np.abs(a.response[m] - b.response[m]) ** 2 / var)
                n_pts += int(m.sum())
                q = float(np.median(dn.noise.dof)) / DEFAULT_NOISE_WINDOWS
                f = a.freq_hz[m]
                lines = (f.max() - f.min()) * noisy.signals.shape[0] / noisy.fs
                dof += q * max(lines / (2 * DEFAULT_HALF_WIDTH + 1), 1.0)
            ratio = float(np.mean(np.concatenate(z2)))
            accuracy = np.sqrt(1.0 / n_pts + 1.0 / dof)
            assert abs(ratio - 1.0) < 4.0 * accuracy, (name, lo, hi, ratio, accuracy)


@pytest.mark.slow
def test_noise_model_of_a_noise_free_log_is_far_below_the_noise(pairs):
    """What the noise-free log's model holds is the regression's approximation error: at
    most 5 % of the noise's variance in every channel and region (it was 50-95 times the
    noise for θp below 2 Hz and for ωp before the rack torque was regressed out)."""
    for name in OUTPUTS:
        for lo, hi in REGIONS_HZ:
            floor, err2 = [], []
            for _, _, dn, dc in pairs:
                i = dn.channels.index(name)
                a, b = dn.channel_data[i], dc.channel_data[i]
                m = (a.freq_hz >= lo) & (a.freq_hz < hi)
                floor.append(_variances(dc)[i, i].real[m])
                err2.append(np.abs(a.response[m] - b.response[m]) ** 2)
            ratio = np.mean(np.concatenate(floor)) / np.mean(np.concatenate(err2))
            assert ratio < 0.05, (name, lo, hi, ratio)


@pytest.mark.slow
def test_noise_influence_on_the_record_lines_reproduces_the_estimate_error(pairs):
    """ΔĜ_p = Σ_m b_p(m) ΔV(first_p + m) with ΔV the record's own DFT of the noise (the
    difference of the two logs' outputs): the identity the fit's covariance rests on,
    checked against an FFT of the noise itself (exact up to the influence's truncated
    Dirichlet tails, at most 0.5 % of the variance)."""
    for noisy, clean, dn, dc in pairs:
        noise = dn.noise.at(dn.channel_data[0].freq_hz)
        L = noise.influence.shape[1]
        for name, signal in OUTPUTS.items():
            i = dn.channels.index(name)
            V = scipy.fft.rfft(noisy.signals[signal].to_numpy()
                               - clean.signals[signal].to_numpy())
            lines = noise.first_line[:, None] + np.arange(L)[None, :]
            predicted = np.sum(noise.influence * V[lines], axis=1) * noise.mixing[:, i, i]
            seen = dn.channel_data[i].response - dc.channel_data[i].response
            rel = np.linalg.norm(predicted - seen) / np.linalg.norm(seen)
            assert rel < 0.1, (name, rel)
