"""The physical system: parameters, presets, the 2-DOF model and every closed loop.

Modules
-------
``parameters``  :class:`SteeringParameters` (Table I fields, SI units, validated)
``presets``     Tables I, II and IV of the paper, and the system keys
``model``       :class:`SteeringModel`: eq. (1)–(2), one closed-form response batched
                over frequencies and parameter sets
``loops``       every closed loop of the plant with a controller: exact continuous,
                p = 1/(J_s + J_arm)-parametrized (eq. 19), and the sampled loop of a ZOH
                plant with an Euler-discretized controller

Everything else in :mod:`sysid` builds on these; they import nothing above them.
"""

from sysid.system.model import SteeringModel
from sysid.system.parameters import SteeringParameters

__all__ = ["SteeringModel", "SteeringParameters"]
