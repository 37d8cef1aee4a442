"""Benchmark ``sysid.io.load`` against the mcap library's per-message reference path.

Makes three MCAP files of >= 1 M messages in a temporary directory (the project's layouts:
bundled JSON on ``/steering``, per-topic JSON ``/steering/<signal>`` {"value"}, per-topic
ROS 2 std_msgs/msg/Float64), then, side by side in one run on the same files:

* reference: ``make_reader(f).iter_messages(topics)`` + ``json.loads`` (JSON), or
  ``make_reader(f, decoder_factories=[ros2]).iter_decoded_messages(topics)`` (ROS 2), filling
  float64 arrays and log_time stamps;
* ``sysid.io.load(path)``: the whole pipeline to a Recording (container, decode, time base,
  DataFrame).

Checks both give identical values and stamps, and prints the speed ratio and the peak traced
memory of ``load`` (tracemalloc; numpy buffers are traced, the read-only mmap of the file is
not) relative to the decoded arrays the reference builds (float64 values of every signal and the
int64 log_time stamps of every channel).

Run: ``python benchmarks/bench_load.py [--n 1000000] [--repeat 3]``.
Targets (issue 5): >= 20x for bundled and per-topic JSON, >= 50x for ROS 2 Float64 per topic,
peak memory <= 3x the decoded arrays.
"""

from __future__ import annotations

import argparse
import json
import struct
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

SIGNALS = ("M_mot", "theta_p", "omega_p", "M_tb", "omega_s", "M_d", "theta_p_ref")
T0 = 1_765_000_000_000_000_000
FLOAT64_MSGDEF = b"float64 data"


def _values(n: int, k: int) -> np.ndarray:
    rng = np.random.default_rng(5)
    return rng.standard_normal((n, k))


def write_bundled(path: Path, n: int) -> int:
    from mcap.writer import Writer

    vals = _values(n, len(SIGNALS)).tolist()
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("steering", "jsonschema", b'{"type": "object"}')
        cid = w.register_channel("/steering", "json", sid)
        for i, row in enumerate(vals):
            t = T0 + i * 1_000_000
            w.add_message(cid, t, json.dumps(dict(zip(SIGNALS, row, strict=True))).encode(), t)
        w.finish()
    return n


