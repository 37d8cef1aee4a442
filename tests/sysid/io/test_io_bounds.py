"""Bounded readers: decompression bombs refused before they inflate, HDF5 that points outside
itself refused, and errors after a truncation naming the truncation first.

Every hostile file is loaded in a forked child whose address space is limited
(``RLIMIT_AS``), so that a regression fails the test instead of taking the machine's memory;
the child reports its error, its time and how far its resident set grew.  The slow test runs
``sysid fit`` on each bomb and measures the resident set of its whole process tree.
"""

from __future__ import annotations

import importlib.util
import multiprocessing as mp
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sysid.errors import FitError, LogFormatError, MissingSignalError, ParameterError

HERE = Path(__file__).parent
ROOT = HERE.parents[2]
DATASETS = ROOT / "datasets"
MIB = 1 << 20
#: Most a refused bomb may add to the loading process's resident set.
GROWTH_BOUND = 512 * MIB
#: The process tree of one ``sysid fit`` on a bomb, at most.
TREE_BOUND = 768 * MIB
#: Address space a child may add over its parent's before allocations fail.
HEADROOM = 1536 * MIB

_spec = importlib.util.spec_from_file_location("sysid_test_bombs", HERE / "bombs.py")
bombs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bombs)


def _vm_and_rss() -> tuple[int, int]:
    with open("/proc/self/statm") as f:
        vm, rss = (int(x) * os.sysconf("SC_PAGE_SIZE") for x in f.read().split()[:2])
    return vm, rss


def _child(conn, path: str, kwargs: dict) -> None:
    import resource

    vm, rss0 = _vm_and_rss()
    resource.setrlimit(resource.RLIMIT_AS, (vm + HEADROOM, vm + HEADROOM))
    from sysid.errors import SysidError
    from sysid.io import load

    t0 = time.perf_counter()
    try:
        load(path, **kwargs)
        out = {"error": None, "message": ""}
    except BaseException as exc:  # noqa: BLE001 - the test judges type and message
        out = {"error": type(exc).__name__, "message": str(exc),
               "typed": isinstance(exc, SysidError)}
    out["seconds"] = time.perf_counter() - t0
    out["growth"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - rss0
    conn.send(out)
    conn.close()


def load_in_child(path: Path, timeout: float = 30.0, **kwargs) -> dict:
    """``sysid.io.load(path)`` in a forked, memory-limited child: what it raised, in how long,
    and how much its resident set grew (peak minus the inherited one)."""
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, str(path), kwargs))
    proc.start()
    child.close()
    ready = parent.poll(timeout)
    if not ready:
        proc.kill()
        proc.join()
        pytest.fail(f"loading {path.name} did not finish within {timeout} s")
    try:
        out = parent.recv()
    except EOFError:
        proc.join()
        pytest.fail(f"loading {path.name}: the child died (exit {proc.exitcode})")
    proc.join()
    return out


def assert_refused(out: dict, pattern: str) -> None:
    assert out["error"] == "LogFormatError", out
    assert "\n" not in out["message"]
    assert re.search(pattern, out["message"]), out["message"]
    assert out["seconds"] < 10.0, out
    assert out["growth"] < GROWTH_BOUND, out


LIMIT = r"the limit is 268435456 bytes"


# -- decompression bombs ---------------------------------------------------------------

def test_zstd_chunk_declaring_4_gib_is_refused_before_inflating(tmp_path):
    out = load_in_child(bombs.zstd_declares_4gib(tmp_path / "z.mcap"))
    assert_refused(out, rf"chunk at byte \d+ \(zstd\) declares 4294967296 bytes .*{LIMIT}")


def test_zstd_frame_without_size_inflates_no_further_than_its_chunk_header(tmp_path):
    out = load_in_child(bombs.zstd_unsized(tmp_path / "z.mcap"))
    assert_refused(out, r"\(zstd\) does not inflate within the 1000 bytes its header declares")


def test_lz4_chunk_inflating_past_its_header_is_refused(tmp_path):
    out = load_in_child(bombs.lz4_header_1000(tmp_path / "l.mcap"))
    assert_refused(out, r"\(lz4\) inflates past the 1000 bytes its header declares")


def test_lz4_chunk_declaring_more_than_the_limit(tmp_path):
    out = load_in_child(bombs.mcap_chunk_bomb(tmp_path / "l.mcap", "lz4", bombs.lz4_zeros(1),
                                              300 * MIB))
    assert_refused(out, rf"\(lz4\) declares {300 * MIB} bytes .*{LIMIT}")


