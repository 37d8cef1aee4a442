"""What keeps a batch from losing rows or reading what it should not (issue "Nothing lost,
nothing let in"): the output's lock, the output apart from the inputs, regular files only,
the journal keyed on path and content and cut lines, CSV cells a spreadsheet does not run,
durable atomic writes, and errors that name the file.

The logs here are junk files (each an error row in milliseconds) unless a fit is needed:
what is checked is which rows exist and what the batch read, not the fits.
"""

from __future__ import annotations

import csv
import errno
import hashlib
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest

import sysid.fleet
from sysid.cli import main
from sysid.errors import NotARegularFileError, OutputBusyError, ParameterError
from sysid.fleet import OutputLock, journal_path, lock_path
from sysid.fleet.store import ResultStore, protect_cell, read_rows, write_table

ROOT = Path(__file__).resolve().parents[3]


def _junk(d: Path, name: str, content: bytes = b"not a log") -> Path:
    p = d / name
    p.write_bytes(content)
    return p


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


# -- 3. one batch per output: the lock --------------------------------------------------------
def test_a_second_batch_on_the_same_output_exits_2_naming_the_first(tmp_path, capsys):
    out = tmp_path / "r.csv"
    log = _junk(tmp_path, "a.mcap")
    with OutputLock(out):
        holder = json.loads(lock_path(out).read_text())
        code, _, err = _run(capsys, "batch", str(log), "-o", str(out), "--workers", "1")
    assert code == 2 and err.count("\n") == 1, err
    assert f"pid {os.getpid()} on {socket.gethostname()}" in err and holder["since"] in err
    assert "--wait" in err
    assert not out.exists() and not journal_path(out).exists()  # nothing written
    assert not lock_path(out).exists()  # released with the block


def test_wait_queues_behind_the_running_batch(tmp_path, capsys):
    out = tmp_path / "r.csv"
    log = _junk(tmp_path, "a.mcap")
    lock = OutputLock(out)
    lock.acquire()
    released = []

    def release_later():
        time.sleep(1.0)
        released.append(time.monotonic())
        lock.release()

    threading.Thread(target=release_later, daemon=True).start()
    code, _, err = _run(capsys, "batch", str(log), "-o", str(out), "--workers", "1", "--wait")
    finished = time.monotonic()
    assert code == 0, err
    assert released and finished >= released[0]
    assert sysid.fleet.read_table(out)["file"].tolist() == [str(log)]


