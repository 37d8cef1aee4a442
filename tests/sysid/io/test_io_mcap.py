"""MCAP round trips: values and stamps exact for every layout and writer (tier a/b)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from sysid.errors import LogFormatError, MissingSignalError, SignalMapError
from sysid.io import load

N = 600


def _fast(path, signals=None):
    """Which signals the batch fast path decoded (internal check that it was taken)."""
    from sysid.io.mcap_load import read_mcap
    from sysid.io.signal_map import parse_signal_map

    return read_mcap(path, parse_signal_map(signals), "log_time").fast_path


def _assert_exact(rec, vals, t):
    assert rec.metadata.start_time_ns == int(t[0])
    np.testing.assert_array_equal(rec.time_ns, t)
    # index: seconds from the first sample, from exact int64 differences
    np.testing.assert_allclose(rec.signals.index.to_numpy(), (t - t[0]) / 1e9, rtol=0, atol=0)
    for k, v in vals.items():
        np.testing.assert_array_equal(rec.signals[k].to_numpy(), v, err_msg=k)
    assert rec.metadata.resampling["method"] == "none"
    assert rec.fs == pytest.approx(1000.0, rel=1e-12)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
@pytest.mark.parametrize("chunked", [True, False])
def test_bundled_json_round_trip(tmp_path, mk, compression, chunked):
    vals = mk.values(N)
    t = mk.stamps(N)
    p = mk.bundled(tmp_path / "b.mcap", vals, compression=compression, chunked=chunked)
    rec = load(p)
    _assert_exact(rec, vals, t)
    assert list(rec.signals.columns) == list(mk.SIGNALS)
    assert all(_fast(p).values())
    md = rec.metadata
    assert (md.system, md.experiment, md.i_mot) == ("epas", "closed_loop", 15.5)
    assert md.controller_spec() == mk.CONTROLLER
    assert md.generator == "sysid simulate --test"
    assert md.units["omega_p"] == "rad/s"
    assert md.format == "mcap" and md.time_source == "log_time"
    assert md.warnings == ()


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
@pytest.mark.parametrize("chunked", [True, False])
def test_per_topic_json_round_trip(tmp_path, mk, compression, chunked):
    vals = mk.values(N, ("M_mot", "theta_p", "omega_p"))
    p = mk.per_topic_json(tmp_path / "j.mcap", vals, compression=compression, chunked=chunked)
    _assert_exact(load(p), vals, mk.stamps(N))
    assert all(_fast(p).values())


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_per_topic_ros2_round_trip(tmp_path, mk, compression):
    vals = mk.values(N, ("M_mot", "theta_p", "omega_p", "M_tb"))
    p = mk.per_topic_ros2(tmp_path / "r.mcap", vals, compression=compression)
    rec = load(p)
    _assert_exact(rec, vals, mk.stamps(N))
    assert rec.metadata.i_mot == 15.5
    assert all(_fast(p).values())


def test_ros2_fast_path_agrees_with_library_decoder(tmp_path, mk):
    """Tier b: the numpy CDR decode equals mcap_ros2's own decoder message by message."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    vals = mk.values(300, ("theta_p",))
    p = mk.per_topic_ros2(tmp_path / "r.mcap", vals)
    with open(p, "rb") as f:
        ref = [m.data for *_, m in make_reader(f, decoder_factories=[DecoderFactory()])
               .iter_decoded_messages()]
    np.testing.assert_array_equal(load(p).signals["theta_p"].to_numpy(), np.array(ref))


