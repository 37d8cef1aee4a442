"""MCAP files: resolve the signal map against the channels, read and decode what it needs.

Each channel is resolved against the map at its first chunk (the default map tries the
project's layouts in order), then decoded chunk by chunk; only the decoded float64 columns
and int64 stamps are kept, so peak memory stays near twice the decoded arrays.  Files of at
least :data:`PARALLEL_MIN_BYTES` with a chunk index are decoded by two processes (a fork of
this one takes the last 55 % of the chunks); the result never depends on the split, which is
skipped in threaded processes and in ``load_many`` workers.
"""

from __future__ import annotations

import os

import numpy as np

from sysid.errors import LogFormatError, MissingSignalError, SignalMapError, SysidError
from sysid.io.limits import Budget, InflateLimit, inflate_limit
from sysid.io.mcap_container import Batch, read_mcap_contents
from sysid.io.mcap_decode import SUPPORTED_ENCODINGS, decode_channel, first_message, has_field
from sysid.io.messages import after_truncation
from sysid.io.raw import METADATA_NAME, RawLog, RawSignal
from sysid.io.signal_map import SignalMap, SignalSpec

__all__ = ["read_mcap"]

TIME_SOURCES = ("log_time", "publish_time", "header")
_ENCODINGS = "json, cdr (ROS 2) or protobuf"


def _topics_listing(contents) -> str:
    rows = []
    for ch in sorted(contents.channels.values(), key=lambda c: c.topic):
        n = contents.counts.get(ch.id)
        rows.append(f"{ch.topic} ({ch.message_encoding}"
                    f"{', ' + ch.schema_name if ch.schema_name else ''}"
                    f"{f', {n} messages' if n is not None else ''})")
    return ", ".join(rows) if rows else "no channels"


def _wanted_topics(smap: SignalMap) -> set[str]:
    if smap.is_default:
        return {SignalSpec(n, c).topic for n, cands in smap.candidates.items() for c in cands}
    return {s.topic for s in smap.specs}


class _Collector:
    """Resolves each channel against the map at its first batch and decodes batch by batch."""

    def __init__(self, path: str, smap: SignalMap, time_source: str,
                 limit: InflateLimit | None = None) -> None:
        self.path = path
        self.budget = Budget(limit if limit is not None else inflate_limit(path))
        self.smap = smap
        self.time_source = time_source
        self.plans: dict[int, list[SignalSpec]] = {}
        self.infos: dict[int, object] = {}
        self.t: dict[int, list] = {}
        self.cols: dict[int, dict] = {}
        self.fast: dict[int, bool] = {}
        self.child_warnings: list[str] = []
        #: default map: candidate topics skipped for an encoding the loader does not decode
        self.unsupported: dict[str, str] = {}

    def plan(self, info, batch) -> list[SignalSpec]:
        specs = []
        sample = None
        if self.smap.is_default and info.message_encoding not in SUPPORTED_ENCODINGS:
            # a foreign file's /steering topic in another encoding (ros1, cbor, ...): not one
            # of the project's layouts, so the file needs a signal map (reported by read_mcap)
            self.unsupported[info.topic] = info.message_encoding
            return specs
        for spec in self.smap.specs:
            if self.smap.is_default:
                for cand in self.smap.candidates[spec.name]:
                    s = SignalSpec(spec.name, cand, spec.scale, spec.offset, spec.unit)
                    if s.topic != info.topic:
                        continue
                    if sample is None:
                        sample = first_message(info, [batch], f"{self.path}: topic "
                                                              f"{info.topic!r}")
                    if has_field(sample, s.field):
                        specs.append(s)
                        break
            elif spec.topic == info.topic:
                specs.append(spec)
        return specs

    def __call__(self, info, batch) -> None:
        cid = info.id
        if cid not in self.plans:
            self.plans[cid] = self.plan(info, batch)
            self.infos[cid] = info
        specs = self.plans[cid]
        if not specs:
            return
        fields = list(dict.fromkeys(s.field for s in specs))
        offsets = batch.offsets
        if offsets.size > DECODE_SLICE:
            # a huge chunk in slices, so the decoder's temporaries stay those of a slice
            offsets = np.sort(offsets)
        for k in range(0, max(offsets.size, 1), DECODE_SLICE):
            part = batch if offsets is batch.offsets else Batch(batch.buf,
                                                                offsets[k:k + DECODE_SLICE])
            self.budget.add_samples(f"topic {info.topic!r}",
                                    part.offsets.size * (1 + len(fields)))
            t, cols, fast = decode_channel(info, [part], fields, time_source=self.time_source,
                                           where=f"{self.path}: topic {info.topic!r}")
            self.t.setdefault(cid, []).append(t)
            store = self.cols.setdefault(cid, {f: [] for f in fields})
            for f in fields:
                store[f].append(cols[f])
            self.fast[cid] = self.fast.get(cid, True) and fast


