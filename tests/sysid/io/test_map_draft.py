"""Drafted signal maps: names read as quantities and units, the map loading SI signals equal
to the known ones, the shipped logs mapped to themselves, a log that is not a steering log."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import sysid
from sysid.errors import LogFormatError, MissingSignalError, SignalMapError
from sysid.io.map_draft import draft_signal_map, read_name

ROOT = Path(__file__).resolve().parents[3]
DATASETS = ROOT / "datasets"
SHIPPED = sorted(DATASETS.glob("*.mcap"))
DEG = 180.0 / math.pi  # raw degrees per radian


@pytest.fixture(scope="module")
def known() -> pd.DataFrame:
    """Known SI signals: the first 5 s of a shipped log (a simulated sweep)."""
    rec = sysid.load(DATASETS / "epas_open_loop_p11_per_topic_json_zstd.mcap")
    return rec.signals.iloc[:5000]


def _write_csv(path: Path, columns: dict) -> Path:
    pd.DataFrame(columns).to_csv(path, index=False, float_format="%.17g")
    return path


def _common_names(known: pd.DataFrame) -> dict:
    return {"Time": known.index.to_numpy(),
            "PinionAngle_deg": known["theta_p"].to_numpy() * DEG,
            "pinion_speed[deg/s]": known["omega_p"].to_numpy() * DEG,
            "MotTrq_Nm": known["M_mot"].to_numpy(),
            "tbar_torque": known["M_tb"].to_numpy(),
            "Voltage": np.ones(len(known)),
            "note": ["x"] * len(known)}


@pytest.mark.parametrize("name,words,unit", [
    ("PinionAngle_deg", ("pinion", "angle"), "deg"),
    ("pinion_speed[deg/s]", ("pinion", "speed"), "deg/s"),
    ("MotTrq_Nm", ("mot", "trq"), "Nm"),
    ("MotTrq_mNm", ("mot", "trq"), "mNm"),
    ("tbar_torque", ("tbar", "torque"), None),
    ("steer_ang_ref", ("steer", "ang", "ref"), None),
    ("rack_force", ("rack", "force"), None),
    ("Time [s]", ("time",), "s"),
    ("HwAngle (deg)", ("hw", "angle"), "deg"),
    ("pinion_vel_deg_s", ("pinion", "vel"), "deg/s"),
    ("theta_s", ("theta", "s"), None),
])
def test_names_split_into_words_and_unit(name, words, unit):
    got = read_name(name)
    assert got.words == words
    assert got.unit == unit


def test_common_names_draft_a_map_that_loads_the_known_si_signals(tmp_path, known):
    p = _write_csv(tmp_path / "bench.csv", _common_names(known))
    d = draft_signal_map(p)
    m = d.mapping
    assert m["time"] == "Time"
    assert m["theta_p"] == {"source": "PinionAngle_deg", "scale": math.pi / 180.0}
    assert m["omega_p"] == {"source": "pinion_speed[deg/s]", "scale": math.pi / 180.0}
    assert m["M_mot"] == "MotTrq_Nm" and m["M_tb"] == "tbar_torque"
    assert "taken as N·m" in d["M_tb"].reason
    assert d.unmatched == ("Voltage", "note") and d.not_signals == ("note",)
    assert set(d.missing) == {"theta_p_ref", "omega_s", "theta_s", "M_d", "M_arm", "M_tb_ref"}
    assert d.fit_ready
    rec = sysid.load(p, signals=m)
    for name in ("theta_p", "omega_p", "M_mot", "M_tb"):
        np.testing.assert_allclose(rec.signals[name].to_numpy(), known[name].to_numpy(),
                                   rtol=1e-13, atol=1e-15)
    # the TOML text is the same map, and loads the same signals from a file
    assert tomllib.loads(d.to_toml()) == m
    (tmp_path / "map.toml").write_text(d.to_toml(), encoding="utf-8")
    again = sysid.load(p, signals=tmp_path / "map.toml")
    pd.testing.assert_frame_equal(again.signals, rec.signals)


def test_mnm_rpm_and_radians(tmp_path, known):
    cols = {"time_ms": np.arange(len(known)) * 1.0,
            "MotTrq_mNm": known["M_mot"].to_numpy() * 1e3,
            "PinionSpeed_rpm": known["omega_p"].to_numpy() * 60.0 / (2.0 * math.pi),
            "pinion_pos_rad": known["theta_p"].to_numpy(),
            "steer_ang_ref_deg": known["theta_p"].to_numpy() * DEG,
            "TorsionBarTorque[cNm]": known["M_tb"].to_numpy() * 100.0}
    p = _write_csv(tmp_path / "variant.csv", cols)
    d = draft_signal_map(p)
    m = d.mapping
    assert m["M_mot"] == {"source": "MotTrq_mNm", "scale": 1e-3}
    assert m["omega_p"] == {"source": "PinionSpeed_rpm", "scale": 2.0 * math.pi / 60.0}
    assert m["theta_p"] == "pinion_pos_rad"
    assert m["theta_p_ref"] == {"source": "steer_ang_ref_deg", "scale": math.pi / 180.0}
    assert m["M_tb"] == {"source": "TorsionBarTorque[cNm]", "scale": 1e-2}
    assert m["time"] == "time_ms"  # the loader reads _ms as milliseconds itself
    rec = sysid.load(p, signals=m)
    assert rec.fs == pytest.approx(1000.0, rel=1e-12)
    for name, col in (("M_mot", "M_mot"), ("omega_p", "omega_p"), ("theta_p", "theta_p"),
                      ("theta_p_ref", "theta_p"), ("M_tb", "M_tb")):
        np.testing.assert_allclose(rec.signals[name].to_numpy(), known[col].to_numpy(),
                                   rtol=1e-12, atol=1e-14)


def test_motor_side_angle_and_rack_force_are_marked_for_review(tmp_path):
    n = 10
    p = _write_csv(tmp_path / "m.csv", {"t": np.arange(n) * 1e-3, "MotorAngle_deg": np.ones(n),
                                        "MotorTorque": np.ones(n), "rack_force": np.ones(n)})
    d = draft_signal_map(p)
    g = d["theta_p"]
    assert g.source == "MotorAngle_deg" and g.scale == math.pi / 180.0  # i_mot not guessed
    assert "1/i_mot" in g.review
    assert d["M_d"].source == "rack_force" and "pinion radius" in d["M_d"].review
    assert "taken as N·m" in d["M_mot"].reason
    text = d.to_toml()
    assert "# CHECK theta_p: motor-side" in text and "# CHECK M_d:" in text
    assert len(d.reviews) == 2


def test_an_ambiguity_takes_the_better_reading_and_names_the_other(tmp_path):
    n = 10
    p = _write_csv(tmp_path / "a.csv", {"t": np.arange(n) * 1e-3,
                                        "MotTrqCmd_Nm": np.ones(n), "MotTrq_Nm": np.ones(n),
                                        "SteeringTorque": np.ones(n), "tbar_trq": np.ones(n)})
    d = draft_signal_map(p)
    assert d["M_mot"].source == "MotTrq_Nm"  # measured before commanded
    assert d["M_mot"].alternatives == ("MotTrqCmd_Nm",)
    assert "'MotTrqCmd_Nm'" in d["M_mot"].reason
    assert d["M_tb"].source == "tbar_trq" and d["M_tb"].alternatives == ("SteeringTorque",)
    line = next(ln for ln in d.to_toml().splitlines() if ln.startswith("M_mot ="))
    assert "MotTrqCmd_Nm" in line


def test_a_unit_of_another_quantity_is_no_candidate(tmp_path):
    n = 10
    p = _write_csv(tmp_path / "u.csv", {"t": np.arange(n) * 1e-3, "MotorCurrent[A]": np.ones(n),
                                        "motor_torque[A]": np.ones(n),
                                        "pinion_angle[furlong]": np.ones(n)})
    d = draft_signal_map(p)
    assert "M_mot" not in d.mapping and "motor_torque[A]" in d.unmatched
    assert d["theta_p"].scale == 1.0 and "unknown" in d["theta_p"].review


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_logs_map_to_themselves(path):
    d = draft_signal_map(path)
    rec_sources = dict(sysid.load(path).metadata.sources)
    assert {g.signal: g.source for g in d.guesses} == rec_sources
    assert all(g.scale == 1.0 for g in d.guesses) and d.fit_ready
    assert d.unmatched == ()


def test_a_shipped_log_through_its_draft_equals_the_default_load():
    path = DATASETS / "ffb_closed_loop_p23_ros2_lz4.mcap"
    a = sysid.load(path)
    b = sysid.load(path, signals=draft_signal_map(path).mapping)
    pd.testing.assert_frame_equal(a.signals, b.signals)


def test_multisine_mat_is_not_a_steering_log():
    d = draft_signal_map(DATASETS / "real" / "MultisineTypeA.mat")
    assert d.guesses == () and not d.fit_ready
    for var in ("theta_mx", "omega_max", "iq_adx", "iq_refx", "ref", "vdc_adx", "msr"):
        assert var in d.unmatched
    assert d.time.source == "time"
    assert len(d.missing) == 10


def test_mat_variables_and_mdf_channel_units(tmp_path, known):
    import scipy.io
    from asammdf import MDF, Signal

    t = known.index.to_numpy()
    scipy.io.savemat(tmp_path / "x.mat", {"t": t, "PinionAngle_deg": known["theta_p"] * DEG,
                                          "MotTrq_Nm": known["M_mot"].to_numpy()})
    d = draft_signal_map(tmp_path / "x.mat")
    rec = sysid.load(tmp_path / "x.mat", signals=d.mapping)
    np.testing.assert_allclose(rec.signals["theta_p"], known["theta_p"], rtol=1e-13,
                               atol=1e-15)
    mdf = MDF(version="4.10")
    mdf.append([Signal(known["theta_p"].to_numpy() * DEG, t, name="PinionAngle", unit="deg"),
                Signal(known["M_mot"].to_numpy() * 1e3, t, name="MotorTorque", unit="mNm")])
    mdf.save(tmp_path / "x.mf4", overwrite=True)
    mdf.close()
    d = draft_signal_map(tmp_path / "x.mf4")
    assert d.mapping == {"theta_p": {"source": "PinionAngle", "scale": math.pi / 180.0},
                         "M_mot": {"source": "MotorTorque", "scale": 1e-3}}
    rec = sysid.load(tmp_path / "x.mf4", signals=d.mapping)
    np.testing.assert_allclose(rec.signals["M_mot"], known["M_mot"], rtol=1e-12, atol=1e-14)


def _write_foreign_mcap(path: Path, known: pd.DataFrame) -> Path:
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("any", "jsonschema", b'{"type": "object"}')
        js = w.register_channel("/eps/joint_states", "json", sid)
        mt = w.register_channel("/eps/motor_torque", "json", sid)
        for i, (ts, row) in enumerate(known.iloc[:500].iterrows()):
            stamp = int(1e9 + ts * 1e9)
            msg = {"header": {"stamp": {"sec": 1, "nanosec": i}},
                   "name": ["steering_wheel", "pinion"],
                   "position": [0.0, row["theta_p"] * DEG], "velocity": [0.0, row["omega_p"]]}
            w.add_message(js, stamp, json.dumps(msg).encode(), stamp)
            w.add_message(mt, stamp, json.dumps({"data": row["M_mot"]}).encode(), stamp)
        w.finish()
    return path


def test_foreign_mcap_topics_fields_and_joint_names(tmp_path, known):
    p = _write_foreign_mcap(tmp_path / "v.mcap", known)
    with pytest.raises(MissingSignalError, match=r"draft one with: sysid map .*v\.mcap"):
        sysid.load(p)
    d = draft_signal_map(p)
    assert d.mapping["theta_p"] == "/eps/joint_states:position[1]"  # no unit: rad, said so
    assert "taken as rad" in d["theta_p"].reason
    assert d.mapping["omega_p"] == "/eps/joint_states:velocity[1]"
    assert d.mapping["theta_s"] == "/eps/joint_states:position[0]"
    assert d.mapping["omega_s"] == "/eps/joint_states:velocity[0]"
    assert d.mapping["M_mot"] == "/eps/motor_torque:data"
    assert not any("header" in u for u in d.unmatched)
    rec = sysid.load(p, signals=d.mapping)
    np.testing.assert_allclose(rec.signals["M_mot"], known["M_mot"].iloc[:500], rtol=1e-15)


def test_several_logs_one_map_or_the_difference(tmp_path, known):
    cols = _common_names(known.iloc[:50])
    a = _write_csv(tmp_path / "a.csv", cols)
    b = _write_csv(tmp_path / "b.csv", cols)
    d = draft_signal_map([a, b])
    assert d.files == (str(a), str(b)) and d.mapping == draft_signal_map(a).mapping
    c = _write_csv(tmp_path / "c.csv", {**{k: v for k, v in cols.items()
                                           if k != "MotTrq_Nm"}, "MotTrq_mNm": cols["MotTrq_Nm"]})
    with pytest.raises(SignalMapError, match=r"c\.csv and .*a\.csv need different maps: "
                                             r"M_mot = \{ source = \"MotTrq_mNm\""):
        draft_signal_map([a, c])


def test_loaders_point_at_sysid_map(tmp_path):
    import scipy.io

    p = _write_csv(tmp_path / "f.csv", {"t": [0.0, 0.001], "x": [1.0, 2.0]})
    with pytest.raises(MissingSignalError, match=r"draft one with: sysid map .*f\.csv\)"):
        sysid.load(p)
    scipy.io.savemat(tmp_path / "f.mat", {"t": [0.0, 0.001], "x": [1.0, 2.0]})
    with pytest.raises(MissingSignalError, match=r"draft one with: sysid map .*f\.mat\)"):
        sysid.load(tmp_path / "f.mat")


def test_not_a_log_is_a_format_error(tmp_path):
    p = tmp_path / "junk.bin"
    p.write_bytes(b"\x00\xff\x10" * 100)
    with pytest.raises(LogFormatError, match="unknown format"):
        draft_signal_map(p)


def test_ros2_joint_states_and_protobuf(tmp_path, mk):
    n = 300
    rng = np.random.default_rng(5)
    pos, vel, eff = rng.standard_normal((3, n))
    p = mk.joint_states(tmp_path / "js.mcap", pos, vel, eff)
    d = draft_signal_map(p)
    assert d.mapping["theta_p"] == "/joint_states:position[0]"  # joint "pinion"
    assert d.mapping["omega_p"] == "/joint_states:velocity[0]"
    assert d.mapping["M_mot"] == "/joint_states:effort[1]"  # joint "motor", effort: torque
    assert d["theta_p"].alternatives == ("/joint_states:position[1]",)  # the motor joint
    rec = sysid.load(p, signals=d.mapping)
    np.testing.assert_array_equal(rec.signals["theta_p"], pos)
    vals = mk.values(n, names=("M_mot", "theta_p", "M_tb"))
    q = mk.protobuf(tmp_path / "pb.mcap", vals)
    d = draft_signal_map(q)
    assert d.mapping == {k: f"/pb/{k}:value" for k in ("M_mot", "theta_p", "M_tb")}


def test_a_torsion_bar_without_quantity_is_its_torque(tmp_path):
    p = _write_csv(tmp_path / "tb.csv", {"t": [0.0, 0.001], "torsion_bar": [1.0, 2.0]})
    assert draft_signal_map(p).mapping["M_tb"] == "torsion_bar"


def test_an_undecodable_mcap_channel_is_listed_not_fatal(tmp_path):
    import struct

    from mcap.writer import Writer

    p = tmp_path / "mixed.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        r1 = w.register_channel("/legacy", "ros1", w.register_schema(
            "std_msgs/Float64", "ros1msg", b"float64 data"))
        js = w.register_channel("/eps/pinion_angle", "json", w.register_schema(
            "any", "jsonschema", b"{}"))
        for i in range(20):
            w.add_message(r1, 10**9 + i * 10**6, struct.pack("<d", 0.5 * i), 10**9)
            w.add_message(js, 10**9 + i * 10**6, json.dumps({"data": 0.1 * i}).encode(), 10**9)
        w.finish()
    d = draft_signal_map(p)
    assert d.mapping == {"theta_p": "/eps/pinion_angle:data"}
    assert d.unmatched == ("/legacy (ros1: not decoded)",)
    assert d.not_signals == d.unmatched


_PLACES = {"pinion": ("Pinion", "pin_", "PN"), "motor": ("Motor", "mot_", "MTR"),
           "tbar": ("TorsionBar", "tbar_", "Column"), "wheel": ("SteeringWheel", "hw_", "SW")}
_QUANTITIES = {"angle": ("Angle", "ang", "Pos", "position"),
               "speed": ("Speed", "vel", "Velocity", "rate"),
               "torque": ("Torque", "trq", "Tq", "moment")}
_UNIT_FACTORS = {"angle": (("deg", math.pi / 180.0), ("rad", 1.0), ("mrad", 1e-3)),
                 "speed": (("deg/s", math.pi / 180.0), ("dps", math.pi / 180.0),
                           ("rad/s", 1.0), ("rpm", math.pi / 30.0)),
                 "torque": (("Nm", 1.0), ("N·m", 1.0), ("mNm", 1e-3), ("cNm", 1e-2),
                            ("kNm", 1e3))}
#: (place, quantity) -> the signal a name of them means (model of section II-A)
_MEANS = {("pinion", "angle"): "theta_p", ("pinion", "speed"): "omega_p",
          ("motor", "angle"): "theta_p", ("motor", "speed"): "omega_p",
          ("motor", "torque"): "M_mot", ("tbar", "torque"): "M_tb",
          ("wheel", "angle"): "theta_s", ("wheel", "speed"): "omega_s"}


def _spelled_names():
    for (place, quantity), signal in _MEANS.items():
        for i, p in enumerate(_PLACES[place]):
            for j, q in enumerate(_QUANTITIES[quantity]):
                unit, factor = _UNIT_FACTORS[quantity][(i + j) % len(_UNIT_FACTORS[quantity])]
                style = (i + j) % 3
                pq = f"{p}{q}" if q[0].isupper() or p.endswith("_") else f"{p}_{q}"
                name = (f"{pq}_{unit}" if style == 0 and "/" not in unit
                        else f"{pq} [{unit}]" if style == 1 else f"{pq}({unit})")
                yield name, signal, factor, place == "motor" and signal != "M_mot"


@pytest.mark.parametrize("name,signal,factor,motor", list(_spelled_names()))
def test_every_synonym_and_unit_spelling(tmp_path, name, signal, factor, motor):
    """Each place word x quantity word x unit, in suffix and bracket styles, drafts to the
    signal it means with the unit's factor to SI (motor-side: marked, i_mot not guessed)."""
    p = _write_csv(tmp_path / "s.csv", {"t": [0.0, 0.001], name: [1.0, 2.0]})
    g = draft_signal_map(p)[signal]
    assert g.source == name
    assert g.scale == pytest.approx(factor, rel=1e-15)
    assert (g.review is not None and "1/i_mot" in g.review) == motor


