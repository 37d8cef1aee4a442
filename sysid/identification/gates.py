"""Sanity gates checked before a fit is run or its result written.

Two requests make a fit meaningless however well the optimizer does, and are
refused before fitting (``sysid fit`` exits 2 on them):

* :func:`check_band` — a fit band outside the band the sweep excited. There the
  measured FRF is noise, and the fit returns numbers (e.g. J_s =
  33.6 kg·m² ± 1.2e6 % from ``--band 50,100`` on a sweep ending at 19 Hz).
* :func:`check_system` — a system (``"epas"``/``"ffb"``) that contradicts the one
  the recording carries in its metadata; the parameter file would then be labelled
  with the wrong system.

:func:`band_excess` is the test behind :func:`check_band`; the verdict of a
finished fit (:attr:`sysid.identification.result.FitResult.ok`) uses it too, so a
fit forced outside the excited band ends not ok.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from sysid.errors import FitError, ParameterError

__all__ = ["BAND_TOLERANCE", "band_excess", "check_band", "check_system"]

#: How far (fractions of the edge frequency) a fit band may reach below the lower and
#: above the upper edge of the excited band: 10 % below, 5 % above. The excited band
#: of a log (:func:`sysid.estimation.usable_band`) already leaves out the sweep's first
#: octave and its last 5 %, so within these margins the band still lies inside the
#: swept range (0.9 × 2 = 1.8 times the start, 1.05 × 0.95 ≈ 0.998 times the stop
#: frequency); a round number such as ``--band 0.2,14`` on a detected 0.211–13.8 Hz
#: passes, ``--band 50,100`` on a sweep ending at 19 Hz does not.
BAND_TOLERANCE = (0.10, 0.05)


def band_excess(band: Sequence[float], excited: Sequence[float] | None, *,
                tolerance: Sequence[float] = BAND_TOLERANCE) -> bool:
    """Whether ``band`` reaches outside ``excited`` by more than the tolerance.

    Parameters
    ----------
    band : (f0, f1)
        The fit band, Hz.
    excited : (f_lo, f_hi) or None
        The excited band, Hz; None (unknown) is never exceeded.
    tolerance : (low, high)
        Fractions of ``f_lo`` and ``f_hi`` the band may reach below and above
        (:data:`BAND_TOLERANCE`).

    Returns
    -------
    bool
        True when ``f0 < (1 − low)·f_lo`` or ``f1 > (1 + high)·f_hi``.

    Examples
    --------
    >>> band_excess((0.2, 14.0), (0.211, 13.8)), band_excess((50.0, 100.0), (0.106, 18.3))
    (False, True)
    >>> band_excess((50.0, 100.0), None)
    False
    """
    if excited is None:
        return False
    low, high = float(tolerance[0]), float(tolerance[1])
    f0, f1 = float(band[0]), float(band[1])
    lo, hi = float(excited[0]), float(excited[1])
    return f0 < (1.0 - low) * lo or f1 > (1.0 + high) * hi


def check_band(band: Sequence[float] | None, data: Iterable[Any], *,
               tolerance: Sequence[float] = BAND_TOLERANCE, label: str = "fit band",
               hint: str = "") -> None:
    """Refuse a fit band that lies outside the excited band of any log.

    Parameters
    ----------
    band : (f0, f1) or None
        The requested fit band, Hz; None (the default band) always passes.
    data : iterable of FitData
        One per log, estimated **without** a band (:func:`sysid.estimate` with
        ``band=None``), so that ``excited_band_hz`` is the detected excitation band —
        estimated with a band, it is that band. Logs whose excited band is unknown
        are passed over.
    tolerance : (low, high)
        As in :func:`band_excess`.
    label : str
        How the band is named in the message (``"--band"`` for the CLI).
    hint : str
        Appended to the message after a semicolon (the CLI: how to force the fit).

    Raises
    ------
    FitError
        The band reaches outside a log's excited band by more than the tolerance;
        the one-line message names the band, the excited band and the log.

    Examples
    --------
    >>> from sysid.identification import FitData
    >>> d = FitData.from_arrays([1.0, 2.0], {"G33": [1.0, 1.0]}, excited_band_hz=(0.1, 18.4),
    ...                         source="run.mcap")
    >>> check_band((0.5, 10.0), [d])
    >>> check_band((50.0, 100.0), [d], label="--band")
    Traceback (most recent call last):
    ...
    sysid.errors.FitError: --band 50–100 Hz lies outside the excited band 0.1–18.4 Hz of run.mcap
    """
    if band is None:
        return
    for d in data:
        excited = getattr(d, "excited_band_hz", None)
        if band_excess(band, excited, tolerance=tolerance):
            name = Path(str(getattr(d, "source", "<data>"))).name
            msg = (f"{label} {float(band[0]):g}–{float(band[1]):g} Hz lies outside the excited "
                   f"band {excited[0]:.3g}–{excited[1]:.3g} Hz of {name}")
            raise FitError(f"{msg}; {hint}" if hint else msg)


def check_system(system: str | None, recording: Any, *, label: str = "system") -> None:
    """Refuse a system that contradicts the one in a recording's metadata.

    Parameters
    ----------
    system : str or None
        The requested system (``"epas"``/``"ffb"``); None always passes.
    recording : Recording
        From :func:`sysid.load`; a log without a system in its metadata passes.
    label : str
        How the request is named in the message (``"--system"`` for the CLI).

    Raises
    ------
    ParameterError
        ``system`` differs (case aside) from ``recording.metadata.system``; the
        one-line message names both and the log (the system recorded in its
        metadata).

    Examples
    --------
    >>> from types import SimpleNamespace as NS
    >>> rec = NS(metadata=NS(system="epas", source="/logs/a.mcap"))
    >>> check_system("EPAS", rec); check_system("ffb", NS(metadata=NS(system=None, source="x")))
    >>> check_system("ffb", rec, label="--system")
    Traceback (most recent call last):
    ...
    sysid.errors.ParameterError: --system ffb contradicts the system 'epas' recorded in a.mcap
    """
    if not system:
        return
    meta = recording.metadata
    logged = getattr(meta, "system", None)
    if logged and str(logged).lower() != str(system).lower():
        name = Path(str(getattr(meta, "source", "<recording>"))).name
        raise ParameterError(f"{label} {system} contradicts the system {str(logged).lower()!r} "
                             f"recorded in {name}")
