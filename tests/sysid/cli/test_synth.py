"""``sysid synth``: the controller file format and the .mat export."""

from __future__ import annotations

import json

import numpy as np
import pytest


def test_synth_writes_the_file_format(default_controller):
    """``sysid synth --system epas -o k.json --mat k.mat --json`` (run once per test run:
    tests/conftest.py)."""
    import scipy.io

    from sysid.controllers.controller_file import load_controller

    out, summary = default_controller("epas")
    mat = out.with_suffix(".mat")
    doc = json.loads(out.read_text())
    assert set(doc) == {"inputs", "outputs", "system", "continuous", "discrete", "full_order",
                        "gamma_design", "gamma_achieved", "order_full", "order",
                        "reduction_error", "reduction_error_hz", "weights"}
    assert doc["order"] == 5 and doc["order_full"] == 13 and doc["weights"] == "tuned"
    assert doc["system"] == "epas"
    np.testing.assert_allclose(doc["reduction_error"], summary["reduction_error"], rtol=1e-12)
    # the file loads with the one reader, and holds what the synthesis reported
    k = load_controller(out)
    assert (k.order, k.order_full, k.system, k.h) == (5, 13, "epas", 1e-3)
    assert k.gamma_achieved == summary["gamma_achieved"]
    A = np.array(doc["continuous"]["A"])
    Ad = np.array(doc["discrete"]["A"])
    np.testing.assert_allclose(Ad, np.eye(A.shape[0]) + 1e-3 * A, rtol=0, atol=1e-15)
    np.testing.assert_allclose(doc["gamma_design"], summary["gamma_design"], rtol=1e-12)
    m = scipy.io.loadmat(str(mat))
    np.testing.assert_allclose(m["A"], A, rtol=0, atol=0)
    assert float(m["dt"].ravel()[0]) == 1e-3


def test_synth_summary_has_the_disk_margins_of_the_file(default_controller):
    """The summary's margins are those of the written controller: continuous from the
    file's controller, sampled from its ``discrete`` (Euler) matrices, checked with
    python-control alone (c2d ZOH plant, disk_margins)."""
    import control

    from sysid import analysis
    from sysid.controllers.controller_file import load_controller
    from sysid.system.model import SteeringModel
    from sysid.system.presets import EPAS

    out, summary = default_controller("epas")
    m = summary["margins"]
    assert m["h"] == 1e-3 and set(m["continuous"]) == set(m["sampled"])
    model = SteeringModel(EPAS)
    cont = analysis.margins(model, load_controller(out).controller)
    assert m["continuous"]["disk_margin"] == pytest.approx(cont.disk_margin, rel=1e-9)
    d = json.loads(out.read_text())["discrete"]
    K = control.ss(*(np.array(d[k], dtype=float)[:, 1:] if k in "BD" else np.array(d[k])
                     for k in "ABCD"), 1e-3)
    P = control.c2d(control.ss(*model.matrices())[1:4, 2], 1e-3, "zoh")
    f_pk = m["sampled"]["disk_margin_hz"]
    f = np.sort(np.concatenate([np.logspace(-3, np.log10(500.0), 3001),
                                np.linspace(0.98, 1.02, 1001) * f_pk]))
    DM, _, DPM = control.disk_margins(-(K * P), 2 * np.pi * f[f <= 500.0])
    assert m["sampled"]["disk_margin"] == pytest.approx(DM, rel=1e-6)
    assert m["sampled"]["disk_phase_margin_deg"] == pytest.approx(DPM, rel=1e-6)
    assert m["sampled"]["disk_margin"] < m["continuous"]["disk_margin"]


def test_synth_bad_weights_is_a_one_line_error(tmp_path, capsys):
    from sysid.cli import main

    code = main(["synth", "--system", "epas", "--weights", "nope", "-o", str(tmp_path / "k")])
    assert code == 2
    assert "weights" in capsys.readouterr().err


@pytest.mark.slow
def test_synth_with_classical_weights(tmp_path, capsys):
    """`--weights classical`: weights fitted to the plant's classical loop (III-B) give a
    verified 5-state controller robust over J_arm."""
    from sysid.cli import main
    from sysid.controllers.controller_file import load_controller
    from sysid.robustness import arm_inertia_sweep
    from sysid.system.presets import FFB

    out = tmp_path / "k.json"
    assert main(["synth", "--system", "ffb", "--weights", "classical", "-o", str(out),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    doc = json.loads(out.read_text())
    assert doc["weights"] == "classical" and doc["order"] == 5
    assert summary["gamma_achieved"] <= summary["gamma_design"] * (1 + 1e-3)
    assert arm_inertia_sweep(FFB, load_controller(out).controller).robustly_stable


@pytest.mark.slow
def test_synth_robust_to_fit_writes_the_robust_section(tmp_path, capsys):
    from sysid.cli import main
    from sysid.controllers.controller_file import load_controller
    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import FFB

    pf = tmp_path / "ffb.toml"
    write_parameter_file(pf, ParameterFile("ffb", FFB, stderr={"c_tb": 0.05 * FFB.c_tb,
                                                              "J_s": 0.02 * FFB.J_s}))
    out = tmp_path / "k.json"
    assert main(["synth", "--params", str(pf), "--robust-to-fit", "--directions", "1",
                 "--rounds", "0", "--verify", "40", "-o", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    robust = doc["robust"]
    assert robust["design_plants"] == 3 and robust["sigma"] == 2.0
    assert robust["verified_samples"] == 40
    assert 0 <= robust["nominal_design_stable"] <= 40
    cf = load_controller(out)
    assert dict(cf.robust) == robust and cf.system == "ffb"
    assert cf.gamma_achieved == pytest.approx(robust["gamma_design_plants"], rel=1e-12)


@pytest.mark.parametrize("argv, reason", [
    (["--system", "ffb", "--robust-to-fit"], "give --params"),
    (["--params", "PRESET", "--robust-to-fit"], "no [stderr]"),
    (["--params", "PRESET", "--robust-to-fit", "--sigma", "-1"], "--sigma"),
])
def test_synth_robust_bad_arguments(argv, reason, tmp_path, capsys):
    from sysid.cli import main
    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import EPAS

    pf = tmp_path / "p.toml"
    write_parameter_file(pf, ParameterFile("epas", EPAS))
    argv = [str(pf) if a == "PRESET" else a for a in argv]
    assert main(["synth", *argv, "-o", str(tmp_path / "k.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and reason in err[0]
    assert not (tmp_path / "k.json").exists()
