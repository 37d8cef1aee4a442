"""MCAP files: resolve the signal map against the channels, read and decode what it needs."""

from __future__ import annotations

import os

import numpy as np

from sysid.errors import LogFormatError, MissingSignalError, SignalMapError
from sysid.io.mcap_container import read_mcap_contents
from sysid.io.mcap_decode import decode_channel, first_message, has_field
from sysid.io.raw import METADATA_NAME, RawLog, RawSignal
from sysid.io.signal_map import SignalMap, SignalSpec

__all__ = ["read_mcap"]

TIME_SOURCES = ("log_time", "publish_time", "header")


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

    def __init__(self, path: str, smap: SignalMap, time_source: str) -> None:
        self.path = path
        self.smap = smap
        self.time_source = time_source
        self.plans: dict[int, list[SignalSpec]] = {}
        self.infos: dict[int, object] = {}
        self.t: dict[int, list] = {}
        self.cols: dict[int, dict] = {}
        self.fast: dict[int, bool] = {}

    def plan(self, info, batch) -> list[SignalSpec]:
        specs = []
        sample = None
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
        t, cols, fast = decode_channel(info, [batch], fields, time_source=self.time_source,
                                       where=f"{self.path}: topic {info.topic!r}")
        self.t.setdefault(cid, []).append(t)
        store = self.cols.setdefault(cid, {f: [] for f in fields})
        for f in fields:
            store[f].append(cols[f])
        self.fast[cid] = self.fast.get(cid, True) and fast


def read_mcap(path: str | os.PathLike, smap: SignalMap, time_source: str) -> RawLog:
    """Read the mapped signals of an MCAP file.

    With the default map each signal is looked up in the project's three layouts (bundled
    ``/steering``, then ``/steering/<signal>`` JSON ``value`` or ROS 2 ``data``) and skipped
    when absent; with a user map every entry must resolve.

    Raises
    ------
    MissingSignalError
        Topic or field not in the file (the message lists what the file contains).
    LogFormatError, SignalMapError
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
    col = _Collector(path, smap, time_source)
    contents = read_mcap_contents(path, _wanted_topics(smap), col)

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
    if not found:
        raise MissingSignalError(
            f"{path}: none of the project's signals found (looked for topics /steering and "
            f"/steering/<signal>); the file contains {_topics_listing(contents)}; pass a "
            f"signal map")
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
    return RawLog("mcap", signals, time_source, sort=True,
                  file_metadata=md, warnings=list(contents.warnings), fast_path=fast)