#: Messages of one channel decoded at a time (a chunk's batch beyond it is sliced).
DECODE_SLICE = 1 << 17
#: Files at least this large are decoded by two processes (each half of the chunks).
PARALLEL_MIN_BYTES = 16 << 20
#: Share of the chunks the parent decodes (it also builds the Recording afterwards; the
#: child pays for the fork and the pipe: 0.5 was the fastest of 0.45–0.70 on 1 M bundled
#: JSON messages, 0.77 s against 0.85 s at 0.45).
PARENT_SHARE = 0.5


#: Set in ``load_many``'s worker processes, which already use every core.
_IN_WORKER_POOL = False


def mark_pool_worker() -> None:
    """ProcessPoolExecutor initializer of ``load_many``: no nested split in its workers."""
    global _IN_WORKER_POOL
    _IN_WORKER_POOL = True


def can_split(path: str) -> bool:
    """True when loading ``path`` decodes its chunks on two processes (see ``_read_collect``).

    A fork needs several cores, a file of at least :data:`PARALLEL_MIN_BYTES`, a process
    with a single thread, and not to be inside ``load_many``'s worker pool already.
    """
    import threading

    return (hasattr(os, "fork") and (os.cpu_count() or 1) > 1
            and os.path.getsize(path) >= PARALLEL_MIN_BYTES
            and threading.active_count() == 1  # forking a threaded process is unsafe
            and not _IN_WORKER_POOL)


def _read_collect(path: str, smap: SignalMap, time_source: str, limit: InflateLimit):
    """Run the collector over the file, on two cores for large indexed files.

    The child process (``os.fork``: no start-up cost, the file is shared through the page
    cache) decodes the last 55 % of the chunks and streams its arrays back through a pipe
    straight into preallocated numpy buffers; the parent decodes the first half meanwhile.
    Any failure in the child (or channels resolved differently) makes the parent read the
    second half itself, so the result never depends on the split.
    """
    wanted = _wanted_topics(smap)
    col = _Collector(path, smap, time_source, limit)
    if not can_split(path):
        return col, read_mcap_contents(path, wanted, col, limit=limit)
    import pickle

    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child: never returns
        code = 0
        try:
            os.close(r)
            child = _Collector(path, smap, time_source, limit)
            contents = read_mcap_contents(path, wanted, child, part=(PARENT_SHARE, 1.0),
                                          limit=limit)
            arrays = []
            layout = {}
            for cid, ts in child.t.items():
                t = np.concatenate(ts) if ts else np.zeros(0, np.int64)
                cols = {f: np.concatenate(v) for f, v in child.cols[cid].items()}
                layout[cid] = (t.size, list(cols))
                arrays += [t, *cols.values()]
            head = pickle.dumps((child.plans, child.infos, child.fast, layout,
                                 contents.warnings, child.unsupported))
            with os.fdopen(w, "wb") as out:
                out.write(len(head).to_bytes(8, "little") + head)
                for a in arrays:
                    out.write(memoryview(np.ascontiguousarray(a)).cast("B"))
        except BaseException:  # noqa: BLE001 - reported as "no result"; parent reads itself
            code = 1
        finally:
            os._exit(code)
    os.close(w)
    got = None
    try:
        contents = read_mcap_contents(path, wanted, col, part=(0.0, PARENT_SHARE),
                                      limit=limit)
        with os.fdopen(r, "rb") as inp:
            got = _receive(inp)
    finally:
        _, status = os.waitpid(pid, 0)
    if got is None or status != 0 or not _merge(col, *got):
        contents = _second_half(path, wanted, col, contents, limit)
    return col, contents


def _read_exact(inp, buf) -> bool:
    mv = memoryview(buf).cast("B")
    while mv.nbytes:
        n = inp.readinto(mv)
        if not n:
            return False
        mv = mv[n:]
    return True


def _receive(inp):
    import pickle

    size = inp.read(8)
    if len(size) != 8:
        return None
    head = inp.read(int.from_bytes(size, "little"))
    plans, infos, fast, layout, warnings, unsupported = pickle.loads(head)
    data = {}
    for cid, (n, fields) in layout.items():
        t = np.empty(n, dtype=np.int64)
        cols = {f: np.empty(n, dtype=np.float64) for f in fields}
        for a in (t, *cols.values()):
            if not _read_exact(inp, a):
                return None
        data[cid] = (t, cols)
    return plans, infos, fast, data, warnings, unsupported


def _merge(col: _Collector, plans, infos, fast, data, warnings, unsupported) -> bool:
    """Append the child's half after the parent's; False if the two resolved differently."""
    for cid, specs in plans.items():
        if cid in col.plans and col.plans[cid] != specs:
            return False
    for cid, specs in plans.items():
        col.plans.setdefault(cid, specs)
        col.infos.setdefault(cid, infos[cid])
    for cid, (t, cols) in data.items():
        col.t.setdefault(cid, []).append(t)
        store = col.cols.setdefault(cid, {f: [] for f in cols})
        for f, v in cols.items():
            store[f].append(v)
        col.fast[cid] = col.fast.get(cid, True) and fast.get(cid, True)
    col.child_warnings = list(warnings)
    col.unsupported.update(unsupported)
    return True


