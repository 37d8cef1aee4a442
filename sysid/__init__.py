"""steering-sysid: identification and position-control design for steering systems.

The pipeline of the paper "Robust H∞ Position Controller for Steering Systems"
(Chugh, Bruzelius, Kulcsár): logs → :func:`load` → :class:`Recording` →
:func:`estimate` → :func:`fit` → :class:`SteeringParameters` → controllers
(:mod:`sysid.controllers`) → :mod:`sysid.analysis` → figures and report.
``docs/architecture.md`` draws the stages and where each lives.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any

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
from sysid.io.paramfile import ParameterFile, read_parameter_file, write_parameter_file
from sysid.system import presets
from sysid.system.model import SteeringModel
from sysid.system.parameters import SteeringParameters

__version__ = "0.1.0"

# `sysid.presets` is a stable public name (Tables I, II); its home is sysid.system.presets.
# Registered under the old module path too, so `from sysid.presets import EPAS` keeps working.
sys.modules.setdefault("sysid.presets", presets)

# Heavier parts are imported on first use: name -> module that defines it.
_LAZY = {
    "load": "sysid.io",
    "load_many": "sysid.io",
    "Recording": "sysid.recording",
    "estimate": "sysid.estimation",
    "fit": "sysid.identification",
    "batch": "sysid.fleet",
    "fleet": "sysid.fleet",
    "FitResult": "sysid.identification",
    "analysis": "sysid.analysis",
    "controllers": "sysid.controllers",
    "theory": "sysid.theory",
    "robustness": "sysid.robustness",
    "simulation": "sysid.simulation",
}

__all__ = [
    "FitError", "InfeasibleError", "LogFormatError", "MissingSignalError", "ParameterError",
    "ParameterFile", "SignalMapError", "SteeringModel", "SteeringParameters", "SysidError",
    "UnstableLoopError", "VerificationError", "presets", "read_parameter_file",
    "write_parameter_file", *_LAZY,
]


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module = importlib.import_module(_LAZY[name])
        return module if module.__name__ == f"sysid.{name}" else getattr(module, name)
    raise AttributeError(f"module 'sysid' has no attribute {name!r}")
