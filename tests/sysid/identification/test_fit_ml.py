"""weighting="ml": the errors whitened jointly across the channels at each frequency point.

The hand-derivable case is a mass-damper measured in two channels, x/F and v/F = s·x/F,
whose estimates' errors are correlated at each point (ρ = 0.9, as an indirect closed-loop
route's inversion makes them): for independent points with known covariances C_p the
Fisher information of the log-parameters is F = 2 Re Σ_p J_pᴴ C_p⁻¹ J_p (circular complex
Gaussian errors), J_p = ∂H_p/∂ln θ from the model's closed form; the joint ML estimate has
covariance F⁻¹, the per-point 1/σ weighting (the correlation left out) the sandwich
A⁻¹ B A⁻¹ with A = Re Σ Jᴴ W J, B = ½ Re Σ Jᴴ W C W J, W = diag(1/σ²).
"""

import math

import numpy as np
import pytest

from sysid.identification import FitData, MassDamper, SteeringGreyBox, fit
from sysid.identification.data import FrfNoise
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS

M, B = 2.5, 4.0
F_HZ = np.logspace(-1, 1, 40)
S = 2j * np.pi * F_HZ
RHO = 0.9
MD = MassDamper.create(m=1.0, b=1.0)


def _response(m: float, b: float) -> np.ndarray:
    v = 1.0 / (m * S + b)
    return np.stack([v / S, v])  # x/F, v/F


def _jacobian(m: float, b: float) -> np.ndarray:
    """∂(x, v)/∂(ln m, ln b) by hand: v = 1/(m s + b), ∂v/∂ln m = −m s v², ∂v/∂ln b = −b v²."""
    v = 1.0 / (m * S + b)
    dv = np.stack([-m * S * v**2, -b * v**2])
    return np.stack([dv / S, dv], axis=1)  # (parameter, channel, point)


def _covariance(rho: complex) -> np.ndarray:
    """5 % relative errors per channel, correlation ``rho`` between them: (2, 2, n)."""
    sig = 0.05 * np.abs(_response(M, B))
    C = np.zeros((2, 2, F_HZ.size), dtype=complex)
    C[0, 0], C[1, 1] = sig[0] ** 2, sig[1] ** 2
    C[0, 1] = rho * sig[0] * sig[1]
    C[1, 0] = np.conj(C[0, 1])
    return C


def _fisher(J: np.ndarray, C: np.ndarray) -> np.ndarray:
    Ci = np.linalg.inv(np.moveaxis(C, 2, 0))
    return 2.0 * np.real(np.einsum("apn,npq,bqn->ab", np.conj(J), Ci, J))


def _diagonal_sandwich(J: np.ndarray, C: np.ndarray) -> np.ndarray:
    W = 1.0 / np.real(np.stack([C[0, 0], C[1, 1]]))
    A = np.real(np.einsum("apn,pn,bpn->ab", np.conj(J), W, J))
    Bs = 0.5 * np.real(np.einsum("apn,pn,pqn,qn,bqn->ab", np.conj(J), W, C, W, J))
    Ai = np.linalg.inv(A)
    return Ai @ Bs @ Ai


def _noisy(seed: int, C: np.ndarray) -> tuple[FitData, float]:
    """Data with circular Gaussian errors of covariance C; and Σ_p e_pᴴ C_p⁻¹ e_p at the truth."""
    rng = np.random.default_rng(seed)
    z = (rng.standard_normal((F_HZ.size, 2)) + 1j * rng.standard_normal((F_HZ.size, 2))) \
        / math.sqrt(2.0)
    e = np.einsum("npq,nq->pn", np.linalg.cholesky(np.moveaxis(C, 2, 0)), z)
    H = _response(M, B) + e
    return FitData.from_arrays(F_HZ, {"x": H[0], "v": H[1]}), float(np.sum(np.abs(z) ** 2))


def _ml_fit(data: FitData, C: np.ndarray):
    noise = FrfNoise.independent(("x", "v"), F_HZ, C, np.inf, "given")
    return fit(data.replace(noise=noise), model=MD, weighting="ml", n_random=0)


