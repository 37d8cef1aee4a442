"""MCAP container access for bulk reading: channels, chunks, message positions.

The official :mod:`mcap` library reads the summary (channels, schemas, chunk and message
indexes, metadata index) and parses the small records (Channel, Schema, Metadata).  What it
does per message in Python — iterate records, copy every payload into a ``Message`` object —
is the bottleneck (≈0.12 M messages/s), so the bulk path is ours:

* only chunks that hold a wanted channel are touched (chunk index ``message_index_offsets``);
* a chunk is decompressed once with :mod:`lz4.frame` / :mod:`zstandard` into a numpy
  ``uint8`` array, its CRC checked when the writer stored one;
* the positions of the wanted messages come from the chunk's MessageIndex records, read with
  ``np.frombuffer`` (no per-message Python); they are *checked*, not trusted: every position
  must lie inside the chunk and hold a Message opcode with the expected channel id, otherwise
  the chunk is scanned record by record;
* without a usable summary (truncated file, missing footer, unchunked file, or a summary that
  does not repeat every Channel and Schema record: writer options ``repeat_channels=False``,
  ``repeat_schemas=False``) the data section is scanned record by record, Channel and Schema
  records included; runs of equal-length records are skipped with one vectorised check.

Each chunk's messages of a wanted channel are handed over as a :class:`Batch` (the buffer plus
the offsets of its Message records) and dropped after; from it :mod:`sysid.io.mcap_decode`
gathers stamps and payloads with numpy.
"""

from __future__ import annotations

import io
import logging
import mmap
import os
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

from sysid.errors import LogFormatError, SysidError
from sysid.io.limits import Budget, InflateLimit, inflate_limit
from sysid.io.messages import after_truncation

__all__ = ["Batch", "ChannelInfo", "McapContents", "read_mcap_contents", "summary_is_complete"]

log = logging.getLogger("sysid.io")

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_METADATA, OP_DATA_END = 7, 0x0C, 0x0F
#: Message record: opcode(1) length(8) channel(2) sequence(4) log_time(8) publish_time(8) data
MSG_HEADER = 1 + 8 + 2 + 4 + 8 + 8
#: Refuse chunks claiming more than this when decompressed, whatever the inflate limit.
MAX_CHUNK_BYTES = 1 << 32
#: Records of a chunk walked and handed over at a time when it has no usable index.
SCAN_PIECE_RECORDS = 1 << 20
#: lz4 chunks are inflated in pieces of this many bytes.
LZ4_PIECE = 16 << 20
#: Chunks declaring more than this are inflated one at a time (no prefetch thread).
PREFETCH_MAX_CHUNK_BYTES = 64 << 20


@dataclass(frozen=True)
class ChannelInfo:
    """A channel and its schema."""

    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes


@dataclass
class Batch:
    """Message records of one channel inside one buffer (a decompressed chunk or the file)."""

    buf: np.ndarray  # uint8
    offsets: np.ndarray  # int64, positions of the opcode byte of each Message record


@dataclass
class McapContents:
    """What :func:`read_mcap_contents` found."""

    channels: dict[int, ChannelInfo]
    with_messages: set[int]
    metadata: dict[str, dict[str, str]]
    warnings: list[str] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    #: the data section ends early: where, and what was recovered (None: complete file)
    truncation: str | None = None


def unaligned(buf: np.ndarray, dtype: str) -> np.ndarray:
    """View of ``buf`` (uint8) with an element of ``dtype`` starting at *every* byte.

    ``unaligned(buf, "<u8")[pos]`` reads the little-endian uint64 at each byte position in
    one vectorised gather (numpy handles the unaligned loads); no index matrix is built.
    """
    width = np.dtype(dtype).itemsize
    n = max(buf.size - width + 1, 0)
    return np.ndarray(shape=(n,), dtype=dtype, buffer=buf, strides=(1,)) if n else \
        np.zeros(0, dtype=dtype)


