"""The paper's presets under their stable public name: Tables I, II and IV.

``from sysid.presets import EPAS, EPAS_GAINS`` is the short spelling of
:mod:`sysid.system.presets`, where the presets live; every public name here is the
object of that module (not a copy).

>>> from sysid.presets import EPAS
>>> EPAS.i_mot
25.0
"""

from __future__ import annotations

from sysid.system.presets import (
    EPAS,
    EPAS_GAINS,
    EPAS_WEIGHT_VALUES,
    FFB,
    FFB_GAINS,
    FFB_OMEGA_FILTER_HZ,
    FFB_WEIGHT_VALUES,
    SYSTEMS,
    check_system,
    gains_for,
    parameters_for,
)

__all__ = [
    "EPAS", "EPAS_GAINS", "EPAS_WEIGHT_VALUES", "FFB", "FFB_GAINS", "FFB_OMEGA_FILTER_HZ",
    "FFB_WEIGHT_VALUES", "SYSTEMS", "check_system", "gains_for", "parameters_for",
]
