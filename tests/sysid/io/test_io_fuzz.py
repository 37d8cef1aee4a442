"""The readers' fuzz campaign (benchmarks/fuzz_readers.py) at a smaller count.

Byte flips, truncations and length-field edits of the shipped MCAP logs, small copies of
them, and MAT v5 / v7.3, CSV and Parquet logs: every mutant either loads or raises a typed
one-line error, none hangs, and no batch child grows past 768 MB.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.fuzz_readers import FAILURES

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.slow
def test_fuzzed_logs_raise_only_typed_one_line_errors():
    # in a fresh interpreter: the batch children are forked from the process that runs the
    # campaign, and a test worker's own memory (hundreds of MB after other tests) would be
    # counted in every child's RSS
    code = ("import json; from benchmarks.fuzz_readers import run_campaign; "
            "r = run_campaign(total=1000, batch=250, seed=7, hang_s=10.0); "
            "print(json.dumps({**r.summary(), 'n_failures': r.n_failures, "
            "'peak_rss_bytes': r.peak_rss_bytes, 'slowest_s': r.slowest_s}))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    res = json.loads(done.stdout.strip().splitlines()[-1])
    assert res["mutants"] >= 1000
    assert res["n_failures"] == 0, res["failures"][:10]
    assert all(res["outcomes"].get(k, 0) == 0 for k in FAILURES)
    assert res["outcomes"]["ok"] > 50 and res["outcomes"]["typed"] > 50  # both paths
    assert res["peak_rss_bytes"] < 768 * 2**20
    assert res["slowest_s"] < 10.0
