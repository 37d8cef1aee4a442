"""Write a simulated sweep experiment as an MCAP log, in the layouts users meet.

Layouts
-------
``"bundled"``
    One topic ``/steering``, one JSON message per sample holding every logged
    signal, ``{"M_mot": …, "theta_p": …, …}``, with a JSON schema.
``"per_topic_json"``
    One topic per signal, ``/steering/<signal>``, JSON ``{"value": …}``.
``"per_topic_ros2"``
    One topic per signal, ``/steering/<signal>``, ROS 2 ``std_msgs/msg/Float64``
    (CDR) written with ``mcap_ros2.writer``.

Every file carries one metadata record ``steering-sysid`` (docs/architecture.md: system,
experiment, i_mot, controller, controller_discretization, units, generator;
string values). ``log_time`` = ``publish_time`` = the sample's absolute time in
ns, exactly 1/fs apart and never 0; ``sequence`` is the sample index.
Chunks are zstd- or lz4-compressed (or not), with message indexes and a
complete summary section, so ``make_reader(f).get_summary()`` needs no scan.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Protocol

import mcap
import numpy as np
import orjson
import pandas as pd
from mcap.decoder import DecoderFactory
from mcap.records import Schema
from mcap.writer import CompressionType, IndexType, Writer

from sysid import __version__
from sysid.errors import MissingSignalError, ParameterError
from sysid.io.atomic import atomic_path
from sysid.io.raw import METADATA_NAME

LAYOUTS = ("bundled", "per_topic_json", "per_topic_ros2")
COMPRESSIONS = {
    "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE
}
#: Topic of the bundled layout; per-topic layouts use ``TOPIC + "/" + signal``.
TOPIC = "/steering"
ROS2_FLOAT64 = ("std_msgs/msg/Float64", "float64 data")
DEFAULT_CHUNK_SIZE = 4 * 1024 * 1024

_LIBRARY = f"steering-sysid/{__version__} mcap-python/{getattr(mcap, '__version__', '?')}"


class SweepLog(Protocol):
    """What :func:`write_mcap` writes: a :class:`sysid.simulation.SimulationResult` or alike.

    The loaders know no simulation code, so the writer takes this shape instead.
    """

    signals: pd.DataFrame
    units: Mapping[str, str]

    def log_times_ns(self) -> np.ndarray: ...

    def metadata(self) -> dict[str, str]: ...


def bundled_schema(signals: Sequence[str], units: dict[str, str]) -> dict:
    """JSON schema of the bundled message: every signal a required number."""
    return {
        "title": "steering_sysid.Sample",
        "type": "object",
        "properties": {
            s: {"type": "number", "description": f"{s} in {units.get(s, '')}"} for s in signals
        },
        "required": list(signals),
    }


VALUE_SCHEMA = {
    "title": "steering_sysid.Value",
    "type": "object",
    "properties": {"value": {"type": "number"}},
    "required": ["value"],
}


def _check(layout: str, compression: str, chunk_size: int) -> CompressionType:
    if layout not in LAYOUTS:
        raise ParameterError(f"layout: expected one of {LAYOUTS}, got {layout!r}")
    if compression not in COMPRESSIONS:
        raise ParameterError(
            f"compression: expected one of {tuple(COMPRESSIONS)}, got {compression!r}"
        )
    if int(chunk_size) <= 0:
        raise ParameterError(f"chunk_size: expected a positive number of bytes, got {chunk_size}")
    return COMPRESSIONS[compression]


def write_mcap(
    path: str | Path,
    result: SweepLog,
    *,
    layout: str = "bundled",
    compression: str = "zstd",
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    signals: Sequence[str] | None = None,
    message_index: bool = True,
) -> Path:
    """Write ``result`` as an MCAP file (atomically).

    Parameters
    ----------
    path : str or Path
        Output file.
    result : SweepLog
        A :class:`~sysid.simulation.SimulationResult`, from
        :func:`sysid.simulation.simulate_epas_open_loop` or
        :func:`~sysid.simulation.simulate_ffb_closed_loop`.
    layout : {"bundled", "per_topic_json", "per_topic_ros2"}
        See the module docstring.
    compression : {"zstd", "lz4", "none"}
        Chunk compression.
    chunk_size : int
        Target uncompressed chunk size, bytes.
    signals : sequence of str, optional
        Which columns of ``result.signals`` to log (default: all).
    message_index : bool
        Write the per-chunk message-index records (16 bytes per message, not
        compressed). They are optional in the MCAP format: readers fall back to
        the chunk indexes (the summary stays complete). Leaving them out
        roughly halves a per-topic log.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ParameterError
        For an unknown layout or compression.
    MissingSignalError
        If a requested signal is not in the result.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from sysid.simulation import simulate_epas_open_loop, Sweep
    >>> r = simulate_epas_open_loop(sweep=Sweep(1.0, 2.0, 0.1, 0.4))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = write_mcap(pathlib.Path(d) / "epas.mcap", r, layout="per_topic_ros2")
    ...     p.stat().st_size > 0
    True
    """
    ctype = _check(layout, compression, chunk_size)
    cols = list(result.signals.columns) if signals is None else list(signals)
    missing = [s for s in cols if s not in result.signals.columns]
    if missing or not cols:
        raise MissingSignalError(
            f"signals {missing or cols}: not in the simulation result, which has "
            f"{list(result.signals.columns)}"
        )
    times = result.log_times_ns().tolist()
    if times[0] <= 0:
        raise ParameterError("log_time must be > 0")
    values = result.signals[cols].to_numpy(dtype=float)
    meta = result.metadata()
    units = {s: result.units[s] for s in cols}
    meta["units"] = json.dumps(units)
    target = Path(path)
    index = IndexType.ALL if message_index else IndexType.ALL & ~IndexType.MESSAGE
    opts = {"chunk_size": int(chunk_size), "compression": ctype, "index_types": index}
    with atomic_path(target) as tmp, open(tmp, "wb") as stream:
        if layout == "per_topic_ros2":
            _write_ros2(stream, cols, values, times, meta, opts)
        else:
            _write_json(stream, layout, cols, values, times, meta, units, opts)
    return target


def _write_json(stream, layout, cols, values, times, meta, units, opts) -> None:
    writer = Writer(stream, **opts)
    writer.start(profile="", library=_LIBRARY)
    add = writer.add_message
    dumps = orjson.dumps
    if layout == "bundled":
        schema = json.dumps(bundled_schema(cols, units)).encode()
        sid = writer.register_schema("steering_sysid.Sample", "jsonschema", schema)
        cid = writer.register_channel(TOPIC, "json", sid)
        for k, (t, row) in enumerate(zip(times, values.tolist(), strict=True)):
            add(cid, t, dumps(dict(zip(cols, row, strict=True))), t, k)
    else:
        sid = writer.register_schema(
            "steering_sysid.Value", "jsonschema", json.dumps(VALUE_SCHEMA).encode()
        )
        cids = [writer.register_channel(f"{TOPIC}/{s}", "json", sid) for s in cols]
        for k, (t, row) in enumerate(zip(times, values.tolist(), strict=True)):
            for cid, v in zip(cids, row, strict=True):
                add(cid, t, dumps({"value": v}), t, k)
    writer.add_metadata(METADATA_NAME, meta)
    writer.finish()


def _ros2_writer(stream, opts):
    """``mcap_ros2.writer.Writer`` whose underlying mcap Writer takes our index options.

    mcap-ros2-support builds its mcap Writer without ``index_types``; the
    subclass builds the same Writer (same profile and library string) with them.
    """
    from mcap_ros2.writer import Writer as Ros2Writer
    from mcap_ros2.writer import _library_identifier

    class _Writer(Ros2Writer):
        def __init__(self) -> None:
            self._writer = Writer(stream, **opts)
            self._encoders = {}
            self._channel_ids = {}
            self._writer.start(profile="ros2", library=_library_identifier())
            self._finished = False

    return _Writer()


def _write_ros2(stream, cols, values, times, meta, opts) -> None:
    writer = _ros2_writer(stream, opts)
    schema = writer.register_msgdef(*ROS2_FLOAT64)
    topics = [f"{TOPIC}/{s}" for s in cols]
    write = writer.write_message
    for k, (t, row) in enumerate(zip(times, values.tolist(), strict=True)):
        for topic, v in zip(topics, row, strict=True):
            write(topic, schema, {"data": v}, log_time=t, publish_time=t, sequence=k)
    writer.add_metadata(METADATA_NAME, meta)
    writer.finish()


class JsonDecoderFactory(DecoderFactory):
    """mcap decoder factory for ``json`` messages (the mcap library ships none)."""

    def decoder_for(self, message_encoding: str, schema: Schema | None):
        if message_encoding == "json":
            return orjson.loads
        return None


def read_metadata(path: str | Path) -> dict[str, str]:
    """The ``steering-sysid`` metadata record of an MCAP file (empty dict if absent)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == METADATA_NAME:
                return dict(record.metadata)
    return {}


def decoded_messages(path: str | Path) -> dict[str, np.ndarray]:
    """Decode every message of a file written here: ``{topic[:field]: values}`` plus log times.

    Uses the official decoders (JSON, and ``mcap_ros2.decoder`` for CDR).
    Returns arrays keyed ``"<topic>:<field>"`` and ``"<topic>:log_time"``.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[JsonDecoderFactory(), Ros2DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(
            log_time_order=False
        ):
            topic = channel.topic
            if channel.message_encoding == "json":
                fields = decoded
            else:
                fields = {"data": decoded.data}
            out.setdefault(f"{topic}:log_time", []).append(message.log_time)
            for key, value in fields.items():
                out.setdefault(f"{topic}:{key}", []).append(value)
    return {k: np.asarray(v) for k, v in out.items()}
