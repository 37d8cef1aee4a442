"""Batch decoding of MCAP message payloads into float64 arrays.

Fast paths (each states what it assumes and checks it; when a check fails the channel goes
through the library decoder message by message, which is slow but handles everything):

* **CDR std_msgs/msg/Float64** — assumes every payload is 12 bytes: a 4-byte encapsulation
  header ``00 01`` (little endian) or ``00 00`` (big endian) and the float64 at body offset 0.
  Checked: schema name, every payload length, every encapsulation header.
* **CDR sensor_msgs/msg/JointState** — assumes a *fixed layout* per channel: same frame_id,
  same joint names, same array lengths in every message, so only the stamp and the float64
  arrays change.  The first payload is parsed field by field (XCDR1 alignment rules); the
  check is that every payload has the same length and is byte-identical to the first outside
  the stamp and the float arrays.
* **JSON** — assumes the wanted field paths are top-level keys holding numbers.  The payloads
  of a chunk are joined into one JSON array and decoded in one call by :mod:`msgspec` into a
  struct holding only the wanted keys (other keys are skipped by the parser).  Checked by the
  decoder itself: any payload that is not an object with those keys as numbers raises, and the
  chunk is decoded per message with ``json.loads`` (which also accepts NaN) instead.
* **protobuf** and anything else — the library decoders (``mcap_protobuf``, ``mcap_ros2``).
"""

from __future__ import annotations

import functools
import itertools
import json
import struct
from collections.abc import Sequence

import numpy as np

from sysid.errors import LogFormatError, MissingSignalError
from sysid.io.mcap_container import MSG_HEADER, Batch, ChannelInfo, u64, unaligned
from sysid.io.signal_map import FieldPath, format_field_path

__all__ = ["SUPPORTED_ENCODINGS", "decode_channel"]

#: Message encodings the loader decodes, with the schema encoding each needs (JSON: any).
SUPPORTED_ENCODINGS = {"json": None, "cdr": "ros2msg", "protobuf": "protobuf"}

_FLOAT64_SCHEMAS = {"std_msgs/msg/Float64", "std_msgs/Float64"}
_JOINTSTATE_SCHEMAS = {"sensor_msgs/msg/JointState", "sensor_msgs/JointState"}


def _gather(buf: np.ndarray, pos: np.ndarray, width: int) -> np.ndarray:
    """Bytes ``buf[pos[i]:pos[i]+width]`` as an (n, width) uint8 matrix."""
    return buf[pos[:, None] + np.arange(width, dtype=np.int64)]


class _Positions:
    """Per batch: payload starts/lengths; overall: stamps."""

    def __init__(self, batches: list[Batch]) -> None:
        self.items = []
        self._offsets = []
        log_t = []
        for b in batches:
            offs = np.sort(b.offsets)
            length = u64(b.buf, offs + 1)
            start = offs + MSG_HEADER
            dlen = length - (MSG_HEADER - 9)
            self.items.append((b.buf, start, dlen))
            self._offsets.append((b.buf, offs))
            log_t.append(u64(b.buf, offs + 15))
        self.log_time = np.concatenate(log_t) if log_t else np.zeros(0, np.int64)
        self.n = self.log_time.size

    @property
    def publish_time(self) -> np.ndarray:
        """publish_time of every message (gathered only when asked for)."""
        parts = [u64(buf, offs + 23) for buf, offs in self._offsets]
        return np.concatenate(parts) if parts else np.zeros(0, np.int64)

    def payloads(self):
        for buf, start, dlen in self.items:
            mv = memoryview(buf)
            for s, n in zip(start.tolist(), dlen.tolist(), strict=True):
                yield mv[s:s + n]


# ----------------------------------------------------------------------------- generic
def _walk(obj, path: FieldPath):
    for p in path:
        if isinstance(p, int):
            obj = obj[p]
        elif isinstance(obj, dict):
            obj = obj[p]
        else:
            obj = getattr(obj, p)
    return obj


