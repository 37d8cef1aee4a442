"""Coverage of the fit's error bars on logs of a foreign rig (``tests.foreign.simulator``).

Per kind and seed, the rig's log is written as a user's CSV with its signal map (and, in
closed loop, the gains file) into a temporary directory and read back through the public
pipeline exactly as a user would: ``sysid.load(csv, signals=map)`` ->
``sysid.estimate(rec, system=..., i_mot=..., controller=...)`` -> ``sysid.fit(data)``
(``--via cli``: ``sysid fit CSV --signals MAP --system S --i-mot X [--gains FILE] --json``
run in-process). Per free parameter z = (estimate − truth)/stderr. Printed per kind: the
fraction of fits that passed their checks, the coverage of ±1.96 SE per parameter and
pooled, rms z, mean z, the largest relative error, and the χ² lack-of-fit test over the
seeds (mean and sd of its standardized statistic, the rate it failed against its level:
the columns ``chi2_z``, ``chi2_failed``, ``chi2_stat``, ``chi2_mean``, ``chi2_sd`` of the
table, NaN where the fit has no noise model to test against, and with ``--via cli`` unless
the command's JSON carries ``diagnostics.lack_of_fit``); then a noise-free run of the
same seeds (largest relative error per parameter: what the method leaves when there is no
noise).

    python benchmarks/foreign_study.py --seeds 24 --noise 1.0 --workers 2    # every kind
    python benchmarks/foreign_study.py --kinds sweep_stopped,ffb_indirect --seeds 8 --via cli
    python benchmarks/foreign_study.py --seeds 4 --noise-free-seeds 2
    python benchmarks/foreign_study.py --seeds 24 --weighting ml --noise-free-seeds 4

:func:`run_study` returns the per-seed, per-parameter table (a DataFrame) for tests.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import sys
import tempfile
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.stats

# Run as ``python benchmarks/foreign_study.py`` the repository root is not on sys.path.
_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

from tests.foreign.simulator import KINDS, simulate, write_log  # noqa: E402

PARAMETERS = ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")
#: Per seed, the fit's χ² lack-of-fit test (``FitResult.diagnostics.lack_of_fit``).
CHI2_COLUMNS = ("chi2_z", "chi2_failed", "chi2_stat", "chi2_mean", "chi2_sd")
#: The costs the study can fit with (``sysid fit --weighting``).
WEIGHTINGS = ("nrmse", "ml")


def _flags(log, files, band=None, weighting="nrmse") -> list[str]:
    """The ``sysid fit`` flags a user needs for this log (no metadata in a CSV)."""
    flags = ["--signals", str(files.signals), "--system", log.system,
             "--i-mot", repr(log.truth.i_mot), "--weighting", weighting]
    if files.gains is not None:
        flags += ["--gains", str(files.gains)]
    if band is not None:
        flags += ["--band", f"{band[0]:g},{band[1]:g}"]
    return flags


def _fit_api(log, files, band=None, weighting="nrmse") -> tuple:
    import sysid

    rec = sysid.load(files.csv, signals=str(files.signals))
    controller = None
    if files.gains is not None:
        controller = sysid.controllers.from_spec(tomllib.loads(files.gains.read_text()))
    data = sysid.estimate(rec, system=log.system, i_mot=log.truth.i_mot,
                          controller=controller, closed_loop=controller is not None, band=band)
    r = sysid.fit(data, weighting=None if weighting == "nrmse" else weighting)
    est = {n: (float(r.values[n]), float(r.stderr[n]) if r.stderr.get(n) is not None
               else math.nan) for n in (*PARAMETERS, "c_p") if n in r.values}
    return est, bool(r.ok), "; ".join(r.reasons), _chi2(r.diagnostics.lack_of_fit)


def _chi2(lof) -> dict:
    """The χ² lack-of-fit test's columns: z = (T − mean)/sd, failed, T, mean, sd (NaN: none)."""
    if lof is None:
        return dict.fromkeys(CHI2_COLUMNS, math.nan)
    return {"chi2_z": float(lof.z), "chi2_failed": float(not lof.passed),
            "chi2_stat": float(lof.statistic), "chi2_mean": float(lof.expected),
            "chi2_sd": float(lof.std)}


def _fit_cli(log, files, out_dir: Path, band=None, weighting="nrmse") -> tuple:
    from sysid.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        rc = main(["fit", str(files.csv), *_flags(log, files, band, weighting),
                   "-o", str(out_dir), "--json"])
    if rc:
        raise RuntimeError(f"sysid fit exited with {rc}")
    d = json.loads(buf.getvalue())
    p = {**d["parameters"], **({"c_p": d["c_p"]} if "c_p" in d else {})}
    est = {n: (float(p[n]["value"]), float(p[n]["stderr"]) if p[n].get("stderr") is not None
               else math.nan) for n in (*PARAMETERS, "c_p") if n in p}
    # the command's JSON carries no χ² test: its columns stay NaN
    return est, bool(d["ok"]), "; ".join(d["reasons"]), _chi2(None)


