"""The pipeline on the foreign rig's logs: the acceptance figures, with few seeds.

Noise-free logs of every experiment kind recover every parameter within 1 % (a bias
that survives without noise is an estimator or controller-model error, not
statistics); noisy logs give fits whose ±1.96 SE intervals hold the truth. The full
study (24 seeds per kind) is ``benchmarks/foreign_study.py``.
"""

import numpy as np
import pytest

from benchmarks.foreign_study import PARAMETERS, run_study

KINDS = ("sweep_stopped", "multisine", "stepped", "ffb_indirect")


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_noise_free_logs_recover_every_parameter_within_1_percent(kind):
    df = run_study(kind, [0], noise_scale=0.0)
    df = df[df["parameter"].isin(PARAMETERS)].set_index("parameter")
    assert not df["raised"].any(), df["error"].iloc[0]
    worst = df["rel_error"].abs()
    assert worst.max() < 0.01, worst.to_dict()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ("sweep_stopped", "ffb_indirect"))
def test_noisy_logs_are_ok_and_their_intervals_hold_the_truth(kind):
    """Two seeds: every fit ok, at least 10 of the 12 intervals hold the truth (at a 95 %
    coverage, fewer than 10 of 12 has a probability of 2 %)."""
    df = run_study(kind, [0, 1], noise_scale=1.0)
    df = df[df["parameter"].isin(PARAMETERS)]
    assert not df["raised"].any(), df["error"].iloc[0]
    assert df.groupby("seed")["ok"].first().all(), set(df["reasons"])
    z = df["z"].to_numpy(dtype=float)
    assert np.count_nonzero(np.abs(z) <= 1.96) >= 10, z
