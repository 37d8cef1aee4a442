"""frf writes its files atomically with the permissions an ordinary open() gives."""

import os
import stat

import pytest

from frf._atomic import write_bytes


def test_written_file_has_umask_permissions_and_content(tmp_path):
    path = tmp_path / "h.frf.npz"
    write_bytes(path, b"abc")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    assert path.read_bytes() == b"abc"
    assert [p.name for p in tmp_path.iterdir()] == ["h.frf.npz"]


def test_failed_write_keeps_the_old_file_and_leaves_nothing(tmp_path, monkeypatch):
    path = tmp_path / "h.frf.npz"
    write_bytes(path, b"old")

    def broken(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError, match="disk full"):
        write_bytes(path, b"new")
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["h.frf.npz"]
