"""What the export does to the loop: the sampled loop run with the exported arithmetic.

The plant of eq. (2) under a zero-order hold at the controller's step (1 kHz), its
sensors quantized (θp 1e-4 rad, ωp 1e-3 rad/s, M_tb 1e-3 N·m: the defaults of the
project's simulated sensors, ``sysid.simulation.SensorSpec``), the motor torque
saturated, is closed with the double, the float32 and the fixed-point controller — the
exported C code itself, compiled to a shared library and called through ``ctypes`` when a
C compiler is found, else the same arithmetic in numpy (:class:`Stepper`,
:class:`FixedStepper`). Three experiments:

* a reference step (1°, 1.5 s) and a logarithmic sweep (2°, 0.2 → 15 Hz over 10 s),
  compared with the continuous design (the continuous controller in the loop with the
  continuous plant, exact at the sample instants for the held reference): the RMS of
  θp's difference over the RMS of θp;
* each exported arithmetic against the double one on the same runs;
* the limit cycle: zero reference from a 0.5° offset, the peak-to-peak of θp and M_mot
  over the last 5 s of 20 s (the slowest closed-loop mode of the FFb H∞ loop, about 1 s,
  has died out by then).
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sysid.controllers.codegen.fixedpoint import (
    DEFAULT_HORIZON_S,
    INT32_MAX,
    FixedPointDesign,
    FixedStepper,
    c_header_q,
    c_source_q,
    design_fixed_point,
)
from sysid.controllers.codegen.floating import Stepper, c_header, c_source
from sysid.controllers.codegen.realization import ExportRealization
from sysid.errors import ParameterError
from sysid.frozen import freeze_fields

#: Sensor quanta of the check: θp (rad), ωp (rad/s), M_tb (N·m).
SENSOR_QUANTA = (1e-4, 1e-3, 1e-3)
#: The compile flags of the check's shared library: no FMA contraction (clang contracts by
#: default), so that the C arithmetic is numpy's bit for bit.
SHARED_FLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-shared", "-fPIC")
#: The three arithmetics of the check, in order.
ARITHMETICS = ("double", "float32", "fixed")
STEP_RAD = np.deg2rad(1.0)
SWEEP_RAD = np.deg2rad(2.0)
OFFSET_RAD = np.deg2rad(0.5)
#: Length of the limit-cycle run and of its tail that is measured, s.
CYCLE_S, CYCLE_TAIL_S = 20.0, 5.0


def find_compiler() -> str | None:
    """A C compiler: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH (None if none)."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


class CompiledStep:
    """One exported step function of a shared library, with its own state."""

    def __init__(self, lib: ctypes.CDLL, name: str, n: int, ctype: Any) -> None:
        self.step_fn = getattr(lib, f"{name}_step")
        self.init_fn = getattr(lib, f"{name}_init")
        self.ctype = ctype
        self.state = (ctype * max(n, 1))()
        self.inp = (ctype * 4)()
        self.step_fn.restype = ctype
        self.step_fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        self.init_fn.argtypes = [ctypes.c_void_p]
        self.init_fn(ctypes.byref(self.state))

    def step(self, u: Any) -> Any:
        for j in range(4):
            self.inp[j] = u[j]
        return self.step_fn(ctypes.byref(self.state), ctypes.byref(self.inp))

    @property
    def x(self) -> np.ndarray:
        return np.array(self.state[:])


