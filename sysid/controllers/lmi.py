"""LMI H∞ engine (Gahinet & Apkarian 1994; change of variables of Scherer, Gahinet & Chilali
1997) solved by Clarabel directly, optionally with the disc region |1 + hλ| ≤ 1.

The LMIs are affine in the decision variables: their coefficient matrices are assembled
with numpy in Clarabel's ``PSDTriangleConeT`` convention (:class:`_Lmis`) and the solver is
called without a modelling layer (cvxpy's compilation was 11 % of the engine's time).

Variables X, Y (n×n), Â, B̂, Ĉ, D̂, γ. Bounded-real LMI of the closed loop in the
linearizing variables, positivity [[Y, I], [I, X]] ≻ 0, and for the disc (Chilali &
Gahinet 1996, centre −1/h, radius 1/h) the congruent O(1) form

    [[−X_v, √h·A_v], [√h·A_vᵀ, A_v + A_vᵀ]] ⪯ 0,
    X_v = [[Y, I], [I, X]],  A_v = [[AY + B₂Ĉ, A + B₂D̂C₂], [Â, XA + B̂C₂]],

which is the textbook [[−X_v, X_v + hA_v], [·, −X_v]] ⪯ 0 after the congruence
[[I, 0], [I, I]] and a 1/√h scaling: its information is O(1), not O(h) buried in an
O(1) cancellation.

Steps (each measured; see docs/hinf-reproduction.md and :func:`lmi_hinf`): frequency
and I/O/state scaling; minimize γ (X, Y optionally bounded; in the first start a quick
solve first, without iterative refinement, kept when "Solved" and its controller
verifies: :data:`_QUICK`); recover the controller with N Mᵀ = I − XY split by an SVD
and linear solves, and verify it; only if it misses γ_min
by more than the back-off, re-solve at (1 + ``backoff``)·γ_min maximizing t with
[[Y, I], [I, X]] ⪰ tI (conditioning of I − XY) and keep the better verified controller;
re-balance by a full congruence from X, Y and repeat, keeping the best verified pass;
compare with the Riccati γ*.

The region is by default imposed through the exact disc → half-plane map of the Riccati
engine instead (``region_form="mobius"``); the congruent form above is
``region_form="chilali"``.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.controllers import riccati
from sysid.errors import InfeasibleError, ParameterError, VerificationError
from sysid.frozen import read_only
from sysid.options import with_overrides

log = logging.getLogger(__name__)


def _sym(M):
    return 0.5 * (M + M.T)


def _blocks(P, nmeas: int, ncon: int) -> dict[str, np.ndarray]:
    from sysid.controllers.augmentation import partition

    return partition(P, nmeas, ncon)


#: Clarabel settings of every solve: ``faer`` on one thread and no chordal decomposition,
#: the faster on these small dense problems (measured: docs/hinf-reproduction.md).
_SETTINGS = {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "max_iter": 500,
             "direct_solve_method": "faer", "max_threads": 1,
             "chordal_decomposition_enable": False}
#: Clarabel's own defaults for the keys :data:`_SETTINGS` changes (the later starts: the
#: settings the paper-plant figures were measured with; docs/hinf-reproduction.md).
_DEFAULTS = {"direct_solve_method": "auto", "max_threads": 0,
             "chordal_decomposition_enable": True}
#: The retries after a failed first solve: QDLDL with chordal decomposition, then looser
#: tolerances and more regularization (faer fails on the paper plants' unbounded starts).
_FALLBACKS = ({"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "max_iter": 500,
               "direct_solve_method": "qdldl"},
              {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7, "max_iter": 500,
               "static_regularization_constant": 1e-7, "chordal_decomposition_enable": False,
               "direct_solve_method": "qdldl"})
#: The first start's first γ-min solve (:func:`_core`), kept only when it ends "Solved"
#: and its controller meets γ_min up to the back-off: no iterative refinement (most of
#: Clarabel's time on easy plants), hence tolerances 1e-8 and an iteration cap
#: (measured: docs/hinf-reproduction.md, "LMI engine: solver settings").
_QUICK = {"iterative_refinement_enable": False, "max_iter": 40,
          "tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8, "tol_feas": 1e-8}
_STATUS = {"Solved": "optimal", "AlmostSolved": "optimal_inaccurate"}
#: Settings older Clarabel builds do not have (not set there).
_NEWER_SETTINGS = frozenset({"direct_solve_method", "max_threads"})


@functools.lru_cache(maxsize=64)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(k, l), k ≤ l: the free entries of a symmetric n×n variable, in :func:`_svec` order.
    Cached: ``np.tril_indices`` was 1 ms of a 7 ms synthesis on a 3-state plant."""
    l, k = np.tril_indices(n)
    k.flags.writeable = l.flags.writeable = False
    return k, l


@functools.lru_cache(maxsize=64)
def _svec_weights(m: int) -> np.ndarray:
    k, l = _pairs(m)
    w = np.where(k == l, 1.0, np.sqrt(2.0))
    w.flags.writeable = False
    return w


def _svec(M: np.ndarray) -> np.ndarray:
    """Clarabel's ``PSDTriangleConeT`` vector of the symmetric matrices in ``M[..., m, m]``:
    the upper triangle column by column, off-diagonal entries times √2."""
    k, l = _pairs(M.shape[-1])
    return M[..., l, k] * _svec_weights(M.shape[-1])