def write_per_topic(path: Path, n_total: int, ros2: bool) -> int:
    from mcap.writer import Writer

    n = -(-n_total // len(SIGNALS))
    vals = _values(n, len(SIGNALS))
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2" if ros2 else "")
        if ros2:
            sid = w.register_schema("std_msgs/msg/Float64", "ros2msg", FLOAT64_MSGDEF)
        else:
            sid = w.register_schema("value", "jsonschema", b'{"type": "object"}')
        cids = [w.register_channel(f"/steering/{s}", "cdr" if ros2 else "json", sid)
                for s in SIGNALS]
        pack = struct.Struct("<4sd").pack
        for i in range(n):
            t = T0 + i * 1_000_000
            for j, cid in enumerate(cids):
                v = float(vals[i, j])
                # byte-identical to what mcap_ros2's encoder writes for Float64
                data = pack(b"\x00\x01\x00\x00", v) if ros2 else json.dumps({"value": v}).encode()
                w.add_message(cid, t, data, t)
        w.finish()
    return n * len(SIGNALS)


def reference_json(path: Path, bundled: bool):
    from mcap.reader import make_reader

    cols = {s: [] for s in SIGNALS}
    stamps = {s: [] for s in SIGNALS}
    with open(path, "rb") as f:
        r = make_reader(f)
        for _schema, channel, message in r.iter_messages():
            obj = json.loads(message.data)
            if bundled:
                for s in SIGNALS:
                    cols[s].append(obj[s])
                stamps[SIGNALS[0]].append(message.log_time)
            else:
                s = channel.topic.rsplit("/", 1)[1]
                cols[s].append(obj["value"])
                stamps[s].append(message.log_time)
    return ({s: np.array(v) for s, v in cols.items()},
            {s: np.array(v, dtype=np.int64) for s, v in stamps.items() if v})


def reference_ros2(path: Path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    cols = {s: [] for s in SIGNALS}
    stamps = {s: [] for s in SIGNALS}
    with open(path, "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in r.iter_decoded_messages():
            s = channel.topic.rsplit("/", 1)[1]
            cols[s].append(decoded.data)
            stamps[s].append(message.log_time)
    return ({s: np.array(v) for s, v in cols.items()},
            {s: np.array(v, dtype=np.int64) for s, v in stamps.items()})


def run_case(name: str, path: Path, n_messages: int, reference, repeat: int) -> dict:
    import sysid.io
    from sysid.io import mcap_load

    t, c = time.perf_counter(), time.process_time()
    ref_vals, ref_stamps = reference()
    t_ref, c_ref = time.perf_counter() - t, time.process_time() - c
    import os

    times, cpus = [], []
    for _ in range(repeat):
        t, c, k = time.perf_counter(), time.process_time(), os.times()
        rec = sysid.io.load(path)
        times.append(time.perf_counter() - t)
        k2 = os.times()  # + the forked helper's cpu (reaped inside load)
        cpus.append(time.process_time() - c + (k2.children_user - k.children_user)
                    + (k2.children_system - k.children_system))
    t_fast = min(times)
    stamps = next(iter(ref_stamps.values()))
    assert np.array_equal(rec.time_ns, stamps), "stamps differ from the reference"
    for s in SIGNALS:
        assert np.array_equal(rec.signals[s].to_numpy(), ref_vals[s]), f"{s} differs"
    decoded_bytes = (sum(v.nbytes for v in ref_vals.values())
                     + sum(v.nbytes for v in ref_stamps.values()))
    del rec
    # memory: serial path, so that tracemalloc sees every buffer (a forked helper would not be)
    saved = mcap_load.PARALLEL_MIN_BYTES
    mcap_load.PARALLEL_MIN_BYTES = 1 << 62
    t = time.perf_counter()
    sysid.io.load(path)
    t_serial = time.perf_counter() - t
    tracemalloc.start()
    rec = sysid.io.load(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    mcap_load.PARALLEL_MIN_BYTES = saved
    del rec
    return {"case": name, "messages": n_messages, "file_MB": path.stat().st_size / 1e6,
            "reference_s": t_ref, "reference_cpu_s": c_ref, "load_s": t_fast,
            "load_cpu_s": min(cpus), "serial_s": t_serial, "speedup": t_ref / t_fast,
            "speedup_serial": t_ref / t_serial,
            "peak_MB": peak / 1e6, "decoded_MB": decoded_bytes / 1e6,
            "peak_ratio": peak / decoded_bytes}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000, help="messages per file")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs of load (best kept)")
    ap.add_argument("--only", choices=("bundled", "json", "ros2"), action="append")
    args = ap.parse_args(argv)
    targets = {"bundled JSON": 20.0, "per-topic JSON": 20.0, "per-topic ROS 2 Float64": 50.0}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cases = []
        if not args.only or "bundled" in args.only:
            p = tmp / "bundled.mcap"
            cases.append(("bundled JSON", p, write_bundled(p, args.n),
                          lambda p=p: reference_json(p, True)))
        if not args.only or "json" in args.only:
            p = tmp / "per_topic_json.mcap"
            cases.append(("per-topic JSON", p, write_per_topic(p, args.n, False),
                          lambda p=p: reference_json(p, False)))
        if not args.only or "ros2" in args.only:
            p = tmp / "per_topic_ros2.mcap"
            cases.append(("per-topic ROS 2 Float64", p, write_per_topic(p, args.n, True),
                          lambda p=p: reference_ros2(p)))
        for name, p, n, ref in cases:
            rows.append(run_case(name, p, n, ref, args.repeat))
    import os

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs (shared machine: "
          f"wall-clock ratios move with other work)")
    print(f"{'case':<26}{'messages':>10}{'file MB':>9}{'ref s':>8}{'load s':>8}{'speedup':>9}"
          f"{'target':>8}{'serial':>9}{'peak/decoded':>14}")
    ok = True
    for r in rows:
        tgt = targets[r["case"]]
        ok &= r["speedup"] >= tgt and r["peak_ratio"] <= 3.0
        print(f"{r['case']:<26}{r['messages']:>10}{r['file_MB']:>9.1f}{r['reference_s']:>8.2f}"
              f"{r['load_s']:>8.3f}{r['speedup']:>8.1f}x{tgt:>7.0f}x{r['speedup_serial']:>8.1f}x"
              f"{r['peak_ratio']:>8.2f} ({r['peak_MB']:.0f}/{r['decoded_MB']:.0f} MB)")
    print("cpu seconds, reference / load incl. helper process (ratio): " + "; ".join(
        f"{r['case']}: {r['reference_cpu_s']:.2f} / {r['load_cpu_s']:.3f} "
        f"({r['reference_cpu_s'] / r['load_cpu_s']:.1f}x)" for r in rows))
    print("'serial': speedup with the two-process split disabled; peak memory measured serial")
    print("all targets met" if ok else "TARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
