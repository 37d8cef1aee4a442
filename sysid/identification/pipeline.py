"""Several steering logs, one fit: the job of ``sysid fit`` (paper section II-B).

:func:`fit_logs` fits one system's logs together with :func:`sysid.fit` and the
default model of the data (:func:`~sysid.identification.fitter.steering_model`).
Open-loop logs (EPAS) give G23, G33, G43 directly; closed-loop logs (FFb) are
fitted through the indirect route, and the closed-loop responses θp/θp,ref and
M_tb/θp,ref are also fitted directly, with the model and the known controller
(:class:`~sysid.identification.routes.ClosedLoopGreyBox`), started at the
indirect optimum and reported beside it. :func:`spread` summarizes per-file fits.

The measured data come from the estimation stage, :func:`sysid.estimate`
(:mod:`sysid.estimation`, where its defaults are stated).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from sysid.errors import FitError
from sysid.identification.data import FitData
from sysid.identification.fitter import DEFAULT_CHANNELS, fit, steering_model
from sysid.identification.result import FitResult
from sysid.identification.routes import (
    STEERING_INPUT_CHANNEL,
    STEERING_LOOP_CHANNELS,
    ClosedLoopGreyBox,
    controller_pair,
)

__all__ = ["DIRECT_CHANNELS", "fit_logs", "spread"]

log = logging.getLogger(__name__)

#: The closed-loop responses of the direct route (per θp,ref).
DIRECT_CHANNELS = ("theta_p/theta_p_ref", "M_tb/theta_p_ref")

def fit_logs(
    logs: Sequence[FitData],
    *,
    channels: Sequence[str] = DEFAULT_CHANNELS,
    band: tuple[float, float] | None = None,
    weighting: str | None = None,
    direct: bool = True,
    fit_c_p: bool | None = None,
    **fit_kwargs: Any,
) -> FitResult:
    """One fit over several logs of one system (costs combined, see :func:`sysid.fit`).

    Parameters
    ----------
    logs : sequence of FitData
        One per log, from :func:`sysid.estimate`; all open loop or all closed loop.
    channels : sequence of str
        Channels in the cost (default G23, G33, G43).
    band : (f0, f1) Hz, optional
        Fit band; default each log's band.
    weighting : str, optional
        As in :func:`sysid.fit`.
    direct : bool
        Closed-loop logs: also fit θp/θp,ref and M_tb/θp,ref directly with the model
        and the known controller, started at the indirect optimum; reported in
        ``result.direct``.
    fit_c_p : bool, optional
        Fit the rack stiffness c_p; default as
        :func:`~sysid.identification.fitter.steering_model` decides (EPAS open-loop
        logs without a logged rack torque M_d).
    **fit_kwargs
        Further options of :func:`sysid.fit`.

    Returns
    -------
    FitResult

    Raises
    ------
    FitError
        No logs, logs of different systems or gear ratios, open- and closed-loop
        logs mixed, or the fit itself fails.

    References
    ----------
    Section II-B; eq. (1)–(2).
    """
    if not logs:
        raise FitError("fit_logs: no logs")
    model = steering_model(logs, fit_c_p=fit_c_p)
    kinds = {lg.closed is None for lg in logs}
    if len(kinds) != 1:
        raise FitError("fit_logs: mixing open- and closed-loop logs; fit them separately")
    method = "open_loop" if logs[0].closed is None else "indirect"
    result = fit(list(logs), model=model, channels=channels, band=band, weighting=weighting,
                 system=logs[0].system, method=method, **fit_kwargs)
    if method == "indirect" and direct:
        specs = {repr(lg.controller.to_spec()) for lg in logs}
        if len(specs) == 1:
            start = model.with_specs(**{n: {"initial": result.values[n]} for n in result.free})
            how = logs[0].info["controller_discretization"]
            pair = controller_pair(logs[0].controller, dt=how["dt"], method=how["method"])
            cl = ClosedLoopGreyBox(plant=start, pair=pair,
                                   names_out=(*STEERING_LOOP_CHANNELS.values(),
                                              STEERING_INPUT_CHANNEL))
            try:
                d = fit([lg.closed for lg in logs], model=cl, channels=DIRECT_CHANNELS, band=band,
                        weighting=weighting, system=logs[0].system, method="closed_loop_direct",
                        n_random=0, **fit_kwargs)
            except FitError as exc:
                log.warning("direct closed-loop fit failed: %s", exc)
            else:
                result = dataclasses.replace(result, direct=d)
    return result


def spread(results: Sequence[FitResult]) -> dict[str, Any]:
    """Spread of per-file fits: mean, std and relative std of every parameter.

    Parameters
    ----------
    results : sequence of FitResult
        Fits of one system, one per log.

    Returns
    -------
    dict
        ``{name: {"mean", "std", "rel_std", "min", "max"}}`` (std NaN for one fit).
    """
    if not results:
        return {}
    out = {}
    for name in results[0].values:
        vals = np.array([r.values[name] for r in results], dtype=float)
        mean = float(vals.mean())
        std = float(vals.std(ddof=1)) if vals.size > 1 else math.nan
        out[name] = {"mean": mean, "std": std,
                     "rel_std": std / abs(mean) if mean else math.nan,
                     "min": float(vals.min()), "max": float(vals.max())}
    return out
