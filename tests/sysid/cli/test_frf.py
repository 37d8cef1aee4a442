"""``sysid frf``: the verb against sysid.load (skipped while sysid.load is missing)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal

import frf
from sysid.cli import main

FS = 1000.0


def _plant():
    wn, zeta = 2 * np.pi * 6.0, 0.3
    return scipy.signal.bilinear([wn**2], [1.0, 2 * zeta * wn, wn**2], FS)


def _write_csv(path, columns):
    import pandas as pd

    n = len(next(iter(columns.values())))
    pd.DataFrame({"time": np.arange(n) / FS, **columns}).to_csv(path, index=False)


@pytest.fixture(scope="module")
def open_loop_csv(tmp_path_factory):
    t = np.arange(0.0, 60.0, 1.0 / FS)
    u = 0.4 * scipy.signal.chirp(t, 0.2, 60.0, 20.0, method="logarithmic", phi=-90)
    b, a = _plant()
    rng = np.random.default_rng(0)
    theta = scipy.signal.lfilter(b, a, u) + 1e-4 * rng.standard_normal(t.size)
    m_tb = 2.0 * u + 1e-3 * rng.standard_normal(t.size)
    path = tmp_path_factory.mktemp("logs") / "sweep.csv"
    _write_csv(path, {"M_mot": u, "theta_p": theta, "M_tb": m_tb})
    return path


def test_open_loop_log_json_and_file(open_loop_csv, tmp_path, capsys):
    rc = main(["frf", str(open_loop_csv), "-o", str(tmp_path), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    info = out["logs"][0]
    assert info["method"] == "direct" and info["excitation"] == "M_mot"
    np.testing.assert_allclose(info["band_hz"], [0.2, 20.0], rtol=0.05)
    h = frf.load(info["file"])
    assert h.output_names == ("theta_p", "M_tb") and h.input_names == ("M_mot",)
    assert h.units["M_mot"] == "Nm" and h.units["theta_p"] == "rad"
    inside = h.select(0.3, 18.0)
    b, a = _plant()
    g = scipy.signal.freqz(b, a, worN=inside.freq_hz, fs=FS)[1]
    np.testing.assert_allclose(inside.response[0, 0], g, rtol=0.02)
    np.testing.assert_allclose(inside.response[1, 0], 2.0, rtol=0.01)
    assert h.excited is not None and inside.excited.all()
    assert info["frf"]["median_coherence"][0][0] > 0.99


def test_welch_on_linear_grid_and_text_output(open_loop_csv, capsys):
    rc = main(["frf", str(open_loop_csv), "--nperseg", "4096", "--outputs", "M_tb"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "direct from M_mot" in text and "M_tb" in text and "theta_p" not in text


def test_closed_loop_log_uses_joint_io(tmp_path, capsys):
    """u = 5 (r - y_m) around the second-order plant, noise on the measured output."""
    b, a = _plant()
    kp = 5.0
    t = np.arange(0.0, 60.0, 1.0 / FS)
    r = 0.05 * scipy.signal.chirp(t, 0.2, 60.0, 20.0, method="logarithmic", phi=-90)
    rng = np.random.default_rng(1)
    n = 1e-3 * rng.standard_normal(t.size)
    den = a + kp * b
    u = scipy.signal.lfilter(kp * a, den, r) - scipy.signal.lfilter(kp * a, den, n)
    y = scipy.signal.lfilter(b, a, u) + n
    path = tmp_path / "cl.csv"
    _write_csv(path, {"theta_p_ref": r, "M_mot": u, "theta_p": y})
    rc = main(["frf", str(path), "-o", str(tmp_path), "--json"])
    assert rc == 0
    info = json.loads(capsys.readouterr().out)["logs"][0]
    assert info["method"] == "joint_io" and info["excitation"] == "theta_p_ref"
    h = frf.load(info["file"]).select(0.3, 15.0)
    g = scipy.signal.freqz(b, a, worN=h.freq_hz, fs=FS)[1]
    np.testing.assert_allclose(h.response[0, 0], g, rtol=0.05)


def test_bad_input_exits_2_with_reason(tmp_path, capsys):
    assert main(["frf", str(tmp_path / "missing.csv")]) == 2
    assert "missing.csv" in capsys.readouterr().err
    path = tmp_path / "flat.csv"
    _write_csv(path, {"M_mot": np.full(5000, 0.4), "theta_p": np.sin(np.arange(5000.0))})
    assert main(["frf", str(path), "--no-band"]) == 2
    err = capsys.readouterr().err
    assert "constant" in err and "M_mot" in err
    assert main(["frf", str(path), "--nperseg", "10000"]) == 2
    assert "longer than the log" in capsys.readouterr().err


def test_help_has_examples(capsys):
    with pytest.raises(SystemExit):
        main(["frf", "--help"])
    assert "examples:" in capsys.readouterr().out
