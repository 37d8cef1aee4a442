"""Sensor, logging-resolution, rack-load and friction settings of a simulated experiment.

A measured signal is ``Q(y + n)``: the true plant output y plus white Gaussian
noise n (std ``*_noise_std``), quantized to the signal's resolution by
rounding to the nearest multiple of the quantum. Signals that are not sensed
(the motor-torque request, the rack-load torque from the strain gauges, the
reference) are quantized to a fine logging resolution, and the quantized
motor torque is the one applied, so the log holds exactly what drove the
plant. A quantum of 0 switches quantization off.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from sysid.errors import ParameterError

#: Signals that a SensorSpec quantizes, with their SI units.
SIGNAL_UNITS = {
    "theta_p_ref": "rad",
    "M_mot": "N*m",
    "M_d": "N*m",
    "theta_p": "rad",
    "omega_p": "rad/s",
    "M_tb": "N*m",
    "omega_s": "rad/s",
}


def _nonneg(owner: str, name: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner} {name}: expected a number, got {value!r}") from None
    if not math.isfinite(v) or v < 0.0:
        raise ParameterError(f"{owner} {name}: expected a finite value >= 0, got {value!r}")
    return v


def decimals_for(quantum: float) -> int | None:
    """Decimal places that hold every multiple of ``quantum`` (None for no quantization).

    >>> decimals_for(1e-4), decimals_for(5e-5), decimals_for(0.0)
    (4, 5, None)
    """
    if quantum == 0.0:
        return None
    for d in range(0, 16):
        scaled = quantum * 10.0**d
        if abs(scaled - round(scaled)) <= 1e-9 * scaled:
            return d
    return 15


def quantize(values: np.ndarray, quantum: float) -> np.ndarray:
    """Round to the nearest multiple of ``quantum`` (ties to even); unchanged for quantum 0.

    The result is also rounded to the decimals of the quantum, so that a
    multiple of 1e-4 is stored as the float nearest to that decimal (short in
    text logs).

    >>> quantize(np.array([0.12344, -0.00006]), 1e-4).tolist()
    [0.1234, -0.0001]
    """
    x = np.asarray(values, dtype=float)
    if quantum == 0.0:
        return x.copy()
    out = np.round(x / quantum) * quantum
    d = decimals_for(quantum)
    return np.round(out, d) + 0.0  # + 0.0 turns -0.0 into 0.0


@dataclass(frozen=True)
class SensorSpec:
    """Resolution, noise and delay of the sensed and logged signals.

    Parameters
    ----------
    theta_p_quantum, omega_p_quantum, M_tb_quantum, omega_s_quantum : float
        Sensor resolutions: rad, rad/s, N·m, rad/s (0: none).
    M_mot_quantum, M_d_quantum, theta_p_ref_quantum : float
        Resolution of the motor-torque request (applied as quantized), of the
        rack-load torque and of the reference in the log.
    theta_p_noise_std : float
        Additive white noise on θp before quantization, rad.
    M_tb_noise_std : float
        Additive white noise on M_tb before quantization, N·m.
    delay_samples : int
        0 or 1: transport delay of every sensed signal (the controller and the
        log see the value of the previous sample).

    Examples
    --------
    >>> SensorSpec().quantum("theta_p")
    0.0001
    """

    theta_p_quantum: float = 1e-4
    omega_p_quantum: float = 1e-3
    M_tb_quantum: float = 1e-3
    omega_s_quantum: float = 1e-3
    M_mot_quantum: float = 1e-4
    M_d_quantum: float = 1e-4
    theta_p_ref_quantum: float = 1e-7
    theta_p_noise_std: float = 5e-5
    M_tb_noise_std: float = 5e-3
    delay_samples: int = 0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            if name == "delay_samples":
                continue
            object.__setattr__(self, name, _nonneg("sensor", name, getattr(self, name)))
        if self.delay_samples not in (0, 1) or isinstance(self.delay_samples, bool):
            raise ParameterError(
                f"sensor delay_samples: expected 0 or 1, got {self.delay_samples!r}"
            )

    def quantum(self, signal: str) -> float:
        """Resolution of a canonical signal."""
        if signal not in SIGNAL_UNITS:
            raise ParameterError(
                f"sensor: unknown signal {signal!r}; expected {list(SIGNAL_UNITS)}"
            )
        return getattr(self, f"{signal}_quantum")

    def noise_std(self, signal: str) -> float:
        """Additive noise std of a sensed signal (0 where none is modelled)."""
        return {"theta_p": self.theta_p_noise_std, "M_tb": self.M_tb_noise_std}.get(signal, 0.0)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class RackLoad:
    """Rack-load disturbance of the EPAS at constant low speed, translated to the pinion.

    M_d = c_p·θp + M_load, with M_load a first-order low-pass filtered white
    noise (the road and tyre irregularities at 10 km/h).

    Parameters
    ----------
    c_p : float
        Rack stiffness at the pinion, N·m/rad. The default 20 N·m/rad is a
        rack-force gradient of 3.1 kN per 10 mm of rack travel (k_rack =
        3.125e5 N/m) at a pinion radius (c-factor) r_p = 8 mm: c_p = k_rack·r_p²,
        an order of magnitude for a passenger car at 10 km/h.
    noise_std : float
        Standard deviation of M_load, N·m at the pinion (0.1 N·m ≈ 12 N of
        rack force).
    noise_bandwidth_hz : float
        Corner frequency of the low-pass that colours M_load, Hz.
    """

    c_p: float = 20.0
    noise_std: float = 0.1
    noise_bandwidth_hz: float = 2.0

    def __post_init__(self) -> None:
        for name in ("c_p", "noise_std"):
            object.__setattr__(self, name, _nonneg("rack load", name, getattr(self, name)))
        bw = _nonneg("rack load", "noise_bandwidth_hz", self.noise_bandwidth_hz)
        if bw <= 0.0:
            raise ParameterError(f"rack load noise_bandwidth_hz: expected > 0 Hz, got {bw}")
        object.__setattr__(self, "noise_bandwidth_hz", bw)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class CoulombFriction:
    """Coulomb friction on the motor: M_fric = −F_c·tanh(ω_p/ω_eps), in motor torque.

    The tanh regularization keeps the sampled friction law from chattering at
    zero speed; it acts at the pinion as i_mot·M_fric and is held over the sample
    like the motor torque.

    Parameters
    ----------
    torque : float
        F_c, N·m at the motor (0: off).
    omega_eps : float
        Speed scale of the regularization, rad/s at the pinion.
    """

    torque: float = 0.0
    omega_eps: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "torque", _nonneg("friction", "torque", self.torque))
        eps = _nonneg("friction", "omega_eps", self.omega_eps)
        if eps <= 0.0:
            raise ParameterError(f"friction omega_eps: expected > 0 rad/s, got {eps}")
        object.__setattr__(self, "omega_eps", eps)

    @property
    def enabled(self) -> bool:
        return self.torque > 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
