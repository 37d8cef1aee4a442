"""Decompression bombs and files that point outside themselves, made small and fast.

Each maker writes one hostile log and returns its path.  The compressed streams are built
without ever holding their inflated bytes: a zstd frame of RLE blocks (4 bytes per 128 KiB),
a zlib stream of one full-flushed deflate block of zeros repeated, an lz4 frame fed zeros in
1 MiB pieces.  Also run as a child process by the tests (``python bombs.py KIND FILE``: load
``FILE`` under a memory limit and print what happened as JSON).
"""

from __future__ import annotations

import json
import math
import struct
import sys
import zlib
from pathlib import Path
from unittest import mock

import numpy as np

MIB = 1 << 20
#: zstd's largest block (128 KiB) and the RLE block type.
_ZSTD_BLOCK = 128 << 10


def zstd_rle_frame(n_bytes: int, declare: int | None = None) -> bytes:
    """A zstd frame inflating to ``n_bytes`` zeros; its content-size field says ``declare``
    (default ``n_bytes``; -1: no field)."""
    declare = n_bytes if declare is None else declare
    out = bytearray(struct.pack("<I", 0xFD2FB528))
    if declare >= 0:
        out += bytes([0xC0, 17 << 3]) + struct.pack("<Q", declare)  # 8-byte FCS, 128 MiB window
    else:
        out += bytes([0x00, 17 << 3])
    full, rest = divmod(n_bytes, _ZSTD_BLOCK)
    sizes = [_ZSTD_BLOCK] * full + ([rest] if rest else [])
    block = struct.pack("<I", (_ZSTD_BLOCK << 3) | (1 << 1))[:3] + b"\0"
    for i, size in enumerate(sizes):
        last = i == len(sizes) - 1
        if size == _ZSTD_BLOCK and not last:
            out += block
        else:
            out += struct.pack("<I", (size << 3) | (1 << 1) | int(last))[:3] + b"\0"
    return bytes(out)


def zlib_zeros(n_mib: int) -> bytes:
    """A zlib stream of ``n_mib`` MiB of zeros (valid, with its Adler-32)."""
    z = bytes(MIB)
    c = zlib.compressobj(6, zlib.DEFLATED, -15)
    first = c.compress(z) + c.flush(zlib.Z_FULL_FLUSH)
    again = c.compress(z) + c.flush(zlib.Z_FULL_FLUSH)
    end = c.flush(zlib.Z_FINISH)
    adler = 1
    for _ in range(n_mib):
        adler = zlib.adler32(z, adler)
    return b"\x78\x9c" + first + again * (n_mib - 1) + end + struct.pack(">I", adler)


def lz4_zeros(n_mib: int) -> bytes:
    """An lz4 frame of ``n_mib`` MiB of zeros (no content size in its header)."""
    import lz4.frame

    c = lz4.frame.LZ4FrameCompressor()
    z = bytes(MIB)
    return c.begin() + b"".join(c.compress(z) for _ in range(n_mib)) + c.flush()


def _small_mcap(path: Path, compression: str) -> None:
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as f:
        w = Writer(f, compression={"zstd": CompressionType.ZSTD,
                                   "lz4": CompressionType.LZ4}[compression],
                   chunk_size=1 << 20)
        w.start()
        sid = w.register_schema("steering", "jsonschema", b'{"type": "object"}')
        cid = w.register_channel("/steering", "json", sid)
        w.add_metadata("steering-sysid", {"system": "epas", "experiment": "open_loop"})
        for i in range(200):
            msg = {"M_mot": math.sin(i / 7), "theta_p": math.cos(i / 5)}
            w.add_message(cid, 10**9 + i * 10**6, json.dumps(msg).encode(), 10**9 + i * 10**6)
        w.finish()


def mcap_chunk_bomb(path: Path, compression: str, frame: bytes, usize: int) -> Path:
    """An MCAP written by the official writer whose one chunk holds ``frame`` and declares
    ``usize`` uncompressed bytes (chunk index and summary consistent with it)."""
    import mcap.writer as mw

    real = mw.Chunk

    def chunk(**kw):
        kw.update(data=frame, uncompressed_size=usize, uncompressed_crc=0)
        return real(**kw)

    with mock.patch.object(mw, "Chunk", chunk):
        _small_mcap(path, compression)
    return path


