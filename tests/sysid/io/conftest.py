"""MCAP test files written with the official writers (mcap, mcap_ros2, mcap_protobuf)."""

from __future__ import annotations

import json
import types
from pathlib import Path

import numpy as np
import pytest

T0 = 1_765_432_100_123_456_789  # ns; odd digits so float64 epoch seconds would lose them
PERIOD = 1_000_000  # 1 kHz
SIGNALS = ("M_mot", "theta_p", "omega_p", "M_tb", "omega_s", "M_d", "theta_p_ref")
CONTROLLER = {"type": "ClassicalPosition", "beta0": 1.5, "beta1": 20.0, "beta2": 0.1}
METADATA = {
    "system": "epas", "experiment": "closed_loop", "i_mot": "15.5",
    "controller": json.dumps(CONTROLLER),
    "units": json.dumps({"M_mot": "Nm", "theta_p": "rad", "omega_p": "rad/s", "M_tb": "Nm",
                         "omega_s": "rad/s", "M_d": "Nm", "theta_p_ref": "rad"}),
    "generator": "sysid simulate --test",
}
FLOAT64_MSGDEF = "float64 data"
JOINTSTATE_MSGDEF = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""


def values(n: int, names=SIGNALS, seed: int = 3) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((n, len(names))) * np.logspace(-3, 2, len(names))
    return {k: data[:, i] for i, k in enumerate(names)}


def stamps(n: int, t0: int = T0) -> np.ndarray:
    return t0 + PERIOD * np.arange(n, dtype=np.int64)


def _compression(name: str):
    from mcap.writer import CompressionType

    return {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE}[name]


def write_bundled(path: Path, vals: dict, t=None, *, compression="zstd", chunked=True,
                  chunk_size=4096, metadata=METADATA, publish=None) -> Path:
    from mcap.writer import Writer

    n = len(next(iter(vals.values())))
    t = stamps(n) if t is None else t
    publish = t if publish is None else publish
    with open(path, "wb") as f:
        w = Writer(f, compression=_compression(compression), use_chunking=chunked,
                   chunk_size=chunk_size)
        w.start()
        sid = w.register_schema("steering", "jsonschema", b'{"type": "object"}')
        cid = w.register_channel("/steering", "json", sid)
        if metadata is not None:
            w.add_metadata("steering-sysid", metadata)
        cols = {k: v.tolist() for k, v in vals.items()}
        for i in range(n):
            msg = {k: cols[k][i] for k in vals}
            w.add_message(cid, int(t[i]), json.dumps(msg).encode(), int(publish[i]))
        w.finish()
    return path


def write_per_topic_json(path: Path, vals: dict, t=None, *, compression="zstd", chunked=True,
                         chunk_size=4096, metadata=METADATA) -> Path:
    from mcap.writer import Writer

    n = len(next(iter(vals.values())))
    t = stamps(n) if t is None else t
    with open(path, "wb") as f:
        w = Writer(f, compression=_compression(compression), use_chunking=chunked,
                   chunk_size=chunk_size)
        w.start()
        sid = w.register_schema("value", "jsonschema", b'{"type": "object"}')
        cids = {k: w.register_channel(f"/steering/{k}", "json", sid) for k in vals}
        if metadata is not None:
            w.add_metadata("steering-sysid", metadata)
        cols = {k: v.tolist() for k, v in vals.items()}
        for i in range(n):
            for k in vals:
                w.add_message(cids[k], int(t[i]), json.dumps({"value": cols[k][i]}).encode(),
                              int(t[i]))
        w.finish()
    return path


def write_per_topic_ros2(path: Path, vals: dict, t=None, *, compression="zstd",
                         chunk_size=4096, metadata=METADATA) -> Path:
    from mcap_ros2.writer import Writer

    n = len(next(iter(vals.values())))
    t = stamps(n) if t is None else t
    with open(path, "wb") as f:
        w = Writer(f, compression=_compression(compression), chunk_size=chunk_size)
        schema = w.register_msgdef("std_msgs/msg/Float64", FLOAT64_MSGDEF)
        if metadata is not None:
            w.add_metadata("steering-sysid", metadata)
        cols = {k: v.tolist() for k, v in vals.items()}
        for i in range(n):
            for k in vals:
                w.write_message(f"/steering/{k}", schema, {"data": cols[k][i]},
                                log_time=int(t[i]), publish_time=int(t[i]))
        w.finish()
    return path


def write_joint_states(path: Path, pos, vel, eff, t=None, header_t=None) -> Path:
    from mcap_ros2.writer import Writer

    n = len(pos)
    t = stamps(n) if t is None else t
    header_t = t if header_t is None else header_t
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=8192)
        schema = w.register_msgdef("sensor_msgs/msg/JointState", JOINTSTATE_MSGDEF)
        for i in range(n):
            ht = int(header_t[i])
            msg = {"header": {"stamp": {"sec": ht // 10**9, "nanosec": ht % 10**9},
                              "frame_id": "rack"},
                   "name": ["pinion", "motor"],
                   "position": [float(pos[i]), 0.0], "velocity": [float(vel[i]), 1.0],
                   "effort": [float(eff[i]), 2.0]}
            w.write_message("/joint_states", schema, msg, log_time=int(t[i]))
        w.finish()
    return path


def write_protobuf(path: Path, vals: dict, t=None, *, compression="zstd") -> Path:
    from google.protobuf.wrappers_pb2 import DoubleValue
    from mcap_protobuf.writer import Writer

    n = len(next(iter(vals.values())))
    t = stamps(n) if t is None else t
    with open(path, "wb") as f:
        w = Writer(f, compression=_compression(compression), chunk_size=4096)
        for i in range(n):
            for k, v in vals.items():
                w.write_message(f"/pb/{k}", DoubleValue(value=float(v[i])), log_time=int(t[i]),
                                publish_time=int(t[i]))
        w.finish()
    return path


@pytest.fixture
def force_split(monkeypatch):
    """A call that makes the MCAP loader split any file over two processes from then on:
    whatever its size, and in a pytest-xdist worker that still holds a thread of an
    earlier test (a Dask client's), beside which ``can_split`` rightly refuses to fork;
    the split itself is what is tested."""
    import threading

    from sysid.io import mcap_load

    def force() -> None:
        monkeypatch.setattr(mcap_load, "PARALLEL_MIN_BYTES", 0)
        monkeypatch.setattr(threading, "active_count", lambda: 1)

    return force


@pytest.fixture(scope="session")
def mk():
    """The writers and constants above, as one namespace."""
    return types.SimpleNamespace(
        T0=T0, PERIOD=PERIOD, SIGNALS=SIGNALS, METADATA=METADATA, CONTROLLER=CONTROLLER,
        JOINTSTATE_MSGDEF=JOINTSTATE_MSGDEF,
        values=values, stamps=stamps, bundled=write_bundled, per_topic_json=write_per_topic_json,
        per_topic_ros2=write_per_topic_ros2, joint_states=write_joint_states,
        protobuf=write_protobuf)
