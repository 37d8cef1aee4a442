"""sysid.estimate picks the stepped-sine estimator for the foreign rig's stepped sine.

The rig's log (``tests.foreign.simulator``, 25 steps 0.3-20 Hz, 6 periods per step at the
low frequencies) read back from the user's CSV as ``sysid fit`` reads it: the excitation
is detected as a stepped sine, every step gives one point with the harmonic estimate's
noise model, and the points are the rig's step frequencies.
"""

from __future__ import annotations

import numpy as np
import pytest

import sysid
from tests.foreign.simulator import simulate, write_log


@pytest.mark.slow
def test_the_foreign_stepped_sine_goes_through_the_stepped_estimator(tmp_path):
    log = simulate("stepped", 1, noise_scale=1.0)
    files = write_log(log, tmp_path)
    rec = sysid.load(files.csv, signals=str(files.signals))
    data = sysid.estimate(rec, system="epas", i_mot=log.truth.i_mot)
    assert data.info["frf"]["estimator"] == "stepped"
    assert data.noise is not None and data.noise.estimator == "stepped"
    freq = data.channel_data[0].freq_hz
    sched = np.array([r["f_hz"] for r in log.excitation["steps"]])
    assert freq.size == sched.size == 25
    np.testing.assert_allclose(np.sort(freq), sched, rtol=1e-6)
    # the low steps (2-5 periods) carry the residual's covariance, the others the scatter's
    kinds = [r["variance"] for r in data.info["frf"]["steps"]]
    assert kinds[:8] == ["residual"] * 8 and kinds[-8:] == ["scatter"] * 8
    r = sysid.fit(data)
    assert r.ok, r.reasons
    truth = log.truth.parameters()
    z = [(r.values[n] - truth[n]) / r.stderr[n] for n in ("b_s", "J_s", "c_tb", "k_tb", "b_p",
                                                          "J_p")]
    assert np.count_nonzero(np.abs(z) <= 1.96) >= 5, z
