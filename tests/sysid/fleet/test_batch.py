"""sysid.batch: one row per log, locally and on Dask clusters, limits, outliers, resume.

One simulated fleet (40 short EPAS logs: three units out of tolerance, one in-tolerance
outlier, one corrupt file) and its serial result are shared by the module; every other
executor must give the serial result row by row (identical parameters: the fits run on
one BLAS thread in every executor).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import sysid.fleet
from sysid.errors import ParameterError
from sysid.fleet import FIT_COLUMNS, PARAMETERS, Limits, read_limits
from sysid.simulation.fleet import FLEET_PARAMETERS, write_fleet

N_LOGS = 40
#: Columns that must agree exactly between executors (all but the wall time).
SAME = [c for c in FIT_COLUMNS if c != "duration_s"] + ["pass", "failing", "outlier",
                                                        "outlier_params"]
#: The same for a subset of the fleet (the outlier flags depend on the population).
SAME_SUBSET = SAME[:-2]
ONE_BLAS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> tuple[Path, pd.DataFrame, list[str]]:
    d = tmp_path_factory.mktemp("fleet")
    truth = write_fleet(d, N_LOGS, 0.05, seed=1, out_of_tolerance=3, outliers=1, corrupt=1,
                        duration_s=20.0, f_start=0.1)
    return d, truth, [str(d / f) for f in truth["file"]]


@pytest.fixture(scope="module")
def serial(fleet, tmp_path_factory) -> pd.DataFrame:
    d, _, paths = fleet
    out = tmp_path_factory.mktemp("serial") / "serial.parquet"
    return sysid.batch(paths, out, workers=1, limits=d / "limits.toml", progress=False)


def assert_same_rows(table: pd.DataFrame, reference: pd.DataFrame, columns=SAME) -> None:
    assert table["order"].tolist() == reference["order"].tolist()
    assert not table["order"].duplicated().any()
    pd.testing.assert_frame_equal(table[columns], reference[columns], check_exact=True)


# -- the serial batch against the fleet's truth ----------------------------------------------
@pytest.mark.slow
def test_planted_units_are_exactly_the_failing_ones(fleet, serial):
    _, truth, _ = fleet
    assert len(serial) == N_LOGS and list(serial["order"]) == list(range(N_LOGS))
    expected = truth["expected_pass"].tolist()
    assert serial["pass"].tolist() == expected
    off = truth[truth["out_of_tolerance"] != ""]
    assert len(off) == 3
    for r in off.itertuples():
        assert serial.loc[r.unit, "failing"] == r.out_of_tolerance


@pytest.mark.slow
def test_corrupt_log_is_an_error_row(fleet, serial):
    _, truth, _ = fleet
    (bad,) = truth.index[truth["corrupt"]]
    row = serial.loc[bad]
    assert row["ok"] is None and row["pass"] is None
    assert row["error_type"] == "LogFormatError" and "\n" not in row["error"]
    assert row["hash"] == sysid.fleet.file_hash(fleet[2][bad])
    assert np.isnan(row[list(PARAMETERS)].to_numpy(dtype=float)).all()
    good = serial.drop(index=bad)
    assert good["ok"].tolist() == [True] * (N_LOGS - 1)
    assert good["error_type"].isna().all()


@pytest.mark.slow
def test_parameters_recover_the_truth_and_the_outlier_is_flagged(fleet, serial):
    _, truth, _ = fleet
    good = ~truth["corrupt"].to_numpy()
    for p in FLEET_PARAMETERS:
        np.testing.assert_allclose(serial.loc[good, p].to_numpy(dtype=float),
                                   truth.loc[good, p].to_numpy(dtype=float), rtol=0.02)
        assert (serial.loc[good, f"{p}_se"] > 0).all()
    assert serial["i_mot"].isna().all() and serial["i_mot_se"].isna().all()  # fixed
    planted = truth.index[truth["planted_outlier"] != ""].tolist()
    assert serial.index[serial["outlier"]].tolist() == planted
    assert serial.loc[planted[0], "outlier_params"] == truth.loc[planted[0], "planted_outlier"]
    assert serial.loc[planted[0], "pass"] is True
    assert np.allclose(serial.loc[good, "start_time"], truth.loc[good, "start_time"])
    assert (serial.loc[good, "band_lo_hz"] < 1.0).all()
    assert (serial.loc[good, "band_hi_hz"] > 15.0).all()


@pytest.mark.slow
def test_the_table_round_trips_as_parquet_and_csv(serial, tmp_path):
    for name in ("t.parquet", "t.csv"):
        sysid.fleet.write_table(serial, tmp_path / name)
        back = sysid.fleet.read_table(tmp_path / name)
        pd.testing.assert_frame_equal(back, serial, check_exact=name.endswith("parquet"),
                                      rtol=1e-15)


# -- Dask ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def local_cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster, \
            distributed.Client(cluster) as client:
        yield client


@pytest.mark.slow
def test_local_cluster_equals_serial(fleet, serial, local_cluster, tmp_path):
    d, _, paths = fleet
    table = sysid.batch(paths, tmp_path / "dask.parquet", client=local_cluster,
                        limits=d / "limits.toml", progress=False)
    assert_same_rows(table, serial)
    assert_same_rows(sysid.fleet.read_table(tmp_path / "dask.parquet"), serial)
    assert not sysid.fleet.journal_path(tmp_path / "dask.parquet").exists()


@pytest.mark.slow
def test_killing_a_worker_mid_batch_still_completes_once_per_log(fleet, serial, local_cluster,
                                                                 tmp_path):
    d, _, paths = fleet
    paths = paths[:20]
    pids = local_cluster.run(os.getpid)
    killed = []

    def kill_one(row):
        if not killed:
            # the pids of the other worker's tasks are running now: one of them is lost
            pid = next(iter(pids.values()))
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    table = sysid.batch(paths, tmp_path / "killed.parquet", client=local_cluster,
                        limits=d / "limits.toml", progress=False, on_row=kill_one)
    assert killed
    assert sorted(table["order"]) == list(range(20))
    assert_same_rows(table, serial.iloc[:20], SAME_SUBSET)
    local_cluster.wait_for_workers(2, timeout=60)  # the nanny restarted it


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _dask_pair(tmp_path: Path):
    """``dask scheduler`` and ``dask worker`` (2 processes, 1 thread each) on 127.0.0.1."""
    distributed = pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, **ONE_BLAS}
    dask = [sys.executable, "-m", "dask"]  # the `dask` command of this interpreter
    procs = []
    logs = []
    try:
        for name, argv in (
                ("scheduler", [*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard"]),
                ("worker", [*dask, "worker", address, "--nworkers", "2", "--nthreads", "1",
                            "--no-dashboard", "--host", "127.0.0.1",
                            "--local-directory", str(tmp_path / "dask-worker")])):
            log = open(tmp_path / f"{name}.log", "w")  # noqa: SIM115 - closed below
            logs.append(log)
            procs.append(subprocess.Popen(argv, env=env, stdout=log, stderr=subprocess.STDOUT,
                                          start_new_session=True))
        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=90)
        yield address
    finally:
        for p in reversed(procs):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        for log in logs:
            log.close()


@pytest.mark.slow
def test_cli_started_scheduler_and_workers_equal_serial(fleet, serial, tmp_path, monkeypatch,
                                                         capsys):
    import json

    from sysid.cli import main

    d, _, paths = fleet
    out = tmp_path / "cli.parquet"
    with _dask_pair(tmp_path) as address:
        monkeypatch.setenv("SYSID_SCHEDULER", address)  # `sysid batch` reads it
        code = main(["batch", str(d / "unit_*.mcap"), "-o", str(out),
                     "--limits", str(d / "limits.toml"), "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    summary = json.loads(captured.out)
    assert summary["executor"] == f"dask {address}"
    assert summary["fitted"] == N_LOGS and summary["errors"] == 1 and summary["fail"] == 3
    table = sysid.fleet.read_table(out)
    assert table["file"].tolist() == paths  # the glob as the shell would expand it
    assert_same_rows(table, serial)


# -- resume ----------------------------------------------------------------------------------
class Interrupted(Exception):
    pass


@pytest.mark.slow
def test_resume_fits_only_the_rest(fleet, serial, tmp_path):
    d, _, paths = fleet
    subset = paths[:8]
    out = tmp_path / "r.parquet"
    seen = []

    def stop_after_3(row):
        seen.append(row["order"])
        if len(seen) == 3:
            raise Interrupted

    with pytest.raises(Interrupted):
        sysid.batch(subset, out, workers=1, progress=False, on_row=stop_after_3,
                    limits=d / "limits.toml")
    journal = sysid.fleet.journal_path(out)
    assert journal.exists() and len(journal.read_text().splitlines()) == 3
    assert sorted(sysid.fleet.read_table(out)["order"]) == sorted(seen)  # written on the way out
    fitted = []
    table = sysid.batch(subset, out, workers=1, progress=False, resume=True,
                        on_row=lambda r: fitted.append(r["order"]), limits=d / "limits.toml")
    assert sorted(fitted) == sorted(set(range(8)) - set(seen))
    assert not journal.exists()
    assert_same_rows(table, serial.iloc[:8], SAME_SUBSET)
    again = []
    sysid.batch(subset, out, workers=1, progress=False, resume=True, on_row=again.append)
    assert again == []


@pytest.mark.slow
def test_resume_retries_error_rows_on_request(fleet, tmp_path):
    _, truth, paths = fleet
    bad = paths[int(truth.index[truth["corrupt"]][0])]
    out = tmp_path / "e.csv"
    first = sysid.batch([bad], out, workers=1, progress=False)
    assert first.loc[0, "error_type"] == "LogFormatError"
    runs = []
    sysid.batch([bad], out, workers=1, progress=False, resume=True, on_row=runs.append)
    assert runs == []
    t = sysid.batch([bad], out, workers=1, progress=False, resume=True, retry_errors=True,
                    on_row=runs.append)
    assert len(runs) == 1 and len(t) == 1


# -- fit_one, limits, paths ------------------------------------------------------------------
@pytest.mark.slow
def test_fit_one_matches_the_row_of_the_batch(fleet, serial):
    _, _, paths = fleet
    row = sysid.fleet.fit_one(paths[3], order=3)
    for c in ("b_s", "J_p", "c_tb_se", "nrmse_G33", "cost"):
        assert row[c] == serial.loc[3, c]
    assert set(row) == set(FIT_COLUMNS)


@pytest.mark.slow
def test_a_system_mismatch_is_an_error_row(fleet):
    row = sysid.fleet.fit_one(fleet[2][0], system="ffb")
    assert row["ok"] is None and row["error_type"] == "ParameterError"
    assert row["system"] == "epas"


def test_limits_file_format(tmp_path):
    p = tmp_path / "limits.toml"
    p.write_text('system = "epas"\nmax_nrmse = 0.2\n[limits.c_tb]\nnominal = 160.0\n'
                 'rel_tol = 0.1\n[limits.J_p]\nnominal = 0.2\nabs_tol = 0.02\n')
    lim = read_limits(p)
    assert lim.parameters["c_tb"].tol == pytest.approx(16.0)
    assert lim.parameters["J_p"].tol == pytest.approx(0.02)
    assert Limits.from_dict(lim.to_dict()) == lim
    row = {"ok": True, "system": "epas", "c_tb": 150.0, "J_p": 0.23, "nrmse_G23": 0.3}
    assert lim.failing(row) == ["J_p", "nrmse"]
    assert lim.failing({**row, "ok": None}) is None
    assert lim.failing({**row, "ok": False, "system": "ffb", "J_p": 0.2,
                        "nrmse_G23": 0.1}) == ["system", "ok"]
    for bad in ({"limits": {"c_tb": {"nominal": 1.0}}},
                {"limits": {"c_tb": {"nominal": 1.0, "rel_tol": 0.1, "abs_tol": 1}}},
                {"limits": {"c_p": {"nominal": 1.0, "rel_tol": 0.1}}},
                {"max_nrme": 0.2}):
        with pytest.raises(ParameterError):
            Limits.from_dict(bad)


def test_collect_paths_globs_and_lists(tmp_path):
    for name in ("a.mcap", "b.mcap", "sub/c.mcap"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_bytes(b"x")
    lst = tmp_path / "list.txt"
    lst.write_text(f"# logs\n{tmp_path / 'sub' / 'c.mcap'}\n\n{tmp_path}/*.mcap\n")
    got = sysid.fleet.collect_paths([str(tmp_path / "**" / "*.mcap")], from_file=lst)
    names = [Path(g).relative_to(tmp_path).as_posix() for g in got]
    assert names == ["a.mcap", "b.mcap", "sub/c.mcap", "sub/c.mcap", "a.mcap", "b.mcap"]
    with pytest.raises(FileNotFoundError):
        sysid.fleet.collect_paths([str(tmp_path / "*.none")])


def test_batch_without_output_returns_the_table():
    t0 = time.perf_counter()
    t = sysid.batch(["a/missing.mcap", "b/missing.mcap"], workers=1, progress=False)
    assert t["file"].tolist() == ["a/missing.mcap", "b/missing.mcap"]
    assert t["error_type"].tolist() == ["FileNotFoundError"] * 2
    assert "pass" not in t and not t["outlier"].any()
    assert time.perf_counter() - t0 < 5


def test_dask_worker_allocator_made_heap_friendly():
    """The Dask tasks raise glibc's thresholds (Dask's nanny sets MALLOC_TRIM_THRESHOLD_=64 KiB,
    which doubled the fit time); idempotent, and a no-op off glibc."""
    import ctypes.util
    import sys

    from sysid.fleet.executors import heap_friendly_malloc

    expected = sys.platform.startswith("linux") and ctypes.util.find_library("c") is not None
    assert heap_friendly_malloc() is expected
    assert heap_friendly_malloc() is expected
