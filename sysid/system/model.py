"""The 2-DOF steering model of the paper (section II-A, eq. 1–2).

States x = [θs, ωs, θp, ωp], inputs [M_arm, M_d, M_mot], outputs
y = [ωs, θp, ωp, M_tb]; ``G_ij`` is input j (1 M_arm, 2 M_d, 3 M_mot) to
output i (1 ωs, 2 θp, 3 ωp, 4 M_tb).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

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
    params: SteeringParameters | Mapping[str, Any], p: Any, *, c_p: Any = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of eq. (2) with the wheel-side inertia given as p = 1/(J_s + J_arm).

    p = 0 is the limit J_arm → ∞ of Remark 3.2 (the wheel held by the driver's
    inertia); B has the columns [M_arm, M_d, M_mot]. ``params`` may be a mapping of
    arrays (and ``p``, ``c_p`` arrays) that broadcast to a batch shape ``S``: A and B then
    have the shapes ``S + (4, 4)`` and ``S + (4, 3)`` (many plants at once,
    :mod:`sysid.robustness`).
    """
    v = params.as_dict() if isinstance(params, SteeringParameters) else params
    c, k, J_p = (np.asarray(v[n], dtype=float) for n in ("c_tb", "k_tb", "J_p"))
    b_s, b_p, i_mot = (np.asarray(v[n], dtype=float) for n in ("b_s", "b_p", "i_mot"))
    p, c_p = np.asarray(p, dtype=float), np.asarray(c_p, dtype=float)
    shape = np.broadcast_shapes(c.shape, k.shape, J_p.shape, b_s.shape, b_p.shape,
                                i_mot.shape, p.shape, c_p.shape)
    A = np.zeros(shape + (4, 4))
    A[..., 0, 1] = 1.0
    A[..., 1, 0] = -c * p
    A[..., 1, 1] = -(b_s + k) * p
    A[..., 1, 2] = c * p
    A[..., 1, 3] = k * p
    A[..., 2, 3] = 1.0
    A[..., 3, 0] = c / J_p
    A[..., 3, 1] = k / J_p
    A[..., 3, 2] = -(c + c_p) / J_p
    A[..., 3, 3] = -(b_p + k) / J_p
    B = np.zeros(shape + (4, 3))
    B[..., 1, 0] = p
    B[..., 3, 1] = -1.0 / J_p
    B[..., 3, 2] = i_mot / J_p
    return A, B


def measurement_matrix(params: SteeringParameters | Mapping[str, Any]) -> np.ndarray:
    """Rows of the measured outputs [θp, ωp, M_tb] over x = [θs, ωs, θp, ωp].

    Batched like :func:`plant_matrices`: shape ``S + (3, 4)`` for a mapping of arrays.
    """
    v = params.as_dict() if isinstance(params, SteeringParameters) else params
    c, k = np.broadcast_arrays(np.asarray(v["c_tb"], dtype=float),
                               np.asarray(v["k_tb"], dtype=float))
    Cm = np.zeros(c.shape + (3, 4))
    Cm[..., 0, 2] = Cm[..., 1, 3] = 1.0
    Cm[..., 2, 0], Cm[..., 2, 1], Cm[..., 2, 2], Cm[..., 2, 3] = c, k, -c, -k
    return Cm


