"""weighting="ml" and the noise model behind it: few degrees of freedom, the record's response.

A periodic estimate over P periods has, per line, the sample covariance of its periods
with ν = P − 1 degrees of freedom. Whitened by that alone, each point is weighted by its
own noise sample: with ν = 6 and two channels of independent noise the inverse sample
covariance is E[Ĉ⁻¹] = C⁻¹·ν/(ν − k) = 1.5 C⁻¹ (Wishart, k = 2), the sample correlation
between the independent channels is |ρ̂| ≈ 1/√ν, and the Fisher information computed
with Ĉ as if it were known overstates the information. The ML weighting pools a thin
point's covariance with its neighbours' (the noise spectrum is smooth in frequency), and
the covariance of the fit stays the sandwich with the noise model itself, right for any
fixed weighting. The hand value: with the true C, the estimate's covariance is the inverse
Fisher information F = 2 Re Σ_p J_pᴴ C_p⁻¹ J_p of the log-parameters, J from the
mass-damper's closed form.

The standard errors of an ML fit are the sandwich with the noise model on every route,
the record's response ("sweep") included, whose default is otherwise the residuals' HAC.
"""

import math

import numpy as np
import pytest

from sysid.identification import FitData, MassDamper, fit
from sysid.identification.data import FrfNoise

M, B = 2.5, 4.0
F_HZ = np.logspace(-1, 1, 40)
S = 2j * np.pi * F_HZ
MD = MassDamper.create(m=1.0, b=1.0)
PERIODS = 7


def _response(m: float, b: float) -> np.ndarray:
    v = 1.0 / (m * S + b)
    return np.stack([v / S, v])  # x/F, v/F


def _fisher_sd() -> np.ndarray:
    """√diag F⁻¹ with the true covariance (independent channels, 5 % relative errors)."""
    v = 1.0 / (M * S + B)
    dv = np.stack([-M * S * v**2, -B * v**2])
    J = np.stack([dv / S, dv], axis=1)  # (parameter, channel, point)
    w = 1.0 / (0.05 * np.abs(_response(M, B))) ** 2
    Fi = 2.0 * np.real(np.einsum("apn,pn,bpn->ab", np.conj(J), w, J))
    return np.sqrt(np.diag(np.linalg.inv(Fi)))


def _periodic(seed: int) -> FitData:
    """The mean of PERIODS noisy periods and their sample covariance (ν = PERIODS − 1)."""
    rng = np.random.default_rng(seed)
    sig = 0.05 * np.abs(_response(M, B))  # the sd of the mean
    shape = (PERIODS, 2, F_HZ.size)
    z = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / math.sqrt(2.0)
    e = z * sig[None] * math.sqrt(PERIODS)
    H = _response(M, B) + e.mean(axis=0)
    d = e - e.mean(axis=0)
    C = np.einsum("kin,kjn->ijn", d, np.conj(d)) / ((PERIODS - 1) * PERIODS)
    noise = FrfNoise.independent(("x", "v"), F_HZ, C, PERIODS - 1, "periodic")
    return FitData.from_arrays(F_HZ, {"x": H[0], "v": H[1]}).replace(noise=noise)


@pytest.mark.slow
def test_ml_bars_cover_with_a_six_dof_sample_noise_model():
    """100 seeds: rms z within χ² bounds of 1 and coverage ≥ 0.88 per parameter, the
    spread within 20 % of the Fisher bound (before the pooling: rms z 1.5, coverage
    0.82, the spread 1.2-1.3 times the bound)."""
    n = 100
    x, z = [], []
    for seed in range(n):
        r = fit(_periodic(seed), model=MD, weighting="ml", n_random=0)
        assert r.diagnostics.noise_model == "known"
        xs = np.log([r.values["m"] / M, r.values["b"] / B])
        x.append(xs)
        z.append(xs / np.sqrt(np.diag(r.log_covariance())))
    x, z = np.array(x), np.array(z)
    # mean z² of n standard normals: sd √(2/n) = 0.14; 3.5 sd
    assert np.all(np.abs(np.mean(z**2, axis=0) - 1.0) < 3.5 * math.sqrt(2.0 / n)), z
    assert np.all(np.mean(np.abs(z) <= 1.96, axis=0) >= 0.88)
    np.testing.assert_allclose(x.std(axis=0, ddof=1), _fisher_sd(), rtol=0.2)


def test_ml_on_the_records_response_takes_the_noise_model_for_its_bars():
    """A noise model labelled as the record's response: the default fit keeps the HAC,
    the ML fit the noise model, whose sandwich for independent points with a known
    covariance is the inverse Fisher information (by hand)."""
    rng = np.random.default_rng(4)
    sig = 0.05 * np.abs(_response(M, B))
    z = (rng.standard_normal((2, F_HZ.size)) + 1j * rng.standard_normal((2, F_HZ.size)))
    H = _response(M, B) + sig * z / math.sqrt(2.0)
    C = np.zeros((2, 2, F_HZ.size), dtype=complex)
    C[0, 0], C[1, 1] = sig[0] ** 2, sig[1] ** 2
    noise = FrfNoise.independent(("x", "v"), F_HZ, C, np.inf, "sweep")
    data = FitData.from_arrays(F_HZ, {"x": H[0], "v": H[1]}).replace(noise=noise)
    assert fit(data, model=MD, n_random=0).diagnostics.noise_model == "hac"
    r = fit(data, model=MD, weighting="ml", n_random=0)
    assert r.diagnostics.noise_model == "known"
    m, b = r.values["m"], r.values["b"]
    v = 1.0 / (m * S + b)
    dv = np.stack([-m * S * v**2, -b * v**2])
    J = np.stack([dv / S, dv], axis=1)
    Fi = 2.0 * np.real(np.einsum("apn,pn,bpn->ab", np.conj(J), 1.0 / sig**2, J))
    np.testing.assert_allclose(r.log_covariance(), np.linalg.inv(Fi), rtol=1e-5, atol=1e-14)
