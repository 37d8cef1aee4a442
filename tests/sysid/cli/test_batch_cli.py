"""``sysid batch`` and ``sysid simulate --population``: the command line of sysid.batch."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import sysid.fleet
from sysid.cli import main

N = 6


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> tuple[Path, pd.DataFrame]:
    d = tmp_path_factory.mktemp("fleet")
    code = main(["simulate", "--system", "epas", "--population", str(N), "--spread", "0.05",
                 "--seed", "3", "--duration", "20", "--f-start", "0.1", "-o", str(d)])
    assert code == 0
    return d, pd.read_csv(d / "truth.csv")


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_population_writes_logs_truth_and_limits(fleet):
    d, truth = fleet
    assert sorted(p.name for p in d.glob("*.mcap")) == [f"unit_{i:04d}.mcap" for i in range(N)]
    assert truth["corrupt"].sum() == 1 and (truth["out_of_tolerance"].fillna("") != "").sum() == 1
    lim = sysid.fleet.read_limits(d / "limits.toml")
    assert lim.system == "epas" and lim.parameters["c_tb"].rel_tol == pytest.approx(0.3)


@pytest.mark.slow
def test_batch_with_limits_in_two_processes(fleet, tmp_path, capsys):
    d, truth = fleet
    out = tmp_path / "eol.csv"
    code, stdout, err = _run(capsys, "batch", str(d / "*.mcap"), "-o", str(out), "--workers",
                             "2", "--limits", str(d / "limits.toml"), "--json")
    assert code == 0, err
    s = json.loads(stdout)
    assert (s["logs"], s["fitted"], s["errors"], s["pass"], s["fail"]) == (N, N, 1, N - 2, 1)
    assert s["executor"] == "processes (2)"
    table = sysid.fleet.read_table(out)
    expected = [None if c else not o for c, o in
                zip(truth["corrupt"], truth["out_of_tolerance"].fillna("") != "", strict=True)]
    assert table["pass"].tolist() == expected
    assert list(table.columns[:4]) == ["order", "file", "hash", "system"]
    assert not sysid.fleet.journal_path(out).exists()


def test_from_list_and_the_text_summary(fleet, tmp_path, capsys):
    d, truth = fleet
    lst = tmp_path / "list.txt"
    lst.write_text("\n".join(str(d / f) for f in truth["file"][:2]) + "\n")
    code, stdout, err = _run(capsys, "batch", "--from", str(lst), "-o",
                             str(tmp_path / "r.parquet"), "--workers", "1")
    assert code == 0, err
    assert stdout.startswith("2 logs fitted (0 skipped as done)")
    assert sysid.fleet.read_table(tmp_path / "r.parquet")["file"].tolist() == [
        str(d / f) for f in truth["file"][:2]]


@pytest.mark.parametrize("argv, message", [
    (["batch", "-o", "x.parquet"], "no logs given"),
    (["batch", "nothing/*.mcap"], "no log matches"),
    (["batch", "a.mcap", "--retry-errors"], "--retry-errors needs --resume"),
    (["batch", "a.mcap", "--band", "5,1"], "--band"),
    (["batch", "a.mcap", "--gains", "missing.toml"], "--gains: file not found"),
])
def test_bad_input_exits_2_with_one_line(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = _run(capsys, *argv)
    assert code == 2 and message in err and err.count("\n") == 1


@pytest.mark.slow
def test_killed_cli_resumes_with_only_the_rest(fleet, tmp_path, capsys):
    d, _ = fleet
    out = tmp_path / "k.parquet"
    journal = sysid.fleet.journal_path(out)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "sysid.cli", "batch", str(d / "*.mcap"),
                             "-o", str(out), "--workers", "1"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and len(journal.read_text().splitlines()) >= 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the batch ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    done = {json.loads(line)["order"] for line in journal.read_text().splitlines()
            if line.strip().endswith("}")}
    assert 2 <= len(done) < N
    code, stdout, err = _run(capsys, "batch", str(d / "*.mcap"), "-o", str(out),
                             "--workers", "1", "--resume", "--json")
    assert code == 0, err
    s = json.loads(stdout)
    assert s["fitted"] == N - len(done) and s["skipped"] == len(done) and s["rows"] == N
    table = sysid.fleet.read_table(out)
    assert sorted(table["order"]) == list(range(N))
    assert not journal.exists()


def test_gains_of_a_closed_loop_log(tmp_path, capsys):
    """--gains ffb (Table II) on the shipped FFb log: the controller its metadata names, so
    the same row as without --gains."""
    log = Path(__file__).resolve().parents[3] / "datasets" / "ffb_closed_loop_p23_ros2_lz4.mcap"
    rows = []
    for extra in ([], ["--gains", "ffb"]):
        out = tmp_path / f"r{len(rows)}.csv"
        code, _, err = _run(capsys, "batch", str(log), "-o", str(out), "--workers", "1", *extra)
        assert code == 0, err
        rows.append(sysid.fleet.read_table(out).iloc[0])
    assert rows[0]["ok"] and rows[1]["ok"]
    for p in ("c_tb", "J_s", "J_p"):
        assert rows[1][p] == pytest.approx(rows[0][p], rel=1e-9)
