"""What a log offers a signal map: its sources, named as a map names them (docs/signal-maps.md).

One function per format lists the columns (CSV, Parquet), variables (``.mat``), channels
(MDF4) or topic fields (MCAP) of a file, with the unit the file states where it states one,
reading headers and schemas rather than data wherever the format allows: a CSV's first lines,
a Parquet schema, a ``.mat`` directory (``scipy.io.whosmat``), the MDF4 channel tree, and one
message per MCAP channel.  :mod:`sysid.io.map_draft` matches the sources to canonical names.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from dataclasses import dataclass

from sysid.errors import LogFormatError
from sysid.io.limits import Budget, inflate_limit
from sysid.io.mat_bounds import check_hdf5, check_mat5
from sysid.io.messages import one_line
from sysid.io.raw import METADATA_NAME

__all__ = ["LogSource", "list_sources"]

#: Array elements of one MCAP field listed as sources (``position[0]`` ... ``position[15]``).
MAX_ARRAY_ITEMS = 16
#: Nesting depth of MCAP message fields followed.
MAX_DEPTH = 5
#: Rows of a CSV read to tell numeric columns from text.
CSV_SAMPLE_ROWS = 50


@dataclass(frozen=True)
class LogSource:
    """One source of a log file.

    Attributes
    ----------
    source : str
        The source as a signal map names it: a column, ``var`` / ``var[i]``, a channel,
        or ``"<topic>:<field path>"``.
    label : str
        The text the name matching reads: the source itself, plus a joint name for an
        element of a ROS ``JointState`` array.
    unit : str or None
        The unit the file states for it (MDF4 channel unit, the project's MCAP metadata).
    numeric : bool
        Whether it holds numbers (text columns and MATLAB strings are listed, not matched).
    scalar : bool
        A single number (a ``.mat`` variable such as ``Fs``), not a signal.
    """

    source: str
    label: str
    unit: str | None = None
    numeric: bool = True
    scalar: bool = False


def list_sources(path: str | os.PathLike, fmt: str) -> tuple[LogSource, ...]:
    """The sources of a log file of format ``fmt`` (as :func:`sysid.io.detect_format` names it).

    Raises
    ------
    LogFormatError
        The file cannot be read as that format.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "log.csv"
    >>> _ = p.write_text("Time,PinionAngle_deg,note\\n0,1.5,a\\n0.001,1.6,b\\n")
    >>> [(s.source, s.numeric) for s in list_sources(p, "csv")]
    [('Time', True), ('PinionAngle_deg', True), ('note', False)]
    """
    path = os.fspath(path)
    readers = {"csv": _csv_sources, "parquet": _parquet_sources, "mat": _mat_sources,
               "mat73": _mat73_sources, "mdf": _mdf_sources, "mcap": _mcap_sources}
    if fmt not in readers:
        raise LogFormatError(f"{path}: unsupported format {fmt!r}")
    try:
        return tuple(readers[fmt](path))
    except LogFormatError:
        raise
    except (ValueError, KeyError, IndexError, TypeError, OSError, EOFError,
            UnicodeDecodeError, AttributeError, RuntimeError, NotImplementedError,
            ArithmeticError, zlib.error, struct.error) as exc:
        raise LogFormatError(f"{path}: corrupt or unreadable {fmt} file "
                             f"({one_line(f'{type(exc).__name__}: {exc}')})") from None


def _csv_sources(path: str) -> list[LogSource]:
    import pandas as pd

    from sysid.io.tabular import csv_head, sniff_csv

    text = csv_head(path)
    lines = text.splitlines()
    if len(lines) > CSV_SAMPLE_ROWS + 1:
        text = "\n".join(lines[:CSV_SAMPLE_ROWS + 1])
    elif lines and not text.endswith(("\n", "\r")) and os.path.getsize(path) > 65536:
        text = "\n".join(lines[:-1])  # the last line is cut by the 64 KiB read
    sep, decimal = sniff_csv(text)
    try:
        df = pd.read_csv(io.StringIO(text), sep=sep, decimal=decimal, skipinitialspace=True,
                         engine="python" if sep == r"\s+" else "c")
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise LogFormatError(f"{path}: not a readable CSV table ({exc})") from None
    return [LogSource(str(c).strip(), str(c).strip(), numeric=df[c].dtype.kind in "fiub")
            for c in df.columns]


def _parquet_sources(path: str) -> list[LogSource]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pq.ParquetFile(path).schema_arrow
    out = []
    for f in schema:
        numeric = pa.types.is_integer(f.type) or pa.types.is_floating(f.type) or \
            pa.types.is_timestamp(f.type)
        out.append(LogSource(f.name, f.name, numeric=numeric))
    return out


def _array_sources(name: str, shape: tuple[int, ...], numeric: bool) -> list[LogSource]:
    """A ``.mat`` variable: a scalar, a vector, or the rows of a short-side matrix."""
    dims = [d for d in shape if d != 1]
    if not dims:
        return [LogSource(name, name, numeric=numeric, scalar=True)]
    if len(dims) == 1 or not numeric:
        return [LogSource(name, name, numeric=numeric and len(dims) == 1)]
    if len(dims) == 2 and min(dims) <= MAX_ARRAY_ITEMS:
        return [LogSource(f"{name}[{i}]", f"{name}[{i}]") for i in range(min(dims))]
    return [LogSource(name, name, numeric=False)]


def _mat_sources(path: str) -> list[LogSource]:
    import numpy as np
    import scipy.io

    check_mat5(path, Budget(inflate_limit(path)))  # before scipy inflates anything
    try:
        listing = scipy.io.whosmat(path)
    except (TypeError, ValueError, NotImplementedError):
        listing = None  # some files (MATLAB objects) defeat the header listing: read them
    out = []
    if listing is not None:
        for name, shape, cls in sorted(listing):
            numeric = cls in ("double", "single", "int8", "int16", "int32", "int64", "uint8",
                              "uint16", "uint32", "uint64", "logical")
            out += _array_sources(name, tuple(shape), numeric)
        return out
    data = scipy.io.loadmat(path, simplify_cells=True)
    for name in sorted(k for k in data if not k.startswith("__")):
        value = data[name]
        if isinstance(value, dict):
            for field in sorted(value):
                a = np.asarray(value[field]) if not isinstance(value[field], dict) else None
                numeric = a is not None and a.dtype.kind in "fiub"
                out += _array_sources(f"{name}.{field}", a.shape if a is not None else (0, 0),
                                      numeric)
            continue
        a = np.asarray(value)
        out += _array_sources(name, a.shape, a.dtype.kind in "fiub")
    return out


def _mat73_sources(path: str) -> list[LogSource]:
    import h5py

    out = []
    with h5py.File(path, "r") as f:
        check_hdf5(f, Budget(inflate_limit(path)))  # nothing outside the file is opened
        for name in sorted(k for k in f.keys() if not k.startswith("#")):
            obj = f[name]
            if isinstance(obj, h5py.Dataset):
                out += _array_sources(name, tuple(obj.shape)[::-1], obj.dtype.kind in "fiub")
            else:
                out.append(LogSource(name, name, numeric=False))
    return out


def _mdf_sources(path: str) -> list[LogSource]:
    from sysid.io.mdf import open_mdf

    mdf = open_mdf(path)
    try:
        masters = set(mdf.masters_db.items())  # (group, index) of each group's time channel
        out = []
        for name in sorted(mdf.channels_db):
            entries = mdf.channels_db[name]
            if all(tuple(e) in masters for e in entries):
                continue  # the time channels: each channel carries its own time base
            try:
                unit = mdf.get_channel_unit(name) or None
            except Exception:  # noqa: BLE001 - a unit is a hint, never a reason to fail
                unit = None
            out.append(LogSource(name, name, unit=unit))
    finally:
        mdf.close()
    return out


class _Sampled(Exception):
    """Every channel has given its first message: the rest of the file is not needed."""


def _mcap_summary(path: str):
    """(channels with messages, metadata) from the MCAP summary, or (None, None)."""
    try:
        from mcap.reader import SeekingReader

        with open(path, "rb") as f:
            reader = SeekingReader(f, validate_crcs=False)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None, None
            counts = summary.statistics.channel_message_counts
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        return {cid for cid, n in counts.items() if n}, metadata
    except Exception:  # noqa: BLE001 - no usable summary: the file is read from the start
        return None, None


def _mcap_sources(path: str) -> list[LogSource]:
    from sysid.io.mcap_container import read_mcap_contents
    from sysid.io.mcap_decode import first_message

    expected, metadata = _mcap_summary(path)
    samples: dict[int, tuple[object, object]] = {}

    def sample(info, batch) -> None:
        if info.id not in samples:
            try:
                msg = first_message(info, [batch], f"{path}: topic {info.topic!r}")
            except LogFormatError:  # an encoding the loader does not decode (ros1, cbor...)
                msg = None
            samples[info.id] = (info, msg)
            if expected is not None and expected <= set(samples):
                raise _Sampled

    try:
        contents = read_mcap_contents(path, None, sample)
        metadata = contents.metadata
    except _Sampled:
        pass
    units = _project_units(metadata or {})
    out = []
    for info, msg in sorted(samples.values(), key=lambda im: im[0].topic):
        if msg is None:
            what = f"{info.topic} ({info.message_encoding}: not decoded)"
            out.append(LogSource(what, what, numeric=False))
            continue
        for field, label in _numeric_fields(msg):
            name = f"{info.topic}:{field}"
            leaf = field if field not in ("value", "data") else info.topic.rsplit("/", 1)[-1]
            out.append(LogSource(name, f"{info.topic}:{label}", unit=units.get(leaf)))
    return out


def _project_units(metadata: dict) -> dict[str, str]:
    """The units map of the project's ``steering-sysid`` record (signal -> unit), if any."""
    try:
        units = json.loads(metadata.get(METADATA_NAME, {}).get("units") or "{}")
    except (ValueError, AttributeError):
        return {}
    return {str(k): str(v) for k, v in units.items()} if isinstance(units, dict) else {}


def _children(obj) -> list[tuple[str, object]] | None:
    """Named members of a decoded message (dict, protobuf, ROS object), None for a leaf."""
    if isinstance(obj, dict):
        return [(str(k), v) for k, v in obj.items()]
    if hasattr(obj, "DESCRIPTOR") and hasattr(obj, "ListFields"):
        return [(f.name, getattr(obj, f.name)) for f in obj.DESCRIPTOR.fields]
    if hasattr(obj, "__slots__") or hasattr(obj, "__dict__"):
        names = getattr(obj, "__slots__", None) or list(vars(obj))
        return [(n, getattr(obj, n)) for n in names if not n.startswith("_")]
    return None


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _numeric_fields(obj, prefix: str = "", label: str = "", depth: int = 0):
    """(field path, label) of every number in a message; ``header`` is skipped (the stamp).

    The elements of an array beside a ``name`` array of the same length (ROS ``JointState``)
    are labelled with their joint's name: ``position[1]`` of joint ``pinion`` reads as
    ``position pinion``.
    """
    members = _children(obj)
    if members is None or depth > MAX_DEPTH:
        return
    names = dict(members).get("name")
    joint_names = [str(n) for n in names] if isinstance(names, list | tuple) else None
    for key, v in members:
        if key == "header" and depth == 0:
            continue
        path = f"{prefix}.{key}" if prefix else key
        lab = f"{label}.{key}" if label else key
        if _is_number(v):
            yield path, lab
        elif isinstance(v, list | tuple) or (hasattr(v, "__len__") and hasattr(v, "__getitem__")
                                             and not isinstance(v, str | bytes | dict)):
            items = list(v)[:MAX_ARRAY_ITEMS]
            for i, item in enumerate(items):
                joint = (f" {joint_names[i]}" if joint_names and len(joint_names) == len(v)
                         and i < len(joint_names) else "")
                if _is_number(item):
                    yield f"{path}[{i}]", f"{lab}[{i}]{joint}"
                else:
                    yield from _numeric_fields(item, f"{path}[{i}]", f"{lab}[{i}]", depth + 1)
        else:
            yield from _numeric_fields(v, path, lab, depth + 1)
