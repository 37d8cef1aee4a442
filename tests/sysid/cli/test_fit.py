"""``sysid fit``: the shipped example logs, the --json keys, --per-file, bad input -> exit 2."""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sysid.cli import main
from sysid.io.paramfile import read_parameter_file
from sysid.system.parameters import SteeringParameters

ROOT = Path(__file__).resolve().parents[3]
DATASETS = sorted((ROOT / "datasets").glob("*.mcap"))
assert DATASETS, "datasets/*.mcap are shipped with the project"


def _run(capsys, *argv):
    code = main(["fit", *map(str, argv)])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.slow
def test_shipped_logs_json_keys_and_files(tmp_path, capsys):
    """The main job on every shipped log (its time: benchmarks/, not a unit test)."""
    code, out, _ = _run(capsys, *DATASETS, "-o", tmp_path, "--json")
    assert code == 0
    doc = json.loads(out)
    fits = doc["fits"] if "fits" in doc else [doc]
    assert {f["system"] for f in fits} == {"epas", "ffb"}
    for f in fits:
        assert set(f) >= {"system", "parameters", "rmse", "nrmse", "band_hz", "files"}
        assert list(f["parameters"]) == list(SteeringParameters.names())
        for name, p in f["parameters"].items():
            assert set(p) == {"value", "stderr", "unit", "fixed"}
            assert p["fixed"] == (name == "i_mot")
            assert p["value"] > 0 and (p["stderr"] is None or p["stderr"] >= 0)
        assert set(f["rmse"]) == {"G23", "G33", "G43"}
        assert f["ok"] is True and f["reasons"] == []  # the shipped example logs pass
        assert "local searches reached the best cost" in f["starts"]["sentence"]
        if "direct_closed_loop" in f:
            assert f["direct_closed_loop"]["ok"] is True
        assert f["band_hz"][0] < f["band_hz"][1]
        pf = read_parameter_file(tmp_path / f["system"] / "parameters.toml")
        assert pf.system == f["system"]
        assert pf.ok is True and pf.reasons == ()
        assert math.isclose(pf.parameters.J_s, f["parameters"]["J_s"]["value"], rel_tol=1e-12)
        assert (tmp_path / f["system"] / "fit.png").stat().st_size > 10_000


@pytest.mark.parametrize("system, names", [("epas", ("J_s", "J_p", "c_tb")),
                                           ("ffb", ("J_s", "c_tb"))])
@pytest.mark.slow
def test_per_file_recovers_each_truth_and_reports_spread(tmp_path, capsys, system, names):
    logs = [p for p in DATASETS if p.name.startswith(system)]
    code, out, _ = _run(capsys, *logs, "-o", tmp_path, "--json", "--per-file")
    assert code == 0
    doc = json.loads(out)
    assert len(doc["fits"]) == len(logs)
    assert set(doc["spread"]) == set(SteeringParameters.names())
    for f in doc["fits"]:
        assert f["ok"] is True, f["reasons"]
        truth = read_parameter_file(Path(f["files"][0]).with_suffix(".truth.toml")).parameters
        for n in names:
            assert f["parameters"][n]["value"] == pytest.approx(getattr(truth, n), rel=0.05)


@pytest.mark.slow
def test_table_output(tmp_path, capsys):
    ffb = [p for p in DATASETS if p.name.startswith("ffb")][:1]
    code, out, _ = _run(capsys, *ffb, "-o", tmp_path, "--band", "1,9")
    assert code == 0
    assert "indirect" in out and "direct closed-loop fit" in out and "RMSE" in out
    assert (tmp_path / "ffb" / "fit_closed_loop.png").is_file()  # DIR/<system>/ for one system too
    assert (tmp_path / "ffb" / "parameters.toml").is_file()


@pytest.mark.slow
def test_gains_file_gives_the_same_fit_as_the_logged_controller(tmp_path, capsys):
    ffb = [p for p in DATASETS if p.name.startswith("ffb_closed_loop_p23")] or \
        [p for p in DATASETS if p.name.startswith("ffb")]
    gains = tmp_path / "gains.toml"
    gains.write_text("beta0 = 15.0\nbeta1 = 5.0\nbeta2 = 0.325\nbeta3 = 0.00035\n"
                     "omega_filter_hz = 15.0\n")
    runs = []
    for extra in ([], ["--closed-loop", "--gains", gains], ["--gains", "ffb"]):
        code, out, _ = _run(capsys, ffb[0], "-o", tmp_path / str(len(runs)), "--json", *extra)
        assert code == 0
        runs.append(json.loads(out))
    for other in runs[1:]:
        for n in SteeringParameters.names():
            assert other["parameters"][n]["value"] == pytest.approx(
                runs[0]["parameters"][n]["value"], rel=1e-9)
    assert runs[0]["method"] == "indirect" and "direct_closed_loop" in runs[0]


def _csv(path, columns, n=20_000, fs=1000.0):
    t = np.arange(n) / fs
    u = 0.4 * np.sin(2 * np.pi * (0.5 + 2.0 * t / t[-1]) * t)
    data = {"time": t}
    for c in columns:
        data[c] = u if c in ("M_mot", "theta_p_ref") else 0.1 * u
    pd.DataFrame(data).to_csv(path, index=False)
    return path


