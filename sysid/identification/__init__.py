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

from sysid.lazy import lazy_names

# Imported on first use (name -> the submodule that defines it): preparing a log needs
# the data and model classes, not the fitter and scipy.optimize behind it, so that
# ``sysid fit``'s workers start on the logs while the fit stage is still importing.
_LAZY = {
    "ChannelData": "sysid.identification.data",
    "FitData": "sysid.identification.data",
    "SweepKernel": "sysid.identification.data",
    "FitDiagnostics": "sysid.identification.diagnostics",
    "DEFAULT_CHANNELS": "sysid.identification.fitter",
    "MIN_COHERENCE": "sysid.identification.fitter",
    "fit": "sysid.identification.fitter",
    "steering_model": "sysid.identification.fitter",
    "GreyBoxModel": "sysid.identification.greybox",
    "MassDamper": "sysid.identification.greybox",
    "ParameterSpec": "sysid.identification.greybox",
    "Sampling": "sysid.identification.greybox",
    "SteeringGreyBox": "sysid.identification.greybox",
    "TwoInertia": "sysid.identification.greybox",
    "FitSettings": "sysid.identification.options",
    "FitResult": "sysid.identification.result",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_names(__name__, _LAZY)
