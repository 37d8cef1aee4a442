"""``sysid map``: a drafted signal map for a log the project did not write."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from sysid.errors import ParameterError

#: Exit status when the draft lacks what a fit needs (a result, not an error).
EXIT_INCOMPLETE = 3

EPILOG = """examples:
  sysid map bench.csv                       print the drafted map (TOML) on stdout
  sysid map bench.csv -o bench_map.toml     write it (atomically)
  sysid fit bench.csv --signals bench_map.toml --system epas --i-mot 25
  sysid map run1.mf4 run2.mf4 -o map.toml   one map for logs of one layout

The draft reads only names (CSV/Parquet columns, .mat variables, MDF4 channels, MCAP
topics and fields): PinionAngle_deg, pinion_speed[deg/s], MotTrq_Nm, tbar_torque ...
become theta_p, omega_p, M_mot, M_tb with the scale to SI; each entry's comment says why.
Check every guess; a motor-side angle needs its scale divided by i_mot (marked CHECK).

exit status: 0 the map holds what a fit needs (M_mot, or theta_p_ref of a closed loop;
one of theta_p / omega_p / M_tb; a time base for tables and .mat files); 3 it does not
(the map is still printed or written, the reason on stderr); 2 bad input (a file that
is not a readable log, logs that need different maps).
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "map", help="draft a signal map for a foreign log from its names",
        description="Draft a signal map (docs/signal-maps.md) from the names of a log's "
                    "columns, variables, channels or topics.", epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="+", metavar="LOG",
                   help="log files (MCAP, CSV, Parquet, MAT, MF4) of one layout")
    p.add_argument("-o", "--output", metavar="MAP.toml",
                   help="write the map here (default: print it on stdout)")
    p.add_argument("--json", action="store_true",
                   help="print the draft (map, reasons, unmatched, missing) as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from sysid.cli._common import check_output_file, print_json
    from sysid.io.map_draft import draft_signal_map

    for log in args.logs:
        if not Path(log).is_file():
            raise FileNotFoundError(f"{log}: no such file")
    target = None
    if args.output:
        target = check_output_file(args.output, "-o")
        if any(os.path.exists(target) and os.path.samefile(target, log) for log in args.logs):
            raise ParameterError(f"-o {target}: is one of the logs; the input is never "
                                 f"overwritten, give another file name")
    draft = draft_signal_map(args.logs)
    text = draft.to_toml()
    if target is not None:
        from sysid.io.atomic import write_text

        write_text(target, text)
    if args.json:
        print_json({**draft.summary(), "written": str(target) if target else None})
    elif target is None:
        sys.stdout.write(text)
    else:
        found = ", ".join(g.signal for g in draft.guesses) or "no signal"
        sys.stdout.write(f"wrote {target}: {found}\n")
    for line in draft.reviews:
        sys.stderr.write(f"sysid map: check {line}\n")
    if not draft.fit_ready:
        sys.stderr.write(f"sysid map: the map is not enough for a fit: "
                         f"{'; '.join(draft.problems)}\n")
        return EXIT_INCOMPLETE
    return 0