def _list_fields(obj, prefix: str = "", depth: int = 0) -> list[str]:
    """Field paths of a decoded message (dict, ROS namespace or protobuf), for errors."""
    out: list[str] = []
    if depth > 4:
        return [prefix]
    if isinstance(obj, dict):
        items = obj.items()
    elif hasattr(obj, "DESCRIPTOR") and hasattr(obj, "ListFields"):
        items = [(f.name, getattr(obj, f.name)) for f in obj.DESCRIPTOR.fields]
    elif hasattr(obj, "__slots__") or hasattr(obj, "__dict__"):
        names = getattr(obj, "__slots__", None) or list(vars(obj))
        items = [(n, getattr(obj, n)) for n in names if not n.startswith("_")]
    elif isinstance(obj, list | tuple) or (hasattr(obj, "__len__") and hasattr(obj, "__getitem__")
                                           and not isinstance(obj, str | bytes)):
        return [f"{prefix}[{len(obj)} items]"]
    else:
        return [prefix]
    for k, v in items:
        out += _list_fields(v, f"{prefix}.{k}" if prefix else str(k), depth + 1)
    return out


def _field_error(where: str, path: FieldPath, sample) -> MissingSignalError:
    fields = _list_fields(sample)
    return MissingSignalError(
        f"{where}: field {format_field_path(path)!r} not in the messages; they contain "
        f"{', '.join(fields[:40])}{' ...' if len(fields) > 40 else ''}")


def _to_float(v, where: str, path: FieldPath) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise LogFormatError(
            f"{where}: field {format_field_path(path)!r} holds {type(v).__name__} "
            f"{str(v)[:40]!r}; expected a number")
    return float(v)


def _decode_objects(objs_iter, n: int, fields: Sequence[FieldPath], header: bool, where: str):
    cols = {f: np.empty(n, dtype=np.float64) for f in fields}
    stamps = np.empty(n, dtype=np.int64) if header else None
    i = -1
    for i, obj in enumerate(objs_iter):
        for f in fields:
            try:
                v = _walk(obj, f)
            except (KeyError, IndexError, AttributeError, TypeError):
                raise _field_error(where, f, obj) from None
            cols[f][i] = _to_float(v, where, f)
        if header:
            try:
                st = _walk(obj, ("header", "stamp"))
                sec, nsec = _walk(st, ("sec",)), _walk(st, ("nanosec",))
            except (KeyError, IndexError, AttributeError, TypeError):
                raise MissingSignalError(
                    f"{where}: time_source='header' but the messages have no "
                    f"header.stamp.sec/nanosec; they contain "
                    f"{', '.join(_list_fields(obj)[:40])}") from None
            stamps[i] = int(sec) * 1_000_000_000 + int(nsec)
    if i + 1 != n:
        raise LogFormatError(f"{where}: decoded {i + 1} of {n} messages")
    return cols, stamps


# ----------------------------------------------------------------------------- JSON
def _json_fast(pos: _Positions, fields: Sequence[FieldPath]):
    import msgspec

    dec = _json_decoder(tuple(f[0] for f in fields))
    out = {f: np.empty(pos.n, dtype=np.float64) for f in fields}
    i0 = 0
    for buf, start, dlen in pos.items:
        try:
            objs = dec.decode(_json_array(buf, start, dlen))
        except msgspec.MsgspecError:
            return None
        m = len(objs)
        if m != start.size:
            return None
        k = len(fields)
        # one pass: (f0, f1, ...) per object, flattened straight into a float64 buffer
        flat = np.fromiter(itertools.chain.from_iterable(map(_getter(k), objs)), np.float64,
                           m * k) if k > 1 else np.fromiter(map(_getter(1), objs), np.float64, m)
        del objs
        flat = flat.reshape(m, k)
        for j, f in enumerate(fields):
            out[f][i0:i0 + m] = flat[:, j]
        i0 += m
    return out


