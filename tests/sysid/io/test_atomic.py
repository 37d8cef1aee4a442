"""Atomic output: complete file or nothing, ordinary permissions."""

import os
import stat

import pytest

from sysid.io.atomic import atomic_path, write_text


def test_written_file_has_umask_permissions(tmp_path):
    path = tmp_path / "a.txt"
    write_text(path, "x")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    assert path.read_text() == "x"


def test_failure_leaves_nothing_and_keeps_old(tmp_path):
    path = tmp_path / "b.txt"
    write_text(path, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(path) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("interrupted")
    assert path.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.txt"]


def test_failed_rename_keeps_the_old_file_and_leaves_nothing(tmp_path, monkeypatch):
    from sysid.io.atomic import write_bytes

    path = tmp_path / "new" / "c.bin"  # the missing directory is created
    write_bytes(path, b"old")

    def broken(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError, match="disk full"):
        write_text(path, "new")
    assert path.read_bytes() == b"old"
    assert sorted(p.name for p in path.parent.iterdir()) == ["c.bin"]
