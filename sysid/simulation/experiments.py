"""The sine-sweep experiments of the paper (section II-B), simulated at 1 kHz.

* :func:`simulate_epas_open_loop`: a motor-torque sweep on the EPAS, free
  steering wheel, rack load M_d = c_p·θp + M_load logged as its own signal.
* :func:`simulate_ffb_closed_loop`: a pinion-angle reference sweep on the
  steer-by-wire force-feedback actuator under the classical position
  controller (eq. 3) with the 15 Hz low-pass on ω_p, executed in discrete time
  (explicit Euler at 1 ms, exact reference derivatives) as on the rig.

The plant (eq. 1–2) is integrated exactly between samples (zero-order hold on
the motor torque and the load); sensors quantize and add noise (see
:mod:`sysid.simulation.sensors`). Everything random comes from one seed.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from sysid.controllers.base import Controller
from sysid.errors import ParameterError, UnstableLoopError
from sysid.io.paramfile import ParameterFile
from sysid.simulation.discrete import LoopSpec, build_kernel, lsim_modal
from sysid.simulation.sensors import (
    SIGNAL_UNITS,
    CoulombFriction,
    RackLoad,
    SensorSpec,
    quantize,
)
from sysid.simulation.sweep import Sweep
from sysid.system.loops import LOOP_OUTPUTS, SampledLoop, sampled_loop, zoh, zoh_plant
from sysid.system.model import SteeringModel
from sysid.system.parameters import SteeringParameters
from sysid.system.presets import EPAS, FFB, FFB_GAINS, FFB_OMEGA_FILTER_HZ

#: Sample rate of the paper's rigs, Hz.
FS_HZ = 1000.0
#: log_time of the first sample in the MCAP logs, ns since the Unix epoch (2023-11-14 22:13:20 UTC).
START_TIME_NS = 1_700_000_000_000_000_000
#: Name of the controller executed on the rig, as written in the metadata.
DISCRETIZATION = {"dt": 0.001, "method": "euler", "reference_derivatives": "exact"}

MEASURED = ("omega_s", "theta_p", "omega_p", "M_tb")  # order of the plant outputs y


def sampled_closed_loop(
    params: SteeringParameters,
    controller: Controller,
    *,
    J_arm: float = 0.0,
    c_p: float = 0.0,
    fs: float = FS_HZ,
    delay: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The linear part of the simulated loop as one discrete system (no quantization, no noise).

    The ZOH plant closed with the controller's explicit Euler form
    (:func:`sysid.system.loops.sampled_loop`). States [x (plant, 4), x_k (controller),
    the delayed measurements (3, with ``delay``)]; inputs [r, ṙ, r̈]; outputs
    [ωs, θp, ωp, M_tb, M_mot] at the sample instants. This is exactly what
    :func:`simulate_ffb_closed_loop` computes between its quantizers.

    Returns
    -------
    A, B, C, D : numpy.ndarray

    References
    ----------
    Eq. (2)–(3); section IV-A (1 kHz, explicit Euler).
    """
    loop = _sampled(params, controller, J_arm=J_arm, c_p=c_p, fs=fs, delay=delay)
    return loop.A, loop.B, loop.C, loop.D


def sampled_tracking_response(
    params: SteeringParameters,
    controller: Controller,
    freq_hz: np.ndarray,
    *,
    J_arm: float = 0.0,
    fs: float = FS_HZ,
    delay: bool = False,
    output: str = "theta_p",
) -> np.ndarray:
    """Exact response of a sampled-loop output to θp,ref at z = e^{jωT} (exact derivatives jω, −ω²).

    Parameters
    ----------
    output : {"omega_s", "theta_p", "omega_p", "M_tb", "M_mot"}

    Returns
    -------
    complex numpy.ndarray, shape (n_freq,)
    """
    if output not in LOOP_OUTPUTS:
        raise ParameterError(f"output: expected one of {LOOP_OUTPUTS}, got {output!r}")
    loop = _sampled(params, controller, J_arm=J_arm, fs=fs, delay=delay)
    H = loop.frequency_response(freq_hz)[LOOP_OUTPUTS.index(output)]  # (3, n_freq): r, ṙ, r̈
    s = 2j * np.pi * np.asarray(freq_hz, dtype=float).reshape(-1)
    return H[0] + s * H[1] + s * s * H[2]


