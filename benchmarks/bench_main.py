"""Benchmark the main job, ``sysid fit datasets/*.mcap -o DIR``, against one decode pass.

Side by side in one run, on the shipped logs (``datasets/*.mcap``):

* decode pass: the official ``mcap`` reader over every log once, as a user of that library
  would read them: ``make_reader(f, decoder_factories=[mcap_ros2.decoder.DecoderFactory()])``
  and ``iter_decoded_messages()`` for a ROS 2 (CDR) log, ``make_reader(f).iter_messages()``
  and ``json.loads`` of every message's data for a JSON log (in this process, the reader's
  modules imported before the clock starts);
* the main job as a user runs it: ``sysid fit datasets/*.mcap -o TMPDIR`` in a subprocess
  (interpreter start and imports count);
* with ``--tests``, then ``python -m pytest -q`` (the default, fast suite) in a subprocess.

The decode pass and the job alternate ``--repeat`` times, so that both see the same load
of a shared machine (medians kept). Prints wall and CPU seconds of each and the ratios
job / decode (target <= 0.25) and tests / decode (target <= 8); exit status 1 when a
target is missed. Everything written goes into a temporary directory, removed at the end.

The interpreter compiles every module it imports unless bytecode is cached; with
``PYTHONDONTWRITEBYTECODE`` set (as in some containers) nothing is cached and every start
recompiles the whole stack. ``--bytecode cache`` (the default) runs the subprocesses with a
bytecode cache under the temporary directory, warmed by one untimed run, as an installed
package has; ``--bytecode none`` keeps the environment as it is.

Run: ``python benchmarks/bench_main.py [--repeat 3] [--tests] [--bytecode cache|none]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATASETS = ROOT / "datasets"
JOB_TARGET = 0.25
TESTS_TARGET = 8.0


def _is_cdr(reader) -> bool:
    """Whether a log's channels are CDR (ROS 2) encoded, from its summary."""
    summary = reader.get_summary()
    if summary is None:
        raise SystemExit("a log without a summary section: its encoding is unknown")
    return any(c.message_encoding == "cdr" for c in summary.channels.values())