def zstd_declares_4gib(path: Path) -> Path:
    """A 131 kB MCAP: a zstd chunk that declares (and holds) 4 GiB of zeros."""
    return mcap_chunk_bomb(path, "zstd", zstd_rle_frame(4 << 30), 4 << 30)


def zstd_unsized(path: Path) -> Path:
    """A zstd chunk declaring 1000 bytes whose frame (no size field) inflates to 512 MiB."""
    return mcap_chunk_bomb(path, "zstd", zstd_rle_frame(512 * MIB, -1), 1000)


def lz4_header_1000(path: Path, n_mib: int = 400) -> Path:
    """An lz4 chunk whose header says 1000 bytes and which inflates to ``n_mib`` MiB."""
    return mcap_chunk_bomb(path, "lz4", lz4_zeros(n_mib), 1000)


def _mat5_header() -> bytes:
    text = b"MATLAB 5.0 MAT-file, made by the bomb tests"
    return text.ljust(116, b" ") + b"\0" * 8 + struct.pack("<H", 0x0100) + b"IM"


def _matrix(name: bytes, n: int, data_tag_bytes: int) -> bytes:
    """miMATRIX header of a 1 x n double named ``name`` (data element header included)."""
    body = (struct.pack("<IIII", 6, 8, 6, 0) + struct.pack("<IIii", 5, 8, 1, n)
            + struct.pack("<HH", 1, len(name)) + name.ljust(4, b"\0")
            + struct.pack("<II", 9, data_tag_bytes))
    return body


def mat5_zlib_bomb(path: Path, n_mib: int = 300) -> Path:
    """A MAT v5 file with one zlib-compressed double variable of ``n_mib`` MiB of zeros."""
    n = n_mib * MIB // 8
    body = _matrix(b"x", n, n * 8)
    inner_len = len(body) + n * 8
    head = struct.pack("<II", 14, inner_len) + body
    # the variable's bytes: its header, then zeros; compress header + zeros as one stream
    c = zlib.compressobj(6)
    stream = c.compress(head)
    z = bytes(MIB)
    first = c.compress(z) + c.flush(zlib.Z_FULL_FLUSH)
    again = c.compress(z) + c.flush(zlib.Z_FULL_FLUSH)
    end = c.flush(zlib.Z_FINISH)[:-4]
    adler = zlib.adler32(head)
    for _ in range(n_mib):
        adler = zlib.adler32(z, adler)
    data = stream + first + again * (n_mib - 1) + end + struct.pack(">I", adler)
    path.write_bytes(_mat5_header() + struct.pack("<II", 15, len(data)) + data)
    return path


def mat5_declared_more(path: Path) -> Path:
    """A MAT v5 zlib variable whose header declares 4000 bytes but inflates to 64 MiB."""
    n = 500
    body = _matrix(b"x", n, n * 8)
    head = struct.pack("<II", 14, len(body) + n * 8) + body
    data = zlib.compress(head + bytes(64 * MIB))
    path.write_bytes(_mat5_header() + struct.pack("<II", 15, len(data)) + data)
    return path


def _mat73(path: Path):
    import h5py

    f = h5py.File(path, "w", userblock_size=512)
    return f


def _mat73_header(path: Path) -> None:
    with open(path, "r+b") as f:
        f.write(b"MATLAB 7.3 MAT-file, made by the bomb tests".ljust(116, b" "))