class _Lmis:
    """Affine LMIs F0 + Σ x_i F_i ⪯ 0 in named matrix variables, assembled with numpy once
    per problem and handed to Clarabel directly (no modelling layer: cvxpy's compilation
    was 11 % of the engine's time, and one was paid per solve).

    ``variables``: (name, n) for a symmetric n×n variable, (name, (p, q)) for a general one.
    """

    def __init__(self, variables):
        self.index, off = {}, 0
        for name, shape in variables:
            size = shape * (shape + 1) // 2 if isinstance(shape, int) else shape[0] * shape[1]
            self.index[name] = (off, off + size, shape)
            off += size
        self.nvar = off
        self.blocks: list[dict[str, Any]] = []

    def lmi(self, sizes) -> dict[str, Any]:
        """A new LMI of block sizes ``sizes`` (all entries zero)."""
        m = int(sum(sizes))
        L = {"F": np.zeros((self.nvar, m, m)), "F0": np.zeros((m, m)),
             "at": np.concatenate([[0], np.cumsum(sizes)]).astype(int)}
        self.blocks.append(L)
        return L

    def term(self, L, name: str, left: np.ndarray, right: np.ndarray, i: int, j: int) -> None:
        """Add left·V·right in block (i, j) and its transpose in block (j, i) (on a diagonal
        block: left·V·right + (left·V·right)ᵀ)."""
        a, b, shape = self.index[name]
        if isinstance(shape, int):
            S = np.einsum("ik,lj->klij", left, right)
            k, l = _pairs(shape)
            coef = np.where((k == l)[:, None, None], S[k, l], S[k, l] + S[l, k])
        else:
            coef = np.einsum("ia,bj->abij", left, right).reshape(
                b - a, left.shape[0], right.shape[1])
        r, c = L["at"][i], L["at"][j]
        L["F"][a:b, r:r + coef.shape[1], c:c + coef.shape[2]] += coef
        L["F"][a:b, c:c + coef.shape[2], r:r + coef.shape[1]] += coef.transpose(0, 2, 1)

    def const(self, L, M: np.ndarray, i: int, j: int) -> None:
        """Add the data M in block (i, j) and Mᵀ in block (j, i)."""
        r, c = L["at"][i], L["at"][j]
        L["F0"][r:r + M.shape[0], c:c + M.shape[1]] += M
        L["F0"][c:c + M.shape[1], r:r + M.shape[0]] += M.T

    def value(self, x: np.ndarray, name: str) -> np.ndarray:
        a, b, shape = self.index[name]
        if not isinstance(shape, int):
            return x[a:b].reshape(shape)
        k, l = _pairs(shape)
        V = np.zeros((shape, shape))
        V[k, l] = x[a:b]
        V[l, k] = x[a:b]
        return V

    def solve(self, objective: dict[str, float], solver_opts: dict[str, Any],
              quick: bool = False) -> tuple[str, np.ndarray | None]:
        """Minimize Σ objective[name]·name (scalar variables) subject to every LMI; returns
        the status ("optimal", "optimal_inaccurate", or why not) and the solution. A failed
        first solve is retried with :data:`_FALLBACKS`. ``quick``: the one attempt of
        :data:`_QUICK` instead, its solution returned only when "Solved"."""
        import clarabel
        import scipy.sparse as sp

        A = sp.csc_matrix(np.vstack([_svec(L["F"]).T for L in self.blocks]))
        b = np.concatenate([_svec(-L["F0"]) for L in self.blocks])
        cones = [clarabel.PSDTriangleConeT(int(L["F0"].shape[0])) for L in self.blocks]
        q = np.zeros(self.nvar)
        for name, w in objective.items():
            q[self.index[name][0]] = w
        Pq = sp.csc_matrix((self.nvar, self.nvar))
        status = "not solved"
        failed = []  # the settings of the attempts that ran and failed
        attempts = ([{**_SETTINGS, **_QUICK, **solver_opts}] if quick else
                    [dict(_SETTINGS, **solver_opts),
                     *(dict(f, **solver_opts) for f in _FALLBACKS)])
        for attempt in attempts:
            settings = clarabel.DefaultSettings()
            settings.verbose = False
            for key, value in attempt.items():
                if key in _NEWER_SETTINGS and not hasattr(settings, key):
                    continue  # an older Clarabel build: its one linear solver and threads
                setattr(settings, key, value)
            # an attempt with exactly the settings of a failed one repeats its iterates to
            # the same failure: not run (docs/hinf-reproduction.md). A solve that raised
            # has not failed on its iterates and is not counted.
            if failed and _path(settings) in failed:
                continue
            try:
                sol = clarabel.DefaultSolver(Pq, q, A, b, cones, settings).solve()
            except (RuntimeError, ValueError) as exc:  # e.g. a linear solver not built in
                status = f"solver_error: {str(exc).splitlines()[0][:100]}"
                continue
            status = _STATUS.get(str(sol.status), f"solver_error: {sol.status}")
            if status == "optimal" or (status == "optimal_inaccurate" and not quick):
                return status, np.asarray(sol.x, dtype=float)
            failed.append(_path(settings))
        return status, None


def _path(settings) -> dict[str, Any]:
    """Every scalar Clarabel setting: what decides a solve's iterates."""
    return {key: getattr(settings, key) for key in dir(settings)
            if not key.startswith("_")
            and isinstance(getattr(settings, key), (bool, int, float, str))}


class LmiAccuracyWarning(UserWarning):
    """The LMI optimum is further above the Riccati γ* than the engine's stated accuracy."""


#: Stated accuracy of the engine against the verified Riccati γ* (relative).
GAMMA_RTOL = 0.01

#: Bounds on X and Y tried, in the scaled coordinates, when the unbounded problem fails or
#: ends above the stated accuracy (the paper plants' near-optimal X, Y are unbounded).
FALLBACK_BOUNDS = (1e6, 1e4)

#: The region forms of :func:`lmi_hinf`.
REGION_FORMS = ("mobius", "chilali")


