"""steering-sysid: identification and position-control design for steering systems.

The pipeline of the paper "Robust H∞ Position Controller for Steering Systems"
(Chugh, Bruzelius, Kulcsár): logs → :func:`load` → :class:`Recording` →
``frf.estimate`` → :func:`fit` → :class:`SteeringParameters` → controllers
(:mod:`sysid.controllers`) → :mod:`sysid.analysis` → figures and report.
"""

from __future__ import annotations

import importlib
from typing import Any

from sysid import presets
from sysid.errors import (
    FitError,
    InfeasibleError,
    LogFormatError,
    MissingSignalError,
    ParameterError,
    SignalMapError,
    SysidError,
    VerificationError,
)
from sysid.model import SteeringModel
from sysid.parameters import SteeringParameters
from sysid.paramfile import ParameterFile, read_parameter_file, write_parameter_file

__version__ = "0.1.0"

# Heavier parts are imported on first use.
_LAZY = {
    "load": "sysid.io",
    "load_many": "sysid.io",
    "Recording": "sysid.recording",
    "fit": "sysid.fit",
    "FitResult": "sysid.fit",
    "analysis": "sysid.analysis",
    "controllers": "sysid.controllers",
    "theory": "sysid.theory",
    "robustness": "sysid.robustness",
    "simulate": "sysid.simulate",
}

__all__ = [
    "FitError", "InfeasibleError", "LogFormatError", "MissingSignalError", "ParameterError",
    "ParameterFile", "SignalMapError", "SteeringModel", "SteeringParameters", "SysidError",
    "VerificationError", "presets", "read_parameter_file", "write_parameter_file", *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module = importlib.import_module(_LAZY[name])
        return module if module.__name__ == f"sysid.{name}" else getattr(module, name)
    raise AttributeError(f"module 'sysid' has no attribute {name!r}")