def build_library(r: ExportRealization, design: FixedPointDesign, name: str,
                  directory: str | Path, *, saturation: float | None = None,
                  compiler: str | None = None) -> ctypes.CDLL:
    """Write ``NAME_d`` (double), ``NAME_f`` (float) and ``NAME`` (fixed point, ``NAME_q``)
    in ``directory``, compile them into one shared library and load it.

    Raises
    ------
    ParameterError
        No compiler, or the compiler failed (its first error line).
    """
    cc = compiler or find_compiler()
    if cc is None:
        raise ParameterError("no C compiler found (set CC or install gcc)")
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    sources = []
    r_float = r if saturation is not None else r.as_given()  # what export_c writes
    for suffix, prec in (("_d", "double"), ("_f", "float")):
        (d / f"{name}{suffix}.h").write_text(c_header(r_float, name + suffix, precision=prec,
                                                       saturation=saturation))
        (d / f"{name}{suffix}.c").write_text(c_source(r_float, name + suffix, precision=prec,
                                                       saturation=saturation))
        sources.append(d / f"{name}{suffix}.c")
    (d / f"{name}_q.h").write_text(c_header_q(r, design, name))
    (d / f"{name}_q.c").write_text(c_source_q(r, design, name))
    sources.append(d / f"{name}_q.c")
    lib = d / f"lib{name}_check.so"
    done = subprocess.run([cc, *SHARED_FLAGS, *map(str, sources), "-o", str(lib)],
                          capture_output=True, text=True, check=False)
    if done.returncode:
        first = (done.stderr.strip().splitlines() or ["?"])[0]
        raise ParameterError(f"the C compiler {cc} failed: {first}")
    return ctypes.CDLL(str(lib))


class FixedInSI:
    """A fixed-point step seen in SI units: inputs to counts (rounded, int32), output back."""

    def __init__(self, stepper: Any, design: FixedPointDesign) -> None:
        self.stepper, self.lsb_in, self.lsb_out = stepper, design.in_lsb, design.out_lsb

    def step(self, u: Any) -> float:
        counts = np.clip(np.round(np.asarray(u) / self.lsb_in), -INT32_MAX - 1, INT32_MAX)
        return float(self.stepper.step([int(c) for c in counts])) * self.lsb_out


def steppers(r: ExportRealization, design: FixedPointDesign, *, saturation: float | None,
             lib: ctypes.CDLL | None = None, name: str = "k") -> dict[str, Any]:
    """Fresh steppers (state 0) of the three arithmetics: the library's where given."""
    n = r.order
    if lib is not None:
        fixed = CompiledStep(lib, f"{name}_q", n, ctypes.c_int32)
        return {"double": CompiledStep(lib, f"{name}_d", n, ctypes.c_double),
                "float32": CompiledStep(lib, f"{name}_f", n, ctypes.c_float),
                "fixed": FixedInSI(fixed, design)}
    r_float = r if saturation is not None else r.as_given()
    return {"double": Stepper(r_float, saturation=saturation),
            "float32": Stepper(r_float, precision="float", saturation=saturation),
            "fixed": FixedInSI(FixedStepper(design), design)}


