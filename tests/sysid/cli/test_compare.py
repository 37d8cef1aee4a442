"""``sysid compare``: JSON keys, table, bad arguments."""

import json
import subprocess
import sys

import pytest

from sysid.cli import main

KEYS = {"controller", "J_arm", "cutoff_hz", "peak_db", "phase_margin_deg", "gain_margin_db"}


def test_json_output(capsys):
    assert main(["compare", "--system", "ffb", "--arm-inertia", "0,0.5", "--json",
                 "--no-hinf"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["system"] == "ffb"
    assert {r["controller"] for r in doc["results"]} >= {
        "classical", "static_torque_feedback", "torque_pi"}
    for r in doc["results"]:
        assert KEYS <= set(r)
    unstable = [r for r in doc["results"] if r["controller"] == "classical" and r["J_arm"] == 0.5]
    assert unstable and all(r["cutoff_hz"] is None for r in unstable)  # NaN written as null
    epas_like = [r for r in doc["results"] if r["J_arm"] == 0.0 and r["variant"] == "ideal"]
    assert all(isinstance(r["cutoff_hz"], float) for r in epas_like)


DISK_KEYS = {"disk_margin", "disk_gain_margin_low_db", "disk_gain_margin_high_db",
             "disk_phase_margin_deg", "disk_margin_hz", "disk_skew", "sampled_phase_margin_deg",
             "sampled_gain_margin_db", "sampled_disk_margin", "sampled_disk_phase_margin_deg",
             "sampled_disk_gain_margin_low_db", "sampled_disk_gain_margin_high_db",
             "sampled_disk_margin_hz"}


def test_json_disk_margins(capsys):
    """The disk margins of each row are those of analysis.margins on the row's loop
    (continuous, and the 1 kHz sampled one where the controller has a discrete form); the
    ideal PID's d/dt ωp has none, so its sampled fields are null; --skew reaches them."""
    from sysid import analysis
    from sysid.controllers import TorquePI
    from sysid.system.model import SteeringModel
    from sysid.system.presets import FFB, FFB_GAINS

    assert main(["compare", "--system", "ffb", "--arm-inertia", "0.03", "--json", "--no-hinf",
                 "--skew", "0.25"]) == 0
    rows = {r["controller"]: r for r in json.loads(capsys.readouterr().out)["results"]
            if r["variant"] == "ideal"}
    for r in rows.values():
        assert DISK_KEYS <= set(r) and r["disk_skew"] == 0.25
    assert rows["classical"]["sampled_disk_margin"] is None
    model = SteeringModel(FFB, J_arm=0.03)
    pi = TorquePI.from_gains(FFB_GAINS)
    cont, rig = (analysis.margins(model, pi, dt=dt, skew=0.25) for dt in (None, 1e-3))
    assert rows["torque_pi"]["disk_margin"] == pytest.approx(cont.disk_margin, rel=1e-12)
    assert rows["torque_pi"]["sampled_disk_margin"] == pytest.approx(rig.disk_margin, rel=1e-12)
    assert rows["torque_pi"]["sampled_disk_phase_margin_deg"] == pytest.approx(
        rig.disk_phase_margin_deg, rel=1e-12)
    assert 0 < rig.disk_margin < cont.disk_margin      # sampling at 1 kHz costs margin


def test_table_output(capsys, tmp_path):
    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import EPAS

    path = tmp_path / "p.toml"
    write_parameter_file(path, ParameterFile("epas", EPAS.replace(J_s=0.04)))
    assert main(["compare", "--params", str(path), "--arm-inertia", "0", "--no-hinf"]) == 0
    out = capsys.readouterr().out
    assert "system: epas" in out and "static torque feedback" in out
    head = next(line for line in out.splitlines() if line.startswith("controller"))
    assert "DM" in head and "DGM" in head and "DM 1kHz" in head
    pi = next(line for line in out.splitlines() if line.startswith("torque PI"))
    assert "/+" in pi    # the disk's gain interval, low/+high dB


@pytest.mark.parametrize("argv,reason", [
    (["compare"], "--system"),
    (["compare", "--system", "epas", "--arm-inertia", "x"], "--arm-inertia"),
    (["compare", "--system", "epas", "--arm-inertia", "-1"], "--arm-inertia"),
    (["compare", "--params", "/nonexistent.toml"], "not found"),
])
def test_bad_arguments_exit_nonzero_with_one_line(argv, reason, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors: usage and the reason
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert reason in err
    assert len(err.strip().splitlines()) <= 3  # usage + one reason at most


def test_system_contradicting_params_file(tmp_path, capsys):
    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import FFB

    path = tmp_path / "p.toml"
    write_parameter_file(path, ParameterFile("ffb", FFB))
    assert main(["compare", "--system", "epas", "--params", str(path)]) == 2
    assert "contradicts" in capsys.readouterr().err


@pytest.mark.slow  # the FFb synthesis
def test_synth_takes_the_system_from_the_parameter_file(tmp_path, capsys):
    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import FFB

    path = tmp_path / "p.toml"
    write_parameter_file(path, ParameterFile("ffb", FFB))
    out = tmp_path / "k.json"
    assert main(["synth", "--params", str(path), "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["inputs"] == ["theta_p_ref", "theta_p", "omega_p", "M_tb"] and doc["order"] == 5
    assert doc["system"] == "ffb"


def test_synth_without_system_or_parameter_file(tmp_path, capsys):
    assert main(["synth", "-o", str(tmp_path / "k.json")]) == 2
    assert "--system" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def _fit_file(tmp_path, rel=0.01):
    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import FFB

    se = {n: rel * getattr(FFB, n) for n in ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")}
    path = tmp_path / "ffb.toml"
    write_parameter_file(path, ParameterFile("ffb", FFB, stderr=se))
    return path


@pytest.mark.slow
def test_samples_json_and_plot(tmp_path, capsys):
    path = _fit_file(tmp_path)
    png = tmp_path / "bands.png"
    assert main(["compare", "--params", str(path), "--no-hinf", "--samples", "40",
                 "--seed", "4", "--arm-inertia", "0,0.057", "--workers", "1",
                 "--plot", str(png), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    sampled = doc["sampled"]
    assert sampled["samples"] == 40 and sampled["seed"] == 4
    assert sampled["distribution"]["relative_std"]["J_s"] == pytest.approx(0.01, rel=1e-9)
    rows = sampled["summary"]
    assert {r["J_arm"] for r in rows} == {0.0, 0.057}
    nominal = {(r["controller"], r["J_arm"]): r for r in doc["results"]
               if r["variant"] == "ideal"}
    for r in rows:
        assert 0.0 <= r["p_unstable"] <= 1.0
        nom = nominal.get((r["controller"], r["J_arm"]))
        if nom is not None and nom["cutoff_hz"] is not None:
            assert r["cutoff_hz_nominal"] == pytest.approx(nom["cutoff_hz"], rel=1e-9)
            # 1 % parameter spread: the cut-off moves by about that much, not more than 10 %
            assert r["cutoff_hz_q05"] <= r["cutoff_hz_median"] <= r["cutoff_hz_q95"]
            assert r["cutoff_hz_q95"] < 1.1 * nom["cutoff_hz"]
        if nom is not None:   # the batched disk margin of the nominal plant is compare's
            assert r["disk_margin_nominal"] == pytest.approx(nom["disk_margin"], rel=1e-9)
            assert r["disk_margin_q05"] <= r["disk_margin_median"] <= r["disk_margin_q95"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("argv, reason", [
    (["--samples", "10", "--system", "ffb"], "--params FILE"),
    (["--system", "ffb", "--plot", "x.png"], "only with --samples"),
    (["--system", "ffb", "--samples", "-3"], "N >= 0"),
])
def test_sampling_arguments_checked(argv, reason, capsys):
    assert main(["compare", "--no-hinf", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and reason in err[0]


def test_samples_from_a_preset_file_without_stderr_is_one_line(tmp_path, capsys):
    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import EPAS

    path = tmp_path / "p.toml"
    write_parameter_file(path, ParameterFile("epas", EPAS))
    assert main(["compare", "--params", str(path), "--no-hinf", "--samples", "5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no [stderr]" in err[0]


def test_samples_from_per_log_fits(tmp_path, capsys):
    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import EPAS

    files = []
    for k, js in enumerate((0.033, 0.035, 0.036)):
        path = tmp_path / f"log{k}.toml"
        write_parameter_file(path, ParameterFile("epas", EPAS.replace(J_s=js),
                                                 stderr={"J_s": 0.01 * js}))
        files.append(str(path))
    assert main(["compare", "--fits", *files, "--no-hinf", "--samples", "30",
                 "--arm-inertia", "0", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    dist = doc["sampled"]["distribution"]
    assert dist["source"] == "spread of 3 per-log fits" and dist["uncertain"] == ["J_s"]
    centre = (0.033 * 0.035 * 0.036) ** (1 / 3)
    assert dist["nominal"]["J_s"] == pytest.approx(centre)
    # the nominal table is of that centre too (not of the preset)
    (nom,) = [r for r in doc["results"] if r["controller"] == "classical"
              and r["variant"] == "ideal"]
    (smp,) = [r for r in doc["sampled"]["summary"] if r["controller"] == "classical"]
    assert smp["cutoff_hz_nominal"] == pytest.approx(nom["cutoff_hz"], rel=1e-9)


@pytest.mark.slow
def test_samples_on_a_dask_scheduler_equal_this_process(tmp_path):
    """In a child process: a Dask client leaves threads behind, and later tests of this
    process (the MCAP loader's fork split) need it single-threaded."""
    pytest.importorskip("distributed")
    path = _fit_file(tmp_path, rel=0.03)
    script = f"""
import contextlib, io, json, distributed
from sysid.cli import main
argv = ["compare", "--params", {str(path)!r}, "--no-hinf", "--samples", "24", "--seed", "2",
        "--arm-inertia", "0,0.1", "--json"]
def run(extra):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main([*argv, *extra]) == 0
    return json.loads(out.getvalue())["sampled"]["summary"]
if __name__ == "__main__":
    here = run(["--workers", "1"])
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
        there = run(["--scheduler", cluster.scheduler_address])
    print(json.dumps({{"equal": there == here, "rows": len(here)}}))
"""
    (tmp_path / "run.py").write_text(script)
    proc = subprocess.run([sys.executable, str(tmp_path / "run.py")], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    assert doc == {"equal": True, "rows": 8}