def default_epas_sweep(duration_s: float = 600.0) -> Sweep:
    """The EPAS sweep of section II-B: 0.01–20 Hz, 0.4 N·m peak, logarithmic."""
    return Sweep(0.01, 20.0, duration_s, 0.4, kind="log")


def default_ffb_sweep(duration_s: float = 600.0) -> Sweep:
    """The FFb sweep of section II-B: 0.01–15 Hz, 1° peak on θp,ref, logarithmic."""
    return Sweep(0.01, 15.0, duration_s, math.radians(1.0), kind="log")


def default_ffb_controller():
    """The FFb rig's classical position controller: Table II gains, 15 Hz ω_p low-pass."""
    from sysid.controllers import ClassicalPosition

    return ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=FFB_OMEGA_FILTER_HZ)


def perturb_parameters(
    params: SteeringParameters,
    seed: int,
    *,
    low: float = 0.7,
    high: float = 1.4,
    keep: tuple[str, ...] = ("i_mot",),
) -> SteeringParameters:
    """Scale each parameter by a seeded factor drawn uniformly from [low, high].

    ``i_mot`` is kept by default: it is a gear ratio known from the design and
    written in every log's metadata, not something the fit estimates.

    >>> from sysid.system.presets import EPAS
    >>> p = perturb_parameters(EPAS, 3)
    >>> p.i_mot == EPAS.i_mot and 0.7 <= p.J_s / EPAS.J_s <= 1.4
    True
    """
    if not 0.0 < low <= high:
        raise ParameterError(f"perturb: expected 0 < low <= high, got {low}, {high}")
    rng = np.random.default_rng(seed)
    names = params.names()
    factors = rng.uniform(low, high, size=len(names))
    values = params.as_dict()
    scaled = {
        n: values[n] if n in keep else values[n] * float(f)
        for n, f in zip(names, factors, strict=True)
    }
    return SteeringParameters.from_dict(scaled)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """A simulated sweep experiment: the logged signals and how they were made.

    Attributes
    ----------
    signals : pandas.DataFrame
        The logged (measured) signals on the 1 kHz grid, index ``time_s`` from 0;
        canonical columns, SI units: EPAS ``M_mot, M_d, theta_p, omega_p, M_tb,
        omega_s``; FFb ``theta_p_ref, M_mot, theta_p, omega_p, M_tb, omega_s``.
    true_signals : pandas.DataFrame
        Noise-free plant states and outputs and the applied inputs on the same grid.
    system, experiment : str
        ``"epas"``/``"ffb"``, ``"open_loop"``/``"closed_loop"``.
    parameters : SteeringParameters
        The true plant.
    J_arm, c_p : float
        Coupled arm inertia (kg·m²) and rack stiffness at the pinion (N·m/rad).
    sweep, sensors, load, friction
        The settings used (``load`` None when there is no rack).
    controller : Controller or None
        The controller in the loop (closed loop only).
    seed : int
    fs : float
        Sample rate, Hz.
    start_time_ns : int
        Absolute time of the first sample (the MCAP log_time), ns.
    generator : str
        The command line (or call) that produced the result.
    """

    signals: pd.DataFrame
    true_signals: pd.DataFrame
    system: str
    experiment: str
    parameters: SteeringParameters
    J_arm: float
    c_p: float
    sweep: Sweep
    sensors: SensorSpec
    load: RackLoad | None
    friction: CoulombFriction
    controller: Controller | None
    seed: int
    fs: float = FS_HZ
    start_time_ns: int = START_TIME_NS
    generator: str = ""
    units: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        units = {c: SIGNAL_UNITS[c] for c in self.signals.columns}
        object.__setattr__(self, "units", MappingProxyType(units))

    @property
    def dt_ns(self) -> int:
        """Sample spacing in ns (exact)."""
        return round(1e9 / self.fs)

    @property
    def n_samples(self) -> int:
        return len(self.signals)

    def log_times_ns(self) -> np.ndarray:
        """log_time of each sample, ns (int64), never 0."""
        return self.start_time_ns + self.dt_ns * np.arange(self.n_samples, dtype=np.int64)

    def metadata(self) -> dict[str, str]:
        """The ``steering-sysid`` MCAP metadata record of docs/architecture.md (string values)."""
        meta = {
            "system": self.system,
            "experiment": self.experiment,
            "i_mot": repr(float(self.parameters.i_mot)),
            "units": json.dumps(dict(self.units)),
            "generator": self.generator,
        }
        if self.controller is not None:
            meta["controller"] = json.dumps(self.controller.to_spec())
            meta["controller_discretization"] = json.dumps(
                {**DISCRETIZATION, "dt": 1.0 / self.fs}
            )
        return meta

    def truth(self) -> dict[str, Any]:
        """Everything that is true about the experiment besides the parameters (TOML-safe)."""
        doc: dict[str, Any] = {
            "c_p": self.c_p,
            "J_arm": self.J_arm,
            "experiment": self.experiment,
            "seed": self.seed,
            "fs_hz": self.fs,
            "hold": "zoh",
            "sweep": self.sweep.to_dict(),
            "sensors": self.sensors.to_dict(),
            "friction": self.friction.to_dict(),
        }
        if self.load is not None:
            doc["rack_load"] = self.load.to_dict()
        if self.controller is not None:
            doc["controller"] = self.controller.to_spec()
            doc["controller_discretization"] = {**DISCRETIZATION, "dt": 1.0 / self.fs}
        return doc

    def parameter_file(self) -> ParameterFile:
        """The truth as a parameter file (docs/architecture.md) with a ``[truth]`` table."""
        return ParameterFile(self.system, self.parameters, extra={"truth": self.truth()})

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary."""
        return {
            "system": self.system,
            "experiment": self.experiment,
            "n_samples": self.n_samples,
            "duration_s": self.n_samples / self.fs,
            "fs_hz": self.fs,
            "signals": list(self.signals.columns),
            "parameters": self.parameters.as_dict(),
            "truth": self.truth(),
            "generator": self.generator,
        }


# -- helpers ------------------------------------------------------------------------------------


def _check_fs(fs: float) -> float:
    fs = float(fs)
    if not (fs > 0 and math.isfinite(fs)) or abs(1e9 / fs - round(1e9 / fs)) > 1e-6:
        raise ParameterError(f"fs: expected a rate whose period is a whole number of ns, got {fs}")
    return fs


def _n_samples(sweep: Sweep, fs: float) -> int:
    return int(round(sweep.duration_s * fs)) + 1


def _streams(seed: int) -> list[np.random.Generator]:
    """Independent generators, fixed order: rack load, θp noise, M_tb noise."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)]


