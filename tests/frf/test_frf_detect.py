"""frf.excitation_kind: periodic / stepped / sweep / random, cheaply and without confusing
a sweep for anything else."""

from __future__ import annotations

import time

import numpy as np
import pytest
import scipy.signal

import frf

FS = 1000.0
T = np.arange(0, 120, 1 / FS)


def _multisine(rng, period=10_000, k_max=200):
    spec = np.zeros(period // 2 + 1, dtype=complex)
    lines = np.arange(1, k_max, 2)  # odd lines 0.1 ... 19.9 Hz at 10 s
    spec[lines] = np.exp(2j * np.pi * rng.random(lines.size))
    x = np.fft.irfft(spec, period)
    return x / x.std()


def _stepped(freqs):
    parts, ph = [], 0.0
    for f in freqs:
        n = int(round(max(2.0, 10 / f) * FS))
        parts.append(np.sin(ph + 2 * np.pi * f * np.arange(n) / FS))
        ph += 2 * np.pi * f * n / FS
    return np.concatenate(parts)


def _log_sweep(f0=0.1, f1=20.0):
    return scipy.signal.chirp(T, f0, T[-1], f1, method="logarithmic")


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_multisine_is_periodic_with_its_period(noise):
    rng = np.random.default_rng(1)
    u = np.tile(_multisine(rng), 8) + noise * rng.standard_normal(80_000)
    k = frf.excitation_kind(u, FS)
    assert (k.kind, k.period) == ("periodic", 10_000)
    assert k.summary()["evidence"]["n_periods"] == 8


@pytest.mark.parametrize("noise", [0.0, 0.1, 0.2])
def test_stepped_sine_is_stepped_with_25_steps(noise):
    u = _stepped(np.geomspace(0.5, 20, 25))
    u = u + noise * np.random.default_rng(2).standard_normal(u.size)
    k = frf.excitation_kind(u, FS)
    assert k.kind == "stepped" and len(k.steps) == 25
    np.testing.assert_allclose([s.freq_hz for s in k.steps], np.geomspace(0.5, 20, 25),
                               rtol=2e-3)


@pytest.mark.parametrize("name, u", [
    ("log up", _log_sweep()),
    ("log down", _log_sweep(20.0, 0.1)),
    ("log from 0.01 Hz", _log_sweep(0.01, 20.0)),
    ("linear", scipy.signal.chirp(T, 0.1, T[-1], 20.0)),
    ("tapered", _log_sweep() * np.clip(np.minimum(T, T[-1] - T) / 2.4, 0, 1)),
    ("noisy", _log_sweep() + 0.2 * np.random.default_rng(3).standard_normal(T.size)),
])
def test_a_sweep_is_a_sweep(name, u):
    k = frf.excitation_kind(u, FS)
    assert k.kind == "sweep", (name, k.evidence)
    assert k.period is None and k.steps == ()


def test_noise_is_random():
    rng = np.random.default_rng(4)
    white = rng.standard_normal(T.size)
    lowpass = scipy.signal.lfilter(*scipy.signal.butter(2, 5.0, fs=FS), white)
    for u in (white, lowpass, np.zeros(1000)):
        assert frf.excitation_kind(u, FS).kind == "random"


def test_cheap_on_a_120_s_log():
    rng = np.random.default_rng(5)
    logs = [_log_sweep(), rng.standard_normal(T.size), _stepped(np.geomspace(0.5, 20, 25)),
            np.tile(_multisine(rng), 12)]
    for u in logs:
        t0 = time.process_time()
        frf.excitation_kind(u, FS)
        assert time.process_time() - t0 < 0.5
