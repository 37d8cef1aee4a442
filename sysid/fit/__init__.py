"""Parametric grey-box identification of the steering model (paper section II-B).

``fit(data, model=..., channels=("G23", "G33", "G43"), band=None, weighting=None)``
minimizes the summed NRMSE of DESIGN.md and returns a frozen :class:`FitResult`.
Models: :class:`SteeringGreyBox` (2-DOF model, i_mot fixed, optional c_p),
:class:`MassDamper`, :class:`TwoInertia`, or any :class:`GreyBoxModel` subclass.
"""

from sysid.fit.data import ChannelData, FitData
from sysid.fit.fitter import DEFAULT_CHANNELS, fit
from sysid.fit.greybox import (
    GreyBoxModel,
    MassDamper,
    ParameterSpec,
    Sampling,
    SteeringGreyBox,
    TwoInertia,
)
from sysid.fit.result import FitResult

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
