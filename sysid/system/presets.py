"""Parameter, gain and weight presets from the paper's tables.

``EPAS``, ``FFB``: Table I. ``EPAS_GAINS``, ``FFB_GAINS``: Table II (read-only
mappings of the gain symbols, so each controller takes the ones it needs).
``EPAS_WEIGHT_VALUES``, ``FFB_WEIGHT_VALUES``: Table IV as printed, the numbers
from which :mod:`sysid.controllers.weights` builds ``EPAS_WEIGHTS`` and
``FFB_WEIGHTS`` (the presets know no controller code).
"""

from __future__ import annotations

from types import MappingProxyType

from sysid.errors import ParameterError
from sysid.system.parameters import SteeringParameters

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

#: H-infinity weights of Table IV, EPAS column, as printed (time constants s, gains SI).
EPAS_WEIGHT_VALUES = MappingProxyType({
    "T_f": 0.0106, "T_zd": 0.0064, "T_pd": 1.0, "T_z1": 0.0064, "T_p1": 5.0, "T_z2": 0.0064,
    "T_p2": 5.0, "T_zu": 0.002, "T_pu": 0.05, "T_d1": 0.005, "T_d2": 0.01,
    "w_zd": 1.031, "w_z1": 10178.0, "w_z2": 9.15, "w_zu": 0.30, "w_d1": 0.0001, "w_d2": 0.0002,
})
#: H-infinity weights of Table IV, FFb column, as printed.
FFB_WEIGHT_VALUES = MappingProxyType({
    "T_f": 0.0106, "T_zd": 0.003, "T_pd": 0.50, "T_z1": 0.0064, "T_p1": 0.50, "T_z2": 0.003,
    "T_p2": 1.0, "T_zu": 0.003, "T_pu": 0.50, "T_d1": 0.005, "T_d2": 0.01,
    "w_zd": 0.50, "w_z1": 107.95, "w_z2": 1.0, "w_zu": 0.20, "w_d1": 0.0001, "w_d2": 0.0001,
})

#: Derivative low-pass used on omega_p on the paper's FFb rig (section IV-B), Hz.
FFB_OMEGA_FILTER_HZ = 15.0

SYSTEMS = ("epas", "ffb")


def parameters_for(system: str) -> SteeringParameters:
    """Table I parameters of ``"epas"`` or ``"ffb"``."""
    return {"epas": EPAS, "ffb": FFB}[check_system(system)]


def gains_for(system: str) -> MappingProxyType:
    """Table II gains of ``"epas"`` or ``"ffb"``."""
    return {"epas": EPAS_GAINS, "ffb": FFB_GAINS}[check_system(system)]


def check_system(system: str) -> str:
    """The system key in lower case, checked against :data:`SYSTEMS`.

    >>> check_system("FFb")
    'ffb'
    """
    key = str(system).lower()
    if key not in SYSTEMS:
        raise ParameterError(f"system: expected one of {SYSTEMS}, got {system!r}")
    return key
