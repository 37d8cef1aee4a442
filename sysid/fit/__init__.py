"""Parametric grey-box identification of the steering model (paper section II-B).

``fit(data, model=..., channels=("G23", "G33", "G43"), band=None, weighting=None)``
minimizes the summed NRMSE of DESIGN.md and returns a frozen :class:`FitResult`.
Models: :class:`SteeringGreyBox` (2-DOF model, i_mot fixed, optional c_p),
:class:`MassDamper`, :class:`TwoInertia`, or any :class:`GreyBoxModel` subclass.
"""

import sys
import types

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


class _CallableModule(types.ModuleType):
    """``sysid.fit`` is both this package and, as DESIGN.md names it, the fit function.

    ``sysid.fit(data, ...)`` calls :func:`sysid.fit.fitter.fit`; ``sysid.fit.FitResult``
    and ``from sysid.fit import ...`` keep working.
    """

    def __call__(self, *args, **kwargs):
        return fit(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