def run_loop(plant: Any, controller: Any, reference: np.ndarray, *, x0: Any = None,
             quanta: tuple[float, float, float] = SENSOR_QUANTA, limit: float | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """θp (true) and M_mot (applied) of the sampled loop over ``reference`` (rad).

    The controller sees [θp,ref, Q(θp), Q(ωp), Q(M_tb)] (quanta 0: none); its output is
    clamped to ±``limit`` and held over the sample.
    """
    x = np.zeros(plant.Ad.shape[0]) if x0 is None else np.asarray(x0, float).copy()
    q = np.asarray(quanta, float)
    theta, torque = np.empty(reference.size), np.empty(reference.size)
    Cm = plant.C[1:]
    for k, ref in enumerate(reference):
        y = Cm @ x
        m = np.where(q > 0, np.round(y / np.where(q > 0, q, 1.0)) * q, y)
        u = float(controller.step((ref, m[0], m[1], m[2])))
        if limit is not None:
            u = min(max(u, -limit), limit)
        theta[k], torque[k] = y[0], u
        x = plant.Ad @ x + plant.Bd[:, 0] * u
    return theta, torque


def continuous_response(params: Any, controller: Any, reference: np.ndarray, dt: float
                        ) -> tuple[np.ndarray, np.ndarray]:
    """θp and M_mot of the continuous design at the sample instants, reference held."""
    from sysid.system.loops import close_loop, zoh
    from sysid.system.model import SteeringModel

    cl = close_loop(SteeringModel(params), controller)
    ss = cl.state_space(outputs=["theta_p", "M_mot"], inputs=[cl.inputs[0]])
    A, B, C, D = (np.asarray(m, float) for m in (ss.A, ss.B, ss.C, ss.D))
    Ad, Bd = zoh(A, B, dt)
    x = np.zeros(A.shape[0])
    out = np.empty((reference.size, 2))
    for k, ref in enumerate(reference):
        out[k] = C @ x + D[:, 0] * ref
        x = Ad @ x + Bd[:, 0] * ref
    return out[:, 0], out[:, 1]


def tracking_difference(r: ExportRealization, continuous: Any, params: Any, *,
                        band_hz: tuple[float, float] = (0.2, 15.0)) -> dict[str, float]:
    """The largest |θp/θp,ref| difference, sampled loop (the exported matrices, linear: no
    quantization, no saturation) against the continuous design, over the sweep's band.

    Returns
    -------
    dict
        ``max_abs_diff`` (of the complex responses), ``at_hz``, and the magnitudes there.
    """
    from sysid.system.loops import close_loop, sampled_loop, zoh_plant
    from sysid.system.model import SteeringModel

    f = np.geomspace(*band_hz, 400)
    cl = close_loop(SteeringModel(params), continuous)
    T_c = cl.frequency_response(f, "theta_p", cl.inputs[0])[0, 0]
    loop = sampled_loop(zoh_plant(params, r.h), (r.A, r.B, r.C, r.D))
    T_d = loop.frequency_response(f)[loop.outputs.index("theta_p"), 0]
    k = int(np.argmax(np.abs(T_d - T_c)))
    return {"max_abs_diff": float(abs(T_d[k] - T_c[k])), "at_hz": float(f[k]),
            "continuous_magnitude": float(abs(T_c[k])), "sampled_magnitude": float(abs(T_d[k]))}


@dataclass(frozen=True, eq=False)
class ExportCheck:
    """The closed-loop check's numbers and traces (:func:`check_export`).

    Attributes
    ----------
    system : str
    implementation : {"C (ctypes)", "numpy"}
    t_step, t_sweep, t_cycle : ndarray
        Time axes, s.
    step, sweep, cycle : dict
        Per arithmetic (and ``"continuous"`` for step and sweep): (θp, M_mot) arrays.
    metrics : dict
        JSON-safe numbers (see :meth:`summary`).
    """

    system: str
    implementation: str
    t_step: np.ndarray
    t_sweep: np.ndarray
    t_cycle: np.ndarray
    step: dict
    sweep: dict
    cycle: dict
    metrics: dict
    reference_step: np.ndarray
    reference_sweep: np.ndarray

    def __post_init__(self) -> None:
        freeze_fields(self, ["t_step", "t_sweep", "t_cycle", "reference_step",
                             "reference_sweep"])

    def summary(self) -> dict[str, Any]:
        """The metrics: relative RMS differences of θp (and M_mot) against the continuous
        design and against the double controller, and the limit cycles' peak-to-peak."""
        return {"system": self.system, "implementation": self.implementation,
                **self.metrics}


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """RMS(a − b) / RMS(b)."""
    den = float(np.sqrt(np.mean(b**2)))
    return float(np.sqrt(np.mean((a - b) ** 2)) / den) if den > 0 else float("nan")


def check_export(r: ExportRealization, continuous: Any, params: Any, *,
                 saturation: float | None = None, limit: float | None = None,
                 ranges: dict | None = None, compiler: str | None = "auto",
                 quanta: tuple[float, float, float] = SENSOR_QUANTA,
                 horizon_s: float = DEFAULT_HORIZON_S) -> ExportCheck:
    """Run the closed-loop check of an exported controller.

    Parameters
    ----------
    r : ExportRealization
    continuous : Controller
        The continuous design (the reference of the comparison).
    params : SteeringParameters
        The plant.
    saturation : float, optional
        The exported output clamp (with anti-windup), N·m.
    limit : float, optional
        The motor's torque limit in the loop, N·m (default: ``saturation``, else the
        M_mot range of the fixed-point formats).
    ranges : dict, optional
        The fixed-point ranges.
    compiler : str or None
        "auto" (:func:`find_compiler`), a compiler's path, or None for numpy.
    quanta : tuple of float
        Sensor resolutions of θp (rad), ωp (rad/s), M_tb (N·m); 0 for none.
    horizon_s : float
        The fixed-point bounds' horizon (as exported), s.

    Returns
    -------
    ExportCheck
    """
    from sysid.system.loops import zoh_plant

    design = design_fixed_point(r, ranges=ranges, saturation=saturation, plant=params,
                                horizon_s=horizon_s)
    lim = saturation if limit is None and saturation is not None else (
        limit if limit is not None else design.ranges["M_mot"])
    cc = find_compiler() if compiler == "auto" else compiler
    plant = zoh_plant(params, r.h)
    dt = r.h
    t_step = np.arange(int(round(1.5 / dt))) * dt
    ref_step = np.full(t_step.size, STEP_RAD)
    t_sweep = np.arange(int(round(10.0 / dt))) * dt
    f0, f1, T = 0.2, 15.0, 10.0
    k = np.log(f1 / f0) / T
    ref_sweep = SWEEP_RAD * np.sin(2 * np.pi * f0 * (np.exp(k * t_sweep) - 1) / k)
    t_cycle = np.arange(int(round(CYCLE_S / dt))) * dt
    x0 = np.zeros(plant.Ad.shape[0])
    x0[0] = x0[2] = OFFSET_RAD  # θs = θp: no torsion
    with tempfile.TemporaryDirectory() as tmp:
        lib = build_library(r, design, "k", tmp, saturation=saturation, compiler=cc) \
            if cc else None
        runs: dict[str, dict] = {"step": {}, "sweep": {}, "cycle": {}}
        for what, ref, init in (("step", ref_step, None), ("sweep", ref_sweep, None),
                                ("cycle", np.zeros(t_cycle.size), x0)):
            for arith, stepper in steppers(r, design, saturation=saturation, lib=lib).items():
                runs[what][arith] = run_loop(plant, stepper, ref, x0=init, quanta=quanta,
                                             limit=lim)
    for what, ref in (("step", ref_step), ("sweep", ref_sweep)):
        runs[what]["continuous"] = continuous_response(params, continuous, ref, dt)
    metrics = _metrics(runs, t_cycle, lim, quanta, design)
    metrics["sweep"]["tracking_response"] = tracking_difference(r, continuous, params)
    return ExportCheck(system=r.system or "", implementation="C (ctypes)" if cc else "numpy",
                       t_step=t_step, t_sweep=t_sweep, t_cycle=t_cycle, step=runs["step"],
                       sweep=runs["sweep"], cycle=runs["cycle"], metrics=metrics,
                       reference_step=ref_step, reference_sweep=ref_sweep)


def _metrics(runs: dict, t_cycle: np.ndarray, limit: float, quanta: Any,
             design: FixedPointDesign) -> dict[str, Any]:
    out: dict[str, Any] = {"torque_limit": limit, "sensor_quanta": list(quanta),
                           "limit_cycle_window_s": CYCLE_TAIL_S,
                           "fixed_point_noise_rms": design.noise_rms}
    for what in ("step", "sweep"):
        cont = runs[what]["continuous"]
        dbl = runs[what]["double"]
        out[what] = {
            "double_vs_continuous": {"theta_p": _rel(dbl[0], cont[0]),
                                     "M_mot": _rel(dbl[1], cont[1])},
            **{f"{a}_vs_double": {"theta_p": _rel(runs[what][a][0], dbl[0]),
                                  "M_mot": _rel(runs[what][a][1], dbl[1])}
               for a in ("float32", "fixed")},
        }
    tail = t_cycle >= t_cycle[-1] - CYCLE_TAIL_S
    out["limit_cycle"] = {a: {"theta_p_pp_rad": float(np.ptp(th[tail])),
                              "M_mot_pp_Nm": float(np.ptp(m[tail]))}
                          for a, (th, m) in runs["cycle"].items()}
    return out
