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
periodic            period-synchronous averaging of multisine responses
closed_loop         indirect and joint input-output plant FRFs
errors              typed errors (all subclass ValueError)
"""

from frf import closed_loop, errors, excitation, grid, periodic, spectral, uncertainty
from frf.errors import FRFError
from frf.excitation import ExcitationBand, sweep_band
from frf.frequency_response import FRF, load
from frf.grid import SegmentPlan, log_grid, merge_log, segment_plan
from frf.periodic import estimate_periodic, periodic_spectra
from frf.spectral import ESTIMATORS, Spectra, cross_spectra, estimate, from_spectra, sweep_response
from frf.uncertainty import effective_averages, random_error

__all__ = [
    "ESTIMATORS",
    "FRF",
    "ExcitationBand",
    "FRFError",
    "SegmentPlan",
    "Spectra",
    "closed_loop",
    "cross_spectra",
    "effective_averages",
    "errors",
    "estimate",
    "estimate_periodic",
    "excitation",
    "from_spectra",
    "grid",
    "load",
    "log_grid",
    "merge_log",
    "periodic",
    "periodic_spectra",
    "random_error",
    "segment_plan",
    "spectral",
    "sweep_band",
    "sweep_response",
    "uncertainty",
]