def decode_pass(paths: list[Path]) -> int:
    """Read and decode every message of every log with the official reader; messages read."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    n = 0
    for path in paths:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            if _is_cdr(reader):
                for _schema, _channel, _message, _decoded in reader.iter_decoded_messages():
                    n += 1
            else:
                for _schema, _channel, message in reader.iter_messages():
                    json.loads(message.data)
                    n += 1
    return n


def _timed_call(fn) -> tuple[float, float]:
    """Wall and CPU seconds of ``fn()`` in this process."""
    t, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t, time.process_time() - c


def _adopt_orphans() -> bool:
    """Make this process the reaper of its descendants' orphans (Linux).

    A process that the command leaves behind as it exits (a worker that ends just after
    it) is then this process's child, and its CPU time is counted once
    :func:`_reap_orphans` has waited for it; otherwise the kernel hands it to init and
    its CPU time is lost to the figures.
    """
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    pr_set_child_subreaper = 36
    try:
        return ctypes.CDLL(None).prctl(pr_set_child_subreaper, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _reap_orphans() -> None:
    """Wait for every child left (adopted orphans), so that their CPU time is counted."""
    while True:
        try:
            os.waitpid(-1, 0)
        except ChildProcessError:
            return


def _timed_subprocess(cmd: list[str], env: dict[str, str]) -> tuple[float, float, int]:
    """Wall and CPU seconds (user + system of the child and every process below it, also
    those it left behind, see :func:`_adopt_orphans`), exit status."""
    before = os.times()
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t
    _reap_orphans()
    after = os.times()
    cpu = (after.children_user - before.children_user
           + after.children_system - before.children_system)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-2000:])
    return wall, cpu, proc.returncode


def _environment(tmp: Path, bytecode: str) -> dict[str, str]:
    """The subprocesses' environment: this one, with a bytecode cache under ``tmp``."""
    env = dict(os.environ)
    if bytecode == "cache":
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        env["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
    return env


def _measure(paths: list[Path], args: argparse.Namespace, tmp: Path) -> dict:
    """Every timed run: ``decode`` and ``job`` lists of (wall, cpu), ``tests`` or None."""
    env = _environment(tmp, args.bytecode)
    job = [sys.executable, "-m", "sysid.cli", "fit", *map(str, paths), "-o"]
    if args.bytecode == "cache":  # untimed: fills the bytecode cache
        _timed_subprocess([*job, str(tmp / "warm")], env)
    decode, runs = [], []
    for k in range(args.repeat):
        decode.append(_timed_call(lambda: decode_pass(paths)))
        wall, cpu, rc = _timed_subprocess([*job, str(tmp / f"out{k}")], env)
        if rc != 0:
            raise SystemExit(f"sysid fit failed (exit {rc})")
        runs.append((wall, cpu))
    tests = None
    if args.tests:
        tests = _timed_subprocess([sys.executable, "-m", "pytest", "-q"], env)
        decode.append(_timed_call(lambda: decode_pass(paths)))
    return {"decode": decode, "job": runs, "tests": tests}


def _row(name: str, wall: float, cpu: float, note: str) -> str:
    return f"{name:<34}{wall:>8.2f}{cpu:>8.2f}   {note}"


def _report(paths: list[Path], n_messages: int, m: dict, bytecode: str) -> bool:
    """Print the times and ratios; whether every target was met."""
    d_wall = statistics.median(w for w, _ in m["decode"])
    d_cpu = statistics.median(c for _, c in m["decode"])
    j_wall = statistics.median(w for w, _ in m["job"])
    j_cpu = statistics.median(c for _, c in m["job"])
    mb = sum(p.stat().st_size for p in paths) / 1e6
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs (a shared machine "
          f"moves the wall-clock ratio; the CPU ratio less); bytecode: {bytecode}")
    print(f"{len(paths)} logs, {n_messages} messages, {mb:.1f} MB")
    print(f"{'':<34}{'wall s':>8}{'cpu s':>8}   runs (wall)")
    print(_row("decode pass (official mcap reader)", d_wall, d_cpu,
               " ".join(f"{w:.2f}" for w, _ in m["decode"])))
    print(_row("sysid fit datasets/*.mcap -o DIR", j_wall, j_cpu,
               " ".join(f"{w:.2f}" for w, _ in m["job"])))
    ok = j_wall / d_wall <= JOB_TARGET
    print(f"main job / decode pass: {j_wall / d_wall:.3f}x wall, {j_cpu / d_cpu:.3f}x cpu "
          f"(target <= {JOB_TARGET}x wall): {'met' if ok else 'MISSED'}")
    if m["tests"] is not None:
        t_wall, t_cpu, rc = m["tests"]
        t_ok = rc == 0 and t_wall / d_wall <= TESTS_TARGET
        print(_row("python -m pytest -q", t_wall, t_cpu, f"exit {rc}"))
        print(f"tests / decode pass: {t_wall / d_wall:.2f}x wall, {t_cpu / d_cpu:.2f}x cpu "
              f"(target <= {TESTS_TARGET:g}x wall): {'met' if t_ok else 'MISSED'}")
        ok = ok and t_ok
    return ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="timed runs of each (median kept)")
    ap.add_argument("--tests", action="store_true",
                    help="also time `python -m pytest -q` (the default suite), once")
    ap.add_argument("--bytecode", choices=("cache", "none"), default="cache",
                    help="subprocesses with a warmed bytecode cache (default) or as the "
                         "environment has it")
    args = ap.parse_args(argv)
    paths = sorted(DATASETS.glob("*.mcap"))
    if not paths:
        raise SystemExit(f"no logs in {DATASETS}")
    _adopt_orphans()
    import mcap.reader  # noqa: F401  (imports outside the decode pass's clock)
    import mcap_ros2.decoder  # noqa: F401

    n_messages = decode_pass(paths)  # untimed: the logs into the page cache
    with tempfile.TemporaryDirectory() as tmp:
        measured = _measure(paths, args, Path(tmp))
    return 0 if _report(paths, n_messages, measured, args.bytecode) else 1


if __name__ == "__main__":
    raise SystemExit(main())
