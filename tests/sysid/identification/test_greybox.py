"""Grey-box models: tier (a) hand-derived values, (b) second implementations, (d) invariants."""

import math

import control
import numpy as np
import pytest
import scipy.signal

from sysid.errors import ParameterError
from sysid.identification import MassDamper, ParameterSpec, Sampling, SteeringGreyBox, TwoInertia
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, FFB

F = np.logspace(-1, 2, 57)
ALL = tuple(f"G{i}{j}" for i in range(1, 5) for j in range(1, 4))


@pytest.mark.parametrize("params", [EPAS, FFB])
@pytest.mark.parametrize("c_p", [0.0, 35.0])
def test_steering_greybox_matches_model_all_channels(params, c_p):
    # tier (b): the foundation's closed form SteeringModel.response_matrix
    gb = SteeringGreyBox.create(params, c_p=c_p)
    values = {**params.as_dict(), **({"c_p": c_p} if c_p else {})}
    got = gb.frequency_response(values, F, ALL)
    want = SteeringModel(params, c_p=c_p).frequency_response(F, ALL)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=0)


def test_steering_greybox_matches_state_space():
    # tier (b): python-control from the state-space matrices
    gb = SteeringGreyBox.create(FFB)
    got = gb.frequency_response(FFB.as_dict(), F, ("G23", "G33", "G43"))
    ss = SteeringModel(FFB).state_space()
    resp = ss.frequency_response(2 * np.pi * F, squeeze=False).complex
    want = np.stack([resp[1, 2], resp[2, 2], resp[3, 2]])
    np.testing.assert_allclose(got, want, rtol=1e-9)


def test_batch_equals_single_evaluations():
    gb = SteeringGreyBox.create(EPAS)
    rng = np.random.default_rng(0)
    base = np.array([s.initial for s in gb.parameters])
    batch = base * rng.uniform(0.7, 1.4, size=(5, base.size))
    batch[:, gb.names.index("i_mot")] = EPAS.i_mot
    H = gb.frequency_response(batch, F, ("G33", "G43"))
    assert H.shape == (5, 2, F.size)
    for k in range(5):
        np.testing.assert_allclose(H[k], gb.frequency_response(batch[k], F, ("G33", "G43")),
                                   rtol=1e-14)


def test_sampling_factor_hand_values():
    # tier (a): ZOH = exp(-jwT/2) sinc(wT/2); delay = exp(-jw tau)
    s = Sampling(dt=1e-3, zoh=True, delay_s=2e-3)
    f = np.array([20.0, 100.0])
    w = 2 * np.pi * f
    x = w * 1e-3 / 2
    want = np.exp(-1j * w * 2e-3) * np.exp(-1j * x) * np.sin(x) / x
    np.testing.assert_allclose(s.factor(f), want, rtol=1e-14)
    # ZOH alone at 20 Hz, 1 kHz is a ~6 % phase-equivalent error
    assert abs(Sampling(1e-3).factor(np.array([20.0]))[0] - 1) == pytest.approx(0.0628, abs=5e-4)
    # θp (relative degree two): the first term is the whole sampled response to 1e-6
    gb = SteeringGreyBox.create(EPAS, sampling=s)
    plain = SteeringGreyBox.create(EPAS)
    np.testing.assert_allclose(gb.frequency_response(EPAS.as_dict(), f, ("G23",))[0],
                               plain.frequency_response(EPAS.as_dict(), f, ("G23",))[0] * want,
                               rtol=1e-6)


def test_sampled_model_matches_the_exact_zoh_discretization():
    """Every channel against scipy's ZOH discretization of the state space (tier b).

    ωp and M_tb have relative degree one: the first term of the aliasing sum alone
    is 6e-4 off at 10 Hz; with the closed-form rest of the h1/s part
    (:meth:`Sampling.alias_tail`) what remains is the h2/s² part, below 1e-6 in band.
    """
    from sysid.system.model import SteeringModel

    T = 1e-3
    m = SteeringModel(EPAS, c_p=20.0)
    A, B, C, D = m.matrices()
    Ad, Bd, Cd, _, _ = scipy.signal.cont2discrete((A, B[:, 2:], C, D[:, 2:]), T, method="zoh")
    f = np.array([0.3, 1.0, 3.0, 10.0, 15.0, 20.0])
    for delay in (0.0, T):
        s = Sampling(dt=T, delay_s=delay)
        gb = SteeringGreyBox.create(EPAS, c_p=20.0, sampling=s)
        H = gb.frequency_response({}, f, ("G23", "G33", "G43"))
        z = np.exp(2j * np.pi * f * T)
        exact = np.array([Cd[1:] @ np.linalg.solve(zz * np.eye(4) - Ad, Bd[:, 0]) / zz ** round(
            delay / T) for zz in z]).T
        np.testing.assert_allclose(H, exact, rtol=2e-6)
        first_term = SteeringGreyBox.create(EPAS, c_p=20.0).frequency_response(
            {}, f, ("G33",))[0] * s.factor(f)
        assert np.max(np.abs(first_term / exact[1] - 1)) > 5e-4  # without the tail


