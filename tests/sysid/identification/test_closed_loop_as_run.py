"""The FFb closed-loop routes against the loop as an ECU runs it.

The logs come from a simulator written here, not from :mod:`sysid.simulation` (which
shares the project's assumptions): the 2-DOF plant of eq. (1) integrated with RK4 at
10 kHz with M_mot held over each 1 ms, and the classical position PID of eq. (3) coded
as an ECU runs it at 1 kHz — a 15 Hz first-order low-pass on the measured ω_p, the
reference derivatives through W_f = s/(1 + T s) and W_f², every state advanced by
explicit Euler. Two orders of the ECU's step are simulated: the output from the states
before their update (``"forward"``), and the integral and the low-passes updated with
the current sample first, the derivatives taken as the increments (``"update_first"``).
Both are Euler at 1 ms; they differ by one sample on the β0 and β2 paths, which biased
the routes by tens of % when the fit assumed the other one.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pandas as pd
import pytest

import sysid
from sysid.cli.fit import load_gains  # the --gains reader of sysid fit
from sysid.controllers import ClassicalPosition, from_spec
from sysid.identification.pipeline import fit_logs
from sysid.identification.routes import DIRECT_ROUTE, INDIRECT_ROUTE, controller_residual
from sysid.recording import Recording, RecordingMetadata
from sysid.system.presets import FFB, FFB_GAINS

FS = 1000.0
SUB = 10  # RK4 steps per controller step (10 kHz)
NAMES = ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")
BETAS = {k: FFB_GAINS[k] for k in ("beta0", "beta1", "beta2", "beta3")}
#: FFb sweep amplitude of datasets/manifest.toml (1 deg).
AMPLITUDE = math.radians(1.0)


def _plant(p: dict) -> tuple[np.ndarray, np.ndarray]:
    """ẋ = A x + B M_mot, x = [θs, ωs, θp, ωp] (eq. 1, J_arm = 0, no disturbances)."""
    Js, Jp, c, k = p["J_s"], p["J_p"], p["c_tb"], p["k_tb"]
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-c / Js, -(p["b_s"] + k) / Js, c / Js, k / Js],
                  [0.0, 0.0, 0.0, 1.0],
                  [c / Jp, k / Jp, -c / Jp, -(p["b_p"] + k) / Jp]])
    return A, np.array([0.0, 0.0, 0.0, p["i_mot"] / Jp])


def _rk4_step(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """SUB classical RK4 steps of 1/(SUB·FS) with u held, as one affine map x+ = Φx + Γu.

    The RK4 stages of a linear system with constant input are polynomials in hA:
    x+ = R(hA) x + h P(hA) B u, R = 1 + z + z²/2 + z³/6 + z⁴/24, P = 1 + z/2 + z²/6 + z³/24.
    """
    h = 1.0 / (FS * SUB)
    Z = h * A
    eye = np.eye(4)
    Z2, Z3 = Z @ Z, Z @ Z @ Z
    R = eye + Z + Z2 / 2 + Z3 / 6 + Z3 @ Z / 24
    G = h * (eye + Z / 2 + Z2 / 6 + Z3 / 24) @ B
    Phi, Gam = eye, np.zeros(4)
    for _ in range(SUB):
        Phi, Gam = R @ Phi, R @ Gam + G
    return Phi, Gam


def _sweep(duration: float, f0: float = 0.1, f1: float = 20.0, taper: float = 0.02):
    """Log sine sweep f0 → f1 with raised-cosine ends (``taper`` of the duration each)."""
    t = np.arange(int(round(duration * FS))) / FS
    L = duration / math.log(f1 / f0)
    r = AMPLITUDE * np.sin(2 * np.pi * f0 * L * (np.exp(t / L) - 1.0))
    w = np.ones_like(t)
    Tt = taper * duration
    a, b = t < Tt, t > duration - Tt
    w[a] = 0.5 * (1 - np.cos(np.pi * t[a] / Tt))
    w[b] = 0.5 * (1 - np.cos(np.pi * (duration - t[b]) / Tt))
    return t, r * w


def simulate(p: dict, r: np.ndarray, *, order: str = "forward", omega_filter_hz: float = 15.0,
             T: float = 0.0106) -> np.ndarray:
    """The loop sample by sample: columns θp, ωp, M_tb, M_mot at 1 kHz.

    At step k the ECU reads θp, ωp (M_tb is logged), forms
    M_mot = β3 (θ̈ref − d/dt ω̂p) + β2 (θ̇ref − ω̂p) + β1 e + β0 ∫e (eq. 3) with ω̂p the
    low-passed ω_p and θ̇ref, θ̈ref through W_f and W_f²; M_mot is held until k + 1.
    """
    Phi, Gam = _rk4_step(*_plant(p))
    dt = 1.0 / FS
    b0, b1, b2, b3 = BETAS["beta0"], BETAS["beta1"], BETAS["beta2"], BETAS["beta3"]
    wf = 2 * np.pi * omega_filter_hz
    x = np.zeros(4)
    integ = w_hat = q1 = q2 = 0.0
    out = np.zeros((r.size, 4))
    for j, rj in enumerate(r):
        th_p, om_p = x[2], x[3]
        m_tb = p["c_tb"] * (x[0] - th_p) + p["k_tb"] * (x[1] - om_p)
        e = rj - th_p
        if order == "forward":
            rdot = (rj - q1) / T
            rddot = (rdot - q2) / T
            wdot = wf * (om_p - w_hat)
            u = b3 * (rddot - wdot) + b2 * (rdot - w_hat) + b1 * e + b0 * integ
            integ += dt * e
            w_hat += dt * wdot
            q1 += dt * rdot
            q2 += dt * (rdot - q2) / T
        else:  # update_first: new states from this sample, derivatives as increments
            w_old, q1_old, q2_old = w_hat, q1, q2
            integ += dt * e
            w_hat += dt * wf * (om_p - w_hat)
            q1 += dt * (rj - q1) / T
            rdot = (q1 - q1_old) / dt
            q2 += dt * (rdot - q2) / T
            rddot = (q2 - q2_old) / dt
            wdot = (w_hat - w_old) / dt
            u = b3 * (rddot - wdot) + b2 * (rdot - w_hat) + b1 * e + b0 * integ
        out[j] = (th_p, om_p, m_tb, u)
        x = Phi @ x + Gam * u
    return out


def _draw(seed: int | None) -> dict:
    """Table I (None) or every parameter drawn within ±25 % of it."""
    p = dataclasses.asdict(FFB)
    if seed is not None:
        rng = np.random.default_rng(seed)
        for n in NAMES:
            p[n] *= rng.uniform(0.75, 1.25)
    return p


def _frame(t, r, out) -> pd.DataFrame:
    return pd.DataFrame({"theta_p_ref": r, "theta_p": out[:, 0], "omega_p": out[:, 1],
                         "M_tb": out[:, 2], "M_mot": out[:, 3]},
                        index=pd.Index(t, name="time"))


def _recording(df: pd.DataFrame) -> Recording:
    meta = RecordingMetadata(source="ecu-sim", format="csv", time_source="column",
                             start_time_ns=0, fs_hz=FS, system="ffb",
                             experiment="closed_loop", i_mot=3.0)
    return Recording(df, meta)


def _spec(T: float = 0.0106) -> dict:
    return {"type": "classical", **BETAS, "omega_filter_hz": 15.0,
            "reference_derivatives": "filtered", "reference_filter_T": T}


def _errors(values, p) -> dict:
    return {n: values[n] / p[n] - 1.0 for n in NAMES}


# -- the controller model against the logged M_mot ------------------------------------------
@pytest.mark.parametrize(("order", "method"), [("forward", "euler"),
                                               ("update_first", "euler_updated")])
def test_euler_form_reproduces_the_ecu(order, method):
    # The Euler form the routes use, run over the logged signals, gives the logged M_mot
    # to rounding when it is the ECU's order, and misses by about 2 % with the other one.
    t, r = _sweep(5.0, f1=20.0)
    out = simulate(_draw(None), r, order=order)
    ctrl = from_spec(_spec())
    v = np.column_stack([r, out[:, :3]])
    other = "euler_updated" if method == "euler" else "euler"
    assert controller_residual(ctrl, v, out[:, 3], 1e-3, method) < 1e-12
    assert controller_residual(ctrl, v, out[:, 3], 1e-3, other) > 1e-3


def test_euler_updated_is_forward_with_one_sample_on_integral_and_filter():
    # hand-derived: updating I and ω̂p before the output adds β0·dt to C_r (the integral
    # dt·z/(z−1) instead of dt/(z−1)) and nothing on θ̇ref, θ̈ref
    from sysid.identification.routes import controller_pair

    c = from_spec(_spec())
    f = np.array([0.5, 3.0, 15.0])
    C_r, C_y = controller_pair(c, dt=1e-3, method="euler")(f)
    C_r2, C_y2 = controller_pair(c, dt=1e-3, method="euler_updated")(f)
    np.testing.assert_allclose(C_r2 - C_r, BETAS["beta0"] * 1e-3, rtol=1e-9)
    np.testing.assert_allclose(C_y2[0] - C_y[0], BETAS["beta0"] * 1e-3, rtol=1e-9)
    # ω̂p = F(z) ωp: β2 sees z·F instead of F, F = dt·wf / (z − 1 + dt·wf)
    z = np.exp(2j * np.pi * f * 1e-3)
    wf = 2 * np.pi * 15.0
    F = 1e-3 * wf / (z - 1 + 1e-3 * wf)
    np.testing.assert_allclose(C_y2[1] - C_y[1], BETAS["beta2"] * (z - 1) * F, rtol=1e-9)


# -- the gains file as the user passes it ---------------------------------------------------
@pytest.mark.parametrize("typed", [True, False])
def test_load_gains_keeps_every_option_of_the_file(tmp_path, typed):
    path = tmp_path / "gains.toml"
    path.write_text(('type = "classical"\n' if typed else "")
                    + "".join(f"{k} = {v!r}\n" for k, v in BETAS.items())
                    + 'omega_filter_hz = 15.0\nreference_derivatives = "filtered"\n'
                    "reference_filter_T = 0.005\n\n[discretization]\ndt = 0.001\n"
                    'method = "euler_updated"\n')
    spec = load_gains(str(path))
    assert spec["discretization"] == {"dt": 0.001, "method": "euler_updated"}
    ctrl = from_spec({k: v for k, v in spec.items() if k != "discretization"})
    assert isinstance(ctrl, ClassicalPosition)
    assert (ctrl.reference_filter_T, ctrl.omega_filter_hz, ctrl.reference_derivatives) == \
        (0.005, 15.0, "filtered")


# -- the routes, noise-free ------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("seed", [None, 7])
@pytest.mark.parametrize("order", ["forward", "update_first"])
def test_routes_unbiased_on_the_loop_as_run(seed, order):
    # Every parameter within 1 % on both routes (measured: within 0.05 %), whichever
    # Euler order the ECU ran; the result names the route and the controller model.
    p = _draw(seed)
    t, r = _sweep(60.0)
    rec = _recording(_frame(t, r, simulate(p, r, order=order)))
    data = sysid.estimate(rec, controller=_spec())
    result = fit_logs([data])
    method = "euler" if order == "forward" else "euler_updated"
    assert data.info["controller_model"]["method"] == method
    assert data.info["controller_model"]["matched"] is True
    for label, res in (("indirect", result), ("direct", result.direct)):
        err = _errors(res.values, p)
        assert max(abs(v) for v in err.values()) < 0.01, (label, err)
    s = result.summary()
    assert s["route"] == INDIRECT_ROUTE and s["direct_closed_loop"]["route"] == DIRECT_ROUTE
    model = s["controller_model"]
    assert (model["type"], model["dt"], model["method"]) == ("classical", 0.001, method)
    assert model["spec"]["omega_filter_hz"] == 15.0
    assert model["spec"]["reference_derivatives"] == "filtered"
    json.dumps(s, allow_nan=False)


@pytest.mark.slow
def test_cli_honours_the_gains_file(tmp_path, capsys):
    # The user's way: a CSV log and a gains file with T = 5 ms (not the 10.6 ms default),
    # no type key: both routes within 1 % (dropping T biased J_p by -95 % before).
    from sysid.cli import main

    p = _draw(3)
    t, r = _sweep(60.0)
    out = simulate(p, r, T=0.005)
    log = tmp_path / "log.csv"
    _frame(t, r, out).reset_index().to_csv(log, index=False, float_format="%.17g")
    gains = tmp_path / "gains.toml"
    gains.write_text("".join(f"{k} = {v!r}\n" for k, v in BETAS.items())
                     + 'omega_filter_hz = 15.0\nreference_derivatives = "filtered"\n'
                     "reference_filter_T = 0.005\n")
    code = main(["fit", str(log), "--system", "ffb", "--closed-loop", "--gains", str(gains),
                 "--json", "-o", str(tmp_path / "out")])
    assert code == 0
    js = json.loads(capsys.readouterr().out)
    for params in (js["parameters"], js["direct_closed_loop"]["parameters"]):
        err = {n: params[n]["value"] / p[n] - 1.0 for n in NAMES}
        assert max(abs(v) for v in err.values()) < 0.01, err


def test_estimate_takes_the_form_that_reproduces_m_mot(caplog):
    # A gains file that states the other Euler order: the stated form misses the logged
    # M_mot by about 2 %, the routes take the one that reproduces it, and say so.
    t, r = _sweep(10.0)
    rec = _recording(_frame(t, r, simulate(_draw(None), r, order="forward")))
    spec = {**_spec(), "discretization": {"dt": 1e-3, "method": "euler_updated"}}
    with caplog.at_level("WARNING", logger="sysid.estimation"):
        data = sysid.estimate(rec, controller=spec)
    model = data.info["controller_model"]
    assert (model["declared_method"], model["method"], model["source"]) == \
        ("euler_updated", "euler", "gains file")
    res = model["m_mot_residual"]
    assert res["euler"] < 1e-12 and res["euler_updated"] > 1e-3
    assert data.info["controller_discretization"] == {"dt": 1e-3, "method": "euler"}
    assert data.info["route"] == INDIRECT_ROUTE and data.closed.info["route"] == DIRECT_ROUTE
    assert "the routes take euler" in caplog.text


def test_a_controller_that_did_not_run_is_flagged():
    # The model's W_f time constant differs from the ECU's: no Euler form reproduces M_mot
    # (residual 0.37), the declared one is kept and matched is False.
    t, r = _sweep(10.0)
    rec = _recording(_frame(t, r, simulate(_draw(None), r, T=0.0106)))
    model = sysid.estimate(rec, controller=_spec(T=0.005)).info["controller_model"]
    assert model["method"] == "euler" and model["matched"] is False
    assert min(model["m_mot_residual"].values()) > 0.1