@dataclass(frozen=True)
class LmiOptions:
    """Options of :func:`lmi_hinf` (each also accepted as a keyword argument).

    Attributes
    ----------
    gamma_max : float, default 1e7
        Largest γ accepted.
    backoff : float, default 0.005
        Relative γ back-off of the conditioning step, run only when the γ-min solution's
        controller misses γ_min by more than it; that step's γ_design = (1 + backoff)·γ_min.
    bound : float, optional
        Bound on X and Y (in the scaled coordinates of each pass). Unbounded by default,
        with :data:`FALLBACK_BOUNDS` tried in turn if no unbounded start gives a controller
        within :data:`GAMMA_RTOL` of γ*, until one gives a controller.
    scale : bool, default True
        Scaling and balancing passes (steps 1–2 of :func:`lmi_hinf`).
    balance_passes : int, default 6
        Number of re-balanced passes after the first.
    conditioning : bool, default True
        Run the second, conditioning solve of each pass.
    solver_opts : mapping, default {}
        Extra Clarabel settings (read-only); ``equilibrate_enable`` chooses the first
        starts' equilibration.
    strict : float, default 1e-8
        Relative strictness margin of the LMIs.
    freq_scale : float, "auto" or None, default "auto"
        Solve for G(ω0·s) instead of G(s), ω0 = ``freq_scale`` rad/s (A/ω0, B/√ω0, C/√ω0:
        the H∞ norm is unchanged) and map the controller back. ``"auto"``: ω0 = the largest
        |eigenvalue| of A, which brings the plant's fastest mode to 1 (measured on the
        paper plants: docs/hinf-reproduction.md).
    region_form : {"mobius", "chilali"}, default "mobius"
        How a region is imposed (:func:`lmi_hinf`).
    reference : bool, default True
        Compare with the Riccati γ* (step 3 of :func:`lmi_hinf`).

    Raises
    ------
    ParameterError
        A value out of its range.

    Examples
    --------
    >>> LmiOptions(backoff=0.01).balance_passes
    6
    >>> LmiOptions(region_form="circle")
    Traceback (most recent call last):
    ...
    sysid.errors.ParameterError: lmi: region_form: expected 'mobius' or 'chilali', got 'circle'
    """

    gamma_max: float = 1e7
    backoff: float = 0.005
    bound: float | None = None
    scale: bool = True
    balance_passes: int = 6
    conditioning: bool = True
    solver_opts: Mapping[str, Any] = field(default_factory=dict)
    strict: float = 1e-8
    freq_scale: float | str | None = "auto"
    region_form: str = "mobius"
    reference: bool = True

    def __post_init__(self) -> None:
        if self.region_form not in REGION_FORMS:
            raise ParameterError(f"lmi: region_form: expected 'mobius' or 'chilali', got "
                                 f"{self.region_form!r}")
        for key in ("gamma_max", "backoff", "strict"):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value) or value < 0 or (key == "gamma_max"
                                                                 and value == 0):
                raise ParameterError(f"lmi: {key}: expected a finite number "
                                     f"{'> 0' if key == 'gamma_max' else '>= 0'}, "
                                     f"got {value!r}")
        if self.bound is not None and not _positive(self.bound):
            raise ParameterError(f"lmi: bound: expected None or a finite number > 0, got "
                                 f"{self.bound!r}")
        if isinstance(self.balance_passes, bool) or not isinstance(self.balance_passes, int) \
                or self.balance_passes < 0:
            raise ParameterError(f"lmi: balance_passes: expected an integer >= 0, got "
                                 f"{self.balance_passes!r}")
        if not (self.freq_scale is None or self.freq_scale == "auto"
                or _positive(self.freq_scale)):
            raise ParameterError(f"lmi: freq_scale: expected 'auto', None or a finite "
                                 f"number > 0 (rad/s), got {self.freq_scale!r}")
        if not isinstance(self.solver_opts, Mapping | None):
            raise ParameterError(f"lmi: solver_opts: expected a mapping of Clarabel "
                                 f"settings, got {type(self.solver_opts).__name__}")
        object.__setattr__(self, "solver_opts", read_only(dict(self.solver_opts or {})))


def _positive(value: Any) -> bool:
    return (not isinstance(value, bool) and isinstance(value, int | float)
            and math.isfinite(value) and value > 0)


@dataclass(frozen=True)
class LmiDiagnostics(Mapping):
    """What :func:`lmi_hinf` measured, read-only; also a mapping of the set fields (the
    ``info`` of :class:`sysid.controllers.hinf.HinfResult` is built from it).

    Attributes
    ----------
    engine : str
        ``"clarabel"``.
    scaled : bool
        Scaling and balancing passes ran (``scale``).
    balance_history : str
        One entry per pass of every start, ``"; "``-separated.
    status : str
        The kept pass's solver status.
    equilibration : bool
        Clarabel's equilibration in the kept pass.
    certificate : str
        ``"lmi"``, or ``"verified norm (lmi solution inaccurate)"`` where the verified
        norm is above the LMI γ.
    solve_time_s : float
    gamma_min, recovery_cond, X_norm, Y_norm : float or None
        The kept pass's γ-min optimum, cond(I − XY) of the recovery, ‖X‖₂, ‖Y‖₂.
    t_conditioning : float or None
        max t of the conditioning solve, where its controller was kept.
    bound : float or None
        Bound on X, Y of the kept pass; ``bound_saturated``: whether it binds.
    reference : bool
        The Riccati γ* was consulted (``riccati_probes`` SLICOT calls);
        ``gamma_riccati`` is γ* where it was searched (else None), ``gamma_riccati_lower``
        the largest γ SLICOT refused, ``gamma_excess`` γ/γ* − 1 (or its bound
        γ/γ_lower − 1 where one refusal settled the check); the last two None where SLICOT
        gives no reference.
    freq_scale : float or None
        ω0 of a frequency-scaled solve, rad/s.
    region_form : str or None
        How the region was imposed, where ``region_form="mobius"`` mapped it.
    """

    engine: str
    scaled: bool
    balance_history: str
    status: str
    equilibration: bool
    certificate: str
    solve_time_s: float
    gamma_min: float | None = None
    recovery_cond: float | None = None
    X_norm: float | None = None
    Y_norm: float | None = None
    t_conditioning: float | None = None
    bound: float | None = None
    bound_saturated: bool | None = None
    reference: bool = False
    gamma_riccati: float | None = None
    gamma_riccati_lower: float | None = None
    gamma_excess: float | None = None
    riccati_probes: int | None = None
    freq_scale: float | None = None
    region_form: str | None = None

    #: The keys in the order the engine's info dict had them.
    _ORDER = ("engine", "scaled", "balance_history", "status", "equilibration", "gamma_min",
              "recovery_cond", "X_norm", "Y_norm", "t_conditioning", "certificate", "bound",
              "bound_saturated", "gamma_riccati", "gamma_riccati_lower", "gamma_excess",
              "riccati_probes", "solve_time_s", "freq_scale", "region_form")

    def _present(self, key: str) -> bool:
        if key in ("gamma_riccati", "riccati_probes"):
            return self.reference
        if key in ("gamma_riccati_lower", "gamma_excess"):
            return self.reference and getattr(self, key) is not None
        return getattr(self, key) is not None

    def __getitem__(self, key: str) -> Any:
        if key not in self._ORDER or not self._present(key):
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        return (key for key in self._ORDER if self._present(key))

    def __len__(self) -> int:
        return sum(1 for _ in self)