def test_mat5_zlib_variable_over_the_limit(tmp_path):
    out = load_in_child(bombs.mat5_zlib_bomb(tmp_path / "m.mat"))
    assert_refused(out, rf"variable 'x' at byte 128 \(zlib\) declares \d+ bytes .*{LIMIT}")


def test_mat5_zlib_variable_inflating_past_its_header(tmp_path):
    out = load_in_child(bombs.mat5_declared_more(tmp_path / "m.mat"))
    assert_refused(out, r"variable 'x' at byte 128 \(zlib\) inflates past the 4056 bytes")


def test_hdf5_mat_with_big_sparse_gzip_dataset(tmp_path):
    out = load_in_child(bombs.hdf5_sparse_gzip(tmp_path / "h.mat"))
    assert_refused(out, rf"dataset '/theta_p' \(209715200x1\) declares 1677721600 bytes "
                        rf".*{LIMIT}")


def test_parquet_columns_over_the_limit_from_metadata(tmp_path):
    out = load_in_child(bombs.parquet_constant(tmp_path / "p.parquet"))
    assert_refused(out, rf"column '(time|theta_p)' in row group \d+ brings the file's total "
                        rf"to \d+ bytes .*{LIMIT}")


@pytest.mark.parametrize("original, pattern", [
    (1600 * MIB, rf"data block at byte \d+ of channel group 0 declares 1677721600 bytes "
                 rf".*{LIMIT}"),
    (1000, r"\(DZ, deflate\) inflates past the 1000 bytes its header declares"),
])
def test_mdf4_dz_block(tmp_path, original, pattern):
    pytest.importorskip("asammdf")
    out = load_in_child(bombs.mdf_dz_declares(tmp_path / "d.mf4", original))
    assert_refused(out, pattern)


def test_the_limit_is_one_documented_option(tmp_path, monkeypatch, mk):
    path = mk.bundled(tmp_path / "ok.mcap", mk.values(300, ("M_mot", "theta_p")))
    assert len(bombs_free_load(path)) == 300
    with pytest.raises(LogFormatError, match=r"the limit is 1024 bytes \(set by "
                                             r"max_inflate_bytes= or SYSID_MAX_INFLATE\)"):
        bombs_free_load(path, max_inflate_bytes=1024)
    monkeypatch.setenv("SYSID_MAX_INFLATE", "1K")
    with pytest.raises(LogFormatError, match="the limit is 1024 bytes"):
        bombs_free_load(path)
    assert len(bombs_free_load(path, max_inflate_bytes="1G")) == 300  # keyword wins
    monkeypatch.setenv("SYSID_MAX_INFLATE", "lots")
    with pytest.raises(ParameterError, match="SYSID_MAX_INFLATE: 'lots' is not a size"):
        bombs_free_load(path)


def bombs_free_load(path, **kw):
    from sysid.io import load

    return load(path, **kw)


# -- HDF5 pointing outside the file -------------------------------------------------------

@pytest.fixture
def fifo(tmp_path):
    """A FIFO without a writer: whoever opens it for reading blocks (the child times out)."""
    p = tmp_path / "outside.fifo"
    os.mkfifo(p)
    return p


def test_hdf5_external_storage_is_refused_naming_its_file(tmp_path):
    out = load_in_child(bombs.hdf5_external_storage(tmp_path / "e.mat", Path("/etc/passwd")))
    assert_refused(out, r"dataset '/theta_p' has external storage in '/etc/passwd'; refused")


def test_hdf5_external_storage_is_never_opened(tmp_path, fifo):
    path = tmp_path / "e.mat"
    import h5py
    import numpy as np

    with h5py.File(path, "w") as f:
        f.create_dataset("theta_p", shape=(8,), dtype="<f8", external=[(str(fifo), 0, 64)])
        f.create_dataset("t", data=np.arange(8.0) / 1000)
    out = load_in_child(path, timeout=20.0)
    assert_refused(out, rf"external storage in '{re.escape(str(fifo))}'")


def test_hdf5_external_link_is_refused_and_not_followed(tmp_path, fifo):
    import h5py
    import numpy as np

    path = tmp_path / "l.mat"
    with h5py.File(path, "w") as f:
        f.create_dataset("t", data=np.arange(8.0) / 1000)
        f["theta_p"] = h5py.ExternalLink(str(fifo), "/x")
    out = load_in_child(path, timeout=20.0)
    assert_refused(out, rf"'/theta_p' is an external link to '{re.escape(str(fifo))}':'/x'")
    out = load_in_child(bombs.hdf5_external_link(tmp_path / "l2.mat", tmp_path / "o.h5"))
    assert_refused(out, r"'/theta_p' is an external link to '.*o\.h5':'/x'; refused")


