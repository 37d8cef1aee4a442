"""The loaders read regular files only: a FIFO or a device among the logs is refused before
anything opens it (a FIFO without a writer would block, ``/dev/zero`` never end)."""

from __future__ import annotations

import os
import socket

import pytest

import sysid
from sysid.cli import main
from sysid.errors import NotARegularFileError


@pytest.fixture
def specials(tmp_path):
    fifo = tmp_path / "log.mcap"
    os.mkfifo(fifo)
    sock_path = tmp_path / "s.mcap"
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(sock_path))
    link = tmp_path / "zero.csv"
    link.symlink_to("/dev/zero")
    try:
        yield {"a FIFO": fifo, "a socket": sock_path, "a character device": link}
    finally:
        sock.close()


def test_load_refuses_fifo_socket_and_device_unopened(specials):
    for kind, path in specials.items():
        with pytest.raises(NotARegularFileError, match=f"not a regular file \\({kind}\\)"):
            sysid.load(path)


def test_fit_of_a_fifo_exits_2_with_one_line(specials, tmp_path, capsys):
    code = main(["fit", str(specials["a FIFO"]), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "not a regular file (a FIFO)" in err
