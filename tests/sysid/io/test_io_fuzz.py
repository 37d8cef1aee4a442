"""The readers' fuzz campaign (benchmarks/fuzz_readers.py) at a smaller count.

Byte flips, truncations and length-field edits of the shipped MCAP logs, small copies of
them, and MAT v5 / v7.3, CSV and Parquet logs: every mutant either loads or raises a typed
one-line error, none hangs, and no batch child grows past 768 MB.
"""

from __future__ import annotations

import pytest

from benchmarks.fuzz_readers import FAILURES, run_campaign


@pytest.mark.slow
def test_fuzzed_logs_raise_only_typed_one_line_errors():
    res = run_campaign(total=1000, batch=250, seed=7, hang_s=10.0)
    assert res.mutants >= 1000
    assert res.n_failures == 0, res.failures[:10]
    assert all(res.outcomes[k] == 0 for k in FAILURES)
    assert res.outcomes["ok"] > 50 and res.outcomes["typed"] > 50  # both paths exercised
    assert res.peak_rss_bytes < 768 * 2**20
    assert res.slowest_s < 10.0