def lmi_hinf(P, nmeas: int, ncon: int, *, region=None, options: LmiOptions | None = None,
             **overrides: Any) -> tuple[Any, float, LmiDiagnostics]:
    """LMI synthesis; returns (K, γ_design, diagnostics) with u = K ν (D22 handled by a loop
    shift).

    What makes it accurate on badly scaled plants (each step measured; see
    docs/hinf-reproduction.md):

    1. time is scaled (``freq_scale``); controls and measurements are scaled to unit-norm
       columns of [B2; D12] and rows of [C2, D21], the states by an Osborne balancing of
       [[A, B], [C, 0]] on the states only (as MATLAB ``hinfsyn``'s AutoScale); the
       controller is unscaled afterwards;
    2. every pass re-solves in the coordinates that balance the previous pass's X and Y by
       a full congruence (the LMI analogue of balanced realization), and each pass's
       controller is formed and its closed-loop norm recomputed (ab13dd): the *best
       verified* pass is kept, never simply the last;
    3. a solver's "optimal" is not taken on trust: the best verified γ is compared with the
       Riccati γ* (SLICOT; :class:`_RiccatiCheck`: one refused probe at γ/(1 + tol) where
       that settles it, else the verified search) and, while more than :data:`GAMMA_RTOL`
       above it, the passes are repeated from the plant's own coordinates, with Clarabel's
       equilibration switched the other way, and (without ``bound``) with the bounds
       :data:`FALLBACK_BOUNDS` on X and Y;
    4. a γ still above γ*·(1 + GAMMA_RTOL) is reported (``gamma_excess``) with an
       :class:`LmiAccuracyWarning`, and a bound on X, Y that saturates is reported
       (``bound_saturated``), as MATLAB's LMI log prints its f-radius saturation.

    Parameters
    ----------
    P : control.StateSpace
        Continuous generalized plant.
    nmeas, ncon : int
        Number of measurements (last outputs) and controls (last inputs).
    region : Disc, optional
        Closed-loop poles in |1 + hλ| ≤ 1. ``region_form="mobius"`` (default) solves the
        LMI on the exact image of the disc, λ = μ/(1 − hμ/2) (the same map as the Riccati
        engine, :func:`sysid.controllers.riccati.disc_to_lhp`): poles in the disc by
        construction and γ the norm on the circle, an upper bound of the continuous norm by
        maximum modulus. ``"chilali"`` imposes the region LMI of Chilali & Gahinet (1996)
        in its congruent O(1) form instead (module docstring), sharing the Lyapunov matrix.
    options : LmiOptions, optional
        Default ``LmiOptions()``.
    **overrides
        Any field of :class:`LmiOptions` (``backoff=0.01``, …), applied on ``options``.

    Returns
    -------
    K : control.StateSpace
    gamma : float
        γ design: the larger of the LMI γ and the verified closed-loop norm.
    diagnostics : LmiDiagnostics

    Raises
    ------
    ParameterError
        A discrete plant, ``nmeas``/``ncon`` not within the plant's channels, an unknown
        keyword, an option out of range, or a ``freq_scale`` with the chilali region form.
    InfeasibleError
        No pass produced a stabilizing controller, or γ above ``gamma_max``.

    Examples
    --------
    >>> import control
    >>> P = control.augw(control.tf([1], [1, 1]), control.tf([1], [1, 1e-2]),
    ...                  control.tf([0.1], [1]))
    >>> lmi_hinf(P, 1, 1, backof=0.01)
    Traceback (most recent call last):
    ...
    sysid.errors.ParameterError: lmi_hinf(): unknown option 'backof': expected a field of \
LmiOptions (gamma_max, backoff, bound, scale, balance_passes, conditioning, solver_opts, \
strict, freq_scale, region_form, reference)
    """
    t0 = time.perf_counter()
    opts = with_overrides(options, LmiOptions, overrides, "lmi_hinf")
    _check_problem(P, nmeas, ncon, region, opts)
    if region is not None and opts.region_form == "mobius":
        return _via_disc_map(P, nmeas, ncon, region, opts)
    w0 = _frequency_scale(P, region, opts.freq_scale)
    if w0 is not None:
        return _via_frequency_scale(P, nmeas, ncon, w0, opts)
    return _solve(P, nmeas, ncon, region, opts, t0)


def _check_problem(P, nmeas: int, ncon: int, region, opts: LmiOptions) -> None:
    """ParameterError for a problem :func:`lmi_hinf` cannot pose."""
    if P.dt not in (0, None):
        raise ParameterError(f"lmi: only continuous plants are supported, got dt = {P.dt!r}")
    for name, value, total, what in (("nmeas", nmeas, P.noutputs, "outputs"),
                                     ("ncon", ncon, P.ninputs, "inputs")):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) \
                or not 1 <= value < total:
            raise ParameterError(f"lmi: {name}: expected an integer in [1, {total - 1}] "
                                 f"(the plant has {total} {what}), got {value!r}")
    if region is not None and not _positive(getattr(region, "h", None)):
        raise ParameterError(f"lmi: region: expected a Disc or None, got {region!r}")
    if region is not None and opts.region_form == "chilali" and opts.freq_scale not in (
            None, "auto"):
        raise ParameterError("lmi: freq_scale with the chilali region form is not supported")


def _via_disc_map(P, nmeas: int, ncon: int, region, opts: LmiOptions):
    """The region by the exact disc → half-plane map: solve on the image, map K back."""
    Ks, gamma, diag = lmi_hinf(riccati.disc_to_lhp(P, region.h), nmeas, ncon, options=opts)
    diag = dataclasses.replace(diag, region_form="mobius: lambda = mu/(1 - h mu/2), exact disc")
    return riccati.disc_to_lhp(Ks, -region.h), gamma, diag


def _frequency_scale(P, region, freq_scale) -> float | None:
    """ω0 of the time scaling, or None (the chilali region is stated in the plant's time)."""
    if freq_scale == "auto" and region is not None:
        return None
    if freq_scale == "auto":
        eig = np.abs(np.linalg.eigvals(np.asarray(P.A, dtype=float))) if P.nstates else [0]
        w0 = float(np.max(eig))
        return w0 if np.isfinite(w0) and abs(np.log10(max(w0, 1e-300))) > 0.3 else None
    return None if freq_scale is None else float(freq_scale)


def _via_frequency_scale(P, nmeas: int, ncon: int, w0: float, opts: LmiOptions):
    """Solve for G(ω0·s) (the H∞ norm unchanged) and map the controller back."""
    import control

    r0 = np.sqrt(w0)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
    Ks, gamma, diag = lmi_hinf(control.ss(A / w0, B / r0, C / r0, D), nmeas, ncon,
                               options=dataclasses.replace(opts, freq_scale=None))
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(m, dtype=float)) for m in
                      (Ks.A, Ks.B, Ks.C, Ks.D))
    diag = dataclasses.replace(diag, freq_scale=w0)
    return control.ss(Ak * w0, Bk * r0, Ck * r0, Dk), gamma, diag


def _solve(P, nmeas: int, ncon: int, region, opts: LmiOptions, t0: float):
    """The engine proper on a continuous plant in its own time: every start, the best
    verified controller, its diagnostics."""
    import control

    b = _blocks(P, nmeas, ncon)
    P0 = control.ss(P.A, P.B, P.C, np.block([[b["D11"], b["D12"]],
                                             [b["D21"], np.zeros_like(b["D22"])]]))
    check = _RiccatiCheck(P0, nmeas, ncon) if opts.reference else None
    best, history = _best_start(P0, b, nmeas, ncon, region, opts, check)
    if best is None:
        raise InfeasibleError(f"lmi: no pass gave a stabilizing controller ({history[-1]})")
    gamma = max(best["gamma"], best["gamma_verified"])
    if gamma > opts.gamma_max:
        raise InfeasibleError(f"lmi: gamma {gamma:.4g} above gamma_max {opts.gamma_max:g}")
    K = best["K"]
    if np.any(b["D22"]):
        K = control.feedback(K, control.ss([], [], [], b["D22"]), sign=-1)
    diag = _diagnostics(best, gamma, history, opts, check, time.perf_counter() - t0)
    return K, float(gamma), diag


