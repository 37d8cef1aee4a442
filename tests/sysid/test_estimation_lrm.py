"""The local rational estimator as an explicit choice of the estimation stage and the CLI."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.signal

import frf
import sysid
from sysid.cli import main
from sysid.errors import ParameterError
from sysid.estimation import estimate_frf
from sysid.recording import Recording, RecordingMetadata

ROOT = Path(__file__).resolve().parents[2]
FS = 1000.0


def _resonance(f0=11.0, zeta=0.03):
    w0 = 2 * np.pi * f0
    b, a, _ = scipy.signal.cont2discrete(([w0**2], [1.0, 2 * zeta * w0, w0**2]), 1 / FS,
                                         method="zoh")
    return np.ravel(b), np.ravel(a)


def _stopped_sweep_log(seconds=40.0):
    """M_mot a log sweep 0.3 -> 20 Hz stopped at 93 % (15 Hz), M_tb a light resonance."""
    t = np.arange(0.0, 0.93 * seconds, 1 / FS)
    k = np.log(20.0 / 0.3) / seconds
    u = 0.4 * np.sin(2 * np.pi * 0.3 * (np.exp(k * t) - 1) / k)
    b, a = _resonance()
    columns = {"M_mot": u, "M_tb": scipy.signal.lfilter(b, a, u)}
    md = RecordingMetadata(source="test", format="csv", time_source="fs", start_time_ns=0,
                           fs_hz=FS)
    return Recording(pd.DataFrame(columns, index=np.arange(u.size) / FS), md), b, a


def test_estimate_frf_lrm_is_a_choice_and_resolves_the_resonance():
    rec, b, a = _stopped_sweep_log()
    h = estimate_frf(rec, estimator="lrm")
    lpm = estimate_frf(rec)  # the default stays the local polynomial estimate
    assert lpm.estimator == "lpm" and h.estimator == "lrm"
    assert tuple(h.settings["orders"]) == (2, 2, 2) and h.settings["denominator"] == "common"
    # q = 25 − 3 − 2 − 3 per window, pooled over 5 windows
    assert float(np.median(h.dof[h.excited])) == pytest.approx(85.0)
    ok = h.excited & np.isfinite(h.response_variance[0, 0])
    g = scipy.signal.freqz(b, a, worN=h.freq_hz, fs=FS)[1]
    err = np.abs(h.response[0, 0] / g - 1)
    err_lpm = np.abs(lpm.response[0, 0] / g - 1)
    near = ok & (np.abs(h.freq_hz - 11.0) < 0.5)
    assert near.sum() > 10
    assert err[ok].max() < 1e-4
    assert err[near].max() < 1e-2 * err_lpm[near].max()
    with pytest.raises(ParameterError, match="'lrm' is on the DFT's linear grid"):
        estimate_frf(rec, estimator="lrm", points_per_decade=20)


def test_sysid_estimate_lrm_recovers_the_shipped_logs_parameters():
    """The 60-s EPAS log of the datasets (rack load logged: one denominator per output),
    fitted: each parameter within 3e-4 of the simulation's true value."""
    log = ROOT / "datasets" / "epas_open_loop_p11_per_topic_json_zstd.mcap"
    manifest = tomllib.loads((ROOT / "datasets" / "manifest.toml").read_text())
    truth = manifest["files"][log.name]["parameters"]
    data = sysid.estimate(sysid.load(log), estimator="lrm")
    assert data.info["frf"]["denominator"] == "output" and data.noise is None
    assert data.info["frf"]["estimator"] == "lrm" and data.info["frf"]["dof_local"] == 17
    assert tuple(data.info["frf"]["orders"]) == (2, 2, 2)
    result = sysid.fit(data)
    values = result.summary()["parameters"]
    for name in ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p"):
        assert values[name]["value"] == pytest.approx(truth[name], rel=3e-4), name


def test_sysid_frf_cli_takes_lrm(tmp_path, capsys):
    rec, b, a = _stopped_sweep_log(20.0)
    path = tmp_path / "sweep.csv"
    pd.DataFrame({"time": rec.signals.index.to_numpy(), **rec.signals}).to_csv(path,
                                                                              index=False)
    assert main(["frf", str(path), "--estimator", "lrm", "-o", str(tmp_path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)["logs"][0]
    h = frf.load(info["file"])
    assert h.estimator == "lrm" and h.dof is not None and h.output_covariance is not None


def test_sysid_estimate_lrm_on_a_closed_loop_log_takes_the_indirect_route():
    """The shipped FFB closed-loop log: the responses from θp,ref by the local rational
    method, the controller taken out; each parameter within 3 % of the true value (the
    local polynomial estimate's errors on this log reach 0.5 %, the rational one's 1.8 %
    on k_tb, 2 of its standard errors)."""
    log = ROOT / "datasets" / "ffb_closed_loop_p23_bundled_zstd.mcap"
    truth = tomllib.loads((ROOT / "datasets" / "manifest.toml").read_text()
                          )["files"][log.name]["parameters"]
    data = sysid.estimate(sysid.load(log), estimator="lrm")
    assert data.method == "indirect" and data.info["frf"]["estimator"] == "lrm"
    assert data.info["frf"]["denominator"] == "common"  # no rack torque among the outputs
    values = sysid.fit(data).summary()["parameters"]
    for name in ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p"):
        assert values[name]["value"] == pytest.approx(truth[name], rel=3e-2), name
