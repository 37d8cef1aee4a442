"""Non-parametric frequency-response estimation (numpy/scipy only).

``frf`` never imports :mod:`sysid`; python-control is imported only inside
:meth:`FRF.to_control` / :meth:`FRF.from_control` (and when a controller is
given as a python-control system to :mod:`frf.closed_loop`).

Modules
-------
frequency_response  the :class:`FRF` data object, save/load
spectral            Welch spectra, :func:`estimate` (H1, H2, Hv, sweep; coherence)
uncertainty         Bendat & Piersol random-error bounds, n_d with overlap
grid                log-spaced output grid (bin merging), nperseg trade-off
excitation          start/stop frequency of a recorded sine sweep
lpm                 the Local Polynomial Method: one record's FRF, transient and noise covariance
lrm                 the Local Rational Method: the same with a local rational model (resonances)
local               what the local methods share: the record's windows, pooled noise
periodic            period-synchronous averaging of multisine responses, BLA
stepped             stepped-sine harmonic estimation, step detection
closed_loop         indirect and joint input-output plant FRFs
errors              typed errors (all subclass ValueError)
"""

import importlib
from typing import Any

# Imported on first use: name -> module that defines it (a module of that name: itself),
# so that importing one light submodule (frf._atomic, frf.errors) does not load
# scipy.signal with the estimators.
_LAZY = {
    "closed_loop": "frf.closed_loop",
    "errors": "frf.errors",
    "excitation": "frf.excitation",
    "grid": "frf.grid",
    "local": "frf.local",
    "lpm": "frf.lpm",
    "lrm": "frf.lrm",
    "periodic": "frf.periodic",
    "spectral": "frf.spectral",
    "stepped": "frf.stepped",
    "uncertainty": "frf.uncertainty",
    "Step": "frf.stepped",
    "detect_steps": "frf.stepped",
    "estimate_stepped": "frf.stepped",
    "ExcitationKind": "frf.excitation",
    "excitation_kind": "frf.excitation",
    "FRFError": "frf.errors",
    "ExcitationBand": "frf.excitation",
    "sweep_band": "frf.excitation",
    "FRF": "frf.frequency_response",
    "load": "frf.frequency_response",
    "SegmentPlan": "frf.grid",
    "log_grid": "frf.grid",
    "merge_log": "frf.grid",
    "segment_plan": "frf.grid",
    "LocalPolynomial": "frf.lpm",
    "local_polynomial": "frf.lpm",
    "LocalRational": "frf.lrm",
    "local_rational": "frf.lrm",
    "detect_period": "frf.periodic",
    "estimate_periodic": "frf.periodic",
    "PeriodicSpectra": "frf.periodic",
    "periodic_spectra": "frf.periodic",
    "ESTIMATORS": "frf.spectral",
    "Spectra": "frf.spectral",
    "cross_spectra": "frf.spectral",
    "estimate": "frf.spectral",
    "from_spectra": "frf.spectral",
    "sweep_response": "frf.spectral",
    "effective_averages": "frf.uncertainty",
    "random_error": "frf.uncertainty",
}

__all__ = sorted(_LAZY)


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module = importlib.import_module(_LAZY[name])
        value = module if module.__name__ == f"frf.{name}" else getattr(module, name)
        globals()[name] = value  # later look-ups skip this function
        return value
    raise AttributeError(f"module 'frf' has no attribute {name!r}")