def test_the_kernel_releases_the_lock_of_a_killed_holder(tmp_path):
    out = tmp_path / "r.parquet"
    code = ("import sys, time; from sysid.fleet import OutputLock; "
            f"OutputLock({str(out)!r}).acquire(); print('locked', flush=True); time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, cwd=ROOT)
    try:
        assert proc.stdout.readline().strip() == b"locked"
        with pytest.raises(OutputBusyError, match=f"pid {proc.pid} "):
            OutputLock(out).acquire()
        proc.kill()
        proc.wait(10)
        with OutputLock(out):  # the SIGKILLed holder's lock is gone (its file stays)
            assert json.loads(lock_path(out).read_text())["pid"] == os.getpid()
    finally:
        proc.kill()
        proc.wait()


# -- 4. the output is never an input ----------------------------------------------------------
@pytest.mark.parametrize("how", ["same name", "symlink", "hard link"])
def test_an_output_that_is_an_input_exits_2_before_any_work(tmp_path, capsys, how):
    a = _junk(tmp_path, "a.mcap", b"precious log")
    b = _junk(tmp_path, "b.mcap")
    out = {"same name": a, "symlink": tmp_path / "link.mcap",
           "hard link": tmp_path / "hard.mcap"}[how]
    if how == "symlink":
        out.symlink_to(a)
    elif how == "hard link":
        os.link(a, out)
    code, _, err = _run(capsys, "batch", str(a), str(b), "-o", str(out), "--workers", "1")
    assert code == 2 and err.count("\n") == 1 and "is the input" in err, err
    assert a.read_bytes() == b"precious log"
    assert not journal_path(out).exists() and not lock_path(out).exists()


def test_a_glob_never_takes_the_table_or_its_journal(tmp_path, capsys):
    d = tmp_path / "logs"
    d.mkdir()
    logs = [_junk(d, f"u{k}.mcap", bytes([k]) * 10) for k in range(2)]
    out = d / "table.csv"
    assert _run(capsys, "batch", str(d / "*"), "-o", str(out), "--workers", "1")[0] == 0
    journal_path(out).write_text("")  # as a killed run would leave it
    code, _, err = _run(capsys, "batch", str(d / "*"), "-o", str(out), "--workers", "1")
    assert code == 0, err
    assert sysid.fleet.read_table(out)["file"].tolist() == [str(p) for p in logs]


def test_a_glob_matching_a_log_named_as_the_output_is_refused(tmp_path, capsys):
    a = _junk(tmp_path, "a.mcap", b"precious log")
    code, _, err = _run(capsys, "batch", str(tmp_path / "*.mcap"), "-o", str(a))
    assert code == 2 and "is the input" in err
    assert a.read_bytes() == b"precious log"


# -- 5. regular files only; hashing in bounded memory -----------------------------------------
@pytest.mark.slow
def test_fifo_device_and_socket_are_error_rows_and_the_rest_is_fitted(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    os.mkfifo(d / "a_fifo.mcap")
    (d / "b_zero.mcap").symlink_to("/dev/zero")
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(d / "c_sock.mcap"))
    log = ROOT / "datasets" / "ffb_closed_loop_p23_ros2_lz4.mcap"
    (d / "d_good.mcap").symlink_to(log)
    out = tmp_path / "r.csv"
    try:
        proc = subprocess.run([sys.executable, "-m", "sysid.cli", "batch", str(d / "*.mcap"),
                               "-o", str(out), "--workers", "1"], cwd=ROOT, timeout=120,
                              capture_output=True, text=True)
    finally:
        sock.close()
    assert proc.returncode == 0, proc.stderr
    t = sysid.fleet.read_table(out).set_index("file")
    for name, kind in (("a_fifo", "a FIFO"), ("b_zero", "a character device"),
                       ("c_sock", "a socket")):
        row = t.loc[str(d / f"{name}.mcap")]
        assert row["ok"] is None and row["error_type"] == "NotARegularFileError"
        assert row["error"].endswith(f"not a regular file ({kind})")
    assert t.loc[str(d / "d_good.mcap"), "ok"] is True
    assert t.loc[str(d / "d_good.mcap"), "hash"] == hashlib.sha256(log.read_bytes()).hexdigest()


def test_file_hash_refuses_before_reading(tmp_path):
    fifo = tmp_path / "p"
    os.mkfifo(fifo)
    raised = []

    def hash_it():
        try:
            sysid.fleet.file_hash(fifo)  # blocks for ever if it opens the FIFO to read
        except Exception as exc:  # noqa: BLE001 - recorded for the assertion
            raised.append(exc)

    t = threading.Thread(target=hash_it, daemon=True)
    t.start()
    t.join(10)
    if t.is_alive():  # unblock it: a writer opens and closes the FIFO
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
    assert not t.is_alive() and raised, "file_hash blocked on a FIFO"
    assert isinstance(raised[0], NotARegularFileError) and "a FIFO" in str(raised[0])
    with pytest.raises(NotARegularFileError, match="a directory"):
        sysid.fleet.file_hash(tmp_path)


@pytest.mark.slow
def test_a_1_gib_log_hashes_in_bounded_memory(tmp_path):
    big = tmp_path / "big.mcap"
    with open(big, "wb") as f:  # sparse: 1 GiB of zeros and a tail
        f.truncate(2**30)
        f.seek(2**30 - 3)
        f.write(b"end")
    # VmHWM, the peak RSS of this process's own memory: ru_maxrss keeps, across exec, the
    # peak of the forked copy of the test process that became the interpreter (900 MB in
    # a CI worker that had run the fuzz campaign)
    code = ("import re, sys; from pathlib import Path; from sysid.fleet import file_hash; "
            "h = file_hash(sys.argv[1]); "
            "print(h, re.search(r'VmHWM:\\s+(\\d+)', "
            "Path('/proc/self/status').read_text()).group(1))")
    out = subprocess.run([sys.executable, "-c", code, str(big)], cwd=ROOT, check=True,
                         capture_output=True, text=True, timeout=120).stdout.split()
    reference = subprocess.run(["sha256sum", str(big)], check=True, capture_output=True,
                               text=True).stdout.split()[0]
    assert out[0] == reference
    assert int(out[1]) < 300 * 1024  # ru_maxrss in KiB: the interpreter, not the file


# -- 6. the journal is keyed on path and content ----------------------------------------------
class Stop(Exception):
    pass


def test_two_files_of_the_same_content_both_get_rows_after_a_resume(tmp_path):
    a = _junk(tmp_path, "a.mcap", b"same bytes")
    b = _junk(tmp_path, "b.mcap", b"same bytes")
    c = _junk(tmp_path, "c.mcap", b"other bytes")
    out = tmp_path / "r.parquet"
    first = sysid.batch([a, b, c], tmp_path / "plain.parquet", workers=1, progress=False)
    assert first["file"].tolist() == [str(a), str(b), str(c)]

    def stop_after_first(row):
        raise Stop

    with pytest.raises(Stop):
        sysid.batch([a, b, c], out, workers=1, progress=False, on_row=stop_after_first)
    assert [r["file"] for r in read_rows(out)] == [str(a)]
    fitted = []
    table = sysid.batch([a, b, c], out, workers=1, progress=False, resume=True,
                        on_row=lambda r: fitted.append(r["file"]))
    assert fitted == [str(b), str(c)]
    assert table["file"].tolist() == [str(a), str(b), str(c)]
    assert table["hash"].iloc[0] == table["hash"].iloc[1]


# -- 7. a journal cut inside its last line ----------------------------------------------------
def test_a_cut_journal_line_does_not_swallow_the_next_row(tmp_path):
    out = tmp_path / "r.parquet"
    row0 = sysid.fleet.error_row(0, "a.mcap", ValueError("x"), file_hash="aa")
    row1 = sysid.fleet.error_row(1, "b.mcap", ValueError("y"), file_hash="bb")
    row2 = sysid.fleet.error_row(2, "c.mcap", ValueError("z"), file_hash="cc")
    line0 = json.dumps({c: row0[c] for c in sysid.fleet.FIT_COLUMNS}, allow_nan=True)
    cut = json.dumps({c: row1[c] for c in sysid.fleet.FIT_COLUMNS}, allow_nan=True)
    journal_path(out).write_text(line0 + "\n" + cut[: len(cut) // 2])  # a crash mid-write
    store = ResultStore(out, fresh=False)
    store.add(row2)
    store._file.close()
    rows = read_rows(out)
    assert [(r["file"], r["hash"]) for r in rows] == [("a.mcap", "aa"), ("c.mcap", "cc")]
    lines = journal_path(out).read_text().split("\n")
    assert lines[1] == cut[: len(cut) // 2] and json.loads(lines[2])["file"] == "c.mcap"


# -- 9. CSV cells a spreadsheet would run -----------------------------------------------------
NAMES = ["=1+2.mcap", "@SUM(A1).mcap", "'=x", "''=x", "-1", "-x", "+1", "+A1", "\tTAB",
         "\rCR", "'", "''", "'a", "=", "-", "-1.5e3", "- 1", "normal.mcap", "a=b", "'-1"]


def _unsafe(cell: str) -> bool:
    """A cell a spreadsheet runs: starts with = + - @ tab CR and is not a plain number."""
    try:
        float(cell)
        return False
    except ValueError:
        return cell[:1] in ("=", "+", "-", "@", "\t", "\r")


def test_csv_cells_never_start_a_formula_and_every_name_round_trips(tmp_path):
    import random

    rng = random.Random(5)
    alphabet = "=+-@\t\r'a1.( )"
    names = NAMES + ["".join(rng.choice(alphabet) for _ in range(rng.randint(1, 6)))
                     for _ in range(300)]
    table = pd.DataFrame({"order": range(len(names)), "file": names,
                          "hash": [f"{k:04x}" for k in range(len(names))],
                          "error": ["=HYPERLINK(\"x\")"] * len(names)})
    out = write_table(sysid.fleet.store.normalize(table), tmp_path / "t.csv")
    with open(out, newline="", encoding="utf-8") as f:
        cells = [c for row in csv.reader(f) for c in row]
    assert not [c for c in cells if _unsafe(c)]
    back = sysid.fleet.read_table(out)
    assert back["file"].tolist() == names
    assert set(back["error"]) == {"=HYPERLINK(\"x\")"}


def test_the_escape_adds_one_quote_where_the_issue_asks():
    assert [protect_cell(n) for n in ("=1+2.mcap", "@SUM(A1).mcap", "'=x", "-1", "-x")] == [
        "'=1+2.mcap", "'@SUM(A1).mcap", "''=x", "-1", "'-x"]


# -- 10. durable atomic writes ----------------------------------------------------------------
def test_atomic_path_fsyncs_the_file_then_renames_then_fsyncs_the_directory(tmp_path,
                                                                          monkeypatch):
    from sysid.io.atomic import write_text

    calls = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        calls.append(("fsync", os.readlink(f"/proc/self/fd/{fd}")))
        real_fsync(fd)

    def replace(src, dst):
        calls.append(("replace", str(src)))
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    write_text(tmp_path / "a.txt", "data")
    kinds = [k for k, _ in calls]
    assert kinds == ["fsync", "replace", "fsync"], calls
    tmp = calls[1][1]
    assert calls[0][1] == tmp and Path(tmp).parent == tmp_path
    assert calls[2][1] == str(tmp_path)
    assert (tmp_path / "a.txt").read_text() == "data"


# -- 11. a full disk names the file -----------------------------------------------------------
def _enospc(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_names_the_table_and_leaves_it_untouched(tmp_path, capsys, monkeypatch):
    log = _junk(tmp_path, "a.mcap")
    out = tmp_path / "r.csv"
    assert _run(capsys, "batch", str(log), "-o", str(out), "--workers", "1")[0] == 0
    before = out.read_bytes()
    monkeypatch.setattr(pd.DataFrame, "to_csv", _enospc)
    code, _, err = _run(capsys, "batch", str(log), "-o", str(out), "--workers", "1")
    assert code == 2 and err.count("\n") == 1
    assert f"{out}: No space left on device" in err, err
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["a.mcap", "r.csv", journal_path(out).name])  # no temporary file left


def test_a_full_disk_names_the_journal(tmp_path, monkeypatch):
    out = tmp_path / "r.csv"
    store = ResultStore(out)
    monkeypatch.setattr(os, "fsync", _enospc)
    with pytest.raises(OSError, match="No space left") as info:
        store.add(sysid.fleet.error_row(0, "a.mcap", ValueError("x")))
    assert info.value.filename == str(journal_path(out))
    store._file.close()


def test_check_not_an_input_by_inode(tmp_path):
    a = _junk(tmp_path, "a.mcap")
    os.link(a, tmp_path / "h.parquet")
    with pytest.raises(ParameterError, match="is the input"):
        sysid.fleet.safety.check_not_an_input([str(a)], tmp_path / "h.parquet")
    sysid.fleet.safety.check_not_an_input([str(a)], tmp_path / "other.parquet")
