"""frf writes its files atomically with the permissions an ordinary open() gives.

Tested through the public writer, :meth:`frf.FRF.save`.
"""

import os
import stat

import numpy as np
import pytest

import frf

F = np.array([0.5, 1.0, 2.0, 4.0])


def test_written_file_has_umask_permissions_and_content(tmp_path):
    path = tmp_path / "h.frf.npz"
    frf.FRF(F, np.full(4, 2.0 + 1.0j)).save(path)
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    np.testing.assert_array_equal(frf.load(path).response[0, 0], np.full(4, 2.0 + 1.0j))
    assert [p.name for p in tmp_path.iterdir()] == ["h.frf.npz"]


def test_failed_write_keeps_the_old_file_and_leaves_nothing(tmp_path, monkeypatch):
    path = tmp_path / "h.frf.npz"
    frf.FRF(F, np.ones(4)).save(path)
    old = path.read_bytes()

    def broken(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError, match="disk full"):
        frf.FRF(F, np.full(4, 3.0)).save(path)
    assert path.read_bytes() == old
    assert [p.name for p in tmp_path.iterdir()] == ["h.frf.npz"]
