"""``sysid.fit(...)`` as DESIGN.md names it: the package is callable and fits like sysid.fit.fit."""

import numpy as np
import pytest

import sysid
from sysid.model import SteeringModel
from sysid.presets import EPAS


def test_sysid_fit_is_the_fit_function():
    truth = EPAS.replace(J_s=0.04, c_tb=120.0, J_p=0.2)
    f = np.logspace(-1, np.log10(20.0), 120)
    rng = np.random.default_rng(5)
    H = SteeringModel(truth).frequency_response(f)
    noisy = H * (1 + 0.01 * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)))
    data = {ch: (f, noisy[k]) for k, ch in enumerate(("G23", "G33", "G43"))}
    a = sysid.fit(data, model=EPAS)
    b = sysid.fit.fit(data, model=EPAS)
    assert isinstance(a, sysid.FitResult) and isinstance(a, sysid.fit.FitResult)
    assert a.cost == pytest.approx(b.cost, rel=1e-12)
    values = a.summary()["parameters"]
    for name in ("J_s", "c_tb", "J_p"):
        assert values[name]["value"] == pytest.approx(getattr(truth, name), rel=0.02)
