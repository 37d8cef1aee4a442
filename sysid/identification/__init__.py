"""Parametric grey-box identification of the steering model (paper section II-B).

:func:`fit` minimizes the summed NRMSE (the definition in ``docs/architecture.md``)
and returns a frozen :class:`FitResult`. Models: :class:`SteeringGreyBox` (2-DOF
model, i_mot fixed, optional c_p), :class:`MassDamper`, :class:`TwoInertia`, or any
:class:`GreyBoxModel` subclass; closed-loop routes (indirect and direct) in
:mod:`sysid.identification.routes`; whole logs through :mod:`sysid.identification.pipeline`.
"""

from sysid.identification.data import ChannelData, FitData
from sysid.identification.fitter import DEFAULT_CHANNELS, fit
from sysid.identification.greybox import (
    GreyBoxModel,
    MassDamper,
    ParameterSpec,
    Sampling,
    SteeringGreyBox,
    TwoInertia,
)
from sysid.identification.result import FitResult

__all__ = [
    "DEFAULT_CHANNELS",
    "ChannelData",
    "FitData",
    "FitResult",
    "GreyBoxModel",
    "MassDamper",
    "ParameterSpec",
    "Sampling",
    "SteeringGreyBox",
    "TwoInertia",
    "fit",
]
