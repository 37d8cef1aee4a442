"""The ``sysid`` command line: one sub-command per verb, each in its own module.

Every verb module exposes ``register(subparsers)``, which adds its parser and
sets ``func`` to a ``run(args) -> int``. Building the parser imports only the
standard library and light modules of :mod:`sysid` (``sysid --help`` starts
without numpy); a verb imports the library when it runs.

Exit status: 0 success; 3 a result short of success (``sysid map``: the drafted map
lacks what a fit needs); 2 bad input (a usage error, or an error of the toolkit,
reported as a one-line reason on stderr); 130 interrupted (Ctrl-C, SIGINT);
143 terminated (SIGTERM).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.metadata
import logging
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from sysid.errors import SysidError

# Verb modules (sysid/cli/<verb>.py), registered in this order.
_VERBS = ("fit", "batch", "frf", "simulate", "compare", "synth", "report", "map",
          "validate", "export")

#: Exit statuses of :func:`main` when the run is interrupted: 128 + the signal's number,
#: as a shell reports a program that a signal ended.
EXIT_INTERRUPTED = 128 + signal.SIGINT
EXIT_TERMINATED = 128 + signal.SIGTERM


class Terminated(BaseException):
    """SIGTERM arrived while :func:`main` ran (raised by the handler it installs).

    A BaseException, as KeyboardInterrupt is, so that no ``except Exception`` of the
    library swallows it; ``finally`` blocks and context managers still clean up.
    """


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated(signum)


def _interrupt_behind(exc: BaseException) -> BaseException | None:
    """The Ctrl-C or SIGTERM behind ``exc``, if any: a signal inside an extension module's
    initialization surfaces as that import's ImportError ("initialization failed"), the
    signal's exception as its cause."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, KeyboardInterrupt | Terminated):
            return exc
        exc = exc.__cause__ or exc.__context__
    return None


@contextlib.contextmanager
def _sigterm_raises() -> Iterator[None]:
    """While the block runs, SIGTERM raises :class:`Terminated` in the main thread (the
    previous handler comes back afterwards; nothing is installed from other threads)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def version() -> str:
    """The installed version of the ``steering-sysid`` distribution."""
    try:
        return importlib.metadata.version("steering-sysid")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - not installed
        return "unknown (not installed)"


def _reason(exc: BaseException) -> str:
    """The first line of an error's message; OS errors without a temporary file's name."""
    if isinstance(exc, OSError) and exc.strerror and exc.filename:
        name = Path(exc.filename)
        if name.name.startswith(".") and name.name.endswith(".tmp"):  # atomic_path's file
            return f"cannot write in {name.parent}: {exc.strerror}"
        return f"{name}: {exc.strerror}"
    text = str(exc)
    return text.splitlines()[0] if text else type(exc).__name__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sysid",
        description="Steering-system identification and position-controller design.",
        epilog="Main job: sysid fit logs/*.mcap -o fit-out",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log details on stderr")
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    for verb in _VERBS:
        importlib.import_module(f"sysid.cli.{verb}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line ``sysid [-v] VERB ...`` on ``argv`` (default: ``sys.argv``).

    Returns the exit status: 0 success, 2 bad input (argparse's usage errors exit with 2
    through SystemExit), :data:`EXIT_INTERRUPTED` (130) on Ctrl-C and
    :data:`EXIT_TERMINATED` (143) on SIGTERM, each with a one-line reason on stderr.
    """
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:  # Ctrl-C while the verbs' modules are read
        sys.stderr.write("sysid: interrupted\n")
        return EXIT_INTERRUPTED
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="sysid: %(levelname)s: %(message)s",
        stream=sys.stderr,
    )
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        try:
            with _sigterm_raises():
                return int(args.func(args) or 0)
        except ImportError as exc:
            interrupt = _interrupt_behind(exc)
            if interrupt is None:
                raise
            raise interrupt from exc
    except (SysidError, ValueError, OSError) as exc:
        sys.stderr.write(f"sysid {args.verb}: error: {_reason(exc)}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write(f"sysid {args.verb}: interrupted\n")
        return EXIT_INTERRUPTED
    except Terminated:
        sys.stderr.write(f"sysid {args.verb}: terminated (SIGTERM)\n")
        return EXIT_TERMINATED


def console(argv: list[str] | None = None) -> None:
    """The ``sysid`` command (and ``python -m sysid.cli``): :func:`main`, then exit.

    The interpreter's own exit frees every object one by one before the process ends
    (0.4 s after ``sysid fit`` of the shipped logs: a heap of arrays and figure artists,
    a tenth of the command). When the command has left no thread but this one, its exit
    handlers are run and its streams flushed here, and the process ends at once; every
    output is already written (atomically, and synced). Otherwise, the usual exit.
    """
    code = main(argv)
    if threading.active_count() > 1:
        sys.exit(code)
    import atexit
    import os

    atexit._run_exitfuncs()  # logging's flush, multiprocessing's finalizers, ...
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: what the interpreter reports too
            code = code or 120
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    console()
