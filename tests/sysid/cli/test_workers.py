"""The forked workers of ``sysid fit``: results in order and equal to a serial run's, each
step's stderr relayed in order, errors raised as raised, no worker outliving the command."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import MappingProxyType

import pytest
from threadpoolctl import threadpool_limits

from sysid.cli import main
from sysid.cli.workers import StepQueue, default_jobs, preload_workers, run_steps, worker_pool
from sysid.errors import FitError

ROOT = Path(__file__).resolve().parents[3]
DATASETS = sorted((ROOT / "datasets").glob("*.mcap"))


def _square_and_say(k: int) -> dict:
    """A step that writes on stderr three ways and returns a read-only mapping."""
    sys.stderr.write(f"step {k} on stderr\n")
    logging.getLogger("sysid.test").warning("step %d logged", k)
    time.sleep(0.05 * (3 - k))  # later steps finish first: the order must still hold
    return MappingProxyType({"k": k, "square": k * k})


def _fail_at_two(k: int) -> int:
    if k == 2:
        raise FitError(f"step {k} failed")
    return k


class _Unpicklable(Exception):
    def __init__(self, a, b):  # pickle rebuilds it with one argument: it cannot come back
        super().__init__(f"{a} and {b}")
        self.callback = lambda: None  # and nothing pickles a lambda (tblib's reducer either)


def _raise_unpicklable(k: int) -> int:
    raise _Unpicklable(k, "lambda")


@contextlib.contextmanager
def _stderr_logging():
    """A root handler on the current sys.stderr, as ``sysid.cli.main`` installs one."""
    handler = logging.StreamHandler(sys.stderr)
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        yield
    finally:
        root.removeHandler(handler)


def test_results_come_in_order_with_each_steps_stderr(capsys):
    with _stderr_logging(), worker_pool(2) as pool:
        assert pool is not None
        done = []
        out = run_steps(pool, _square_and_say, [((k,), {}) for k in range(4)], done.append)
    assert done == [0, 1, 2, 3]
    assert [dict(o) for o in out] == [{"k": k, "square": k * k} for k in range(4)]
    assert all(isinstance(o, MappingProxyType) for o in out)  # read-only on arrival too
    err = capsys.readouterr().err.splitlines()
    assert err == [line for k in range(4) for line in (f"step {k} on stderr",
                                                        f"step {k} logged")]


def test_a_failing_step_raises_its_own_error_after_the_earlier_steps_output(capsys):
    with worker_pool(2) as pool, pytest.raises(FitError, match="step 2 failed"):
        run_steps(pool, _fail_at_two, [((k,), {}) for k in range(4)])
    with worker_pool(2) as pool, pytest.raises(RuntimeError, match="_Unpicklable: 0 and"):
        run_steps(pool, _raise_unpicklable, [((0,), {})])


def test_one_job_runs_in_process_and_jobs_never_exceed_the_steps():
    with worker_pool(1) as pool:
        assert pool is None
        assert run_steps(pool, _fail_at_two, [((1,), {}), ((0,), {})]) == [1, 0]
    assert default_jobs(1) == 1
    assert 1 <= default_jobs(64) <= len(os.sched_getaffinity(0))


def _whose(k: int) -> tuple[int, int]:
    return k, os.getppid()


def test_step_queue_returns_each_step_by_key_as_it_ends_and_errors_as_values():
    steps = StepQueue()
    with worker_pool(2) as pool:
        for k in (0, 1, 2):
            steps.submit(pool, ("k", k), _fail_at_two, k)
        got = dict(steps.next() for _ in range(3))
        with pytest.raises(LookupError, match="no step is running"):
            steps.next()
    assert {k for k in got} == {("k", 0), ("k", 1), ("k", 2)}
    assert got[("k", 0)] == (True, 0, "") and got[("k", 1)] == (True, 1, "")
    ok, err, _ = got[("k", 2)]
    assert not ok and isinstance(err, FitError) and str(err) == "step 2 failed"


def test_preloaded_workers_come_from_the_fork_server_beside_this_process():
    assert preload_workers(["colorsys"])  # started, or already running
    with worker_pool(2) as forked, worker_pool(2, preloaded=True) as preloaded:
        # the preloaded pool starts while the forked one (and its threads) runs
        assert run_steps(forked, _whose, [((1,), {})]) == [(1, os.getpid())]
        (k, parent), = run_steps(preloaded, _whose, [((2,), {})])
    assert k == 2 and parent != os.getpid()  # a worker of the server, not of this process
    assert parent in _children(os.getpid())  # the fork server: this process's child


def test_jobs_below_one_is_a_usage_error(tmp_path, capsys):
    code = main(["fit", str(DATASETS[0]), "-o", str(tmp_path), "--jobs", "0"])
    err = capsys.readouterr().err
    assert code == 2 and "--jobs: expected a number of processes >= 1, got 0" in err


@pytest.mark.slow
def test_parallel_main_job_equals_the_serial_one_to_the_bit(tmp_path, capsys):
    """The shipped logs with two workers and in one process: the same JSON (paths aside),
    the same parameter files, byte for byte. The workers run BLAS on one thread each, so
    the process runs on one thread too: OpenBLAS's thread split moves the last digits of
    the covariance (1e-10 relative, measured), which is the thread count, not the pool."""
    docs = {}
    for jobs in (1, 2):
        out = tmp_path / f"j{jobs}"
        with threadpool_limits(limits=1, user_api="blas"):
            assert main(["fit", *map(str, DATASETS), "-o", str(out), "--json",
                         "--jobs", str(jobs)]) == 0
        docs[jobs] = json.loads(capsys.readouterr().out.replace(str(out), "OUT"))
    assert docs[1] == docs[2]
    for system in ("epas", "ffb"):
        a = (tmp_path / "j1" / system / "parameters.toml").read_bytes()
        assert a == (tmp_path / "j2" / system / "parameters.toml").read_bytes()


def _children(pid: int) -> list[int]:
    """Live processes whose parent is ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _descendants(pid: int) -> list[int]:
    """Every live process below ``pid``: children, their children, ..."""
    out, todo = [], [pid]
    while todo:
        kids = _children(todo.pop())
        out += kids
        todo += kids
    return out


