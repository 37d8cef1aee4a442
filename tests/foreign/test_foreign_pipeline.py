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


#: The least relative standard error any parameter of the FFb closed loop gets at noise x1
#: (J_s, 0.29 % over 24 seeds): a noise-free log's floor lies well below it (a third).
_NOISE_FREE_FLOOR = 1e-3


@pytest.mark.slow
def test_noise_free_closed_loop_log_has_bars_of_its_error_and_is_ok():
    """Without noise the χ² test fails on the estimator's own approximation error (the local
    polynomial's at the band's low end, amplified by the indirect route, ~1e-5 of the FRF):
    the fit stays ok, and every relative standard error is within a decade of the
    parameter's actual error (plus the floor), never the hundreds of per cent that the
    χ² dispersion gave."""
    df = run_study("ffb_indirect", [1], noise_scale=0.0)
    df = df[df["parameter"].isin(PARAMETERS)].set_index("parameter")
    assert not df["raised"].any(), df["error"].iloc[0]
    assert df["ok"].all(), df["reasons"].iloc[0]
    err = df["rel_error"].abs()
    rel_se = df["stderr"] / df["estimate"]
    assert err.max() < 0.01, err.to_dict()
    assert (rel_se <= 10.0 * err + _NOISE_FREE_FLOOR).all(), (rel_se / err).to_dict()
    assert np.sqrt(np.mean(df["z"] ** 2)) < 10.0, df["z"].to_dict()
