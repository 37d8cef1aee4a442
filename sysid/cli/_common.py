"""Helpers shared by the CLI verbs: JSON output, progress on stderr, argument parsing,
output paths checked before the work starts.

Light at import (the standard library, :mod:`sysid.errors`, :mod:`sysid.progress`): the
verbs' parsers are built from it without numpy; the library is imported inside the
functions that use it.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import sys
import threading
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from sysid.errors import ParameterError
from sysid.progress import Progress


def agreed_json(obj: Any) -> Any:
    """``obj`` with the conventions every verb's JSON shares, wherever they occur.

    Units (the values of ``unit`` keys and of ``units`` maps) in one spelling
    (:func:`unit_spelling`: ``N*m``, ``kg*m^2``, ``N*m*s/rad``); ``stable_up_to`` values
    (J_arm, kg*m^2) a number or None, None meaning stable over the whole range checked
    (:func:`stable_up_to`, :data:`STABLE_UP_TO_NULL`).
    """
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if k == "unit" and isinstance(v, str):
                out[k] = unit_spelling(v)
            elif k == "units" and isinstance(v, dict):
                out[k] = {n: unit_spelling(u) if isinstance(u, str) else agreed_json(u)
                          for n, u in v.items()}
            elif k == "stable_up_to":
                out[k] = ({n: stable_up_to(u) for n, u in v.items()} if isinstance(v, dict)
                          else stable_up_to(v))
            else:
                out[k] = agreed_json(v)
        return out
    if isinstance(obj, list | tuple):
        return [agreed_json(v) for v in obj]
    return obj


def print_json(obj: Any) -> None:
    """Print ``obj`` as JSON on stdout (:func:`sysid.jsonsafe.json_safe`: NaN and inf
    written as null), in the conventions of :func:`agreed_json`."""
    from sysid.jsonsafe import json_safe

    sys.stdout.write(json.dumps(agreed_json(json_safe(obj)), indent=2, allow_nan=False)
                     + "\n")


def parse_float_list(text: str, *, name: str) -> list[float]:
    """Parse ``"0,0.03,0.1"`` into floats; raise ValueError naming the option otherwise."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{name}: expected comma-separated numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise ValueError(f"{name}: expected finite comma-separated numbers, got {text!r}")
    return values


