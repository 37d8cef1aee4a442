"""The χ² lack-of-fit statistic is read at its own minimum over the parameters.

The default cost (the summed NRMSE) weighs the points by channel, not by their noise: where
the noise varies by decades across the band its estimate lies above the χ² minimum by far
more than the χ²'s spread, and the test fired on a right model. The hand-derivable case: a
mass-damper measured as x/F and v/F with independent points of known covariance C_p whose
relative size falls by two decades across the band. Then min_θ Σ_p e_pᴴ C_p⁻¹ e_p is a
weighted nonlinear least-squares problem that scipy solves on its own (the whitened
residuals), and for a right model its mean is 2·n_points − n_θ/2 (complex circular points,
known covariance, Gauss–Newton decrease tr(H⁻¹ Cov g) = n_θ/2).
"""

import math

import numpy as np
import pytest
import scipy.optimize
import scipy.stats

from sysid.identification import FitData, MassDamper, fit
from sysid.identification.data import FrfNoise
from sysid.identification.diagnostics import LackOfFit

M, B = 2.5, 4.0
F_HZ = np.logspace(-1, 1, 60)
S = 2j * np.pi * F_HZ
MD = MassDamper.create(m=1.0, b=1.0)


def _response(m: float, b: float) -> np.ndarray:
    v = 1.0 / (m * S + b)
    return np.stack([v / S, v])  # x/F, v/F


def _covariance() -> np.ndarray:
    """Relative errors from 30 % at 0.1 Hz down to 0.3 % at 10 Hz, the channels correlated by
    0.6: (2, 2, n)."""
    rel = 0.3 * (F_HZ / F_HZ[0]) ** -1.0
    sig = rel * np.abs(_response(M, B))
    C = np.zeros((2, 2, F_HZ.size), dtype=complex)
    C[0, 0], C[1, 1] = sig[0] ** 2, sig[1] ** 2
    C[0, 1] = 0.6 * sig[0] * sig[1]
    C[1, 0] = C[0, 1]
    return C


def _data(seed: int, C: np.ndarray, model_error: float = 0.0) -> FitData:
    rng = np.random.default_rng(seed)
    z = (rng.standard_normal((F_HZ.size, 2)) + 1j * rng.standard_normal((F_HZ.size, 2))) \
        / math.sqrt(2.0)
    e = np.einsum("npq,nq->pn", np.linalg.cholesky(np.moveaxis(C, 2, 0)), z)
    # model_error: a delay the model has not, rad of phase per Hz
    H = _response(M, B) * np.exp(-1j * model_error * F_HZ) + e
    noise = FrfNoise.independent(("x", "v"), F_HZ, C, np.inf, "given")
    return FitData.from_arrays(F_HZ, {"x": H[0], "v": H[1]}).replace(noise=noise)


def _scipy_minimum(data: FitData, C: np.ndarray) -> float:
    """min over (ln m, ln b) of Σ_p e_pᴴ C_p⁻¹ e_p, by scipy on the whitened residuals."""
    L = np.linalg.cholesky(np.moveaxis(C, 2, 0))
    H = np.stack([data.response("x"), data.response("v")])

    def resid(x):
        e = _response(math.exp(x[0]), math.exp(x[1])) - H
        w = np.linalg.solve(L, e.T[..., None])[..., 0]
        return np.concatenate([w.real.ravel(), w.imag.ravel()])

    sol = scipy.optimize.least_squares(resid, np.log([M, B]), xtol=1e-14, ftol=1e-14,
                                       gtol=1e-14)
    return float(np.sum(sol.fun ** 2))


def test_statistic_is_scipys_chi2_minimum_and_the_default_estimate_lies_above_it():
    C = _covariance()
    data = _data(0, C)
    r = fit(data, model=MD, n_random=0)
    lof = r.diagnostics.lack_of_fit
    assert r.diagnostics.noise_model == "known" and lof is not None
    assert lof.statistic == pytest.approx(_scipy_minimum(data, C), rel=1e-7)
    # the summed NRMSE's estimate: weighed by |H|, not by the noise; its T is above the
    # minimum by more than the χ²'s spread (the false alarm the minimum removes)
    assert lof.at_estimate - lof.statistic > lof.std, (lof.at_estimate, lof.statistic)
    # independent points of a known covariance: 2 per point (two channels), less n_θ/2
    assert lof.expected == pytest.approx(2 * F_HZ.size - 1.0, rel=1e-9)
    assert lof.std == pytest.approx(math.sqrt(2 * F_HZ.size), rel=1e-12)


def test_ml_weighting_already_sits_at_the_minimum():
    C = _covariance()
    data = _data(1, C)
    r = fit(data, model=MD, n_random=0, weighting="ml")
    lof = r.diagnostics.lack_of_fit
    assert lof.statistic == pytest.approx(lof.at_estimate, rel=1e-8)
    assert lof.statistic == pytest.approx(_scipy_minimum(data, C), rel=1e-7)


@pytest.mark.slow
def test_false_alarms_at_the_nominal_level_and_a_model_error_still_fails():
    """200 seeds of the right model: the test fails on at most 6 (binomial, level 0.01:
    P(≥ 7) = 0.004), z of mean 0 ± 0.25 and sd 1 ± 0.2; at the summed NRMSE's estimate it
    failed on most of them. A delay of 1 mrad/Hz (z 6-10 on these seeds)
    fails it on every seed."""
    C = _covariance()
    z, failed, failed_at_estimate = [], 0, 0
    for seed in range(200):
        lof = fit(_data(seed, C), model=MD, n_random=0).diagnostics.lack_of_fit
        z.append(lof.z)
        failed += not lof.passed
        failed_at_estimate += (lof.at_estimate - lof.expected) / lof.std > 2.326
    z = np.array(z)
    assert failed <= 6, failed
    assert abs(np.mean(z)) < 0.25 and 0.8 < np.std(z) < 1.2, (np.mean(z), np.std(z))
    assert failed_at_estimate > 20, failed_at_estimate
    for seed in range(5):
        lof = fit(_data(seed, C, model_error=1e-3), model=MD, n_random=0).diagnostics.lack_of_fit
        assert not lof.passed, (seed, lof.z)


@pytest.mark.parametrize(("expected", "std", "statistic"),
                         [(100.0, math.sqrt(200.0), 134.0), (79.0, 10.6, 104.8),
                          (3500.0, 180.0, 3400.0), (20.0, 9.0, 45.0)])
def test_p_value_is_the_scaled_chi2_tail_of_the_two_moments(expected, std, statistic):
    """T ≈ a·χ²_ν with the statistic's mean and variance: scipy.stats' chi2 tail (a second
    implementation) at T/a with ν = 2μ²/σ²; where the points are many, the normal tail."""
    t = LackOfFit(statistic=statistic, expected=expected, std=std, points=25)
    a, nu = std**2 / (2.0 * expected), 2.0 * expected**2 / std**2
    assert t.p_value == pytest.approx(scipy.stats.chi2.sf(statistic / a, nu), rel=1e-9)
    if nu > 500:
        assert t.p_value == pytest.approx(scipy.stats.norm.sf(t.z), rel=0.05)
    assert t.passed == (t.p_value >= t.alpha)
