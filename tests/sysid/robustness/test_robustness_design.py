"""The H∞ design over plants of the fitted distribution (sysid.robustness.design).

A spread where the nominal design fails on some plants: FFb with c_tb log-normal, 50 %
(the nominal H∞ loop goes unstable from about c_tb ×8, reached at 2σ of that spread by
about 2 % of the samples). Checked against loops closed one at a time by
sysid.system.loops.close_loop and norms recomputed by sysid.controllers.lft.
"""

from __future__ import annotations

import numpy as np
import pytest

from sysid.controllers.augmentation import generalized_plant
from sysid.controllers.lft import closed_loop_check
from sysid.controllers.synthesis import default_hinf_synthesis
from sysid.controllers.weights import tuned_weights
from sysid.errors import ParameterError
from sysid.robustness import PlantDistribution
from sysid.robustness.design import VERIFY_J_ARM, robust_hinf
from sysid.system.loops import close_loop
from sysid.system.model import SteeringModel
from sysid.system.presets import FFB

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def design():
    nominal = default_hinf_synthesis("ffb")
    dist = PlantDistribution(FFB, ("c_tb", "J_s"), np.diag([0.5 ** 2, 0.05 ** 2]))
    rd = robust_hinf(dist, tuned_weights("ffb"), sigma=2.0, n_directions=1, screen=300,
                     rounds=2, verify=400, seed=0, nominal_controller=nominal.controller)
    return rd, nominal


def _stable_everywhere(params, controller) -> bool:
    return all(close_loop(SteeringModel(params, J_arm=j), controller).is_stable()
               for j in VERIFY_J_ARM)


def test_robust_design_holds_where_the_nominal_one_fails(design):
    rd, nominal = design
    s = rd.summary()
    n = s["verified_samples"]
    assert n == 400
    assert s["nominal_design_stable"] < n          # the spread matters for the nominal design
    assert s["verified_stable"] >= 0.995 * n       # the acceptance rate of the robust one
    # every sample the nominal design fails on, closed one at a time: nominal unstable,
    # robust stable (as the batched verification says)
    fresh = rd.distribution.scaled(rd.sigma).sample(n, seed=1)
    v = rd.verification
    failed = np.nonzero(~v["nominal_stable"].to_numpy())[0][:6]
    assert failed.size
    for i in failed:
        p = fresh.parameters(int(i))
        assert not _stable_everywhere(p, nominal.controller)
        assert _stable_everywhere(p, rd.synthesis.controller) == bool(v["stable"].iloc[i])


def test_design_set_and_its_gamma(design):
    rd, _ = design
    # nominal first, then ±2σ along the one principal direction, then screened additions
    assert len(rd.design_plants) >= 3
    assert np.array_equal(rd.design_plants.values[0],
                          np.array(list(FFB.as_dict().values())))
    weights = tuned_weights("ffb")
    gam = [closed_loop_check(generalized_plant(rd.design_plants.parameters(i), weights),
                             rd.synthesis.K0_reduced, 3, 1)[0]
           for i in range(len(rd.design_plants))]
    assert rd.synthesis.gamma_achieved == pytest.approx(max(gam), rel=1e-6)
    for i in range(len(rd.design_plants)):
        assert _stable_everywhere(rd.design_plants.parameters(i), rd.synthesis.controller)
    g = rd.verification["gamma"].to_numpy()
    assert np.all(np.isfinite(g)) and rd.summary()["gamma_verified_max"] == g.max()


def test_bad_settings_are_typed_errors():
    dist = PlantDistribution(FFB, ("c_tb",), np.array([[0.01]]))
    with pytest.raises(ParameterError, match="sigma"):
        robust_hinf(dist, tuned_weights("ffb"), sigma=0.0)
    with pytest.raises(ParameterError, match="screen"):
        robust_hinf(dist, tuned_weights("ffb"), verify=0)