def _json_array(buf: np.ndarray, start: np.ndarray, dlen: np.ndarray):
    """One JSON array of the payloads ``buf[start[i]:start[i]+dlen[i]]`` (``start`` sorted).

    When the payloads are separated by equal gaps (only this channel's record headers in
    between: the bundled layout), the span from the first payload to the last is copied once
    and the gaps overwritten with blanks and one comma (JSON ignores blanks), so no
    per-message slicing happens in Python; otherwise the payloads are gathered with one
    fancy index.
    """
    if start.size == 0:
        return b"[]"
    ends = start + dlen
    gap_len = start[1:] - ends[:-1]
    if gap_len.size == 0 or not (gap_len == gap_len[0]).all():
        # payloads interleaved with other channels' records: gather every payload plus one
        # byte after it (then a comma) with one fancy index, no per-message Python
        seg = dlen + 1
        bounds = np.cumsum(seg)
        total = int(bounds[-1])
        src = np.repeat(start - (bounds - seg), seg) + np.arange(total, dtype=np.int64)
        np.minimum(src, buf.size - 1, out=src)
        region = np.empty(total + 1, dtype=np.uint8)
        region[0] = ord("[")
        region[1:] = buf[src]
        region[bounds] = ord(",")
        region[-1] = ord("]")
        return memoryview(region)
    lo = int(start[0])
    hi = int(ends[-1])
    region = np.empty(hi - lo + 2, dtype=np.uint8)
    region[1:-1] = buf[lo:hi]
    region[0] = ord("[")
    region[-1] = ord("]")
    gap_lo = ends[:-1] - lo + 1
    g = int(gap_len[0])
    # rows of g bytes starting at every byte: assigning rows gap_lo blanks each gap at once
    windows = np.lib.stride_tricks.as_strided(region, shape=(region.size - g + 1, g),
                                              strides=(1, 1))
    windows[gap_lo] = ord(" ")
    region[gap_lo] = ord(",")
    return memoryview(region)


@functools.lru_cache(maxsize=64)
def _json_decoder(names: tuple[str, ...]):
    """msgspec decoder of a JSON array of objects holding (at least) ``names`` as numbers."""
    import msgspec

    struct_t = msgspec.defstruct(
        "_Wanted", [(f"f{i}", float) for i in range(len(names))],
        rename={f"f{i}": k for i, k in enumerate(names)}, gc=False)
    return msgspec.json.Decoder(list[struct_t])


@functools.lru_cache(maxsize=16)
def _getter(k: int):
    import operator

    return operator.attrgetter(*[f"f{j}" for j in range(k)])


def _decode_json(pos: _Positions, fields, header: bool, where: str):
    simple = all(len(f) == 1 and isinstance(f[0], str) for f in fields)
    if simple and not header and pos.n:
        cols = _json_fast(pos, fields)
        if cols is not None:
            return cols, None, True

    def objs():
        for i, p in enumerate(pos.payloads()):
            try:
                yield json.loads(bytes(p))
            except (ValueError, UnicodeDecodeError) as exc:
                raise LogFormatError(f"{where}: message {i} is not valid JSON ({exc})") from None

    return (*_decode_objects(objs(), pos.n, fields, header, where), False)


# ----------------------------------------------------------------------------- CDR
def _cdr_endianness(enc: np.ndarray) -> str | None:
    """'<' or '>' if every encapsulation header is plain CDR of one byte order."""
    if enc.size == 0:
        return None
    if not ((enc[:, 0] == 0) & (enc[:, 1] == enc[0, 1])).all():
        return None
    return {1: "<", 0: ">"}.get(int(enc[0, 1]))


def _float64_fast(pos: _Positions, fields):
    if any(f != ("data",) for f in fields):
        return None
    vals = []
    for buf, start, dlen in pos.items:
        if not (dlen == 12).all():
            return None
        enc = _gather(buf, start, 2)
        order = _cdr_endianness(enc)
        if order is None:
            return None
        vals.append(unaligned(buf, order + "f8")[start + 4])
    v = np.concatenate(vals).astype(np.float64) if vals else np.zeros(0)
    return {("data",): v}, None


