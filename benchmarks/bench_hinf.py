"""Benchmark: our LMI H∞ engine against dkpy ``HinfSynLmi`` on the same plants.

Engines (all continuous, full order, u = K ν):

* ``lmi``: ``hinfsyn(P, nmeas, ncon, method="lmi", region=...)`` (Clarabel called directly,
  faer on one thread);
* ``dkpy``: ``dkpy.HinfSynLmi().synthesize(P, nmeas, ncon)`` with its default settings
  (cvxpy + Clarabel, tolerances 1e-9, LMI strictness 1e-8), no pole region;
* ``riccati``: ``hinfsyn(..., method="riccati")`` (SLICOT γ bisection, each candidate
  verified), the reference.

γ* is the smallest verified norm of the three, normally Riccati's; the tables show each
engine's excess over it (and so also where the Riccati bisection is beaten).

Plants (:mod:`hinf_plants`): *textbook* — Skogestad & Postlethwaite Ex. 2.11 and
Ex. 3.8a–c, Scherer, Gahinet & Chilali (1997) Ex. 7; *random* — seeded regular plants of
2–15 states; *paper* — the regularized eq. (16) of EPAS and FFb, without region and with
``Disc(1e-3)`` (our engines only: dkpy has no pole region).

For every (plant, engine): the wall time (the fastest of ``--children`` forked children,
each its best of ``--repeat``; no further repeats or children after a run over 10 s; for
ours it includes ``hinfsyn``'s own verification, for dkpy the ``P.lft(K)`` it returns),
and γ recomputed here, independently of what the engine
claims, as ‖F_l(P, K)‖∞ of the returned controller on the synthesis plant P (SLICOT
ab13dd via ``closed_loop_check``). A loop that is not stable is reported "destab.", a
pole outside the requested disc "outside", any exception (or dkpy returning no
controller) "fail" with its type and first line in the notes below the table, an engine
still running after ``--timeout`` seconds on one plant "timeout" (each engine runs in a
forked child, after an untimed warm-up of all three in the parent). A benchmark reports
every failure; it does not stop. Warnings raised inside an engine are listed per group.

Per group, the summary gives how many plants each engine solved (verified, stable), the
worst and median excess over γ*, and the time ratio dkpy/lmi over the plants both solved
with γ lmi ≤ γ dkpy·(1 + 1e-3) — the issue's target is ≥ 2× there. ``--json`` writes
the machine info, the summaries and every row.

Sign convention: dkpy's controller is u = K y (positive feedback, its closed loop is
python-control ``P.lft(K)``), the same as ours, SLICOT and python-control ``hinfsyn``;
its K is used as returned. Checked on SGC97 Ex. 7, where K as returned gives a stable
loop with exactly the norm dkpy reports (9.50809) and −K an unstable one (every run
prints this check again), and on every random plant dkpy solves (recomputed γ equal to
dkpy's to < 1e-5). On S&P Ex. 2.11, the case first chosen for the check, dkpy's default
Clarabel solve ends ``optimal_inaccurate`` and it returns no controller.

    python benchmarks/bench_hinf.py            # all groups (about 5 min on 2 cores)
    python benchmarks/bench_hinf.py --quick    # textbook + paper only
    python benchmarks/bench_hinf.py --no-paper # textbook + random only
    python benchmarks/bench_hinf.py --json out.json
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import statistics
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

ENGINES = ("lmi", "dkpy", "riccati")
SAME_GAMMA_RTOL = 1e-3  # "equal or lower γ": ours ≤ dkpy·(1 + SAME_GAMMA_RTOL)
SPEEDUP_TARGET = 2.0
REPEAT_CAP_S = 10.0  # no further repeats after a run this long


@dataclass(frozen=True)
class Outcome:
    """One engine on one plant."""

    engine: str
    status: str  # "ok", "destab.", "outside", "fail", "timeout", "n/a"
    time_s: float | None = None  # best of the repeats
    runs: int = 0
    gamma: float | None = None  # recomputed ‖F_l(P, K)‖∞, only for "ok"
    gamma_claimed: float | None = None  # what the engine reports
    max_real_pole: float | None = None
    error: str | None = None
    warnings: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass(frozen=True)
class Row:
    group: str
    plant: str
    n_states: int
    nmeas: int
    ncon: int
    disc_h: float | None
    outcomes: dict[str, Outcome]

    def gamma(self, engine: str) -> float | None:
        o = self.outcomes[engine]
        return o.gamma if o.ok else None

    @property
    def gamma_star(self) -> float | None:
        """γ*: the smallest verified norm of the three engines (normally Riccati's)."""
        verified = [g for g in map(self.gamma, ENGINES) if g is not None]
        return min(verified) if verified else None

    def excess(self, engine: str) -> float | None:
        """γ(engine)/γ* − 1, if the engine's controller is verified."""
        g = self.gamma(engine)
        return None if g is None else g / self.gamma_star - 1.0

    def speed_ratio(self) -> float | None:
        """time dkpy / time ours, if both solved and ours is at equal or lower γ."""
        g, gd = self.gamma("lmi"), self.gamma("dkpy")
        if g is None or gd is None or g > gd * (1 + SAME_GAMMA_RTOL):
            return None
        return self.outcomes["dkpy"].time_s / self.outcomes["lmi"].time_s

    def summary(self) -> dict[str, Any]:
        out = {k: v for k, v in asdict(self).items() if k != "outcomes"}
        out["engines"] = {name: {k: v for k, v in asdict(o).items() if k != "engine"}
                          for name, o in self.outcomes.items()}
        out["gamma_star"] = self.gamma_star
        for e in ENGINES:
            out[f"{e}_excess"] = self.excess(e)
        out["time_ratio_dkpy_over_lmi"] = self.speed_ratio()
        return out


class NoControllerError(RuntimeError):
    """dkpy returned ``K = None`` (its cvxpy problem did not end ``optimal``)."""


# ---------------------------------------------------------------------------------------------
# engines: each returns (K, γ claimed)
# ---------------------------------------------------------------------------------------------
def _ours(method: str) -> Callable:
    def run(case):
        from sysid.controllers.hinf import hinfsyn

        r = hinfsyn(case.P, case.nmeas, case.ncon, method=method, region=case.region)
        return r.controller, r.gamma_design

    return run


def _dkpy(case):
    import dkpy

    K, _, gamma, info = dkpy.HinfSynLmi().synthesize(case.P, case.nmeas, case.ncon)
    if K is None:
        raise NoControllerError(f"no controller (cvxpy status not 'optimal'; objective "
                                f"{info.get('result')!r})")
    return K, gamma


RUNNERS = {"lmi": _ours("lmi"), "dkpy": _dkpy, "riccati": _ours("riccati")}


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0][:110] if text else ''}"


