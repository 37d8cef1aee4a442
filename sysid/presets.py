"""Parameter, gain and weight presets from the paper's tables.

``EPAS``, ``FFB``: Table I. ``EPAS_GAINS``, ``FFB_GAINS``: Table II (dicts of the
gain symbols, so each controller takes the ones it needs). ``EPAS_WEIGHTS`` and
``FFB_WEIGHTS`` (Table IV) live in :mod:`sysid.controllers.weights` and are
re-exported here lazily.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Any

from sysid.parameters import SteeringParameters

#: EPAS parameters, Table I (i_mot rounded in the paper).
EPAS = SteeringParameters(
    b_s=0.1414, J_s=0.0337, c_tb=143.24, k_tb=0.2292, b_p=0.2964, J_p=0.1658, i_mot=25.0
)
#: Steer-by-wire force-feedback parameters, Table I.
FFB = SteeringParameters(
    b_s=0.0195, J_s=0.0286, c_tb=143.24, k_tb=0.1150, b_p=0.0085, J_p=0.0017, i_mot=3.0
)

#: Real-time controller gains of the EPAS, Table II.
EPAS_GAINS = MappingProxyType(
    {"beta0": 8.0, "beta1": 5.0, "beta2": 0.48, "beta3": 0.0065,
     "alpha0": -6.0, "alpha1": -0.35, "alpha1p": -0.0175}
)
#: Real-time controller gains of the FFb rig, Table II.
FFB_GAINS = MappingProxyType(
    {"beta0": 15.0, "beta1": 5.0, "beta2": 0.325, "beta3": 0.00035,
     "alpha0": -15.0, "alpha1": -0.145, "alpha1p": 0.0725}
)

#: Derivative low-pass used on omega_p on the paper's FFb rig (section IV-B), Hz.
FFB_OMEGA_FILTER_HZ = 15.0

SYSTEMS = ("epas", "ffb")


def parameters_for(system: str) -> SteeringParameters:
    """Table I parameters of ``"epas"`` or ``"ffb"``."""
    return {"epas": EPAS, "ffb": FFB}[_check_system(system)]


def gains_for(system: str) -> MappingProxyType:
    """Table II gains of ``"epas"`` or ``"ffb"``."""
    return {"epas": EPAS_GAINS, "ffb": FFB_GAINS}[_check_system(system)]


def _check_system(system: str) -> str:
    from sysid.errors import ParameterError

    key = str(system).lower()
    if key not in SYSTEMS:
        raise ParameterError(f"system: expected one of {SYSTEMS}, got {system!r}")
    return key


def __getattr__(name: str) -> Any:
    if name in ("EPAS_WEIGHTS", "FFB_WEIGHTS"):
        from sysid.controllers import weights

        return getattr(weights, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