def _rack_load(load: RackLoad | None, n: int, fs: float, rng: np.random.Generator):
    """The rack-load filter as a plant state: (a, g, e) of x_L[k+1] = a·x_L[k] + g·e[k].

    M_load is white noise through the first-order low-pass of
    :class:`~sysid.simulation.sensors.RackLoad`, simulated as a continuous state
    driven by the held noise, so the load acts on the plant continuously, as the
    rack does (and as :func:`sysid.estimation.hold_correction` assumes of M_d);
    a = exp(−2π f_c T), g = σ·sqrt(1 − a²) gives the stationary deviation σ.
    """
    e = rng.standard_normal(n)
    if load is None or load.noise_std == 0.0:
        return 0.0, 0.0, np.zeros(n)
    a = math.exp(-2.0 * math.pi * load.noise_bandwidth_hz / fs)
    return a, load.noise_std * math.sqrt(1.0 - a * a), e


def _with_load_state(A: np.ndarray, B: np.ndarray, C: np.ndarray, a: float, g: float, fs: float):
    """(Ad, Bd, C) of the plant with the rack-load filter appended as a fifth state.

    Continuous: ẋ_L = −ω_c x_L + ω_c ĝ w, x_L driving the M_d column of B, with
    ω_c = −fs·ln a and ĝ = g/(1 − a), so that the ZOH step of x_L is
    x_L[k+1] = a x_L[k] + g w[k]. The input columns stay [M_arm, w, M_mot].
    """
    n = A.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[:n, n] = B[:, 1]
    Ba = np.zeros((n + 1, 3))
    Ba[:n, 0] = B[:, 0]
    Ba[:n, 2] = B[:, 2]
    if g > 0.0:
        wc = -fs * math.log(a)
        Aa[n, n] = -wc
        Ba[n, 1] = wc * g / (1.0 - a)
    else:
        Aa[n, n] = -1.0  # an unexcited, decaying state: x_L stays 0
    Ad, Bd = zoh(Aa, Ba, 1.0 / fs)
    return Ad, Bd, np.hstack([C, np.zeros((C.shape[0], 1))])


