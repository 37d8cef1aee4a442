"""Fuzz campaign of the log readers: byte flips, truncations and length-field edits.

Seeds: the shipped MCAP logs in ``datasets/`` (whole), small copies of them (their first
messages, rewritten with the official MCAP writer in each file's own layout and compression,
plus an uncompressed one whose inner records can be edited), and MAT v5 (zlib and plain),
MAT v7.3 (HDF5), CSV (comma; semicolon with decimal comma) and Parquet logs made from a
shipped log's first rows.

Mutations, each drawn from a seeded generator (mutant ``i`` of a seed is reproducible):

* ``flip``: 1 to 4 bytes XOR-ed with a random non-zero byte;
* ``truncate``: the file cut at a random length;
* ``length``: a length or size field set to an edge value (0, 1, 2^31, 2^32, 2^63, 2^64 - 1,
  the value +-1, x2, x1000, random): MCAP record lengths, chunk sizes and compression-name
  lengths, chunk-index offsets and sizes, message-index offsets, footer offsets (the records
  of uncompressed chunks too); MAT v5 element byte counts and dimensions; the Parquet footer
  length; aligned words of the HDF5 file; for CSV a field replaced by an edge text.

Every mutant is loaded in-process by ``sysid.io.load`` inside a forked child that takes a
batch of mutants (its peak RSS is the batch's memory); the parent watches each mutant's
progress and kills a child stuck for more than ``--hang-s`` seconds (a *hang*).  An outcome
is ``ok`` (loaded), ``typed`` (a SysidError whose message is one line) or a failure:
``untyped`` (any other exception: a traceback for a user), ``multiline`` (a typed error over
several lines), ``memory`` (a MemoryError turned into an error), ``hang`` or ``crash`` (the
child died).  Targets: no failure at all, peak RSS < 768 MB.

Run: ``python benchmarks/fuzz_readers.py [--mutants 10000] [--batch 250] [--seed 0]``
(about 10 minutes on one core for 10,000).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import multiprocessing as mp
import os
import resource
import struct
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATASETS = ROOT / "datasets"
EDGES = (0, 1, 2, 7, 8, 9, (1 << 31) - 1, 1 << 31, (1 << 32) - 1, 1 << 32, (1 << 32) + 1,
         (1 << 63) - 1, 1 << 63, (1 << 64) - 1)
FAILURES = ("untyped", "multiline", "memory", "hang", "crash")
#: Address space of a batch child: a regression gives MemoryError, not the machine's memory.
CHILD_AS_BYTES = 3 << 30


# -- seeds ---------------------------------------------------------------------------------

def small_mcap_copy(src: Path, dst: Path, n_messages: int, compression: str | None = None,
                    chunk_size: int = 8192) -> Path:
    """The first ``n_messages`` messages of ``src`` with its schemas, channels and metadata,
    rewritten by the official writer in chunks of ``chunk_size`` (``compression``: the
    file's own unless given)."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with open(src, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        comp = compression or summary.chunk_indexes[0].compression or "none"
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        with open(dst, "wb") as out:
            w = Writer(out, compression={"zstd": CompressionType.ZSTD,
                                         "lz4": CompressionType.LZ4,
                                         "none": CompressionType.NONE}[comp],
                       chunk_size=chunk_size)
            w.start(profile=header.profile, library=header.library)
            schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data)
                          for sid, s in summary.schemas.items()}
            channel_ids = {cid: w.register_channel(c.topic, c.message_encoding,
                                                   schema_ids.get(c.schema_id, 0), c.metadata)
                           for cid, c in summary.channels.items()}
            for name, md in metadata:
                w.add_metadata(name, md)
            for i, (_s, ch, msg) in enumerate(reader.iter_messages(log_time_order=False)):
                if i >= n_messages:
                    break
                w.add_message(channel_ids[ch.id], msg.log_time, msg.data, msg.publish_time,
                              msg.sequence)
            w.finish()
    return dst