def trial(kind: str, seed: int, noise_scale: float, via: str = "api", band=None,
          weighting: str = "nrmse") -> list[dict]:
    """One seed of one kind: a row per parameter (a failed fit: rows with its message).

    ``weighting``: the fit's cost, "nrmse" (the paper's summed NRMSE, the default) or
    "ml" (weighted by the inverse of the estimator's noise covariance; ``--weighting``).

    The rig has no rack (M_d = 0): where the model fits a rack stiffness c_p, it gets a
    row too, truth 0 (its relative error undefined).
    """
    from threadpoolctl import threadpool_limits

    t0 = time.process_time()
    log = simulate(kind, seed, noise_scale)
    base = {"kind": kind, "seed": seed, "noise_scale": noise_scale, "weighting": weighting,
            "redraws": log.redraws}
    truth = log.truth.parameters()
    with tempfile.TemporaryDirectory() as d, threadpool_limits(1):
        files = write_log(log, d)
        try:
            est, ok, reasons, chi2 = (
                _fit_api(log, files, band, weighting) if via == "api"
                else _fit_cli(log, files, Path(d) / "out", band, weighting))
            error = ""
        except Exception as exc:  # a fit that raises is a row of the table, not the end
            est, ok, reasons, error = {}, False, "", f"{type(exc).__name__}: {exc}"
            chi2 = dict.fromkeys(CHI2_COLUMNS, math.nan)
    rows = []
    truth["c_p"] = 0.0
    for n in (*PARAMETERS, *(["c_p"] if "c_p" in est else [])):
        value, se = est.get(n, (math.nan, math.nan))
        rows.append({**base, "parameter": n, "truth": truth[n], "estimate": value,
                     "stderr": se, "z": (value - truth[n]) / se if se else math.nan,
                     "rel_error": value / truth[n] - 1.0 if truth[n] else math.nan,
                     "raised": bool(error),
                     "ok": ok, "reasons": reasons, "error": error, **chi2,
                     "cpu_s": time.process_time() - t0})
    return rows


def _trial_args(args: tuple) -> list[dict]:
    return trial(*args)


def run_study(kind: str, seeds, noise_scale: float = 1.0, *, first_seed: int = 0,
              workers: int = 1, via: str = "api", band: tuple[float, float] | None = None,
              weighting: str = "nrmse") -> pd.DataFrame:
    """Per seed and parameter: truth, estimate, stderr, z, relative error, ok, messages.

    ``weighting``: "nrmse" (default) or "ml", passed to the fit (``--weighting``).

    ``band``: the fit band in Hz (``sysid.estimate(band=)``, ``--band``); default the one the
    pipeline detects.

    ``seeds``: a count (seeds ``first_seed`` ...) or an iterable of seeds. ``workers`` > 1
    runs the seeds in processes (concurrent.futures: a study script of this repository;
    the project's Dask rule is for the product's batches, ``sysid batch``, not for this).
    """
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {tuple(KINDS)}, got {kind!r}")
    seed_list = list(range(first_seed, first_seed + seeds)) if isinstance(seeds, int) \
        else list(seeds)
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting: expected one of {WEIGHTINGS}, got {weighting!r}")
    jobs = [(kind, s, noise_scale, via, band, weighting) for s in seed_list]
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            rows = [r for rs in pool.map(_trial_args, jobs) for r in rs]
    else:
        rows = [r for job in jobs for r in _trial_args(job)]
    return pd.DataFrame(rows)


def summarize(df: pd.DataFrame) -> pd.DataFrame:
    """Per parameter and pooled: fits, coverage of ±1.96 SE, rms z, mean z, max |rel error|.

    Coverage and z are over the fits that returned a finite standard error; "all" pools
    the six Table I parameters (a fitted rack stiffness c_p has its own row).
    """
    out = {}
    table_i = df[df["parameter"].isin(PARAMETERS)]
    for name, g in [*df.groupby("parameter", sort=False), ("all", table_i)]:
        z = g["z"].to_numpy(dtype=float)
        z = z[np.isfinite(z)]
        out[name] = {
            "n": len(z),
            "cover95": float(np.mean(np.abs(z) <= 1.96)) if len(z) else math.nan,
            "rms_z": float(np.sqrt(np.mean(z**2))) if len(z) else math.nan,
            "mean_z": float(np.mean(z)) if len(z) else math.nan,
            "std_z": float(np.std(z, ddof=1)) if len(z) > 1 else math.nan,
            "max_rel": float(np.nanmax(np.abs(g["rel_error"]))) if g["rel_error"].notna().any()
            else math.nan,
        }
    return pd.DataFrame(out).T