def test_joint_state_fields_and_header_stamp(tmp_path, mk):
    n = 400
    v = mk.values(n, ("a", "b", "c"))
    t = mk.stamps(n)
    header_t = t - 250_000  # stamped 0.25 ms before logging
    p = mk.joint_states(tmp_path / "js.mcap", v["a"], v["b"], v["c"], t=t, header_t=header_t)
    smap = {"theta_p": "/joint_states:position[0]", "omega_p": "/joint_states:velocity[0]",
            "M_mot": {"source": "/joint_states:effort[0]", "scale": 2.0, "offset": -1.0}}
    rec = load(p, smap)
    np.testing.assert_array_equal(rec.time_ns, t)
    np.testing.assert_array_equal(rec.signals["theta_p"].to_numpy(), v["a"])
    np.testing.assert_array_equal(rec.signals["omega_p"].to_numpy(), v["b"])
    np.testing.assert_allclose(rec.signals["M_mot"].to_numpy(), 2.0 * v["c"] - 1.0,
                               rtol=0, atol=1e-12)
    rec_h = load(p, smap, time_source="header")
    np.testing.assert_array_equal(rec_h.time_ns, header_t)
    assert rec_h.metadata.time_source == "header"
    # second joint: constant 1.0 velocity -> fixed-layout path must pick the right element
    rec2 = load(p, {"omega_p": "/joint_states:velocity[1]", "M_mot": "/joint_states:effort[1]"})
    assert (rec2.signals["omega_p"] == 1.0).all() and (rec2.signals["M_mot"] == 2.0).all()
    assert _fast(p, smap) == {"theta_p": True, "omega_p": True, "M_mot": True}
    with pytest.raises(MissingSignalError, match=r"position\[2 items\]"):
        load(p, {"theta_p": "/joint_states:position[5]"})


def test_protobuf_round_trip(tmp_path, mk):
    vals = mk.values(300, ("theta_p", "M_mot"))
    p = mk.protobuf(tmp_path / "pb.mcap", vals)
    rec = load(p, {"theta_p": "/pb/theta_p:value", "M_mot": "/pb/M_mot:value"})
    _assert_exact(rec, vals, mk.stamps(300))


def test_publish_time_and_out_of_order(tmp_path, mk):
    n = 300
    vals = mk.values(n, ("theta_p",))
    t = mk.stamps(n)
    order = np.arange(n)
    order[[10, 11]] = order[[11, 10]]  # two messages logged out of order
    pub = t - 123
    p = mk.bundled(tmp_path / "o.mcap", {"theta_p": vals["theta_p"][order]}, t=t[order],
                   publish=pub[order])
    rec = load(p)
    np.testing.assert_array_equal(rec.time_ns, t)
    np.testing.assert_array_equal(rec.signals["theta_p"].to_numpy(), vals["theta_p"])
    assert any("out-of-order" in w for w in rec.metadata.warnings)
    rec_p = load(p, time_source="publish_time")
    np.testing.assert_array_equal(rec_p.time_ns, pub)