class _CdrLayout:
    """Byte layout of one JointState payload: where the stamp and each float64 lies."""

    def __init__(self, p: bytes) -> None:
        if len(p) < 4 or p[0] != 0 or p[1] not in (0, 1):
            raise ValueError("not plain CDR")
        self.order = "<" if p[1] == 1 else ">"
        body = p[4:]
        self.size = len(p)
        u32 = struct.Struct(self.order + "I")
        pos = 8  # stamp sec int32, nanosec uint32

        def align(pos: int, a: int) -> int:
            return pos + (-pos) % a

        def string(pos: int) -> int:
            pos = align(pos, 4)
            (n,) = u32.unpack_from(body, pos)
            if pos + 4 + n > len(body):
                raise ValueError("string past end")
            return pos + 4 + n

        pos = string(pos)  # frame_id
        pos = align(pos, 4)
        (n_names,) = u32.unpack_from(body, pos)
        pos += 4
        if n_names > len(body):
            raise ValueError("bad name count")
        for _ in range(n_names):
            pos = string(pos)
        self.arrays: dict[str, tuple[int, int]] = {}
        for name in ("position", "velocity", "effort"):
            pos = align(pos, 4)
            (n,) = u32.unpack_from(body, pos)
            pos += 4
            if n:
                pos = align(pos, 8)
            if pos + 8 * n > len(body):
                raise ValueError("array past end")
            self.arrays[name] = (4 + pos, n)  # offset within the payload
            pos += 8 * n
        if 4 + pos != len(p) and len(body) - pos >= 8:
            raise ValueError("trailing bytes")
        mask = np.ones(len(p), dtype=bool)
        mask[4:12] = False
        for off, n in self.arrays.values():
            mask[off:off + 8 * n] = False
        self.structural = np.flatnonzero(mask)
        self.reference = np.frombuffer(p, dtype=np.uint8)[self.structural]

    def offset(self, path: FieldPath) -> int | None:
        if len(path) == 2 and path[0] in self.arrays and isinstance(path[1], int):
            off, n = self.arrays[path[0]]
            return off + 8 * path[1] if path[1] < n else None
        return None


def _jointstate_fast(pos: _Positions, fields, header: bool):
    first = next(iter(pos.payloads()), None)
    if first is None:
        return None
    try:
        layout = _CdrLayout(bytes(first))
    except (ValueError, struct.error):
        return None
    offsets = [layout.offset(f) for f in fields]
    if any(o is None for o in offsets):
        return None
    cols = {f: [] for f in fields}
    stamps = []
    for buf, start, dlen in pos.items:
        if not (dlen == layout.size).all():
            return None
        mat = _gather(buf, start, layout.size)
        if not (mat[:, layout.structural] == layout.reference).all():
            return None
        for f, o in zip(fields, offsets, strict=True):
            cols[f].append(np.ascontiguousarray(mat[:, o:o + 8]).view(layout.order + "f8")
                           .reshape(-1))
        if header:
            st = np.ascontiguousarray(mat[:, 4:12])
            sec = st[:, :4].copy().view(layout.order + "i4").reshape(-1).astype(np.int64)
            nsec = st[:, 4:].copy().view(layout.order + "u4").reshape(-1).astype(np.int64)
            stamps.append(sec * 1_000_000_000 + nsec)
    out = {f: np.concatenate(v).astype(np.float64) for f, v in cols.items()}
    return out, (np.concatenate(stamps) if header else None)


