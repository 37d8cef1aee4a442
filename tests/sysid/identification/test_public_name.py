"""``sysid.fit`` is a plain function with the fit's real signature, and it fits."""

import inspect

import numpy as np
import pytest

import sysid
from sysid.identification import fitter
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS


def test_sysid_fit_is_the_fit_function_with_its_signature():
    assert inspect.isfunction(sysid.fit)
    assert sysid.fit is fitter.fit
    params = inspect.signature(sysid.fit).parameters
    assert list(params)[:3] == ["data", "model", "channels"]
    assert params["channels"].default == ("G23", "G33", "G43")


def test_sysid_fit_recovers_a_known_plant():
    truth = EPAS.replace(J_s=0.04, c_tb=120.0, J_p=0.2)
    f = np.logspace(-1, np.log10(20.0), 120)
    rng = np.random.default_rng(5)
    H = SteeringModel(truth).frequency_response(f)
    noisy = H * (1 + 0.01 * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)))
    data = {ch: (f, noisy[k]) for k, ch in enumerate(("G23", "G33", "G43"))}
    result = sysid.fit(data, model=EPAS)
    assert isinstance(result, sysid.FitResult)
    values = result.summary()["parameters"]
    for name in ("J_s", "c_tb", "J_p"):
        assert values[name]["value"] == pytest.approx(getattr(truth, name), rel=0.02)