def run_engine(engine: str, case, repeat: int, timeout_s: float, children: int = 1
               ) -> Outcome:
    """The fastest of up to ``children`` forked children, each running :func:`measure`
    and killed after ``timeout_s`` (0: once, in this process, no limit): an engine stuck
    in its solver costs the run ``timeout_s``, no more.

    A child's best of ``repeat`` still varies from child to child (a fresh process's
    caches, thread pools and page faults: 21-36 ms between children for one 21 ms plant,
    for either engine), so the minimum is taken over children as over repeats. A failure
    ends the children: in the first child it is the engine's answer and is returned; in a
    later one, after a success (a child that hung or died: a fork hazard of the harness,
    the same problem having solved), the fastest success is kept. A run over
    :data:`REPEAT_CAP_S` ends them too.
    """
    if engine == "dkpy" and case.region is not None:
        return Outcome(engine, "n/a", error="dkpy has no pole region")
    if not timeout_s:
        return measure(engine, case, repeat)
    best = None
    for _ in range(max(1, children)):
        outcome = _in_child(engine, case, repeat, timeout_s)
        if not outcome.ok:
            return outcome if best is None else best
        runs = outcome.runs + (best.runs if best is not None else 0)
        if best is None or outcome.time_s < best.time_s:
            best = outcome
        best = replace(best, runs=runs)
        if outcome.time_s > REPEAT_CAP_S:
            break
    return best