def _fit_with_two_workers(tmp_path) -> tuple[subprocess.Popen, list[int]]:
    """``sysid fit`` of the shipped logs with --jobs 2, once its two logs' workers and the
    fork server's fits' workers (grandchildren of the command) have started: every
    process below the command then."""
    proc = subprocess.Popen([sys.executable, "-m", "sysid.cli", "fit", *map(str, DATASETS),
                             "-o", str(tmp_path), "--jobs", "2"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    below: list[int] = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        below = _descendants(proc.pid)
        if len(below) - len(_children(proc.pid)) >= 2:  # the fits' two workers
            break
        time.sleep(0.02)
    assert proc.poll() is None and len(below) >= 5, \
        f"the command never started its workers (processes below it: {len(below)})"
    return proc, below


def _none_alive_within(pids: list[int], seconds: float) -> list[str]:
    """The processes of ``pids`` still alive after ``seconds``: their command lines."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.05)
    left = []
    for p in pids:
        if _alive(p):
            try:
                left.append(Path(f"/proc/{p}/cmdline").read_text().replace("\0", " ")[:200])
            except OSError:  # it ended just now
                continue
    return left


@pytest.mark.slow
def test_sigterm_ends_the_command_and_its_workers(tmp_path):
    proc, workers = _fit_with_two_workers(tmp_path)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "sysid fit: terminated (SIGTERM)", err
    assert _none_alive_within(workers, 5.0) == []


@pytest.mark.slow
def test_workers_end_with_a_killed_parent(tmp_path):
    proc, workers = _fit_with_two_workers(tmp_path)
    proc.kill()
    proc.communicate(timeout=30)
    assert _none_alive_within(workers, 5.0) == []


_ROUNDS = """
import resource, sys
import numpy as np
from sysid.cli.workers import keep_freed_memory
took = keep_freed_memory() if sys.argv[1] == "keep" else None
def rounds(n):
    for _ in range(n):
        held = [np.ones(3 << 18) for _ in range(10)]  # ten 6-MiB temporaries at once
        del held
rounds(2)  # the first rounds fault the pages in either way
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
rounds(20)
print(took, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_kept_freed_memory_is_reused_without_faulting_it_in_again():
    """Ten 6-MiB temporaries alive at once, twenty times: with the default allocator the
    rounds fault pages of their 60 MiB (15,360 pages of 4 KiB) in again (measured: a third
    of them); kept, the freed memory is reused and nothing faults."""
    out = {}
    for mode in ("default", "keep"):
        done = subprocess.run([sys.executable, "-c", _ROUNDS, mode], capture_output=True,
                              text=True, timeout=120, check=True)
        took, faults = done.stdout.split()
        out[mode] = (took, int(faults))
    assert out["keep"][0] == "True"
    assert out["default"][1] > 20 * 15_360 // 4  # a quarter of each round's pages, at least
    assert out["keep"][1] < 20 * 100


@pytest.mark.slow
def test_a_log_failing_after_fits_started_writes_nothing(tmp_path, capsys):
    """--per-file starts each log's fit as soon as that log is loaded; a log that fails
    later still ends the command with exit 2 and its one error, and nothing is written
    (the fits' files are written only after every log has loaded)."""
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(DATASETS[0].read_bytes()[:4096])  # the magic, then cut short
    out = tmp_path / "out"
    code = main(["fit", str(DATASETS[0]), str(DATASETS[1]), str(broken), "--per-file",
                 "-o", str(out), "--jobs", "2"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "broken.mcap" in err.strip().splitlines()[-1]
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("after_s", [0.0, 0.2, 0.45, 0.7, 1.0, 1.5])
def test_ctrl_c_at_any_moment_exits_130_with_one_line(after_s, tmp_path):
    """Ctrl-C reaches the terminal's whole process group (the command, its workers, the
    fork server) while it imports, forks, loads or fits (``after_s`` after the command
    started its first helper process, the fork server): the command ends with exit 130
    and one line, and no process of the group prints a traceback or lets it go by."""
    proc = subprocess.Popen([sys.executable, "-m", "sysid.cli", "fit", *map(str, DATASETS),
                             "-o", str(tmp_path / "out"), "--jobs", "2"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 60
    while not _children(proc.pid) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.005)
    time.sleep(after_s)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert err.strip().splitlines()[-1] == "sysid fit: interrupted"