def test_hdf5_virtual_dataset_is_refused_naming_its_source(tmp_path):
    out = load_in_child(bombs.hdf5_virtual(tmp_path / "v.mat", tmp_path / "src.h5"))
    assert_refused(out, r"dataset '/theta_p' has a virtual dataset mapping '.*src\.h5'")


def test_hdf5_inside_links_still_read(tmp_path):
    import h5py
    import numpy as np

    path = tmp_path / "s.mat"
    with h5py.File(path, "w") as f:
        g = f.create_group("data")
        g.create_dataset("x", data=np.sin(np.arange(50.0)))
        f.create_dataset("t", data=np.arange(50.0) / 100)
        f["theta_p"] = h5py.SoftLink("/data/x")
    rec = bombs_free_load(path)
    np.testing.assert_array_equal(rec.signals["theta_p"].to_numpy(), np.sin(np.arange(50.0)))


# -- an error after a truncation names the truncation first --------------------------------

def _cut(tmp_path, name: str, fraction: float | None = None, at: int | None = None) -> Path:
    data = (DATASETS / name).read_bytes()
    cut = at if at is not None else int(len(data) * fraction)
    p = tmp_path / f"cut_{name}"
    p.write_bytes(data[:cut])
    return p


def test_shipped_log_cut_at_half_names_the_truncation_before_the_missing_system(tmp_path):
    import sysid

    p = _cut(tmp_path, "epas_open_loop_p11_per_topic_json_zstd.mcap", 0.5)
    rec = sysid.load(p)  # recovered: the truncation alone is a warning
    assert rec.metadata.system is None
    with pytest.raises(FitError) as info:
        sysid.estimate(rec)
    msg = str(info.value)
    assert "\n" not in msg
    head, _, tail = msg.partition("; after that: ")
    assert re.fullmatch(rf"{re.escape(str(p))}: truncated at byte {p.stat().st_size} "
                        rf"\(recovered 1 complete chunks and 0 top-level messages from the "
                        rf"first \d+ bytes, \d+\.\d %\)", head), head
    assert tail.startswith("the system is not in the log's metadata; pass --system")


def test_shipped_log_cut_inside_its_first_chunk_names_the_truncation_first(tmp_path):
    p = _cut(tmp_path, "epas_open_loop_p11_per_topic_json_zstd.mcap", at=400_000)
    with pytest.raises(MissingSignalError) as info:
        bombs_free_load(p)
    msg = str(info.value)
    assert msg.startswith(f"{p}: truncated at byte 400000 (recovered 0 complete chunks")
    assert "; after that: none of the project's signals found" in msg


def test_cut_right_after_the_header_names_the_truncation(tmp_path):
    p = _cut(tmp_path, "ffb_closed_loop_p23_ros2_lz4.mcap", at=8 + 5)
    with pytest.raises(LogFormatError, match=r"truncated at byte 13 .*; after that: "):
        bombs_free_load(p)


def test_complete_file_errors_do_not_mention_truncation(tmp_path, mk):
    p = mk.bundled(tmp_path / "nosys.mcap", mk.values(200, ("M_mot", "theta_p")),
                   metadata=None)
    import sysid

    with pytest.raises(FitError) as info:
        sysid.estimate(sysid.load(p))
    assert "truncated" not in str(info.value)


# -- the process tree of `sysid fit` on each bomb ----------------------------------------

def _tree_rss(proc) -> int:
    import psutil

    try:
        procs = [proc, *proc.children(recursive=True)]
    except psutil.NoSuchProcess:
        return 0
    total = 0
    for p in procs:
        try:
            total += p.memory_info().rss
        except psutil.NoSuchProcess:
            pass
    return total


def fit_tree_peak(path: Path, out: Path) -> tuple[int, float, int, str, float]:
    """Run ``sysid fit path`` (address space limited); peak RSS of its process tree, seconds,
    exit code, stderr, CPU seconds of the tree."""
    import resource

    import psutil

    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)

    def limit() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))

    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "sysid.cli", "fit", str(path), "-o",
                             str(out)], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, preexec_fn=limit, text=True)
    ps = psutil.Process(proc.pid)
    peak = 0
    while proc.poll() is None and time.perf_counter() - t0 < 60:
        peak = max(peak, _tree_rss(ps))
        time.sleep(0.01)
    if proc.poll() is None:
        proc.kill()
    err = proc.communicate()[1]
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    return peak, time.perf_counter() - t0, proc.returncode, err, cpu


