"""MCAP files: resolve the signal map against the channels, read and decode what it needs."""

from __future__ import annotations

import os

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


def read_mcap(path: str | os.PathLike, smap: SignalMap, time_source: str) -> RawLog:
    """Read the mapped signals of an MCAP file.

    With the default map each signal is looked up in the project's three layouts and skipped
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
    contents = read_mcap_contents(path, _wanted_topics(smap))
    by_topic: dict[str, list] = {}
    for ch in contents.channels.values():
        by_topic.setdefault(ch.topic, []).append(ch)

    # resolve: signal -> (channel, spec)
    resolved: list[tuple[SignalSpec, object]] = []
    samples: dict[int, object] = {}
    for spec in smap.specs:
        if smap.is_default:
            chosen = None
            for cand in smap.candidates[spec.name]:
                s = SignalSpec(spec.name, cand, spec.scale, spec.offset, spec.unit)
                chans = [c for c in by_topic.get(s.topic, []) if contents.batches.get(c.id)]
                if not chans:
                    continue
                ch = chans[0]
                if ch.id not in samples:
                    samples[ch.id] = first_message(ch, contents.batches[ch.id],
                                                   f"{path}: topic {ch.topic!r}")
                if not has_field(samples[ch.id], s.field):
                    continue
                chosen = (s, ch)
                break
            if chosen is not None:
                resolved.append(chosen)
            continue
        chans = by_topic.get(spec.topic)
        if not chans:
            raise MissingSignalError(
                f"{path}: signal {spec.name!r}: topic {spec.topic!r} not in the file; it "
                f"contains {_topics_listing(contents)}")
        with_msgs = [c for c in chans if contents.batches.get(c.id)]
        if not with_msgs:
            raise MissingSignalError(
                f"{path}: signal {spec.name!r}: topic {spec.topic!r} has no messages "
                f"(expected samples of {spec.source!r})")
        resolved.append((spec, with_msgs[0]))
    if not resolved:
        raise MissingSignalError(
            f"{path}: none of the project's signals found (looked for topics /steering and "
            f"/steering/<signal>); the file contains {_topics_listing(contents)}; pass a "
            f"signal map")

    # decode each channel once for all of its fields
    per_channel: dict[int, list[SignalSpec]] = {}
    for spec, ch in resolved:
        per_channel.setdefault(ch.id, []).append(spec)
    signals: dict[str, RawSignal] = {}
    fast = {}
    for cid, specs in per_channel.items():
        ch = contents.channels[cid]
        fields = list(dict.fromkeys(s.field for s in specs))
        where = f"{path}: topic {ch.topic!r}"
        t, cols, used_fast = decode_channel(ch, contents.batches[cid], fields,
                                            time_source=time_source, where=where)
        for s in specs:
            signals[s.name] = RawSignal(t, s.apply(cols[s.field]), s.source)
            fast[s.name] = used_fast
    # keep the map's order
    order = [s.name for s in smap.specs if s.name in signals]
    md = contents.metadata.get(METADATA_NAME, {})
    if not isinstance(md, dict):
        raise LogFormatError(f"{path}: malformed {METADATA_NAME} metadata")
    return RawLog("mcap", {n: signals[n] for n in order}, time_source, sort=True,
                  file_metadata=md, warnings=list(contents.warnings), fast_path=fast)
