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

from __future__ import annotations

import importlib
from typing import Any

# Imported on first use (name -> the submodule that defines it): preparing a log needs
# the data and model classes, not the fitter and scipy.optimize behind it, so that
# ``sysid fit``'s workers start on the logs while the fit stage is still importing.
_LAZY = {
    "ChannelData": "data", "FitData": "data", "SweepKernel": "data",
    "FitDiagnostics": "diagnostics",
    "DEFAULT_CHANNELS": "fitter", "MIN_COHERENCE": "fitter", "fit": "fitter",
    "steering_model": "fitter",
    "GreyBoxModel": "greybox", "MassDamper": "greybox", "ParameterSpec": "greybox",
    "Sampling": "greybox", "SteeringGreyBox": "greybox", "TwoInertia": "greybox",
    "FitSettings": "options",
    "FitResult": "result",
}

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


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value  # later look-ups skip this function
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