def test_missing_signals_exit_2(tmp_path, capsys):
    log = _csv(tmp_path / "bad.csv", ["M_mot", "M_d"])
    code, _, err = _run(capsys, log, "--system", "epas", "-o", tmp_path / "o")
    assert code == 2 and "missing" in err


def test_closed_loop_without_controller_exit_2(tmp_path, capsys):
    log = _csv(tmp_path / "cl.csv", ["theta_p_ref", "M_mot", "theta_p", "omega_p", "M_tb"])
    code, _, err = _run(capsys, log, "--system", "ffb", "--closed-loop", "-o", tmp_path / "o")
    assert code == 2 and "controller" in err


def test_bad_options_exit_2(tmp_path, capsys):
    log = _csv(tmp_path / "x.csv", ["M_mot", "theta_p"])
    assert _run(capsys, log, "--band", "5,1", "-o", tmp_path / "o")[0] == 2
    assert _run(capsys, log, "--channels", "G99", "-o", tmp_path / "o")[0] == 2
    assert _run(capsys, tmp_path / "nope.mcap", "-o", tmp_path / "o")[0] == 2


EPAS_LOG = ROOT / "datasets" / "epas_open_loop_p11_bundled_zstd.mcap"


def test_band_outside_the_excited_band_exit_2_one_line(tmp_path, capsys):
    out_dir = tmp_path / "o"
    code, out, err = _run(capsys, EPAS_LOG, "--band", "50,100", "-o", out_dir)
    assert code == 2 and out == ""
    assert err.count("\n") == 1
    assert err.startswith("sysid fit: error: --band 50–100 Hz lies outside the excited band 0.1")
    assert "Hz of epas_open_loop_p11_bundled_zstd.mcap; pass --force to fit anyway" in err
    assert not out_dir.exists()  # nothing written


def test_system_contradicting_the_log_exit_2_one_line(tmp_path, capsys):
    out_dir = tmp_path / "o"
    code, out, err = _run(capsys, EPAS_LOG, "--system", "ffb", "-o", out_dir)
    assert code == 2 and out == ""
    assert err == ("sysid fit: error: --system ffb contradicts the system 'epas' recorded in "
                   "epas_open_loop_p11_bundled_zstd.mcap\n")
    assert not out_dir.exists()


def test_system_without_metadata_is_no_contradiction(tmp_path, capsys):
    log = _csv(tmp_path / "bad.csv", ["M_mot", "M_d"])  # a CSV carries no system
    code, _, err = _run(capsys, log, "--system", "ffb", "-o", tmp_path / "o")
    assert code == 2 and "contradicts" not in err and "missing" in err


@pytest.mark.slow
def test_forced_band_is_written_not_ok(tmp_path, capsys):
    code, out, err = _run(capsys, EPAS_LOG, "--system", "epas", "--band", "50,100", "--force",
                          "-o", tmp_path)
    assert code == 0
    lines = out.splitlines()
    assert lines[2] == "NOT A RESULT — the fit failed its checks:"  # after heading and rule
    assert lines[3].startswith("  ! the fit band 50–100 Hz lies outside the excited band")
    assert "NOT A RESULT" in err and "written with ok = false" in err
    pf = read_parameter_file(tmp_path / "epas" / "parameters.toml")
    assert pf.ok is False
    assert pf.reasons[0].startswith("the fit band 50–100 Hz lies outside the excited band")
    assert any("NRMSE" in r for r in pf.reasons)
    assert any("relative standard error" in r for r in pf.reasons)
    assert (tmp_path / "epas" / "fit.png").is_file()


@pytest.mark.slow
def test_forced_band_json_verdict(tmp_path, capsys):
    code, out, _ = _run(capsys, EPAS_LOG, "--band", "50,100", "--force", "-o", tmp_path, "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["ok"] is False
    assert doc["reasons"][0].startswith("the fit band 50–100 Hz lies outside the excited band")
    assert read_parameter_file(tmp_path / "epas" / "parameters.toml").reasons == tuple(
        doc["reasons"])


def test_band_inside_the_tolerance_passes_the_gate(tmp_path, capsys):
    ffb = [p for p in DATASETS if p.name.startswith("ffb")][:1]
    # the local polynomial estimate resolves 0.64-9.55 Hz of this log's closed loop
    code, out, _ = _run(capsys, *ffb, "--band", "0.6,9.7", "-o", tmp_path, "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["band_hz"][1] <= 9.7 and doc["ok"] is True, doc["reasons"]


@pytest.mark.slow
def test_weighting_ml_is_the_efficient_fit(tmp_path, capsys):
    """--weighting ml: the values hold the truth within their (smaller) error bars."""
    runs = {}
    for w in ("nrmse", "ml"):
        code, out, _ = _run(capsys, EPAS_LOG, "--weighting", w, "-o", tmp_path / w, "--json")
        assert code == 0
        runs[w] = json.loads(out)
    truth = read_parameter_file(EPAS_LOG.with_suffix(".truth.toml")).parameters
    for n in ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p"):
        ml = runs["ml"]["parameters"][n]
        assert abs(ml["value"] - getattr(truth, n)) <= 4.0 * ml["stderr"], n
        assert ml["stderr"] <= runs["nrmse"]["parameters"][n]["stderr"], n
