"""Computed results shared by the figure tests (Table I/II presets, coarse grids)."""

from __future__ import annotations

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from sysid import analysis  # noqa: E402
from sysid.controllers import ClassicalPosition, StaticTorqueFeedback, TorquePI  # noqa: E402
from sysid.system.model import SteeringModel  # noqa: E402
from sysid.system.presets import EPAS, EPAS_GAINS  # noqa: E402

F_HZ = np.logspace(-1, 2, 60)


@pytest.fixture(scope="package")
def controllers():
    return {
        "classical": ClassicalPosition.from_gains(EPAS_GAINS),
        "torque_feedback": StaticTorqueFeedback.from_gains(EPAS_GAINS),
    }


@pytest.fixture(scope="package")
def freq_hz():
    return F_HZ


@pytest.fixture(scope="package")
def tracking(controllers):
    m = SteeringModel(EPAS)
    return {k: analysis.tracking_response(m, c, F_HZ) for k, c in controllers.items()}


@pytest.fixture(scope="package")
def closed(controllers):
    m = SteeringModel(EPAS)
    return {k: analysis.closed_loop_responses(m, c, F_HZ, ("omega_s", "e", "M_tb"))
            for k, c in controllers.items()}


@pytest.fixture(scope="package")
def sweep_J(controllers):
    return analysis.sweep_arm_inertia(EPAS, controllers, J_arm=[0.0, 0.03, 0.057, 0.1])


@pytest.fixture(scope="package")
def fig3(controllers):
    c_p = analysis.sweep_rack_stiffness(EPAS, {"classical": controllers["classical"]},
                                        c_p=[0.0, 20.0, 40.0])
    J = analysis.sweep_arm_inertia(
        EPAS, {"classical": controllers["classical"], "torque_pi": TorquePI.from_gains(
            EPAS_GAINS)}, J_arm=[0.0, 0.05, 0.1])
    return c_p, J


@pytest.fixture(scope="package")
def steps(controllers):
    m = SteeringModel(EPAS, J_arm=0.057)
    return {k: analysis.step_response(m, c, t_end_s=0.3, dt_s=1e-3)
            for k, c in controllers.items()}
