"""frf.detect_steps / excitation_kind on stepped sines of the shapes real rigs make, and on
what is not a stepped sine.

The stepped sines are made here, not by the project's generator: steps of a whole number
of periods or not, phase-continuous, restarted at phase 0 or at a random phase, a pause or
an amplitude ramp between the steps, an amplitude per step, 5 to 50 steps, up or down, and
the foreign rig's stepped sine (``tests.foreign.simulator``, 6 periods per step at the low
frequencies). A step must be found with its frequency, inside its true bounds (its start
may lie up to half a period early: that part is skipped as settling time).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

import frf
from tests.foreign.simulator import ar1_noise, held_map, simulate

FS = 1000.0
F25 = np.geomspace(0.3, 20.0, 25)


def stepped(freqs, *, cycles=6, min_s=0.0, whole=True, phase="continuous", pause_s=0.0,
            ramp_s=0.0, amp=None, seed=0):
    """A stepped sine and the true (start, stop) of its steps.

    Each step lasts max(min_s, cycles / f) — rounded up to whole periods if ``whole``,
    else 0.37 / cycles longer; it starts at the phase where the last step ended
    (``"continuous"``), at 0 or at a random phase; ``pause_s`` of zeros follow each step;
    ``ramp_s``: a raised-cosine fade in and out within the step; ``amp(f)``: its amplitude.
    """
    rng = np.random.default_rng(seed)
    parts, bounds, ph, n0 = [], [], 0.0, 0
    for f in freqs:
        dur = max(min_s, cycles / f)
        dur = math.ceil(dur * f - 1e-9) / f if whole else dur * (1.0 + 0.37 / cycles)
        n = int(round(dur * FS))
        p0 = {"continuous": ph, "zero": 0.0}.get(phase, None)
        p0 = rng.uniform(0.0, 2.0 * np.pi) if p0 is None else p0
        s = (1.0 if amp is None else amp(f)) * np.sin(p0 + 2.0 * np.pi * f * np.arange(n) / FS)
        if ramp_s > 0.0:
            m = int(ramp_s * FS)
            w = 0.5 * (1.0 - np.cos(np.pi * np.arange(m) / m))
            s[:m] *= w
            s[-m:] *= w[::-1]
        ph = p0 + 2.0 * np.pi * f * n / FS
        parts.append(s)
        bounds.append((n0, n0 + n))
        n0 += n
        if pause_s > 0.0:
            parts.append(np.zeros(int(pause_s * FS)))
            n0 += int(pause_s * FS)
    return np.concatenate(parts), bounds


def assert_steps(steps, bounds, freqs, rtol=2e-3):
    assert len(steps) == len(freqs), [round(s.freq_hz, 3) for s in steps]
    order = np.argsort([a for a, _ in bounds])
    for s, i in zip(sorted(steps, key=lambda s: s.start), order, strict=True):
        (a, b), f = bounds[i], freqs[i]
        assert s.freq_hz == pytest.approx(f, rel=rtol), (s, f)
        assert a - 0.5 * FS / f <= s.start and s.stop <= b + 1, (s, (a, b))


SHAPES = {
    "phase-continuous, whole periods": {},
    "not whole periods": {"whole": False},
    "not whole, restarted at phase 0": {"whole": False, "phase": "zero"},
    "random phase per step, 8 cycles": {"phase": "random", "cycles": 8},
    "0.5 s pause": {"pause_s": 0.5, "phase": "zero"},
    "2 s pause, 8 cycles": {"pause_s": 2.0, "phase": "zero", "cycles": 8},
    "0.1 s ramps, 12 cycles": {"ramp_s": 0.1, "phase": "zero", "cycles": 12},
    "amplitude 1/sqrt(f)": {"amp": lambda f: f**-0.5},
    "amplitude 1/f": {"amp": lambda f: 1.0 / f, "cycles": 8},
    "amplitude f": {"amp": lambda f: f, "cycles": 8},
}


@pytest.mark.parametrize("noise", [0.0, 0.05])
@pytest.mark.parametrize("name", list(SHAPES))
def test_every_step_of_every_shape(name, noise):
    u, bounds = stepped(F25, **SHAPES[name])
    amp = min(np.max(np.abs(u[a:b])) for a, b in bounds)  # noise against the smallest step
    u = u + noise * amp * np.random.default_rng(1).standard_normal(u.size)
    k = frf.excitation_kind(u, FS)
    assert k.kind == "stepped", k.evidence
    assert_steps(frf.detect_steps(u, FS), bounds, F25)


@pytest.mark.parametrize("freqs", [np.geomspace(0.5, 20.0, 5), np.geomspace(0.5, 20.0, 12),
                                   np.geomspace(0.3, 20.0, 50), F25[::-1],
                                   np.arange(1.0, 10.01, 0.5)],
                         ids=["5 steps", "12 steps", "50 steps", "down", "0.5 Hz apart"])
def test_step_counts_and_orders(freqs):
    u, bounds = stepped(freqs)
    k = frf.excitation_kind(u, FS)
    # five steps whose first lasts 12 s of 20: the record correlates with itself shifted
    # by a period of the first step, yet it does not repeat
    assert k.kind == "stepped" and k.period is None, k.evidence
    assert_steps(frf.detect_steps(u, FS), bounds, freqs)


def test_ten_cycle_steps_under_heavy_input_noise():
    u, bounds = stepped(F25, cycles=10, min_s=2.0)
    u = u + 0.2 * np.random.default_rng(2).standard_normal(u.size)
    assert frf.excitation_kind(u, FS).kind == "stepped"
    assert_steps(frf.detect_steps(u, FS), bounds, F25, rtol=3e-3)


def test_the_foreign_rigs_stepped_sine():
    """25 steps 0.3-20 Hz of 6 to 100 periods (the old detector found 16: it needed
    about nine cycles per step)."""
    log = simulate("stepped", 0, noise_scale=1.0)
    u = np.asarray(log.signals["M_mot"])
    sched = log.excitation["steps"]
    k = frf.excitation_kind(u, log.fs)
    assert k.kind == "stepped" and len(k.steps) == 25, k.evidence
    freqs = [r["f_hz"] for r in sched]
    assert_steps(frf.detect_steps(u, log.fs), [(r["start"], r["end"]) for r in sched], freqs,
                 rtol=1e-6)


def _log_sweep(f0, f1, t):
    return scipy.signal.chirp(t, f0, t[-1], f1, method="logarithmic")


def _not_stepped():
    t = np.arange(0.0, 120.0, 1.0 / FS)
    rng = np.random.default_rng(4)
    spec = np.zeros(60_001, dtype=complex)  # odd lines of 120 s up to 20 Hz: no repeat
    spec[1:2400:2] = np.exp(2j * np.pi * rng.random(1200))
    return {
        "log sweep": _log_sweep(0.1, 20.0, t),
        "log sweep down": _log_sweep(20.0, 0.1, t),
        "slow log sweep 1-2 Hz": _log_sweep(1.0, 2.0, t),
        "linear sweep": scipy.signal.chirp(t, 0.1, t[-1], 20.0),
        "white noise": rng.standard_normal(t.size),
        "low-passed noise": scipy.signal.lfilter(*scipy.signal.butter(2, 5.0, fs=FS),
                                                 rng.standard_normal(t.size)),
        "aperiodic multisine": np.fft.irfft(spec, t.size),
    }


@pytest.mark.parametrize("noise", [0.0, 0.2])
@pytest.mark.parametrize("name", list(_not_stepped()))
def test_what_is_not_a_stepped_sine_is_not_one(name, noise):
    u = _not_stepped()[name]
    u = u + noise * np.percentile(np.abs(u), 99) * np.random.default_rng(9).standard_normal(u.size)
    k = frf.excitation_kind(u, FS)
    assert k.kind != "stepped", k.evidence
    assert k.evidence.get("step_coverage", 0.0) < 0.3


def test_a_multisine_stays_periodic():
    rng = np.random.default_rng(5)
    spec = np.zeros(5001, dtype=complex)
    spec[1:200:2] = np.exp(2j * np.pi * rng.random(100))
    one = np.fft.irfft(spec, 10_000)
    u = np.tile(one / one.std(), 8)
    k = frf.excitation_kind(u + 0.1 * rng.standard_normal(u.size), FS)
    assert (k.kind, k.period) == ("periodic", 10_000)


def _discrete_truth(plant, fs, freq_hz):
    """θp, ωp, M_tb per M_mot of the rig's sampled plant: C (zI − Φ)⁻¹ Γ (its outputs are
    the states at t_k, its command held from t_k)."""
    A, B = plant.matrices()
    Phi, Gam = held_map(A, B[:, :1], 1.0 / fs, 10)
    C = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                  [plant.c_tb, plant.k_tb, -plant.c_tb, -plant.k_tb]], dtype=float)
    z = np.exp(2j * np.pi * np.asarray(freq_hz) / fs)
    return np.stack([C @ np.linalg.solve(zz * np.eye(4) - Phi, Gam[:, 0]) for zz in z], axis=-1)


def test_the_foreign_stepped_sine_estimated_per_step():
    """Noise-free: the harmonic estimates after settling match the rig's sampled plant
    (a transient left after settling shows most on θp: the per-period quadratic takes
    it up). With the rig's noise: the error bars of every step and channel cover."""
    log = simulate("stepped", 3, noise_scale=0.0)
    u = np.asarray(log.signals["M_mot"])
    names = ("theta_p", "omega_p", "M_tb")
    Y0 = np.column_stack([log.signals[n] for n in names])
    steps = frf.detect_steps(u, log.fs)
    h0 = frf.estimate_stepped(u, Y0, log.fs, steps=steps)
    assert h0.n_freq >= 24
    G = _discrete_truth(log.truth, log.fs, h0.freq_hz)
    assert np.max(np.abs(h0.response[:, 0] / G - 1.0)) < 5e-4
    rms = {"theta_p": 1e-4, "omega_p": 1e-2, "M_tb": 2.5e-2}
    z2 = []
    for seed in range(12):
        rng = np.random.default_rng(seed)
        Y = Y0 + np.column_stack([rms[n] * rng.standard_normal(u.size) for n in names])
        h = frf.estimate_stepped(u, Y, log.fs, steps=steps)
        z2.append(np.abs(h.response[:, 0] - h0.response[:, 0]) ** 2 / h.response_variance[:, 0])
    z2 = np.array(z2)  # |z|² is χ²(2)/2: mean 1, sd 1 per value
    assert abs(z2.mean() - 1.0) < 4.0 / math.sqrt(z2.size)
    # per channel, the low steps (residual variance) and the high ones (period scatter)
    low = np.array([r["variance"] == "residual" for r in h0.settings["steps"]])
    assert low.sum() >= 8 and (~low).sum() >= 8
    for part in (low, ~low):
        m = z2[:, :, part].mean(axis=(0, 2))
        assert np.all(np.abs(m - 1.0) < 4.0 / math.sqrt(z2[:, 0, part].size)), m