def _in_child(engine: str, case, repeat: int, timeout_s: float) -> Outcome:
    ctx = multiprocessing.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_measure_into, args=(send, engine, case, repeat), daemon=True)
    child.start()
    send.close()
    try:
        if recv.poll(timeout_s):
            outcome = recv.recv()
        else:
            outcome = Outcome(engine, "timeout", time_s=timeout_s,
                              error=f"no result within {timeout_s:g} s (child killed)")
    except EOFError:
        child.join()
        outcome = Outcome(engine, "fail", error=f"child died (exit code {child.exitcode})")
    finally:
        if child.is_alive():
            child.kill()
        child.join()
        recv.close()
    return outcome


def _measure_into(send, engine: str, case, repeat: int) -> None:
    send.send(measure(engine, case, repeat))
    send.close()


def measure(engine: str, case, repeat: int) -> Outcome:
    """Best-of-``repeat`` wall time (fewer runs once one takes over :data:`REPEAT_CAP_S`)
    and the independently recomputed γ, or the failure."""
    from sysid.controllers.lft import closed_loop_check

    times, result, caught = [], None, set()
    for _ in range(repeat):
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            t0 = time.perf_counter()
            try:
                result = RUNNERS[engine](case)
            except Exception as exc:  # noqa: BLE001 - a benchmark reports every failure
                return Outcome(engine, "fail", time_s=time.perf_counter() - t0, runs=1,
                               error=_first_line(exc))
            times.append(time.perf_counter() - t0)
        caught |= {f"{w.category.__name__}: {str(w.message).splitlines()[0][:80]}"
                   for w in seen}
        if times[-1] > REPEAT_CAP_S:
            break
    K, claimed = result
    done = {"engine": engine, "time_s": min(times), "runs": len(times),
            "gamma_claimed": float(claimed), "warnings": tuple(sorted(caught))}
    try:
        g, margin, poles = closed_loop_check(case.P, K, case.nmeas, case.ncon)
    except Exception as exc:  # noqa: BLE001
        return Outcome(status="fail", error=f"check: {_first_line(exc)}", **done)
    if not margin < 0:
        return Outcome(status="destab.", max_real_pole=margin, **done)
    if case.region is not None and not np.all(case.region.contains(poles, tol=1e-9)):
        worst = float(np.max(case.region.distance(poles)))
        return Outcome(status="outside", max_real_pole=margin,
                       error=f"pole outside the disc by {worst:.3g}", **done)
    return Outcome(status="ok", gamma=g, max_real_pole=margin, **done)


def run_case(case, repeat: int, timeout_s: float, children: int = 1) -> Row:
    outcomes = {e: run_engine(e, case, repeat, timeout_s, children) for e in ENGINES}
    return Row(case.group, case.name, int(case.P.nstates), case.nmeas, case.ncon,
               None if case.region is None else case.region.h, outcomes)


# ---------------------------------------------------------------------------------------------
# output
# ---------------------------------------------------------------------------------------------
def machine_info() -> dict[str, Any]:
    import importlib.metadata as md

    cpu = next((line.split(":", 1)[1].strip() for line in _read("/proc/cpuinfo")
                if line.startswith("model name")), platform.processor() or "?")
    versions = {}
    for pkg in ("numpy", "scipy", "cvxpy", "clarabel", "control", "slycot", "dkpy"):
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            versions[pkg] = None
    return {"cpu": cpu, "logical_cpus": os.cpu_count(), "load_average": os.getloadavg(),
            "python": platform.python_version(), "versions": versions, "blas": blas_info()}


def _read(path: str) -> list[str]:
    try:
        with open(path) as fh:
            return fh.read().splitlines()
    except OSError:
        return []


