"""Position and torque controllers for the steering model, and H∞ synthesis.

Classical designs (paper section II-C, III-A): :class:`ClassicalPosition`
(eq. 3), :class:`StaticTorqueFeedback` (eq. 5), :class:`TorquePI`; any proper
controller on [θp,ref, θp, ωp, M_tb]: :class:`StateSpaceController`.
H∞ (section III-B): ``hinfsyn``, ``synthesize_hinf``, ``weights_from_classical``; the
solvers' frozen options in (``SynthesisOptions``, ``StructuredOptions``, ``LmiOptions``)
and diagnostics out (``SynthesisDiagnostics``, ...).
"""

from __future__ import annotations

from sysid.lazy import lazy_names

_LAZY = {
    "ClassicalPosition": "sysid.controllers.classical",
    "StaticTorqueFeedback": "sysid.controllers.classical",
    "TorquePI": "sysid.controllers.classical",
    "StateSpaceController": "sysid.controllers.statespace",
    "Controller": "sysid.controllers.base",
    "Realization": "sysid.controllers.base",
    "from_spec": "sysid.controllers.specs",
    "hinfsyn": "sysid.controllers.hinf",
    "HinfResult": "sysid.controllers.hinf",
    "synthesize_hinf": "sysid.controllers.synthesis",
    "SynthesisOptions": "sysid.controllers.synthesis",
    "SynthesisDiagnostics": "sysid.controllers.synthesis",
    "StructuredOptions": "sysid.controllers.structured",
    "StructuredDiagnostics": "sysid.controllers.structured",
    "LmiOptions": "sysid.controllers.lmi",
    "LmiDiagnostics": "sysid.controllers.lmi",
    "HinfSynthesis": "sysid.controllers.synthesis",
    "default_hinf_controller": "sysid.controllers.synthesis",
    "ControllerFile": "sysid.controllers.controller_file",
    "load_controller": "sysid.controllers.controller_file",
    "write_controller": "sysid.controllers.controller_file",
    "Alpha1pChoice": "sysid.controllers.classical",
    "choose_negative_alpha1p": "sysid.controllers.classical",
    "Disc": "sysid.controllers.lft",
    "Regularization": "sysid.controllers.augmentation",
    "weights_from_classical": "sysid.controllers.weights",
    "HinfWeights": "sysid.controllers.weights",
    "EPAS_WEIGHTS": "sysid.controllers.weights",
    "FFB_WEIGHTS": "sysid.controllers.weights",
    "generalized_plant": "sysid.controllers.augmentation",
    "export_c": "sysid.controllers.codegen",
    "ExportResult": "sysid.controllers.codegen",
}

__all__ = sorted(_LAZY)


__getattr__, __dir__ = lazy_names(__name__, _LAZY)