def _second_half(path, wanted, col, contents, limit):
    """Fallback: read the child's share in this process."""
    part2 = read_mcap_contents(path, wanted, col, part=(PARENT_SHARE, 1.0), limit=limit)
    contents.warnings.extend(w for w in part2.warnings if w not in contents.warnings)
    contents.with_messages |= part2.with_messages
    return contents


def read_mcap(path: str | os.PathLike, smap: SignalMap, time_source: str,
              limit: InflateLimit | None = None) -> RawLog:
    """Read the mapped signals of an MCAP file.

    With the default map each signal is looked up in the project's three layouts (bundled
    ``/steering``, then ``/steering/<signal>`` JSON ``value`` or ROS 2 ``data``; protobuf
    messages with a ``value`` field too) and skipped when absent; candidate topics in an
    encoding the loader does not decode (``ros1``, ...) are skipped with a warning.  With a
    user map every entry must resolve.

    Raises
    ------
    MissingSignalError
        Topic or field not in the file, or (default map) none of the project's signals in
        it; the message lists the file's topics with their encodings.  After a truncated
        file's recovery every error names the truncation first.
    LogFormatError, SignalMapError
        Also a chunk or a file that inflates past ``limit`` (default:
        :func:`sysid.io.limits.inflate_limit`).
    """
    path = os.fspath(path)
    if smap.time is not None:
        time_source = smap.time
    if time_source not in TIME_SOURCES:
        raise SignalMapError(f"{path}: time source {time_source!r} for MCAP; expected one of "
                             f"{TIME_SOURCES}")
    if smap.fs is not None:
        raise SignalMapError(f"{path}: fs in the signal map is for files without time "
                             f"stamps; MCAP messages carry their own")
    limit = limit if limit is not None else inflate_limit(path)
    col, contents = _read_collect(path, smap, time_source, limit)
    try:
        raw = _resolve(path, smap, time_source, col, contents)
    except SysidError as exc:
        new = after_truncation(exc, path, contents.truncation)
        if new is exc:
            raise
        raise new from None
    return raw


def _resolve(path: str, smap: SignalMap, time_source: str, col: _Collector,
             contents) -> RawLog:
    """The RawLog of the channels the collector resolved against the map."""

    # which channel each signal came from (default map: first candidate layout found)
    found: dict[str, tuple[int, SignalSpec]] = {}
    for spec in smap.specs:
        options = []
        for cid, specs in col.plans.items():
            for s in specs:
                if s.name == spec.name:
                    options.append((cid, s))
        if smap.is_default and options:
            rank = {c: i for i, c in enumerate(smap.candidates[spec.name])}
            options.sort(key=lambda o: rank[o[1].source])
        if options:
            found[spec.name] = options[0]
        elif not smap.is_default:
            topics = {c.topic for c in contents.channels.values()}
            if spec.topic in topics:
                raise MissingSignalError(
                    f"{path}: signal {spec.name!r}: topic {spec.topic!r} has no messages "
                    f"(expected samples of {spec.source!r})")
            raise MissingSignalError(
                f"{path}: signal {spec.name!r}: topic {spec.topic!r} not in the file; it "
                f"contains {_topics_listing(contents)}")
    skipped = "".join(f"; {topic} is {enc!r}, which the loader does not decode"
                      for topic, enc in sorted(col.unsupported.items()))
    if not found:
        raise MissingSignalError(
            f"{path}: none of the project's signals found (looked for topics /steering and "
            f"/steering/<signal> in {_ENCODINGS}{skipped}); the file contains "
            f"{_topics_listing(contents)}; pass a signal map (--signals MAP, or signals= in "
            f"sysid.load) naming a '<topic>:<field>' for each signal (draft one with: "
            f"sysid map {path})")
    signals: dict[str, RawSignal] = {}
    stamps: dict[int, object] = {}
    for name, (cid, s) in found.items():
        if cid not in stamps:
            stamps[cid] = np.concatenate(col.t.pop(cid))
        pieces = col.cols[cid][s.field]
        values = pieces[0] if len(pieces) == 1 else np.concatenate(pieces)
        signals[name] = RawSignal(stamps[cid], s.apply(values), s.source)
    col.cols.clear()
    md = contents.metadata.get(METADATA_NAME, {})
    if not isinstance(md, dict):
        raise LogFormatError(f"{path}: malformed {METADATA_NAME} metadata")
    fast = {name: col.fast.get(cid, False) for name, (cid, _) in found.items()}
    warnings = list(contents.warnings)
    warnings += [w for w in col.child_warnings if w not in warnings]
    if skipped:
        warnings.append(f"{path}: default map: {skipped[2:]}; skipped")
    return RawLog("mcap", signals, time_source, sort=True,
                  file_metadata=md, warnings=warnings, fast_path=fast)