def blas_info() -> list[dict[str, Any]]:
    """BLAS libraries loaded by numpy/scipy: threadpoolctl if installed, else OpenBLAS's own
    ``get_corename``/``get_config`` on the libraries mapped into this process."""
    import scipy.linalg  # noqa: F401 - load scipy's BLAS too

    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        pass
    else:
        return [{k: d.get(k) for k in ("internal_api", "version", "architecture",
                                       "num_threads", "filepath")}
                for d in threadpool_info() if d.get("user_api") == "blas"]
    import ctypes

    out = []
    paths = sorted({line.split()[-1] for line in _read("/proc/self/maps")
                    if "openblas" in line.lower() and line.split()[-1].startswith("/")})
    for path in paths:
        lib, info = ctypes.CDLL(path), {"filepath": path, "source": "ctypes"}
        for key, stem, restype in (("architecture", "get_corename", ctypes.c_char_p),
                                   ("version", "get_config", ctypes.c_char_p),
                                   ("num_threads", "get_num_threads", ctypes.c_int)):
            for prefix, suffix in (("", ""), ("scipy_", "64_"), ("scipy_", "")):
                fn = getattr(lib, f"{prefix}openblas_{stem}{suffix}", None)
                if fn is not None:
                    fn.restype = restype
                    value = fn()
                    info[key] = value.decode() if isinstance(value, bytes) else value
                    break
        out.append(info)
    return out


def _fmt_gamma(o: Outcome) -> str:
    return f"{o.gamma:.5g}" if o.ok else o.status


def _fmt_pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.2f}"


def _fmt_time(o: Outcome) -> str:
    return "-" if o.time_s is None else f"{o.time_s:.3f}"


COLUMNS = (("plant", 16), ("n", 3), ("γ lmi", 9), ("γ dkpy", 9), ("γ ric", 9), ("γ*", 9),
           ("lmi +%", 7), ("dkpy +%", 7), ("ric +%", 7), ("t lmi", 7), ("t dkpy", 7),
           ("t ric", 7), ("dkpy/lmi", 8))
LEGEND = ("γ: ‖F_l(P, K)‖∞ recomputed for the returned K; γ* the smallest of the three; "
          "+%: γ/γ* − 1; t: wall time [s]")


def print_table(title: str, rows: list[Row]) -> None:
    print(f"\n== {title} ==\n{LEGEND}")
    print(" ".join(f"{h:<{w}}" if i == 0 else f"{h:>{w}}"
                   for i, (h, w) in enumerate(COLUMNS)))
    notes = []
    for r in rows:
        o = r.outcomes
        ratio = "-"
        if o["lmi"].ok and o["dkpy"].ok:
            # '*': γ lmi above γ dkpy·(1 + SAME_GAMMA_RTOL), not counted in the summary
            ratio = (f"{o['dkpy'].time_s / o['lmi'].time_s:.2f}x"
                     + ("" if r.speed_ratio() is not None else "*"))
        star = "-" if r.gamma_star is None else f"{r.gamma_star:.5g}"
        cells = (r.plant, str(r.n_states), _fmt_gamma(o["lmi"]), _fmt_gamma(o["dkpy"]),
                 _fmt_gamma(o["riccati"]), star, _fmt_pct(r.excess("lmi")),
                 _fmt_pct(r.excess("dkpy")), _fmt_pct(r.excess("riccati")),
                 _fmt_time(o["lmi"]), _fmt_time(o["dkpy"]),
                 _fmt_time(o["riccati"]), ratio)
        print(" ".join(f"{c:<{w}}" if i == 0 else f"{c:>{w}}"
                       for i, (c, (_, w)) in enumerate(zip(cells, COLUMNS, strict=True))))
        for e in ENGINES:
            oe = o[e]
            if oe.status in ("fail", "outside", "timeout"):
                notes.append(f"  {r.plant} / {e}: {oe.error}")
            elif oe.status == "destab.":
                notes.append(f"  {r.plant} / {e}: closed loop unstable (max Re "
                             f"{oe.max_real_pole:.3g}; engine claimed γ {oe.gamma_claimed:.5g})")
    warned: dict[str, list[str]] = {}
    for r in rows:
        for e in ENGINES:
            for w in r.outcomes[e].warnings:
                warned.setdefault(w, []).append(f"{r.plant}/{e}")
    if any(r.outcomes["lmi"].ok and r.outcomes["dkpy"].ok and r.speed_ratio() is None
           for r in rows):
        print(f"  * γ lmi > γ dkpy·(1 + {SAME_GAMMA_RTOL:g}): ratio not counted below")
    if notes:
        print("notes:")
        print("\n".join(notes))
    for w, where in warned.items():
        print(f"warned ({len(where)}): {w}\n  on {', '.join(where)}")
    print(summary_line(rows))