def test_the_error_bars_are_the_inverse_fisher_information_and_the_cost_the_likelihoods():
    """Independent points, known covariance: the noise="known" sandwich collapses to F⁻¹;
    the cost is Σ eᴴ C⁻¹ e at the estimate, the χ² statistic the same number."""
    C = _covariance(RHO * np.exp(0.4j))
    data, _ = _noisy(3, C)
    r = _ml_fit(data, C)
    assert r.diagnostics.noise_model == "known" and r.free == ("m", "b")
    m, b = r.values["m"], r.values["b"]
    np.testing.assert_allclose(r.log_covariance(), np.linalg.inv(_fisher(_jacobian(m, b), C)),
                               rtol=1e-5, atol=1e-14)
    e = np.stack([data.response("x"), data.response("v")]) - _response(m, b)
    cost = np.real(np.einsum("pn,npq,qn->", np.conj(e), np.linalg.inv(np.moveaxis(C, 2, 0)), e))
    assert r.cost == pytest.approx(float(cost), rel=1e-9)
    assert r.diagnostics.lack_of_fit.statistic == pytest.approx(r.cost, rel=1e-9)
    # the correlation left out of the noise model: the per-point 1/σ weighting, whose
    # Fisher information (its own model's) is 2 Re Σ Jᴴ W J
    Cd = C.copy()
    Cd[0, 1] = Cd[1, 0] = 0.0
    rd = _ml_fit(data, Cd)
    np.testing.assert_allclose(
        rd.log_covariance(), np.linalg.inv(_fisher(_jacobian(rd.values["m"], rd.values["b"]), Cd)),
        rtol=1e-5, atol=1e-14)
    assert abs(rd.values["m"] / m - 1.0) > 1e-6  # the two weightings are different estimators


@pytest.mark.slow
def test_the_joint_ml_is_more_efficient_than_the_diagonal_and_its_bars_cover():
    """200 seeds: the joint estimate's spread is F⁻¹'s (rms z within χ² bounds) and
    smaller than the diagonal weighting's, which is that estimator's sandwich; the cost
    falls by p/2 from its value at the truth on average, and never rises above it."""
    C = _covariance(RHO)
    Cd = C.copy()
    Cd[0, 1] = Cd[1, 0] = 0.0
    J = _jacobian(M, B)
    sd_ml = np.sqrt(np.diag(np.linalg.inv(_fisher(J, C))))
    sd_diag = np.sqrt(np.diag(_diagonal_sandwich(J, C)))
    assert np.all(sd_ml < 0.6 * sd_diag)  # the hand values: ρ = 0.9 is worth having
    seeds = range(200)
    joint, diag, z, drop, cost = [], [], [], [], []
    for seed in seeds:
        data, at_truth = _noisy(seed, C)
        r = _ml_fit(data, C)
        x = np.log([r.values["m"] / M, r.values["b"] / B])
        joint.append(x)
        z.append(x / np.sqrt(np.diag(r.log_covariance())))
        drop.append(at_truth - r.cost)
        cost.append(r.cost)
        rd = _ml_fit(data, Cd)
        diag.append(np.log([rd.values["m"] / M, rd.values["b"] / B]))
    n = len(seeds)
    joint, diag, z = np.array(joint), np.array(diag), np.array(z)
    # rms z² of n standard normals: mean 1, sd √(2/n) = 0.1; 3.5 sd
    assert np.all(np.abs(np.mean(z**2, axis=0) - 1.0) < 3.5 * math.sqrt(2.0 / n))
    assert np.all(np.abs(np.mean(z, axis=0)) < 3.5 / math.sqrt(n))
    for X, sd in ((joint, sd_ml), (diag, sd_diag)):  # each spread its hand value, ±25 %
        np.testing.assert_allclose(X.std(axis=0, ddof=1), sd, rtol=0.25)
    assert np.all(joint.std(axis=0, ddof=1) < 0.7 * diag.std(axis=0, ddof=1))
    # the cost at the optimum: ½χ²(2N − p); its drop from the truth ½χ²(p), mean p/2 = 1
    assert min(drop) > -1e-9
    assert abs(np.mean(drop) - 1.0) < 5.0 / math.sqrt(n)
    N = 2 * F_HZ.size
    assert abs(np.mean(cost) - (N - 1.0)) < 3.5 * math.sqrt(N / n)


