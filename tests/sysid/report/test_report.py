"""What the report computes: its controllers, the content, the H∞ design from a file."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from sysid import analysis, report
from sysid.controllers import ClassicalPosition, StaticTorqueFeedback
from sysid.controllers.controller_file import load_controller
from sysid.controllers.weights import paper_weights
from sysid.io.paramfile import ParameterFile
from sysid.robustness import arm_inertia_sweep
from sysid.system.loops import close_loop
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, EPAS_GAINS, FFB, FFB_GAINS


def test_report_controllers_use_table_ii_for_epas():
    ctrls, choice = report.report_controllers("epas", EPAS)
    assert choice.source == "Table II" and choice.value == EPAS_GAINS["alpha1p"]
    assert list(ctrls) == ["classical", "torque_feedback", "torque_feedback_pos"]
    assert ctrls["torque_feedback_pos"].alpha1p == report.EPAS_POSITIVE_ALPHA1P
    ctrls, choice = report.report_controllers("ffb", FFB, alpha1p_negative=-0.1)
    assert choice.source == "given" and ctrls["torque_feedback"].alpha1p == -0.1
    assert ctrls["torque_feedback_pos"].alpha1p == FFB_GAINS["alpha1p"]
    with pytest.raises(Exception, match="expected < 0"):
        report.report_controllers("ffb", FFB, alpha1p_negative=0.1)


def test_report_key_of_a_logged_controller():
    assert report.report_key(ClassicalPosition.from_gains(FFB_GAINS)) == "classical"
    assert report.report_key(StaticTorqueFeedback.from_gains(EPAS_GAINS)) == "torque_feedback"
    assert report.report_key(StaticTorqueFeedback.from_gains(FFB_GAINS)) == \
        "torque_feedback_pos"


def test_compute_report_content(epas_data):
    d = epas_data
    assert d.params.J_s == 0.035
    ctrl = d.controllers["classical"]
    m = SteeringModel(d.params)
    np.testing.assert_allclose(d.tracking["classical"],
                               analysis.tracking_response(m, ctrl, d.freq_hz), rtol=1e-12)
    assert set(d.closed_loop["torque_feedback"]) == {"omega_s", "e", "M_tb"}
    # targets = inverse Table IV weights (no H∞ design given)
    w = paper_weights("epas")
    np.testing.assert_allclose(d.targets["e"], 1.0 / w.response("W_z1", d.freq_hz))
    assert d.locus_controller == "classical"
    assert d.locus.eigenvalues.shape[0] == d.locus.J_arm.size
    assert {r["J_arm"] for r in d.cutoff_table} == {0.0, 0.057}
    assert set(d.steps) == {0.0, 0.057}
    assert any("No H-infinity" in n for n in d.notes)
    s = d.summary()
    json.dumps(s, allow_nan=True)
    assert s["alpha1p_negative"]["value"] == EPAS_GAINS["alpha1p"]


def test_content_is_read_only(epas_data):
    with pytest.raises(TypeError):
        epas_data.labels["classical"] = "x"
    with pytest.raises(ValueError):
        epas_data.tracking["classical"][0] = 0.0
    with pytest.raises(TypeError):
        epas_data.cutoff_table[0]["stable"] = False


def test_root_locus_is_the_robustness_sweep_for_proper_controllers():
    proper = ClassicalPosition.from_gains(EPAS_GAINS, omega_filter_hz=40.0,
                                          reference_derivatives="filtered")
    r = proper.realization()
    J = (0.0, 0.1, 1.0, math.inf)
    loc = report.root_locus(EPAS, proper, J)
    ref = arm_inertia_sweep(EPAS, (r.A, r.B, r.C, r.D0), J_arm=np.array(J[:3]))
    np.testing.assert_array_equal(loc.eigenvalues, ref.eigenvalues)
    assert loc.stable_up_to == ref.stable_up_to and np.isinf(loc.J_arm[-1])


def test_root_locus_of_the_ideal_pid_has_the_exact_loops_poles():
    """The ideal PID is improper; on every finite grid point its A'_cl(p) has the poles of
    close_loop on SteeringModel(params, J_arm), and the limit p = 0 is appended."""
    c = ClassicalPosition.from_gains(EPAS_GAINS)
    J = (0.0, 1.0, 3.0, 5.0, 10.0, math.inf)
    loc = report.root_locus(EPAS, c, J)
    np.testing.assert_array_equal(loc.J_arm, J)
    loops = [close_loop(SteeringModel(EPAS, J_arm=j), c) for j in J[:-1]]
    for eig, cl in zip(loc.eigenvalues[:-1], loops, strict=True):
        np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(cl.poles()),
                                   rtol=1e-9, atol=1e-9)
    stable = [cl.is_stable() for cl in loops]
    assert stable == [True, True, True, False, False]  # EPAS: stable up to ~3.9 kg·m²
    assert loc.stable_up_to == 3.0 and list(loc.max_real[:-1] < 0) == stable


def test_hinf_from_a_controller_file(controller_file, fast_options):
    path, c = controller_file
    h = load_controller(path)
    assert (h.gamma_design, h.gamma_achieved, h.order, h.order_full) == (2.5, 2.4, 2, 4)
    assert h.design_weights("epas").name == "paper"
    m = SteeringModel(EPAS)
    f = np.array([0.5, 5.0])
    np.testing.assert_allclose(analysis.tracking_response(m, h.controller, f),
                               analysis.tracking_response(m, c, f), rtol=1e-10)
    d = report.compute_report(ParameterFile("epas", EPAS), hinf=h, options=fast_options)
    assert "hinf" in d.controllers and d.locus_controller == "hinf"
    assert d.labels["hinf"] == report.HINF_LABEL
    assert np.isinf(d.locus.J_arm[-1])  # proper controller: the limit J_arm -> inf is in
    s = d.summary()["hinf"]
    assert (s["reduction_error"], s["reduction_error_hz"], s["source"]) == (
        0.04, 9.8, "controller.json")


def test_margins_are_the_analysis_margins_continuous_and_sampled(controller_file, fast_options):
    """The margins table's content: analysis.margins of each loop at J_arm = 0, the disk
    margin included; the 1 kHz sampled loop only for a controller with a discrete form
    (the file's filtered PID as "hinf"), never for the ideal PID."""
    path, c = controller_file
    d = report.compute_report(ParameterFile("epas", EPAS), hinf=load_controller(path),
                              options=fast_options)
    m = SteeringModel(EPAS)
    for k, ctrl in d.controllers.items():
        want = analysis.margins(m, ctrl)
        got = d.margins[k]
        assert got.phase_margin_deg == pytest.approx(want.phase_margin_deg, rel=1e-12)
        assert got.disk_margin == pytest.approx(want.disk_margin, rel=1e-12)
        assert got.disk_phase_margin_deg == pytest.approx(want.disk_phase_margin_deg, rel=1e-12)
    assert set(d.sampled_margins) == {"hinf"}
    rig = analysis.margins(m, c, dt=1e-3)
    assert d.sampled_margins["hinf"].disk_margin == pytest.approx(rig.disk_margin, rel=1e-9)
    s = d.summary()
    assert s["sampled_margins"]["hinf"]["disk_margin"] == d.sampled_margins["hinf"].disk_margin
    assert set(s["margins"]) == set(d.controllers)
    json.dumps(s["margins"], allow_nan=False)


def test_input_date_is_from_the_inputs(tmp_path, monkeypatch):
    f = tmp_path / "a.toml"
    f.write_text("x")
    os.utime(f, (0, 86400 * 365))
    monkeypatch.delenv("SOURCE_DATE_EPOCH", raising=False)
    assert report.input_date([str(f)]) == "1971-01-01 00:00 UTC"
    assert report.input_date([str(tmp_path / "missing")]) == "not recorded"
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "0")
    assert report.input_date([str(f)]) == "1970-01-01 00:00 UTC"
