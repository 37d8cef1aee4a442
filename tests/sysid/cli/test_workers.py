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
from sysid.cli.workers import default_jobs, run_steps, worker_pool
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


def _wait_for(path: str) -> bool:
    """A step that waits (at most 30 s) for ``path`` to appear: whether it did."""
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        if os.path.exists(path):
            return True
        time.sleep(0.01)
    return False


def test_meanwhile_runs_here_while_the_workers_run_the_steps(tmp_path):
    """The steps wait for a file that only ``meanwhile`` (in this process) writes: they
    see it only if it ran while they were running, not after their results came back."""
    flag = tmp_path / "flag"
    with worker_pool(2) as pool:
        out = run_steps(pool, _wait_for, [((str(flag),), {})] * 2,
                        meanwhile=lambda: flag.write_text("here"))
    assert out == [True, True]


def test_one_job_runs_in_process_and_jobs_never_exceed_the_steps():
    with worker_pool(1) as pool:
        assert pool is None
        assert run_steps(pool, _fail_at_two, [((1,), {}), ((0,), {})]) == [1, 0]
    assert default_jobs(1) == 1
    assert 1 <= default_jobs(64) <= len(os.sched_getaffinity(0))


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


def _fit_with_two_workers(tmp_path) -> tuple[subprocess.Popen, list[int]]:
    """``sysid fit`` of the shipped logs with --jobs 2, once both workers have started."""
    proc = subprocess.Popen([sys.executable, "-m", "sysid.cli", "fit", *map(str, DATASETS),
                             "-o", str(tmp_path), "--jobs", "2"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    workers: list[int] = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(workers) < 2 and proc.poll() is None:
        workers = _children(proc.pid)
        time.sleep(0.05)
    assert len(workers) == 2, "the command never started its two workers"
    return proc, workers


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
@pytest.mark.parametrize("after_s", [0.0, 0.2, 0.45, 0.7, 1.0, 1.5])
@pytest.mark.parametrize(("sig", "code", "line"),
                         [(signal.SIGINT, 130, "sysid fit: interrupted"),
                          (signal.SIGTERM, 143, "sysid fit: terminated (SIGTERM)")],
                         ids=["ctrl-c", "sigterm"])
def test_a_signal_at_any_moment_exits_with_its_code_and_one_line(sig, code, line, after_s,
                                                                 tmp_path, ctrl_c_delivered):
    """Ctrl-C (to the terminal's whole process group: the command and its workers) or
    SIGTERM (to the command) while it forks, loads or fits (``after_s`` after its first
    worker started): the command ends with the signal's exit code and one line, nothing
    prints a traceback, and no signal goes by (one within a fork was swallowed; one
    within a pool's start left it unended, and the command hung)."""
    proc = subprocess.Popen([sys.executable, "-m", "sysid.cli", "fit", *map(str, DATASETS),
                             "-o", str(tmp_path / "out"), "--jobs", "2"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 60
    while not _children(proc.pid) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.005)
    time.sleep(after_s)
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert err.strip().splitlines()[-1] == line
