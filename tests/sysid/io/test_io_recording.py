"""Recording semantics, time base (resampling, gaps, jitter), signal maps, load_many."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from sysid.errors import LogFormatError, SignalMapError
from sysid.io import load, load_many, parse_signal_map
from sysid.io.signal_map import parse_field_path


def _csv(path, t, **cols):
    pd.DataFrame({"time": t, **cols}).to_csv(path, index=False, float_format="%.17g")
    return path


def test_recording_is_immutable(tmp_path, mk):
    rec = load(mk.bundled(tmp_path / "b.mcap", mk.values(100, ("theta_p",))))
    df = rec.signals
    df.iloc[0, 0] = 123.0
    df["new"] = 1.0
    assert rec.signals.iloc[0, 0] != 123.0 and "new" not in rec.signals
    with pytest.raises(AttributeError):
        rec.metadata = None
    with pytest.raises(ValueError):
        rec.time_ns[0] = 0
    with pytest.raises(TypeError):
        rec.metadata.native_rate_hz["theta_p"] = 1.0
    import json
    import pickle

    assert pickle.loads(pickle.dumps(rec)).signals.equals(rec.signals)
    json.dumps(rec.metadata.summary())


def test_resample_to_requested_rate_exact_for_linear_signal(tmp_path):
    """Tier a: linear interpolation reproduces a ramp exactly at any grid."""
    t = np.arange(1000) / 1000.0
    p = _csv(tmp_path / "r.csv", t, theta_p=2.0 * t + 1.0)
    rec = load(p, rate_hz=2000.0)
    assert rec.fs == 2000.0 and rec.metadata.resampling["method"] == "linear"
    assert rec.metadata.resampling["anti_alias"] == ()
    ti = rec.time_ns / 1e9
    np.testing.assert_allclose(rec.signals["theta_p"], 2.0 * ti + 1.0, rtol=0, atol=1e-12)
    assert np.all(np.diff(rec.time_ns) == 500_000) and len(rec) == 1999


def test_anti_alias_when_decimating(tmp_path):
    """A 450 Hz tone at 1 kHz must not alias into the 100 Hz grid (it would at 50 Hz)."""
    t = np.arange(5000) / 1000.0
    slow = np.sin(2 * np.pi * 2.0 * t)
    p = _csv(tmp_path / "a.csv", t, theta_p=slow + np.sin(2 * np.pi * 450.0 * t))
    rec = load(p, rate_hz=100.0)
    ti = rec.signals.index.to_numpy()
    err = rec.signals["theta_p"].to_numpy() - np.sin(2 * np.pi * 2.0 * ti)
    assert np.abs(err[20:-20]).max() < 1e-2
    assert rec.metadata.resampling["anti_alias"] == ("theta_p",)


def test_gaps_split_into_segments(tmp_path):
    t = np.concatenate([np.arange(300), np.arange(400, 700)]) / 1000.0
    p = _csv(tmp_path / "g.csv", t, theta_p=np.sin(t), M_mot=np.cos(t))
    rec = load(p)
    assert len(rec) == 600 and rec.fs == pytest.approx(1000.0)
    assert [(g.start_s, g.end_s) for g in rec.metadata.gaps] == [(0.299, 0.4), (0.299, 0.4)]
    segs = rec.segments()
    assert [len(s) for s in segs] == [300, 300]
    assert segs[1].signals.index[0] == pytest.approx(0.4)
    np.testing.assert_array_equal(segs[1].signals["theta_p"], np.sin(t[300:]))
    # resampling never interpolates across the gap
    rec2 = load(p, rate_hz=500.0)
    idx = rec2.signals.index.to_numpy()
    assert not np.any((idx > 0.2991) & (idx < 0.3999))
    assert len(rec2.segments()) == 2


def test_slice_keeps_origin(tmp_path, mk):
    rec = load(mk.bundled(tmp_path / "b.mcap", mk.values(1000, ("theta_p",))))
    s = rec.slice(0.1, 0.2)
    assert len(s) == 100
    assert s.signals.index[0] == pytest.approx(0.1)
    assert s.time_ns[0] == rec.time_ns[100]
    assert s.metadata.start_time_ns == rec.metadata.start_time_ns


def test_jitter_and_common_span(tmp_path):
    rng = np.random.default_rng(4)
    t = np.arange(2000) / 1000.0 + rng.uniform(-20e-6, 20e-6, 2000)
    p = _csv(tmp_path / "j.csv", t, theta_p=np.sin(t))
    rec = load(p)
    assert rec.metadata.jitter_s["theta_p"] == pytest.approx(20e-6 * np.sqrt(2 / 3), rel=0.15)
    assert rec.metadata.resampling["method"] == "linear"  # 20 µs jitter: off the grid


def test_different_rates_use_common_span(tmp_path, mk):
    from mcap.writer import Writer

    p = tmp_path / "rates.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("v", "jsonschema", b"{}")
        a = w.register_channel("/steering/theta_p", "json", sid)
        b = w.register_channel("/steering/M_mot", "json", sid)
        for i in range(1000):
            t = mk.T0 + i * 1_000_000
            w.add_message(a, t, b'{"value": %r}' % (i * 1e-3), t)
            if i % 2 == 0 and i >= 100:
                w.add_message(b, t, b'{"value": 1.0}', t)
        w.finish()
    rec = load(p)
    assert rec.fs == pytest.approx(500.0)
    assert rec.metadata.start_time_ns == mk.T0 + 100 * 1_000_000
    assert rec.metadata.native_rate_hz["theta_p"] == pytest.approx(1000.0)
    assert any("native rates differ" in w for w in rec.metadata.warnings)


def test_signal_map_forms(tmp_path):
    toml = tmp_path / "map.toml"
    toml.write_text('fs = 2500.0\nM_mot = "iq_adx"\n'
                    '[theta_p]\nsource = "theta_mx"\nscale = 0.0625\n')
    m = parse_signal_map(toml)
    assert m.fs == 2500.0 and m["theta_p"].scale == 0.0625 and m["M_mot"].source == "iq_adx"
    assert parse_field_path("a.b[2].c") == ("a", "b", 2, "c")
    for bad in ({"theta_p": {"source": "x", "gain": 2}}, {"theta_p": 3}, {},
                {"theta_p": "x", "fs": -1}, {"theta_p": "x", "fs": 1.0, "time": "t"},
                {"theta p": "x"}, {"theta_p": {"source": "x", "scale": 0}}, ["nope"]):
        with pytest.raises(SignalMapError):
            parse_signal_map(bad)
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("theta_p = [")
    with pytest.raises(SignalMapError, match="bad.toml"):
        parse_signal_map(bad_toml)


def test_load_many_parallel_in_order(tmp_path, mk):
    paths = [mk.bundled(tmp_path / f"{i}.mcap", mk.values(200 + 50 * i, ("theta_p",), seed=i))
             for i in range(3)]
    recs = load_many(paths, progress=False, max_workers=2)  # forced: the files are small
    assert [len(r) for r in recs] == [200, 250, 300]
    assert [r.metadata.source for r in recs] == [str(p) for p in paths]
    serial = load_many(paths, max_workers=1, progress=False)
    for a, b in zip(recs, serial, strict=True):
        assert a.signals.equals(b.signals)
    with pytest.raises(LogFormatError):
        load_many([paths[0], tmp_path / "missing.mcap"], progress=False)


def test_units_from_file_metadata_converted_unless_map_says(tmp_path, mk):
    import json

    md = dict(mk.METADATA, units=json.dumps({"theta_p": "deg"}))
    vals = mk.values(100, ("theta_p",))
    p = mk.bundled(tmp_path / "deg.mcap", vals, metadata=md)
    rec = load(p)
    np.testing.assert_allclose(rec.signals["theta_p"], np.deg2rad(vals["theta_p"]), rtol=1e-15)
    assert rec.metadata.units["theta_p"] == "rad"
    rec2 = load(p, {"theta_p": {"source": "/steering:theta_p", "scale": 1.0, "unit": "deg"}})
    np.testing.assert_array_equal(rec2.signals["theta_p"], vals["theta_p"])


def test_recording_constructor_keywords_and_checks():
    from sysid.recording import Recording, RecordingMetadata

    md = RecordingMetadata(source="x", format="csv", time_source="fs", start_time_ns=5,
                           fs_hz=100.0)
    df = pd.DataFrame({"theta_p": [1.0, 2.0, 3.0]}, index=[0.0, 0.01, 0.02])
    rec = Recording(signals=df, metadata=md)
    np.testing.assert_array_equal(rec.time_ns, [5, 10_000_005, 20_000_005])
    df.iloc[0, 0] = 9.0  # the caller's frame is not the recording's
    assert rec.signals.iloc[0, 0] == 1.0
    with pytest.raises(LogFormatError, match="not strictly increasing"):
        Recording(pd.DataFrame({"a": [1.0, 2.0]}, index=[0.1, 0.0]), md)
    with pytest.raises(LogFormatError, match="3 stamps for 2 rows"):
        Recording(pd.DataFrame({"a": [1.0, 2.0]}, index=[0.0, 0.1]), md, np.arange(3))
