"""Time-domain validation of a fitted grey-box model against logs (MATLAB compare/resid).

:func:`validate` simulates the fitted model at the log's rate from the logged inputs
(open loop) or the logged reference through the known controller (closed loop), and
reports per output the fit percentage beside its noise floor, residual whiteness,
the input–residual cross-correlation with a bound for coloured signals, a
frequency-domain residual check, and nonlinearity findings (Coulomb friction with its
level, backlash, even/odd distortion, amplitude dependence). :mod:`sysid.validation.core`
states every choice; :mod:`sysid.validation.stats` holds the tests.
"""

from sysid.validation.core import ChannelValidation, Validation, ValidationSettings, validate
from sysid.validation.plant import LinearPlant, linear_plant

__all__ = ["ChannelValidation", "LinearPlant", "Validation", "ValidationSettings",
           "linear_plant", "validate"]