def hdf5_sparse_gzip(path: Path, n_bytes: int = 1600 * MIB) -> Path:
    """A .mat v7.3 with a gzip-chunked float64 dataset of ``n_bytes`` never written (fill)."""
    with _mat73(path) as f:
        f.create_dataset("theta_p", shape=(n_bytes // 8, 1), dtype="<f8", chunks=(1 << 20, 1),
                         compression="gzip")
        f.create_dataset("t", data=np.arange(4.0).reshape(4, 1))
    _mat73_header(path)
    return path


def hdf5_external_storage(path: Path, target: Path) -> Path:
    """A .mat v7.3 whose dataset ``theta_p`` is stored in ``target`` (e.g. /etc/passwd)."""
    size = max(target.stat().st_size // 8, 1)
    with _mat73(path) as f:
        f.create_dataset("theta_p", shape=(size, 1), dtype="<f8",
                         external=[(str(target), 0, size * 8)])
        f.create_dataset("t", data=np.arange(float(size)).reshape(size, 1) / 1000)
    _mat73_header(path)
    return path


def hdf5_external_link(path: Path, target: Path) -> Path:
    """A .mat v7.3 whose ``theta_p`` is an external link to ``/x`` in ``target``."""
    import h5py

    with h5py.File(target, "w") as g:
        g.create_dataset("x", data=np.arange(8.0).reshape(8, 1))
    with _mat73(path) as f:
        f.create_dataset("t", data=np.arange(8.0).reshape(8, 1) / 1000)
        f["theta_p"] = h5py.ExternalLink(str(target), "/x")
    _mat73_header(path)
    return path


def hdf5_virtual(path: Path, target: Path) -> Path:
    """A .mat v7.3 whose ``theta_p`` is a virtual dataset mapping ``/x`` of ``target``."""
    import h5py

    with h5py.File(target, "w") as g:
        g.create_dataset("x", data=np.arange(8.0))
    layout = h5py.VirtualLayout(shape=(8,), dtype="<f8")
    layout[:] = h5py.VirtualSource(str(target), "x", shape=(8,))
    with _mat73(path) as f:
        f.create_dataset("t", data=np.arange(8.0) / 1000)
        f.create_virtual_dataset("theta_p", layout)
    _mat73_header(path)
    return path


def parquet_constant(path: Path, rows_mib: int = 320) -> Path:
    """A Parquet file of ``rows_mib`` MiB of float64 zeros per column (dictionary-encoded:
    a few kB on disk), written one 8 MiB row group at a time."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    n = MIB
    table = pa.table({"time": pa.array(np.zeros(n)), "theta_p": pa.array(np.zeros(n))})
    with pq.ParquetWriter(path, table.schema, compression="zstd") as w:
        for _ in range(rows_mib // 8):
            w.write_table(table)
    return path


def mdf_dz_declares(path: Path, original: int) -> Path | None:
    """An MF4 whose one deflate DZ block's header declares ``original`` bytes (the data is
    1.6 MB of zeros); None without asammdf."""
    try:
        from asammdf import MDF, Signal
    except ImportError:
        return None
    n = 100_000
    m = MDF(version="4.10")
    m.append([Signal(np.zeros(n), np.arange(n) / 1000.0, name="theta_p")])
    m.save(path, overwrite=True, compression=1)
    data = bytearray(path.read_bytes())
    pos = data.find(b"##DZ")
    assert pos > 0, "asammdf wrote no DZ block"
    struct.pack_into("<Q", data, pos + 32, original)
    path.write_bytes(bytes(data))
    return path


# -- child-process runner ------------------------------------------------------------------

def run_child(file: str, limit_bytes: int) -> dict:
    """Load ``file`` with the address space limited to ``limit_bytes``; report as a dict."""
    import resource
    import time

    resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))
    import sysid.io

    t0 = time.perf_counter()
    try:
        sysid.io.load(file)
        out = {"error": None, "message": ""}
    except Exception as exc:  # noqa: BLE001 - the test judges the type
        out = {"error": type(exc).__name__, "message": str(exc),
               "typed": isinstance(exc, sysid.errors.SysidError)}
    out["seconds"] = time.perf_counter() - t0
    out["maxrss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return out


if __name__ == "__main__":
    sys.path.insert(0, sys.argv[3] if len(sys.argv) > 3 else str(Path(__file__).parents[3]))
    print(json.dumps(run_child(sys.argv[1], int(sys.argv[2]))))
