"""The χ² lack-of-fit test on the foreign rig's FFb closed-loop logs (``tests.foreign``).

The rig's plant is the model's (linear, no friction), so the test must fail at its level
(0.01) and no more often; the indirect route's noise varies by decades across the band, and
the default cost's estimate (the summed NRMSE) lies far above the χ²'s minimum there: read
at the estimate, the test failed on 12 of 24 seeds. A model error — Coulomb friction at the
pinion, or a motor ratio 2 % off — must still fail it.
"""

import tomllib

import numpy as np
import pytest

import sysid
from tests.foreign.simulator import simulate, write_log

SEEDS = 16


def _lack_of_fit(tmp_path, seed, *, friction_Nm=0.0, i_mot_factor=1.0):
    log = simulate("ffb_indirect", seed, 1.0, friction_Nm=friction_Nm)
    files = write_log(log, tmp_path / f"{seed}-{friction_Nm}-{i_mot_factor}")
    rec = sysid.load(files.csv, signals=str(files.signals))
    gains = sysid.controllers.from_spec(tomllib.loads(files.gains.read_text()))
    data = sysid.estimate(rec, system="ffb", i_mot=log.truth.i_mot * i_mot_factor,
                          controller=gains, closed_loop=True)
    return sysid.fit(data).diagnostics.lack_of_fit


@pytest.mark.slow
def test_ffb_indirect_false_alarms_at_the_nominal_level(tmp_path):
    """16 seeds: at most 2 failures (binomial at 0.01: P(≥ 3) = 5e-4; before, 8 of them
    at the summed NRMSE's estimate), z centred within 0.75 and its spread 0.5-1.6."""
    lofs = [_lack_of_fit(tmp_path, seed) for seed in range(SEEDS)]
    z = np.array([lof.z for lof in lofs])
    failed = sum(not lof.passed for lof in lofs)
    assert failed <= 2, z
    assert abs(np.mean(z)) < 0.75 and 0.5 < np.std(z, ddof=1) < 1.6, z
    # the statistic is the minimum: never above T at the estimate
    assert all(lof.statistic <= lof.at_estimate * (1 + 1e-12) for lof in lofs)


@pytest.mark.slow
def test_ffb_indirect_model_errors_still_fail(tmp_path):
    """Coulomb friction of 0.02 N·m at the pinion (z 3e3 measured) and i_mot 2 % off
    (z 69) fail the test."""
    assert not _lack_of_fit(tmp_path, 1, friction_Nm=0.02).passed
    assert not _lack_of_fit(tmp_path, 0, i_mot_factor=1.02).passed