def response(
    params: SteeringParameters | Mapping[str, Any],
    s: Any,
    channels: Sequence[str] | None = None,
    *,
    J_arm: Any = 0.0,
    c_p: Any = 0.0,
) -> np.ndarray:
    """The closed-form response of eq. (1)–(2), batched over parameter sets and frequencies.

    The one evaluation of the 2-DOF model's frequency response in the package:
    :meth:`SteeringModel.response_matrix` and the grey boxes of
    :mod:`sysid.identification.greybox` (which evaluate many parameter sets at
    once) both call it. With the impedances Z_s = (J_s + J_arm) s² + b_s s,
    Z_p = J_p s² + b_p s + c_p, Z_tb = k_tb s + c_tb and
    det = Z_s Z_p + Z_tb (Z_s + Z_p), the angles per generalized force are the
    inverse of the 2×2 impedance matrix, and the twist θs − θp that sets M_tb
    is its own closed form ([Z_p, −Z_s]/det), never the difference of two nearly
    equal angles, so M_tb keeps its digits at low frequency. No transfer-function
    polynomials and no per-frequency loop: lightly damped modes keep their digits.

    Parameters
    ----------
    params : SteeringParameters or mapping
        The seven fields of :class:`SteeringParameters` (a mapping may hold arrays
        that broadcast against ``s``, e.g. shape (k, 1) for k parameter sets).
        Not validated here: the callers hold validated values.
    s : array_like, complex
        Laplace variable on the grid, s = 2πj·freq_hz (rad/s), shape (n,).
    channels : sequence of str, optional
        ``"Gij"`` names (output i: 1 ωs, 2 θp, 3 ωp, 4 M_tb; input j: 1 M_arm,
        2 M_d, 3 M_mot). Default: every channel.
    J_arm : float or array_like, default 0
        Arm inertia coupled to the wheel, kg·m² (adds to J_s).
    c_p : float or array_like, default 0
        Rack stiffness at the pinion, N·m/rad (M_d = c_p θp + M_d,ext).

    Returns
    -------
    numpy.ndarray
        Complex, shape ``(..., 4, 3, n)`` for every channel, else
        ``(..., len(channels), n)``; ``...`` is the broadcast shape of the
        parameters without the frequency axis (e.g. (k,) for (k, 1) arrays).

    Raises
    ------
    ParameterError
        An unknown channel name.

    References
    ----------
    Eq. (1)–(2) of the paper (section II-A).

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> s = 2j * np.pi * np.array([1e-7])
    >>> G43 = response(EPAS, s, ("G43",))[0, 0]    # at DC: -i_mot b_s / (b_s + b_p)
    >>> bool(np.isclose(G43, -EPAS.i_mot * EPAS.b_s / (EPAS.b_s + EPAS.b_p), rtol=1e-6))
    True
    >>> batch = {**EPAS.as_dict(), "J_s": np.array([[0.03], [0.04]])}
    >>> response(batch, s).shape
    (2, 4, 3, 1)
    """
    p = params.as_dict() if isinstance(params, SteeringParameters) else params
    s = np.asarray(s)
    s2 = s**2
    Z_s = (p["J_s"] + J_arm) * s2 + p["b_s"] * s
    Z_p = p["J_p"] * s2 + p["b_p"] * s + c_p
    Z_tb = p["k_tb"] * s + p["c_tb"]
    det = Z_s * Z_p + Z_tb * (Z_s + Z_p)
    i_mot = p["i_mot"]
    cache: dict[tuple[int, int], np.ndarray] = {}

    def angle(j: int, k: int) -> np.ndarray:
        """θs (k = 0), θp (k = 1) or the twist θs − θp (k = 2) per unit input j."""
        if (j, k) in cache:
            return cache[j, k]
        if j == 0:  # M_arm: a unit generalized force on θs
            cache[j, k] = (Z_p + Z_tb if k == 0 else Z_tb if k == 1 else Z_p) / det
        else:  # M_d (−1) and M_mot (i_mot) act on θp: g times the column of M⁻¹
            g = -1.0 if j == 1 else i_mot
            cache[j, k] = (-g * Z_s) / det if k == 2 else \
                ((Z_tb if k == 0 else Z_s + Z_tb) / det) * g
        return cache[j, k]

    pairs = [parse_channel(c) for c in channels] if channels is not None else \
        [(i, j) for i in range(len(OUTPUTS)) for j in range(len(INPUTS))]
    out = []
    for i, j in pairs:  # outputs ωs = s θs, θp, ωp = s θp, M_tb = Z_tb (θs − θp)
        if i == 0:
            out.append(s * angle(j, 0))
        elif i == 1:
            out.append(angle(j, 1))
        elif i == 2:
            out.append(s * angle(j, 1))
        else:
            out.append(Z_tb * angle(j, 2))
    H = np.stack(np.broadcast_arrays(*out), axis=-2)
    if channels is None:
        H = H.reshape((*H.shape[:-2], len(OUTPUTS), len(INPUTS), H.shape[-1]))
    return H