def group_summary(rows: list[Row]) -> dict[str, Any]:
    solved = {e: sum(r.outcomes[e].ok for r in rows) for e in ENGINES}
    attempted = {e: sum(r.outcomes[e].status != "n/a" for r in rows) for e in ENGINES}
    out: dict[str, Any] = {"plants": len(rows), "solved": solved, "attempted": attempted}
    for e in ENGINES:
        ex = [x for x in (r.excess(e) for r in rows) if x is not None]
        out[f"{e}_excess_worst"] = max(ex) if ex else None
        out[f"{e}_excess_median"] = statistics.median(ex) if ex else None
        out[f"{e}_above_gamma_star"] = sum(x > SAME_GAMMA_RTOL for x in ex)
    ratios = [x for x in (r.speed_ratio() for r in rows) if x is not None]
    dk_solved = sum(r.outcomes["dkpy"].ok for r in rows)
    out["speed_compared"] = len(ratios)
    out["dkpy_solved_lmi_higher_or_unsolved"] = dk_solved - len(ratios)
    out["speed_ratio_median"] = statistics.median(ratios) if ratios else None
    out["speed_ratio_min"] = min(ratios) if ratios else None
    out["speed_ratio_geomean"] = (float(np.exp(np.mean(np.log(ratios)))) if ratios
                                  else None)
    out["speedup_target_met"] = sum(x >= SPEEDUP_TARGET for x in ratios)
    return out


def summary_line(rows: list[Row]) -> str:
    s = group_summary(rows)

    def pct(x):
        return "-" if x is None else f"{100 * x:+.2f}%"

    solved = ", ".join(f"{e} {s['solved'][e]}/{s['attempted'][e]}" for e in ENGINES)
    lines = [f"solved (verified, stable): {solved}"]
    for e in ENGINES:
        if s["solved"][e]:
            lines.append(f"{e} over γ*: worst {pct(s[f'{e}_excess_worst'])}, median "
                         f"{pct(s[f'{e}_excess_median'])}, above by > "
                         f"{100 * SAME_GAMMA_RTOL:g}% on {s[f'{e}_above_gamma_star']}/"
                         f"{s['solved'][e]}")
    if s["speed_compared"]:
        lines.append(
            f"time dkpy/lmi where both solved and γ lmi ≤ γ dkpy·(1+{SAME_GAMMA_RTOL:g}) "
            f"({s['speed_compared']} plants): median {s['speed_ratio_median']:.2f}x, "
            f"geomean {s['speed_ratio_geomean']:.2f}x, min {s['speed_ratio_min']:.2f}x; "
            f"≥ {SPEEDUP_TARGET:g}x on {s['speedup_target_met']}/{s['speed_compared']}")
    else:
        lines.append("time dkpy/lmi: no plant where both solved with γ lmi ≤ γ dkpy")
    if s["dkpy_solved_lmi_higher_or_unsolved"]:
        lines.append(f"dkpy solved {s['dkpy_solved_lmi_higher_or_unsolved']} plant(s) where "
                     f"lmi failed or ended at a higher γ")
    return "summary: " + "\n         ".join(lines)


def warm_up(case) -> None:
    """Import every engine and run each once, untimed, in this process: the forked children
    inherit loaded modules and warmed caches instead of paying for them in their first
    timed run."""
    import cvxpy  # noqa: F401

    for engine in ENGINES:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                RUNNERS[engine](case)
            except Exception:  # noqa: BLE001 - the timed runs report it
                pass


