"""Fixed-point form of the exported controller: Q formats from the signals' ranges, the
integer step in numpy (int64, or Python integers to watch for wrap-around) and as C99
without any floating point (``NAME_q.h``, ``NAME_q.c``).

Every signal s is an int32 count c with s = c · 2^-f (f its fraction bits):

* inputs: f_j, the largest with |range_j| · 2^f_j ≤ 2^30 (one bit of headroom), and the
  step clamps each input count to ±range_j first (saturating), so that the bounds below
  hold for any input;
* the integrator z (its own state, :mod:`~sysid.controllers.codegen.realization`): its
  range Z = M / |g| (M the saturation, else the M_mot range; g its DC gain to the
  output: the integrator alone can drive the output to M), f_z the largest with
  Z · 2^f_z ≤ 2^31 − 1; it saturates at the limit of its format, which is its
  anti-windup when no ``--saturation`` is given;
* every other state x_i: its peak over the horizon N (default 10 s) is bounded by the l1
  norm of the impulse responses from the inputs (at their ranges) and from z (at its
  format's limit) to x_i, X_i = Σ_j range_j Σ_{k<N} |(A_rr^k [B_r a_rz])_ij|; f_i the
  largest with X_i · 2^f_i ≤ 2^30, so that the format's limit is 2 to 4 times the bound
  (the worst-case overflow margin the export reports, and the tail of A_rr^N is checked
  to be negligible, so the bound holds after the horizon too);
* the output: the same l1 bound (or the saturation).

Each row (a state's update, the output) sums int32 × int32 products in an int64
accumulator with F = f_target + s fraction bits: coefficient a_ik is stored as the int32
round(a_ik · 2^(F − f_k)), s the largest shift with Σ_k |coefficient| ≤ 2^31 − 1, so that
|accumulator| < 2^62 for any int32 operands (no accumulator can overflow); the result is
rounded (half up: ⌊(acc + 2^(s−1)) / 2^s⌋) and saturated to int32.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sysid.controllers.codegen.floating import CPP_CLOSE, CPP_OPEN, header_comment, literal
from sysid.controllers.codegen.realization import SIGNALS, ExportRealization
from sysid.errors import ParameterError
from sysid.frozen import freeze_fields

#: Default input ranges per system (rad, rad, rad/s, N·m) and the M_mot range (N·m).
DEFAULT_RANGES = {
    "epas": {"theta_p_ref": 2 * math.pi, "theta_p": 2 * math.pi, "omega_p": 50.0,
             "M_tb": 20.0, "M_mot": 5.0},
    "ffb": {"theta_p_ref": 2 * math.pi, "theta_p": 2 * math.pi, "omega_p": 50.0,
            "M_tb": 20.0, "M_mot": 15.0},
}
#: The horizon over which no state may overflow, s.
DEFAULT_HORIZON_S = 10.0
INT32_MAX = 2**31 - 1
#: Bound on the sum of |coefficient| of a row (|acc| < 2^62 for any int32 operands).
ROW_BUDGET = 2**31 - 1
#: Largest fraction bits of any format.
MAX_FRAC = 60


@dataclass(frozen=True, eq=False)
class FixedPointDesign:
    """The integer controller: formats, integer coefficients, shifts, and the analysis.

    Attributes
    ----------
    f_in : ndarray of int
        (4,) fraction bits of the inputs; their LSB 2^-f_in.
    in_max : ndarray of int
        (4,) the input ranges in counts (the step clamps to ±in_max).
    f_x : ndarray of int
        (n,) fraction bits of the states.
    f_y : int
        Fraction bits of the output.
    Aq, Bq, Cq, Dq : ndarray of int
        Integer coefficients (int32), shapes of A, B, C, D.
    shift_x : ndarray of int
        (n,) the rounding shift of each state's accumulator.
    shift_y : int
    sat_q : int or None
        The output clamp in output counts.
    integrator : int or None
    integrator_sign : int
        Sign of the integrator's DC gain to the output.
    ranges : dict
        The ranges used (SI), M_mot included.
    horizon_s : float
    bounds_x, bound_y : ndarray, float
        The l1 bounds (SI units of each state, N·m).
    integrator_range : float
        Z (the integrator's range the format was chosen for).
    noise_rms : float
        RMS at the output of the roundings (N·m), see :func:`design_fixed_point`.
    noise_where : str
        "closed loop with the nominal plant" or "controller alone over the horizon".
    tail : float
        ‖A_rr^N‖ at the horizon (the l1 bounds' truncation).
    """

    f_in: np.ndarray
    in_max: np.ndarray
    f_x: np.ndarray
    f_y: int
    Aq: np.ndarray
    Bq: np.ndarray
    Cq: np.ndarray
    Dq: np.ndarray
    shift_x: np.ndarray
    shift_y: int
    sat_q: int | None
    integrator: int | None
    integrator_sign: int
    ranges: dict
    horizon_s: float
    bounds_x: np.ndarray
    bound_y: float
    integrator_range: float
    noise_rms: float = float("nan")
    noise_where: str = ""
    tail: float = 0.0

    def __post_init__(self) -> None:
        freeze_fields(self, [k for k in ("f_in", "in_max", "f_x", "Aq", "Bq", "Cq", "Dq",
                                         "shift_x", "bounds_x")])

    @property
    def in_lsb(self) -> np.ndarray:
        """SI units per input count."""
        return np.ldexp(1.0, -self.f_in.astype(int))

    @property
    def out_lsb(self) -> float:
        """N·m per output count."""
        return math.ldexp(1.0, -int(self.f_y))

    @property
    def x_lsb(self) -> np.ndarray:
        return np.ldexp(1.0, -self.f_x.astype(int))

    def state_margins(self) -> np.ndarray:
        """Format limit / l1 bound of each state (inf for the integrator: it saturates)."""
        limit = INT32_MAX * self.x_lsb
        with np.errstate(divide="ignore"):
            m = np.where(self.bounds_x > 0, limit / np.maximum(self.bounds_x, 1e-300), np.inf)
        if self.integrator is not None:
            m[self.integrator] = np.inf
        return m

    def accumulator_margin_bits(self) -> float:
        """log2(2^63 / the largest |accumulator| any int32 state and input can give):
        Σ|coefficient| · 2^31 of the widest row plus its rounding offset (≥ 1 bit)."""
        rows = [(np.concatenate([a, b]), int(sh)) for a, b, sh in
                zip(self.Aq, self.Bq, self.shift_x, strict=True)]
        rows.append((np.concatenate([self.Cq[0], self.Dq[0]]), int(self.shift_y)))
        worst = max(int(np.sum(np.abs(c))) * 2**31 + (1 << max(sh - 1, 0)) for c, sh in rows)
        return 63.0 - math.log2(worst)

    def summary(self) -> dict[str, Any]:
        """JSON-safe: formats (Q notation: integer bits incl. sign . fraction bits),
        margins, noise."""
        def q(f: int) -> str:  # int32 with f fraction bits: Q(32 - f).f, the sign counted
            return f"Q{32 - int(f)}.{int(f)}"

        margins = self.state_margins()
        finite = margins[np.isfinite(margins)]
        out_margin = INT32_MAX * self.out_lsb / self.bound_y if self.bound_y > 0 else None
        return {
            "inputs": {s: {"format": q(f), "frac_bits": int(f), "lsb": float(lsb),
                           "range": float(self.ranges[s])}
                       for (s, _), f, lsb in zip(SIGNALS, self.f_in, self.in_lsb, strict=True)},
            "states": [{"format": q(f), "frac_bits": int(f), "lsb": float(lsb),
                        "bound": float(b),
                        "margin": (None if not np.isfinite(m) else float(m)),
                        "integrator": i == self.integrator}
                       for i, (f, lsb, b, m) in enumerate(zip(self.f_x, self.x_lsb, self.bounds_x,
                                                              margins, strict=True))],
            "output": {"format": q(self.f_y), "frac_bits": int(self.f_y), "lsb": self.out_lsb,
                       "bound": self.bound_y,
                       "margin": out_margin, "saturation_counts": self.sat_q},
            "accumulator_shifts": [int(s) for s in self.shift_x],
            "output_shift": int(self.shift_y),
            "worst_case_state_margin": float(finite.min()) if finite.size else None,
            "accumulator_margin_bits": self.accumulator_margin_bits(),
            "integrator_range": self.integrator_range,
            "horizon_s": self.horizon_s, "tail_at_horizon": self.tail,
            "output_noise_rms": self.noise_rms, "output_noise_where": self.noise_where,
            "ranges": dict(self.ranges),
        }


def _frac(value: float, top: float) -> int:
    """The largest f with value · 2^f ≤ top (``MAX_FRAC`` for a zero value)."""
    if not value > 0:
        return MAX_FRAC
    return min(MAX_FRAC, math.floor(math.log2(top / value)))


def _row(coef: np.ndarray, f_src: np.ndarray, f_target: int) -> tuple[np.ndarray, int]:
    """Integer coefficients and the shift s of one row (see the module docstring)."""
    coef = np.asarray(coef, dtype=float)
    nz = coef != 0
    if not nz.any():
        return np.zeros(coef.shape, dtype=np.int64), 0
    # the largest s with sum |round(a 2^(f_t + s - f_k))| <= budget
    s_hi = math.floor(math.log2(ROW_BUDGET / np.sum(np.abs(coef[nz]) * np.ldexp(
        1.0, (f_target - f_src[nz]).astype(int))))) + 1
    for s in range(min(s_hi, 62), -64, -1):
        q = np.round(np.ldexp(coef, (f_target + s - f_src).astype(int)))
        if np.sum(np.abs(q)) <= ROW_BUDGET:
            if s < 0:
                raise ParameterError(
                    f"fixed point: a row's coefficients are too large for its target "
                    f"format (shift {s}); give wider --ranges or a scaled realization")
            return q.astype(np.int64), s
    raise ParameterError("fixed point: no shift fits a row's coefficients")  # pragma: no cover


def l1_bounds(r: ExportRealization, U: np.ndarray, Z: float, n_steps: int
              ) -> tuple[np.ndarray, float, float]:
    """l1 bounds of each state (the integrator's own: Z) and of the output over
    ``n_steps``, the inputs bounded by U and the integrator by Z; and ‖A_rr^N‖₂.

    Examples
    --------
    A first-order state x' = 0.5 x + u_0: Σ_k 0.5^k · |u_0| → 2 |u_0|; the output y = x
    the same one step later.

    >>> from sysid.controllers.codegen.realization import build_realization
    >>> r = build_realization([[0.5]], [[1.0, 0, 0, 0]], [[1.0]], np.zeros((1, 4)), 1e-3)
    >>> x, y, tail = l1_bounds(r, np.array([3.0, 1, 1, 1]), 0.0, 60)
    >>> round(float(x[0]), 9), round(y, 9), tail < 1e-17
    (6.0, 6.0, True)
    """
    n, i = r.order, r.integrator
    rest = [k for k in range(n) if k != i]
    Arr = r.A[np.ix_(rest, rest)]
    G = r.B[rest] if i is None else np.column_stack([r.B[rest], r.A[rest, i]])
    w = U if i is None else np.append(U, Z)
    Cr = r.C[0, rest]
    Dz = r.D[0] if i is None else np.append(r.D[0], r.C[0, i])
    sx = np.zeros(G.shape)
    sy = np.abs(Dz).copy()
    M = G.copy()
    for _ in range(n_steps):
        sx += np.abs(M)
        sy += np.abs(Cr @ M)
        M = Arr @ M
    bounds = np.zeros(n)
    bounds[rest] = sx @ w
    if i is not None:
        bounds[i] = Z
    tail = float(np.linalg.norm(np.linalg.matrix_power(Arr, n_steps), 2)) if rest else 0.0
    return bounds, float(sy @ w), tail


def design_fixed_point(r: ExportRealization, *, ranges: dict | None = None,
                       saturation: float | None = None,
                       horizon_s: float = DEFAULT_HORIZON_S, plant: Any = None
                       ) -> FixedPointDesign:
    """Choose the Q formats and integer coefficients of a realization.

    Parameters
    ----------
    r : ExportRealization
    ranges : dict, optional
        {"theta_p_ref", "theta_p", "omega_p", "M_tb", "M_mot"} in SI units (missing keys
        from :data:`DEFAULT_RANGES` of the realization's system, EPAS's without one).
    saturation : float, optional
        The output clamp, N·m (then also the output's and the integrator's range).
    horizon_s : float
        The l1 bounds' horizon, s.
    plant : SteeringParameters, optional
        The nominal plant: the output noise is then the closed loop's.

    Returns
    -------
    FixedPointDesign

    Raises
    ------
    ParameterError
        A range that is not a positive number, an unknown key, a controller unstable
        besides its integrator, or a row whose coefficients do not fit.

    Examples
    --------
    >>> from sysid.controllers.codegen.realization import build_realization
    >>> r = build_realization([[1.0]], [[1e-3, -1e-3, 0, 0]], [[8.0]], [[5.0, -5.0, 0, 0]],
    ...                       1e-3, system="epas")
    >>> d = design_fixed_point(r)
    >>> d.summary()["inputs"]["omega_p"]["format"], d.integrator_range   # 5 N·m / 8
    ('Q8.24', 0.625)
    """
    rng = resolve_ranges(r.system, ranges)
    rest = [k for k in range(r.order) if k != r.integrator]
    rho = float(np.max(np.abs(np.linalg.eigvals(r.A[np.ix_(rest, rest)])))) if rest else 0.0
    if not rho < 1.0:
        raise ParameterError(
            f"fixed point: expected the controller's states, its integrator aside, to be "
            f"stable at h (|eigenvalue| < 1, the l1 bounds of the formats need it), found "
            f"spectral radius {rho:.6g}")
    U = np.array([rng[s] for s, _ in SIGNALS])
    f_in = np.array([_frac(u, 2.0**30) for u in U])
    in_max = np.array([min(INT32_MAX, int(u * 2.0**f)) for u, f in zip(U, f_in, strict=True)])
    Y = float(saturation) if saturation is not None else rng["M_mot"]
    i = r.integrator
    Z, f_z = 0.0, 0
    if i is not None:
        Z = Y / abs(r.integrator_gain) if r.integrator_gain else Y
        f_z = _frac(Z, INT32_MAX)
    n_steps = max(1, int(round(horizon_s / r.h)))
    z_limit = INT32_MAX * math.ldexp(1.0, -f_z)
    bounds, bound_y, tail = l1_bounds(r, U, z_limit, n_steps)
    f_x = np.array([f_z if k == i else _frac(b, 2.0**30) for k, b in enumerate(bounds)],
                   dtype=np.int64)
    f_y = _frac(Y if saturation is not None else bound_y, 2.0**30)
    Aq = np.zeros(r.A.shape, np.int64)
    Bq = np.zeros(r.B.shape, np.int64)
    shift_x = np.zeros(r.order, np.int64)
    f_src = np.concatenate([f_x, f_in])
    for k in range(r.order):
        q, shift_x[k] = _row(np.concatenate([r.A[k], r.B[k]]), f_src, int(f_x[k]))
        Aq[k], Bq[k] = q[:r.order], q[r.order:]
    q, shift_y = _row(np.concatenate([r.C[0], r.D[0]]), f_src, f_y)
    sat_q = None if saturation is None else int(round(saturation * 2.0**f_y))
    design = FixedPointDesign(
        f_in=f_in, in_max=in_max, f_x=f_x, f_y=int(f_y), Aq=Aq, Bq=Bq,
        Cq=q[None, :r.order].copy(), Dq=q[None, r.order:].copy(), shift_x=shift_x,
        shift_y=int(shift_y), sat_q=sat_q, integrator=i,
        integrator_sign=1 if r.integrator_gain >= 0 else -1, ranges=rng, horizon_s=horizon_s,
        bounds_x=bounds, bound_y=bound_y, integrator_range=Z, tail=tail)
    rms, where = output_noise(r, design, n_steps, plant)
    return dataclasses.replace(design, noise_rms=rms, noise_where=where)


def resolve_ranges(system: str | None, ranges: dict | None) -> dict:
    """The ranges of :func:`design_fixed_point`, defaults filled in and checked.

    Examples
    --------
    >>> resolve_ranges("ffb", {"omega_p": 20})["omega_p"], resolve_ranges("ffb", {})["M_mot"]
    (20.0, 15.0)
    """
    base = dict(DEFAULT_RANGES.get(system or "epas", DEFAULT_RANGES["epas"]))
    for key, value in (ranges or {}).items():
        if key not in base:
            raise ParameterError(f"ranges: unknown signal {key!r}; expected some of "
                                 f"{sorted(base)}")
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = float("nan")
        if not (v > 0 and math.isfinite(v)):
            raise ParameterError(f"ranges: {key}: expected a positive number, got {value!r}")
        base[key] = v
    return base


def output_noise(r: ExportRealization, d: FixedPointDesign, n_steps: int, plant: Any
                 ) -> tuple[float, str]:
    """RMS at M_mot of the state and output roundings (uniform, variance LSB²/12 where a
    row rounds), in the loop with the nominal ``plant`` if given (discrete Lyapunov), else
    through the controller alone over the horizon."""
    var = np.where(d.shift_x > 0, d.x_lsb**2 / 12.0, 0.0)
    var_y = d.out_lsb**2 / 12.0 if d.shift_y > 0 else 0.0
    n = r.order
    if plant is not None and n:
        import scipy.linalg

        from sysid.system.loops import sampled_loop, zoh_plant

        p = zoh_plant(plant, r.h)
        loop = sampled_loop(p, (r.A, r.B, r.C, r.D))
        if loop.is_stable():
            E = np.zeros((loop.A.shape[0], n + 1))
            E[4:4 + n, :n] = np.eye(n)
            E[:4, n] = p.Bd[:, 0]
            Q = E @ np.diag(np.append(var, var_y)) @ E.T
            P = scipy.linalg.solve_discrete_lyapunov(loop.A, Q)
            c = loop.C[4]
            return float(math.sqrt(c @ P @ c + var_y)), "closed loop with the nominal plant"
    total = var_y
    M = np.eye(n)
    for _ in range(n_steps if n else 0):
        total += float(np.sum((r.C[0] @ M) ** 2 * var))
        M = r.A @ M
    return float(math.sqrt(total)), "controller alone over the horizon"


# -- the integer step in numpy --------------------------------------------------------------
def _round_shift(acc: Any, s: int) -> Any:
    return acc if s == 0 else (acc + (1 << (s - 1))) >> s


class FixedStepper:
    """The integer step of ``NAME_q_step`` in numpy.

    ``wide=True`` computes with Python integers and records the largest |accumulator| and
    whether any state other than the integrator hit its int32 limit (``saturated``), the
    check that nothing would wrap around.
    """

    def __init__(self, d: FixedPointDesign, *, wide: bool = False) -> None:
        self.d = d
        dt = object if wide else np.int64
        self.M = np.hstack([d.Aq, d.Bq]).astype(dt)
        self.c = np.concatenate([d.Cq[0], d.Dq[0]]).astype(dt)
        self.x = np.zeros(d.f_x.size, dtype=dt)
        self.wide = wide
        self.max_acc = 0
        self.saturated = np.zeros(d.f_x.size, bool)
        self.shifts = [int(s) for s in d.shift_x]

    def step(self, counts: Any) -> int:
        d = self.d
        u = np.clip(np.asarray(counts, dtype=np.int64), -d.in_max, d.in_max)
        v = np.concatenate([self.x, u.astype(self.x.dtype)])
        acc_y = int(self.c @ v) if v.size else 0
        y = _sat(_round_shift(acc_y, d.shift_y))
        accs = self.M @ v if self.x.size else np.zeros(0, dtype=self.x.dtype)
        nxt = np.array([_round_shift(int(a), s) for a, s in zip(accs, self.shifts, strict=True)],
                       dtype=object)
        if self.wide:
            self.max_acc = max([self.max_acc, abs(acc_y), *(abs(int(a)) for a in accs)])
            hit = np.array([abs(v) > INT32_MAX for v in nxt], bool)
            if d.integrator is not None:
                hit[d.integrator] = False
            self.saturated |= hit
        nxt = np.array([_sat(v) for v in nxt], dtype=self.x.dtype)
        if d.sat_q is not None:
            i = d.integrator
            if i is not None:
                dz = d.integrator_sign * int(d.Bq[i] @ u)
                if (y > d.sat_q and dz > 0) or (y < -d.sat_q and dz < 0):
                    nxt[i] = self.x[i]
            y = min(max(y, -d.sat_q), d.sat_q)
        self.x = nxt
        return int(y)


def _sat(v: int) -> int:
    v = int(v)
    return INT32_MAX if v > INT32_MAX else (-INT32_MAX - 1 if v < -INT32_MAX - 1 else v)


# -- C text ---------------------------------------------------------------------------------
def _ints(values: Any) -> str:
    a = np.atleast_1d(np.asarray(values))
    if a.ndim == 1:
        return "{" + ", ".join(_int_literal(v) for v in a) + "}"
    return "{\n    " + ",\n    ".join("{" + ", ".join(_int_literal(v) for v in row) + "}"
                                       for row in a) + "\n}"


def _int_literal(v: Any) -> str:
    v = int(v)
    return "(-2147483647 - 1)" if v == -2**31 else str(v)


def c_header_q(r: ExportRealization, d: FixedPointDesign, name: str) -> str:
    """``NAME_q.h``: the integer state, ``NAME_q_init``, ``NAME_q_step`` and the LSBs (the
    double LSB constants are left out where ``NAME_Q_NO_FLOAT`` is defined)."""
    up = name.upper()
    n = r.order
    fmt = d.summary()
    ins = ", ".join(f"{s} {v['format']}" for s, v in fmt["inputs"].items())
    states = ", ".join(s["format"] for s in fmt["states"]) or "none"
    lines = [f"inputs: {ins}", f"states: {states}",
             f"output: {fmt['output']['format']}; int64 accumulators, rounding half up, "
             "saturating to int32",
             f"no state overflows for inputs within their ranges over {d.horizon_s:g} s "
             f"(worst-case margin {_g(fmt['worst_case_state_margin'])}x the l1 bound); "
             f"accumulator margin {fmt['accumulator_margin_bits']:.2f} bits",
             "the step clamps each input to its range (NAME_Q_IN_MAX counts)".replace(
                 "NAME", up)]
    if d.integrator is not None:
        lines.append(f"integrator: state {d.integrator}, saturates at its format's limit "
                     f"({d.integrator_range:.6g} in its units)")
    if d.sat_q is not None:
        lines.append("anti-windup: conditional integration (the integrator held while the "
                     "output is clamped and its increment drives it further)")
    guard = f"{up}_Q_H"
    return (header_comment(r, f"{name}_q.h", "discrete controller step, fixed point "
                           "(int32 counts)", "\n".join(lines))
            + f"#ifndef {guard}\n#define {guard}\n\n#include <stdint.h>\n\n"
            + CPP_OPEN
            + f"#ifndef {up}_NX\n#define {up}_NX {n}\n#endif\n"
            + f"#define {up}_Q_NX {n}\n\n"
            + f"typedef struct {{ int32_t x[{f'{up}_NX' if n else '1'}]; }} {name}_q_state;\n\n"
            + f"void    {name}_q_init({name}_q_state *s);\n"
            + f"int32_t {name}_q_step({name}_q_state *s, const int32_t in[4]);"
            + "  /* inputs and output in counts */\n\n"
            + "/* fraction bits: SI value = count * 2^-frac */\n"
            + f"#define {up}_Q_OUT_FRAC {d.f_y}\n"
            + "".join(f"#define {up}_Q_IN_FRAC_{k} {int(f)}\n" for k, f in enumerate(d.f_in))
            + f"\n#ifndef {up}_Q_NO_FLOAT\n"
            + f"static const double {up}_Q_IN_LSB[4] = "
            + "{" + ", ".join(literal(v) for v in d.in_lsb) + "};  /* SI units per input count */\n"
            + f"static const double {up}_Q_OUT_LSB = {literal(d.out_lsb)};"
            + "  /* N*m per output count */\n"
            + "#endif\n\n" + CPP_CLOSE
            + f"#endif /* {guard} */\n")


def c_source_q(r: ExportRealization, d: FixedPointDesign, name: str) -> str:
    """``NAME_q.c``: integer arithmetic only."""
    up, n = name.upper(), r.order
    p = f"{up}_Q"
    parts = [header_comment(r, f"{name}_q.c", "fixed-point step (no floating point)"),
             f"#define {up}_Q_NO_FLOAT\n#include \"{name}_q.h\"\n\n"]
    if n:
        parts.append(f"static const int32_t {p}_A[{n}][{n}] = {_ints(d.Aq)};\n"
                     f"static const int32_t {p}_B[{n}][4] = {_ints(d.Bq)};\n"
                     f"static const int32_t {p}_C[{n}] = {_ints(d.Cq[0])};\n"
                     f"static const int {p}_SHIFT[{n}] = {_ints(d.shift_x)};\n")
    parts.append(f"static const int32_t {p}_D[4] = {_ints(d.Dq[0])};\n"
                 f"static const int32_t {p}_IN_MAX[4] = {_ints(d.in_max)};\n\n")
    parts.append(_helpers_text(name))
    parts.append(f"void {name}_q_init({name}_q_state *s)\n{{\n    int i;\n"
                 f"    for (i = 0; i < {max(n, 1)}; ++i) {{\n        s->x[i] = 0;\n    }}\n}}\n\n")
    parts.append(_step_text(d, name, n))
    return "".join(parts)


def _g(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3g}"


def _helpers_text(name: str) -> str:
    return (f"static int32_t {name}_q_sat32(int64_t v)\n{{\n"
            "    if (v > INT32_MAX) {\n        return INT32_MAX;\n    }\n"
            "    if (v < INT32_MIN) {\n        return INT32_MIN;\n    }\n"
            "    return (int32_t)v;\n}\n\n"
            "/* floor((v + 2^(s-1)) / 2^s): rounding half up, without shifting a negative "
            "value */\n"
            f"static int64_t {name}_q_round(int64_t v, int s)\n{{\n"
            "    int64_t t;\n    if (s == 0) {\n        return v;\n    }\n"
            "    t = v + ((int64_t)1 << (s - 1));\n"
            "    if (t >= 0) {\n        return t >> s;\n    }\n"
            "    return -((-t + ((int64_t)1 << s) - 1) >> s);\n}\n\n")


def _step_text(d: FixedPointDesign, name: str, n: int) -> str:
    up = f"{name.upper()}_Q"
    body = [f"int32_t {name}_q_step({name}_q_state *s, const int32_t in[4])\n{{",
            "    int32_t u[4];"]
    if n:
        body.append(f"    int32_t next[{n}];")
    body.append("    int64_t acc = 0;\n    int32_t y;\n    int " +
                ("i, j;" if n else "j;\n    (void)s;"))
    body.append("    for (j = 0; j < 4; ++j) {\n"
                f"        u[j] = in[j] > {up}_IN_MAX[j] ? {up}_IN_MAX[j] : "
                f"(in[j] < -{up}_IN_MAX[j] ? -{up}_IN_MAX[j] : in[j]);\n    }}")
    if n:
        body.append(f"    for (i = 0; i < {n}; ++i) {{\n"
                    f"        acc += (int64_t){up}_C[i] * s->x[i];\n    }}")
    body.append(f"    for (j = 0; j < 4; ++j) {{\n"
                f"        acc += (int64_t){up}_D[j] * u[j];\n    }}\n"
                f"    y = {name}_q_sat32({name}_q_round(acc, {d.shift_y}));")
    if n:
        body.append(f"    for (i = 0; i < {n}; ++i) {{\n        acc = 0;\n"
                    f"        for (j = 0; j < {n}; ++j) {{\n"
                    f"            acc += (int64_t){up}_A[i][j] * s->x[j];\n        }}\n"
                    f"        for (j = 0; j < 4; ++j) {{\n"
                    f"            acc += (int64_t){up}_B[i][j] * u[j];\n        }}\n"
                    f"        next[i] = {name}_q_sat32({name}_q_round(acc, {up}_SHIFT[i]));\n"
                    "    }")
    if d.sat_q is not None:
        sat = int(d.sat_q)
        if d.integrator is not None:
            i = d.integrator
            sign = "" if d.integrator_sign > 0 else "-"
            body.append(f"    acc = 0;\n    for (j = 0; j < 4; ++j) {{\n"
                        f"        acc += (int64_t){up}_B[{i}][j] * u[j];\n    }}\n"
                        f"    acc = {sign}acc;  /* the integrator's drive on the output */\n"
                        f"    if ((y > {sat} && acc > 0) || (y < -{sat} && acc < 0)) {{\n"
                        f"        next[{i}] = s->x[{i}];  /* conditional integration */\n    }}")
        body.append(f"    if (y > {sat}) {{\n        y = {sat};\n    }} else if (y < -{sat}) {{\n"
                    f"        y = -{sat};\n    }}")
    if n:
        body.append(f"    for (i = 0; i < {n}; ++i) {{\n        s->x[i] = next[i];\n    }}")
    body.append("    return y;\n}\n")
    return "\n".join(body)
