"""The 2-DOF steering model of the paper (section II-A, eq. 1–2).

States x = [θs, ωs, θp, ωp], inputs [M_arm, M_d, M_mot], outputs
y = [ωs, θp, ωp, M_tb]; ``G_ij`` is input j (1 M_arm, 2 M_d, 3 M_mot) to
output i (1 ωs, 2 θp, 3 ωp, 4 M_tb).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sysid.errors import ParameterError
from sysid.system.parameters import SteeringParameters

INPUTS = ("M_arm", "M_d", "M_mot")
OUTPUTS = ("omega_s", "theta_p", "omega_p", "M_tb")
STATES = ("theta_s", "omega_s", "theta_p", "omega_p")
OUTPUT_UNITS = {"omega_s": "rad/s", "theta_p": "rad", "omega_p": "rad/s", "M_tb": "N*m"}
INPUT_UNITS = {"M_arm": "N*m", "M_d": "N*m", "M_mot": "N*m"}

_CHANNEL = re.compile(r"^G([1-4])([1-3])$")


def parse_channel(channel: str) -> tuple[int, int]:
    """``"G43"`` -> (3, 2): zero-based (output, input) indices.

    >>> parse_channel("G23")
    (1, 2)
    """
    match = _CHANNEL.match(str(channel))
    if match is None:
        raise ParameterError(
            f"channel: expected 'Gij' with output i in 1..4 (omega_s, theta_p, omega_p, M_tb) "
            f"and input j in 1..3 (M_arm, M_d, M_mot), got {channel!r}"
        )
    return int(match.group(1)) - 1, int(match.group(2)) - 1


def channel_units(channel: str) -> str:
    """FRF unit of a channel, e.g. ``"G33"`` -> ``"(rad/s)/(N*m)"``."""
    i, j = parse_channel(channel)
    out = OUTPUT_UNITS[OUTPUTS[i]]
    inp = INPUT_UNITS[INPUTS[j]]
    return "N*m/(N*m)" if out == inp else f"({out})/({inp})"


def check_freq_hz(freq_hz: object) -> np.ndarray:
    """Validate a frequency grid: 1-D, finite, strictly positive (Hz)."""
    f = np.asarray(freq_hz, dtype=float)
    if f.ndim == 0:
        f = f.reshape(1)
    if f.ndim != 1 or f.size == 0:
        raise ParameterError(f"freq_hz: expected a non-empty 1-D array, got shape {f.shape}")
    if not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ParameterError(
            "freq_hz: expected finite frequencies > 0 Hz (the free steering has a pole at 0 Hz)"
        )
    return f


def plant_matrices(
    params: SteeringParameters, p: float, *, c_p: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of eq. (2) with the wheel-side inertia given as p = 1/(J_s + J_arm).

    p = 0 is the limit J_arm → ∞ of Remark 3.2 (the wheel held by the driver's
    inertia); B has the columns [M_arm, M_d, M_mot].
    """
    c, k = params.c_tb, params.k_tb
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-c * p, -(params.b_s + k) * p, c * p, k * p],
            [0.0, 0.0, 0.0, 1.0],
            [c / params.J_p, k / params.J_p, -(c + c_p) / params.J_p,
             -(params.b_p + k) / params.J_p],
        ]
    )
    B = np.array(
        [
            [0.0, 0.0, 0.0],
            [p, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, -1.0 / params.J_p, params.i_mot / params.J_p],
        ]
    )
    return A, B


def measurement_matrix(params: SteeringParameters) -> np.ndarray:
    """Rows of the measured outputs [θp, ωp, M_tb] over x = [θs, ωs, θp, ωp]."""
    c, k = params.c_tb, params.k_tb
    return np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0], [c, k, -c, -k]])


