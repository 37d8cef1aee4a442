"""The fitter on FRFs computed from known models (tiers a, c, d) and its typed errors."""

import copy
import dataclasses
import json
import math
import tomllib

import numpy as np
import pytest

from sysid.errors import FitError, ParameterError
from sysid.identification import (
    FitData,
    MassDamper,
    Sampling,
    SteeringGreyBox,
    TwoInertia,
    fit,
    steering_model,
)
from sysid.identification.data import FrfNoise
from sysid.identification.options import FitSettings
from sysid.io.paramfile import ParameterFile
from sysid.system.presets import EPAS, FFB

CH = ("G23", "G33", "G43")


def _steering_data(params, f, noise=0.0, seed=0, c_p=0.0, sampling=None):
    gb = SteeringGreyBox.create(params, c_p=c_p, sampling=sampling)
    vals = {**params.as_dict(), **({"c_p": c_p} if c_p else {})}
    H = gb.frequency_response(vals, f, CH)
    rng = np.random.default_rng(seed)
    H = H * (1 + noise * (rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)))
    return FitData.from_arrays(f, dict(zip(CH, H, strict=True)))


def _scaled(params, seed):
    rng = np.random.default_rng(seed)
    return params.replace(**{n: getattr(params, n) * rng.uniform(0.7, 1.4)
                             for n in ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")})


@pytest.mark.parametrize("preset", [EPAS, FFB])
def test_noise_free_recovery_exact(preset):
    # tier (a): noise-free data -> the true parameters, cost ~ 0, every start agrees
    true = _scaled(preset, 3)
    f = np.logspace(np.log10(0.2), np.log10(80.0), 200)
    r = fit(_steering_data(true, f), model=SteeringGreyBox.create(preset))
    for n in r.free:
        assert r.values[n] == pytest.approx(getattr(true, n), rel=1e-6), n
    assert r.cost < 1e-7
    assert r.starts_agreeing >= 2


def test_mass_damper_and_two_inertia_through_the_same_api():
    f = np.logspace(-1, 1, 60)
    md = MassDamper.create(m=1.0, b=1.0)
    H = md.frequency_response({"m": 2.5, "b": 4.0}, f, ("x",))[0]
    r = fit({"x": (f, H)}, model=md)
    assert r.values["m"] == pytest.approx(2.5, rel=1e-8)
    assert r.values["b"] == pytest.approx(4.0, rel=1e-8)
    ti = TwoInertia.create()
    v = dict(J_m=4.9e-3, J_l=4.5e-3, c=540.0, k=5e-3, b_m=0.03, b_l=0.1, gain=1.0)
    f = np.arange(11.0, 251.0)
    H = ti.frequency_response(v, f, ("theta_m", "theta_l"))
    r = fit(FitData.from_arrays(f, {"theta_m": H[0], "theta_l": H[1]}), model=ti)
    for n in ("J_m", "J_l", "c"):
        assert r.values[n] == pytest.approx(v[n], rel=1e-6)


def test_noisy_recovery_and_stderr_coverage_in_frf_domain():
    # tier (c): 2 % complex noise on the FRF, 24 seeds; |error| <= 1.96 stderr ~ 95 %
    true = _scaled(EPAS, 7)
    f = np.logspace(np.log10(0.2), np.log10(20.0), 150)
    gb = SteeringGreyBox.create(EPAS)
    z = []
    for seed in range(24):
        r = fit(_steering_data(true, f, noise=0.02, seed=seed), model=gb, n_random=32)
        for n in ("J_s", "J_p", "c_tb"):
            assert abs(r.values[n] / getattr(true, n) - 1) < 0.02
        z += [(r.values[n] - getattr(true, n)) / r.stderr[n] for n in r.free]
    cover = np.mean(np.abs(np.array(z)) <= 1.96)
    assert 0.85 <= cover <= 1.0, cover


def test_inputs_not_mutated_and_result_frozen():
    f = np.logspace(-0.5, 1.3, 80)
    data = _steering_data(EPAS, f, noise=0.01)
    gb = SteeringGreyBox.create(EPAS.replace(J_s=0.05))
    before = copy.deepcopy((gb.parameters, data.response("G33").copy()))
    r = fit(data, model=gb)
    assert gb.parameters == before[0]
    np.testing.assert_array_equal(data.response("G33"), before[1])
    with pytest.raises(Exception):  # noqa: B017 - frozen dataclass
        r.cost = 0.0
    with pytest.raises(ValueError):
        r.correlation[0, 0] = 2.0


def test_result_is_read_only_all_the_way_down():
    f = np.logspace(-0.5, 1.3, 80)
    data = _steering_data(EPAS, f, noise=0.01).replace(
        info={"system": "epas", "notes": {"a": [1, 2]}},
        sampling=Sampling(1e-3))
    r = fit(data, model=SteeringGreyBox.create(EPAS))
    for mapping in (r.values, r.stderr, r.rmse, r.nrmse, r.units, r.meanings, r.n_points,
                    r.characteristic_hz, r.diagnostics.cost_per_file, r.sampling,
                    r.data[0].info, r.data[0].info["notes"]):
        with pytest.raises(TypeError):
            mapping["x"] = 1.0
    assert isinstance(r.data[0].info["notes"]["a"], tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.diagnostics.singular = True
    assert isinstance(r.diagnostics.notes, tuple) and isinstance(r.diagnostics.candidates, tuple)
    with pytest.raises(ValueError):
        r.diagnostics.candidates[0].log_values[0] = 0.0
    with pytest.raises(ValueError):
        r.data[0].get("G33").response[0] = 0.0
    assert isinstance(r.warnings, tuple) and isinstance(r.band_hz, tuple)
    json.dumps(r.summary(), allow_nan=False)  # still JSON-safe
    assert r.summary()["sampling"] == {"dt_s": 1e-3, "zoh": True, "delay_s": 0.0, "kernel_hz": 0.0}


def test_default_steering_model_from_the_data():
    """One rule: c_p is fitted for EPAS open-loop data without a logged rack torque."""
    f = np.logspace(-0.5, 1.3, 20)
    base = _steering_data(EPAS, f).replace(method="open_loop")
    info = {"system": "epas", "i_mot": EPAS.i_mot}
    assert "c_p" in steering_model([base.replace(info={**info, "rack_torque": False})]).names
    assert "c_p" not in steering_model([base.replace(info={**info, "rack_torque": True})]).names
    assert "c_p" not in steering_model([base.replace(info=info)], fit_c_p=False).names
    ffb = base.replace(info={"system": "ffb", "i_mot": FFB.i_mot})
    gb = steering_model([ffb])
    assert "c_p" not in gb.names and gb.spec("i_mot").initial == FFB.i_mot
    with pytest.raises(FitError, match="different systems"):
        steering_model([base.replace(info=info), ffb])
    with pytest.raises(FitError, match="i_mot"):
        steering_model([base.replace(info=info), base.replace(info={**info, "i_mot": 3.0})])


def test_summary_json_safe_and_parameter_file():
    f = np.logspace(-0.5, 1.3, 80)
    r = fit(_steering_data(EPAS, f, noise=0.01), model=SteeringGreyBox.create(EPAS),
            system="epas")
    s = r.summary()
    json.dumps(s, allow_nan=False)
    assert set(s["parameters"]) == set(EPAS.names())
    assert s["parameters"]["i_mot"]["fixed"] and s["parameters"]["i_mot"]["stderr"] is None
    assert set(s["rmse"]) == set(CH) and s["band_hz"][0] == pytest.approx(f[0])
    doc = tomllib.loads(r.to_toml())
    pf = ParameterFile.from_toml(r.to_toml())
    assert pf.system == "epas" and pf.parameters.J_s == pytest.approx(r.values["J_s"])
    assert "i_mot" not in doc["stderr"] and doc["fit"]["channels"] == list(CH)
    # the NRMSE of docs/architecture.md recomputed by hand from the result's data and model
    d = r.data[0].get("G43")
    hm = r.response("G43", d.freq_hz)
    assert r.nrmse["G43"] == pytest.approx(
        np.linalg.norm(hm - d.response) / np.linalg.norm(d.response), rel=1e-12)
    assert r.rmse["G43"] == pytest.approx(np.sqrt(np.mean(np.abs(hm - d.response) ** 2)))


def test_several_logs_are_fitted_together():
    f = np.logspace(-0.5, 1.3, 60)
    logs = [_steering_data(EPAS, f, noise=0.02, seed=s).replace(source=f"log{s}")
            for s in range(3)]
    r = fit(logs, model=SteeringGreyBox.create(EPAS.replace(J_p=0.2)))
    assert r.files == ("log0", "log1", "log2")
    assert r.n_points["G33"] == 3 * f.size
    assert r.values["J_p"] == pytest.approx(EPAS.J_p, rel=0.01)


def test_bound_is_reported():
    f = np.logspace(-0.5, 1.3, 60)
    gb = SteeringGreyBox.create(EPAS).with_specs(
        J_p={"initial": 0.1, "lower": 0.05, "upper": 0.12})
    r = fit(_steering_data(EPAS, f), model=gb)
    assert "J_p" in r.at_bound
    assert any("J_p ended on its upper bound" in w for w in r.warnings)


def test_resonance_outside_band_flags_weak_parameters():
    # FFb: resonance near 47 Hz, fitted 0.2-15 Hz only
    f = np.logspace(np.log10(0.2), np.log10(15.0), 120)
    r = fit(_steering_data(FFB, f, noise=0.01), model=SteeringGreyBox.create(FFB))
    assert any("resonance at" in w and "outside" in w for w in r.warnings)
    assert "J_p" in r.weakly_identifiable


def test_typed_errors():
    f = np.logspace(-0.5, 1.3, 60)
    data = _steering_data(EPAS, f)
    gb = SteeringGreyBox.create(EPAS)
    with pytest.raises(FitError, match="frequency points"):
        fit(data, model=gb, band=(1.0, 1.2))
    with pytest.raises(FitError, match="not measured"):
        fit(data, model=gb, channels=("G13",))
    low = FitData.from_arrays(f, {c: data.response(c) for c in CH},
                              coherence={c: np.full(f.size, 0.05) for c in CH})
    with pytest.raises(FitError, match="coherence below"):
        fit(low, model=gb)
    with pytest.raises(FitError, match="model"):
        fit(data)
    with pytest.raises(ParameterError, match="weighting: expected one of .* got 'bogus'"):
        fit(data, model=gb, weighting="bogus")


def test_weightings_recover_noise_free_truth():
    f = np.logspace(-0.5, 1.3, 60)
    H = _steering_data(EPAS, f)
    data = FitData.from_arrays(f, {c: H.response(c) for c in CH},
                               coherence={c: np.full(f.size, 0.9) for c in CH},
                               variance={c: 1e-4 * np.abs(H.response(c)) ** 2 for c in CH})
    for w in ("coherence", "relative"):
        r = fit(data, model=SteeringGreyBox.create(EPAS.replace(J_s=0.05)), weighting=w)
        assert r.values["J_s"] == pytest.approx(EPAS.J_s, rel=1e-6), w
        assert math.isfinite(r.cost)
    # maximum likelihood takes its weights from the estimator's noise model, never from the
    # responses it weighs: data without one are refused, and with one the truth comes back
    with pytest.raises(FitError, match="noise model"):
        fit(data, model=SteeringGreyBox.create(EPAS), weighting="ml")
    noise = FrfNoise.independent(CH, f, np.stack([np.stack([
        np.where(i == j, 1e-4 * np.abs(data.response(c)) ** 2, 0.0) for j, c in enumerate(CH)])
        for i, _ in enumerate(CH)]), np.inf, "given")
    r = fit(data.replace(noise=noise), model=SteeringGreyBox.create(EPAS.replace(J_s=0.05)),
            weighting="ml")
    assert r.values["J_s"] == pytest.approx(EPAS.J_s, rel=1e-6)
    assert r.diagnostics.noise_model == "known"
    with pytest.warns(DeprecationWarning, match="'error' is deprecated"):
        assert FitSettings(weighting="error").weighting == "ml"


@pytest.mark.slow
def test_the_fit_is_the_same_whatever_threads_blas_is_given():
    """The shipped EPAS logs fitted together with BLAS allowed one thread and two: the same
    values, standard errors, correlations and consistency test to the bit (the fit runs its
    products on one; on two, the correlations moved by 4e-9)."""
    from pathlib import Path

    from threadpoolctl import threadpool_limits

    import sysid

    logs = sorted((Path(sysid.__file__).parents[1] / "datasets").glob("epas_*.mcap"))
    data = [sysid.estimate(sysid.load(log)) for log in logs]
    out = []
    for threads in (1, 2):
        with threadpool_limits(limits=threads, user_api="blas"):
            r = sysid.fit(data)
        out.append(json.dumps(r.summary(), sort_keys=True, default=repr))
    assert out[0] == out[1]
