"""Parametric grey-box identification of the steering model (paper section II-B).

:func:`fit` (public as :func:`sysid.fit`) minimizes the summed NRMSE (the definition
in ``docs/architecture.md``) and returns a frozen :class:`FitResult`. It takes the
measured data as :class:`FitData` (from :func:`sysid.estimate`, the estimation
stage), FRFs, arrays, or recordings (estimated first), and its options as a frozen
:class:`FitSettings` (or as keyword arguments, laid over it with
``dataclasses.replace``). What the fit found out about itself — whether the
Jacobian was singular, the multistart's candidates, the test that several logs are
of one plant, the fitted record transient — is a frozen :class:`FitDiagnostics`,
``FitResult.diagnostics`` (``FitResult.extra``, the mapping it replaces, is a
deprecated read-only view). Models:
:class:`SteeringGreyBox` (2-DOF model, i_mot fixed, optional c_p),
:class:`MassDamper`, :class:`TwoInertia`, or any :class:`GreyBoxModel` subclass;
closed-loop routes (indirect and direct) in :mod:`sysid.identification.routes`;
several logs of one system, as ``sysid fit`` fits them, in
:mod:`sysid.identification.pipeline`.
"""

from sysid.identification.data import ChannelData, FitData, SweepKernel
from sysid.identification.diagnostics import FitDiagnostics
from sysid.identification.fitter import DEFAULT_CHANNELS, MIN_COHERENCE, fit, steering_model
from sysid.identification.greybox import (
    GreyBoxModel,
    MassDamper,
    ParameterSpec,
    Sampling,
    SteeringGreyBox,
    TwoInertia,
)
from sysid.identification.options import FitSettings
from sysid.identification.result import FitResult

__all__ = [
    "DEFAULT_CHANNELS",
    "MIN_COHERENCE",
    "ChannelData",
    "FitData",
    "FitDiagnostics",
    "FitResult",
    "FitSettings",
    "GreyBoxModel",
    "MassDamper",
    "ParameterSpec",
    "Sampling",
    "SteeringGreyBox",
    "SweepKernel",
    "TwoInertia",
    "fit",
    "steering_model",
]
