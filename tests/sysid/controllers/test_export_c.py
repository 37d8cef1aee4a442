"""The exported C code (sysid.controllers.export_c): it compiles strictly, holds no writable
global, equals the numpy recursion on the file's matrices, its constants read back as the
same doubles; the fixed-point step stays within 1 % of the double one in the loop, wraps
around nowhere at the inputs' range limits, and its l1 bounds are reached by the
worst-case input. Compiled once per session; skipped, with the reason, without a C
compiler."""

from __future__ import annotations

import ctypes
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from sysid.controllers import ClassicalPosition, StateSpaceController, export_c
from sysid.controllers.codegen import realization_of
from sysid.controllers.codegen.check import Stepper, find_compiler, run_loop
from sysid.controllers.codegen.fixedpoint import INT32_MAX, FixedStepper, l1_bounds
from sysid.controllers.codegen.realization import build_realization
from sysid.controllers.controller_file import write_controller
from sysid.errors import ParameterError
from sysid.system.loops import transfer_matrix, zoh_plant
from sysid.system.presets import EPAS, FFB, FFB_GAINS

STRICT = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
CC = find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc, clang or $CC) found")
#: nm symbol types of writable data (initialized, bss, common, small data).
WRITABLE = set("DdBbCcGgSsVv")


def random_controller(seed: int = 3, n: int = 9) -> StateSpaceController:
    """A random stable continuous controller of n states (poles -5..-400 rad/s)."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = Q @ np.diag(-rng.uniform(5.0, 400.0, n)) @ Q.T
    A[0, 1], A[1, 0] = 60.0, -60.0  # a lightly damped pair
    return StateSpaceController(A=A, B=rng.standard_normal((n, 4)) * 50,
                                C=rng.standard_normal((1, n)), D=rng.standard_normal((1, 4)))


def ffb_classical() -> ClassicalPosition:
    return ClassicalPosition.from_gains(FFB_GAINS, omega_filter_hz=15.0,
                                        reference_derivatives="filtered")


def _compile(cc: str, source, out, *extra: str) -> None:
    done = subprocess.run([cc, *STRICT, *extra, "-c", str(source), "-o", str(out)],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr


def _shared(cc: str, sources, out) -> ctypes.CDLL:
    done = subprocess.run([cc, *STRICT, "-O2", "-ffp-contract=off", "-shared", "-fPIC",
                           *map(str, sources), "-o",
                           str(out)], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    return ctypes.CDLL(str(out))


@pytest.fixture(scope="session")
def exported(tmp_path_factory, default_controller):
    """name -> (source JSON path or None, ExportResult, double lib, float lib): every case
    exported and compiled once (strict flags; the fixed point with -mgeneral-regs-only)."""
    if CC is None:
        pytest.skip("no C compiler (cc, gcc, clang or $CC) found")
    root = tmp_path_factory.mktemp("export")
    rand = root / "random.json"
    write_controller(rand, random_controller())
    cases = {"epas": default_controller("epas")[0], "ffb": default_controller("ffb")[0],
             "random": rand}
    out = {}
    for name, src in cases.items():
        kw = {"h": 1e-3} if name == "random" else {}
        res = export_c(src, root / name, f"{name}_k", fixed_point=True, **kw)
        res32 = export_c(src, root / f"{name}32", f"{name}_k", float32=True, **kw)
        files = {p.name: p for p in (*res.files, *res32.files)}
        c, cq = root / name / f"{name}_k.c", root / name / f"{name}_k_q.c"
        _compile(CC, c, c.with_suffix(".o"))
        _compile(CC, cq, cq.with_suffix(".o"), "-mgeneral-regs-only")
        c32 = root / f"{name}32" / f"{name}_k.c"
        _compile(CC, c32, c32.with_suffix(".o"))
        lib = _shared(CC, [c, cq], root / name / "lib.so")
        lib32 = _shared(CC, [c32], root / f"{name}32" / "lib.so")
        out[name] = (src, res, lib, lib32, files)
    return out


class Step:
    """A ctypes step function of an exported library with its own state."""

    def __init__(self, lib, fn: str, n: int, ctype) -> None:
        self.fn = getattr(lib, f"{fn}_step")
        self.fn.restype = ctype
        self.fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        self.state = (ctype * max(n, 1))()
        self.buf = (ctype * 4)()
        getattr(lib, f"{fn}_init")(ctypes.byref(self.state))

    def __call__(self, u) -> float:
        self.buf[:] = list(u)
        return self.fn(ctypes.byref(self.state), ctypes.byref(self.buf))


def _inputs(n: int, seed: int = 0) -> np.ndarray:
    """A closed-loop-like sequence: a sweep reference, a following θp, its rate, a torque."""
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(seed)
    ref = 0.05 * np.sin(2 * np.pi * (0.2 + 0.5 * t) * t)
    th = np.convolve(ref, np.ones(20) / 20, mode="same") + 1e-4 * rng.standard_normal(n)
    return np.column_stack([ref, th, np.gradient(th, 1e-3), 2.0 * np.sin(3 * t)])


def _file_matrices(path) -> tuple[np.ndarray, ...]:
    """The Euler matrices as the file holds them (read independently of the export)."""
    doc = json.loads(path.read_text())
    if "discrete" in doc:
        return tuple(np.array(doc["discrete"][k]) for k in "ABCD")
    A, B, C, D = (np.array(doc["continuous"][k]) for k in "ABCD")
    return np.eye(A.shape[0]) + 1e-3 * A, 1e-3 * B, C, D


# --- compiles; no writable global -------------------------------------------------------------
@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize("case", ["epas", "ffb", "random"])
def test_objects_hold_no_writable_data(exported, case):
    if shutil.which("nm") is None:
        pytest.skip("nm (binutils) not found")
    _, res, *_ = exported[case]
    objs = [p.with_suffix(".o") for p in res.files if p.suffix == ".c"]
    objs.append(res.files[1].parent.parent / f"{case}32" / f"{case}_k.o")
    for obj in objs:
        table = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True)
        kinds = {line.split()[-2]: line for line in table.stdout.splitlines()
                 if len(line.split()) >= 2}
        assert not WRITABLE & set(kinds), (obj.name, table.stdout)
        assert {"T"} <= set(kinds), table.stdout  # the functions are there


# --- the step equals the recursion on the file's matrices -----------------------------------
@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize("case", ["epas", "ffb", "random"])
def test_step_equals_numpy_recursion_over_20000_steps(exported, case):
    src, res, lib, _, _ = exported[case]
    A, B, C, D = _file_matrices(src)
    u = _inputs(20_000)
    step = Step(lib, f"{case}_k", A.shape[0], ctypes.c_double)
    x = np.zeros(A.shape[0])
    y_np = np.empty(len(u))
    y_c = np.empty(len(u))
    for k, uk in enumerate(u):
        y_np[k] = (C @ x + D @ uk)[0]
        x = A @ x + B @ uk
        y_c[k] = step(uk)
    assert np.max(np.abs(y_c - y_np)) <= 1e-10 * np.max(np.abs(y_np))
    assert np.max(np.abs(y_np)) > 0.1  # the sequence drives the controller


@needs_cc
@pytest.mark.slow
def test_float32_step_equals_the_numpy_float_arithmetic(exported):
    _, res, _, lib32, _ = exported["ffb"]
    u = _inputs(3000).astype(np.float32)
    step = Step(lib32, "ffb_k", res.realization.order, ctypes.c_float)
    ref = Stepper(res.realization, precision="float")
    y_c = np.array([step(uk) for uk in u], np.float32)
    y_ref = np.array([ref.step(uk) for uk in u], np.float32)
    # the same float operations in the same order (x86-64 without FMA contraction)
    np.testing.assert_array_equal(y_c, y_ref)
    y_d = Stepper(res.realization)
    y_dbl = np.array([y_d.step(uk) for uk in u])
    assert 1e-8 < np.max(np.abs(y_ref - y_dbl)) / np.max(np.abs(y_dbl)) < 1e-4  # float32


@needs_cc
@pytest.mark.parametrize("precision", ["double", "float"])
def test_saturated_c_steps_equal_their_numpy_models(tmp_path, precision):
    """With the clamp and the conditional integration active most of the time, the C
    double/float and integer steps equal the numpy arithmetic exactly."""
    res = export_c(ffb_classical(), tmp_path, "k", float32=precision == "float",
                   fixed_point=True, saturation=0.3, system="ffb")
    lib = _shared(CC, [res.files[1], res.files[3]], tmp_path / "lib.so")
    n = res.realization.order
    ctype = ctypes.c_float if precision == "float" else ctypes.c_double
    step, fstep = Step(lib, "k", n, ctype), Step(lib, "k_q", n, ctypes.c_int32)
    model, fmodel = Stepper(res.realization, precision=precision, saturation=0.3), \
        FixedStepper(res.fixed_point)
    d = res.fixed_point
    u = _inputs(4000) * 20
    u[:, 1] = 0.0  # θp held: the error integrates and the output stays clamped
    y = np.array([step(uk) for uk in u])
    np.testing.assert_array_equal(y, [model.step(uk) for uk in u])
    sat = float(np.float32(0.3)) if precision == "float" else 0.3
    assert np.mean(np.abs(y) == sat) > 0.5 and np.max(np.abs(y)) == sat
    counts = np.round(u / d.in_lsb).astype(np.int64)
    assert [fstep(c) for c in counts] == [fmodel.step(c) for c in counts]
    assert max(abs(fmodel.step(c)) for c in counts[:50]) <= d.sat_q


@pytest.mark.parametrize("limit", [0.5, 1.0])
def test_anti_windup_cuts_the_overshoot_of_a_saturated_step(limit):
    """A 45° step with the torque limited: the exported clamp with conditional
    integration overshoots less than half as much as the same controller clamped only
    at the motor (integrator windup)."""
    r = realization_of(ffb_classical())
    plant = zoh_plant(FFB, 1e-3)
    ref = np.full(2500, np.deg2rad(45.0))
    th_aw, _ = run_loop(plant, Stepper(r, saturation=limit), ref, limit=limit)
    th_naive, _ = run_loop(plant, Stepper(r), ref, limit=limit)
    over = th_aw.max() / ref[0] - 1.0
    over_naive = th_naive.max() / ref[0] - 1.0
    assert over < 0.5 * over_naive
    assert abs(th_aw[-1] / ref[0] - 1.0) < 1e-3  # and it still settles


@needs_cc
@pytest.mark.slow
def test_constants_read_back_as_the_files_doubles(exported):
    src, res, *_ = exported["epas"]
    A, B, C, D = _file_matrices(src)
    text = res.files[1].read_text()
    body = text[text.index("EPAS_K_A"):text.index("EPAS_K_B")]
    numbers = [float(v) for v in re.findall(r"[-+]?[0-9][0-9.e+-]*", body.split("=", 1)[1])]
    assert numbers == A.ravel().tolist()  # exact: %.17g round-trips


# --- fixed point --------------------------------------------------------------------------------
def _closed_loop_inputs(res, params, seconds: float = 6.0) -> np.ndarray:
    """The inputs the double controller sees in the sampled loop on a 2° sweep."""
    seen = []

    class Recording(Stepper):
        def step(self, u):
            seen.append(np.asarray(u, float))
            return super().step(u)

    t = np.arange(int(seconds / 1e-3)) * 1e-3
    ref = np.deg2rad(2.0) * np.sin(2 * np.pi * (0.3 + 0.8 * t) * t)
    run_loop(zoh_plant(params, 1e-3), Recording(res.realization), ref)
    return np.array(seen)


@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize("case,params", [("epas", EPAS), ("ffb", FFB)])
def test_fixed_point_within_one_percent_in_the_loop(exported, case, params):
    _, res, lib, _, _ = exported[case]
    d = res.fixed_point
    u = _closed_loop_inputs(res, params)
    dbl = Step(lib, f"{case}_k", res.realization.order, ctypes.c_double)
    fix = Step(lib, f"{case}_k_q", res.realization.order, ctypes.c_int32)
    y_d = np.array([dbl(uk) for uk in u])
    y_q = np.array([fix(np.round(uk / d.in_lsb).astype(int)) for uk in u]) * d.out_lsb
    assert np.sqrt(np.mean((y_q - y_d) ** 2)) <= 0.01 * np.sqrt(np.mean(y_d**2))
    # the numpy model of the integer step is the C code's, count for count
    model = FixedStepper(d)
    counts = [model.step(np.round(uk / d.in_lsb).astype(int)) for uk in u[:2000]]
    np.testing.assert_array_equal(np.array(counts) * d.out_lsb, y_q[:2000])


def _worst_case(r, d, target: int, n: int) -> np.ndarray:
    """Inputs at ±range that drive state ``target`` to its l1 bound at step n (the signs of
    its impulse responses reversed in time; the integrator input held at +range)."""
    U = np.array([d.ranges[s] for s in ("theta_p_ref", "theta_p", "omega_p", "M_tb")])
    h = np.zeros((n, 4))
    M = r.B.copy()
    for k in range(n):
        h[k] = M[target]
        M = r.A @ M
    return np.sign(h[::-1]) * U


@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize("case", ["epas", "random"])
def test_no_wrap_with_every_input_at_its_limits_for_10_s(exported, case):
    """Against the wide-integer model: the C integers equal it count for count (a wrap
    would not), no accumulator exceeds 2^62 and no state but the integrator saturates."""
    _, res, lib, _, _ = exported[case]
    r, d = res.realization, res.fixed_point
    n = 10_000
    margins = np.where(np.isfinite(d.state_margins()), d.state_margins(), 1e9)
    for target in sorted({int(np.argmin(margins)), 0}):
        u = _worst_case(r, d, target, n)
        wide = FixedStepper(d, wide=True)
        fix = Step(lib, f"{case}_k_q", r.order, ctypes.c_int32)
        counts = np.round(u / d.in_lsb).astype(np.int64)
        for k in range(n):
            assert fix(counts[k]) == wide.step(counts[k]), k
        assert list(fix.state) == [int(v) for v in wide.x]
        assert wide.max_acc < 2**62
        assert not wide.saturated.any()
        # the input drove the state to its bound: reached where the integrator (taken as
        # an independent input at its limit by the bound) does not feed the state
        peak = abs(int(wide.x[target])) * d.x_lsb[target]
        assert peak <= d.bounds_x[target] * (1 + 1e-6)
        if r.integrator is None or r.A[target, r.integrator] == 0:
            assert peak == pytest.approx(d.bounds_x[target], rel=1e-3)


def test_l1_bound_is_reached_by_the_worst_case_input():
    """Hand-derivable: the sign input reaches Σ|h|·U exactly at the horizon."""
    rng = np.random.default_rng(1)
    Ad = np.diag([0.9, -0.5, 0.99])
    Ad[0, 1] = 0.3
    r = build_realization(Ad, rng.standard_normal((3, 4)), rng.standard_normal((1, 3)),
                          np.zeros((1, 4)), 1e-3, system="epas")
    export_like = type("D", (), {"ranges": {"theta_p_ref": 1.0, "theta_p": 2.0,
                                            "omega_p": 3.0, "M_tb": 4.0}})
    U = np.array([1.0, 2.0, 3.0, 4.0])
    n = 400
    bounds, _, _ = l1_bounds(r, U, 0.0, n)
    for i in range(3):
        u = _worst_case(r, export_like, i, n)
        x = np.zeros(3)
        for uk in u:
            x = r.A @ x + r.B @ uk
        assert x[i] == pytest.approx(bounds[i], rel=1e-12)


def test_integrator_made_a_state_keeps_the_transfer_function():
    """An integrator mixed into two states is separated; the response is unchanged and
    the integrator's row is a unit row."""
    rng = np.random.default_rng(2)
    A0 = np.diag([1.0, 0.9, 0.7])
    T = rng.standard_normal((3, 3))
    A = T @ A0 @ np.linalg.inv(T)
    B, C, D = rng.standard_normal((3, 4)), rng.standard_normal((1, 3)), rng.standard_normal((1, 4))
    r = build_realization(A, B, C, D, 1e-3)
    assert r.transformed and r.integrator is not None
    assert r.A[r.integrator].tolist() == np.eye(3)[r.integrator].tolist()
    z = np.exp(2j * np.pi * np.array([0.5, 5.0, 50.0]) * 1e-3)
    np.testing.assert_allclose(transfer_matrix(r.A, r.B, r.C, r.D, z),
                               transfer_matrix(A, B, C, D, z), rtol=1e-9)