@pytest.mark.slow
def test_sysid_fit_process_tree_stays_bounded_on_every_bomb(tmp_path):
    """Bombs of up to 10 MB: each refused by ``sysid fit`` in < 10 s of CPU (start-up
    included; wall time under 30 s on a shared machine), its process tree under 768 MB."""
    files = [bombs.zstd_declares_4gib(tmp_path / "z4.mcap"),
             bombs.zstd_unsized(tmp_path / "zu.mcap"),
             bombs.lz4_header_1000(tmp_path / "l.mcap", 2000),
             bombs.mat5_zlib_bomb(tmp_path / "m.mat", 1000),
             bombs.hdf5_sparse_gzip(tmp_path / "h.mat"),
             bombs.parquet_constant(tmp_path / "p.parquet"),
             bombs.hdf5_external_storage(tmp_path / "e.mat", Path("/etc/passwd"))]
    if importlib.util.find_spec("asammdf"):
        files.append(bombs.mdf_dz_declares(tmp_path / "d.mf4", 1600 * MIB))
    for f in files:
        assert f.stat().st_size <= 10_000_000
        peak, seconds, code, err, cpu = fit_tree_peak(f, tmp_path / "out")
        assert code == 2, (f.name, code, err)
        lines = [ln for ln in err.splitlines() if "error:" in ln]
        assert len(lines) == 1 and ("refused" in lines[0] or "limit" in lines[0]), err
        assert cpu < 10.0 and seconds < 30.0, (f.name, cpu, seconds)
        assert peak < TREE_BOUND, (f.name, peak / MIB)


# -- what the fuzz campaign found ------------------------------------------------------------

@pytest.mark.slow
def test_consistent_chunk_of_millions_of_tiny_messages_stays_bounded(tmp_path):
    """A 28 kB MCAP whose one zstd chunk honestly declares 250 MiB of 6.9 M messages: within
    the limit, so it is read, but in pieces (it took 1.5 GB and 13-22 s when indexed whole)."""
    import struct

    import zstandard

    rec = struct.pack("<BQHIQQ", 5, 22 + 14, 1, 0, 10**9, 10**9) + b'{"M_mot": 1.0}'
    n = (250 * MIB) // len(rec)
    frame = zstandard.ZstdCompressor(level=1).compress(rec * n)
    path = bombs.mcap_chunk_bomb(tmp_path / "tiny.mcap", "zstd", frame, len(rec) * n)
    assert path.stat().st_size < 100_000
    out = load_in_child(path)
    # the messages are read (all stamps equal: the time base refuses them, one line)
    assert_refused(out, r"M_mot \(/steering:M_mot\): time stamps are constant")


def test_mat5_element_declaring_more_than_its_variable(tmp_path):
    import struct

    import numpy as np
    import scipy.io

    p = tmp_path / "n.mat"
    scipy.io.savemat(p, {"theta_p": np.arange(10.0), "t": np.arange(10.0)})
    data = bytearray(p.read_bytes())
    # the first variable's name element: after its tag (8), flags (16) and dims (16)
    name_tag = 128 + 8 + 16 + 16
    first, _ = struct.unpack_from("<II", data, name_tag)
    assert first == 1  # a full miINT8 element (scipy writes names that way)
    struct.pack_into("<I", data, name_tag + 4, 0xFFFFFFFF)
    p.write_bytes(bytes(data))
    out = load_in_child(p)
    assert_refused(out, r"variable at byte 128: malformed header \(element at byte 168 "
                        r"declares 4294967295 bytes, \d+ left in its variable\)")


