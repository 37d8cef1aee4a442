"""Real measurements (../shared/data/real, public benchmarks): the fit on data nobody here made.

MultisineTypeA: two-inertia motor bench (current -> motor and load angle), 20
periods of a multisine on 11–250 Hz; the measured FRF's notch (antiresonance)
and peak (resonance) are reproduced by the fitted two-inertia model within 2 %.
"""

from pathlib import Path

import numpy as np
import pytest
import scipy.io

from sysid.fit import FitData, TwoInertia, fit

REAL = Path("/work/shared/data/real")
if not REAL.is_dir():  # the project's copy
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