def _starts(opts: LmiOptions, equilibrate: bool) -> list[tuple[bool, bool, float | None]]:
    """(autoscale, equilibrate, bound on X, Y) of every start, in order: scaled then plain
    coordinates, each with equilibration off then on; without a bound of the caller's, the
    unbounded starts, then each of :data:`FALLBACK_BOUNDS`."""
    bounds = (opts.bound, *FALLBACK_BOUNDS) if opts.bound is None else (opts.bound,)
    return [(autoscale, eq, xy_bound)
            for xy_bound in bounds
            for eq in (equilibrate, not equilibrate)
            for autoscale in ((True, False) if opts.scale else (False,))]


def _best_start(P0, b, nmeas: int, ncon: int, region, opts: LmiOptions, check):
    """The best verified pass over the starts (:func:`_starts`), stopping at the first
    within the stated accuracy of γ*; and the history of every pass."""
    settings = dict(opts.solver_opts)
    equilibrate = bool(settings.pop("equilibrate_enable", False))
    passes = opts.balance_passes if opts.scale else 0
    # a pass is good enough within the back-off of γ* plus the Riccati search's rounding
    # slack: a conditioned pass ends at (1 + backoff)·γ_min with γ_min ≈ γ*, and a probe
    # at exactly γ* would decide on rounding
    pass_rtol = opts.backoff + riccati.ROUNDING_SLACK
    good_enough = None if check is None else (lambda g: check.within(g, pass_rtol))
    best, history, solved_fallback = None, [], None
    for i_start, (autoscale, eq, xy_bound) in enumerate(_starts(opts, equilibrate)):
        if solved_fallback is not None and xy_bound != solved_fallback:
            break  # a fallback bound solved: a tighter one only costs γ
        # the first start fast (:data:`_SETTINGS`, a :data:`_QUICK` first attempt, Â
        # projected out); the later ones, which only the hard plants reach, with
        # Clarabel's own defaults and the full LMI, where those did better (measured)
        fast = i_start == 0
        start_opts = settings if fast else dict(_DEFAULTS, **settings)
        cand, more = _passes(P0, b, nmeas, ncon, region, xy_bound, opts.strict, start_opts,
                             opts.backoff, opts.conditioning, passes, autoscale, eq,
                             good_enough, fast=fast)
        if cand is not None:
            cand["bound"] = xy_bound
            if xy_bound != opts.bound and solved_fallback is None:
                solved_fallback = xy_bound
        history += more
        if cand is not None and (best is None
                                 or cand["gamma_verified"] < best["gamma_verified"]):
            best = cand
        if best is not None and (check is None
                                 or check.within(best["gamma_verified"], GAMMA_RTOL) is not False):
            break
    return best, history


def _diagnostics(best: dict[str, Any], gamma: float, history: list[str], opts: LmiOptions,
                 check, elapsed: float) -> LmiDiagnostics:
    """The kept pass's figures, the bound's saturation and the comparison with γ* (with an
    :class:`LmiAccuracyWarning` above :data:`GAMMA_RTOL`)."""
    fields = {key: best[key] for key in ("gamma_min", "recovery_cond", "X_norm", "Y_norm",
                                         "t_conditioning") if key in best}
    certificate = ("lmi" if best["gamma_verified"] <= best["gamma"] * (1 + 1e-6)
                   else "verified norm (lmi solution inaccurate)")
    if best["bound"] is not None:
        fields["bound"] = float(best["bound"])
        fields["bound_saturated"] = bool(max(best["X_norm"], best["Y_norm"])
                                         >= 0.99 * best["bound"])
    if check is not None:
        fields.update(check.report(gamma), reference=True)
        if fields.get("gamma_riccati") is not None and fields["gamma_excess"] > GAMMA_RTOL:
            saturated = " (bound on X, Y saturated)" if fields.get("bound_saturated") else ""
            warnings.warn(f"lmi: gamma {gamma:.6g} is {100 * fields['gamma_excess']:.2f} % "
                          f"above the Riccati gamma* {fields['gamma_riccati']:.6g}{saturated}",
                          LmiAccuracyWarning, stacklevel=5)
    return LmiDiagnostics(engine="clarabel", scaled=bool(opts.scale),
                          balance_history="; ".join(history), status=best["status"],
                          equilibration=best["equilibrate"], certificate=certificate,
                          solve_time_s=elapsed, **fields)


class _RiccatiCheck:
    """The comparison with SLICOT's Riccati γ* (step 3), probed only as far as needed.

    A verified LMI norm g is within a relative ``tol`` of γ* when SLICOT, asked for a
    controller at g/(1 + tol), refuses for γ (:data:`riccati.GAMMA_CODES`), returns a
    loop that is not stable, or one whose verified norm misses g/(1 + tol) by more than
    :data:`riccati.ROUNDING_SLACK`: the evidence the Riccati search itself reads as a
    lower bound of γ* (:func:`sysid.controllers.riccati.riccati_hinf`, its second phase
    for the miss). One probe then does the work of the search's ≈ 20 verified ones, which
    were most of the engine's time on small plants. Where SLICOT's controller meets
    g/(1 + tol) instead, the LMI is more than ``tol`` above a verified norm: γ* is then
    searched in full, once, and compared.
    """

    def __init__(self, P, nmeas: int, ncon: int) -> None:
        self.args = (P, nmeas, ncon)
        self.lower = 0.0  # largest γ at which SLICOT refused for γ or did not stabilize
        self.gamma_star: float | None = None
        self.unavailable: str | None = None  # why SLICOT gives no reference
        self.probes = 0

    def within(self, g: float, tol: float) -> bool | None:
        """g ≤ (1 + tol)·γ*? None where SLICOT cannot solve the plant at any γ."""
        if self.unavailable is None and self.gamma_star is None:
            target = g / (1 + tol)
            if self.lower >= target:
                return True
            self.probes += 1
            res, why = riccati.try_gamma(*self.args, target, None)
            if res is None and riccati.refused_for_plant(why):
                self.unavailable = why
            elif res is None or res[1] > target * (1 + riccati.ROUNDING_SLACK):
                self.lower = target  # a refusal, an unstable loop or a missed target
                return True
            else:  # SLICOT meets g/(1 + tol): search γ* itself
                self._search()
        if self.unavailable is not None:
            return None
        return g <= self.gamma_star * (1 + tol)

    def _search(self) -> None:
        try:
            _, gstar, info = riccati.riccati_hinf(*self.args)
        except (InfeasibleError, ValueError, np.linalg.LinAlgError) as exc:
            self.unavailable = str(exc)
            return
        self.gamma_star = float(gstar)
        self.lower = max(self.lower, float(info["gamma_lower"]))
        self.probes += int(info["steps"])

    def report(self, gamma: float) -> dict[str, Any]:
        """``gamma_riccati`` (γ*, where it was searched), ``gamma_riccati_lower`` and
        ``gamma_excess``: γ/γ* − 1, or its upper bound γ/γ_lower − 1 where one refusal
        settled the check (γ* not searched)."""
        if self.unavailable is not None:
            log.info("lmi: no Riccati reference (%s)", self.unavailable)
            return {"gamma_riccati": None, "riccati_probes": self.probes}
        ref = self.gamma_star if self.gamma_star is not None else self.lower
        return {"gamma_riccati": self.gamma_star, "gamma_riccati_lower": self.lower,
                "gamma_excess": gamma / ref - 1, "riccati_probes": self.probes}