def test_parquet_decimal_comma_csv_and_mat73(tmp_path, known):
    import h5py

    cols = _common_names(known.iloc[:300])
    del cols["note"]
    pd.DataFrame(cols).to_parquet(tmp_path / "x.parquet")
    pd.DataFrame(cols).to_csv(tmp_path / "x.csv", sep=";", decimal=",", index=False,
                              float_format="%.17g")
    with h5py.File(tmp_path / "x.mat", "w") as f:
        for k in ("Time", "PinionAngle_deg", "MotTrq_Nm", "tbar_torque"):
            f[k] = np.asarray(cols[k])[None, :]  # MATLAB's 1 x N, stored reversed
    want = known["theta_p"].iloc[:300].to_numpy()
    for name in ("x.parquet", "x.csv", "x.mat"):
        d = draft_signal_map(tmp_path / name)
        assert d.mapping["theta_p"] == {"source": "PinionAngle_deg", "scale": math.pi / 180}
        assert d.fit_ready, name
        rec = sysid.load(tmp_path / name, signals=d.mapping)
        np.testing.assert_allclose(rec.signals["theta_p"], want, rtol=1e-13, atol=1e-15)


def test_an_assist_torque_is_marked(tmp_path):
    p = _write_csv(tmp_path / "a.csv", {"t": [0.0, 0.001], "AssistTorque_Nm": [1.0, 2.0]})
    g = draft_signal_map(p)["M_mot"]
    assert g.source == "AssistTorque_Nm" and "1/i_mot" in g.review


@pytest.mark.parametrize("columns,ready", [
    (("PinionAngle_deg",), False),                      # an output, no input
    (("MotTrq_Nm",), False),                            # an input, no output
    (("MotTrq_Nm", "tbar_torque"), True),
    (("steer_ang_ref_deg", "PinionAngle_deg"), True),   # closed loop: the reference method
])
def test_what_a_fit_needs(tmp_path, columns, ready):
    p = _write_csv(tmp_path / "n.csv", {"t": [0.0, 0.001], **{c: [1.0, 2.0] for c in columns}})
    assert draft_signal_map(p).fit_ready is ready
    q = _write_csv(tmp_path / "no_time.csv", {c: [1.0, 2.0] for c in columns})
    d = draft_signal_map(q)
    assert not d.fit_ready and any("no time base" in r for r in d.problems)
    assert "# time: no time column found" in d.to_toml()