def u64(buf: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Little-endian uint64 at each (unaligned) byte position, as int64."""
    return unaligned(buf, "<u8")[pos].astype(np.int64)


def _u16(buf: np.ndarray, pos: np.ndarray) -> np.ndarray:
    return unaligned(buf, "<u2")[pos].astype(np.int64)


#: Opcodes whose records a scan hands back (every other record is skipped unrecorded, so
#: a chunk of millions of tiny unknown records costs no index arrays).
_KEPT = np.zeros(256, dtype=bool)
_KEPT[[OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_METADATA,
       OP_DATA_END]] = True
#: Largest window of candidate positions checked at once in a run of equal records.
_MAX_WINDOW = 1 << 20


def _scan(buf, start: int, end: int, where: str):
    """Walk the records of ``buf[start:end]``.

    Returns ``(opcodes, offsets, truncated_at)``: arrays of every complete record's opcode and
    position (the first record's always, later ones only for the opcodes the readers use),
    and the position of an incomplete trailing record (or None).  Runs of records with the
    same opcode and length (fixed-size messages) are validated and skipped in bulk.
    """
    found, trunc, _ = scan_records(buf, start, end)
    return found, trunc


def scan_records(buf, start: int, end: int, max_records: int | None = None):
    """:func:`_scan` that stops after about ``max_records`` records (None: no limit).

    Returns ``((opcodes, offsets), truncated_at, resume)``: ``resume`` is the position of
    the first record not walked (None when the walk reached ``end`` or a truncation).
    """
    ops: list[np.ndarray] = []
    offs: list[np.ndarray] = []
    one_op: list[int] = []
    one_off: list[int] = []
    arr = buf if isinstance(buf, np.ndarray) else np.frombuffer(buf, dtype=np.uint8)
    mv = memoryview(arr)
    unpack = struct.Struct("<BQ").unpack_from
    pos = start
    prev_len = -1
    streak = 0
    walked = 0
    budget = max_records if max_records is not None else 1 << 62
    while pos < end:
        if walked >= budget:
            return _finish(ops, offs, one_op, one_off), None, pos
        if end - pos < 9:
            return _finish(ops, offs, one_op, one_off), pos, None
        op, length = unpack(mv, pos)
        nxt = pos + 9 + length
        if nxt > end:
            return _finish(ops, offs, one_op, one_off), pos, None
        if _KEPT[op] or pos == start:
            one_op.append(op)
            one_off.append(pos)
        walked += 1
        streak = streak + 1 if length == prev_len else 0
        prev_len = length
        pos = nxt
        if streak >= 8:
            # fixed-size records (e.g. CDR Float64 messages): validate a window of candidate
            # positions at once, growing the window while every candidate matches
            stride = 9 + length
            window = 4096
            while True:
                n = min((end - pos) // stride, window, max(budget - walked, 0))
                if n < 1:
                    break
                cand = pos + stride * np.arange(n, dtype=np.int64)
                same = (arr[cand] == op) & (u64(arr, cand + 1) == length)
                good = n if same.all() else int(np.argmin(same))
                if good:
                    ops.append(np.asarray(one_op, dtype=np.int64))
                    offs.append(np.asarray(one_off, dtype=np.int64))
                    one_op, one_off = [], []
                    if _KEPT[op]:
                        ops.append(np.full(good, op, dtype=np.int64))
                        offs.append(cand[:good])
                    pos += good * stride
                    walked += good
                if good < n:
                    break
                window = min(window * 4, _MAX_WINDOW)
            streak = 0
    return _finish(ops, offs, one_op, one_off), None, None


def _finish(ops, offs, one_op, one_off):
    ops = ops + [np.asarray(one_op, dtype=np.int64)]
    offs = offs + [np.asarray(one_off, dtype=np.int64)]
    return np.concatenate(ops), np.concatenate(offs)


def _stream(data: bytes):
    from mcap.data_stream import ReadDataStream

    return ReadDataStream(io.BytesIO(data))


def _parse_small(op: int, body: bytes):
    from mcap.records import Channel, Metadata, Schema

    if op == OP_SCHEMA:
        return Schema.read(_stream(body))
    if op == OP_CHANNEL:
        return Channel.read(_stream(body))
    if op == OP_METADATA:
        return Metadata.read(_stream(body))
    return None


def _share(chunk_indexes: list, lo: float, hi: float) -> list:
    """The chunks whose midpoint (by cumulative uncompressed size) lies in ``[lo, hi)``."""
    sizes = np.array([c.uncompressed_size for c in chunk_indexes], dtype=np.float64)
    if sizes.size == 0:
        return []
    mid = (np.cumsum(sizes) - sizes / 2) / sizes.sum()
    sel = (mid >= lo) & ((mid < hi) | (hi >= 1.0))
    return [c for c, keep in zip(chunk_indexes, sel, strict=True) if keep]


def summary_is_complete(summary) -> bool:
    """Whether the summary repeats every Channel and Schema record of the file.

    The MCAP writer may leave them out (``repeat_channels=False``, ``repeat_schemas=False``);
    then they appear only in the data section (inside the chunks), before the first message
    that refers to them.  A channel is known to exist when the statistics count it or a chunk
    index holds a message index for it.
    """
    channels, schemas, stats = summary.channels, summary.schemas, summary.statistics
    if not channels:
        return False
    referenced = set(getattr(stats, "channel_message_counts", {}) or {})
    for ci in summary.chunk_indexes:
        referenced.update(ci.message_index_offsets)
    if not referenced <= set(channels):
        return False
    if stats is not None and (stats.channel_count > len(channels)
                              or stats.schema_count > len(schemas)):
        return False
    return all(ch.schema_id == 0 or ch.schema_id in schemas for ch in channels.values())


def _any_big(fa: np.ndarray, chunk_at: list[int]) -> bool:
    """Whether a chunk header at one of ``chunk_at`` declares more than
    :data:`PREFETCH_MAX_CHUNK_BYTES` (its own header: a chunk index may say otherwise)."""
    return any(0 <= o and o + 33 <= fa.size and struct.unpack_from("<Q", fa, o + 25)[0]
               > PREFETCH_MAX_CHUNK_BYTES for o in chunk_at)


def _prefetch(func, items, depth: int = 2):
    """Yield ``func(item)`` in order, computing up to ``depth`` items ahead in a thread.

    Decompression (lz4, zstandard) and CRC (zlib) release the GIL, so the next chunks are
    inflated on a second core while the caller decodes the current one.
    """
    import concurrent.futures as cf

    items = list(items)
    if len(items) <= 1 or depth < 1:
        for it in items:
            yield func(it)
        return
    with cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="sysid-mcap") as ex:
        pending = [ex.submit(func, it) for it in items[:depth]]
        nxt = depth
        try:
            while pending:
                fut = pending.pop(0)
                if nxt < len(items):
                    pending.append(ex.submit(func, items[nxt]))
                    nxt += 1
                yield fut.result()
        finally:
            for fut in pending:
                fut.cancel()


class _Reader:
    def __init__(self, path: str, wanted_topics: set[str] | None, on_batch,
                 part: tuple[float, float] | None = None,
                 limit: InflateLimit | None = None) -> None:
        self.path = path
        self.budget = Budget(limit if limit is not None else inflate_limit(path))
        #: set when the data section ends in an incomplete record (see :attr:`truncation`)
        self.truncation: str | None = None
        self.no_footer = False
        self.part = part
        self.wanted_topics = wanted_topics
        self.on_batch = on_batch
        self.schemas: dict[int, object] = {}
        self.raw_channels: dict[int, object] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.has_messages: set[int] = set()
        self.warnings: list[str] = []
        self.counts: dict[int, int] = {}

    # -- helpers -------------------------------------------------------------
    def err(self, msg: str) -> LogFormatError:
        """The error ``msg``; after a truncation, the truncation is named first."""
        first = f"{self.truncation}; after that: " if self.truncation else ""
        return LogFormatError(f"{self.path}: {first}{msg}")

    def warn(self, msg: str) -> None:
        msg = f"{self.path}: {msg}"
        log.warning(msg)
        self.warnings.append(msg)

    def wanted(self, cid: int) -> bool:
        ch = self.raw_channels.get(cid)
        if ch is None:
            return False
        return self.wanted_topics is None or ch.topic in self.wanted_topics

    def emit(self, cid: int, batch: Batch) -> None:
        self.has_messages.add(cid)
        self.on_batch(self.info(cid), batch)

    def info(self, cid: int) -> ChannelInfo:
        ch = self.raw_channels[cid]
        sc = self.schemas.get(ch.schema_id)
        return ChannelInfo(
            cid, ch.topic, ch.message_encoding,
            sc.name if sc is not None else "", sc.encoding if sc is not None else "",
            bytes(sc.data) if sc is not None else b"")

    def add_small(self, op: int, body: bytes) -> None:
        try:
            rec = _parse_small(op, body)
        except Exception as exc:  # mcap raises EndOfFile, struct.error, UnicodeDecodeError
            kind = {OP_SCHEMA: "Schema", OP_CHANNEL: "Channel"}.get(op, "Metadata")
            raise self.err(f"corrupt {kind} record ({type(exc).__name__}: {exc})") from None
        if op == OP_SCHEMA:
            self.schemas[rec.id] = rec
        elif op == OP_CHANNEL:
            self.raw_channels[rec.id] = rec
        elif op == OP_METADATA:
            self.metadata[rec.name] = dict(rec.metadata)

    # -- chunks --------------------------------------------------------------
    def decompress_chunk(self, fa: np.ndarray, pos: int, end: int) -> tuple[np.ndarray, int]:
        """Decompress the Chunk record at ``pos``; return (records, message_start_time)."""
        body = pos + 9
        if body + 32 > end:
            raise self.err(f"chunk at byte {pos} is cut short")
        start_t, _end_t, usize, crc, clen = struct.unpack_from("<QQQII", fa, body)
        cpos = body + 32
        if cpos + clen + 8 > end:
            raise self.err(f"chunk at byte {pos}: compression name runs past the record")
        compression = bytes(fa[cpos:cpos + clen]).decode("ascii", errors="replace")
        (rlen,) = struct.unpack_from("<Q", fa, cpos + clen)
        rpos = cpos + clen + 8
        if rpos + rlen > end:
            raise self.err(f"chunk at byte {pos}: records run past the record "
                           f"({rlen} bytes declared)")
        if compression not in ("", "lz4", "zstd"):
            raise self.err(f"chunk at byte {pos}: unknown compression {compression!r}; "
                           f"expected '', 'lz4' or 'zstd'")
        self.budget.add_bytes(f"chunk at byte {pos} ({compression or 'uncompressed'})", usize)
        if usize > MAX_CHUNK_BYTES:
            raise self.err(f"chunk at byte {pos} claims {usize} uncompressed bytes")
        raw = fa[rpos:rpos + rlen]
        try:
            out = self.inflate(raw, compression, int(usize), pos)
        except LogFormatError:
            raise
        except Exception as exc:  # lz4/zstd raise their own (RuntimeError, ZstdError)
            raise self.err(f"chunk at byte {pos} ({compression}) does not decompress: "
                           f"{exc}") from None
        if out.size != usize:
            raise self.err(f"chunk at byte {pos}: {out.size} bytes after decompression, "
                           f"header says {usize}")
        if crc and zlib.crc32(out) != crc:
            raise self.err(f"chunk at byte {pos}: CRC mismatch (corrupt data)")
        return out, start_t

    def inflate(self, raw: np.ndarray, compression: str, usize: int, pos: int) -> np.ndarray:
        """The chunk's records, inflated to at most ``usize`` bytes (its header's size).

        Nothing larger than ``usize`` is ever allocated: lz4 inflates through
        ``LZ4FrameDecompressor.decompress(max_length=usize)`` and a frame with more to give
        is refused; a zstd frame's own size field must equal ``usize`` (or be absent, then
        ``usize`` bounds the output buffer).
        """
        if compression == "":
            return raw.copy()
        if compression == "lz4":
            import lz4.frame

            # in pieces into one buffer of the declared size: lz4's own output buffer would
            # grow by copies, twice the chunk at its peak
            d = lz4.frame.LZ4FrameDecompressor()
            out = np.empty(usize, dtype=np.uint8)
            got, data = 0, raw.tobytes()
            while got < usize and not d.eof:
                piece = d.decompress(data, max_length=min(usize - got, LZ4_PIECE))
                data = b""
                if not piece:
                    break
                out[got:got + len(piece)] = np.frombuffer(piece, dtype=np.uint8)
                got += len(piece)
            if not d.eof and got >= usize and d.decompress(b"", max_length=1):
                raise self.err(f"chunk at byte {pos} (lz4) inflates past the {usize} bytes "
                               f"its header declares; refused")
            return out[:got]
        if compression == "zstd":
            import zstandard

            frame = raw.tobytes()
            # one-shot (2-3x faster than streaming), after checking the frame's own size
            # field against the chunk header so a corrupt one cannot make us allocate
            declared = zstandard.frame_content_size(frame)
            if declared not in (-1, usize):
                raise self.err(f"chunk at byte {pos}: zstd frame holds {declared} bytes, "
                               f"chunk header says {usize}")
            try:
                data = zstandard.ZstdDecompressor().decompress(
                    frame, max_output_size=max(usize, 1))
            except zstandard.ZstdError as exc:
                if declared != -1:
                    raise
                raise self.err(f"chunk at byte {pos} (zstd) does not inflate within the "
                               f"{usize} bytes its header declares ({exc}); refused") from None
            return np.frombuffer(data, dtype=np.uint8)
        raise self.err(f"chunk at byte {pos}: unknown compression {compression!r}; "
                       f"expected '', 'lz4' or 'zstd'")

    def scan_chunk_records(self, recs: np.ndarray, where: int) -> None:
        """Record-by-record pass over a decompressed chunk (no usable message index).

        A chunk of many records is walked and handed over in pieces of
        :data:`SCAN_PIECE_RECORDS`, so its index arrays are those of a piece.
        """
        pos: int | None = 0
        while pos is not None:
            (ops, offs), trunc, pos = scan_records(recs, pos, recs.size, SCAN_PIECE_RECORDS)
            if trunc is not None:
                raise self.err(f"chunk at byte {where}: record at {trunc} runs past the chunk")
            small = np.flatnonzero((ops == OP_SCHEMA) | (ops == OP_CHANNEL))
            for i in small:
                o = int(offs[i])
                (length,) = struct.unpack_from("<Q", recs, o + 1)
                self.add_small(int(ops[i]), recs[o + 9:o + 9 + length].tobytes())
            msg = offs[ops == OP_MESSAGE]
            del ops, offs
            self.add_messages(recs, msg)

    def add_messages(self, buf: np.ndarray, msg_offsets: np.ndarray) -> None:
        if msg_offsets.size == 0:
            return
        lengths = u64(buf, msg_offsets + 1)
        if (lengths < MSG_HEADER - 9).any():
            raise self.err("message record shorter than its fixed header")
        cids = _u16(buf, msg_offsets + 9)
        for cid in np.unique(cids):
            cid = int(cid)
            sel = msg_offsets[cids == cid]
            self.counts[cid] = self.counts.get(cid, 0) + sel.size
            if self.wanted(cid):
                self.emit(cid, Batch(buf, sel))

    def indexed_positions(self, fa, ci, cid: int, recs: np.ndarray) -> np.ndarray | None:
        """Message offsets of channel ``cid`` in a chunk from its MessageIndex, checked."""
        pos = ci.message_index_offsets.get(cid)
        if pos is None:
            return np.zeros(0, dtype=np.int64)
        if pos + 15 > fa.size or fa[pos] != OP_MESSAGE_INDEX:
            return None
        length, ch, rlen = struct.unpack_from("<QHI", fa, pos + 1)
        if ch != cid or rlen % 16 or pos + 15 + rlen > fa.size or rlen + 6 > length:
            return None
        entries = np.frombuffer(fa, dtype="<u8", count=rlen // 8, offset=pos + 15)
        offs = entries[1::2].astype(np.int64)
        if offs.size == 0:
            return offs
        if offs.min() < 0 or offs.max() + MSG_HEADER > recs.size:
            return None
        if not (recs[offs] == OP_MESSAGE).all() or not (_u16(recs, offs + 9) == cid).all():
            return None
        ends = offs + 9 + u64(recs, offs + 1)
        if ends.max() > recs.size:
            return None
        return offs

    # -- whole file ----------------------------------------------------------
    def read(self) -> McapContents:
        try:
            size = os.path.getsize(self.path)
        except OSError as exc:
            raise self.err(f"cannot read ({exc.strerror})") from None
        if size == 0:
            raise self.err("empty file; expected an MCAP recording")
        with open(self.path, "rb") as f:
            mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        fa = np.frombuffer(mm, dtype=np.uint8)
        if size < len(MAGIC) or bytes(fa[:8]) != MAGIC:
            raise self.err("not an MCAP file (bad magic); expected b'\\x89MCAP0\\r\\n'")
        summary = None
        if size >= 8 + 29 + 8 and bytes(fa[-8:]) == MAGIC:
            try:
                from mcap.reader import SeekingReader

                with open(self.path, "rb") as f:
                    summary = SeekingReader(f, validate_crcs=False).get_summary()
            except Exception as exc:  # library raises McapError, struct.error, EndOfFile...
                self.warn(f"summary section unreadable ({type(exc).__name__}: {exc}); "
                          f"scanning the data section")
                summary = None
        else:
            self.no_footer = True
            self.warn("no footer (file truncated or still being written); scanning the data "
                      "section and recovering every complete chunk")
        if summary is not None and summary.chunk_indexes and summary_is_complete(summary):
            self.read_indexed(fa, summary)
        else:
            # no summary, no chunk index, or a summary that does not repeat every Channel /
            # Schema record (writer options repeat_channels / repeat_schemas=False): those
            # records are only in the data section, so it is read from the start
            try:
                self.read_linear(fa, size)
            except SysidError as exc:  # a decoder's error after a truncation: name it first
                new = after_truncation(exc, self.path, self.truncation)
                if new is exc:
                    raise
                raise new from None
        return self.contents()

    def read_indexed(self, fa: np.ndarray, summary) -> None:
        self.schemas.update(summary.schemas)
        self.raw_channels.update(summary.channels)
        wanted = {cid for cid in self.raw_channels if self.wanted(cid)}
        for cid, n in getattr(summary.statistics, "channel_message_counts", {}).items():
            self.counts[cid] = n
        todo = [ci for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
                if not ci.message_index_offsets or wanted & set(ci.message_index_offsets)]
        if self.part is not None:
            todo = _share(todo, *self.part)

        def fetch(ci):
            pos = ci.chunk_start_offset
            if pos + 9 > fa.size or fa[pos] != OP_CHUNK:
                raise self.err(f"chunk index points at byte {pos}, which is not a chunk")
            (length,) = struct.unpack_from("<Q", fa, pos + 1)
            return self.decompress_chunk(fa, pos, min(pos + 9 + length, fa.size))

        # two processes already keep both cores busy: no prefetch thread then; nor for big
        # chunks, so that at most one inflated chunk is alive at a time
        big = _any_big(fa, [ci.chunk_start_offset for ci in todo]) or any(
            ci.uncompressed_size > PREFETCH_MAX_CHUNK_BYTES for ci in todo)
        depth = 0 if self.part is not None or big else 2
        for ci, (recs, _) in zip(todo, _prefetch(fetch, todo, depth), strict=True):
            has_index = bool(ci.message_index_offsets)
            pos = ci.chunk_start_offset
            positions = {}
            if has_index:
                for cid in wanted & set(ci.message_index_offsets):
                    positions[cid] = self.indexed_positions(fa, ci, cid, recs)
            if not has_index or any(p is None for p in positions.values()):
                if has_index:
                    self.warn(f"chunk at byte {pos}: message index inconsistent with the "
                              f"chunk; scanning it")
                saved = dict(self.counts)
                self.scan_chunk_records(recs, pos)
                self.counts = saved  # statistics already counted these
                continue
            for cid, offs in positions.items():
                if offs.size:
                    self.emit(cid, Batch(recs, offs))
        self.read_metadata(fa, summary)

    def read_metadata(self, fa: np.ndarray, summary) -> None:
        stats = summary.statistics
        if not summary.metadata_indexes and (stats is None or stats.metadata_count):
            # written without a metadata index: find the records in the (short) top level
            (ops, offs), _ = _scan(fa, 8, fa.size - 8, self.path)
            for o in offs[ops == OP_METADATA].tolist():
                (length,) = struct.unpack_from("<Q", fa, o + 1)
                self.add_small(OP_METADATA, fa[o + 9:o + 9 + length].tobytes())
            return
        for mi in summary.metadata_indexes:
            pos, length = mi.offset, mi.length
            if pos + length > fa.size or length < 9 or fa[pos] != OP_METADATA:
                self.warn(f"metadata index points at byte {pos}, which is not a metadata "
                          f"record; ignored")
                continue
            self.add_small(OP_METADATA, fa[pos + 9:pos + length].tobytes())

    def read_linear(self, fa: np.ndarray, size: int) -> None:
        if self.part is not None and self.part[0] > 0:
            return  # no chunk index to share the work by: the first part reads everything
        end = size
        (ops, offs), trunc = _scan(fa, 8, end, self.path)
        stop = np.flatnonzero((ops == OP_DATA_END) | (ops == OP_FOOTER))
        if stop.size:
            k = int(stop[0])
            if ops[k] == OP_DATA_END:
                # the DataEnd record's CRC covers every byte before it (incl. unchunked
                # messages, which have no CRC of their own)
                o = int(offs[k])
                (length,) = struct.unpack_from("<Q", fa, o + 1)
                if length >= 4:
                    (crc,) = struct.unpack_from("<I", fa, o + 9)
                    if crc and zlib.crc32(fa[:o]) != crc:
                        raise self.err("data section CRC mismatch (corrupt data)")
            ops, offs = ops[:k], offs[:k]
            trunc = None
        elif self.no_footer or trunc is not None:
            kept = size if trunc is None else trunc
            self.truncation = f"truncated at byte {size} (complete records end at byte {kept})"
        if ops.size == 0 or ops[0] != OP_HEADER:
            raise self.err("first record is not an MCAP Header")
        n_chunks = 0
        chunk_at = [o for op, o in zip(ops.tolist(), offs.tolist(), strict=True)
                    if op == OP_CHUNK]

        def fetch(o):
            (length,) = struct.unpack_from("<Q", fa, o + 1)
            return self.decompress_chunk(fa, o, o + 9 + length)

        chunks = _prefetch(fetch, chunk_at, 0 if _any_big(fa, chunk_at) else 2)
        for op, o in zip(ops.tolist(), offs.tolist(), strict=True):
            if op in (OP_SCHEMA, OP_CHANNEL, OP_METADATA):
                (length,) = struct.unpack_from("<Q", fa, o + 1)
                self.add_small(op, fa[o + 9:o + 9 + length].tobytes())
            elif op == OP_CHUNK:
                recs, _ = next(chunks)
                self.scan_chunk_records(recs, o)
                n_chunks += 1
        top = offs[ops == OP_MESSAGE]
        if top.size:
            self.add_messages(fa, top)
        if self.truncation is not None:
            kept = size if trunc is None else trunc
            self.truncation = (f"truncated at byte {size} (recovered {n_chunks} complete chunks "
                               f"and {top.size} top-level messages from the first {kept} "
                               f"bytes, {100.0 * kept / size:.1f} %)")
            self.warn(f"{self.truncation}; " + (
                f"{size - trunc} trailing bytes of an incomplete record dropped"
                if trunc is not None else "the file ends at a record boundary, without the "
                                          "rest of its data section"))

    def contents(self) -> McapContents:
        channels = {cid: self.info(cid) for cid in self.raw_channels}
        return McapContents(channels, self.has_messages, self.metadata, self.warnings,
                            self.counts, self.truncation)


def read_mcap_contents(path: str | os.PathLike, topics: set[str] | None,
                       on_batch, part: tuple[float, float] | None = None,
                       limit: InflateLimit | None = None) -> McapContents:
    """Read channels and metadata; hand the messages on ``topics`` (None: all) to ``on_batch``.

    ``on_batch(channel_info, batch)`` is called once per chunk and wanted channel, in file
    order, while the chunk's buffer is alive; nothing is kept after the call, so memory stays
    at one decompressed chunk plus what the callback keeps.  ``part=(lo, hi)`` hands over only
    the chunks in that fraction of the data (by uncompressed size; files with a chunk index;
    otherwise the part starting at 0 gets everything and the others nothing).  ``limit``
    (default: :func:`sysid.io.limits.inflate_limit` of the file) bounds every chunk's
    uncompressed size and their total, checked before a chunk is inflated.

    Raises
    ------
    LogFormatError
        Empty, not MCAP, corrupt beyond the last complete chunk.
    """
    return _Reader(os.fspath(path), topics, on_batch, part, limit).read()