def _passes(P, b, nmeas, ncon, region, bound, strict, settings, backoff, conditioning,
            passes: int, autoscale: bool, equilibrate: bool, good_enough, fast: bool):
    """Solve, re-balance and re-solve; the best verified pass and a history of all.

    ``autoscale``: start from unit-norm control/measurement channels and an Osborne
    balancing of the states (else from the plant's own coordinates). ``good_enough(g)``:
    stop at a pass whose verified norm g it accepts (within the back-off of γ*).
    ``fast``: solve with Â projected out and a quick first attempt (:func:`_core`)."""
    import control

    from sysid.controllers.lft import closed_loop_check

    A, B1, B2, C1, C2 = b["A"], b["B1"], b["B2"], b["C1"], b["C2"]
    D11, D12, D21 = b["D11"], b["D12"], b["D21"]
    n = A.shape[0]
    su, sy = np.ones(B2.shape[1]), np.ones(C2.shape[0])
    T, Ti = np.eye(n), np.eye(n)
    if autoscale:
        su = 1.0 / _nonzero(np.linalg.norm(np.vstack([B2, D12]), axis=0))
        sy = 1.0 / _nonzero(np.linalg.norm(np.hstack([C2, D21]), axis=1))
        d = _state_balancing(A, np.hstack([B1, B2 * su]), np.vstack([C1, sy[:, None] * C2]))
        T, Ti = np.diag(d), np.diag(1.0 / d)
    B2s, D12s = B2 * su, D12 * su
    C2s, D21s = sy[:, None] * C2, sy[:, None] * D21
    opts = dict(settings, equilibrate_enable=equilibrate)
    best, history = None, []

    def unscaled(Kt):  # u_s = K_s y_s, u = Su u_s, y_s = Sy y; states do not enter K
        Ak, Bk, Ck, Dk = Kt
        return control.ss(Ak, Bk * sy, su[:, None] * Ck, su[:, None] * Dk * sy)

    def verify(Kt) -> float:
        try:
            g, margin, _ = closed_loop_check(P, unscaled(Kt), nmeas, ncon)
        except (np.linalg.LinAlgError, ValueError, VerificationError):
            return np.inf
        return g if margin < 0 and np.isfinite(g) else np.inf

    for k in range(passes + 1):
        res = _core(Ti @ A @ T, Ti @ B1, Ti @ B2s, C1 @ T, C2s @ T, D11, D12s, D21s,
                    region, bound, strict, opts, backoff, conditioning, verify, fast)
        tag = (f"{'scaled' if autoscale else 'plain'} eq={'on' if equilibrate else 'off'} "
               f"pass {k}: {res['status']}")
        if res.get("K") is None:
            history.append(tag)
            break
        g = res["gamma_verified"]
        history.append(f"{tag}, gamma_min {res['gamma_min']:.6g}, verified {g:.6g}")
        if np.isfinite(g):
            res.update(K=unscaled(res["K"]), equilibrate=equilibrate)
            gained = best is None or g < best["gamma_verified"] * (1 - 1e-3)
            if best is None or g < best["gamma_verified"]:
                best = res
            if not gained or (good_enough is not None and good_enough(g)):
                break
        if k == passes:
            break
        T2, T2i = _balancing(res["X"], res["Y"])
        T, Ti = T @ T2, T2i @ Ti
    return best, history


def _state_balancing(A: np.ndarray, B: np.ndarray, C: np.ndarray,
                     sweeps: int = 30) -> np.ndarray:
    """Diagonal d (powers of 2) balancing [[D⁻¹AD, D⁻¹B], [CD, 0]] row against column.

    Osborne's iteration on the states only (inputs and outputs keep their units), as
    MATLAB ``ssbal``: scipy's ``matrix_balance`` would scale the I/O rows too.
    """
    n = A.shape[0]
    d = np.ones(n)
    off = ~np.eye(n, dtype=bool)
    for _ in range(sweeps):
        changed = False
        for i in range(n):
            Ad = A * d[None, :] / d[:, None]
            row = np.hypot(np.linalg.norm(Ad[i, off[i]]), np.linalg.norm(B[i] / d[i]))
            col = np.hypot(np.linalg.norm(Ad[off[:, i], i]), np.linalg.norm(C[:, i] * d[i]))
            if row == 0 or col == 0:
                continue
            f = 2.0 ** np.round(0.5 * np.log2(row / col))
            if f != 1.0:
                d[i] *= f
                changed = True
        if not changed:
            break
    return d


def _nonzero(v: np.ndarray) -> np.ndarray:
    return np.where(v > 0, v, 1.0)


