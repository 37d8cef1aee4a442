"""The ``sysid`` command line: one sub-command per verb, each in its own module.

Every verb module exposes ``register(subparsers)``, which adds its parser and
sets ``func`` to a ``run(args) -> int``. Errors of the toolkit end the program
with a one-line reason on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from sysid.errors import SysidError

# Verb modules (sysid/cli/<verb>.py), registered in this order.
_VERBS = ("fit", "frf", "simulate", "compare", "synth", "report")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sysid",
        description="Steering-system identification and position-controller design.",
        epilog="Main job: sysid fit logs/*.mcap -o fit-out",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log details on stderr")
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
    except (SysidError, ValueError, FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        sys.stderr.write(f"sysid {args.verb}: error: {reason}\n")
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