def _library_decoder(info: ChannelInfo, where: str):
    from mcap.records import Schema

    schema = Schema(id=0, name=info.schema_name, encoding=info.schema_encoding,
                    data=info.schema_data)
    enc = info.message_encoding
    try:
        if enc == "cdr":
            from mcap_ros2.decoder import DecoderFactory
        elif enc == "protobuf":
            from mcap_protobuf.decoder import DecoderFactory
        else:
            DecoderFactory = None  # noqa: N806
        decoder = DecoderFactory().decoder_for(enc, schema) if DecoderFactory else None
    except Exception as exc:  # schema text the library cannot parse
        raise LogFormatError(
            f"{where}: cannot build a {enc} decoder for schema {info.schema_name!r} "
            f"({type(exc).__name__}: {exc})") from None
    if decoder is None and enc in SUPPORTED_ENCODINGS:
        found = (f"schema {info.schema_name!r} in encoding {info.schema_encoding!r}"
                 if info.schema_name or info.schema_encoding else "no schema record")
        raise LogFormatError(
            f"{where}: {enc} messages need a schema in encoding "
            f"{SUPPORTED_ENCODINGS[enc]!r}; the channel has {found}")
    if decoder is None:
        raise LogFormatError(
            f"{where}: unknown message encoding {enc!r} (schema {info.schema_name!r}, "
            f"{info.schema_encoding!r}); expected json, cdr (ROS 2) or protobuf")
    return decoder


def _decode_library(info: ChannelInfo, pos: _Positions, fields, header: bool, where: str):
    decoder = _library_decoder(info, where)

    def objs():
        for i, p in enumerate(pos.payloads()):
            try:
                yield decoder(bytes(p))
            except Exception as exc:  # decoders raise struct.error, DecodeError, ...
                raise LogFormatError(
                    f"{where}: message {i} does not decode as {info.schema_name!r} "
                    f"({type(exc).__name__}: {exc})") from None

    return _decode_objects(objs(), pos.n, fields, header, where)


def decode_channel(info: ChannelInfo, batches: list[Batch], fields: Sequence[FieldPath], *,
                   time_source: str, where: str):
    """Decode the wanted fields of every message of one channel.

    Parameters
    ----------
    info : ChannelInfo
    batches : list of Batch
    fields : sequence of field paths
    time_source : {"log_time", "publish_time", "header"}
    where : str
        ``"<file>: topic <topic>"`` for error messages.

    Returns
    -------
    t_ns : numpy.ndarray of int64
    columns : dict mapping field path to float64 array
    fast : bool
        Whether a batch fast path was used.

    Raises
    ------
    MissingSignalError, LogFormatError
    """
    pos = _Positions(batches)
    header = time_source == "header"
    result = None
    enc = info.message_encoding
    if enc == "json":
        result = _decode_json(pos, fields, header, where)
    elif enc == "cdr" and info.schema_name in _FLOAT64_SCHEMAS and not header:
        r = _float64_fast(pos, fields)
        if r is not None:
            result = (*r, True)
    elif enc == "cdr" and info.schema_name in _JOINTSTATE_SCHEMAS:
        r = _jointstate_fast(pos, fields, header)
        if r is not None:
            result = (*r, True)
    if result is None:
        cols, stamps = _decode_library(info, pos, fields, header, where)
        result = (cols, stamps, False)
    cols, stamps, fast = result
    if time_source == "log_time":
        t = pos.log_time
    elif time_source == "publish_time":
        t = pos.publish_time
    else:
        t = stamps
    return t, cols, fast


def first_message(info: ChannelInfo, batches: list[Batch], where: str):
    """The first message of a channel decoded generically (dict / ROS / protobuf object)."""
    pos = _Positions(batches[:1])
    p = next(iter(pos.payloads()), None)
    if p is None:
        return None
    if info.message_encoding == "json":
        try:
            return json.loads(bytes(p))
        except (ValueError, UnicodeDecodeError) as exc:
            raise LogFormatError(f"{where}: first message is not valid JSON ({exc})") from None
    try:
        return _library_decoder(info, where)(bytes(p))
    except LogFormatError:
        raise
    except Exception as exc:  # decoder errors on corrupt payloads
        raise LogFormatError(f"{where}: first message does not decode "
                             f"({type(exc).__name__}: {exc})") from None


def has_field(sample, path: FieldPath) -> bool:
    """Whether ``path`` resolves in a decoded message."""
    try:
        _walk(sample, path)
    except (KeyError, IndexError, AttributeError, TypeError):
        return False
    return True
