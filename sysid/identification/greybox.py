"""Grey-box models for the parametric fit: parameter specs and a vectorized frequency response.

A grey-box model is a frozen object holding :class:`ParameterSpec` entries
(name, unit, meaning, initial value, bounds, fixed/free) and a vectorized
``frequency_response(values, freq_hz, channels)``: ``values`` may hold one
parameter set or a batch of them (one row per set), so the fitter evaluates a
whole finite-difference Jacobian, or a random search, in a single call.

Implemented here: :class:`SteeringGreyBox` (the 2-DOF model of paper
section II-A, eq. 1–2, with i_mot fixed and an optional rack stiffness c_p),
:class:`MassDamper` (one rigid mass with viscous friction, e.g. the EMPS
benchmark) and :class:`TwoInertia` (a generic two-inertia drive: motor and load
coupled by a flexible shaft). The steering and two-inertia responses are both
:func:`sysid.system.model.response`, the one closed form of eq. (1)–(2) in the
package. User-defined models subclass :class:`GreyBoxModel`
and implement :meth:`GreyBoxModel._response`.

Known sampling effects of logged data — the zero-order hold on the input and a
known transport delay — are part of the model evaluation (:class:`Sampling`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.errors import ParameterError
from sysid.system.model import (
    check_freq_hz,
    measurement_matrix,
    parse_channel,
    plant_matrices,
    response,
    torsion_modes_hz,
)
from sysid.system.parameters import SteeringParameters

__all__ = [
    "MAY_VANISH",
    "GreyBoxModel",
    "MassDamper",
    "ParameterSpec",
    "Sampling",
    "SteeringGreyBox",
    "TwoInertia",
]



#: Parameters that a plant may lack: their lower bound stands for zero. At that floor they are
#: a finding (a free rack has no stiffness c_p), not a fit constrained by its bounds.
MAY_VANISH = frozenset({"c_p"})

@dataclass(frozen=True)
class ParameterSpec:
    """One model parameter: what it is, where the search starts and where it may go.

    Parameters
    ----------
    name, unit, meaning : str
    initial : float
        Start value (> 0: parameters are searched in log scale).
    lower, upper : float
        Physical bounds, 0 < lower <= initial <= upper.
    fixed : bool
        Held at ``initial`` (e.g. the gear ratio i_mot, known from the design).

    Examples
    --------
    >>> ParameterSpec("J", "kg*m^2", "inertia", 1.0, 1e-3, 1e3).fixed
    False
    """

    name: str
    unit: str
    meaning: str
    initial: float
    lower: float
    upper: float
    fixed: bool = False

    def __post_init__(self) -> None:
        for attr in ("initial", "lower", "upper"):
            v = getattr(self, attr)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise ParameterError(f"{self.name}.{attr}: expected a number, got {v!r}") from None
            if not math.isfinite(v) or v <= 0:
                raise ParameterError(
                    f"{self.name}.{attr}: expected a finite value > 0 (log-scale search), got {v!r}"
                )
            object.__setattr__(self, attr, v)
        if not self.lower <= self.upper:
            raise ParameterError(f"{self.name}: lower {self.lower} > upper {self.upper}")
        if not self.fixed and not self.lower <= self.initial <= self.upper:
            raise ParameterError(
                f"{self.name}: initial {self.initial} outside [{self.lower}, {self.upper}]"
            )
        object.__setattr__(self, "fixed", bool(self.fixed))


#: Where the first Markov parameter is read off, in multiples of the sample rate.
_MARKOV_HZ = 1e4


@dataclass(frozen=True)
class Sampling:
    """Known sampling effects of a logged experiment, applied to the model response.

    The measured FRF between sampled signals of a plant driven through a
    zero-order hold is, below Nyquist, the continuous response times
    ``exp(−jωT/2)·sinc(ωT/2)`` (the first term of the aliasing sum) plus the
    rest of that sum for the response's ``h1/s`` part (:meth:`alias_tail`), times
    ``exp(−jωτ)`` for a known transport delay τ. An estimate that averages
    neighbouring frequencies (the sweep estimator of ``frf.estimate``) sees the
    response through its kernel; ``kernel_hz`` is that kernel's standard
    deviation, and the model is seen through a two-point kernel of the same
    second moment, ``½ (H(f + σ) + H(f − σ)) = H + ½ σ² H″ + O(σ⁴)``.

    Parameters
    ----------
    dt : float
        Sample time T, s.
    zoh : bool
        Apply the zero-order hold factor.
    delay_s : float
        Known transport delay τ, s (e.g. one sample: ``dt``).
    kernel_hz : float
        Standard deviation σ of the estimate's frequency kernel, Hz (0: none).

    Examples
    --------
    >>> s = Sampling(dt=1e-3)
    >>> f = s.factor(np.array([20.0]))
    >>> round(float(abs(f[0] - 1)), 3)   # ≈ 6 % at 20 Hz at 1 kHz
    0.063
    """

    dt: float
    zoh: bool = True
    delay_s: float = 0.0
    kernel_hz: float = 0.0

    def __post_init__(self) -> None:
        dt = float(self.dt)
        if not math.isfinite(dt) or dt <= 0:
            raise ParameterError(f"Sampling.dt: expected a sample time > 0 s, got {self.dt!r}")
        d = float(self.delay_s)
        if not math.isfinite(d) or d < 0:
            raise ParameterError(f"Sampling.delay_s: expected a delay >= 0 s, got {self.delay_s!r}")
        k = float(self.kernel_hz)
        if not math.isfinite(k) or k < 0:
            raise ParameterError(f"Sampling.kernel_hz: expected >= 0 Hz, got {self.kernel_hz!r}")
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "delay_s", d)
        object.__setattr__(self, "kernel_hz", k)

    def through_kernel(self, response, freq_hz: np.ndarray) -> np.ndarray:
        """``response(f)`` seen through the estimate's kernel (see the class notes).

        ``response`` maps frequencies (Hz) to an array whose last axis is frequency.
        Points within 2σ of zero are taken as they are.
        """
        f = np.asarray(freq_hz, dtype=float)
        if self.kernel_hz == 0.0:
            return response(f)
        far = f > 2.0 * self.kernel_hz
        return 0.5 * (response(np.where(far, f + self.kernel_hz, f))
                      + response(np.where(far, f - self.kernel_hz, f)))

    def factor(self, freq_hz: np.ndarray) -> np.ndarray:
        """Complex factor multiplying the continuous response on ``freq_hz``."""
        w = 2.0 * np.pi * np.asarray(freq_hz, dtype=float)
        out = np.exp(-1j * w * self.delay_s)
        if self.zoh:
            x = w * self.dt / 2.0
            out = out * np.exp(-1j * x) * np.sinc(x / np.pi)
        return out

    def alias_tail(self, freq_hz: np.ndarray) -> np.ndarray:
        """The rest of the aliasing sum for a response ``h1/s`` (a first Markov parameter h1).

        The sampled response of a plant G through a zero-order hold is the sum over
        k of ``G(jν_k)·(1 − e^{−jν_k T})/(jν_k T)``, ν_k = ω + 2πk/T; :meth:`factor`
        keeps the k = 0 term. For ``G = h1/s`` the other terms sum in closed form,
        with ``Σ_k 1/ν_k² = (T/2)²/sin²(ωT/2)``:
        ``−h1 (1 − e^{−jωT})/T · ((T/2)²/sin²(ωT/2) − 1/ω²)``; this returns it per
        unit h1 (times the delay's ``e^{−jωτ}``, exact for whole-sample delays).
        A channel of relative degree one (ωp, M_tb per M_mot) is otherwise 6e-4
        off at 10 Hz at 1 kHz; with this term, 1e-8 for the EPAS, while the FFb's light
        pinion leaves 3e-5 in G33 at 10 Hz (the h2/s² terms, which fall as 1/k³, are
        left out; on a noise-free FFb closed loop that is 2e-5 of the parameters).
        Zero without the hold.
        """
        w = 2.0 * np.pi * np.asarray(freq_hz, dtype=float)
        if not self.zoh:
            return np.zeros(w.shape, dtype=complex)
        T = self.dt
        x = w * T / 2.0
        with np.errstate(divide="ignore", invalid="ignore"):
            # 1/sin²x − 1/x², its series where the difference cancels
            d = np.where(x < 1e-2, 1.0 / 3.0 + x**2 / 15.0 + 2.0 * x**4 / 189.0,
                         1.0 / np.sin(x) ** 2 - 1.0 / x**2)
        return -(1.0 - np.exp(-2j * x)) / T * (T / 2.0) ** 2 * d * np.exp(-1j * w * self.delay_s)

    def describe(self) -> dict[str, Any]:
        return {"dt_s": self.dt, "zoh": self.zoh, "delay_s": self.delay_s,
                "kernel_hz": self.kernel_hz}


def _sampling_terms(samp: Sampling, freq_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``samp.factor(freq_hz)`` and ``samp.alias_tail(freq_hz)``, kept for repeated grids.

    They depend on the grid alone, and a fit evaluates its model on the same few grids
    a few hundred times (the two were 12 % of an EPAS fit's time); the values are the
    methods' own, to the bit.
    """
    f = np.ascontiguousarray(freq_hz, dtype=float)
    return _sampling_terms_of(samp, f.shape, f.tobytes())


@functools.lru_cache(maxsize=32)
def _sampling_terms_of(samp: Sampling, shape: tuple[int, ...], data: bytes
                       ) -> tuple[np.ndarray, np.ndarray]:
    f = np.frombuffer(data, dtype=float).reshape(shape)
    factor, tail = samp.factor(f), samp.alias_tail(f)
    factor.flags.writeable = tail.flags.writeable = False
    return factor, tail


class GreyBoxModel:
    """Base class of grey-box models (subclasses are frozen dataclasses).

    Subclasses define ``parameters`` (a tuple of :class:`ParameterSpec`),
    ``channels`` (the channel names they can evaluate) and
    :meth:`_response`. They get validation, batching, sampling effects and
    spec changes from here.
    """

    parameters: tuple[ParameterSpec, ...] = ()
    channels: tuple[str, ...] = ()
    sampling: Sampling | None = None

    # -- to implement ------------------------------------------------------------------------
    def _response(
        self, p: Mapping[str, np.ndarray], s: np.ndarray, channels: Sequence[str]
    ) -> np.ndarray:  # pragma: no cover - abstract
        """Continuous response: ``p[name]`` has shape (k, 1), ``s`` (n,); return (k, n_ch, n)."""
        raise NotImplementedError

    def initial_guesses(self, data: Any) -> list[dict[str, float]]:
        """Physically derived start values from the measured data (default: the specs' initial)."""
        return [self.initial_values()]

    def characteristic_frequencies(self, values: Mapping[str, float]) -> dict[str, float]:
        """Named resonance/antiresonance frequencies in Hz (used for identifiability warnings)."""
        return {}

    def characteristic_parameters(self) -> dict[str, tuple[str, ...]]:
        """Which parameters each characteristic frequency mainly sets (for the warnings)."""
        return {}

    def free_response(self, values: np.ndarray, channels: Sequence[str]
                      ) -> tuple[np.ndarray, np.ndarray] | None:
        """(A, C) of the model's states, for its free response in ``channels``.

        ``values`` is a batch (k, n_params) in spec order; A is (k, n, n), continuous
        time, and C (k, n_channels, n) the rows of the channels' outputs. A model with
        these lets the fit take the record's transient out of a sweep estimate
        (:class:`~sysid.identification.data.SweepKernel`); None (the default): it
        cannot, and the transient stays in the residual.
        """
        return None

    # -- shared ------------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def free_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters if not p.fixed)

    def spec(self, name: str) -> ParameterSpec:
        for p in self.parameters:
            if p.name == name:
                return p
        raise ParameterError(f"{type(self).__name__}: no parameter {name!r}; has {self.names}")

    def initial_values(self) -> dict[str, float]:
        return {p.name: p.initial for p in self.parameters}

    def with_specs(self, **changes: Mapping[str, Any]) -> GreyBoxModel:
        """A copy with some specs changed, e.g. ``with_specs(J_s={"initial": 0.03})``."""
        specs = list(self.parameters)
        for name, change in changes.items():
            i = self.names.index(self.spec(name).name)
            specs[i] = dataclasses.replace(specs[i], **dict(change))
        return dataclasses.replace(self, parameters=tuple(specs))

    def with_sampling(self, sampling: Sampling | None) -> GreyBoxModel:
        return dataclasses.replace(self, sampling=sampling)

    def check_channels(self, channels: Sequence[str] | str) -> tuple[str, ...]:
        chans = (channels,) if isinstance(channels, str) else tuple(channels)
        bad = [c for c in chans if c not in self.channels]
        if bad or not chans:
            raise ParameterError(
                f"{type(self).__name__}: unknown channels {bad or chans}; it has {self.channels}"
            )
        return chans

    def _value_array(self, values: Any) -> tuple[np.ndarray, bool]:
        """Values as an array (k, n_params) in spec order (fixed ones included), and batch?"""
        if isinstance(values, Mapping):
            unknown = [k for k in values if k not in self.names]
            if unknown:
                raise ParameterError(f"unknown parameters {unknown}; expected {self.names}")
            init = self.initial_values()
            arr = np.array([[float(values.get(n, init[n])) for n in self.names]])
            batch = False
        else:
            arr = np.asarray(values, dtype=float)
            batch = arr.ndim == 2
            arr = np.atleast_2d(arr)
            if arr.shape[1] != len(self.names):
                raise ParameterError(
                    f"values: expected {len(self.names)} columns {self.names}, got {arr.shape}"
                )
        return arr, batch

    def frequency_response(
        self, values: Any, freq_hz: Any, channels: Sequence[str] | str | None = None
    ) -> np.ndarray:
        """Complex response of ``channels`` at ``values``, sampling effects included.

        Parameters
        ----------
        values : mapping or array_like
            ``{name: value}`` (missing names take their spec's initial value), an
            array (n_params,) in spec order, or a batch (k, n_params).
        freq_hz : array_like
            Frequencies, Hz (> 0).
        channels : sequence of str, optional
            Default: all of :attr:`channels`.

        Returns
        -------
        numpy.ndarray
            (n_channels, n_freq), or (k, n_channels, n_freq) for a batch.
        """
        f = check_freq_hz(freq_hz)
        chans = self.check_channels(self.channels if channels is None else channels)
        arr, batch = self._value_array(values)
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise ParameterError("parameter values must be finite and > 0")
        p = {n: arr[:, i : i + 1] for i, n in enumerate(self.names)}
        samp = self.sampling
        if samp is None:
            H = self._response(p, 2j * np.pi * f, chans)
        else:
            h1 = self._markov(p, chans) if samp.zoh else None

            def sampled(ff):
                factor, tail = _sampling_terms(samp, ff)
                out = self._response(p, 2j * np.pi * ff, chans) * factor
                return out if h1 is None else out + h1 * tail

            H = samp.through_kernel(sampled, f)
        return H if batch else H[0]

    def _markov(self, p: Mapping[str, np.ndarray], chans: Sequence[str]) -> np.ndarray:
        # h1 = lim s·G(s), read off far above every mode and the sample rate
        # (its error h2/Ω is 1e-6 of h1 for the steering model)
        big = _MARKOV_HZ / self.sampling.dt
        return 2j * np.pi * big * self._response(p, np.array([2j * np.pi * big]), chans)

    def alias_response(self, values: np.ndarray, freq_hz: Any,
                       channels: Sequence[str]) -> np.ndarray:
        """The aliasing part of :meth:`frequency_response`: ``h1 · alias_tail`` (k, n_ch, n).

        Zero without a zero-order hold. ``values`` is a batch (k, n_params).
        """
        f = check_freq_hz(freq_hz)
        chans = self.check_channels(channels)
        arr, _ = self._value_array(values)
        if self.sampling is None or not self.sampling.zoh:
            return np.zeros((arr.shape[0], len(chans), f.size), dtype=complex)
        p = {n: arr[:, i : i + 1] for i, n in enumerate(self.names)}
        return self._markov(p, chans) * _sampling_terms(self.sampling, f)[1]

    def sampled_response(self, values: Any, freq_hz: Any,
                         channels: Sequence[str] | str | None = None) -> np.ndarray:
        """:meth:`frequency_response` at exactly ``freq_hz``: sampling, but no estimate kernel.

        For models that close a loop around this one and apply the kernel to the
        loop's response (:class:`~sysid.identification.routes.ClosedLoopGreyBox`).
        """
        if self.sampling is None or self.sampling.kernel_hz == 0.0:
            return self.frequency_response(values, freq_hz, channels)
        bare = dataclasses.replace(self.sampling, kernel_hz=0.0)
        return self.with_sampling(bare).frequency_response(values, freq_hz, channels)


# -- the steering model ---------------------------------------------------------------------------
_STEERING_FREE = ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")
_STEERING_BOUNDS = {
    "b_s": (1e-5, 50.0),
    "J_s": (1e-5, 10.0),
    "c_tb": (1e-1, 1e5),
    "k_tb": (1e-6, 50.0),
    "b_p": (1e-5, 100.0),
    "J_p": (1e-6, 50.0),
    # a free rack has none: the floor stands for zero (MAY_VANISH), and must be small
    # enough to be one — 1e-3 N·m/rad at the floor moved a free EPAS's G23 by 2e-4 at
    # 0.9 Hz and J_p by 1e-4 (c_p/(J ω²)), at several standard errors
    "c_p": (1e-8, 1e6),
}


def steering_specs(
    initial: SteeringParameters, *, fit_c_p: bool = False, c_p: float = 0.0
) -> tuple[ParameterSpec, ...]:
    """Parameter specs of the steering model around ``initial`` (i_mot fixed)."""
    specs = []
    for name in SteeringParameters.names():
        value = getattr(initial, name)
        if name == "i_mot":
            specs.append(ParameterSpec(name, "-", SteeringParameters.meaning(name), value,
                                       value, value, fixed=True))
            continue
        lo, hi = _STEERING_BOUNDS[name]
        lo, hi = min(lo, value / 1e3), max(hi, value * 1e3)
        specs.append(ParameterSpec(name, SteeringParameters.unit(name),
                                   SteeringParameters.meaning(name), value, lo, hi))
    if fit_c_p or c_p > 0:
        v = c_p if c_p > 0 else 10.0
        lo, hi = _STEERING_BOUNDS["c_p"]
        specs.append(ParameterSpec("c_p", "N*m/rad", "rack (coupling) stiffness", v,
                                   min(lo, v / 1e3), max(hi, v * 1e3), fixed=not fit_c_p))
    return tuple(specs)


@dataclass(frozen=True)
class SteeringGreyBox(GreyBoxModel):
    """The 2-DOF steering model of eq. (1)–(2) as a grey box: G_ij for any channel.

    Free: b_s, J_s, c_tb, k_tb, b_p, J_p; fixed: i_mot (known from the design);
    optional c_p (rack stiffness, M_d = c_p·θp), fitted when the rack torque was
    not logged. The response is :func:`sysid.system.model.response`, the closed form
    behind :meth:`~sysid.system.model.SteeringModel.response_matrix`, batched over
    parameter sets (one row per set).

    Parameters
    ----------
    parameters : tuple of ParameterSpec
        Use :meth:`create` to build them.
    sampling : Sampling or None
        ZOH and transport delay of the log (None: continuous).

    References
    ----------
    Eq. (1)–(2), section II-B.

    Examples
    --------
    >>> from sysid.system.presets import EPAS
    >>> gb = SteeringGreyBox.create(EPAS)
    >>> gb.free_names
    ('b_s', 'J_s', 'c_tb', 'k_tb', 'b_p', 'J_p')
    >>> gb.frequency_response(EPAS.as_dict(), [1.0, 2.0], ("G33",)).shape
    (1, 2)
    """

    parameters: tuple[ParameterSpec, ...] = ()
    sampling: Sampling | None = None
    channels: tuple[str, ...] = field(
        default=tuple(f"G{i}{j}" for i in range(1, 5) for j in range(1, 4))
    )

    @classmethod
    def create(
        cls,
        initial: SteeringParameters,
        *,
        fit_c_p: bool = False,
        c_p: float = 0.0,
        sampling: Sampling | None = None,
    ) -> SteeringGreyBox:
        """Build around ``initial`` (e.g. a Table I preset with the known i_mot)."""
        return cls(parameters=steering_specs(initial, fit_c_p=fit_c_p, c_p=c_p), sampling=sampling)

    def __post_init__(self) -> None:
        names = tuple(p.name for p in self.parameters)
        need = SteeringParameters.names()
        if names[: len(need)] != need or set(names[len(need):]) - {"c_p"}:
            raise ParameterError(f"SteeringGreyBox: parameters must be {need} (+ c_p), got {names}")

    def to_parameters(self, values: Mapping[str, float]) -> SteeringParameters:
        return SteeringParameters.from_dict({n: values[n] for n in SteeringParameters.names()})

    def _response(self, p, s, channels):
        return response(p, s, channels, c_p=p["c_p"] if "c_p" in p else 0.0)

    def characteristic_frequencies(self, values):
        return torsion_modes_hz(values)

    def free_response(self, values, channels):
        """(A, C) of eq. (2) over x = [θs, ωs, θp, ωp], batched; C the channels' output rows."""
        v = {n: np.asarray(values)[:, i] for i, n in enumerate(self.names)}
        c_p = v.get("c_p", 0.0)
        A, _ = plant_matrices(v, 1.0 / v["J_s"], c_p=c_p)
        C_all = np.concatenate([np.broadcast_to([0.0, 1.0, 0.0, 0.0], A.shape[:-2] + (1, 4)),
                                measurement_matrix(v)], axis=-2)
        rows = [parse_channel(ch)[0] for ch in channels]
        return A, C_all[..., rows, :]

    def characteristic_parameters(self):
        # the antiresonance √(c_tb/J_s) and the low-frequency inertia line fix J_s, c_tb and
        # J_s + J_p; the resonance is what separates J_p (and carries the k_tb damping)
        return {"antiresonance_hz": ("J_s", "c_tb"), "resonance_hz": ("J_p", "k_tb")}

    def initial_guesses(self, data: Any) -> list[dict[str, float]]:
        """Starts from the measured FRFs: low-frequency inertia line, antiresonance, resonance.

        Below the antiresonance the pinion sees the whole inertia,
        ω_p/M_mot ≈ i_mot/((J_s + J_p) s + b_s + b_p); the antiresonance of G33 is
        √(c_tb/J_s); the resonance √(c_tb (1/J_s + 1/J_p)) — or, when it lies above
        the band, the low-frequency level of G43, i_mot·J_s/(J_s + J_p) — splits the
        inertia; the high-frequency line i_mot/(J_p s) confirms J_p.
        """
        base = self.initial_values()
        guesses = [base]
        try:
            phys = _steering_guess(self, data)
        except (ValueError, KeyError, ZeroDivisionError, FloatingPointError, IndexError):
            phys = None
        if phys:
            for zeta in (0.03, 0.15):
                g = dict(base)
                g.update(phys)
                g["k_tb"] = 2 * zeta * math.sqrt(g["c_tb"] * g["J_s"] * g["J_p"]
                                                 / (g["J_s"] + g["J_p"]))
                guesses.append(g)
        return [_clip_to_bounds(self, g) for g in guesses]


def _clip_to_bounds(model: GreyBoxModel, values: Mapping[str, float]) -> dict[str, float]:
    out = {}
    for spec in model.parameters:
        v = float(values.get(spec.name, spec.initial))
        if spec.fixed or not math.isfinite(v) or v <= 0:
            v = spec.initial
        out[spec.name] = min(max(v, spec.lower * 1.001), spec.upper / 1.001) if not spec.fixed \
            else v
    return out


def _steering_guess(model: SteeringGreyBox, data: Any) -> dict[str, float] | None:
    i_mot = model.spec("i_mot").initial
    f, H33 = None, None
    if "G33" in data.channels:
        f, H33 = data.freq_hz("G33"), data.response("G33")
    elif "G23" in data.channels:
        f = data.freq_hz("G23")
        H33 = 2j * np.pi * f * data.response("G23")
    if f is None or f.size < 8:
        return None
    mag = np.abs(H33)
    # antiresonance: the deepest notch of |G33|·f (inertia line removed)
    k_a = int(np.argmin(mag * f))
    if k_a in (0, f.size - 1):
        return None
    f_a = f[k_a]
    low = f < f_a / 2.5
    if np.count_nonzero(low) < 3:
        low = np.arange(f.size) < max(3, k_a // 2)
    imp = i_mot / H33[low]  # ≈ J_tot s + b_tot
    w = 2 * np.pi * f[low]
    J_tot = float(np.median(imp.imag / w))
    b_tot = float(np.median(imp.real))
    if not J_tot > 0:
        return None
    b_tot = b_tot if b_tot > 0 else 0.5 * J_tot
    # resonance above the notch: peak of |G33|·f
    above = np.flatnonzero(f > f_a * 1.02)
    J_s = J_p = None
    if above.size > 3:
        k_r = above[int(np.argmax((mag * f)[above]))]
        if k_r < f.size - 2:
            rho = (f[k_r] / f_a) ** 2 - 1.0
            if rho > 0:
                J_p = J_tot / (1 + rho)
                J_s = J_tot - J_p
    if J_s is None and "G43" in data.channels:
        f43, H43 = data.freq_hz("G43"), data.response("G43")
        lev = np.abs(H43[f43 < f_a / 2.5])
        if lev.size:
            J_s = float(np.median(lev)) * J_tot / i_mot
            J_s = min(max(J_s, 0.05 * J_tot), 0.98 * J_tot)
            J_p = J_tot - J_s
    if J_s is None:
        J_s = J_p = J_tot / 2
    c_tb = J_s * (2 * np.pi * f_a) ** 2
    return {"J_s": J_s, "J_p": J_p, "c_tb": c_tb, "b_s": b_tot / 2, "b_p": b_tot / 2}


# -- generic models ------------------------------------------------------------------------------
@dataclass(frozen=True)
class MassDamper(GreyBoxModel):
    """One rigid mass with viscous friction driven by a force: x/F = g/(m s² + b s).

    Channels ``"x"`` (position per input) and ``"v"`` (velocity per input).
    ``gain`` is the known input gain (e.g. N/V of a drive), fixed by default.

    Examples
    --------
    >>> md = MassDamper.create(m=2.0, b=3.0)
    >>> complex(md.frequency_response({"m": 2.0, "b": 3.0}, [1.0], "v")[0, 0]) == \
complex(1 / (2 * 2j * np.pi + 3))
    True
    """

    parameters: tuple[ParameterSpec, ...] = ()
    sampling: Sampling | None = None
    channels: tuple[str, ...] = ("x", "v")

    @classmethod
    def create(cls, m: float = 1.0, b: float = 1.0, gain: float = 1.0, *,
               sampling: Sampling | None = None) -> MassDamper:
        return cls(parameters=(
            ParameterSpec("m", "kg", "mass", m, m / 1e4, m * 1e4),
            ParameterSpec("b", "N*s/m", "viscous friction", b, b / 1e5, b * 1e5),
            ParameterSpec("gain", "N/input", "input gain", gain, gain, gain, fixed=True),
        ), sampling=sampling)

    def _response(self, p, s, channels):
        v = p["gain"] / (p["m"] * s + p["b"])
        out = {"x": v / s, "v": v}
        return np.stack([out[c] for c in channels], axis=1)

    def initial_guesses(self, data):
        base = self.initial_values()
        ch = "x" if "x" in data.channels else data.channels[0]
        f, H = data.freq_hz(ch), data.response(ch)
        s = 2j * np.pi * f
        imp = base["gain"] / (H * s if ch == "x" else H)  # = m s + b
        guess = dict(base)
        m = float(np.median(imp.imag / (2 * np.pi * f)))
        b = float(np.median(imp.real))
        if m > 0:
            guess["m"] = m
        if b > 0:
            guess["b"] = b
        return [_clip_to_bounds(self, base), _clip_to_bounds(self, guess)]


#: The two-inertia drive is eq. (1)–(2) with the motor as the pinion and the load as the
#: wheel side: its channels are these steering channels (θl is ωl / s).
_TWO_INERTIA_CHANNELS = {"theta_m": "G23", "omega_m": "G33", "omega_l": "G13", "theta_l": "G13"}


def _two_inertia_as_steering(p: Mapping[str, Any]) -> dict[str, Any]:
    """TwoInertia parameters under the names of eq. (1)–(2) (motor = pinion, load = wheel)."""
    return {"J_s": p["J_l"], "b_s": p["b_l"], "c_tb": p["c"], "k_tb": p["k"],
            "J_p": p["J_m"], "b_p": p["b_m"], "i_mot": p["gain"]}


@dataclass(frozen=True)
class TwoInertia(GreyBoxModel):
    """A generic two-inertia drive: motor J_m, load J_l, shaft stiffness c and damping k.

    J_m θ̈m = −b_m θ̇m − c(θm − θl) − k(θ̇m − θ̇l) + g·u;
    J_l θ̈l = −b_l θ̇l + c(θm − θl) + k(θ̇m − θ̇l).
    Channels ``"theta_m"``, ``"theta_l"``, ``"omega_m"``, ``"omega_l"`` per input
    u. With the input gain g fixed at 1, inertias are per unit input (e.g.
    kg·m²/(N·m/A) for a current input). Antiresonance of the motor channel
    √(c/J_l), resonance √(c(1/J_m + 1/J_l)).

    These are eq. (1)–(2) with the motor as the pinion (J_p, b_p, input gain
    i_mot) and the load as the wheel side (J_s, b_s), coupled by c_tb, k_tb: the
    response and the two frequencies are those of :func:`sysid.system.model.response`
    and :func:`sysid.system.model.torsion_modes_hz`.

    Examples
    --------
    >>> ti = TwoInertia.create(J_m=1.0, J_l=1.0, c=100.0)
    >>> ti.characteristic_frequencies({"J_m": 1.0, "J_l": 1.0, "c": 100.0})["resonance_hz"] > 2
    True
    """

    parameters: tuple[ParameterSpec, ...] = ()
    sampling: Sampling | None = None
    channels: tuple[str, ...] = ("theta_m", "theta_l", "omega_m", "omega_l")

    @classmethod
    def create(cls, J_m: float = 1e-3, J_l: float = 1e-3, c: float = 100.0, k: float = 1e-3,
               b_m: float = 1e-3, b_l: float = 1e-3, gain: float = 1.0, *,
               sampling: Sampling | None = None) -> TwoInertia:
        def spec(name, unit, meaning, v, lo=1e-4, hi=1e4):
            return ParameterSpec(name, unit, meaning, v, v * lo, v * hi)

        return cls(parameters=(
            spec("J_m", "kg*m^2/gain", "motor inertia", J_m),
            spec("J_l", "kg*m^2/gain", "load inertia", J_l),
            spec("c", "N*m/rad/gain", "shaft stiffness", c),
            spec("k", "N*m*s/rad/gain", "shaft damping", k, 1e-5, 1e5),
            spec("b_m", "N*m*s/rad/gain", "motor damping", b_m, 1e-5, 1e5),
            spec("b_l", "N*m*s/rad/gain", "load damping", b_l, 1e-5, 1e5),
            ParameterSpec("gain", "-", "input gain", gain, gain, gain, fixed=True),
        ), sampling=sampling)

    def _response(self, p, s, channels):
        H = response(_two_inertia_as_steering(p), s, [_TWO_INERTIA_CHANNELS[c] for c in channels])
        # the load angle is the only channel that is not a model output: ωl / s
        return np.stack([H[:, k] / s if c == "theta_l" else H[:, k]
                         for k, c in enumerate(channels)], axis=1)

    def characteristic_frequencies(self, values):
        return torsion_modes_hz({"J_s": values["J_l"], "J_p": values["J_m"], "c_tb": values["c"]})

    def characteristic_parameters(self):
        return {"antiresonance_hz": ("J_l", "c"), "resonance_hz": ("J_m", "k")}

    def initial_guesses(self, data):
        """Notch and peak of the motor channel, and its low-frequency inertia line."""
        base = self.initial_values()
        ch = "theta_m" if "theta_m" in data.channels else "omega_m"
        if ch not in data.channels:
            return [base]
        f, H = data.freq_hz(ch), data.response(ch)
        s = 2j * np.pi * f
        W = H * s**2 if ch == "theta_m" else H * s  # acceleration per input ~ g/J
        mag = np.abs(W)
        k_a = int(np.argmin(mag))
        above = np.flatnonzero(f > f[k_a])
        if k_a == 0 or above.size < 2:
            return [base]
        k_r = above[int(np.argmax(mag[above]))]
        f_a, f_r = f[k_a], f[k_r]
        g = base["gain"]
        J_tot = float(np.median(g / mag[: max(2, k_a // 3)]))
        J_hi = float(np.median(g / mag[k_r + max(1, (f.size - k_r) // 2):])) \
            if f.size - k_r > 3 else None
        rho = (f_r / f_a) ** 2 - 1.0
        J_m = J_tot / (1 + rho) if J_hi is None else J_hi
        J_l = rho * J_m
        c = J_l * (2 * np.pi * f_a) ** 2
        guesses = [base]
        for zeta in (0.02, 0.1):
            k = 2 * zeta * math.sqrt(c * J_m * J_l / (J_m + J_l))
            guesses.append({**base, "J_m": J_m, "J_l": J_l, "c": c, "k": k,
                            "b_m": 0.01 * J_tot * 2 * np.pi * f_a,
                            "b_l": 0.01 * J_tot * 2 * np.pi * f_a})
        return [_clip_to_bounds(self, gg) for gg in guesses]
