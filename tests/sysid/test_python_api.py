"""The obvious Python calls a newcomer makes: they work, agree with the CLI, and fail clearly."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest

import sysid
import sysid.controllers
from sysid.controllers import ClassicalPosition, StateSpaceController, from_spec, load_controller
from sysid.controllers.controller_file import ControllerFile, write_controller
from sysid.errors import ParameterError
from sysid.estimation import estimate
from sysid.identification.pipeline import fit_logs
from sysid.system.model import INPUTS, OUTPUTS
from sysid.system.presets import EPAS, EPAS_GAINS, FFB_GAINS

ROOT = Path(__file__).resolve().parents[2]
EPAS_LOG = ROOT / "datasets" / "epas_open_loop_p11_bundled_zstd.mcap"
EPAS_LOG_2 = ROOT / "datasets" / "epas_open_loop_p11_per_topic_json_zstd.mcap"
#: Longest error message a bad spec or controller file may give, characters.
SHORT = 300


# -- the classical controller's state-space form ---------------------------------------------
def test_state_space_error_names_every_option_at_once():
    c = ClassicalPosition.from_gains(FFB_GAINS)
    with pytest.raises(ParameterError) as info:
        c.state_space()
    msg = str(info.value)
    assert "omega_filter_hz=15.0" in msg and "reference_derivatives='filtered'" in msg
    assert "derivative_inputs=True" in msg and "\n" not in msg
    # each way out the message names works in one step
    ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0,
                                 reference_derivatives="filtered").state_space()
    ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0).state_space(
        derivative_inputs=True)


def test_derivative_inputs_error_names_the_filter_with_a_value():
    with pytest.raises(ParameterError, match=r"omega_filter_hz=15\.0.*derivative_inputs=True"):
        ClassicalPosition.from_gains(FFB_GAINS).state_space(derivative_inputs=True)


def test_filtered_feedback_alone_needs_only_the_reference_option():
    c = ClassicalPosition.from_gains(EPAS_GAINS, omega_filter_hz=15.0)
    with pytest.raises(ParameterError) as info:
        c.state_space()
    msg = str(info.value)
    assert "reference_derivatives='filtered'" in msg and "derivative_inputs=True" in msg
    assert "omega_filter_hz" not in msg


# -- from_spec and the controller file -------------------------------------------------------
@pytest.fixture(scope="module")
def synth_file(tmp_path_factory) -> tuple[Path, object]:
    """A controller file as `sysid synth` writes it (its writer, on its default synthesis)."""
    from sysid.controllers.synthesis import default_hinf_synthesis

    res = default_hinf_synthesis("epas")
    path = tmp_path_factory.mktemp("synth") / "k.json"
    write_controller(path, res, system="epas")
    return path, res


@pytest.mark.slow
def test_from_spec_and_load_controller_read_what_synth_writes(synth_file):
    path, res = synth_file
    assert path.stat().st_size > 5000  # the whole file: matrices of three forms
    k = from_spec(json.loads(path.read_text()))
    assert isinstance(k, StateSpaceController) and k == res.controller
    cf = sysid.controllers.load_controller(path)
    assert cf.controller == k and cf.gamma_design == res.gamma_design
    assert from_spec(cf) == k


@pytest.mark.slow
def test_errors_on_a_broken_controller_file_are_short(synth_file, tmp_path):
    path, _ = synth_file
    doc = json.loads(path.read_text())
    bad = [
        {k: v for k, v in doc.items() if k != "continuous"},   # neither a spec nor a file
        {**doc, "type": "hinf"},
        [doc],
        {**doc, "system": doc["continuous"]["A"]},
        {**doc, "continuous": {**doc["continuous"], "B": [["x"] * 4] * 40}},
        {**doc, "order": "abc" * 1000},
    ]
    for spec in bad:
        with pytest.raises(ParameterError) as info:
            from_spec(spec)
        assert len(str(info.value)) < SHORT and "\n" not in str(info.value), str(info.value)
    for i, spec in enumerate(bad):
        p = tmp_path / f"bad{i}.json"
        p.write_text(json.dumps(spec))
        with pytest.raises(ParameterError) as info:
            load_controller(p)
        assert len(str(info.value)) < SHORT and "\n" not in str(info.value), str(info.value)
    p = tmp_path / "truncated.json"
    p.write_text(path.read_text()[:4000].replace("\n", " "))  # one 4 kB line, cut off
    with pytest.raises(ParameterError) as info:
        load_controller(p)
    assert len(str(info.value)) < SHORT


def test_a_bare_controller_file_goes_through_from_spec(tmp_path):
    r = ClassicalPosition.from_gains(EPAS_GAINS, omega_filter_hz=40.0,
                                     reference_derivatives="filtered").realization()
    k = StateSpaceController(A=r.A, B=r.B, C=r.C, D=r.D0)
    write_controller(tmp_path / "k.json", k, system="epas")
    assert from_spec(json.loads((tmp_path / "k.json").read_text())) == k
    assert from_spec(ControllerFile(k)) == k


@pytest.mark.parametrize("spec", [
    {"type": "classical", "beta0": list(range(2000)), "beta1": 1, "beta2": 1, "beta3": 0},
    {"type": "classical", "beta0": 1, "beta1": 1, "beta2": 1, "beta3": 0,
     **{f"x{i}": i for i in range(500)}},
    {"type": "classical"},
    {"type": "classical", "beta0": 1, "beta1": 1, "beta2": 1, "beta3": 0,
     "reference_derivatives": "y" * 5000},
    {"type": list(range(2000))},
    {"type": "statespace", "A": [[0.0]], "B": "x" * 5000, "C": [[1.0]], "D": [[1, 1, 1, 1]]},
    {"type": "statespace", "A": [[0.0]], "B": [[1, 1, 1, 1]], "C": [[1.0]], "D": [[1, 1, 1, 1]],
     "inputs": list(range(2000))},
    {"weights": "x" * 5000},
    "classical" * 1000,
])
def test_bad_specs_give_one_short_typed_line(spec):
    with pytest.raises(ParameterError) as info:
        from_spec(spec)
    msg = str(info.value)
    assert len(msg) < SHORT and "\n" not in msg, msg


def test_load_controller_is_a_listed_public_name():
    assert "load_controller" in sysid.controllers.__all__
    assert "load_controller" in dir(sysid.controllers)
    assert sysid.controllers.load_controller is load_controller
    assert {"fit", "estimate", "load"} <= set(dir(sysid))


# -- the model in python-control's terms -----------------------------------------------------
def test_to_frd_equals_the_array_form():
    m = sysid.SteeringModel(EPAS, J_arm=0.02)
    f = np.logspace(-1, 2, 60)
    channels = ("G23", "G33", "G43")
    frd = m.to_frd(freq_hz=f, channels=channels)
    assert isinstance(frd, control.FrequencyResponseData) and frd.name == "steering"
    assert frd.input_labels == ["M_mot"] and frd.output_labels == ["theta_p", "omega_p", "M_tb"]
    np.testing.assert_allclose(frd.omega, 2 * np.pi * f, rtol=1e-15)
    np.testing.assert_array_equal(frd.frdata[:, 0, :], m.frequency_response(f, channels))
    # rad/s in, the same values; the full model by default
    full = m.to_frd(2 * np.pi * f)
    assert full.output_labels == list(OUTPUTS) and full.input_labels == list(INPUTS)
    np.testing.assert_allclose(full.frdata, m.response_matrix(f), rtol=1e-13)
    with pytest.raises(ParameterError, match="omega_rad_s"):
        m.to_frd()
    with pytest.raises(ParameterError, match="omega_rad_s"):
        m.to_frd(f, freq_hz=f)


def test_state_space_and_frd_work_with_python_control():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = sysid.SteeringModel(EPAS)
    w = np.logspace(0, 2, 40)
    ss = m.state_space()
    assert ss.input_labels == list(INPUTS) and ss.output_labels == list(OUTPUTS)
    ref = control.frequency_response(ss, w).complex
    frd = m.to_frd(w)
    np.testing.assert_allclose(frd.frdata, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    G33 = ss["omega_p", "M_mot"]
    np.testing.assert_allclose(control.frequency_response(G33, w).complex,
                               m.frequency_response(w / (2 * np.pi), ("G33",))[0], rtol=1e-9)
    try:
        control.bode_plot(frd["omega_p", "M_mot"])
        control.bode_plot(G33, w)
    finally:
        plt.close("all")


# -- sysid.fit / sysid.estimate on recordings are the CLI's -----------------------------------
def _same_fit_data(a, b) -> None:
    assert (a.channels, a.source, a.method, a.excited_band_hz) == (
        b.channels, b.source, b.method, b.excited_band_hz)
    assert a.sampling == b.sampling and dict(a.info) == dict(b.info)
    for ch in a.channels:
        x, y = a.get(ch), b.get(ch)
        for key in ("freq_hz", "response", "coherence", "variance"):
            np.testing.assert_array_equal(getattr(x, key), getattr(y, key))


def test_load_is_the_io_loader():
    import sysid.io

    assert sysid.load is sysid.io.load


def test_estimate_defaults_are_those_of_sysid_fit():
    rec = sysid.load(EPAS_LOG)
    # what `sysid fit LOG` passes (sysid/cli/fit.py) without options
    cli = estimate(rec, system=None, i_mot=None, controller=None, closed_loop=None)
    _same_fit_data(sysid.estimate(rec), cli)


@pytest.mark.slow
def test_fit_of_a_loaded_log_is_the_cli_fit(tmp_path, capsys):
    from sysid.cli import main

    result = sysid.fit(sysid.load(EPAS_LOG))
    assert result.system == "epas" and result.method == "open_loop"
    pipeline = fit_logs([estimate(sysid.load(EPAS_LOG))])
    assert result.values == pipeline.values and result.nrmse == pipeline.nrmse
    assert main(["fit", str(EPAS_LOG), "-o", str(tmp_path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for name, value in result.values.items():
        assert doc["parameters"][name]["value"] == pytest.approx(value, rel=1e-12, abs=0)


@pytest.mark.slow
def test_fit_of_two_recordings_is_the_joint_fit():
    recs = [sysid.load(EPAS_LOG), sysid.load(EPAS_LOG_2)]
    result = sysid.fit(recs)
    assert len(result.data) == 2 and len(result.files) == 2
    pipeline = fit_logs([estimate(r) for r in recs])
    assert result.values == pipeline.values
    manifest = tomllib.loads((ROOT / "datasets" / "manifest.toml").read_text())
    truth = manifest["files"][EPAS_LOG.name]["parameters"]  # both logs: one plant
    assert truth == manifest["files"][EPAS_LOG_2.name]["parameters"]
    for name in ("J_s", "J_p", "c_tb"):
        assert result.values[name] == pytest.approx(truth[name], rel=0.02)
