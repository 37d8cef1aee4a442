"""The ``sysid`` command line: one sub-command per verb, each in its own module.

Every verb module exposes ``register(subparsers)``, which adds its parser and
sets ``func`` to a ``run(args) -> int``. Errors of the toolkit end the program
with a one-line reason on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import logging
import sys
from pathlib import Path

from sysid.errors import SysidError

# Verb modules (sysid/cli/<verb>.py), registered in this order.
_VERBS = ("fit", "batch", "frf", "simulate", "compare", "synth", "report")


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
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="sysid: %(levelname)s: %(message)s",
        stream=sys.stderr,
    )
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except (SysidError, ValueError, OSError) as exc:
        sys.stderr.write(f"sysid {args.verb}: error: {_reason(exc)}\n")
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
