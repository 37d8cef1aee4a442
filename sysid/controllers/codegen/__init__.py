"""C code for the 1 kHz controller: double, float32 and fixed point (``sysid export``).

:func:`export_c` writes ``DIR/NAME.h`` and ``DIR/NAME.c`` (C99, no heap, no writable
global, no libm, constants that read back as the same double) from a controller file's
explicit Euler form (Remark 3.1) or a classical controller's; with ``fixed_point`` also
``DIR/NAME_q.h`` and ``DIR/NAME_q.c`` (integers only; Q formats from the signals'
ranges, :mod:`~sysid.controllers.codegen.fixedpoint`). :mod:`~sysid.controllers.codegen.check`
runs the sampled loop with the exported arithmetic.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sysid.controllers.codegen.fixedpoint import FixedPointDesign, design_fixed_point
from sysid.controllers.codegen.floating import c_header, c_source
from sysid.controllers.codegen.realization import (
    ExportRealization,
    from_classical,
    from_controller_file,
)
from sysid.errors import ParameterError

__all__ = ["C_KEYWORDS", "ExportResult", "check_name", "export_c", "realization_of"]

#: C99 keywords (a NAME may not be one; the macros and functions built on it would clash).
C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while _Bool _Complex _Imaginary".split())
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def check_name(name: str) -> str:
    """``name`` if it is a C identifier (not a keyword, not reserved), else a typed error.

    Examples
    --------
    >>> check_name("steer_ctrl")
    'steer_ctrl'
    >>> check_name("9lives")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    sysid.errors.ParameterError: --name: expected a C identifier ...got '9lives'
    """
    text = str(name)
    if (not _IDENT.match(text) or text in C_KEYWORDS or text.startswith("__")
            or (len(text) > 1 and text[0] == "_" and text[1].isupper())):
        raise ParameterError(
            "--name: expected a C identifier (letters, digits, _; not starting with a digit, "
            "not a C keyword, not starting with _ and an upper-case letter or __), got "
            f"{text!r}")
    return text


@dataclass(frozen=True, eq=False)
class ExportResult:
    """What :func:`export_c` wrote.

    Attributes
    ----------
    name : str
    files : tuple of Path
    realization : ExportRealization
    precision : {"double", "float"}
    saturation : float or None
    fixed_point : FixedPointDesign or None
    """

    name: str
    files: tuple[Path, ...]
    realization: ExportRealization
    precision: str
    saturation: float | None
    fixed_point: FixedPointDesign | None

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary: files, the realization, the fixed-point formats and margins."""
        aw = None
        if self.saturation is not None and self.realization.integrator is not None:
            aw = "conditional integration"
        return {"name": self.name, "files": [str(p) for p in self.files],
                "precision": self.precision, "saturation": self.saturation,
                "anti_windup": aw, "realization": self.realization.summary(),
                "fixed_point": None if self.fixed_point is None else self.fixed_point.summary()}


def realization_of(source: Any, *, h: float | None = None, system: str | None = None
                   ) -> ExportRealization:
    """The realization to export: from a controller file's path, a classical controller
    (its Euler form at ``h``, default 1 ms) or an :class:`ExportRealization` as it is."""
    if isinstance(source, ExportRealization):
        return source
    if isinstance(source, str | Path):
        return from_controller_file(source, h=h)
    return from_classical(source, h=1e-3 if h is None else h, system=system)


def export_c(source: Any, directory: str | Path, name: str, *, float32: bool = False,
             fixed_point: bool = False, saturation: float | None = None,
             ranges: dict | None = None, h: float | None = None,
             horizon_s: float = 10.0, system: str | None = None) -> ExportResult:
    """Write the controller's step as C99: ``NAME.h``/``NAME.c`` (and ``NAME_q.*``).

    Parameters
    ----------
    source : path, controller or ExportRealization
        A controller file (``sysid synth -o``), a proper :class:`ClassicalPosition`
        (Table II gains with its filters), or a realization.
    directory : path
        Created if missing.
    name : str
        A C identifier: types and functions ``name_state``, ``name_step``; macros upper
        case (``NAME_NX``).
    float32 : bool
        Write the step in float arithmetic (default double).
    fixed_point : bool
        Also write ``NAME_q.h`` and ``NAME_q.c``.
    saturation : float, optional
        Clamp the output to ±saturation N·m with conditional integration.
    ranges : dict, optional
        Signal ranges of the fixed-point formats (``fixedpoint.DEFAULT_RANGES``).
    h : float, optional
        The step, s, for a file without a discrete form (or a classical controller).
    horizon_s : float
        The fixed-point bounds' horizon, s.
    system : str, optional
        The system of a classical controller (the ranges' defaults, the noise's plant).

    Returns
    -------
    ExportResult

    Raises
    ------
    ParameterError
        A name that is not a C identifier, a non-positive saturation, a controller without
        a discrete form, a row that does not fit in fixed point.

    References
    ----------
    Remark 3.1 (explicit Euler at h = 1 ms); section IV (dSPACE at 1 kHz over CAN).

    Examples
    --------
    >>> import tempfile
    >>> from sysid.controllers import ClassicalPosition
    >>> from sysid.system.presets import FFB_GAINS
    >>> k = ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0,
    ...                                  reference_derivatives="filtered")
    >>> with tempfile.TemporaryDirectory() as d:
    ...     res = export_c(k, d, "ffb_pid", fixed_point=True, system="ffb")
    ...     [p.name for p in res.files]
    ['ffb_pid.h', 'ffb_pid.c', 'ffb_pid_q.h', 'ffb_pid_q.c']
    """
    from sysid.io.atomic import write_text

    name = check_name(name)
    if saturation is not None and not float(saturation) > 0:
        raise ParameterError(f"--saturation: expected a torque > 0 N*m, got {saturation!r}")
    sat = None if saturation is None else float(saturation)
    r = realization_of(source, h=h, system=system)
    if system is not None and r.system is None:
        import dataclasses

        r = dataclasses.replace(r, system=system)
    precision = "float" if float32 else "double"
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    files = [out / f"{name}.h", out / f"{name}.c"]
    plain = r if sat is not None else r.as_given()  # without a clamp: the file's matrices
    write_text(files[0], c_header(plain, name, precision=precision, saturation=sat))
    write_text(files[1], c_source(plain, name, precision=precision, saturation=sat))
    design = None
    if fixed_point:
        from sysid.controllers.codegen.fixedpoint import c_header_q, c_source_q
        from sysid.system.presets import parameters_for

        plant = parameters_for(r.system) if r.system else None
        design = design_fixed_point(r, ranges=ranges, saturation=sat, horizon_s=horizon_s,
                                    plant=plant)
        files += [out / f"{name}_q.h", out / f"{name}_q.c"]
        write_text(files[2], c_header_q(r, design, name))
        write_text(files[3], c_source_q(r, design, name))
    return ExportResult(name=name, files=tuple(files), realization=r, precision=precision,
                        saturation=sat, fixed_point=design)
