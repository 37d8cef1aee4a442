"""Controllers from their JSON-safe form: a spec (``to_spec()``) or a controller file.

:func:`from_spec` is how a log's metadata, a ``--gains`` file or a notebook turn
JSON into a controller (``sysid/io`` needs no controller code). It reads both
forms a user holds:

* a spec with a ``"type"`` (``to_spec()`` of any controller, the ``controller``
  of a closed-loop log's metadata);
* the document ``sysid synth`` writes (``json.load`` of a controller file,
  :mod:`sysid.controllers.controller_file`): the implementable continuous
  controller is returned; :func:`~sysid.controllers.load_controller` gives the
  rest of the file (discrete form, γ, orders).

Error messages quote at most one short value (:func:`~sysid.controllers.base.quote`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sysid.controllers.base import Controller, quote
from sysid.controllers.classical import ClassicalPosition, StaticTorqueFeedback, TorquePI
from sysid.controllers.controller_file import ControllerFile
from sysid.controllers.statespace import StateSpaceController
from sysid.errors import ParameterError

__all__ = ["SPEC_TYPES", "from_spec"]

#: Controller class of each spec ``"type"``.
SPEC_TYPES: dict[str, type[Controller]] = {
    "classical": ClassicalPosition,
    "static_torque_feedback": StaticTorqueFeedback,
    "torque_pi": TorquePI,
    "statespace": StateSpaceController,
}


def from_spec(spec: Mapping[str, Any] | ControllerFile) -> Controller:
    """Build a controller from its JSON-safe spec (the inverse of ``to_spec()``).

    Parameters
    ----------
    spec : mapping or ControllerFile
        A spec with a ``"type"`` (one of :data:`SPEC_TYPES`), the JSON document of a
        controller file (what ``sysid synth -o k.json`` writes, e.g.
        ``json.load(open("k.json"))``), or a
        :class:`~sysid.controllers.controller_file.ControllerFile`.

    Returns
    -------
    Controller
        For a controller file its implementable continuous controller (named
        ``"hinf"``).

    Raises
    ------
    ParameterError
        Neither a spec nor a controller file, an unknown type or bad values; the
        message is one line and quotes at most one value, clipped to
        :data:`~sysid.controllers.base.QUOTE_CHARS` characters.

    Examples
    --------
    >>> from sysid.controllers import ClassicalPosition
    >>> c = ClassicalPosition(beta0=8, beta1=5, beta2=0.48, beta3=0.0065)
    >>> from_spec(c.to_spec()) == c
    True
    >>> k = StateSpaceController(A=[[0.0]], B=[[1.0, -1.0, 0, 0]], C=[[2.0]],
    ...                          D=[[5.0, -5.0, -0.1, 0.0]])
    >>> from_spec(ControllerFile(k).to_document()) == k    # a controller file's content
    True
    """
    if isinstance(spec, ControllerFile):
        return spec.controller
    if not isinstance(spec, Mapping):
        raise ParameterError(
            f"controller spec: expected a mapping with a 'type' or a controller file's JSON "
            f"object, got {type(spec).__name__} {quote(spec)}")
    if "type" not in spec:
        if "continuous" in spec:
            return ControllerFile.from_document(spec, source="controller file").controller
        raise ParameterError(
            f"controller spec: expected a 'type' (one of {sorted(SPEC_TYPES)}) or a sysid "
            f"synth controller file (a 'continuous' block); found keys "
            f"{quote(sorted(map(str, spec)))}")
    kind = spec["type"]
    if not isinstance(kind, str) or kind not in SPEC_TYPES:
        raise ParameterError(f"controller spec: unknown type {quote(repr(kind))}; expected one "
                             f"of {sorted(SPEC_TYPES)}")
    return SPEC_TYPES[kind].from_spec(spec)
