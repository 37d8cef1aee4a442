"""steering-sysid: identification and position-control design for steering systems.

The pipeline of the paper "Robust H∞ Position Controller for Steering Systems"
(Chugh, Bruzelius, Kulcsár): logs → :func:`load` → :class:`Recording` →
:func:`estimate` → :func:`fit` → :class:`SteeringParameters` → controllers
(:mod:`sysid.controllers`) → :mod:`sysid.analysis` → figures and report.
``docs/architecture.md`` draws the stages and where each lives.

``import sysid`` loads only the errors (and :mod:`sysid.lazy`); every other public name
is imported on first use (so the command line and ``import sysid`` start without numpy or
pandas).
"""

from __future__ import annotations

from sysid.errors import (
    FitError,
    InfeasibleError,
    LogFormatError,
    MissingSignalError,
    ParameterError,
    SignalMapError,
    SysidError,
    UnstableLoopError,
    VerificationError,
)
from sysid.lazy import lazy_names

__version__ = "0.1.0"

# Imported on first use: name -> module that defines it (a module of that name: itself).
_LAZY = {
    "ParameterFile": "sysid.io.paramfile",
    "read_parameter_file": "sysid.io.paramfile",
    "write_parameter_file": "sysid.io.paramfile",
    "SteeringModel": "sysid.system.model",
    "SteeringParameters": "sysid.system.parameters",
    "presets": "sysid.presets",
    "load": "sysid.io",
    "load_many": "sysid.io",
    "Recording": "sysid.recording",
    "estimate": "sysid.estimation",
    "fit": "sysid.identification",
    "batch": "sysid.fleet",
    "fleet": "sysid.fleet",
    "FitResult": "sysid.identification",
    "FitSettings": "sysid.identification",
    "FitDiagnostics": "sysid.identification",
    "analysis": "sysid.analysis",
    "controllers": "sysid.controllers",
    "theory": "sysid.theory",
    "robustness": "sysid.robustness",
    "simulation": "sysid.simulation",
    "validate": "sysid.validation",
    "Validation": "sysid.validation",
    "validation": "sysid.validation",
}

__all__ = [
    "FitError", "InfeasibleError", "LogFormatError", "MissingSignalError", "ParameterError",
    "SignalMapError", "SysidError", "UnstableLoopError", "VerificationError", *_LAZY,
]


__getattr__, __dir__ = lazy_names(__name__, _LAZY)
