"""Fixtures of the CLI tests: the report verb on coarse grids, a fake terminal."""

from __future__ import annotations

import io

import pytest


@pytest.fixture
def coarse_report(monkeypatch, coarse_report_grids):
    """``sysid report`` in this process on coarse grids (tests/conftest.py).

    The verb has no grid options: the :class:`sysid.report.ReportOptions` it builds from
    its arguments (``--alpha1p``, ``--date``, ``--samples``) gets the coarse grids besides.
    For tests of the verb's plumbing, not of the report's numbers.
    """
    from sysid import report

    full = report.ReportOptions

    def options(**kwargs):
        return full(**{**coarse_report_grids, **kwargs})

    monkeypatch.setattr(report, "ReportOptions", options)


class FakeTerminal(io.StringIO):
    """A stderr that says it is a terminal: the verbs' progress bars draw on it."""

    def isatty(self) -> bool:
        return True


@pytest.fixture
def terminal_stderr(monkeypatch):
    """A function: replace ``sys.stderr`` by a :class:`FakeTerminal` for the rest of the
    test and return it (read ``getvalue()``). Called in the test's body: pytest's output
    capture sets ``sys.stderr`` again between a fixture's setup and the test."""
    import sys

    def replace() -> FakeTerminal:
        fake = FakeTerminal()
        monkeypatch.setattr(sys, "stderr", fake)
        return fake

    return replace


@pytest.fixture
def ctrl_c_delivered():
    """SIGINT at Python's default for the commands this test starts, as in a terminal.

    A shell starts a background job (``cmd &``) with SIGINT ignored, and the commands a
    test starts inherit that: Python then leaves SIGINT ignored, as a background job's
    should, and Ctrl-C reaches nothing. The tests of Ctrl-C run the command as a terminal
    does, whichever way the suite was started.
    """
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