@dataclass(frozen=True)
class SteeringModel:
    """The linear 2-DOF steering model, eq. (1)–(2), with a coupled arm inertia and rack stiffness.

    Parameters
    ----------
    params : SteeringParameters
        Physical parameters (Table I).
    J_arm : float, default 0
        Driver arm inertia coupled to the steering wheel, kg·m² (adds to J_s).
    c_p : float, default 0
        Rack (environment) stiffness translated to the pinion, N·m/rad: the
        disturbance torque becomes M_d = c_p·θp + M_d,ext (section II-C).

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> m = SteeringModel(EPAS)
    >>> m.frequency_response([1.0], channels=("G43",)).shape
    (1, 1)
    """

    params: SteeringParameters
    J_arm: float = 0.0
    c_p: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.params, SteeringParameters):
            raise ParameterError(
                f"params: expected SteeringParameters, got {type(self.params).__name__}"
            )
        for name in ("J_arm", "c_p"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0:
                raise ParameterError(f"{name}: expected a finite value >= 0, got {value!r}")
            object.__setattr__(self, name, value)

    # -- matrices ---------------------------------------------------------------------------
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) of eq. (2): x = [θs, ωs, θp, ωp], u = [M_arm, M_d, M_mot]."""
        A, B = plant_matrices(self.params, 1.0 / (self.params.J_s + self.J_arm), c_p=self.c_p)
        C = np.vstack([[0.0, 1.0, 0.0, 0.0], measurement_matrix(self.params)])
        return A, B, C, np.zeros((4, 3))

    def state_space(self):
        """The model as a ``control.StateSpace`` with named states, inputs and outputs."""
        import control

        A, B, C, D = self.matrices()
        return control.ss(
            A, B, C, D, states=list(STATES), inputs=list(INPUTS), outputs=list(OUTPUTS),
            name="steering",
        )

    # -- frequency response -----------------------------------------------------------------
    def response_matrix(self, freq_hz: Sequence[float] | np.ndarray) -> np.ndarray:
        """Complex response of every channel, shape (4 outputs, 3 inputs, n_freq).

        Evaluated in closed form from the 2×2 mechanical impedance matrix
        (eq. 1 in the Laplace domain), vectorized over the grid: no per-frequency
        loop and no transfer-function polynomials, so lightly damped modes keep
        their digits.
        """
        f = check_freq_hz(freq_hz)
        s = 2j * np.pi * f
        p = self.params
        Z_s = (p.J_s + self.J_arm) * s**2 + p.b_s * s
        Z_p = p.J_p * s**2 + p.b_p * s + self.c_p
        Z_tb = p.k_tb * s + p.c_tb
        det = Z_s * Z_p + Z_tb * (Z_s + Z_p)
        # theta = M^-1 F with M = [[Z_s + Z_tb, -Z_tb], [-Z_tb, Z_p + Z_tb]]
        inv = np.empty((2, 2, f.size), dtype=complex)
        inv[0, 0] = (Z_p + Z_tb) / det
        inv[0, 1] = Z_tb / det
        inv[1, 0] = Z_tb / det
        inv[1, 1] = (Z_s + Z_tb) / det
        # generalized forces of the inputs on (theta_s, theta_p): M_arm, M_d, M_mot
        force = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, p.i_mot]])
        theta = np.einsum("abf,bj->ajf", inv, force)  # (2, 3, n_freq)
        out = np.empty((4, 3, f.size), dtype=complex)
        out[0] = s * theta[0]
        out[1] = theta[1]
        out[2] = s * theta[1]
        # the twist θs − θp in closed form ([Z_p, −Z_s]/det per generalized force), not as a
        # difference of two nearly equal angles: M_tb keeps its digits at low frequency
        twist = (Z_p[None, :] * force[0][:, None] - Z_s[None, :] * force[1][:, None]) / det
        out[3] = Z_tb * twist
        return out

    def frequency_response(
        self, freq_hz: Sequence[float] | np.ndarray, channels: Sequence[str] = ("G23", "G33", "G43")
    ) -> np.ndarray:
        """Complex response of the named channels, shape (len(channels), n_freq).

        Parameters
        ----------
        freq_hz : array_like
            Frequencies in Hz, all > 0.
        channels : sequence of str
            Any of ``"G11"`` … ``"G43"`` (output i, input j; see module docstring).

        Returns
        -------
        numpy.ndarray
            Complex array (len(channels), n_freq).

        Raises
        ------
        ParameterError
            For an unknown channel or an invalid grid.
        """
        if isinstance(channels, str):
            channels = (channels,)
        idx = [parse_channel(ch) for ch in channels]
        full = self.response_matrix(freq_hz)
        return np.stack([full[i, j] for i, j in idx])
