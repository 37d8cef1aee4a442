"""Real measurements (datasets/real, public benchmarks): the fit on data nobody here made.

MultisineTypeA: two-inertia motor bench (current -> motor and load angle), 20
periods of a multisine on 11–250 Hz; the measured FRF's notch (antiresonance)
and peak (resonance) are reproduced by the fitted two-inertia model within 2 %.
"""

from pathlib import Path

import numpy as np
import pytest
import scipy.io

from sysid.errors import FitError
from sysid.identification import FitData, TwoInertia, fit

REAL = Path(__file__).resolve().parents[3] / "datasets" / "real"


def _multisine_frf():
    frf = pytest.importorskip("frf")
    path = REAL / "MultisineTypeA.mat"
    if not path.is_file():
        pytest.skip(f"{path} not available")
    d = scipy.io.loadmat(path)
    u = d["iq_adx"].ravel()
    y = np.column_stack([d["theta_mx"].ravel(), -d["theta_my"].ravel()])  # load counts back
    fs = float(d["fs"].item())
    return frf.estimate_periodic(u, y, fs, period=2500, n_transient=1, input_name="iq",
                                 output_names=["theta_m", "theta_l"])


def test_multisine_two_inertia_resonances():
    H = _multisine_frf()
    data = FitData.from_frf(H, channel_map={("theta_m", "iq"): "theta_m",
                                            ("theta_l", "iq"): "theta_l"}, source="MultisineTypeA")
    f = data.freq_hz("theta_m")
    assert f[0] == pytest.approx(11.0) and f[-1] == pytest.approx(250.0)
    # measured: notch and peak of the motor-side acceleration per current
    acc = np.abs(data.response("theta_m") * (2j * np.pi * f) ** 2)
    k_a = int(np.argmin(acc))
    f_anti = f[k_a]
    f_res = f[k_a + int(np.argmax(acc[k_a:]))]
    assert 50 <= f_anti <= 56 and 74 <= f_res <= 80
    res = fit(data, model=TwoInertia.create(), weighting="relative")
    ch = res.characteristic_hz
    assert ch["antiresonance_hz"] == pytest.approx(f_anti, rel=0.02)
    assert ch["resonance_hz"] == pytest.approx(f_res, rel=0.02)
    assert res.starts_agreeing >= 2
    assert max(res.nrmse.values()) < 0.2


def _emps():
    path = REAL / "DATA_EMPS.mat"
    if not path.is_file():
        pytest.skip(f"{path} not available")
    d = scipy.io.loadmat(path)
    sig = {k: d[k].ravel() for k in ("qg", "qm", "vir", "t")}
    gains = {k: float(d[k].item()) for k in ("kp", "kv", "gtau")}
    return sig, gains


def test_emps_closed_loop_known_controller():
    """EMPS (rigid mass, viscous + Coulomb friction) under vir = kv (kp (qg − qm) − dq).

    The controller is known: C_r = kv·kp, C_y = kv·kp + kv·(1 − z⁻¹)/T (dq the
    backward difference of qm, which reproduces the logged vir to 3 % rms). The
    position loop is stiff, so the indirect route G = T/(C_r − C_y T) amplifies
    every error in T by up to 3000× on most excited lines, which the
    amplification guard refuses; the strongly excited lines it keeps give the
    mass within 10 % of the published 95.11 kg (≈ 89.5 kg). Model + known
    controller fitted directly to the measured u/r = vir/qg: ≈ 93.3 kg. The
    viscous coefficient absorbs the Coulomb friction (published 203.5 N·s/m).
    """
    from scipy.signal import get_window

    from sysid.identification import MassDamper, Sampling
    from sysid.identification.routes import ClosedLoopGreyBox, indirect_fit_data

    sig, g = _emps()
    Ts = float(np.median(np.diff(sig["t"])))
    n = sig["qm"].size
    win = get_window("hann", n)

    def dft(x):
        return np.fft.rfft((x - x.mean()) * win)

    f = np.fft.rfftfreq(n, Ts)
    R, Y, V = dft(sig["qg"]), dft(sig["qm"]), dft(sig["vir"])
    lines = (f > 0.02) & (f <= 20.0) & (np.abs(R) > 1e-3 * np.abs(R[1:]).max())  # 60 dB
    assert lines.sum() > 20

    def pair(freq):
        z = np.exp(2j * np.pi * freq * Ts)
        return (np.full(freq.size, g["kv"] * g["kp"], dtype=complex),
                (g["kv"] * g["kp"] + g["kv"] * (1 - 1 / z) / Ts)[None, :])

    data = FitData.from_arrays(f[lines], {"x/ref": Y[lines] / R[lines],
                                          "u/ref": V[lines] / R[lines]}, source="DATA_EMPS")
    plant = MassDamper.create(m=50.0, b=100.0, gain=g["gtau"], sampling=Sampling(Ts))
    # indirect: most excited lines are refused by the amplification guard (≤ 30×); the
    # few strongly excited lines left give the mass
    kept = indirect_fit_data(data, pair, loop_channels={"x": "x/ref"})
    assert kept.info["indirect_points_dropped"] > 0.6 * lines.sum()
    ind = fit(kept, model=plant, channels=("x",))
    assert ind.values["m"] == pytest.approx(95.11, rel=0.10)
    assert ind.method == "indirect"
    with pytest.raises(FitError, match="amplifies"):
        indirect_fit_data(data, pair, loop_channels={"x": "x/ref"}, max_amplification=5.0)
    model = ClosedLoopGreyBox(plant=plant, pair=pair, measured=("x",),
                              names_out=("x/ref", "u/ref"))
    res = fit(data, model=model, channels=("u/ref",), min_points=3)
    assert res.values["m"] == pytest.approx(95.11, rel=0.10)
    assert 150.0 < res.values["b"] < 450.0
    assert res.nrmse["u/ref"] < 0.2