def test_saturation_holds_the_integrator_and_clamps():
    """A constant error: without a clamp the integral grows linearly; with ±1 N·m the
    output never exceeds 1 and the integrator stops once the output is clamped."""
    r = build_realization([[1.0]], [[1e-3, -1e-3, 0, 0]], [[8.0]], [[0.5, -0.5, 0, 0]], 1e-3)
    u = np.tile([1.0, 0.0, 0.0, 0.0], (3000, 1))
    free, clamped = Stepper(r), Stepper(r, saturation=1.0)
    y_free = np.array([free.step(uk) for uk in u])
    y_sat = np.array([clamped.step(uk) for uk in u])
    assert y_free[-1] == pytest.approx(0.5 + 8.0 * 2.999, rel=1e-9)
    assert np.max(np.abs(y_sat)) == 1.0
    # the integral stops at the first sample where 0.5 + 8 z > 1: z = 0.0625 (+ one step)
    assert clamped.x[0] == pytest.approx(0.0625, abs=1.01e-3)


@needs_cc
def test_classical_export_compiles_and_equals_its_euler_form(tmp_path):
    k = ffb_classical()
    res = export_c(k, tmp_path, "ffb_pid", fixed_point=True, saturation=10.0, system="ffb")
    for p in res.files:
        if p.suffix == ".c":
            _compile(CC, p, p.with_suffix(".o"),
                     *(["-mgeneral-regs-only"] if p.name.endswith("_q.c") else []))
    lib = _shared(CC, [res.files[1]], tmp_path / "lib.so")
    A, B, C, D = k.euler_matrices(1e-3)
    u = _inputs(2000) * 0.2
    step = Step(lib, "ffb_pid", A.shape[0], ctypes.c_double)
    x = np.zeros(A.shape[0])
    for uk in u:
        y = float(np.clip((C @ x + D @ uk)[0], -10, 10))
        x = A @ x + B @ uk
        assert step(uk) == pytest.approx(y, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("bad", ["9lives", "int", "a-b", "", "__x", "_Big"])
def test_name_must_be_a_c_identifier(tmp_path, bad):
    with pytest.raises(ParameterError, match="expected a C identifier"):
        export_c(ffb_classical(), tmp_path, bad)
    assert list(tmp_path.iterdir()) == []


def test_the_fixed_point_source_has_no_floating_point(tmp_path):
    res = export_c(ffb_classical(), tmp_path, "k", fixed_point=True, system="ffb")
    text = res.files[3].read_text()
    code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    assert not re.search(r"\b(double|float)\b", code)
    assert INT32_MAX == 2**31 - 1


@needs_cc
def test_the_checks_numpy_fallback_runs_the_loop_as_the_c_code_does(tmp_path):
    """check_export without a compiler runs the same arithmetic: the loop of each of the
    three steppers gives the same θp and M_mot, to the bit, with the library's and with
    numpy's (the sensors' quantization included, which would amplify any difference)."""
    from sysid.controllers.codegen.check import build_library, steppers
    from sysid.controllers.codegen.fixedpoint import design_fixed_point

    r = realization_of(ffb_classical(), system="ffb")
    d = design_fixed_point(r, saturation=2.0)
    lib = build_library(r, d, "k", tmp_path, saturation=2.0, compiler=CC)
    plant = zoh_plant(FFB, 1e-3)
    ref = np.deg2rad(5.0) * np.sin(2 * np.pi * 3.0 * np.arange(1500) * 1e-3)
    c_runs = steppers(r, d, saturation=2.0, lib=lib)
    np_runs = steppers(r, d, saturation=2.0)
    for arith in ("double", "float32", "fixed"):
        th_c, m_c = run_loop(plant, c_runs[arith], ref, limit=2.0)
        th_n, m_n = run_loop(plant, np_runs[arith], ref, limit=2.0)
        np.testing.assert_array_equal(m_c, m_n, err_msg=arith)
        np.testing.assert_array_equal(th_c, th_n, err_msg=arith)
        assert np.ptp(th_c) > np.deg2rad(5.0)  # it tracked the sine


@needs_cc
@pytest.mark.parametrize("order", [0, 1])
@pytest.mark.parametrize("saturation", [None, 0.5])
def test_small_orders_compile_and_step_as_numpy(tmp_path, order, saturation):
    """A static gain (no state: the struct keeps one unused slot) and one state."""
    rng = np.random.default_rng(order)
    r = build_realization(np.full((order, order), 0.5), rng.standard_normal((order, 4)),
                          rng.standard_normal((1, order)), rng.standard_normal((1, 4)), 1e-3)
    res = export_c(r, tmp_path, "k", fixed_point=True, saturation=saturation)
    for p in res.files:
        if p.suffix == ".c":
            _compile(CC, p, p.with_suffix(".o"))
    lib = _shared(CC, [res.files[1], res.files[3]], tmp_path / "lib.so")
    step, model = Step(lib, "k", order, ctypes.c_double), Stepper(r, saturation=saturation)
    u = _inputs(500) * 10
    np.testing.assert_array_equal([step(uk) for uk in u], [model.step(uk) for uk in u])
    fstep, fmodel = Step(lib, "k_q", order, ctypes.c_int32), FixedStepper(res.fixed_point)
    counts = np.round(u / res.fixed_point.in_lsb).astype(np.int64)
    assert [fstep(c) for c in counts] == [fmodel.step(c) for c in counts]


@needs_cc
@pytest.mark.slow
@pytest.mark.parametrize("case,params", [("epas", EPAS), ("ffb", FFB)])
def test_reported_output_noise_is_what_the_loop_shows(exported, case, params):
    """The export's quantization noise at M_mot (roundings of LSB²/12 through the loop with
    the nominal plant, a Lyapunov equation) against the simulated loops: the fixed-point
    and the double controller on a 2 Hz sine without sensor quantization, the RMS of
    their M_mot difference within a factor 2 of the prediction."""
    from sysid.controllers.codegen.check import FixedInSI

    _, res, *_ = exported[case]
    d = res.fixed_point
    plant = zoh_plant(params, 1e-3)
    t = np.arange(8000) * 1e-3
    ref = 0.02 * np.sin(2 * np.pi * 2.0 * t)
    _, m_d = run_loop(plant, Stepper(res.realization), ref, quanta=(0.0, 0.0, 0.0))
    _, m_q = run_loop(plant, FixedInSI(FixedStepper(d), d), ref, quanta=(0.0, 0.0, 0.0))
    measured = np.std((m_q - m_d)[2000:])
    assert 0.5 < measured / d.noise_rms < 2.0, (measured, d.noise_rms)
    assert d.noise_where == "closed loop with the nominal plant"


def test_a_mixed_integrator_is_moved_only_where_anti_windup_or_fixed_point_needs_it(tmp_path):
    """Without a clamp NAME.c holds the given matrices exactly (they read back as the
    same doubles); with one it holds the realization whose integrator row is a unit row."""
    rng = np.random.default_rng(4)
    T = rng.standard_normal((3, 3))
    A = T @ np.diag([1.0, 0.9, 0.7]) @ np.linalg.inv(T)
    B, C, D = rng.standard_normal((3, 4)), rng.standard_normal((1, 3)), rng.standard_normal((1, 4))
    r = build_realization(A, B, C, D, 1e-3)
    assert r.transformed

    def matrix_a(text: str) -> list[float]:
        body = text[text.index("K_A["):text.index("K_B[")].split("=", 1)[1]
        return [float(v) for v in re.findall(r"[-+]?[0-9][0-9.e+-]*", body)]

    plain = export_c(r, tmp_path / "plain", "k").files[1].read_text()
    assert matrix_a(plain) == A.ravel().tolist()
    clamped = export_c(r, tmp_path / "sat", "k", saturation=1.0).files[1].read_text()
    assert matrix_a(clamped) == r.A.ravel().tolist()
    assert "conditional integration" in clamped


def test_fixed_point_refuses_an_unstable_controller(tmp_path):
    r = build_realization([[1.01, 0.0], [0.0, 0.5]], np.ones((2, 4)), [[1.0, 1.0]],
                          np.zeros((1, 4)), 1e-3)
    export_c(r, tmp_path, "k")  # the double code is fine
    with pytest.raises(ParameterError, match="spectral radius 1.01"):
        export_c(r, tmp_path, "k", fixed_point=True)
