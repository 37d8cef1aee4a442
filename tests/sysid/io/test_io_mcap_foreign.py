"""Foreign MCAP files: every option set of the official writers loads exactly (tier a/b).

The files are written by the official writers (``mcap.writer.Writer``, ``mcap_ros2.writer``,
``mcap_protobuf.writer``) in the layouts the default signal map reads (bundled JSON
``/steering``, per-topic JSON ``/steering/<signal>`` ``value``, ROS 2 std_msgs/msg/Float64
``data``, protobuf DoubleValue ``value``), with each container option of
``mcap.writer.Writer``: chunking, compression, chunk size, index types, repeated channel and
schema records in the summary, statistics, summary offsets and CRCs.  The ROS 2 and protobuf
writers expose only chunk size, compression and CRCs; the other options are given to the
``mcap`` writer they wrap.  Values and stamps must come back bit for bit.
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest
from mcap.writer import CompressionType, IndexType

from sysid.errors import LogFormatError, MissingSignalError
from sysid.io import load

N = 300  # samples per signal, 1 kHz
NAMES = ("M_mot", "theta_p", "omega_p", "M_tb")
SMALL = 1024  # bytes: many chunks even for a few hundred messages

#: option sets of mcap.writer.Writer (keyword arguments as the writer spells them)
OPTION_SETS = {
    "defaults": {},
    "unchunked": {"use_chunking": False},
    "zstd_small_chunks": {"compression": CompressionType.ZSTD, "chunk_size": SMALL},
    "lz4_small_chunks": {"compression": CompressionType.LZ4, "chunk_size": SMALL},
    "uncompressed_small_chunks": {"compression": CompressionType.NONE, "chunk_size": SMALL},
    "no_index": {"index_types": IndexType.NONE, "chunk_size": SMALL},
    "chunk_index_only": {"index_types": IndexType.CHUNK, "chunk_size": SMALL},
    "message_index_only": {"index_types": IndexType.MESSAGE, "chunk_size": SMALL},
    "no_repeated_channels": {"repeat_channels": False, "chunk_size": SMALL},
    "no_repeated_schemas": {"repeat_schemas": False, "chunk_size": SMALL},
    "no_repeated_records": {"repeat_channels": False, "repeat_schemas": False,
                            "chunk_size": SMALL},
    "no_repeated_records_unchunked": {"repeat_channels": False, "repeat_schemas": False,
                                      "use_chunking": False},
    "no_repeated_records_chunk_index_only": {"repeat_channels": False,
                                             "repeat_schemas": False,
                                             "index_types": IndexType.CHUNK,
                                             "chunk_size": SMALL},
    "no_statistics": {"use_statistics": False, "chunk_size": SMALL},
    "no_summary_offsets": {"use_summary_offsets": False, "chunk_size": SMALL},
    "no_statistics_no_summary_offsets": {"use_statistics": False,
                                         "use_summary_offsets": False, "chunk_size": SMALL},
    "data_crcs": {"enable_data_crcs": True, "chunk_size": SMALL},
    "data_crcs_unchunked": {"enable_data_crcs": True, "use_chunking": False},
    "no_crcs": {"enable_crcs": False, "chunk_size": SMALL},
    "bare": {"index_types": IndexType.NONE, "repeat_channels": False,
             "repeat_schemas": False, "use_statistics": False, "use_summary_offsets": False,
             "compression": CompressionType.LZ4, "chunk_size": SMALL},
}
#: the options the ROS 2 and protobuf writers take themselves
OWN_OPTIONS = ("chunk_size", "compression", "enable_crcs")


def _data(mk):
    return mk.values(N, NAMES, seed=16), mk.stamps(N)


def _with_options(monkeypatch, module, options: dict) -> dict:
    """Give the ``mcap`` writer inside ``module`` the options its wrapper does not expose."""
    from mcap.writer import Writer

    extra = {k: v for k, v in options.items() if k not in OWN_OPTIONS}
    if extra:
        monkeypatch.setattr(module, "McapWriter", functools.partial(Writer, **extra))
    return {k: v for k, v in options.items() if k in OWN_OPTIONS}


def write_json(path, vals, t, metadata, options: dict, *, bundled: bool):
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f, **options)
        w.start(profile="", library="test")
        sid = w.register_schema("steering", "jsonschema", b'{"type": "object"}')
        if bundled:
            cids = {None: w.register_channel("/steering", "json", sid)}
        else:
            cids = {k: w.register_channel(f"/steering/{k}", "json", sid) for k in vals}
        w.add_metadata("steering-sysid", metadata)
        cols = {k: v.tolist() for k, v in vals.items()}
        for i in range(len(t)):
            if bundled:
                msgs = [(cids[None], {k: cols[k][i] for k in vals})]
            else:
                msgs = [(cids[k], {"value": cols[k][i]}) for k in vals]
            for cid, msg in msgs:
                w.add_message(cid, int(t[i]), json.dumps(msg).encode(), int(t[i]), sequence=i)
        w.finish()


def write_ros2(path, vals, t, metadata, options: dict, monkeypatch):
    import mcap_ros2.writer

    own = _with_options(monkeypatch, mcap_ros2.writer, options)
    with open(path, "wb") as f:
        w = mcap_ros2.writer.Writer(f, **own)
        schema = w.register_msgdef("std_msgs/msg/Float64", "float64 data")
        w.add_metadata("steering-sysid", metadata)
        cols = {k: v.tolist() for k, v in vals.items()}
        for i in range(len(t)):
            for k in vals:
                w.write_message(f"/steering/{k}", schema, {"data": cols[k][i]},
                                log_time=int(t[i]), publish_time=int(t[i]), sequence=i)
        w.finish()


def write_protobuf(path, vals, t, metadata, options: dict, monkeypatch):
    import mcap_protobuf.writer
    from google.protobuf.wrappers_pb2 import DoubleValue

    own = _with_options(monkeypatch, mcap_protobuf.writer, options)
    with open(path, "wb") as f:
        w = mcap_protobuf.writer.Writer(f, **own)
        w.add_metadata("steering-sysid", metadata)
        cols = {k: v.tolist() for k, v in vals.items()}
        for i in range(len(t)):
            for k in vals:
                w.write_message(f"/steering/{k}", DoubleValue(value=cols[k][i]),
                                log_time=int(t[i]), publish_time=int(t[i]), sequence=i)
        w.finish()


def _assert_exact(rec, vals, t):
    np.testing.assert_array_equal(rec.time_ns, t)
    assert rec.metadata.start_time_ns == int(t[0])
    assert list(rec.signals.columns) == list(vals)
    for k, v in vals.items():
        np.testing.assert_array_equal(rec.signals[k].to_numpy(), v, err_msg=k)
    assert rec.metadata.resampling["method"] == "none"
    assert rec.fs == pytest.approx(1000.0, rel=1e-12, abs=0)


@pytest.mark.parametrize("options", OPTION_SETS.values(), ids=OPTION_SETS.keys())
@pytest.mark.parametrize("layout", ["bundled_json", "per_topic_json", "ros2", "protobuf"])
def test_official_writer_options_load_exactly(tmp_path, mk, monkeypatch, layout, options):
    vals, t = _data(mk)
    p = tmp_path / f"{layout}.mcap"
    if layout == "bundled_json":
        write_json(p, vals, t, mk.METADATA, options, bundled=True)
    elif layout == "per_topic_json":
        write_json(p, vals, t, mk.METADATA, options, bundled=False)
    elif layout == "ros2":
        write_ros2(p, vals, t, mk.METADATA, options, monkeypatch)
    else:
        write_protobuf(p, vals, t, mk.METADATA, options, monkeypatch)
    rec = load(p)
    _assert_exact(rec, vals, t)
    assert rec.metadata.warnings == ()
    assert (rec.metadata.system, rec.metadata.i_mot) == ("epas", 15.5)


@pytest.mark.parametrize(("name", "complete"), [
    ("defaults", True), ("no_statistics", True), ("no_repeated_channels", False),
    ("no_repeated_schemas", False), ("no_repeated_records", False)])
def test_summary_without_channel_or_schema_records_is_detected(tmp_path, mk, name, complete):
    """The indexed fast path is kept exactly when the summary repeats every record."""
    from mcap.reader import SeekingReader

    from sysid.io.mcap_container import summary_is_complete

    vals, t = _data(mk)
    p = tmp_path / "x.mcap"
    write_json(p, vals, t, mk.METADATA, OPTION_SETS[name], bundled=False)
    with open(p, "rb") as f:
        summary = SeekingReader(f).get_summary()
    assert summary_is_complete(summary) is complete


@pytest.mark.parametrize("layout", ["bundled_json", "ros2"])
def test_two_process_split_without_repeated_records(tmp_path, mk, monkeypatch,
                                                    force_split, layout):
    """Channels declared only in the first chunks: the split must not lose the later ones."""
    from sysid.io import mcap_load

    vals, t = mk.values(900, NAMES, seed=5), mk.stamps(900)
    options = OPTION_SETS["no_repeated_records"]
    p = tmp_path / "x.mcap"
    if layout == "ros2":
        write_ros2(p, vals, t, mk.METADATA, options, monkeypatch)
    else:
        write_json(p, vals, t, mk.METADATA, options, bundled=True)
    force_split()
    assert mcap_load.can_split(str(p))
    _assert_exact(load(p), vals, t)


def _write_ros1(path, *, with_json: bool):
    """A foreign file: ``/steering`` in ROS 1 encoding (std_msgs/Float64), optionally with a
    per-topic JSON ``/steering/theta_p`` beside it."""
    import struct

    from mcap.writer import Writer

    t = 1_000_000_000 + 1_000_000 * np.arange(200, dtype=np.int64)
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("std_msgs/Float64", "ros1msg", b"float64 data")
        ros1 = w.register_channel("/steering", "ros1", sid)
        js = w.register_channel("/steering/theta_p", "json", 0) if with_json else None
        for i, ti in enumerate(t.tolist()):
            w.add_message(ros1, ti, struct.pack("<d", 0.5 * i), ti)
            if with_json:
                w.add_message(js, ti, json.dumps({"value": 0.25 * i}).encode(), ti)
        w.finish()
    return t


def test_default_map_unsupported_encoding_asks_for_a_signal_map(tmp_path):
    p = tmp_path / "ros1.mcap"
    _write_ros1(p, with_json=False)
    with pytest.raises(MissingSignalError) as exc:
        load(p)
    msg = str(exc.value)
    assert "\n" not in msg
    assert "/steering is 'ros1', which the loader does not decode" in msg
    assert "the file contains /steering (ros1, std_msgs/Float64, 200 messages)" in msg
    assert "--signals MAP" in msg and "json, cdr (ROS 2) or protobuf" in msg


def test_default_map_skips_unsupported_topic_and_says_so(tmp_path):
    p = tmp_path / "mixed.mcap"
    t = _write_ros1(p, with_json=True)
    rec = load(p)
    assert list(rec.signals.columns) == ["theta_p"]
    np.testing.assert_array_equal(rec.signals["theta_p"].to_numpy(), 0.25 * np.arange(200))
    np.testing.assert_array_equal(rec.time_ns, t)
    assert any("/steering is 'ros1'" in w and "skipped" in w for w in rec.metadata.warnings)


def test_user_map_on_unsupported_encoding_is_a_format_error(tmp_path):
    p = tmp_path / "ros1.mcap"
    _write_ros1(p, with_json=False)
    with pytest.raises(LogFormatError, match=r"unknown message encoding 'ros1' \(schema "
                                             r"'std_msgs/Float64', 'ros1msg'\); expected json"):
        load(p, {"theta_p": "/steering:data"})


def test_cdr_without_schema_record_names_what_is_missing(tmp_path):
    """A ROS 2 channel whose schema id points nowhere (no Schema record): say so."""
    from mcap.writer import Writer

    p = tmp_path / "noschema.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        w.start()
        cid = w.register_channel("/steering/theta_p", "cdr", 0)
        for i in range(10):
            w.add_message(cid, 10**9 + i * 10**6, b"\x00\x01\x00\x00" + bytes(8), 10**9)
        w.finish()
    with pytest.raises(LogFormatError, match="cdr messages need a schema in encoding "
                                             "'ros2msg'; the channel has no schema record"):
        load(p)


@pytest.mark.parametrize(("signals", "kwargs", "quoted"), [
    ({"theta_p": {"source": "/a:x", "scale": np.float64("nan")}}, {}, "got nan"),
    ({"theta_p": "/a:x", "fs": np.float64(-123.0)}, {}, "got -123.0"),
    ({"theta_p": "/a:x", "time": np.float64(123.0)}, {}, "got 123.0"),
    (None, {"rate_hz": np.float64(-123.0)}, "got -123.0"),
])
def test_messages_quote_numbers_plainly(tmp_path, mk, signals, kwargs, quoted):
    from sysid.errors import SysidError

    vals, t = _data(mk)
    p = tmp_path / "x.mcap"
    write_json(p, vals, t, mk.METADATA, {}, bundled=True)
    with pytest.raises(SysidError) as exc:
        load(p, signals, **kwargs)
    assert quoted in str(exc.value) and "np." not in str(exc.value)


def test_plain():
    from sysid.io.messages import plain

    assert plain(np.float64(123.0)) == "123.0"
    assert plain((np.float64(1.5), np.int64(2))) == "(1.5, 2)"
    assert plain(np.array([1.0, 2.5])) == "[1.0, 2.5]"
    assert plain("x" * 100).endswith("...") and len(plain("x" * 100)) == 60
