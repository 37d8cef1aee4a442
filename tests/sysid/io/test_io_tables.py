"""CSV, Parquet, MAT (v5, v7.3, the three real files) and MDF4 through the same signal map."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from sysid.errors import LogFormatError, MissingSignalError, SignalMapError
from sysid.io import detect_format, load


@pytest.fixture
def table():
    rng = np.random.default_rng(11)
    n = 500
    return pd.DataFrame({"time": np.arange(n) * 0.002, "theta_p": rng.standard_normal(n),
                         "M_mot": rng.standard_normal(n) * 3.0})


@pytest.mark.parametrize("sep,decimal", [(",", "."), (";", ","), ("\t", "."), (";", ".")])
def test_csv_separator_and_decimal_comma(tmp_path, table, sep, decimal):
    p = tmp_path / "log.csv"
    table.to_csv(p, sep=sep, decimal=decimal, index=False, float_format="%.17g")
    rec = load(p)
    assert rec.fs == pytest.approx(500.0, rel=1e-12)
    for k in ("theta_p", "M_mot"):
        np.testing.assert_array_equal(rec.signals[k].to_numpy(), table[k].to_numpy())
    np.testing.assert_array_equal(rec.time_ns, np.arange(len(table)) * 2_000_000)
    assert rec.metadata.format == "csv" and rec.metadata.time_source == "time"


def test_csv_with_map_scale_and_fs(tmp_path, table):
    p = tmp_path / "log.txt"
    table.drop(columns="time").rename(columns={"theta_p": "enc"}).to_csv(p, index=False)
    rec = load(p, {"theta_p": {"source": "enc", "scale": 0.5, "offset": 1.0}, "fs": 250.0})
    np.testing.assert_allclose(rec.signals["theta_p"], 0.5 * table["theta_p"] + 1.0,
                               rtol=0, atol=1e-15)
    assert rec.fs == 250.0 and rec.metadata.time_source == "fs"
    with pytest.raises(MissingSignalError, match=r"column 'nope' not in the table; it has "
                                                 r"columns enc, M_mot"):
        load(p, {"theta_p": "nope", "fs": 250.0})
    with pytest.raises(LogFormatError, match="no time column"):
        load(p)


def test_parquet_int_ns_time_exact(tmp_path, table):
    t0 = 1_765_432_100_123_456_789
    df = table.drop(columns="time").assign(time_ns=t0 + np.arange(len(table)) * 2_000_000)
    p = tmp_path / "log.parquet"
    df.to_parquet(p)
    assert detect_format(p) == "parquet"
    rec = load(p, {"theta_p": "theta_p", "time": "time_ns"})
    np.testing.assert_array_equal(rec.time_ns, df["time_ns"].to_numpy())
    assert rec.metadata.start_time_ns == t0
    np.testing.assert_array_equal(rec.signals["theta_p"], table["theta_p"])


def test_table_time_must_be_monotonic(tmp_path, table):
    t = table.copy()
    t.loc[10, "time"] = 0.5
    p = tmp_path / "bad.csv"
    t.to_csv(p, index=False)
    with pytest.raises(LogFormatError, match="not monotonic"):
        load(p)


def test_mat_v5_round_trip_and_rows(tmp_path):
    import scipy.io

    rng = np.random.default_rng(2)
    acc = rng.standard_normal((3, 400))
    f = rng.standard_normal(400)
    p = tmp_path / "x.mat"
    scipy.io.savemat(p, {"Force": f[None, :], "Acc": acc, "Fs": 400})
    rec = load(p, {"M_mot": "Force", "theta_p": "Acc[2]", "fs": "Fs"})
    np.testing.assert_array_equal(rec.signals["theta_p"], acc[2])
    np.testing.assert_array_equal(rec.signals["M_mot"], f)
    assert rec.fs == 400.0
    with pytest.raises(MissingSignalError, match=r"variable 'nope' not in the file; it has "
                                                 r"Acc, Force, Fs"):
        load(p, {"M_mot": "nope", "fs": 400.0})
    with pytest.raises(LogFormatError, match=r"shape \(3, 400\); pick a row"):
        load(p, {"M_mot": "Acc", "fs": 400.0})


def test_mat_v73_via_hdf5(tmp_path):
    import h5py

    rng = np.random.default_rng(3)
    n = 300
    t = np.arange(n) / 1000.0
    theta = rng.standard_normal(n)
    acc = rng.standard_normal((2, n))
    p = tmp_path / "v73.mat"
    with h5py.File(p, "w", userblock_size=512) as f:
        # MATLAB writes column-major: an (n x 1) variable is an HDF5 dataset of shape (1, n)
        f["t"] = t[None, :]
        f["theta"] = theta[None, :]
        f["acc"] = acc.T  # a (2 x n) MATLAB variable is an (n, 2) dataset
    with open(p, "r+b") as fh:
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(116, b" "))
    assert detect_format(p) == "mat73"
    rec = load(p, {"theta_p": "theta", "M_mot": "acc[1]", "time": "t"})
    np.testing.assert_array_equal(rec.signals["theta_p"], theta)
    np.testing.assert_array_equal(rec.signals["M_mot"], acc[1])
    assert rec.fs == pytest.approx(1000.0, rel=1e-9)
    assert rec.metadata.format == "mat73"


def test_real_emps(real_data_dir):
    import scipy.io

    raw = scipy.io.loadmat(real_data_dir / "DATA_EMPS.mat", squeeze_me=True)
    gtau = float(raw["gtau"])
    rec = load(real_data_dir / "DATA_EMPS.mat",
               {"theta_p": "qm", "theta_p_ref": "qg",
                "M_mot": {"source": "vir", "scale": gtau, "unit": "N"}, "time": "t"})
    assert len(rec) == raw["t"].size == 24841
    assert rec.fs == pytest.approx(1000.0, rel=1e-9)
    np.testing.assert_array_equal(rec.signals["theta_p"], raw["qm"])
    np.testing.assert_allclose(rec.signals["M_mot"], gtau * raw["vir"], rtol=1e-15)
    assert rec.metadata.units["M_mot"] == "N"
    # stamps within 1 µs of the file's time vector
    np.testing.assert_allclose(rec.time_ns * 1e-9, raw["t"], rtol=0, atol=1e-6)


def test_real_f16_needs_fs(real_data_dir):
    p = real_data_dir / "F16Data_SineSw_Level3.mat"
    smap = {"M_mot": "Force", "theta_p": "Acceleration[0]", "omega_p": "Acceleration[2]"}
    with pytest.raises(LogFormatError, match="give time or fs"):
        load(p, smap)
    rec = load(p, {**smap, "fs": "Fs"})
    assert rec.fs == 400.0 and len(rec) == 108477
    rec2 = load(p, {**smap, "fs": 400.0})
    assert rec2.signals.equals(rec.signals)


def test_real_multisine(real_data_dir):
    import scipy.io

    p = real_data_dir / "MultisineTypeA.mat"
    raw = scipy.io.loadmat(p, squeeze_me=True)
    rec = load(p, {"M_mot": "iq_adx", "theta_p": {"source": "theta_my", "scale": -1.0},
                   "fs": 2500.0})
    assert len(rec) == 50000 and rec.fs == 2500.0
    np.testing.assert_array_equal(rec.signals["theta_p"], -raw["theta_my"])
    # 20 periods of 2500 samples: 20 s
    assert rec.duration_s == pytest.approx(20.0, rel=1e-12)


def test_mdf4_only_mapped_channels_with_raster(tmp_path):
    from asammdf import MDF, Signal

    t_fast = np.arange(2000) / 1000.0  # 1 kHz
    t_slow = np.arange(1000) / 500.0  # 500 Hz
    sig_fast = np.sin(2 * np.pi * 3.0 * t_fast)
    sig_slow = np.cos(2 * np.pi * 2.0 * t_slow)
    mdf = MDF(version="4.10")
    mdf.append([Signal(sig_fast, t_fast, name="pinion_angle"),
                Signal(np.zeros_like(t_fast), t_fast, name="unused")])
    mdf.append([Signal(sig_slow, t_slow, name="motor_torque")])
    p = tmp_path / "x.mf4"
    mdf.save(p, overwrite=True)
    mdf.close()
    assert detect_format(p) == "mdf"
    rec = load(p, {"theta_p": "pinion_angle", "M_mot": "motor_torque"})
    assert list(rec.signals.columns) == ["theta_p", "M_mot"]
    assert rec.fs == pytest.approx(500.0, rel=1e-9)  # slowest native rate
    np.testing.assert_allclose(rec.signals["M_mot"], sig_slow[:len(rec)], rtol=0, atol=1e-12)
    # 3 Hz sine low-passed at 200 Hz and decimated: unchanged to 1e-3
    tt = rec.signals.index.to_numpy()  # both channels start at t = 0
    np.testing.assert_allclose(rec.signals["theta_p"].to_numpy()[50:-50],
                               np.sin(2 * np.pi * 3.0 * tt)[50:-50], atol=1e-3)
    assert rec.metadata.resampling["anti_alias"] == ("theta_p",)
    with pytest.raises(MissingSignalError, match="pinion_angle"):
        load(p, {"theta_p": "nope"})
    with pytest.raises(SignalMapError):
        load(p, {"theta_p": "pinion_angle", "fs": 100.0})