def _measure(y: np.ndarray, noise: np.ndarray, quantum: float, delay: bool) -> np.ndarray:
    m = quantize(y + noise, quantum)
    if delay:
        m = np.concatenate([[0.0], m[:-1]])
    return m


def _frame(columns: dict[str, np.ndarray], fs: float) -> pd.DataFrame:
    n = len(next(iter(columns.values())))
    index = pd.Index(np.arange(n) / fs, name="time_s")
    return pd.DataFrame(columns, index=index)


def _sampled(params: SteeringParameters, controller: Controller, *, J_arm: float = 0.0,
             c_p: float = 0.0, fs: float = FS_HZ, delay: bool = False) -> SampledLoop:
    """The ZOH plant at 1/fs with the Euler form of ``controller`` (reference derivatives in)."""
    dt = 1.0 / fs
    cd = controller.discrete(dt, "euler", derivative_inputs=True)
    return sampled_loop(zoh_plant(params, dt, J_arm=J_arm, c_p=c_p), cd, delay=delay)


def _check_params(params: SteeringParameters) -> SteeringParameters:
    if not isinstance(params, SteeringParameters):
        raise ParameterError(f"params: expected SteeringParameters, got {type(params).__name__}")
    return params


def _run_kernel(
    model: SteeringModel,
    sensors: SensorSpec,
    fs: float,
    ext,
    load: np.ndarray,
    n_th: np.ndarray,
    n_tb: np.ndarray,
    *,
    controller_d=None,
    friction: CoulombFriction | None = None,
    plant: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    if plant is None:
        A, B, C, _ = model.matrices()
        Ad, Bd = zoh(A, B, 1.0 / fs)
    else:
        Ad, Bd, C = plant
    kw: dict[str, Any] = {}
    if controller_d is not None:
        kw = {
            "Ak": np.asarray(controller_d.A, dtype=float).reshape(controller_d.nstates, -1),
            "Bk": np.asarray(controller_d.B, dtype=float).reshape(controller_d.nstates, 6),
            "Ck": np.asarray(controller_d.C, dtype=float).reshape(1, controller_d.nstates),
            "Dk": np.asarray(controller_d.D, dtype=float).reshape(1, 6),
        }
    if friction is not None and friction.enabled:
        kw["friction_torque"] = friction.torque
        kw["friction_omega_eps"] = friction.omega_eps
    spec = LoopSpec(
        Ad=Ad, Bd=Bd, C=C,
        q_y=tuple(sensors.quantum(s) for s in MEASURED),
        q_u=sensors.M_mot_quantum, delay=bool(sensors.delay_samples), **kw,
    )
    kernel = build_kernel(spec)
    n = len(load)
    if controller_d is not None:
        ext_l = tuple(np.asarray(e, dtype=float).tolist() for e in ext)
    else:
        ext_l = np.asarray(ext, dtype=float).tolist()
    out = kernel(n, ext_l, load.tolist(), n_th.tolist(), n_tb.tolist())
    names = ["u", "m_omega_s", "m_theta_p", "m_omega_p", "m_M_tb",
             "omega_s", "theta_p", "omega_p", "M_tb"]
    res = {k: np.asarray(v, dtype=float) for k, v in zip(names, out, strict=True)}
    # the kernel keeps exact multiples n·q; the log holds them rounded to the quantum's decimals
    res["u"] = quantize(res["u"], sensors.M_mot_quantum)
    for s in MEASURED:
        res[f"m_{s}"] = quantize(res[f"m_{s}"], sensors.quantum(s))
    return res


# -- experiments --------------------------------------------------------------------------------


def simulate_epas_open_loop(
    params: SteeringParameters = EPAS,
    *,
    sweep: Sweep | None = None,
    load: RackLoad | None = None,
    sensors: SensorSpec | None = None,
    friction: CoulombFriction | None = None,
    J_arm: float = 0.0,
    seed: int = 0,
    fs: float = FS_HZ,
    start_time_ns: int = START_TIME_NS,
    generator: str = "",
    method: str = "auto",
) -> SimulationResult:
    """Simulate the EPAS open-loop motor-torque sweep of section II-B.

    Parameters
    ----------
    params : SteeringParameters
        True plant (default: Table I EPAS).
    sweep : Sweep, optional
        Motor-torque excitation, N·m (default: 0.01–20 Hz, 0.4 N·m, 600 s, log).
    load : RackLoad, optional
        Rack stiffness c_p and random load (default ``RackLoad()``: c_p = 20
        N·m/rad, 0.1 N·m coloured noise, the 10 km/h case).
    sensors : SensorSpec, optional
    friction : CoulombFriction, optional
        Coulomb friction on the motor (default off).
    J_arm : float
        Inertia coupled to the (otherwise free) steering wheel, kg·m².
    seed : int
        Seed of every random draw.
    fs : float
        Sample rate, Hz.
    start_time_ns : int
        Absolute time of the first sample, ns (> 0).
    generator : str
        The command line to record in the metadata.
    method : {"auto", "modal", "loop"}
        "modal": the vectorized exact LTI recursion (not with friction); "loop":
        the generated step loop; "auto": modal unless friction is on.

    Returns
    -------
    SimulationResult
        Logged signals M_mot, M_d, theta_p, omega_p, M_tb, omega_s.

    References
    ----------
    Eq. (1)–(2); section II-B (sweep 0.01–20 Hz, 0.4 N·m, M_s = 0, 10 km/h).

    Examples
    --------
    >>> r = simulate_epas_open_loop(sweep=Sweep(1.0, 5.0, 1.0, 0.4), seed=1)
    >>> r.signals.shape, r.metadata()["experiment"]
    ((1001, 6), 'open_loop')
    """
    params = _check_params(params)
    fs = _check_fs(fs)
    sweep = sweep or default_epas_sweep()
    load = RackLoad() if load is None else load
    sensors = sensors or SensorSpec()
    friction = friction or CoulombFriction()
    if start_time_ns <= 0:
        raise ParameterError(
            f"start_time_ns: expected > 0 (log_time is never 0), got {start_time_ns}"
        )
    if method not in ("auto", "modal", "loop"):
        raise ParameterError(f"method: expected 'auto', 'modal' or 'loop', got {method!r}")
    if method == "modal" and friction.enabled:
        raise ParameterError("method 'modal' is linear; Coulomb friction needs method 'loop'")
    model = SteeringModel(params, J_arm=J_arm, c_p=load.c_p)
    n = _n_samples(sweep, fs)
    t = np.arange(n) / fs
    rng_load, rng_th, rng_tb = _streams(seed)
    a_load, g_load, e_load = _rack_load(load, n, fs, rng_load)
    n_th = sensors.theta_p_noise_std * rng_th.standard_normal(n)
    n_tb = sensors.M_tb_noise_std * rng_tb.standard_normal(n)
    u_cmd = quantize(sweep.evaluate(t)[0], sensors.M_mot_quantum)

    A, B, C, _ = model.matrices()
    plant = _with_load_state(A, B, C, a_load, g_load, fs)
    if method == "loop" or friction.enabled:
        res = _run_kernel(model, sensors, fs, u_cmd, e_load, n_th, n_tb, friction=friction,
                          plant=plant)
        y = np.column_stack([res[s] for s in MEASURED])
        meas = {s: res[f"m_{s}"] for s in MEASURED}
        m_fric = -friction.torque * np.tanh(res["omega_p"] / friction.omega_eps)
        # the load state on its own (it is driven by the noise only), as the kernel steps it
        m_load = np.zeros(n)
        if g_load > 0.0:
            import scipy.signal

            m_load[1:] = scipy.signal.lfilter([g_load], [1.0, -a_load], e_load[:-1])
        X = None
    else:
        Ad, Bd, Ca = plant
        U = np.column_stack([np.zeros(n), e_load, u_cmd])
        X = lsim_modal(Ad, Bd, U)
        m_load = X[:, -1]
        y = X @ Ca.T
        X = X[:, :-1]
        noise = {"theta_p": n_th, "M_tb": n_tb}
        delay = bool(sensors.delay_samples)
        meas = {
            s: _measure(y[:, j], noise.get(s, 0.0), sensors.quantum(s), delay)
            for j, s in enumerate(MEASURED)
        }
        m_fric = np.zeros(n)
    theta_p = y[:, 1]
    M_d_true = load.c_p * theta_p + m_load
    signals = {
        "M_mot": u_cmd,
        "M_d": quantize(M_d_true, sensors.M_d_quantum),
        "theta_p": meas["theta_p"],
        "omega_p": meas["omega_p"],
        "M_tb": meas["M_tb"],
        "omega_s": meas["omega_s"],
    }
    true = {
        "omega_s": y[:, 0], "theta_p": theta_p, "omega_p": y[:, 2], "M_tb": y[:, 3],
        "M_mot": u_cmd, "M_fric": m_fric, "M_load": m_load, "M_d": M_d_true,
    }
    if X is not None:
        true["theta_s"] = X[:, 0]
    return SimulationResult(
        signals=_frame(signals, fs), true_signals=_frame(true, fs), system="epas",
        experiment="open_loop", parameters=params, J_arm=model.J_arm, c_p=load.c_p,
        sweep=sweep, sensors=sensors, load=load, friction=friction, controller=None, seed=seed,
        fs=fs, start_time_ns=int(start_time_ns), generator=generator,
    )


def simulate_ffb_closed_loop(
    params: SteeringParameters = FFB,
    *,
    controller: Controller | None = None,
    sweep: Sweep | None = None,
    sensors: SensorSpec | None = None,
    J_arm: float = 0.0,
    seed: int = 0,
    fs: float = FS_HZ,
    start_time_ns: int = START_TIME_NS,
    generator: str = "",
) -> SimulationResult:
    """Simulate the FFb closed-loop pinion-angle reference sweep of section II-B.

    The controller runs in discrete time at 1/fs with the explicit Euler rule
    (:meth:`Controller.discrete`), fed the exact reference and its exact
    derivatives and the quantized, noisy (optionally delayed) measurements;
    its motor-torque request is quantized and held over the sample.

    Parameters
    ----------
    params : SteeringParameters
        True plant (default: Table I FFb). No rack: M_d = 0.
    controller : Controller, optional
        Default: ``ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15)``.
        Any controller whose discrete form exists with reference-derivative inputs.
    sweep : Sweep, optional
        θp,ref excitation, rad (default: 0.01–15 Hz, 1°, 600 s, log).
    sensors : SensorSpec, optional
    J_arm : float
        Arm inertia coupled to the steering wheel, kg·m².
    seed, fs, start_time_ns, generator
        As in :func:`simulate_epas_open_loop`.

    Returns
    -------
    SimulationResult
        Logged signals theta_p_ref, M_mot, theta_p, omega_p, M_tb, omega_s.

    References
    ----------
    Eq. (1)–(3); section II-B (1° peak, 0.01–15 Hz); section IV-A (1 kHz, Euler).

    Examples
    --------
    >>> r = simulate_ffb_closed_loop(sweep=Sweep(1.0, 5.0, 1.0, 0.01), seed=1)
    >>> list(r.signals.columns)[:2], r.metadata()["experiment"]
    (['theta_p_ref', 'M_mot'], 'closed_loop')
    """
    params = _check_params(params)
    fs = _check_fs(fs)
    controller = controller or default_ffb_controller()
    if not isinstance(controller, Controller):
        raise ParameterError(f"controller: expected a Controller, got {type(controller).__name__}")
    if controller.reference != "theta_p_ref":
        raise ParameterError(
            f"controller: the FFb sweep excites theta_p_ref, the controller tracks "
            f"{controller.reference!r}"
        )
    sweep = sweep or default_ffb_sweep()
    sensors = sensors or SensorSpec()
    if start_time_ns <= 0:
        raise ParameterError(
            f"start_time_ns: expected > 0 (log_time is never 0), got {start_time_ns}"
        )
    model = SteeringModel(params, J_arm=J_arm)
    rho = _sampled(
        params, controller, J_arm=J_arm, fs=fs, delay=bool(sensors.delay_samples)
    ).spectral_radius()
    if rho >= 1.0:
        raise UnstableLoopError(
            f"the sampled closed loop of {controller.label} with this plant is unstable "
            f"(spectral radius {rho:.6f} >= 1 at {fs:g} Hz); change the gains or parameters"
        )
    ctrl_d = controller.discrete(1.0 / fs, "euler", derivative_inputs=True)
    n = _n_samples(sweep, fs)
    t = np.arange(n) / fs
    _, rng_th, rng_tb = _streams(seed)
    n_th = sensors.theta_p_noise_std * rng_th.standard_normal(n)
    n_tb = sensors.M_tb_noise_std * rng_tb.standard_normal(n)
    r, r_dot, r_ddot = sweep.evaluate(t)
    res = _run_kernel(
        model, sensors, fs, (r, r_dot, r_ddot), np.zeros(n), n_th, n_tb, controller_d=ctrl_d
    )
    signals = {
        "theta_p_ref": quantize(r, sensors.theta_p_ref_quantum),
        "M_mot": res["u"],
        "theta_p": res["m_theta_p"],
        "omega_p": res["m_omega_p"],
        "M_tb": res["m_M_tb"],
        "omega_s": res["m_omega_s"],
    }
    true = {
        "omega_s": res["omega_s"], "theta_p": res["theta_p"], "omega_p": res["omega_p"],
        "M_tb": res["M_tb"], "M_mot": res["u"], "theta_p_ref": r,
        "theta_p_ref_dot": r_dot, "theta_p_ref_ddot": r_ddot,
    }
    return SimulationResult(
        signals=_frame(signals, fs), true_signals=_frame(true, fs), system="ffb",
        experiment="closed_loop", parameters=params, J_arm=model.J_arm, c_p=0.0, sweep=sweep,
        sensors=sensors, load=None, friction=CoulombFriction(), controller=controller,
        seed=seed, fs=fs, start_time_ns=int(start_time_ns), generator=generator,
    )