def test_generic_json_paths_and_ints(tmp_path, mk):
    """Nested field paths go through the per-message path; int values are accepted."""
    from mcap.writer import Writer

    n = 200
    t = mk.stamps(n)
    p = tmp_path / "nested.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/state", "json", sid)
        for i in range(n):
            w.add_message(cid, int(t[i]), json.dumps(
                {"pinion": {"angle": [i, 0.5 * i]}, "torque": i // 3}).encode(), int(t[i]))
        w.finish()
    smap = {"theta_p": "/state:pinion.angle[1]", "M_tb": "/state:torque"}
    rec = load(p, smap)
    assert _fast(p, {"M_tb": "/state:torque"}) == {"M_tb": True}
    assert _fast(p, smap) == {"theta_p": False, "M_tb": False}  # same channel, one decode
    np.testing.assert_array_equal(rec.signals["theta_p"].to_numpy(), 0.5 * np.arange(n))
    np.testing.assert_array_equal(rec.signals["M_tb"].to_numpy(), np.arange(n) // 3)


def test_signal_subset_and_default_layout_priority(tmp_path, mk):
    vals = mk.values(200)
    p = mk.bundled(tmp_path / "b.mcap", vals)
    rec = load(p, ["theta_p", "M_mot"])
    assert list(rec.signals.columns) == ["M_mot", "theta_p"]


def test_missing_topic_and_field_list_contents(tmp_path, mk):
    vals = mk.values(100, ("theta_p", "M_mot"))
    p = mk.bundled(tmp_path / "b.mcap", vals)
    with pytest.raises(MissingSignalError, match=r"/nope.*contains /steering \(json"):
        load(p, {"theta_p": "/nope:x"})
    with pytest.raises(MissingSignalError, match=r"'omega' not in the messages.*theta_p, M_mot"):
        load(p, {"theta_p": "/steering:omega"})
    with pytest.raises(SignalMapError):
        load(p, {"theta_p": "no_colon_here"})
    with pytest.raises(SignalMapError):
        load(p, {"theta_p": "/steering:theta_p", "fs": 100.0})


def test_no_project_signal_names_what_is_there(tmp_path, mk):
    p = mk.protobuf(tmp_path / "pb.mcap", mk.values(50, ("x",)))
    with pytest.raises(MissingSignalError, match=r"/pb/x \(protobuf, google.protobuf.Double"):
        load(p)


def test_unknown_encoding(tmp_path, mk):
    from mcap.writer import Writer

    p = tmp_path / "u.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "mystery", b"")
        cid = w.register_channel("/s", "msgpack", sid)
        for i in range(10):
            w.add_message(cid, mk.T0 + i * mk.PERIOD, b"\x01\x02", mk.T0)
        w.finish()
    with pytest.raises(LogFormatError, match=r"unknown message encoding 'msgpack'"):
        load(p, {"theta_p": "/s:data"})


def test_nan_and_constant_stamps_are_errors(tmp_path, mk):
    v = mk.values(100, ("theta_p",))
    v["theta_p"][40:45] = np.nan
    p = mk.bundled(tmp_path / "nan.mcap", v)
    with pytest.raises(LogFormatError, match=r"theta_p.*5 NaN/inf values \(first run of 5 from "
                                             r"sample 40\)"):
        load(p)
    p2 = mk.bundled(tmp_path / "c.mcap", mk.values(50, ("theta_p",)),
                    t=np.full(50, mk.T0, dtype=np.int64))
    with pytest.raises(LogFormatError, match="constant"):
        load(p2)


def test_input_never_modified(tmp_path, mk):
    p = mk.bundled(tmp_path / "b.mcap", mk.values(300), compression="none")
    before = hashlib.sha256(p.read_bytes()).hexdigest()
    mtime = p.stat().st_mtime_ns
    load(p)
    assert hashlib.sha256(p.read_bytes()).hexdigest() == before
    assert p.stat().st_mtime_ns == mtime


def test_per_topic_json_and_ros2_agree_with_bundled(tmp_path, mk):
    """The three project layouts of the same data load to the same Recording."""
    vals = mk.values(250)
    recs = [load(mk.bundled(tmp_path / "a.mcap", vals)),
            load(mk.per_topic_json(tmp_path / "b.mcap", vals)),
            load(mk.per_topic_ros2(tmp_path / "c.mcap", vals))]
    for r in recs[1:]:
        assert r.signals.equals(recs[0].signals)
        np.testing.assert_array_equal(r.time_ns, recs[0].time_ns)


@pytest.mark.parametrize("layout", ["bundled", "per_topic_json", "per_topic_ros2"])
def test_two_process_split_equals_serial(tmp_path, mk, force_split, layout):
    """Large files are decoded by two processes; the result must not depend on it."""
    from sysid.io import mcap_load

    vals = mk.values(900, ("M_mot", "theta_p", "omega_p"))
    p = getattr(mk, layout)(tmp_path / "x.mcap", vals, chunk_size=2048)
    serial = load(p)
    force_split()
    assert mcap_load.can_split(str(p))
    split = load(p)
    assert split.signals.equals(serial.signals)
    np.testing.assert_array_equal(split.time_ns, serial.time_ns)
    _assert_exact(split, vals, mk.stamps(900))


def test_two_process_split_child_failure_falls_back(tmp_path, mk, monkeypatch,
                                                    force_split):
    import os

    from sysid.io import mcap_load

    vals = mk.values(900, ("theta_p",))
    p = mk.bundled(tmp_path / "x.mcap", vals, chunk_size=2048)
    parent = os.getpid()
    real = mcap_load.read_mcap_contents

    def failing_in_child(*args, **kw):
        if os.getpid() != parent:
            raise RuntimeError("child dies")
        return real(*args, **kw)

    force_split()
    monkeypatch.setattr(mcap_load, "read_mcap_contents", failing_in_child)
    _assert_exact(load(p), vals, mk.stamps(900))


@pytest.mark.parametrize("layout", ["bundled", "per_topic_json", "per_topic_ros2"])
@pytest.mark.parametrize("message_index", [True, False])
def test_project_writer_layouts_exact(tmp_path, layout, message_index):
    """Files of the project's own writer (sysid.io.mcap_writer) load exactly, with metadata."""
    from sysid import simulation
    from sysid.io import mcap_writer

    result = simulation.simulate_epas_open_loop(sweep=simulation.Sweep(1.0, 20.0, 0.1, 0.5))
    p = mcap_writer.write_mcap(tmp_path / "sim.mcap", result, layout=layout,
                               compression="lz4", chunk_size=4096,
                               message_index=message_index)
    rec = load(p)
    cols = list(result.signals.columns)
    assert set(cols) <= set(rec.signals.columns)
    np.testing.assert_array_equal(rec.signals[cols].to_numpy(), result.signals.to_numpy())
    np.testing.assert_array_equal(rec.time_ns, result.log_times_ns())
    md = result.metadata()
    assert rec.metadata.system == md["system"] and rec.metadata.experiment == md["experiment"]
    assert rec.metadata.i_mot == float(md["i_mot"])
    assert rec.metadata.units["M_mot"] == "N*m" and not rec.metadata.warnings


def test_metadata_found_without_metadata_index(tmp_path, mk):
    from mcap.writer import IndexType, Writer

    p = tmp_path / "nomi.mcap"
    with open(p, "wb") as f:
        w = Writer(f, index_types=IndexType.CHUNK)
        w.start()
        sid = w.register_schema("s", "jsonschema", b"{}")
        cid = w.register_channel("/steering", "json", sid)
        w.add_metadata("steering-sysid", mk.METADATA)
        for i in range(50):
            t = mk.T0 + i * mk.PERIOD
            w.add_message(cid, t, json.dumps({"theta_p": i * 0.5}).encode(), t)
        w.finish()
    rec = load(p)
    assert rec.metadata.system == "epas" and rec.metadata.controller_spec() == mk.CONTROLLER
    np.testing.assert_array_equal(rec.signals["theta_p"], 0.5 * np.arange(50))


@pytest.mark.parametrize("order", ["<", ">"])
def test_cdr_float64_either_byte_order(tmp_path, mk, order):
    """The encapsulation header decides the byte order (00 01 little, 00 00 big endian)."""
    import struct

    from mcap.writer import Writer

    vals = mk.values(300, ("theta_p",))["theta_p"]
    p = tmp_path / "be.mcap"
    header = b"\x00\x01\x00\x00" if order == "<" else b"\x00\x00\x00\x00"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2")
        sid = w.register_schema("std_msgs/msg/Float64", "ros2msg", b"float64 data")
        cid = w.register_channel("/steering/theta_p", "cdr", sid)
        for i, v in enumerate(vals.tolist()):
            t = mk.T0 + i * mk.PERIOD
            w.add_message(cid, t, header + struct.pack(order + "d", v), t)
        w.finish()
    np.testing.assert_array_equal(load(p).signals["theta_p"].to_numpy(), vals)
    assert _fast(p) == {"theta_p": True}