class Stages:
    """A :class:`Progress` bar over named stages, for verbs whose stages are few and long.

    ``next(label)`` finishes the current stage and starts the next one; ``note(text)``
    shows what the current stage is doing (a library function's ``progress`` callback);
    inside ``with stages.ticking():`` the elapsed time of the stage is redrawn twice a
    second, so a stage that cannot report its own progress (one long call) still shows
    that it runs. Drawn only when the bar is (stderr a terminal), as every bar of the CLI.
    """

    def __init__(self, bar: Progress) -> None:
        self.bar = bar
        self.label = bar.label
        self.detail = ""
        self.started = time.perf_counter()
        self._lock = threading.Lock()
        self._ticks = 0

    def _redraw(self, n: int = 0) -> None:
        with self._lock:
            text = self.label
            if self._ticks:  # the bar shows 40 characters: the time before the detail
                text = f"{text} {time.perf_counter() - self.started:.0f} s"
            if self.detail:
                text = f"{text}: {self.detail}"
            self.bar.advance(n, text)

    def next(self, label: str) -> None:
        """The current stage is done (one step of the bar); ``label`` starts."""
        self.label, self.detail, self.started = label, "", time.perf_counter()
        self._redraw(1)

    def start(self, label: str) -> None:
        """``label`` starts without finishing a step (the first stage)."""
        self.label, self.detail, self.started = label, "", time.perf_counter()
        self._redraw(0)

    def note(self, detail: str) -> None:
        """What the current stage is doing now."""
        self.detail = detail
        self._redraw(0)

    def finish(self, label: str = "done") -> None:
        """Every remaining step done."""
        self.label, self.detail = label, ""
        self._redraw(self.bar.total - self.bar.done)

    @contextlib.contextmanager
    def ticking(self, interval_s: float = 0.5) -> Iterator[None]:
        """Redraw the current stage with its elapsed time until the block ends."""
        if not self.bar.enabled:
            yield
            return
        stop = threading.Event()

        def tick() -> None:
            while not stop.wait(interval_s):
                self._redraw(0)

        self._ticks += 1
        thread = threading.Thread(target=tick, name="sysid-progress", daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join()
            self._ticks -= 1


@contextlib.contextmanager
def stages(total: int, first: str) -> Iterator[Stages]:
    """A :class:`Stages` bar of ``total`` steps starting with stage ``first``; completed
    (every step drawn as done) when the block ends without an error."""
    with Progress(total, first) as bar:
        st = Stages(bar)
        st.start(first)
        yield st
        st.finish()


#: Spellings of the newton metre and of kg·m² the project writes as ``N*m`` and
#: ``kg*m^2`` (the spelling of :class:`sysid.system.parameters.SteeringParameters` units
#: and of :data:`sysid.system.model.OUTPUT_UNITS`).
_NEWTON_METRE = re.compile(r"(?<![A-Za-z])N(?:m|\s?[·.]\s?m|\sm)(?![A-Za-z])")
_KG_M2 = re.compile(r"(?<![A-Za-z])kg\s?[*·]?\s?m(?:\^?2|²)(?![0-9A-Za-z])")


def unit_spelling(unit: str) -> str:
    """``unit`` in the one spelling of the JSON outputs: ``N*m``, ``kg*m^2``, ``N*m/rad``.

    >>> unit_spelling("Nm"), unit_spelling("N·m/rad"), unit_spelling("kgm2"), unit_spelling("rad/s")
    ('N*m', 'N*m/rad', 'kg*m^2', 'rad/s')
    """
    text = _KG_M2.sub("kg*m^2", _NEWTON_METRE.sub("N*m", str(unit)))
    return text.replace("·", "*").replace("²", "^2")


def stable_up_to(value: Any) -> float | None:
    """A ``stable_up_to`` J_arm (kg*m^2) for JSON: the number, or None (JSON null) when the
    loop is stable over the whole range checked, J_arm -> infinity included (inf)."""
    if isinstance(value, str):
        if not value.startswith("inf"):
            raise ValueError(f"stable_up_to: expected a number or inf, got {value!r}")
        return None
    if value is None:
        return None
    value = float(value)
    return None if math.isinf(value) and value > 0 else value


#: The meaning of null in ``stable_up_to`` (written beside it in the JSON outputs).
STABLE_UP_TO_NULL = ("null: stable over the whole J_arm range checked, including "
                     "J_arm -> infinity")


def _writable_ancestor(path: Path, option: str, wanted: Path) -> None:
    """The nearest existing ancestor of ``path`` (itself included) is a writable directory."""
    probe = path
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        raise NotADirectoryError(f"{option} {wanted}: {probe} is a file, not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise PermissionError(f"{option} {wanted}: the directory {probe} is not writable")


def scheduler_address(given: str | None) -> str | None:
    """The Dask scheduler of ``--scheduler``, else of ``SYSID_SCHEDULER``, else None (local)."""
    return given or os.environ.get("SYSID_SCHEDULER") or None


def check_output_dir(path: str | os.PathLike, option: str) -> Path:
    """``path`` can be used (or created) as an output directory; raise an OSError otherwise.

    The errors (FileExistsError, NotADirectoryError, PermissionError) carry a one-line
    message that names ``option`` and the path. Nothing is created.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise FileExistsError(f"{option} {p}: exists and is a file, not a directory")
    _writable_ancestor(p, option, p)
    return p


def check_output_file(path: str | os.PathLike, option: str) -> Path:
    """``path`` can be written as a file (an existing file is replaced); raise otherwise.

    A directory at ``path``, a file where one of its parent directories should be or a
    parent that cannot be written raise IsADirectoryError, NotADirectoryError or
    PermissionError with a one-line message naming ``option``. Nothing is created.
    """
    p = Path(path)
    if p.is_dir():
        raise IsADirectoryError(f"{option} {p}: is a directory, expected a file name")
    _writable_ancestor(p.parent, option, p)
    return p


def read_params(path: str | os.PathLike, option: str = "--params"):
    """Read a parameter file, with a one-line error naming it when it is not TOML text."""
    from sysid.io.paramfile import read_parameter_file

    try:
        return read_parameter_file(path)
    except UnicodeDecodeError:
        raise ParameterError(
            f"{option} {path}: expected a parameter file (TOML text, as written by "
            "`sysid fit`), found binary data"
        ) from None


def resolve_system(system: str | None, params_file: str | None):
    """(system, SteeringParameters) from --system and/or --params; a clash is an error."""
    from sysid.system import presets

    if params_file:
        pf = read_params(params_file)
        if system and system != pf.system:
            raise ParameterError(
                f"--system {system} contradicts the parameter file's system {pf.system!r}"
            )
        return pf.system, pf.parameters
    if not system:
        raise ParameterError("give --system {epas,ffb} or --params FILE")
    return system, presets.parameters_for(system)


#: Controller options a gains file may give beside beta0..beta3 (and alpha1p).
GAINS_OPTIONS = ("omega_filter_hz", "reference_derivatives", "reference_filter_T")


def load_gains(text: str) -> Any:
    """The controller of a closed-loop log from ``--gains``: ``epas``/``ffb`` (Table II), or a
    TOML/JSON file holding a controller spec (``type = ...``) or the gains beta0..beta3
    (and alpha1p for static torque feedback) with the options of :data:`GAINS_OPTIONS`.

    Returns a controller object (``epas``/``ffb``) or a spec dict for ``from_spec``, every
    option of the file kept. A ``discretization`` table (``dt`` in s, ``method``
    ``"euler"`` or ``"euler_updated"``), at the top or beside the gains, says how the ECU
    ran the controller; it stays in the spec as ``"discretization"`` for
    :func:`sysid.estimate`, which takes it over the log's metadata.
    """
    from sysid.controllers import ClassicalPosition
    from sysid.system.presets import FFB_OMEGA_FILTER_HZ, gains_for

    if text.lower() in ("epas", "ffb"):
        g = dict(gains_for(text.lower()))
        opts = {"omega_filter_hz": FFB_OMEGA_FILTER_HZ} if text.lower() == "ffb" else {}
        return ClassicalPosition.from_gains(g, **opts)
    path = Path(text)
    if not path.is_file():
        raise FileNotFoundError(f"--gains: file not found: {path}")
    raw = path.read_text(encoding="utf-8")
    try:
        doc = json.loads(raw) if path.suffix.lower() == ".json" else tomllib.loads(raw)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ParameterError(f"--gains {path}: cannot parse ({exc})") from None
    disc = doc.get("discretization")
    if "controller" in doc and isinstance(doc["controller"], dict):
        doc = doc["controller"]
    doc = dict(doc)
    disc = doc.pop("discretization", disc)
    if disc is not None and not isinstance(disc, dict):
        raise ParameterError(f"--gains {path}: discretization: expected a table with dt and "
                             f"method, got {disc!r}")
    if "gains" in doc and isinstance(doc["gains"], dict):
        doc = {**doc.pop("gains"), **doc}
    if "type" not in doc:
        betas = ("beta0", "beta1", "beta2", "beta3")
        if not all(b in doc for b in betas):
            raise ParameterError(
                f"--gains {path}: expected a controller spec with 'type' or the gains "
                f"{betas}, found keys {sorted(doc)}"
            )
        keep = (*betas, *GAINS_OPTIONS) + (("alpha1p",) if "alpha1p" in doc else ())
        doc = {"type": "static_torque_feedback" if "alpha1p" in doc else "classical",
               **{k: doc[k] for k in keep if k in doc}}
    return doc if disc is None else {**doc, "discretization": dict(disc)}


def add_fit_options(p: Any) -> None:
    """The options of one log's fit, shared by ``fit`` and ``batch`` (a parser or a group)."""
    p.add_argument("--signals", metavar="MAP", help="signal map (TOML file) for the logs")
    p.add_argument("--system", choices=("epas", "ffb"),
                   help="system (default: the log's metadata; another one is an error)")
    p.add_argument("--i-mot", type=float, metavar="X", help="known gear ratio i_mot")
    p.add_argument("--band", metavar="F0,F1", help="fit band in Hz (default: the sweep band)")
    p.add_argument("--weighting", choices=("nrmse", "ml"), default="nrmse",
                   help="the cost: nrmse (default), the paper's summed NRMSE over the "
                        "channels; ml, maximum likelihood: each point weighted by the "
                        "inverse noise variance the estimator measured (the efficient "
                        "estimator)")
    p.add_argument("--force", action="store_true",
                   help="fit even when --band lies outside a log's excited band (the result "
                        "is then marked not ok)")
    p.add_argument("--channels", default="G23,G33,G43", metavar="LIST",
                   help="channels in the cost (default G23,G33,G43)")
    p.add_argument("--closed-loop", action="store_true",
                   help="closed-loop log: indirect identification (and the direct fit)")
    p.add_argument("--gains", metavar="FILE",
                   help="controller of a closed-loop log: epas, ffb (Table II) or a TOML/JSON "
                        "spec, see sysid fit --help (default: the log's metadata)")


def fit_arguments(args: Any) -> tuple[tuple[float, float] | None, tuple[str, ...]]:
    """``--band`` and ``--channels`` parsed, and ``--i-mot`` checked (options of
    :func:`add_fit_options`); one-line errors."""
    from sysid.system.model import parse_channel

    band = None
    if args.band:
        b = parse_float_list(args.band, name="--band")
        if len(b) != 2 or not 0 <= b[0] < b[1]:
            raise ParameterError(
                f"--band: expected F0,F1 with 0 <= F0 < F1 Hz, got {args.band!r}")
        band = (b[0], b[1])
    channels = tuple(c.strip() for c in args.channels.split(",") if c.strip())
    if not channels:
        raise ParameterError("--channels: expected a comma-separated list such as G23,G33,G43")
    for c in channels:
        parse_channel(c)
    if args.i_mot is not None and not (args.i_mot > 0 and math.isfinite(args.i_mot)):
        raise ParameterError(f"--i-mot: expected a positive gear ratio, got {args.i_mot}")
    return band, channels