def dkpy_sign_check(case) -> str:
    """Which sign of dkpy's K closes a stable loop with the norm dkpy reports (u = ±K ν)."""
    from sysid.controllers.lft import closed_loop_check

    try:
        K, gamma = _dkpy(case)
    except Exception as exc:  # noqa: BLE001
        return f"dkpy sign check on {case.name}: {_first_line(exc)}"
    parts = []
    for sign, label in ((1.0, "K"), (-1.0, "-K")):
        g, margin, _ = closed_loop_check(case.P, sign * K, case.nmeas, case.ncon)
        parts.append(f"u = {label} ν: " + (f"stable, γ {g:.6g}" if margin < 0
                                          else f"unstable (max Re {margin:.3g})"))
    return f"dkpy sign check on {case.name} (dkpy reports γ {gamma:.6g}): " + "; ".join(parts)


# ---------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    import hinf_plants

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="textbook and paper plants only")
    ap.add_argument("--no-paper", action="store_true",
                    help="leave out the paper plants (minutes each for the LMI engine)")
    ap.add_argument("--random", type=int, default=30, metavar="N",
                    help="number of random plants (default 30)")
    ap.add_argument("--seed", type=int, default=20240, help="seed of the random plants")
    ap.add_argument("--repeat", type=int, default=None, metavar="N",
                    help="best of N runs (default 1 for the random plants, 3 otherwise)")
    ap.add_argument("--children", type=int, default=3, metavar="N",
                    help="fastest of N forked children per engine and plant, each its best "
                         "of --repeat (default 3; 1 for a run over 10 s)")
    ap.add_argument("--timeout", type=float, default=60.0, metavar="S",
                    help="kill an engine's runs on one plant after S seconds (default 60; "
                         "0: no limit, in-process)")
    ap.add_argument("--json", metavar="PATH", help="write machine info and all rows as JSON")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", module="control")

    info = machine_info()
    load = ", ".join(f"{x:.2f}" for x in info["load_average"])
    print(f"cpu: {info['cpu']} ({info['logical_cpus']} logical, load average {load}), "
          f"python {info['python']}")
    print("versions: " + ", ".join(f"{k} {v}" for k, v in info["versions"].items()))
    for b in info["blas"]:
        print(f"blas: {b.get('internal_api', 'openblas')} {b.get('version') or ''}, "
              f"architecture {b.get('architecture')}, {b.get('num_threads', '?')} threads "
              f"({b.get('filepath')})")
    if info["versions"]["dkpy"] is None:
        print("dkpy is not installed (pip install 'dkpy>=0.1.9'): its column reports fail")

    t_start = time.perf_counter()
    warm_up(hinf_plants.textbook_cases()[-1])
    print(dkpy_sign_check(hinf_plants.textbook_cases()[-1]))
    groups = [("textbook", hinf_plants.textbook_cases(), args.repeat or 3)]
    if not args.quick:
        t0 = time.perf_counter()
        cases, rejected = hinf_plants.random_cases(args.random, seed=args.seed)
        print(f"\nrandom plants: {len(cases)} drawn (seed {args.seed}), {rejected} draw(s) "
              f"rejected, {time.perf_counter() - t0:.1f} s")
        groups.append(("random", cases, args.repeat or 1))
    if not args.no_paper:
        groups.append(("paper", hinf_plants.paper_cases(), args.repeat or 3))

    all_rows, summaries = [], {}
    for title, cases, repeat in groups:
        rows = [run_case(c, repeat, args.timeout, args.children) for c in cases]
        print_table(f"{title} (best of {repeat} in each of {args.children} children, 1 after "
                    f"a run over {REPEAT_CAP_S:g} s; "
                    f"timeout {args.timeout:g} s)", rows)
        all_rows += rows
        summaries[title] = group_summary(rows)
        sys.stdout.flush()
    print(f"\ntotal {time.perf_counter() - t_start:.0f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"machine": info, "summary": summaries,
                       "rows": [r.summary() for r in all_rows]}, fh, indent=1, default=str)
        print(f"rows written to {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
