"""The controller file of ``sysid synth`` (JSON): written and read here, and nowhere else.

A controller file holds an implementable controller on [θp,ref, θp, ωp, M_tb] → M_mot
(section III-B: the reduced K0 with the integrator and W_f inside), its explicit Euler
form at step h (Remark 3.1) and the full-order controller, with what the synthesis
knows of it::

    {
      "inputs": ["theta_p_ref", "theta_p", "omega_p", "M_tb"], "outputs": ["M_mot"],
      "system": "epas",
      "continuous": {"A": [[...]], "B": [[...]], "C": [[...]], "D": [[...]]},
      "discrete": {"dt": 0.001, "A": ..., "B": ..., "C": ..., "D": ...},
      "full_order": {"A": ..., "B": ..., "C": ..., "D": ...},
      "gamma_design": 5.68, "gamma_achieved": 5.68, "order_full": 13, "order": 5,
      "reduction_error": 0.045, "reduction_error_hz": 9.8, "weights": "tuned",
      "robust": {"sigma": 2.0, "design_plants": 7, "verified_samples": 2000, ...}
    }

``robust`` (a design over the fitted uncertainty, ``sysid synth --robust-to-fit``) is a
flat object of numbers and strings: what it was designed on and how it was verified
(:class:`sysid.robustness.design.RobustDesign`).

Only ``inputs`` (if given, as above) and ``continuous`` are required; every other key
may be absent or ``null``. Keys the reader does not know are an error, so that what is
read is exactly what :func:`write_controller` writes.

:func:`load_controller` returns a frozen :class:`ControllerFile` whose ``controller``
goes straight into :func:`sysid.system.loops.close_loop` and :mod:`sysid.analysis`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sysid.controllers.base import QUOTE_CHARS, quote
from sysid.controllers.statespace import INPUTS, StateSpaceController
from sysid.controllers.synthesis import HinfSynthesis
from sysid.controllers.weights import HinfWeights, paper_weights, tuned_weights
from sysid.errors import ParameterError
from sysid.io.atomic import atomic_path, write_text
from sysid.system.presets import SYSTEMS

__all__ = ["OUTPUTS", "ControllerFile", "load_controller", "write_controller",
           "write_controller_mat"]

#: The controller's output.
OUTPUTS = ("M_mot",)
#: Top-level keys of a controller file, in the order they are written.
KEYS = ("inputs", "outputs", "system", "continuous", "discrete", "full_order", "gamma_design",
        "gamma_achieved", "order_full", "order", "reduction_error", "reduction_error_hz",
        "weights", "robust")
#: Weight sets the reader can rebuild from their name and the system.
NAMED_WEIGHTS = {"paper": paper_weights, "tuned": tuned_weights}


@dataclass(frozen=True, eq=False)
class ControllerFile:
    """A controller file's content (see the module docstring for the format).

    Attributes
    ----------
    controller : StateSpaceController
        The implementable (reduced) controller, continuous, named ``"hinf"`` when read.
    full_order : StateSpaceController or None
        The full-order implementable controller.
    discrete : tuple of ndarray or None
        (A_d, B_d, C_d, D_d): the explicit Euler form of ``controller`` at ``h``.
    h : float or None
        Euler step of ``discrete``, s.
    system : {"epas", "ffb"} or None
        The system the controller was designed for.
    gamma_design, gamma_achieved : float or None
        γ certified by the synthesis, and the closed-loop H∞ norm recomputed on the
        plant without regularization.
    order, order_full : int or None
        States of K0, reduced and full (the implementable controllers have two more).
    reduction_error, reduction_error_hz : float or None
        ‖G_c − G_c^a‖∞ of θp/θp,ref at J_arm = 0.03 kg·m² against the full-order
        controller, and the frequency of that peak, Hz.
    weights : str
        Name of the weight set of the design (``"tuned"``, ``"paper"`` …), "" if unknown.
    robust : mapping or None
        For a design over the fitted uncertainty: the design set and the verification on
        fresh samples (numbers and strings).
    source : str
        Where the content came from (the file's name when read); not written.

    Examples
    --------
    >>> k = StateSpaceController(A=[[0.0]], B=[[1.0, -1.0, 0, 0]], C=[[2.0]],
    ...                          D=[[5.0, -5.0, -0.1, 0.0]])
    >>> cf = ControllerFile(k, gamma_design=2.5, weights="paper", system="epas")
    >>> ControllerFile.from_document(cf.to_document()).summary()["gamma_design"]
    2.5
    """

    controller: StateSpaceController
    full_order: StateSpaceController | None = None
    discrete: tuple[np.ndarray, ...] | None = None
    h: float | None = None
    system: str | None = None
    gamma_design: float | None = None
    gamma_achieved: float | None = None
    order: int | None = None
    order_full: int | None = None
    reduction_error: float | None = None
    reduction_error_hz: float | None = None
    weights: str = ""
    robust: Mapping[str, Any] | None = None
    source: str = ""

    def __post_init__(self) -> None:
        for key in ("controller", "full_order"):
            value = getattr(self, key)
            if not (value is None and key == "full_order") and not isinstance(
                    value, StateSpaceController):
                raise ParameterError(
                    f"{key}: expected a StateSpaceController, got {type(value).__name__}")
        if self.system is not None and self.system not in SYSTEMS:
            raise ParameterError(f"system: expected one of {SYSTEMS} or None, "
                                 f"got {_clip(self.system)}")
        if (self.discrete is None) != (self.h is None):
            raise ParameterError("discrete and h: expected both or neither")
        if self.discrete is not None:
            object.__setattr__(self, "discrete", _discrete(self.discrete, self.controller.order))
            h = _finite_or_none(self.h, "h")
            if h is None or not h > 0:
                raise ParameterError(f"h: expected a finite step > 0 s, got {_clip(self.h)}")
            object.__setattr__(self, "h", h)
        for key in ("gamma_design", "gamma_achieved", "reduction_error", "reduction_error_hz"):
            object.__setattr__(self, key, _finite_or_none(getattr(self, key), key))
        for key in ("order", "order_full"):
            value = getattr(self, key)
            if value is not None:
                if isinstance(value, bool) or int(value) != value or value < 0:
                    raise ParameterError(f"{key}: expected a whole number >= 0, "
                                         f"got {_clip(value)}")
                object.__setattr__(self, key, int(value))
        object.__setattr__(self, "weights", str(self.weights))
        if self.robust is not None:
            if not isinstance(self.robust, Mapping) or not all(
                    isinstance(v, str | int | float | bool) or v is None
                    for v in self.robust.values()):
                raise ParameterError(f"robust: expected an object of numbers and strings, "
                                     f"got {_clip(self.robust)}")
            from types import MappingProxyType

            object.__setattr__(self, "robust", MappingProxyType(dict(self.robust)))

    # -- conversion --------------------------------------------------------------------------
    @classmethod
    def from_synthesis(cls, synthesis: HinfSynthesis, *, system: str | None = None,
                       source: str = "") -> ControllerFile:
        """The file's content for a :class:`~sysid.controllers.synthesis.HinfSynthesis`.

        A non-finite reduction error (an unstable error system) is recorded as unknown.
        """
        return cls(
            controller=synthesis.controller, full_order=synthesis.controller_full,
            discrete=tuple(synthesis.discrete), h=synthesis.h, system=system,
            gamma_design=synthesis.gamma_design, gamma_achieved=synthesis.gamma_achieved,
            order=synthesis.order, order_full=synthesis.order_full,
            reduction_error=_finite_or_none(synthesis.reduction_error),
            reduction_error_hz=_finite_or_none(synthesis.reduction_error_hz),
            weights=synthesis.weights.name, source=source,
        )

    def to_document(self) -> dict[str, Any]:
        """The JSON document (plain lists and numbers; unknown values left out)."""
        doc: dict[str, Any] = {"inputs": list(INPUTS), "outputs": list(OUTPUTS),
                               "system": self.system,
                               "continuous": _block(self.controller)}
        if self.discrete is not None:
            doc["discrete"] = {"dt": self.h, **{k: m.tolist() for k, m in
                                                zip("ABCD", self.discrete, strict=True)}}
        if self.full_order is not None:
            doc["full_order"] = _block(self.full_order)
        doc.update({"gamma_design": self.gamma_design, "gamma_achieved": self.gamma_achieved,
                    "order_full": self.order_full, "order": self.order,
                    "reduction_error": self.reduction_error,
                    "reduction_error_hz": self.reduction_error_hz,
                    "weights": self.weights or None,
                    "robust": None if self.robust is None else dict(self.robust)})
        return {k: doc[k] for k in KEYS if doc.get(k) is not None}

    @classmethod
    def from_document(cls, doc: Any, *, source: str = "") -> ControllerFile:
        """Parse a controller file's JSON document.

        Raises
        ------
        ParameterError
            If it is not such a document; the message names the key and quotes at
            most one value, clipped.
        """
        where = source or "controller file"
        if not isinstance(doc, Mapping):
            raise ParameterError(f"{where}: expected a JSON object (a sysid synth controller "
                                 f"file), found {type(doc).__name__}")
        if _names(doc, "inputs", INPUTS) != INPUTS or "continuous" not in doc:
            raise ParameterError(
                f"{where}: expected a sysid synth controller file with inputs {list(INPUTS)} "
                f"and a 'continuous' block, found keys {_clip(sorted(map(str, doc)))}")
        if _names(doc, "outputs", OUTPUTS) != OUTPUTS:
            raise ParameterError(f"{where}: outputs: expected {list(OUTPUTS)}, found "
                                 f"{_clip(doc['outputs'])}")
        unknown = sorted(str(k) for k in doc if k not in KEYS)
        if unknown:
            raise ParameterError(f"{where}: unknown keys {_clip(unknown)}; expected some of "
                                 f"{list(KEYS)}")
        weights = doc.get("weights")
        if weights is not None and not isinstance(weights, str):
            raise ParameterError(f"{where}: weights: expected the name of a weight set, "
                                 f"found {_clip(weights)}")
        discrete, h = None, None
        if doc.get("discrete") is not None:
            block = _mapping(doc["discrete"], "discrete", where)
            if "dt" not in block:
                raise ParameterError(f"{where}: block 'discrete' lacks its step 'dt'")
            discrete = tuple(_array(block, k, "discrete", where) for k in "ABCD")
            h = _number(block, "dt", where)
        label = f"H-inf ({weights or 'unnamed'} weights"
        try:
            return cls(
                controller=_controller(doc["continuous"], "continuous", where, "hinf",
                                       f"{label}, {doc.get('order', '?')} states)"),
                full_order=None if doc.get("full_order") is None else _controller(
                    doc["full_order"], "full_order", where, "hinf_full",
                    f"{label}, full order)"),
                discrete=discrete, h=h, system=doc.get("system"),
                gamma_design=_number(doc, "gamma_design", where),
                gamma_achieved=_number(doc, "gamma_achieved", where),
                order=_number(doc, "order", where),
                order_full=_number(doc, "order_full", where),
                reduction_error=_number(doc, "reduction_error", where),
                reduction_error_hz=_number(doc, "reduction_error_hz", where),
                weights=weights or "", robust=doc.get("robust"), source=source,
            )
        except ParameterError as exc:
            if str(exc).startswith(where):
                raise
            raise ParameterError(f"{where}: {_first_line(exc)}") from None

    # -- views -------------------------------------------------------------------------------
    def design_weights(self, system: str | None = None) -> HinfWeights | None:
        """The weights of the design, where the name says which (``"paper"``, ``"tuned"``).

        Parameters
        ----------
        system : str, optional
            The system to take them for when the file does not name one.

        Returns
        -------
        HinfWeights or None
            None for other weight sets (their values are not in the file) or without a
            system.
        """
        key = self.system or system
        make = NAMED_WEIGHTS.get(self.weights)
        return None if make is None or key is None else make(key)

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary (no matrices)."""
        return {
            "gamma_design": self.gamma_design, "gamma_achieved": self.gamma_achieved,
            "order": self.order, "order_full": self.order_full,
            "implementable_states": self.controller.order,
            "reduction_error": self.reduction_error,
            "reduction_error_hz": self.reduction_error_hz, "weights": self.weights,
            "source": self.source, "system": self.system, "h": self.h,
            "robust": None if self.robust is None else dict(self.robust),
        }


def write_controller(path: str | os.PathLike, design: HinfSynthesis | ControllerFile |
                     StateSpaceController, *, system: str | None = None) -> ControllerFile:
    """Write a controller file (JSON, atomically).

    Parameters
    ----------
    path : path-like
    design : HinfSynthesis, ControllerFile or StateSpaceController
        A synthesis (everything it knows is written), a file's content, or a bare
        controller (only its matrices are written).
    system : str, optional
        The system of a synthesis or a bare controller.

    Returns
    -------
    ControllerFile
        What was written (``source`` the file's name).

    Examples
    --------
    >>> import tempfile
    >>> k = StateSpaceController(A=[[0.0]], B=[[1.0, -1.0, 0, 0]], C=[[2.0]],
    ...                          D=[[5.0, -5.0, -0.1, 0.0]])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = write_controller(f"{d}/k.json", k, system="epas")
    ...     load_controller(f"{d}/k.json").controller == k
    True
    """
    name = Path(path).name
    if isinstance(design, HinfSynthesis):
        content = ControllerFile.from_synthesis(design, system=system, source=name)
    elif isinstance(design, StateSpaceController):
        content = ControllerFile(design, system=system, source=name)
    elif isinstance(design, ControllerFile):
        content = design
    else:
        raise ParameterError("write_controller: expected a HinfSynthesis, ControllerFile or "
                             f"StateSpaceController, got {type(design).__name__}")
    write_text(path, json.dumps(content.to_document(), indent=2, allow_nan=False) + "\n")
    return content


def load_controller(path: str | os.PathLike) -> ControllerFile:
    """Read a controller file written by :func:`write_controller` (``sysid synth -o``).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    ControllerFile
        ``source`` is the file's name.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    ParameterError
        If it is not a controller file; the message is one line and quotes at most
        one line of the file.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"controller file not found: {p}")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ParameterError(f"{p}: not a JSON controller file (not UTF-8 text)") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        lines = text.splitlines()
        line = lines[exc.lineno - 1] if 0 < exc.lineno <= len(lines) else ""
        raise ParameterError(f"{p}: not a JSON controller file ({exc.msg}, line {exc.lineno}: "
                             f"{_clip(line.strip())})") from None
    return ControllerFile.from_document(doc, source=p.name)


def write_controller_mat(path: str | os.PathLike, content: ControllerFile) -> None:
    """Write the controller as a MATLAB ``.mat`` file (Simulink/dSPACE), atomically.

    Variables: ``A B C D`` (continuous), ``Ad Bd Cd Dd dt`` (Euler), ``A_full B_full
    C_full D_full``, ``gamma_design``, ``gamma_achieved`` (NaN if unknown), ``inputs``,
    ``weights``.

    Raises
    ------
    ParameterError
        If ``content`` lacks the discrete or the full-order form.
    """
    import scipy.io

    if content.discrete is None or content.full_order is None:
        raise ParameterError("write_controller_mat: expected the discrete and the full-order "
                             "controller (a synthesis result)")
    c, full = content.controller, content.full_order
    mat: dict[str, Any] = {k: np.asarray(getattr(c, k)) for k in "ABCD"}
    mat.update({f"{k}d": m for k, m in zip("ABCD", content.discrete, strict=True)})
    mat["dt"] = content.h
    mat.update({f"{k}_full": np.asarray(getattr(full, k)) for k in "ABCD"})
    mat.update({"gamma_design": _nan_if_none(content.gamma_design),
                "gamma_achieved": _nan_if_none(content.gamma_achieved),
                "inputs": np.array(list(INPUTS), dtype=object), "weights": content.weights})
    with atomic_path(path) as tmp:
        scipy.io.savemat(str(tmp), mat)


# -- helpers ---------------------------------------------------------------------------------
def _block(c: StateSpaceController) -> dict[str, Any]:
    return {k: np.asarray(getattr(c, k)).tolist() for k in "ABCD"}


def _discrete(mats: Any, n: int) -> tuple[np.ndarray, ...]:
    """(A_d, B_d, C_d, D_d) as read-only float arrays of the controller's shapes."""
    shapes = ((n, n), (n, 4), (1, n), (1, 4))
    if len(mats) != 4:
        raise ParameterError(f"discrete: expected (A_d, B_d, C_d, D_d), got {len(mats)} items")
    out = []
    for key, m, shape in zip("ABCD", mats, shapes, strict=True):
        a = np.array(m, dtype=float)
        if a.size == 0 and 0 in shape:
            a = a.reshape(shape)
        if a.shape != shape or not np.all(np.isfinite(a)):
            raise ParameterError(f"discrete: {key}: expected finite {shape} (the continuous "
                                 f"controller's shape), got {a.shape}")
        a.setflags(write=False)
        out.append(a)
    return tuple(out)


def _finite_or_none(value: Any, name: str = "value") -> float | None:
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: expected a number or None, got {_clip(value)}") from None
    return v if math.isfinite(v) else None


def _nan_if_none(value: float | None) -> float:
    return math.nan if value is None else value


def _mapping(value: Any, key: str, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ParameterError(f"{where}: {key}: expected a block {{A, B, C, D}}, found "
                             f"{_clip(value)}")
    return value


def _array(block: Mapping[str, Any], key: str, name: str, where: str) -> np.ndarray:
    try:
        return np.array(block[key], dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{where}: block {name!r}: {key} is not a matrix of numbers "
                             f"({_clip(block[key])})") from None


def _controller(value: Any, key: str, where: str, name: str, label: str
                ) -> StateSpaceController:
    block = _mapping(value, key, where)
    missing = [k for k in "ABCD" if k not in block]
    if missing:
        raise ParameterError(f"{where}: block {key!r} lacks matrices {missing}")
    mats = {k: _array(block, k, key, where) for k in "ABCD"}
    try:
        return StateSpaceController(**mats, name=name, label=label)
    except ParameterError as exc:
        raise ParameterError(f"{where}: block {key!r}: {_first_line(exc)}") from None


def _number(doc: Mapping[str, Any], key: str, where: str) -> float | int | None:
    value = doc.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{where}: {key}: expected a number or null, found {_clip(value)}")
    return value


def _names(doc: Mapping[str, Any], key: str, default: tuple[str, ...]) -> tuple[Any, ...]:
    value = doc.get(key, default)
    return tuple(value) if isinstance(value, list | tuple) else (value,)


def _first_line(exc: Exception) -> str:
    """The first line of an error's message, clipped (a nested message quotes a value too)."""
    text = str(exc)
    return _clip(text.splitlines()[0], 3 * QUOTE_CHARS) if text else type(exc).__name__


def _clip(value: Any, n: int = QUOTE_CHARS) -> str:
    """``repr`` of a value on one line, at most ``n`` characters (:func:`quote`)."""
    return quote(value, n)
