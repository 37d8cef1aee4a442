"""The controllers the report compares, their legend labels, and its H∞ design.

``classical`` (eq. 3, Table II, ideal), ``torque_feedback`` (eq. 5, α1' < 0),
``torque_feedback_pos`` (α1' > 0) and, when a design is given, ``hinf`` (section
III-B); the keys are those of :mod:`sysid.plots.style`. The α1' < 0 of the FFb is
not in the paper: :func:`sysid.controllers.classical.choose_negative_alpha1p`
picks it by Proposition 3.1 and eq. (6).
"""

from __future__ import annotations

from collections.abc import Mapping

from sysid.controllers.base import Controller
from sysid.controllers.classical import (
    Alpha1pChoice,
    ClassicalPosition,
    StaticTorqueFeedback,
    choose_negative_alpha1p,
)
from sysid.controllers.controller_file import ControllerFile
from sysid.controllers.statespace import StateSpaceController
from sysid.controllers.synthesis import default_hinf_synthesis
from sysid.errors import ParameterError, SysidError
from sysid.io.paramfile import ParameterFile
from sysid.system.parameters import SteeringParameters
from sysid.system.presets import gains_for

__all__ = ["EPAS_POSITIVE_ALPHA1P", "HINF_LABEL", "controller_labels", "report_controllers",
           "report_key", "synthesize_for_report"]

#: Positive static torque feedback of section IV-B for the EPAS (Fig. 8a).
EPAS_POSITIVE_ALPHA1P = 0.175
#: Legend text of the H∞ controller.
HINF_LABEL = r"$H_\infty$ $G_{c_{1,H_\infty}}$"


def report_controllers(system: str, params: SteeringParameters, *,
                       alpha1p_negative: float | None = None,
                       hinf: ControllerFile | None = None,
                       ) -> tuple[dict[str, Controller], Alpha1pChoice]:
    """The controllers compared in the report, keyed as in :mod:`sysid.plots.style`.

    Parameters
    ----------
    system : {"epas", "ffb"}
    params : SteeringParameters
    alpha1p_negative : float, optional
        α1' < 0 of ``torque_feedback``; default Table II where it is negative (EPAS),
        else :func:`~sysid.controllers.classical.choose_negative_alpha1p` (FFb).
    hinf : ControllerFile, optional
        The H∞ design; its controller is compared as ``hinf``.

    Returns
    -------
    (dict, Alpha1pChoice)
        ``classical``, ``torque_feedback``, ``torque_feedback_pos`` (α1' > 0: Table II
        for the FFb, 0.175 of section IV-B for the EPAS) and ``hinf`` if given; and
        how α1' < 0 was chosen. The torque PI is not a position controller and is only
        in Fig. 3.

    Raises
    ------
    ParameterError
        If ``alpha1p_negative`` is not negative.

    References
    ----------
    Eq. (3), (5); Table II; Proposition 3.1; section IV-B.

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> ctrls, choice = report_controllers("epas", EPAS)
    >>> list(ctrls), choice.source
    (['classical', 'torque_feedback', 'torque_feedback_pos'], 'Table II')
    """
    gains = dict(gains_for(system))
    if alpha1p_negative is not None:
        a = float(alpha1p_negative)
        if not a < 0:
            raise ParameterError(f"alpha1p_negative: expected < 0, got {a}")
        choice = Alpha1pChoice.fixed(a, params, "given")
    elif gains["alpha1p"] < 0:
        choice = Alpha1pChoice.fixed(gains["alpha1p"], params, "Table II")
    else:
        choice = choose_negative_alpha1p(params, gains)
    pos = gains["alpha1p"] if gains["alpha1p"] > 0 else EPAS_POSITIVE_ALPHA1P
    out: dict[str, Controller] = {
        "classical": ClassicalPosition.from_gains(gains),
        "torque_feedback": StaticTorqueFeedback.from_gains(gains, alpha1p=choice.value),
        "torque_feedback_pos": StaticTorqueFeedback.from_gains(gains, alpha1p=pos),
    }
    if hinf is not None:
        c = hinf.controller
        out["hinf"] = StateSpaceController(A=c.A, B=c.B, C=c.C, D=c.D, name="hinf",
                                           label=HINF_LABEL)
    return out, choice


def report_key(controller: Controller) -> str:
    """The report's key of a controller found in a closed-loop log (Fig. 8 measured)."""
    if isinstance(controller, StaticTorqueFeedback):
        return "torque_feedback" if controller.alpha1p < 0 else "torque_feedback_pos"
    if isinstance(controller, ClassicalPosition):
        return "classical"
    return "hinf"


def controller_labels(controllers: Mapping[str, Controller]) -> dict[str, str]:
    """Legend labels naming each controller and its torque-feedback gain.

    Examples
    --------
    >>> from sysid.system.presets import EPAS_GAINS
    >>> controller_labels({"torque_feedback": StaticTorqueFeedback.from_gains(EPAS_GAINS)})
    {'torque_feedback': "static torque feedback $G_{c_1}$, $\\\\alpha_1'$ = -0.0175"}
    """
    labels = {}
    for key, c in controllers.items():
        if key == "classical":
            labels[key] = "classical $G_{c_0}$"
        elif isinstance(c, StaticTorqueFeedback):
            labels[key] = f"static torque feedback $G_{{c_1}}$, $\\alpha_1'$ = {c.alpha1p:+.4g}"
        elif key == "hinf":
            labels[key] = HINF_LABEL
        else:
            labels[key] = c.label
    return labels


def synthesize_for_report(parameter_file: ParameterFile
                          ) -> tuple[ControllerFile | None, str | None]:
    """The H∞ design of the report: the default synthesis of ``sysid synth`` (cached).

    Parameters
    ----------
    parameter_file : ParameterFile

    Returns
    -------
    (ControllerFile or None, str or None)
        The design, or None and the one-line reason why there is none (a synthesis
        that failed with a typed error).

    References
    ----------
    Section III-B.
    """
    system = parameter_file.system
    try:
        result = default_hinf_synthesis(system, parameter_file.parameters)
    except SysidError as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return None, f"H-infinity synthesis failed: {reason}"
    return ControllerFile.from_synthesis(result, system=system,
                                         source="synthesized for this report"), None
