"""Broken files: truncation recovers every complete chunk; corruption only raises typed errors.

Tier d (properties, hypothesis), bounded in examples and time.
"""

from __future__ import annotations

import io
import logging

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sysid.errors import LogFormatError, MissingSignalError, SysidError
from sysid.io import load

N = 400


@pytest.fixture(scope="module")
def bundled_file(tmp_path_factory, mk):
    tmp = tmp_path_factory.mktemp("broken")
    vals = mk.values(N, ("M_mot", "theta_p"))
    path = mk.bundled(tmp / "b.mcap", vals, chunk_size=2048)
    data = path.read_bytes()
    from mcap.reader import make_reader

    summary = make_reader(io.BytesIO(data)).get_summary()
    # (end offset of each chunk, messages in it), in file order
    chunks = []
    for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        n = 0
        for off in ci.message_index_offsets.values():
            length = int.from_bytes(data[off + 11:off + 15], "little")
            n += length // 16
        chunks.append((ci.chunk_start_offset + ci.chunk_length, n))
    assert len(chunks) > 10
    return data, vals, chunks


@pytest.fixture(scope="module")
def unchunked_file(tmp_path_factory, mk):
    tmp = tmp_path_factory.mktemp("broken_u")
    vals = mk.values(150, ("theta_p", "M_mot"))
    return mk.per_topic_json(tmp / "u.mcap", vals, chunked=False).read_bytes()


def _expected_rows(chunks, cut):
    return sum(n for end, n in chunks if end <= cut)


def _load_bytes(tmp_path, data, name="x.mcap", **kw):
    p = tmp_path / name
    p.write_bytes(data)
    return load(p, **kw)


@settings(max_examples=40, deadline=3000, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frac=st.floats(0.0, 1.0))
def test_truncation_recovers_every_complete_chunk(tmp_path, bundled_file, frac):
    data, vals, chunks = bundled_file
    cut = 8 + int(frac * (len(data) - 9))
    expected = _expected_rows(chunks, cut)
    if expected < 2:
        with pytest.raises((LogFormatError, MissingSignalError)):
            _load_bytes(tmp_path, data[:cut])
        return
    rec = _load_bytes(tmp_path, data[:cut])
    assert len(rec) == expected
    for k, v in vals.items():
        np.testing.assert_array_equal(rec.signals[k].to_numpy(), v[:expected])
    assert rec.metadata.warnings, "recovery must be reported"


def test_truncated_mid_chunk_warns_how_much(tmp_path, bundled_file, caplog):
    data, vals, chunks = bundled_file
    cut = (chunks[5][0] + chunks[6][0]) // 2
    with caplog.at_level(logging.WARNING, logger="sysid.io"):
        rec = _load_bytes(tmp_path, data[:cut])
    assert len(rec) == sum(n for _, n in chunks[:6])
    msg = " ".join(rec.metadata.warnings)
    assert "recovered 6 complete chunks" in msg and "truncated" in msg
    assert any("recovered 6 complete chunks" in r.getMessage() for r in caplog.records)


@settings(max_examples=60, deadline=3000, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 255)), min_size=1,
                      max_size=4))
def test_byte_flips_raise_only_typed_errors(tmp_path, bundled_file, flips):
    data, vals, _ = bundled_file
    buf = bytearray(data)
    for frac, x in flips:
        buf[int(frac * (len(buf) - 1))] ^= x
    try:
        rec = _load_bytes(tmp_path, bytes(buf))
    except SysidError:
        return
    # a load that succeeds returns the right shape of data (corruption caught by CRCs)
    assert set(rec.signals.columns) <= set(vals)
    assert len(rec) >= 2


@settings(max_examples=40, deadline=3000, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frac=st.floats(0.0, 1.0), x=st.integers(1, 255))
def test_byte_flip_in_unchunked_file(tmp_path, unchunked_file, frac, x):
    buf = bytearray(unchunked_file)
    buf[int(frac * (len(buf) - 1))] ^= x
    try:
        _load_bytes(tmp_path, bytes(buf))
    except SysidError:
        pass


@settings(max_examples=25, deadline=3000, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frac=st.floats(0.0, 1.0))
def test_truncated_unchunked_file(tmp_path, unchunked_file, frac):
    cut = int(frac * len(unchunked_file))
    try:
        rec = _load_bytes(tmp_path, unchunked_file[:cut])
    except SysidError:
        return
    assert len(rec) >= 2


def test_empty_garbage_and_wrong_magic(tmp_path):
    with pytest.raises(LogFormatError, match="empty file"):
        _load_bytes(tmp_path, b"", "e.mcap")
    with pytest.raises(LogFormatError, match="no MCAP magic"):
        _load_bytes(tmp_path, b"\x00\x01garbage" * 10, "g.mcap")
    with pytest.raises(LogFormatError, match="unknown format"):
        _load_bytes(tmp_path, bytes(range(256)) * 4, "g.bin")
    with pytest.raises(LogFormatError, match="cannot read"):
        load(tmp_path / "does_not_exist.mcap")


def test_corrupt_chunk_names_file_and_offset(tmp_path, bundled_file):
    data, _, chunks = bundled_file
    buf = bytearray(data)
    pos = chunks[3][0] - 20  # inside the compressed records of chunk 4
    buf[pos] ^= 0xFF
    p = tmp_path / "c.mcap"
    p.write_bytes(bytes(buf))
    with pytest.raises(LogFormatError, match=r"c\.mcap: chunk at byte \d+"):
        load(p)


@pytest.fixture(scope="module", params=["ros2-lz4", "json-uncompressed", "ros2-zstd-small"])
def other_file(request, tmp_path_factory, mk):
    tmp = tmp_path_factory.mktemp("broken_o")
    vals = mk.values(200, ("theta_p", "M_mot"))
    if request.param == "ros2-lz4":
        p = mk.per_topic_ros2(tmp / "r.mcap", vals, compression="lz4", chunk_size=1024)
    elif request.param == "json-uncompressed":
        p = mk.per_topic_json(tmp / "j.mcap", vals, compression="none", chunk_size=1024)
    else:
        p = mk.per_topic_ros2(tmp / "z.mcap", vals, compression="zstd", chunk_size=512)
    return p.read_bytes(), vals


@settings(max_examples=40, deadline=3000, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(1, 255)), min_size=1,
                      max_size=3), cut=st.floats(0.5, 1.0))
def test_flips_and_cuts_other_layouts(tmp_path, other_file, flips, cut):
    data, vals = other_file
    buf = bytearray(data[:max(9, int(cut * len(data)))])
    for frac, x in flips:
        buf[int(frac * (len(buf) - 1))] ^= x
    try:
        rec = _load_bytes(tmp_path, bytes(buf))
    except SysidError:
        return
    n = len(rec)
    assert n >= 2 and set(rec.signals.columns) <= set(vals)