def chi2_line(fits: pd.DataFrame) -> str:
    """The χ² test over the seeds (one row per seed): mean and sd of z, the rate it failed.

    For a model that holds, z is about standard normal and the test fails at its level
    (0.01); the binomial 95 % band of the count is printed beside it.
    """
    z = fits["chi2_z"].to_numpy(dtype=float)
    failed = fits["chi2_failed"].to_numpy(dtype=float)
    have = np.isfinite(z)
    if not have.any():
        return "  chi2: no lack-of-fit test (no noise model)"
    n, k = int(have.sum()), int(np.nansum(failed[have]))
    hi = int(scipy.stats.binom.ppf(0.975, n, 0.01))
    sd = float(np.std(z[have], ddof=1)) if n > 1 else math.nan
    return (f"  chi2: {n} tests, z mean {np.mean(z[have]):.3g} sd {sd:.3g}, "
            f"failed {k}/{n} ({k / n:.3f}; nominal 0.01, 95 % band 0..{hi})")


def _report(kind: str, df: pd.DataFrame, noise_scale: float, out) -> None:
    fits = df.drop_duplicates("seed")
    ok = float(fits["ok"].mean())
    raised = int(fits["raised"].sum())
    out.write(f"\n{kind}: noise x{noise_scale:g}, weighting {fits['weighting'].iloc[0]}, "
              f"{len(fits)} seeds, fits ok {ok:.2f}, "
              f"raised {raised}, FFb redraws {int(fits['redraws'].sum())}, "
              f"CPU {fits['cpu_s'].sum():.0f} s\n")
    if noise_scale == 0.0:
        rel = df.groupby("parameter", sort=False)["rel_error"].apply(
            lambda s: float(np.nanmax(np.abs(s))) if s.notna().any() else math.nan)
        out.write("  noise-free max |rel error|: "
                  + ", ".join(f"{n} {v:.2e}" for n, v in rel.items() if n != "c_p") + "\n")
        if "c_p" in rel.index:
            cp = df.loc[df["parameter"] == "c_p", "estimate"].abs().max()
            out.write(f"  fitted c_p (truth 0): max |c_p| {cp:.3g} N·m/rad\n")
    else:
        out.write(summarize(df).to_string(float_format=lambda v: f"{v:.3g}") + "\n")
        out.write(chi2_line(fits) + "\n")
    for msg in sorted(set(fits.loc[fits["raised"], "error"]))[:3]:
        out.write(f"  raised: {msg[:200]}\n")
    for msg in sorted(set(fits.loc[~fits["ok"] & ~fits["raised"], "reasons"]))[:3]:
        out.write(f"  not ok: {msg[:200]}\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--seeds", type=int, default=24)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--noise", type=float, default=1.0, help="noise_scale of the sensors")
    ap.add_argument("--noise-free-seeds", type=int, default=None,
                    help="seeds of the noise-free run per kind (default: --seeds; 0: none)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--via", choices=("api", "cli"), default="api")
    ap.add_argument("--band", metavar="F0,F1", help="fit band, Hz (default: detected)")
    ap.add_argument("--weighting", choices=WEIGHTINGS, default="nrmse",
                    help="the fit's cost: the summed NRMSE, or ml (inverse noise covariance)")
    ap.add_argument("--csv", help="write the per-seed table here")
    args = ap.parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    band = tuple(float(v) for v in args.band.split(",")) if args.band else None
    free_seeds = args.seeds if args.noise_free_seeds is None else args.noise_free_seeds
    print(f"{sys.version.split()[0]}, numpy {np.__version__}, {args.workers} workers, "
          f"via {args.via}")
    tables = []
    for kind in kinds:
        for scale, n in ((args.noise, args.seeds), (0.0, free_seeds)):
            if n <= 0 or (scale == 0.0 and args.noise == 0.0 and tables
                          and tables[-1]["kind"].iloc[0] == kind):
                continue
            df = run_study(kind, n, scale, first_seed=args.first_seed, workers=args.workers,
                           via=args.via, band=band, weighting=args.weighting)
            _report(kind, df, scale, sys.stdout)
            sys.stdout.flush()
            tables.append(df)
    if args.csv:
        pd.concat(tables).to_csv(args.csv, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