def _table_seeds(work: Path) -> list[Path]:
    import h5py
    import pandas as pd
    import scipy.io

    import sysid.io

    rec = sysid.io.load(DATASETS / "epas_open_loop_p11_per_topic_json_zstd.mcap")
    df = rec.signals.iloc[:300]
    t = df.index.to_numpy()
    cols = {k: df[k].to_numpy() for k in df.columns}
    out = []
    p = work / "seed_comma.csv"
    pd.DataFrame({"time": t, **cols}).to_csv(p, index=False)
    out.append(p)
    p = work / "seed_semicolon.csv"
    pd.DataFrame({"time": t, **cols}).to_csv(p, index=False, sep=";", decimal=",")
    out.append(p)
    p = work / "seed.parquet"
    pd.DataFrame({"time": t, **cols}).to_parquet(p, index=False)
    out.append(p)
    for name, compress in (("seed_zlib.mat", True), ("seed_plain.mat", False)):
        p = work / name
        scipy.io.savemat(p, {"t": t, **cols}, do_compression=compress)
        out.append(p)
    p = work / "seed_v73.mat"
    with h5py.File(p, "w", userblock_size=512) as f:
        f.create_dataset("t", data=t.reshape(1, -1), compression="gzip")
        for k, v in cols.items():
            f.create_dataset(k, data=v.reshape(1, -1), compression="gzip")
    with open(p, "r+b") as f:
        f.write(b"MATLAB 7.3 MAT-file, made by benchmarks/fuzz_readers.py".ljust(116, b" "))
    out.append(p)
    return out


@dataclass
class Seed:
    """One seed file and how many mutants it gets."""

    path: Path
    share: float
    kind: str  # mcap, mat5, mat73, csv, parquet


def make_seeds(work: Path) -> list[Seed]:
    """The seeds and their shares of the mutants (summing to 1)."""
    shipped = sorted(DATASETS.glob("*.mcap"))
    seeds = [Seed(p, 0.02, "mcap") for p in shipped]  # whole files: slow to load, fewer
    small = []
    for p in shipped:
        small.append(small_mcap_copy(p, work / f"small_{p.name}", 1500))
    small.append(small_mcap_copy(shipped[0], work / "small_uncompressed.mcap", 800, "none"))
    seeds += [Seed(p, 0.52 / len(small), "mcap") for p in small]
    tables = _table_seeds(work)
    shares = {".csv": 0.06, ".parquet": 0.08, ".mat": 0.08}
    for p in tables:
        kind = {"csv": "csv", "parquet": "parquet"}.get(p.suffix[1:], "mat")
        if kind == "mat":
            kind = "mat73" if "v73" in p.name else "mat5"
        seeds.append(Seed(p, shares[p.suffix], kind))
    total = sum(s.share for s in seeds)
    for s in seeds:
        s.share /= total
    return seeds


# -- length fields -----------------------------------------------------------------------

def _mcap_fields(data: bytes, start: int, end: int, width_out: list, depth: int = 0) -> None:
    """(position, width) of the length-like fields of the MCAP records in data[start:end]."""
    pos = start
    while pos + 9 <= end:
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        width_out.append((pos + 1, 8))
        body, nxt = pos + 9, pos + 9 + length
        if nxt > end:
            return
        if op == 0x06 and body + 32 <= nxt:  # chunk: usize, crc, compression length, records
            width_out += [(body + 16, 8), (body + 28, 4)]
            (clen,) = struct.unpack_from("<I", data, body + 28)
            rl = body + 32 + clen
            if rl + 8 <= nxt:
                width_out.append((rl, 8))
                if clen == 0 and depth == 0:  # uncompressed: its records too
                    _mcap_fields(data, rl + 8, nxt, width_out, depth + 1)
        elif op == 0x08 and body + 36 <= nxt:  # chunk index: offset, length, map, sizes
            width_out += [(body + 16, 8), (body + 24, 8), (body + 32, 4), (nxt - 16, 8),
                          (nxt - 8, 8)]
        elif op == 0x07 and body + 22 <= nxt:  # message index: records length, an offset
            width_out += [(body + 2, 4), (body + 14, 8)]
        elif op == 0x02 and body + 16 <= nxt:  # footer: summary start, summary offsets start
            width_out += [(body, 8), (body + 8, 8)]
        elif op in (0x03, 0x04, 0x05, 0x0C) and body + 4 <= nxt:
            width_out.append((body + 2, 4) if op in (0x03, 0x04) else (body, 4))
        pos = nxt