def _balancing(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T with T⁻¹ Y T⁻ᵀ = Tᵀ X T = Σ (square-root balancing of the pair; eigenvalues floored
    at 1e-9 of the largest, so that a near-singular solution still gives a congruence)."""
    def root(M):
        w, V = np.linalg.eigh(_sym(M))
        return V * np.sqrt(np.maximum(w, 1e-9 * max(w.max(), 1e-300)))

    Lr, Ls = root(Y), root(X)
    U, sg, Vt = np.linalg.svd(Ls.T @ Lr)
    return Lr @ Vt.T / np.sqrt(sg), (U / np.sqrt(sg)).T @ Ls.T


def _core(A, B1, B2, C1, C2, D11, D12, D21, region, bound, strict, solver_opts,
          backoff, conditioning, verify, fast: bool = False) -> dict[str, Any]:
    """One pass: minimize γ, recover and verify (``verify(K) -> norm``, inf if unstable);
    the conditioning solve at (1 + backoff)·γ_min only if that controller misses γ_min by
    more than it; the better verified of the two is returned.

    With ``fast``, the γ-min solve is first the quick attempt (:data:`_QUICK`), kept when
    its controller meets γ_min up to the back-off, and (with no region) Â is projected
    out of the SDP and formed afterwards (:func:`_free_block`): the bounded-real LMI, rows
    [x_Y, x_X, w, z], has Â alone in its (x_X, x_Y) block, so it holds for some Â iff its
    two principal sub-LMIs without the x_X rows and without the x_Y rows hold (projection
    lemma, Gahinet & Apkarian 1994, §4). The same γ optimum and the same X, Y, B̂, Ĉ, D̂,
    from a smaller problem (n² fewer variables, two smaller blocks; measured:
    docs/hinf-reproduction.md)."""
    data = (A, B1, B2, C1, C2, D11, D12, D21)
    split = fast and region is None
    p = _pass_lmis(data, region, bound, strict, split, with_t=False)
    info: dict[str, Any] = {}
    x = None
    for quick in (True, False) if fast else (False,):
        status, solution = p.solve({"g": 1.0}, solver_opts, quick=quick)
        if solution is None:  # a quick solution that missed is kept if the full one fails:
            if x is None:     # the conditioning solve starts from it
                info["status"] = status
            continue
        status1, x = status, solution
        gmin = float(p.value(x, "g")[0, 0])
        info["gamma_min"] = gmin
        # the γ-min solution's controller first: where it meets γ_min up to the back-off,
        # the conditioning solve is not needed (one solve, as the references do); a quick
        # solution is kept only then, else the γ-min solve is run in full
        cand = _recover(A, B2, C2, *_pass_values(p, x, data, split, strict))
        g_cand = verify(cand["K"])
        info.update(cand, gamma=gmin, gamma_verified=g_cand, status=status1)
        if g_cand <= gmin * (1 + backoff):
            return info
    if x is None or not conditioning:
        return info
    return _conditioned(info, data, region, bound, strict, split, solver_opts, backoff,
                        verify, status1, g_cand)


def _conditioned(info: dict[str, Any], data: tuple, region, bound, strict: float,
                 split: bool, solver_opts, backoff: float, verify, status1: str,
                 g_cand: float) -> dict[str, Any]:
    """The conditioning solve of :func:`_core`: max t with [[Y, I], [I, X]] ⪰ tI at
    γ ≤ (1 + backoff)·γ_min; ``info`` updated with its controller where that verifies
    better than the γ-min solution's (norm ``g_cand``)."""
    A, B2, C2 = data[0], data[2], data[4]
    gmin = info["gamma_min"]
    p2 = _pass_lmis(data, region, bound, strict, split, with_t=True)
    Lg = p2.lmi([1])  # γ ≤ (1 + backoff)·γ_min
    Lg["F"][p2.index["g"][0]] = 1.0
    Lg["F0"][0, 0] = -gmin * (1 + backoff)
    status2, x2 = p2.solve({"t": -1.0}, solver_opts)
    if x2 is None:
        info["status"] = f"{status1} (conditioning {status2})"
        return info
    cond = _recover(A, B2, C2, *_pass_values(p2, x2, data, split, strict))
    g_cond = verify(cond["K"])
    if g_cond < g_cand:
        info.update(cond, gamma=gmin * (1 + backoff), gamma_verified=g_cond, status=status2,
                    t_conditioning=float(p2.value(x2, "t")[0, 0]))
    return info


def _pass_lmis(data: tuple, region, bound, strict: float, split: bool,
               with_t: bool) -> _Lmis:
    """The LMIs of one solve of :func:`_core`: the bounded-real LMI (or its two split
    sub-LMIs), [[Y, I], [I, X]] ⪰ εI (⪰ tI in the conditioning solve, ``with_t``), the
    bound on X and Y, and the chilali region."""
    A, B1, B2, C1, C2, D11, D12, D21 = data
    n = A.shape[0]
    nu, ny = B2.shape[1], C2.shape[0]
    In = np.eye(n)
    names = ([("X", n), ("Y", n)] + ([] if split else [("Ah", (n, n))])
             + [("Bh", (n, ny)), ("Ch", (nu, n)), ("Dh", (nu, ny)), ("g", (1, 1))]
             + ([("t", (1, 1))] if with_t else []))
    p = _Lmis(names)
    for rows in ((("xY", "w", "z"), ("xX", "w", "z")) if split else (BLOCKS,)):
        _bounded_real(p, *data, strict, rows=rows)
    # [[Y, I], [I, X]] ⪰ εI (⪰ tI in the conditioning solve)
    V = p.lmi([n, n])
    p.term(V, "Y", -0.5 * In, In, 0, 0)
    p.term(V, "X", -0.5 * In, In, 1, 1)
    p.const(V, -In, 1, 0)
    if with_t:
        V["F"][p.index["t"][0]] += np.eye(2 * n)
    else:
        V["F0"] += strict * np.eye(2 * n)
    if bound is not None:
        for name in ("X", "Y"):
            Bd = p.lmi([n])
            p.term(Bd, name, 0.5 * In, In, 0, 0)
            Bd["F0"] -= bound * In
    if region is not None:
        _chilali_lmi(p, A, B2, C2, region.h)
    return p


def _chilali_lmi(p: _Lmis, A, B2, C2, h: float) -> None:
    """[[−X_v, √h A_v], [√h A_vᵀ, A_v + A_vᵀ]] ⪯ 0 (module docstring)."""
    In = np.eye(A.shape[0])
    rh = np.sqrt(h)
    R = p.lmi([In.shape[0]] * 4)
    p.term(R, "Y", -0.5 * In, In, 0, 0)
    p.term(R, "X", -0.5 * In, In, 1, 1)
    p.const(R, -In, 1, 0)
    for (i, j), s in (((0, 2), rh), ((2, 2), 1.0)):  # A_v11 = AY + B2Ĉ
        p.term(R, "Y", s * A, In, i, j)
        p.term(R, "Ch", s * B2, In, i, j)
    for (i, j), s in (((0, 3), rh), ((2, 3), 1.0)):  # A_v12 = A + B2D̂C2
        p.const(R, s * A, i, j)
        p.term(R, "Dh", s * B2, C2, i, j)
    for (i, j), s in (((1, 2), rh), ((3, 2), 1.0)):  # A_v21 = Â
        p.term(R, "Ah", s * In, In, i, j)
    for (i, j), s in (((1, 3), rh), ((3, 3), 1.0)):  # A_v22 = XA + B̂C2
        p.term(R, "X", s * In, A, i, j)
        p.term(R, "Bh", s * In, C2, i, j)


def _pass_values(p: _Lmis, x: np.ndarray, data: tuple, split: bool,
                 strict: float) -> list[np.ndarray]:
    """X, Y, Â, B̂, Ĉ, D̂ of a solution (Â in closed form where it was projected out)."""
    v = {name: p.value(x, name) for name in ("X", "Y", "Bh", "Ch", "Dh")}
    v["Ah"] = (_free_block(*data, v, float(p.value(x, "g")[0, 0]), strict)
               if split else p.value(x, "Ah"))
    return [v[name] for name in ("X", "Y", "Ah", "Bh", "Ch", "Dh")]


#: Blocks of the bounded-real LMI in the linearizing variables (Scherer, Gahinet & Chilali
#: 1997, eq. 3.9 with −γI on w and z): state rows of the Y side and of the X side, w, z.
BLOCKS = ("xY", "xX", "w", "z")


def _bounded_real_entries(A, B1, B2, C1, C2, D11, D12, D21) -> tuple:
    """The bounded-real LMI's entries, each (variable, or None for data, left, right, block
    row, block column): left·V·right (or the data) there and its transpose opposite, the
    −γI on (w, z) apart. The one definition the SDP (:func:`_bounded_real`) and the
    closed-form Â (:func:`_free_block`) are both read from."""
    In = np.eye(A.shape[0])
    return (("Y", A, In, "xY", "xY"), ("Ch", B2, In, "xY", "xY"),
            ("Ah", In, In, "xX", "xY"),
            (None, A, None, "xY", "xX"), ("Dh", B2, C2, "xY", "xX"),
            ("X", In, A, "xX", "xX"), ("Bh", In, C2, "xX", "xX"),
            (None, B1, None, "xY", "w"), ("Dh", B2, D21, "xY", "w"),
            ("X", In, B1, "xX", "w"), ("Bh", In, D21, "xX", "w"),
            ("Y", C1, In, "z", "xY"), ("Ch", D12, In, "z", "xY"),
            (None, C1, None, "z", "xX"), ("Dh", D12, C2, "z", "xX"),
            (None, D11, None, "z", "w"), ("Dh", D12, D21, "z", "w"))


def _bounded_real(p: _Lmis, A, B1, B2, C1, C2, D11, D12, D21, strict: float,
                  rows: tuple[str, ...] = BLOCKS) -> None:
    """The bounded-real LMI of the closed loop, or its principal sub-LMI on the block rows
    ``rows`` (:data:`BLOCKS`; the split form of :func:`_core` takes (xY, w, z) and (xX, w,
    z)), with the strictness margin ``strict``."""
    n, nw, nz = A.shape[0], B1.shape[1], C1.shape[0]
    size = {"xY": n, "xX": n, "w": nw, "z": nz}
    at = {block: k for k, block in enumerate(rows)}
    L = p.lmi([size[block] for block in rows])
    for name, left, right, i, j in _bounded_real_entries(A, B1, B2, C1, C2, D11, D12, D21):
        if i in at and j in at:
            if name is None:
                p.const(L, left, at[i], at[j])
            else:
                p.term(L, name, left, right, at[i], at[j])
    first_w = sum(size[block] for block in rows[:at["w"]])
    L["F"][p.index["g"][0], first_w:, first_w:] -= np.eye(nw + nz)
    L["F0"] += strict * np.eye(L["F0"].shape[0])


def _free_block(A, B1, B2, C1, C2, D11, D12, D21, values: dict[str, np.ndarray],
                gamma: float, strict: float) -> np.ndarray:
    """Â for the split LMIs' solution ``values`` (X, Y, B̂, Ĉ, D̂; :func:`_core` with
    ``fast``).

    With the bounded-real LMI plus εI (ε = ``strict``, the margin the sub-LMIs were solved
    with) as [[P, Mᵀ, S_Y], [M, R, S_X], [S_Yᵀ, S_Xᵀ, T]] (rows x_Y, x_X, (w, z)) and
    M = Â + M₀, the choice M = S_X T⁻¹ S_Yᵀ makes the Schur complement of T block
    diagonal, diag(P − S_Y T⁻¹ S_Yᵀ, R − S_X T⁻¹ S_Xᵀ): negative definite exactly when the
    two sub-LMIs are (T ≺ 0 is a block of each), so the full LMI holds with the same
    margin. The blocks are the LMI evaluated at ``values`` with Â = 0; one linear solve."""
    n, nw, nz = A.shape[0], B1.shape[1], C1.shape[0]
    at = dict(zip(BLOCKS, np.cumsum([0, n, n, nw]), strict=True))
    size = {"xY": n, "xX": n, "w": nw, "z": nz}
    block = {b: slice(at[b], at[b] + size[b]) for b in BLOCKS}
    L = strict * np.eye(2 * n + nw + nz)
    for name, left, right, i, j in _bounded_real_entries(A, B1, B2, C1, C2, D11, D12, D21):
        if name == "Ah":
            continue
        entry = left if name is None else left @ values[name] @ right
        L[block[i], block[j]] += entry
        L[block[j], block[i]] += entry.T
    r = slice(2 * n, None)
    L[r, r] -= gamma * np.eye(nw + nz)
    return L[block["xX"], r] @ np.linalg.solve(L[r, r], L[block["xY"], r].T) \
        - L[block["xX"], block["xY"]]


def _recover(A, B2, C2, X, Y, Ah, Bh, Ch, Dh) -> dict[str, Any]:
    """Controller (Ak, Bk, Ck, Dk) from the linearizing variables, N Mᵀ = I − XY split by
    an SVD, linear solves only."""
    Xn, Yn = _sym(X), _sym(Y)
    U, sv, Vt = np.linalg.svd(np.eye(A.shape[0]) - Xn @ Yn)
    N = U * np.sqrt(sv)
    Mt = (np.sqrt(sv)[:, None] * Vt)  # M^T
    Dk = Dh
    Ck = np.linalg.solve(Mt.T, (Ch - Dk @ C2 @ Yn).T).T  # (Ĉ - Dk C2 Y) M^-T
    Bk = np.linalg.solve(N, Bh - Xn @ B2 @ Dk)
    inner = Ah - N @ Bk @ C2 @ Yn - Xn @ B2 @ Ck @ Mt - Xn @ (A + B2 @ Dk @ C2) @ Yn
    Ak = np.linalg.solve(Mt.T, np.linalg.solve(N, inner).T).T
    return {"K": (Ak, Bk, Ck, Dk), "X": Xn, "Y": Yn,
            "recovery_cond": float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf"),
            "X_norm": float(np.linalg.norm(Xn, 2)), "Y_norm": float(np.linalg.norm(Yn, 2))}
