"""Typed errors of the steering-sysid toolkit.

Every error carries what was expected and what was found, so that a CLI can
print a one-line reason and a caller can react to the type.
"""

from __future__ import annotations


class SysidError(Exception):
    """Base class of every error raised by :mod:`sysid`."""


class ParameterError(SysidError, ValueError):
    """A physical parameter, gain or weight is invalid (not finite, not positive, unknown)."""


class LogFormatError(SysidError):
    """A log file is empty, corrupt, truncated beyond recovery or of an unknown encoding."""


class MissingSignalError(SysidError, KeyError):
    """A required signal, topic or field is not in the log."""

    def __str__(self) -> str:  # KeyError would repr() the message
        return str(self.args[0]) if self.args else ""


class SignalMapError(SysidError, ValueError):
    """A signal map is malformed."""


class FitError(SysidError):
    """The parametric fit cannot be carried out on the data given."""


class InfeasibleError(SysidError):
    """A synthesis problem has no solution, or the solver could not certify one."""


class UnstableLoopError(SysidError):
    """A closed loop that must be stable is not (e.g. the sampled loop of a simulation)."""


class VerificationError(SysidError):
    """A computed result failed its independent check (e.g. a controller's achieved norm)."""


class NotARegularFileError(LogFormatError):
    """An input that is not a regular file (a FIFO, device, socket, directory): never read."""


class OutputBusyError(SysidError):
    """An output is locked by another run (a second ``sysid batch`` on the same table)."""


class SchedulerLostError(SysidError):
    """The Dask scheduler of a batch went away mid-run (the rows so far are kept)."""


class WorkerDiedError(SysidError):
    """A worker process of a batch died while it fitted a log (out of memory, a signal)."""