def _mat5_fields(data: bytes) -> list[tuple[int, int]]:
    out = []
    pos = 128
    while pos + 8 <= len(data):
        t, n = struct.unpack_from("<II", data, pos)
        out.append((pos + 4, 4))
        if t == 14:  # plain matrix: flags, dims (and each dim), name, data tags
            sub = pos + 8
            for _ in range(4):
                if sub + 8 > len(data):
                    break
                st, sn = struct.unpack_from("<II", data, sub)
                if st >> 16:
                    out.append((sub, 4))
                    sub += 8
                    continue
                out.append((sub + 4, 4))
                if st == 5:
                    out += [(sub + 8 + 4 * k, 4) for k in range(min(sn // 4, 4))]
                sub += 8 + sn + (-sn % 8)
        pos += 8 + n + ((-n % 8) if t != 15 else 0)
    return out


def length_fields(data: bytes, kind: str, rng) -> list[tuple[int, int]]:
    """Candidate (position, width) fields of a seed's bytes."""
    if kind == "mcap":
        out: list = []
        _mcap_fields(data, 8, len(data) - 8, out)
        return out
    if kind == "mat5":
        return _mat5_fields(data)
    if kind == "parquet":
        return [(len(data) - 8, 4)] + [(int(p), 4) for p in
                                       rng.integers(4, max(len(data) - 12, 5), 8)]
    words = rng.integers(0, max(len(data) // 8 - 1, 1), 16) * 8  # mat73: aligned words
    return [(int(p), int(rng.choice([4, 8]))) for p in words]


def _edge(rng, old: int, width: int) -> int:
    top = (1 << (8 * width)) - 1
    choices = [*EDGES, old + 1, old - 1, old * 2, old * 1000, int(rng.integers(0, 1 << 62))]
    return int(choices[int(rng.integers(len(choices)))]) & top


_CSV_EDGES = ("", "nan", "1e308", "-1e309", "9" * 400, "0x10", '"', ",,,,", ";", "\t",
              "\x00", "1,5", "=1+2", "1" * 100_000, "é", "\r", "\n" * 50)


def mutate(data: bytes, kind: str, rng, fields: list) -> tuple[str, bytes]:
    """One mutant of ``data``: (mutation name, bytes)."""
    how = ("flip", "truncate", "length")[int(rng.integers(3))]
    if how == "truncate":
        return how, data[:int(rng.integers(0, len(data)))]
    buf = bytearray(data)
    if how == "flip" or (not fields and kind != "csv"):
        for _ in range(int(rng.integers(1, 5))):
            buf[int(rng.integers(len(buf)))] ^= int(rng.integers(1, 256))
        return "flip", bytes(buf)
    if kind == "csv":
        lines = data.split(b"\n")
        i = int(rng.integers(len(lines)))
        sep = b";" if b";" in lines[0] else b","
        cells = lines[i].split(sep)
        j = int(rng.integers(len(cells)))
        cells[j] = _CSV_EDGES[int(rng.integers(len(_CSV_EDGES)))].encode()
        lines[i] = sep.join(cells)
        if rng.random() < 0.2:
            lines.insert(i, lines[i])
        return "length", b"\n".join(lines)
    pos, width = fields[int(rng.integers(len(fields)))]
    if pos + width > len(buf):
        return "length", bytes(buf)
    fmt = "<Q" if width == 8 else "<I"
    (old,) = struct.unpack_from(fmt, buf, pos)
    struct.pack_into(fmt, buf, pos, _edge(rng, old, width))
    return "length", bytes(buf)


# -- one batch in a forked child ---------------------------------------------------------

def _classify(exc: BaseException | None) -> tuple[str, str]:
    from sysid.errors import SysidError

    if exc is None:
        return "ok", ""
    msg = str(exc)
    if isinstance(exc, SysidError):
        if "MemoryError" in msg:
            return "memory", msg
        return ("multiline" if "\n" in msg.strip() or not msg.strip() else "typed"), msg
    return "untyped", f"{type(exc).__name__}: {msg}"


def _batch(conn, seeds: list[Seed], jobs: list[tuple[int, int]], seed: int, work: str) -> None:
    """Child: run ``jobs`` (seed index, mutant index); send ("start", i) and ("done", ...)."""
    resource.setrlimit(resource.RLIMIT_AS, (CHILD_AS_BYTES, CHILD_AS_BYTES))
    logging.disable(logging.CRITICAL)
    import warnings

    warnings.simplefilter("ignore")
    from sysid.io import load

    cache: dict[int, tuple[bytes, list]] = {}
    for n, (si, mi) in enumerate(jobs):
        s = seeds[si]
        rng = np.random.default_rng([seed, si, mi])
        if si not in cache:
            data = s.path.read_bytes()
            cache = {si: (data, length_fields(data, s.kind, np.random.default_rng(si)))}
        data, fields = cache[si]
        how, mutant = mutate(data, s.kind, rng, fields)
        p = Path(work) / f"m{os.getpid()}{s.path.suffix}"
        p.write_bytes(mutant)
        conn.send(("start", n))
        t0 = time.perf_counter()
        try:
            load(p)
            exc = None
        except BaseException as e:  # noqa: BLE001 - classified, never re-raised
            exc = e
        outcome, msg = _classify(exc)
        conn.send(("done", n, s.kind, how, outcome, msg[:300], time.perf_counter() - t0))
    conn.send(("rss", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024))
    conn.close()


@dataclass
class CampaignResult:
    """Counts of a campaign."""

    mutants: int = 0
    outcomes: Counter = field(default_factory=Counter)
    by_kind: Counter = field(default_factory=Counter)
    by_mutation: Counter = field(default_factory=Counter)
    failures: list = field(default_factory=list)
    peak_rss_bytes: int = 0
    slowest_s: float = 0.0
    seconds: float = 0.0

    @property
    def n_failures(self) -> int:
        return sum(self.outcomes[k] for k in FAILURES)

    def summary(self) -> dict:
        return {"mutants": self.mutants, "outcomes": dict(self.outcomes),
                "by_format": dict(self.by_kind), "by_mutation": dict(self.by_mutation),
                "failures": self.failures[:20],
                "peak_rss_mb": round(self.peak_rss_bytes / 2**20, 1),
                "slowest_mutant_s": round(self.slowest_s, 2), "seconds": round(self.seconds, 1)}


def _run_jobs(seeds, jobs, seed, work, hang_s, res: CampaignResult) -> None:
    """Run ``jobs`` in forked children, restarting after a hang or a crash."""
    ctx = mp.get_context("fork")
    todo = list(jobs)
    while todo:
        parent, child = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_batch, args=(child, seeds, todo, seed, work))
        proc.start()
        child.close()
        current, finished = None, 0
        while True:
            if not parent.poll(hang_s):
                kind = "hang"
                break
            try:
                msg = parent.recv()
            except EOFError:
                kind = "crash"
                break
            if msg[0] == "start":
                current = msg[1]
            elif msg[0] == "done":
                _, n, fmt, how, outcome, text, secs = msg
                res.mutants += 1
                res.outcomes[outcome] += 1
                res.by_kind[fmt] += 1
                res.by_mutation[how] += 1
                res.slowest_s = max(res.slowest_s, secs)
                if outcome in FAILURES:
                    res.failures.append((seeds[todo[n][0]].path.name, todo[n][1], how,
                                         outcome, text))
                finished = n + 1
                current = None
            elif msg[0] == "rss":
                res.peak_rss_bytes = max(res.peak_rss_bytes, msg[1])
                kind = None
                break
        if kind is None:
            proc.join()
            return
        proc.kill()
        proc.join()
        bad = current if current is not None else finished
        si, mi = todo[bad]
        res.mutants += 1
        res.outcomes[kind] += 1
        res.by_kind[seeds[si].kind] += 1
        res.failures.append((seeds[si].path.name, mi, "?", kind, f"exit {proc.exitcode}"))
        todo = todo[bad + 1:]
    return


def run_campaign(total: int = 10_000, batch: int = 250, seed: int = 0, hang_s: float = 10.0,
                 work: Path | None = None) -> CampaignResult:
    """Make the seeds, ``total`` mutants over them by share, run them in batches."""
    import sysid.io  # noqa: F401 - imported once here, inherited by every forked child

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="sysid-fuzz-") as tmp:
        work = Path(tmp) if work is None else work
        seeds = make_seeds(work)
        jobs = []
        for si, s in enumerate(seeds):
            jobs += [(si, mi) for mi in range(max(1, math.ceil(s.share * total)))]
        res = CampaignResult()
        order = np.random.default_rng(seed).permutation(len(jobs))
        jobs = [jobs[i] for i in order]
        for k in range(0, len(jobs), batch):
            _run_jobs(seeds, jobs[k:k + batch], seed, str(work), hang_s, res)
        res.peak_rss_bytes = max(res.peak_rss_bytes, resource.getrusage(
            resource.RUSAGE_CHILDREN).ru_maxrss * 1024)
    res.seconds = time.perf_counter() - t0
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mutants", type=int, default=10_000)
    ap.add_argument("--batch", type=int, default=250)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hang-s", type=float, default=10.0)
    args = ap.parse_args(argv)
    res = run_campaign(args.mutants, args.batch, args.seed, args.hang_s)
    print(json.dumps(res.summary(), indent=1))
    ok = res.n_failures == 0 and res.peak_rss_bytes < 768 * 2**20
    print(f"{res.mutants} mutants: {res.outcomes['ok']} loaded, {res.outcomes['typed']} typed "
          f"one-line errors, {res.n_failures} failures "
          f"({', '.join(f'{k} {res.outcomes[k]}' for k in FAILURES)}); peak RSS "
          f"{res.peak_rss_bytes / 2**20:.0f} MB; slowest mutant {res.slowest_s:.2f} s; "
          f"{res.seconds:.0f} s in all -> {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    raise SystemExit(main())
