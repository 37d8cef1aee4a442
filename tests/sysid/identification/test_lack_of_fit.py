"""Error bars of a fit whose χ² lack-of-fit test fails on a (nearly) noise-free log.

The noise model of such a log is far below the model's own accuracy: the test fails on a
misfit of 1e-5, and the bars must be of the size of the error that misfit leaves in the
parameters (the residuals' own covariance), not the noise model's scaled by the χ²
dispersion (a ratio in the metric of the noise, set by the points it trusts most).
"""

import math

import numpy as np
import pytest

from sysid.identification import FitData, SteeringGreyBox, fit
from sysid.identification.data import FrfNoise
from sysid.system.presets import FFB

CH = ("G23", "G33", "G43")
PARAMETERS = ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")
#: An unmodelled transport delay, s: a phase lag of 2e-4 rad at 15 Hz, a misfit of that size.
DELAY_S = 2e-6


def _delayed(noise_scale, falling=False):
    """FFb responses 0.5-15 Hz through an unmodelled delay, with a noise model of
    ``noise_scale`` times |H|² per point (independent points, channels uncorrelated);
    ``falling``: times (f / 0.5 Hz)⁻⁴, a noise floor that is least where the delay's
    misfit is largest (so the χ² dispersion is set by points that carry little of the
    parameters' information)."""
    f = np.logspace(np.log10(0.5), np.log10(15.0), 200)
    H = SteeringGreyBox.create(FFB).frequency_response(FFB.as_dict(), f, CH) \
        * np.exp(-2j * np.pi * f * DELAY_S)
    C = np.zeros((3, 3, f.size), dtype=complex)
    for i in range(3):
        C[i, i] = noise_scale * np.abs(H[i]) ** 2 * ((f / 0.5) ** -4 if falling else 1.0)
    noise = FrfNoise.independent(CH, f, C, np.inf, "given")
    return FitData.from_arrays(f, dict(zip(CH, H, strict=True))).replace(noise=noise)


def test_a_misfit_far_above_the_noise_gives_bars_of_the_error_it_leaves():
    # the noise model says 1e-10 of |H| in amplitude at 0.5 Hz, 1e-13 at 15 Hz; the delay
    # misfits by up to 2e-4 (the χ² dispersion scaled the bars up to 700x the error)
    r = fit(_delayed(1e-20, falling=True), model=SteeringGreyBox.create(FFB))
    lof = r.diagnostics.lack_of_fit
    assert lof is not None and not lof.passed and lof.dispersion > 1e10
    err = {n: r.values[n] / getattr(FFB, n) - 1.0 for n in PARAMETERS}
    rel = {n: r.relative_stderr(n) for n in PARAMETERS}
    assert max(abs(e) for e in err.values()) < 1e-2, err
    # a residual-based error is of the size of the error the misfit leaves: within a
    # decade above it, plus a floor of ten times the fit's largest NRMSE (a parameter
    # whose error happens to cross zero keeps a bar of the misfit's own size)
    floor = 10.0 * max(r.nrmse.values())
    for n in PARAMETERS:
        assert rel[n] <= 10.0 * abs(err[n]) + floor, (n, rel[n], err[n], floor)
    # ... and not far below it: the pooled z of the error stays within a decade
    z = np.array([err[n] / rel[n] for n in PARAMETERS])
    assert math.sqrt(np.mean(z**2)) < 10.0, z
    assert r.ok, r.reasons
    warning = next(w for w in r.warnings if "lack-of-fit" in w)
    assert "nearly noise-free" in warning and "NRMSE up to" in warning


def test_failed_test_bars_lie_between_the_noise_models_and_the_residuals():
    """The bars are the least covariance above both the noise model's sandwich and the
    residuals' HAC sandwich: per parameter, at least each one, at most their root sum.

    The noise model's own sandwich scales with its covariance, so it is read off a fit
    whose noise model is scaled up until the test passes (that fit keeps it unscaled).
    """
    r = fit(_delayed(1e-20, falling=True), model=SteeringGreyBox.create(FFB))
    hac = fit(_delayed(1e-20, falling=True), model=SteeringGreyBox.create(FFB), noise="hac")
    c = 100.0 * r.diagnostics.lack_of_fit.dispersion
    big = fit(_delayed(1e-20 * c, falling=True), model=SteeringGreyBox.create(FFB))
    assert big.diagnostics.lack_of_fit.passed
    for n in PARAMETERS:
        known = big.stderr[n] / math.sqrt(c)
        assert r.values[n] == pytest.approx(hac.values[n], rel=1e-9)
        assert r.stderr[n] >= hac.stderr[n] * (1 - 1e-6), n
        assert r.stderr[n] >= known * (1 - 1e-6), n
        assert r.stderr[n] <= math.hypot(known, hac.stderr[n]) * (1 + 1e-6), n


def test_a_passed_test_keeps_the_noise_models_bars():
    # noise 1e-3 of |H| in amplitude, five times the misfit: the test passes, no HAC
    r = fit(_delayed(1e-6), model=SteeringGreyBox.create(FFB))
    assert r.diagnostics.lack_of_fit.passed
    bigger = fit(_delayed(4e-6), model=SteeringGreyBox.create(FFB))
    assert bigger.diagnostics.lack_of_fit.passed
    for n in PARAMETERS:  # the noise model's sandwich: twice the noise, twice the bars
        assert bigger.stderr[n] == pytest.approx(2.0 * r.stderr[n], rel=1e-6), n
