"""A synthetic ``sysid batch`` table for the fleet tests: units drawn around nominal values
with planted out-of-limit rows, outliers, a failed fit and error rows.

The ``outlier`` column is computed here as a batch would, written out independently of
:mod:`sysid.fleet.limits` and :mod:`sysid.report.fleet`: per parameter over the fitted
rows (``ok`` True or False) of at least 5, a robust z-score 0.6745·(x − median)/MAD beyond
3.5 (Iglewicz and Hoaglin), MAD 0 passed over, rows that fail their limits not flagged.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

PARAMS = ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p", "i_mot")
NOMINAL = {"b_s": 0.14, "J_s": 0.034, "c_tb": 160.0, "k_tb": 0.23, "b_p": 0.30, "J_p": 0.166,
           "i_mot": 25.0}
#: Limits as the parsed TOML of a limits file.
LIMITS = {"system": "epas", "max_nrmse": 0.15,
          "limits": {"c_tb": {"nominal": 160.0, "rel_tol": 0.1},
                     "J_s": {"nominal": 0.034, "abs_tol": 0.004},
                     "b_p": {"nominal": 0.30, "rel_tol": 0.25}}}
LIMITS_TOML = """\
system = "epas"
max_nrmse = 0.15

[limits.c_tb]
nominal = 160.0
rel_tol = 0.1

[limits.J_s]
nominal = 0.034
abs_tol = 0.004

[limits.b_p]
nominal = 0.30
rel_tol = 0.25
"""
#: The batch's outlier rule: |0.6745·(x − median)/MAD| > 3.5 over >= 5 fitted rows.
Z_FACTOR, THRESHOLD, MIN_ROWS = 0.6745, 3.5, 5
#: Planted rows (by order).
C_TB_HIGH, J_S_HIGH, K_TB_OUTLIER, NRMSE_BAD, FIT_FAILED = 10, 25, 40, 33, 45
ERRORS = {5: ("LogFormatError", "unit_005.mcap: truncated chunk at byte 1024"),
          50: ("MissingSignalError", "no signal M_tb in the log; expected /torque:data")}


def fleet_table(n: int = 60, seed: int = 7, *, start_time: bool = True, system: str = "epas",
                with_pass: bool = False) -> pd.DataFrame:
    """``n`` rows in production order (shuffled in the frame, as a parallel batch may)."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        r = {"order": k, "file": f"logs/unit_{k:03d}.mcap", "hash": f"{k:08x}",
             "system": system, "ok": True, "error_type": None, "error": None,
             "duration_s": 1.5, "band_lo_hz": 0.2, "band_hi_hz": 20.0,
             "warnings": "", "reasons": "",
             "start_time": 1.7e9 + 3600.0 * k if start_time else np.nan}
        for p in PARAMS:
            fitted = p != "i_mot"  # i_mot is fixed: NaN
            r[p] = NOMINAL[p] * (1 + 0.02 * rng.standard_normal()) if fitted else np.nan
            r[f"{p}_se"] = abs(r[p]) * 0.01 if fitted else np.nan
        for ch in ("G23", "G33", "G43"):
            r[f"nrmse_{ch}"] = 0.05 + 0.01 * rng.random()
        r["cost"] = 1.0
        rows.append(r)
    if n <= max(ERRORS):
        raise ValueError(f"n: expected more than {max(ERRORS)} rows (the planted ones)")
    rows[C_TB_HIGH]["c_tb"] = 185.0
    rows[J_S_HIGH]["J_s"] = 0.040
    rows[K_TB_OUTLIER]["k_tb"] = 0.5
    rows[NRMSE_BAD]["nrmse_G33"] = 0.31
    # a failed fit ran: it has values (within the limits), its fit is not ok
    failed = rows[FIT_FAILED]
    failed.update({"ok": False, "warnings": "coherence below 0.5 over 40 % of the band; "
                   "cost not converged", "reasons": "coherence below 0.5 over 40 % of the "
                   "band"})
    for k, (etype, msg) in ERRORS.items():
        rows[k].update({"ok": None, "error_type": etype, "error": msg, "system": None,
                        "cost": np.nan, "duration_s": 0.1})
    for k in ERRORS:
        for p in PARAMS:
            rows[k][p] = rows[k][f"{p}_se"] = np.nan
        for ch in ("G23", "G33", "G43"):
            rows[k][f"nrmse_{ch}"] = np.nan
    t = pd.DataFrame(rows)
    fitted = t["ok"].map(lambda v: v is not None).to_numpy(bool)
    flagged = [[] for _ in range(n)]
    for p in PARAMS:
        x = t[p].to_numpy(float)
        xf = x[fitted & np.isfinite(x)]
        if xf.size < MIN_ROWS:
            continue
        med = np.median(xf)
        mad = np.median(np.abs(xf - med))
        if mad == 0:
            continue
        with np.errstate(invalid="ignore"):
            far = fitted & (np.abs(Z_FACTOR * (x - med) / mad) > THRESHOLD)
        for k in np.flatnonzero(far):
            flagged[k].append(p)
    if with_pass:
        lo_c, hi_c = 144.0, 176.0
        lo_j, hi_j = 0.030, 0.038
        passed, failing = [], []
        for k in range(n):
            r = t.iloc[k]
            if r["ok"] is None:
                passed.append(None)
                failing.append("")
                continue
            names = []
            if r["ok"] is False:
                names.append("ok")
            else:
                if not lo_c <= r["c_tb"] <= hi_c:
                    names.append("c_tb")
                if not lo_j <= r["J_s"] <= hi_j:
                    names.append("J_s")
                if r["nrmse_G33"] > 0.15:
                    names.append("nrmse")
            passed.append(not names)
            failing.append(",".join(names))
        t["pass"] = pd.Series(passed, dtype=object)
        t["failing"] = failing
        flagged = [[] if p is False else f for p, f in zip(passed, flagged, strict=True)]
    t["outlier"] = [bool(f) for f in flagged]
    t["outlier_params"] = [",".join(f) for f in flagged]
    return t.sample(frac=1.0, random_state=seed).reset_index(drop=True)