def test_noise_free_steering_plant_is_recovered_as_by_the_default():
    """A correlated noise model (ρ up to 0.8 across G23, G33, G43) on noise-free data: the
    whitened cost is zero at the truth, and the fit finds it as the default cost does."""
    ch = ("G23", "G33", "G43")
    f = np.logspace(-0.5, 1.3, 60)
    H = SteeringModel(EPAS).frequency_response(f, ch)
    sig = 1e-2 * np.abs(H)
    u = np.exp(0.5j)  # correlations 0.8, 0.8 between neighbours, 0.6 end to end, complex
    R = np.array([[1.0, 0.8, 0.6 * u], [0.8, 1.0, 0.8 * u], [0.6 / u, 0.8 / u, 1.0]])
    assert np.linalg.eigvalsh(R).min() > 0.1
    C = R[:, :, None] * sig[:, None, :] * sig[None, :, :]
    data = FitData.from_arrays(f, dict(zip(ch, H, strict=True)))
    noise = FrfNoise.independent(ch, f, C, np.inf, "given")
    start = SteeringGreyBox.create(EPAS.replace(J_s=0.05))
    ml = fit(data.replace(noise=noise), model=start, weighting="ml")
    default = fit(data, model=start)
    for n in ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p"):
        truth = getattr(EPAS, n)
        assert ml.values[n] == pytest.approx(truth, rel=1e-6), n
        assert abs(ml.values[n] / truth - 1.0) <= max(10 * abs(default.values[n] / truth - 1.0),
                                                      1e-7), n


def _foreign_ffb_fits(seed: int, noise_scale: float, tmp_path) -> tuple[dict, dict, dict]:
    """The foreign rig's FFb closed-loop log read as a user would; default and ML fits."""
    import tomllib

    import sysid
    from tests.foreign.simulator import simulate, write_log

    log = simulate("ffb_indirect", seed, noise_scale)
    files = write_log(log, tmp_path / str(seed))
    rec = sysid.load(files.csv, signals=str(files.signals))
    controller = sysid.controllers.from_spec(tomllib.loads(files.gains.read_text()))
    data = sysid.estimate(rec, system=log.system, i_mot=log.truth.i_mot, controller=controller,
                          closed_loop=True)
    return log.truth.parameters(), fit(data), fit(data, weighting="ml")


_TABLE_I = ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")


@pytest.mark.slow
def test_ffb_indirect_ml_bars_cover_and_are_tighter_than_the_default(tmp_path):
    """Six seeds of the foreign rig's FFb closed loop (the indirect route's inversion
    correlates the channels): every ML interval narrower than the default's, and the ML
    z-scores calibrated (36 of them: coverage of ±1.96 SE at least 30, rms z 0.6-1.5;
    24 seeds measured 0.94 and 1.02)."""
    z = []
    for seed in range(6):
        truth, default, ml = _foreign_ffb_fits(seed, 1.0, tmp_path)
        assert ml.diagnostics.noise_model == "known"
        assert ml.diagnostics.lack_of_fit.passed
        for n in _TABLE_I:
            assert ml.stderr[n] < default.stderr[n], (seed, n)
            z.append((ml.values[n] - truth[n]) / ml.stderr[n])
    z = np.array(z)
    assert np.count_nonzero(np.abs(z) <= 1.96) >= 30, z
    assert 0.6 < math.sqrt(np.mean(z**2)) < 1.5, z


@pytest.mark.slow
def test_ffb_indirect_noise_free_ml_is_as_accurate_as_the_default(tmp_path):
    """Without noise both costs leave the plant at the local polynomial estimate's own
    approximation error (the noise model is then that error's, one source for every
    channel): every ML parameter within 0.3 %, the worst within 5x the default's worst
    (measured, seeds 1 and 2: 8.7e-4 and 7.1e-4 against 3.3e-4 and 1.7e-4; the
    per-point 1/σ weighting 1.0e-3 and 2.0e-4)."""
    truth, default, ml = _foreign_ffb_fits(1, 0.0, tmp_path)
    err_ml = {n: abs(ml.values[n] / truth[n] - 1.0) for n in _TABLE_I}
    err_default = {n: abs(default.values[n] / truth[n] - 1.0) for n in _TABLE_I}
    assert max(err_ml.values()) < 3e-3, err_ml
    assert max(err_ml.values()) <= 5.0 * max(err_default.values()), (err_ml, err_default)