def test_truncated_compressed_mat_is_a_typed_one_line_error(tmp_path):
    import numpy as np
    import scipy.io

    p = tmp_path / "z.mat"
    scipy.io.savemat(p, {"theta_p": np.sin(np.arange(2000.0)), "t": np.arange(2000.0)},
                     do_compression=True)
    data = p.read_bytes()
    for cut in (len(data) // 2, len(data) - 3):
        p.write_bytes(data[:cut])
        with pytest.raises(LogFormatError) as info:
            bombs_free_load(p)
        assert "\n" not in str(info.value)


def test_library_messages_over_several_lines_become_one():
    from sysid.io.messages import one_line_error

    err = one_line_error(MissingSignalError("f.csv: Error tokenizing data.\nC error: line 5\n"))
    assert isinstance(err, MissingSignalError)
    assert str(err) == "f.csv: Error tokenizing data. C error: line 5"


def test_wide_csv_headers_refused(tmp_path):
    wide = tmp_path / "wide.csv"
    n = 10_001
    wide.write_text(",".join(f"c{i}" for i in range(n)) + "\n" + ",".join("1" * n) + "\n")
    with pytest.raises(LogFormatError, match=r"the CSV header has 10001 or more columns; at "
                                             r"most 10000 are read"):
        bombs_free_load(wide)


def test_mat5_reserved_data_type_is_refused_not_a_crash(tmp_path):
    """scipy reads an element of the reserved type 8 out of bounds (a segmentation fault,
    found by the fuzz campaign); the check refuses it first."""
    import struct

    import numpy as np
    import scipy.io

    p = tmp_path / "r.mat"
    scipy.io.savemat(p, {"theta_p": np.arange(10.0), "t": np.arange(10.0)})
    data = bytearray(p.read_bytes())
    data_tag = 128 + 8 + 16 + 16 + 16  # tag, flags, dims, the name 'theta_p' (8 + 8)
    assert struct.unpack_from("<II", data, data_tag) == (9, 80)  # miDOUBLE, 10 values
    struct.pack_into("<I", data, data_tag, 8)
    p.write_bytes(bytes(data))
    out = load_in_child(p)
    assert_refused(out, r"element at byte 184 has type 8, not a MAT data type")


def test_drafting_a_map_checks_the_file_first(tmp_path):
    """``sysid map`` lists a file's names: it too refuses what points outside the file and
    a MAT variable over the limit, before scipy or h5py read anything."""
    from sysid.io.map_sources import list_sources

    link = bombs.hdf5_external_link(tmp_path / "l.mat", tmp_path / "o.h5")
    with pytest.raises(LogFormatError, match=r"'/theta_p' is an external link to .*o\.h5"):
        list_sources(link, "mat73")
    ext = bombs.hdf5_external_storage(tmp_path / "e.mat", Path("/etc/passwd"))
    with pytest.raises(LogFormatError, match="external storage in '/etc/passwd'"):
        list_sources(ext, "mat73")
    big = bombs.mat5_declared_more(tmp_path / "m.mat")
    with pytest.raises(LogFormatError, match=r"inflates past the 4056 bytes"):
        list_sources(big, "mat")


def test_decoder_error_in_a_truncated_file_names_the_truncation_first(tmp_path):
    import json

    from mcap.writer import CompressionType, Writer

    p = tmp_path / "bad.mcap"
    with open(p, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE, chunk_size=2000, enable_crcs=False)
        w.start()
        cid = w.register_channel("/steering", "json", w.register_schema("steering",
                                                                        "jsonschema", b"{}"))
        for i in range(300):
            value = "x" if i == 5 else i * 0.1  # one text value in the first chunk
            w.add_message(cid, 10**9 + i * 10**6, json.dumps({"theta_p": value}).encode(),
                          10**9 + i * 10**6)
        w.finish()
    data = p.read_bytes()
    p.write_bytes(data[:len(data) // 2])
    with pytest.raises(LogFormatError) as info:
        bombs_free_load(p)
    msg = str(info.value)
    assert msg.startswith(f"{p}: truncated at byte {len(data) // 2} (complete records end")
    assert "; after that: topic '/steering': field 'theta_p' holds str 'x'" in msg


def test_mat5_unknown_array_class_is_a_typed_error(tmp_path):
    """scipy raises UnboundLocalError on an array class it does not know (found by the fuzz
    campaign); the check names the class instead."""

    import numpy as np
    import scipy.io

    p = tmp_path / "c.mat"
    scipy.io.savemat(p, {"theta_p": np.arange(10.0), "t": np.arange(10.0)})
    data = bytearray(p.read_bytes())
    flags = 128 + 8 + 8  # the first variable's array flags (after its tag and the flags tag)
    assert data[flags] == 6  # mxDOUBLE_CLASS
    data[flags] = 24
    p.write_bytes(bytes(data))
    with pytest.raises(LogFormatError, match=r"variable at byte 128: malformed header \(array "
                                             r"class 24, not a MATLAB class \(1 to 17\)\)"):
        bombs_free_load(p)