def test_kernel_matches_the_average_over_the_estimates_bins():
    """The two-point kernel of Sampling equals the sweep estimator's tap average to O(σ⁴)."""
    from frf.spectral import sweep_kernel_hz

    n, nperseg, fs = 160_000, 40_000, 1000.0
    sigma = sweep_kernel_hz(n, nperseg, fs)
    gb = SteeringGreyBox.create(EPAS, sampling=Sampling(dt=1e-3, kernel_hz=sigma))
    bare = SteeringGreyBox.create(EPAS, sampling=Sampling(dt=1e-3))
    f = np.linspace(0.3, 18.0, 200)
    fine = fs / (4 * nperseg)  # k = 4 fine bins per Welch bin: taps 1/8, 1/4, 1/4, 1/4, 1/8
    taps = np.array([0.5, 1, 1, 1, 0.5]) / 4
    avg = sum(w * bare.frequency_response({}, f + r * fine, ("G23",))[0]
              for r, w in zip(range(-2, 3), taps, strict=True))
    H = gb.frequency_response({}, f, ("G23",))[0]
    plain = bare.frequency_response({}, f, ("G23",))[0]
    assert np.max(np.abs(avg / plain - 1)) > 1e-5  # the kernel matters ...
    # ... and is matched but for the kernels' fourth moments (4.5 δ⁴ against σ⁴ = 2.25 δ⁴):
    # a term of order δ² (fourth over second derivative) of the second-order one, 2 % at most
    assert np.all(np.abs(H - avg) <= 0.02 * np.abs(plain - avg))


def test_mass_damper_and_two_inertia_against_control_tf():
    md = MassDamper.create(m=2.0, b=3.0, gain=5.0)
    s = control.tf("s")
    want = (5.0 / (2.0 * s**2 + 3.0 * s))(2j * np.pi * F)
    np.testing.assert_allclose(md.frequency_response({"m": 2.0, "b": 3.0}, F, "x")[0], want,
                               rtol=1e-12)
    ti = TwoInertia.create()
    v = dict(J_m=2e-3, J_l=3e-3, c=400.0, k=0.01, b_m=0.02, b_l=0.03, gain=1.0)
    Zm = v["J_m"] * s**2 + v["b_m"] * s
    Zl = v["J_l"] * s**2 + v["b_l"] * s
    Zc = v["k"] * s + v["c"]
    det = Zm * Zl + Zc * (Zm + Zl)
    got = ti.frequency_response(v, F, ("theta_m", "theta_l"))
    np.testing.assert_allclose(got[0], ((Zl + Zc) / det)(2j * np.pi * F), rtol=1e-9)
    np.testing.assert_allclose(got[1], (Zc / det)(2j * np.pi * F), rtol=1e-9)
    ch = ti.characteristic_frequencies(v)
    assert ch["antiresonance_hz"] == pytest.approx(math.sqrt(400 / 3e-3) / (2 * math.pi))
    assert ch["resonance_hz"] == pytest.approx(
        math.sqrt(400 * (1 / 2e-3 + 1 / 3e-3)) / (2 * math.pi))


def test_specs_validated_and_never_mutated():
    with pytest.raises(ParameterError):
        ParameterSpec("J", "kg", "x", -1.0, 1e-3, 1.0)
    with pytest.raises(ParameterError):
        ParameterSpec("J", "kg", "x", 5.0, 1e-3, 1.0)
    gb = SteeringGreyBox.create(EPAS)
    gb2 = gb.with_specs(J_s={"initial": 0.05})
    assert gb.spec("J_s").initial == EPAS.J_s and gb2.spec("J_s").initial == 0.05
    assert gb.spec("i_mot").fixed and "i_mot" not in gb.free_names
    with pytest.raises(ParameterError):
        gb.frequency_response(EPAS.as_dict(), F, ("G55",))
    with pytest.raises(ParameterError):
        gb.frequency_response({**EPAS.as_dict(), "J_s": -1.0}, F, ("G33",))
