"""sysid.io.mcap_writer: the three layouts open with the mcap library, decode to the simulation."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from sysid.errors import MissingSignalError, ParameterError
from sysid.io.mcap_writer import (
    METADATA_NAME,
    decoded_messages,
    read_metadata,
    write_mcap,
)
from sysid.simulation import Sweep, simulate_epas_open_loop, simulate_ffb_closed_loop


@pytest.fixture(scope="module")
def epas():
    return simulate_epas_open_loop(sweep=Sweep(1.0, 10.0, 0.8, 0.4), seed=3, generator="test epas")


@pytest.fixture(scope="module")
def ffb():
    return simulate_ffb_closed_loop(sweep=Sweep(1.0, 10.0, 0.8, 0.01), seed=3, generator="test ffb")


def _summary(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        return reader.get_header(), reader.get_summary()


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
@pytest.mark.parametrize("layout", ["bundled", "per_topic_json", "per_topic_ros2"])
@pytest.mark.parametrize("system", ["epas", "ffb"])
def test_layouts_open_and_decode_to_the_simulated_signals(
    tmp_path, epas, ffb, system, layout, compression
):
    res = epas if system == "epas" else ffb
    path = write_mcap(tmp_path / f"{system}.mcap", res, layout=layout, compression=compression)
    header, summary = _summary(path)
    n, cols = res.n_samples, list(res.signals.columns)
    assert summary is not None and summary.statistics is not None
    n_messages = n if layout == "bundled" else n * len(cols)
    assert summary.statistics.message_count == n_messages
    assert summary.statistics.message_start_time == res.start_time_ns > 0
    assert summary.statistics.message_end_time == res.start_time_ns + (n - 1) * 1_000_000
    expected_compression = "" if compression == "none" else compression
    assert summary.chunk_indexes and all(
        c.compression == expected_compression for c in summary.chunk_indexes
    )
    topics = {c.topic: c for c in summary.channels.values()}
    if layout == "bundled":
        assert set(topics) == {"/steering"}
    else:
        assert set(topics) == {f"/steering/{c}" for c in cols}
    for ch in topics.values():
        schema = summary.schemas[ch.schema_id]
        if layout == "per_topic_ros2":
            assert (ch.message_encoding, schema.encoding, schema.name) == (
                "cdr", "ros2msg", "std_msgs/msg/Float64")
            assert header.profile == "ros2"
        else:
            assert (ch.message_encoding, schema.encoding) == ("json", "jsonschema")
            json.loads(schema.data)
    # every message decodes (json / mcap_ros2 decoder) to exactly the simulated values
    decoded = decoded_messages(path)
    times = res.log_times_ns()
    for c in cols:
        key = f"/steering:{c}" if layout == "bundled" else (
            f"/steering/{c}:data" if layout == "per_topic_ros2" else f"/steering/{c}:value")
        np.testing.assert_array_equal(decoded[key], res.signals[c].to_numpy())
        tkey = "/steering:log_time" if layout == "bundled" else f"/steering/{c}:log_time"
        np.testing.assert_array_equal(decoded[tkey], times)
    # the metadata record of docs/architecture.md
    meta = read_metadata(path)
    assert meta == res.metadata()
    assert summary.metadata_indexes and summary.metadata_indexes[0].name == METADATA_NAME


def test_log_and_publish_times_and_sequence(tmp_path, ffb):
    path = write_mcap(tmp_path / "f.mcap", ffb, layout="per_topic_json")
    with open(path, "rb") as f:
        reader = make_reader(f)
        msgs = [(c.topic, m) for _, c, m in reader.iter_messages(topics=["/steering/M_mot"])]
    assert len(msgs) == ffb.n_samples
    for k, (_, m) in enumerate(msgs):
        assert m.log_time == m.publish_time == ffb.start_time_ns + k * 1_000_000
        assert m.sequence == k


def test_bundled_messages_follow_their_schema(tmp_path, epas):
    path = write_mcap(tmp_path / "b.mcap", epas, layout="bundled")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schema = json.loads(next(iter(summary.schemas.values())).data)
        for _, _, m in reader.iter_messages():
            msg = json.loads(m.data)
            assert list(msg) == schema["required"]
            assert all(isinstance(v, float | int) for v in msg.values())


def test_message_index_is_optional_and_readers_cope(tmp_path, epas):
    for layout in ("bundled", "per_topic_ros2"):
        with_idx = write_mcap(tmp_path / "a.mcap", epas, layout=layout)
        without = write_mcap(tmp_path / "b.mcap", epas, layout=layout, message_index=False)
        _, s1 = _summary(with_idx)
        _, s2 = _summary(without)
        assert all(c.message_index_offsets for c in s1.chunk_indexes)
        assert not any(c.message_index_offsets for c in s2.chunk_indexes)
        assert without.stat().st_size < with_idx.stat().st_size
        a, b = decoded_messages(with_idx), decoded_messages(without)
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_small_chunks_and_signal_subset(tmp_path, ffb):
    path = write_mcap(tmp_path / "s.mcap", ffb, layout="per_topic_ros2", chunk_size=4096,
                      signals=["theta_p_ref", "theta_p"])
    _, summary = _summary(path)
    assert len(summary.chunk_indexes) > 5
    d = decoded_messages(path)
    assert {k.split(":")[0] for k in d} == {"/steering/theta_p_ref", "/steering/theta_p"}
    assert json.loads(read_metadata(path)["units"]) == {"theta_p_ref": "rad", "theta_p": "rad"}
    np.testing.assert_array_equal(d["/steering/theta_p:data"], ffb.signals["theta_p"])


def test_bad_arguments_raise_typed_errors_and_leave_nothing(tmp_path, epas):
    with pytest.raises(ParameterError, match="layout"):
        write_mcap(tmp_path / "x.mcap", epas, layout="csv")
    with pytest.raises(ParameterError, match="compression"):
        write_mcap(tmp_path / "x.mcap", epas, compression="gzip")
    with pytest.raises(MissingSignalError, match="theta_p_ref"):
        write_mcap(tmp_path / "x.mcap", epas, signals=["theta_p_ref"])
    assert list(tmp_path.iterdir()) == []