def test_coloured_noise_on_the_short_steps():
    """AR(1) noise (ρ = 0.95: 39 times the white level at low frequency): the residual
    variance of the short steps, corrected by the residual's own AR(1) fit, stays within
    a factor of two (white-noise arithmetic alone was 40 times too small); the scatter of
    the longer steps needs no model."""
    log = simulate("stepped", 3, noise_scale=0.0)
    u = np.asarray(log.signals["M_mot"])
    Y0 = np.column_stack([log.signals[n] for n in ("theta_p", "omega_p", "M_tb")])
    steps = frf.detect_steps(u, log.fs)
    h0 = frf.estimate_stepped(u, Y0, log.fs, steps=steps)
    low = np.array([r["variance"] == "residual" for r in h0.settings["steps"]])
    z2 = []
    for seed in range(8):
        rng = np.random.default_rng(seed)
        Y = Y0 + np.column_stack([ar1_noise(rng, u.size, r) for r in (1e-4, 1e-2, 2.5e-2)])
        h = frf.estimate_stepped(u, Y, log.fs, steps=steps)
        z2.append(np.abs(h.response[:, 0] - h0.response[:, 0]) ** 2 / h.response_variance[:, 0])
    z2 = np.array(z2)
    assert 0.5 < z2[:, :, low].mean() < 2.0
    assert abs(z2[:, :, ~low].mean() - 1.0) < 0.3
