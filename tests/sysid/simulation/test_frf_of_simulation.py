"""Tier (c): FRFs estimated from simulated sweeps reproduce the analytic model within 3σ.

The estimate is ``frf.estimate`` (Welch H1, Hann, 50 % overlap) and σ its
predicted random error, ``FRF.response_std`` = sqrt(E|Ĥ − H|²) from the
coherence (Bendat & Piersol). The analytic references:

* EPAS open loop: G23, G33, G43 of eq. (2) with the rack stiffness c_p in the
  model (θp/M_mot etc., the random rack load acting as a disturbance), times
  the zero-order hold (1 − e^{−jωT})/(jωT) of the 1 ms motor-torque update;
* FFb closed loop: θp/θp,ref of the continuous model·hold closed with the
  discrete controller (Euler at 1 ms, 15 Hz ω_p low-pass) through
  ``two_dof_response``: T = G23·C_r / (1 + C_y·G).

Why the random disturbances here are larger than in the example datasets:
the Welch H1 of a single sweep carries a deterministic leakage bias (the
response to the part of the sweep outside a segment) of a few 0.1 % that the
coherence-based random error does not describe; with the datasets' small
noise it exceeds 3σ at many bins. These tests make the random error dominant
(rack load 1 N·m, θp noise 1 mrad), so what they check is that the simulated
plant, controller and sensors are the model's, to within the stated
statistics. The simulator itself is checked exactly (to 1e-9) in
test_simulate.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import frf  # noqa: E402
from sysid.controllers.base import two_dof_response
from sysid.io.mcap_writer import decoded_messages, write_mcap
from sysid.simulation import (
    RackLoad,
    SensorSpec,
    Sweep,
    default_ffb_controller,
    perturb_parameters,
    simulate_epas_open_loop,
    simulate_ffb_closed_loop,
)
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, FFB

FS = 1000.0


def hold(freq_hz: np.ndarray) -> np.ndarray:
    w = 2 * np.pi * np.asarray(freq_hz) / FS
    return np.exp(-0.5j * w) * np.sinc(w / (2 * np.pi))


def fraction_within(estimate, reference: np.ndarray, band: np.ndarray, k: float = 3.0):
    H = estimate.response[:, 0, band]
    sd = estimate.response_std[:, 0, band]
    return np.mean(np.abs(H - reference) <= k * sd, axis=1)


@pytest.mark.parametrize("params", [EPAS, perturb_parameters(EPAS, 11)], ids=["preset", "p11"])
def test_epas_open_loop_frf_matches_G23_G33_G43_within_3_sigma(params):
    c_p = 20.0
    res = simulate_epas_open_loop(
        params, sweep=Sweep(0.5, 20.0, 120.0, 0.4), load=RackLoad(c_p=c_p, noise_std=1.0),
        seed=0,
    )
    s = res.signals
    est = frf.estimate(
        s["M_mot"].to_numpy(), s[["theta_p", "omega_p", "M_tb"]].to_numpy(), FS, nperseg=8192
    )
    f = est.freq_hz
    band = (f >= 1.0) & (f <= 19.0)  # inside the sweep, clear of its tapered ends
    G = SteeringModel(params, c_p=c_p).frequency_response(f[band], ("G23", "G33", "G43"))
    frac = fraction_within(est, G * hold(f[band]), band)
    assert np.all(frac >= 0.95), f"fraction of bins within 3 sigma: {frac}"
    # the estimate is informative: a 10 % wrong model is rejected at most bins
    G_wrong = SteeringModel(params.replace(J_p=1.1 * params.J_p), c_p=c_p).frequency_response(
        f[band], ("G23", "G33", "G43"))
    assert np.all(fraction_within(est, G_wrong * hold(f[band]), band) < 0.8)
    # and the random error is small where the sweep excites (coherence near 1)
    assert np.median(est.coherence[:, 0, band]) > 0.98


def test_epas_net_input_frf_matches_the_rigid_rack_free_model():
    """With M_d subtracted as the paper did (u = i_mot·M_mot − M_d), θp/u is the c_p = 0 model.

    The net input holds the random load, which the logged M_d cancels exactly, so the
    coherence is near 1 and the Welch leakage bias of the sweep (0.5–1 %) is all that
    is left: the check is a relative one (median error below 2 %), against a > 30 %
    error when M_d is ignored.
    """
    res = simulate_epas_open_loop(EPAS, sweep=Sweep(0.5, 20.0, 120.0, 0.4), seed=1)
    s = res.signals
    u = EPAS.i_mot * s["M_mot"].to_numpy() - s["M_d"].to_numpy()
    est = frf.estimate(u, s[["theta_p", "omega_p", "M_tb"]].to_numpy(), FS, nperseg=8192)
    f = est.freq_hz
    band = (f >= 1.0) & (f <= 19.0)
    G0 = SteeringModel(EPAS).frequency_response(f[band], ("G23", "G33", "G43")) / EPAS.i_mot
    rel = np.abs(est.response[:, 0, band] / (G0 * hold(f[band])) - 1)
    assert np.all(np.median(rel, axis=1) < 0.02), np.median(rel, axis=1)
    # while ignoring M_d (the c_p = 0 model against M_mot alone) is grossly wrong below 3 Hz
    est_mot = frf.estimate(s["M_mot"].to_numpy(), s["theta_p"].to_numpy(), FS, nperseg=8192)
    low = (f >= 1.0) & (f <= 3.0)
    wrong = np.abs(est_mot.response[0, 0, low] / (EPAS.i_mot * G0[0, : low.sum()]) - 1)
    assert np.median(wrong) > 0.3


@pytest.mark.parametrize("params", [FFB, perturb_parameters(FFB, 23)], ids=["preset", "p23"])
def test_ffb_closed_loop_tracking_frf_matches_model_and_discrete_controller(params, tmp_path):
    ctrl = default_ffb_controller()
    res = simulate_ffb_closed_loop(
        params, controller=ctrl, sweep=Sweep(0.2, 15.0, 60.0, math.radians(1.0)),
        sensors=SensorSpec(theta_p_noise_std=1e-3), seed=0,
    )
    # through the log: write it, decode it with the mcap library, estimate from that
    log = write_mcap(tmp_path / "ffb.mcap", res, signals=["theta_p_ref", "theta_p"])
    d = decoded_messages(log)
    est = frf.estimate(d["/steering:theta_p_ref"], d["/steering:theta_p"], FS, nperseg=8192)
    f = est.freq_hz
    band = (f >= 0.4) & (f <= 14.5)
    fb = f[band]
    C_r, C_y = two_dof_response(ctrl, fb, dt=1e-3, method="euler")
    Gm = SteeringModel(params).response_matrix(fb)[1:, 2] * hold(fb)  # θp, ωp, M_tb per M_mot
    T = Gm[0] * C_r / (1.0 + np.sum(C_y * Gm, axis=0))
    frac = fraction_within(est, T[None], band)
    assert frac[0] >= 0.95, f"fraction of bins within 3 sigma: {frac[0]:.3f}"
    # the continuous ideal controller (no ω_p filter, no Euler) is a different loop
    from sysid.controllers import ClassicalPosition
    from sysid.system.loops import close_loop
    from sysid.system.presets import FFB_GAINS

    ideal = close_loop(SteeringModel(params), ClassicalPosition.from_gains(FFB_GAINS))
    T_ideal = ideal.frequency_response(fb, outputs="theta_p", inputs="theta_p_ref")[0]
    assert fraction_within(est, T_ideal, band)[0] < 0.8
