"""``sysid batch`` stopped from outside: SIGTERM and Ctrl-C write the table and exit 143 /
130 in one line, SIGKILL leaves a journal; no local worker or forkserver outlives the
batch by 3 s; a lost Dask scheduler says after how many rows and that --resume continues,
and the workers of an external cluster stay.

Each test runs ``python -m sysid.cli batch`` as a child process on a small simulated fleet,
waits for rows in its journal, signals it and lists its process tree (psutil) before.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

import sysid.fleet
from sysid.cli import main

psutil = pytest.importorskip("psutil")

ROOT = Path(__file__).resolve().parents[3]
N = 8
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fleet")
    assert main(["simulate", "--system", "epas", "--population", str(N), "--spread", "0.05",
                 "--seed", "4", "--duration", "20", "--f-start", "0.1", "--corrupt", "0",
                 "-o", str(d)]) == 0
    return d


def _start(fleet: Path, out: Path, *extra: str) -> tuple[subprocess.Popen, Path]:
    err = out.with_suffix(".err")
    proc = subprocess.Popen(
        [sys.executable, "-m", "sysid.cli", "batch", str(fleet / "*.mcap"), "-o", str(out),
         *extra], cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL, stderr=open(err, "w"),  # noqa: SIM115
        start_new_session=True)
    return proc, err


def _journal_rows(out: Path) -> list[dict]:
    j = sysid.fleet.journal_path(out)
    if not j.exists():
        return []
    return [json.loads(line) for line in j.read_text().splitlines()
            if line.strip().endswith("}")]


def _wait_rows(proc: subprocess.Popen, out: Path, n: int, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if len(_journal_rows(out)) >= n:
            return
        time.sleep(0.05)
    pytest.fail(f"the batch had not written {n} rows (exit {proc.poll()})")


def _alive(procs: list) -> list:
    alive = []
    for p in procs:
        with contextlib.suppress(psutil.NoSuchProcess):
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                alive.append(p)
    return alive


def _stop_and_count_survivors(proc: subprocess.Popen, sig: int, *, group: bool = False
                              ) -> tuple[int, list]:
    """Send ``sig`` to the batch (or its process group, as a terminal's Ctrl-C does); its
    exit status and the processes of its tree still alive 3 s after it exited."""
    tree = psutil.Process(proc.pid).children(recursive=True)
    assert tree, "the batch has no worker processes"
    (os.killpg if group else os.kill)(proc.pid, sig)
    code = proc.wait(60)
    time.sleep(3.0)
    survivors = _alive(tree)
    for p in survivors:
        with contextlib.suppress(psutil.NoSuchProcess):
            p.kill()
    return code, survivors


@pytest.mark.slow
def test_sigterm_checkpoints_exits_143_and_leaves_no_worker(fleet, tmp_path):
    out = tmp_path / "t.parquet"
    proc, err = _start(fleet, out, "--workers", "2")
    _wait_rows(proc, out, 2)
    code, survivors = _stop_and_count_survivors(proc, signal.SIGTERM)
    assert code == 143
    assert not survivors, [p.cmdline()[:3] for p in survivors]
    text = err.read_text()
    assert text.count("\n") == 1 and "terminated" in text and "Traceback" not in text
    done = {(r["file"], r["hash"]) for r in _journal_rows(out)}
    table = sysid.fleet.read_table(out)  # the last checkpoint: every journal row in it
    assert set(zip(table["file"], table["hash"], strict=True)) == done and len(done) >= 2


@pytest.mark.slow
def test_ctrl_c_to_the_process_group_exits_130_without_a_traceback(fleet, tmp_path,
                                                                  ctrl_c_delivered):
    out = tmp_path / "c.parquet"
    proc, err = _start(fleet, out, "--workers", "2")
    _wait_rows(proc, out, 1)
    code, survivors = _stop_and_count_survivors(proc, signal.SIGINT, group=True)
    assert code == 130
    assert not survivors
    text = err.read_text()
    assert text.count("\n") == 1 and "interrupted" in text and "Traceback" not in text
    assert len(sysid.fleet.read_table(out)) == len(_journal_rows(out)) >= 1


@pytest.mark.slow
def test_sigkill_leaves_no_worker_and_resume_completes_every_row_once(fleet, tmp_path):
    out = tmp_path / "k.parquet"
    proc, _ = _start(fleet, out, "--workers", "2")
    _wait_rows(proc, out, 2)
    code, survivors = _stop_and_count_survivors(proc, signal.SIGKILL)
    assert code == -signal.SIGKILL
    assert not survivors, [p.cmdline()[:3] for p in survivors]
    before = {r["file"]: r for r in _journal_rows(out)}
    resumed = subprocess.run([sys.executable, "-m", "sysid.cli", "batch", str(fleet / "*.mcap"),
                              "-o", str(out), "--workers", "2", "--resume", "--json"],
                             cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr  # the dead batch's lock is gone
    s = json.loads(resumed.stdout)
    assert s["fitted"] == N - len(before) and s["rows"] == N
    table = sysid.fleet.read_table(out)
    assert sorted(table["order"]) == list(range(N))
    for r in table.to_dict("records"):  # the rows of the killed run kept as they were
        if r["file"] in before:
            assert r["c_tb"] == before[r["file"]]["c_tb"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_external_dask_workers_stay_and_a_lost_scheduler_says_resume(fleet, tmp_path):
    pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "dask"]
    scheduler = subprocess.Popen(
        [*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
        env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    worker = subprocess.Popen(
        [*dask, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
         "--host", "127.0.0.1", "--local-directory", str(tmp_path / "dw")],
        env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        import distributed

        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=90)
        cluster = psutil.Process(worker.pid).children(recursive=True) + [
            psutil.Process(worker.pid)]
        # SIGTERM of a batch on the cluster: 143, and the cluster's workers stay
        out = tmp_path / "term.parquet"
        proc, _ = _start(fleet, out, "--scheduler", address)
        _wait_rows(proc, out, 1)
        os.kill(proc.pid, signal.SIGTERM)
        assert proc.wait(60) == 143
        time.sleep(1.0)
        assert len(_alive(cluster)) == len(cluster)
        # the scheduler dies mid-batch: one line, the rows done, --resume
        out = tmp_path / "lost.parquet"
        proc, err = _start(fleet, out, "--scheduler", address)
        _wait_rows(proc, out, 2)
        os.killpg(scheduler.pid, signal.SIGKILL)
        code = proc.wait(120)
        done = len(_journal_rows(out))
        text = err.read_text()
        assert code == 2, text
        assert text.count("\n") == 1 and "Traceback" not in text, text
        assert f"lost its Dask scheduler {address} after {done} of {N} rows" in text
        assert "--resume" in text
        table = sysid.fleet.read_table(out)
        assert len(table) == done and table["ok"].notna().all()  # no error rows for the rest
    finally:
        for p in (worker, scheduler):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in (worker, scheduler):
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


@pytest.mark.slow
def test_a_local_worker_killed_mid_batch_costs_no_row(fleet, tmp_path):
    """A worker SIGKILLed mid-fit (as the OOM killer would) breaks the process pool: the
    logs in flight are fitted again, so every log still gets its fitted row, once."""
    me = psutil.Process()
    killed = []

    def kill_a_worker(row):
        if killed:
            return
        servers = [p for p in me.children() if "forkserver" in " ".join(p.cmdline())]
        workers = [w for s in servers for w in s.children()]
        assert workers
        workers[0].kill()
        killed.append(workers[0].pid)

    paths = sorted(str(p) for p in fleet.glob("*.mcap"))
    table = sysid.batch(paths, tmp_path / "w.parquet", workers=2, progress=False,
                        on_row=kill_a_worker)
    assert killed
    assert table["order"].tolist() == list(range(N))
    assert table["error_type"].isna().all(), table["error"].dropna().tolist()
    assert table["ok"].notna().all()


@pytest.mark.slow
def test_a_log_that_kills_its_worker_every_time_is_one_error_row(fleet, tmp_path):
    """A watchdog here SIGKILLs any worker that opens one given log (as a log that makes
    its worker run out of memory would): that log becomes a WorkerDiedError row once it
    has killed a worker fitting it alone; every other log gets its fitted row."""
    import threading

    paths = sorted(str(p) for p in fleet.glob("*.mcap"))[:5]
    culprit = paths[2]
    me = psutil.Process()
    stop = threading.Event()
    kills = []

    def watchdog():
        while not stop.is_set():
            for p in me.children(recursive=True):
                with contextlib.suppress(psutil.Error):
                    if any(f.path == culprit for f in p.open_files()):
                        p.kill()
                        kills.append(p.pid)
            time.sleep(0.002)

    thread = threading.Thread(target=watchdog, daemon=True)
    thread.start()
    try:
        table = sysid.batch(paths, tmp_path / "c.parquet", workers=2, progress=False)
    finally:
        stop.set()
        thread.join()
    assert len(kills) >= 3  # in the pool, in the pool again, alone
    rows = table.set_index("file")
    assert rows.loc[culprit, "error_type"] == "WorkerDiedError"
    assert "died" in rows.loc[culprit, "error"]
    others = rows.drop(index=culprit)
    assert others["error_type"].isna().all() and others["ok"].notna().all()
    assert len(table) == len(paths)