def torsion_modes_hz(
    params: SteeringParameters | Mapping[str, float], *, J_arm: float = 0.0
) -> dict[str, float]:
    """The undamped torsion antiresonance and resonance of eq. (1)–(2), Hz (c_p = 0).

    With the wheel side J_s + J_arm and the pinion J_p coupled by c_tb: the
    antiresonance of the pinion-driven responses (G23, G33: the wheel side alone
    on the torsion bar) is √(c_tb/(J_s + J_arm)), the resonance (the zero of
    det in :func:`response`) √(c_tb (1/(J_s + J_arm) + 1/J_p)).

    Parameters
    ----------
    params : SteeringParameters or mapping
        ``J_s``, ``J_p`` and ``c_tb`` are read.
    J_arm : float, default 0
        Arm inertia coupled to the wheel, kg·m².

    Returns
    -------
    dict
        ``{"antiresonance_hz": ..., "resonance_hz": ...}``.

    References
    ----------
    Eq. (1)–(2) (section II-A), undamped and without rack stiffness.

    Examples
    --------
    >>> modes = torsion_modes_hz({"J_s": 0.04, "J_p": 0.04, "c_tb": 160.0})
    >>> ratio = modes["resonance_hz"] / modes["antiresonance_hz"]
    >>> round(modes["antiresonance_hz"], 4), round(ratio, 4)
    (10.0658, 1.4142)
    """
    p = params.as_dict() if isinstance(params, SteeringParameters) else params
    J_wheel = p["J_s"] + J_arm
    return {
        "antiresonance_hz": math.sqrt(p["c_tb"] / J_wheel) / (2 * math.pi),
        "resonance_hz": math.sqrt(p["c_tb"] * (1 / J_wheel + 1 / p["J_p"])) / (2 * math.pi),
    }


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

        The closed form of :func:`response` (eq. 1 in the Laplace domain).

        References
        ----------
        Eq. (1)–(2).
        """
        s = 2j * np.pi * check_freq_hz(freq_hz)
        return response(self.params, s, J_arm=self.J_arm, c_p=self.c_p)

    def frequency_response(
        self, freq_hz: Sequence[float] | np.ndarray, channels: Sequence[str] = ("G23", "G33", "G43")
    ) -> np.ndarray:
        """Complex response of the named channels, shape (len(channels), n_freq).

        .. note::
           **Not python-control's method of the same name.** This one takes
           frequencies in **Hz** and returns a plain complex **ndarray**, one row per
           channel; ``control.LTI.frequency_response`` takes ω in **rad/s** and returns
           a ``FrequencyResponseData``. For the python-control form use
           :meth:`to_frd` (same values, a named FRD) or
           ``self.state_space().frequency_response(omega_rad_s)``.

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

        Examples
        --------
        >>> from sysid.system.presets import EPAS
        >>> m = SteeringModel(EPAS)
        >>> H = m.frequency_response([1.0, 2.0], channels=("G33",))     # Hz
        >>> frd = m.to_frd(freq_hz=[1.0, 2.0], channels=("G33",))       # ω = 2π f rad/s
        >>> bool(np.allclose(frd.frdata[0, 0], H[0]))
        True
        """
        if isinstance(channels, str):
            channels = (channels,)
        s = 2j * np.pi * check_freq_hz(freq_hz)
        return response(self.params, s, tuple(channels), J_arm=self.J_arm, c_p=self.c_p)

    def to_frd(
        self,
        omega_rad_s: Sequence[float] | np.ndarray | None = None,
        *,
        freq_hz: Sequence[float] | np.ndarray | None = None,
        channels: Sequence[str] | None = None,
    ):
        """The model's response as a named ``control.FrequencyResponseData``.

        The python-control counterpart of :meth:`frequency_response` (same values,
        from the closed form of :func:`response`): give the grid as ``omega_rad_s``
        (python-control's unit) or ``freq_hz``. ``control`` is imported here only.

        Parameters
        ----------
        omega_rad_s : array_like, optional
            Angular frequencies, rad/s, all > 0.
        freq_hz : array_like, optional
            Frequencies, Hz, all > 0 (instead of ``omega_rad_s``).
        channels : sequence of str, optional
            ``"Gij"`` names; the FRD holds the block of every output and input they
            name (``("G23", "G33", "G43")``: θp, ωp, M_tb per M_mot, a 3×1 FRD).
            Default: all four outputs and three inputs, as :meth:`state_space`.

        Returns
        -------
        control.FrequencyResponseData
            Named ``"steering"``, inputs and outputs labelled with the model's signal
            names (``M_mot``, ``theta_p`` …), ``omega`` in rad/s.

        Raises
        ------
        ParameterError
            Neither or both grids, an invalid grid or an unknown channel.

        Examples
        --------
        >>> from sysid.system.presets import EPAS
        >>> frd = SteeringModel(EPAS).to_frd(freq_hz=[1.0, 5.0], channels=("G23", "G43"))
        >>> frd.output_labels, frd.input_labels, frd.name
        (['theta_p', 'M_tb'], ['M_mot'], 'steering')
        """
        import control

        if (omega_rad_s is None) == (freq_hz is None):
            raise ParameterError("to_frd: give the grid as omega_rad_s (rad/s) or freq_hz (Hz)")
        if omega_rad_s is None:
            f = check_freq_hz(freq_hz)
            omega = 2.0 * np.pi * f
        else:
            omega = np.asarray(omega_rad_s, dtype=float)
            f = check_freq_hz(omega / (2.0 * np.pi))
            omega = omega.reshape(f.shape)
        if isinstance(channels, str):
            channels = (channels,)
        if channels is None:
            rows, cols = list(range(len(OUTPUTS))), list(range(len(INPUTS)))
        else:
            pairs = [parse_channel(c) for c in channels]
            rows = sorted({i for i, _ in pairs})
            cols = sorted({j for _, j in pairs})
        H = self.response_matrix(f)[np.ix_(rows, cols)]
        return control.FrequencyResponseData(
            H, omega, inputs=[INPUTS[j] for j in cols],
            outputs=[OUTPUTS[i] for i in rows], name="steering",
        )
