"""``sysid frf``: the verb on CSV logs (tiers a and c), its options and its errors."""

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


def test_default_is_the_local_polynomial_estimate(open_loop_csv, tmp_path, capsys):
    """The sweep stops at full amplitude: the default estimate has no leakage error."""
    assert main(["frf", str(open_loop_csv), "-o", str(tmp_path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)["logs"][0]
    h = frf.load(info["file"])
    assert h.estimator == "lpm" and h.output_covariance is not None
    inside = h.excited_only()
    b, a = _plant()
    g = scipy.signal.freqz(b, a, worN=inside.freq_hz, fs=FS)[1]
    rel = np.abs(inside.response[0, 0] / g - 1)
    assert np.median(rel) < 1e-4 and rel.max() < 1e-3  # H1 below: 0.6 % and 2.5 %
    np.testing.assert_allclose(inside.response[1, 0], 2.0, rtol=1e-3)


def test_open_loop_log_json_and_file(open_loop_csv, tmp_path, capsys):
    rc = main(["frf", str(open_loop_csv), "-o", str(tmp_path), "--json", "--estimator", "H1"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    info = out["logs"][0]
    assert info["method"] == "direct" and info["excitation"] == "M_mot"
    assert info["input"] == "M_mot"  # no M_d logged: the motor torque itself
    sweep = info["sweep"]
    np.testing.assert_allclose([sweep["f_start_hz"], sweep["f_stop_hz"]], [0.2, 20.0], rtol=0.05)
    # the trusted band: the sweep without its first octave and its last 5 %
    np.testing.assert_allclose(info["band_hz"], [0.4, 19.0], rtol=0.05)
    h = frf.load(info["file"])
    assert h.output_names == ("theta_p", "M_tb") and h.input_names == ("M_mot",)
    assert h.units["M_mot"] == "N*m" and h.units["theta_p"] == "rad"
    # the stage's defaults: Hann, a third of the record, half overlap, the linear grid
    assert h.settings["window"] == "hann" and h.settings["nperseg"] == 20_000
    assert h.settings["noverlap"] == 10_000
    np.testing.assert_allclose(np.diff(h.freq_hz), FS / 20_000)
    inside = h.select(0.5, 18.0)
    b, a = _plant()
    g = scipy.signal.freqz(b, a, worN=inside.freq_hz, fs=FS)[1]
    rel = np.abs(inside.response[0, 0] / g - 1)
    assert np.median(rel) < 0.01 and rel.max() < 0.05  # ≈ 0.6 % and 2.5 % (the sweep's end)
    np.testing.assert_allclose(inside.response[1, 0], 2.0, rtol=0.01)
    assert h.excited is not None and inside.excited.all()
    assert info["frf"]["median_coherence"][0][0] > 0.99


def test_welch_on_linear_grid_and_text_output(open_loop_csv, capsys):
    rc = main(["frf", str(open_loop_csv), "--nperseg", "4096", "--outputs", "M_tb"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "direct from M_mot" in text and "M_tb" in text and "theta_p" not in text


def test_log_grid_option(open_loop_csv, tmp_path, capsys):
    rc = main(["frf", str(open_loop_csv), "--points-per-decade", "10", "-o", str(tmp_path),
               "--json"])
    assert rc == 0
    h = frf.load(json.loads(capsys.readouterr().out)["logs"][0]["file"])
    steps = np.diff(np.log10(h.freq_hz))
    assert np.median(steps) == pytest.approx(0.1, rel=0.05)
    assert h.freq_hz[0] > 0.35 and h.freq_hz[-1] < 19.5  # the log grid spans the band


def test_rack_torque_logged_gives_the_net_input(tmp_path, capsys):
    """With M_d logged the input is M_mot − M_d/i_mot (i_mot from --i-mot)."""
    t = np.arange(0.0, 40.0, 1.0 / FS)
    rng = np.random.default_rng(2)
    u = 0.4 * scipy.signal.chirp(t, 0.3, 40.0, 20.0, method="logarithmic", phi=-90)
    m_d = 0.5 * rng.standard_normal(t.size)
    i_mot = 10.0
    b, a = _plant()
    net = u - m_d / i_mot
    theta = scipy.signal.lfilter(b, a, net)
    path = tmp_path / "rack.csv"
    _write_csv(path, {"M_mot": u, "M_d": m_d, "theta_p": theta})
    assert main(["frf", str(path), "--json"]) == 2  # i_mot unknown: said so
    assert "i_mot" in capsys.readouterr().err
    rc = main(["frf", str(path), "--i-mot", str(i_mot), "-o", str(tmp_path), "--json"])
    assert rc == 0
    info = json.loads(capsys.readouterr().out)["logs"][0]
    assert info["input"].startswith("M_mot - M_d/i_mot")
    h = frf.load(info["file"]).select(0.5, 15.0)
    # the hold correction is the ZOH factor's, within 1 % below 15 Hz at 1 kHz
    g = scipy.signal.freqz(b, a, worN=h.freq_hz, fs=FS)[1]
    np.testing.assert_allclose(h.response[0, 0], g, rtol=0.03)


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
    assert main(["frf", str(path), "--outputs", "M_tb"]) == 2
    assert "M_tb" in capsys.readouterr().err
    assert main(["frf", str(path), "--plot"]) == 2
    assert "--plot needs -o" in capsys.readouterr().err


def test_help_has_examples(capsys):
    with pytest.raises(SystemExit):
        main(["frf", "--help"])
    assert "examples:" in capsys.readouterr().out
