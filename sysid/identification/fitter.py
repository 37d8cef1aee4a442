"""The parametric frequency-domain fit (paper section II-B): summed NRMSE, log parameters.

:func:`fit` (public as :func:`sysid.fit`) minimizes the sum over channels of the
NRMSE (the definition in ``docs/architecture.md``),
‖H_model − H_meas‖₂ / ‖H_meas‖₂ (complex, so phase counts), with
``scipy.optimize.least_squares`` in log-parameters within physical bounds,
from several starts (physically derived guesses and the best points of a
vectorized random search around them). The Jacobian is a central difference
in log-parameters, evaluated for all parameters in one batched model call.

Several logs: the cost is the mean over logs of each log's summed NRMSE
(residuals stacked, each log normalized by its own measured response), so one
parameter set explains all logs.

Recordings are estimated by the estimation stage (:func:`sysid.estimate`) first;
without a model, steering logs get :func:`steering_model`, the one rule for the
default model of measured steering data.

The options come in as a frozen :class:`~sysid.identification.options.FitSettings`
(or as keyword arguments laid over it); what the fit found out about itself goes out
as a frozen :class:`~sysid.identification.diagnostics.FitDiagnostics` in the result.
In between, pure functions over staged, frozen objects: :func:`_prepare` (data,
model, channels, fit grid), :func:`_multistart` (the starts and local searches),
:func:`_statistics_at` (covariance, standard errors), :func:`_quality` (RMSE, NRMSE,
the transient), :func:`_diagnose` (warnings and notes: consistency of several logs,
bounds, identifiability, band) and :func:`_result`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
import scipy.special
from scipy.optimize import least_squares

from sysid.blas import one_blas_thread
from sysid.errors import FitError
from sysid.frozen import read_only
from sysid.identification.data import FitData, SweepKernel, as_fit_data
from sysid.identification.diagnostics import (
    Candidate,
    Combination,
    Consistency,
    Disagreement,
    FitDiagnostics,
    Identifiability,
    LackOfFit,
    ParameterTest,
    TransientTerms,
)
from sysid.identification.greybox import MAY_VANISH, GreyBoxModel, SteeringGreyBox
from sysid.identification.options import MIN_COHERENCE, FitSettings
from sysid.identification.result import FitResult
from sysid.options import with_overrides
from sysid.system.parameters import SteeringParameters

__all__ = ["DEFAULT_CHANNELS", "DISAGREE_ALPHA", "MIN_COHERENCE", "FitSettings", "fit",
           "steering_model"]

DEFAULT_CHANNELS = ("G23", "G33", "G43")
_LOG_STEP = 1e-6
_COST_BATCH = 32  # rows of parameter sets per model evaluation in _Problem.costs
_CORR_LIMIT = 0.99
_REL_STDERR_LIMIT = 0.25
_CHI2_1_MEDIAN = 0.4549364231195724  # median of the chi-squared distribution, 1 dof
#: False-alarm rate of the test that several logs are of one plant (:func:`_consistency`).
DISAGREE_ALPHA = 0.01


@dataclass(frozen=True, eq=False)
class _Block:
    """One log's channel on its fit grid, with weights and noise-variance shape."""

    index: int
    channel: str
    freq_hz: np.ndarray
    H: np.ndarray
    w: np.ndarray  # real weights per point
    v: np.ndarray | None  # variance shape per real component (None: residual-based)
    norm: float  # ‖w H‖
    model: GreyBoxModel
    kernel: SweepKernel | None = None


class _TransientFit:
    """The transient terms of one log's channels, solved by linear least squares at each x.

    Variable projection (Golub & Pereyra 1973): for given parameters the free
    responses Φ(z)·(v₀ + z⁻ᴺ v₁) (one state for all the log's channels) and a level
    per channel (:class:`~sysid.identification.data.SweepKernel`) enter the
    residual linearly, so they are solved for rather than searched, each channel's
    rows scaled by 1/‖wH‖ as in the NRMSE. Finite differences of the projected
    residual are then the Jacobian of the reduced problem, and the fit's
    covariance accounts for the terms fitted. Φ(z) = C V diag(z/(z − λ_d)) V⁻¹ from
    the modes of the model's A (λ_d = exp(λ·dt)): no solve per frequency.
    """

    def __init__(self, model: GreyBoxModel, blocks: list[_Block], idx: list[int],
                 n_states: int) -> None:
        self.model = model
        self.idx = idx
        self.channels = tuple(blocks[i].channel for i in idx)
        self.n_terms = 2 * n_states + len(idx)  # v₀, v₁ and a level per channel
        self.dt = 1.0 / blocks[idx[0]].kernel.fs
        delay = 0.0 if model.sampling is None else float(model.sampling.delay_s)
        # the nodes and weights of a point are the log's, whichever channel keeps it
        freq = np.unique(np.concatenate([blocks[i].freq_hz for i in idx]))
        self.pos = [np.searchsorted(freq, blocks[i].freq_hz) for i in idx]
        nodes = np.zeros((freq.size, blocks[idx[0]].kernel.nodes_hz.shape[1]))
        coef = np.zeros(nodes.shape, dtype=complex)
        for i, pos in zip(idx, self.pos, strict=True):
            nodes[pos], coef[pos] = blocks[i].kernel.nodes_hz, blocks[i].kernel.coef
        n_rec = blocks[idx[0]].kernel.record_samples
        self.zi = np.exp(-2j * np.pi * nodes * self.dt)
        c0 = coef * np.exp(-2j * np.pi * nodes * delay)  # the sensors' delay
        self.c01T = np.stack([c0, c0 * self.zi ** n_rec], axis=1)  # junctions at 0, N: (n, 2, T)
        self.level = [blocks[i].kernel.step() for i in idx]
        self.scale = [blocks[i].w / blocks[i].norm for i in idx]
        self.norm = [blocks[i].norm for i in idx]

    def terms(self, vals: np.ndarray, errors: list[np.ndarray], shared: bool = False,
              whiten: _Whitening | None = None) -> list[np.ndarray]:
        """The fitted terms per channel (unweighted, (k, n_b) each) for the batch ``vals``.

        ``errors``: the channels' weighted residuals w·(H_model − H) without them.
        ``whiten``: weighting "ml", the log's :class:`_Whitening`: the terms are solved in
        the likelihood's metric, min ‖L⁻¹(r + B v)‖ jointly over the log's channels
        (``errors`` then holds every block of the log, in ``whiten.idx``'s order), as the
        parameters are; in any other metric the projected residual would not be the
        likelihood's.
        ``shared``: one basis, that of ``vals[0]``, for the whole batch (a finite-difference
        stencil around it: the basis moves with the parameters only through the slow
        free-response modes, and its change times the small fitted terms is of second
        order — Kaufman's simplification of the projected Jacobian, 1975).
        """
        A, C = self.model.free_response(vals[:1] if shared else vals, self.channels)
        lam, V = np.linalg.eig(A)
        Vi = np.linalg.inv(V)
        lam_d = np.exp(lam * self.dt)
        kb, n = lam.shape
        m = len(self.idx)
        M = 1.0 / (1.0 - lam_d[:, None, None, :] * self.zi[None, :, :, None])  # z/(z − λ_d)
        S = np.moveaxis(self.c01T @ M, 2, 0)  # per junction and mode: Σ_o c·z/(z − λ_d)
        bases = []
        G = np.zeros((kb, 2 * n + m, 2 * n + m))
        h = np.zeros((errors[0].shape[0], 2 * n + m))
        for j in range(m):
            CV = np.einsum("ks,ksi->ki", C[:, j, :], V)[:, None, :]  # the channel's row, modal
            free = [(S[q][:, self.pos[j]] * CV) @ Vi for q in (0, 1)]
            level = np.zeros(free[0].shape[:2] + (m,), dtype=complex)
            level[:, :, j] = self.level[j]
            bases.append(np.concatenate([*free, level], axis=-1))
        if whiten is None:
            D = [self.scale[j][None, :, None] * B for j, B in enumerate(bases)]
            r = [errors[j] / self.norm[j] for j in range(m)]
        else:  # the likelihood's metric: the weighted columns whitened as the errors are
            D, r = whiten.projection_metric(bases, self.idx, self.scale), whiten.apply(errors)
        for Dj, rj in zip(D, r, strict=True):
            # normal equations of the real least squares min ‖r + D v‖, D = (w/‖wH‖)·B
            DH = np.ascontiguousarray(np.conj(Dj).transpose(0, 2, 1))
            G += np.real(DH @ DH.conj().transpose(0, 2, 1))
            h += np.real(DH @ rj[..., None])[..., 0]
        # the terms' columns are near-collinear (the integrator's free response at the two
        # ends differs from θp's level term by nothing): a pseudo-inverse of the column-scaled
        # normal matrix, eigenvalues below 1e-12 of the largest dropped
        cs = np.sqrt(np.maximum(np.diagonal(G, axis1=1, axis2=2), 1e-300))
        ev, Q = np.linalg.eigh(G / (cs[:, :, None] * cs[:, None, :]))
        inv = np.where(ev > 1e-12 * ev[:, -1:], 1.0 / np.where(ev > 0, ev, 1.0), 0.0)
        QT = Q.transpose(0, 2, 1)
        coef = -(Q @ (inv * (QT @ (h / cs)[..., None])[..., 0])[..., None])[..., 0] / cs
        return [(B @ coef[..., None])[..., 0] for B in bases]


class _Whitening:
    """Weighting "ml": one log's weighted errors whitened jointly per frequency point.

    At point p the estimate's channels c (those of the log's blocks that keep p) have the
    covariance C_p = Cov(Ĝ_p) of the estimator's noise model
    (:meth:`~sysid.identification.data.FrfNoise.covariance`; M_p Σ_V M_pᴴ·Σ_j |a_p(j)|²;
    pooled with its neighbours' where it has few dof, :func:`_weighting_covariance`);
    the blocks' errors are already weighted by w = 1/σ (σ² = diag C_p, floored), so what
    is left is their correlation R_p = C_p/(σ σᵀ) = L_p L_pᴴ (Cholesky). The whitened
    error is L_p⁻¹ (w·e)_p, and Σ_p |L_p⁻¹ (w·e)_p|² = Σ_p e_pᴴ C_p⁻¹ e_p (where neither
    σ nor the correlation's least eigenvalue is floored, :data:`_CORRELATION_FLOOR`), the
    negative log-likelihood of independent circular Gaussian points up to a constant
    (the frequency-domain ML cost of Pintelon & Schoukens 2012). The noise is circular
    (Ĝ is complex-linear in V), so the real 2c×2c covariance of [Re, Im] is
    ½[[Re C, −Im C], [Im C, Re C]] and its whitening is this complex one (times √2).
    A channel without an error bound at p (w = 0) is left out of p's correlation. With
    no correlation across the channels (R_p = I) it is the per-point 1/σ weighting.

    Only the correlation within a point is whitened: the estimates of neighbouring points
    (the local polynomial method's windows share lines) are correlated too, and the
    covariance of the fit (the sandwich with ``noise="known"``) takes that in.
    """

    def __init__(self, blocks: list[_Block], noise: Any, points: list) -> None:
        self.idx = [i for i, _, _ in points]
        used = np.unique(np.concatenate([pos for _, pos, _ in points]))
        self.at = [np.searchsorted(used, pos) for _, pos, _ in points]
        self.rows = [row for _, _, row in points]
        n_ch = len(noise.channels)
        w = np.zeros((n_ch, used.size))
        for i, at, row in zip(self.idx, self.at, self.rows, strict=True):
            w[row, at] = blocks[i].w
        C = _weighting_covariance(noise)[:, :, used]
        T = np.broadcast_to(np.eye(n_ch, dtype=complex), (used.size, n_ch, n_ch)).copy()
        for rows, pts in _point_patterns(w > 0):
            if rows.size > 1:
                T[np.ix_(pts, rows, rows)] = _inverse_cholesky(
                    np.moveaxis(C[np.ix_(rows, rows, pts)], 2, 0))
        self.T = read_only(T)
        self.TH = read_only(np.conj(T).transpose(0, 2, 1))
        self.shape = (n_ch, used.size)

    def _mix(self, M: np.ndarray, arrays: Sequence[np.ndarray | None]) -> list[np.ndarray]:
        """M_p applied per point to the blocks' arrays (..., n_b), None a block of zeros."""
        lead = next(a.shape[:-1] for a in arrays if a is not None)
        E = np.zeros(lead + self.shape, dtype=complex)
        for a, at, row in zip(arrays, self.at, self.rows, strict=True):
            if a is not None:
                E[..., row, at] = a
        out = np.einsum("pij,...jp->...ip", M, E)
        return [out[..., row, at] for at, row in zip(self.at, self.rows, strict=True)]

    def apply(self, arrays: Sequence[np.ndarray | None]) -> list[np.ndarray]:
        """The whitened arrays L_p⁻¹ a_p, per block of ``idx`` (the point axis last)."""
        return self._mix(self.T, arrays)

    def adjoint(self, arrays: Sequence[np.ndarray]) -> list[np.ndarray]:
        """L_p⁻ᴴ a_p: how a whitened error's derivative weighs the weighted errors."""
        return self._mix(self.TH, arrays)

    def projection_metric(self, bases: Sequence[np.ndarray], idx: Sequence[int],
                          scale: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The transient terms' weighted columns (k, n_b, n_terms) of blocks ``idx``, whitened.

        Every block of the log gets its whitened columns (zero before whitening where a
        block carries no terms), in :attr:`idx`'s order.
        """
        where = dict(zip(idx, range(len(idx)), strict=True))
        cols = [None if i not in where else
                np.swapaxes(scale[where[i]][None, :, None] * bases[where[i]], 1, 2)
                for i in self.idx]
        return [np.swapaxes(c, 1, 2) for c in self.apply(cols)]


#: The least eigenvalue of a point's channel correlation the ML whitening trusts, relative
#: to the largest (weighting "ml"; :func:`_inverse_cholesky`): that of two channels
#: correlated by 0.98. A correlation estimated from residuals does not resolve more (the
#: FFb route's local polynomial noise model has 75 dof: the least eigenvalue's relative
#: spread is about √(2/75) = 16 %), and a rank-deficient one — a noise-free log, whose
#: residuals are the estimator's approximation error, one source for every channel — would
#: weigh the channels' differences by 1e6 and more (measured on the foreign rig's
#: noise-free FFb logs: b_s 3e-3 off at a floor of 1e-12, 7e-4 at this floor, 1e-4 by the
#: default cost).
_CORRELATION_FLOOR = 1e-2


def _inverse_cholesky(C: np.ndarray) -> np.ndarray:
    """L⁻¹ with L Lᴴ the correlation of each covariance in the stack C (n, k, k).

    A point whose correlation is nearly singular (its least eigenvalue below
    :data:`_CORRELATION_FLOOR` of the largest: channels nearly one noise) gets the
    symmetric whitener of its eigenvalues floored there.

    Examples
    --------
    >>> C = np.array([[[4.0, 1.8], [1.8, 1.0]]])  # σ = 2, 1; ρ = 0.9
    >>> T = _inverse_cholesky(C)[0]
    >>> R = C[0] / np.outer([2.0, 1.0], [2.0, 1.0])
    >>> bool(np.allclose(T @ R @ T.conj().T, np.eye(2))), bool(abs(T[0, 1]) == 0)
    (True, True)
    """
    d = np.sqrt(np.maximum(np.real(np.diagonal(C, axis1=1, axis2=2)), 1e-300))
    R = C / (d[:, :, None] * d[:, None, :])
    R = 0.5 * (R + np.conj(R).transpose(0, 2, 1))
    out = np.empty_like(R, dtype=complex)
    eye = np.eye(R.shape[1])
    lam, Q = np.linalg.eigh(R)
    floor = _CORRELATION_FLOOR * np.maximum(lam[:, -1:], 1e-300)
    for j in range(R.shape[0]):
        if lam[j, 0] > floor[j, 0]:
            out[j] = scipy.linalg.solve_triangular(np.linalg.cholesky(R[j]), eye, lower=True)
        else:
            out[j] = (Q[j] / np.sqrt(np.maximum(lam[j], floor[j]))) @ Q[j].conj().T
    return out


def _point_patterns(have: np.ndarray):
    """The sets of channels present at the points (``have`` (n_ch, n_p)): (rows, points),
    each set once, its points in order (a point with no channel in none)."""
    bits = np.left_shift(1, np.arange(have.shape[0], dtype=np.int64))
    code = bits @ np.asarray(have, dtype=np.int64)  # each point's set as one integer
    for c in np.unique(code[code > 0]):
        yield np.flatnonzero(c & bits), np.flatnonzero(code == c)


class _Problem:
    def __init__(self, model: GreyBoxModel, blocks: list[_Block], n_files: int, *,
                 noises: Sequence[Any] | None = None, ml: bool = False) -> None:
        self.model = model
        self.blocks = blocks
        self.n_files = n_files
        # each log's FrfNoise (the "known" noise model and the χ² test read them)
        self.noises: list = list(noises) if noises is not None else [None] * n_files
        self.noise_points: dict[int, list] = {}  # _noise_points, per log
        self.ml = ml  # weighting "ml": the cost is the sum of squared whitened errors
        self.free = model.free_names
        self.free_idx = np.array([model.names.index(n) for n in self.free])
        self.base = np.array([s.initial for s in model.parameters])
        self.lb = np.log([model.spec(n).lower for n in self.free])
        self.ub = np.log([model.spec(n).upper for n in self.free])
        # blocks of one log on one grid are evaluated in a single model call
        self.groups: list[tuple[GreyBoxModel, np.ndarray, list[int]]] = []
        for i, b in enumerate(blocks):
            g = self.groups[-1] if self.groups else None
            if (g is not None and blocks[g[2][0]].index == b.index and g[1].size == b.freq_hz.size
                    and np.array_equal(g[1], b.freq_hz)):
                g[2].append(i)
            else:
                self.groups.append((b.model, b.freq_hz, [i]))
        # logs whose channels carry transient terms, for models with a free response
        self.transients: list[_TransientFit] = []
        for log in sorted({b.index for b in blocks}):
            idx = [i for i, b in enumerate(blocks) if b.index == log and b.kernel is not None]
            if not idx or any(blocks[i].kernel.fs != blocks[idx[0]].kernel.fs for i in idx):
                continue
            model = blocks[idx[0]].model
            free = model.free_response(self.base[None, :], (blocks[idx[0]].channel,))
            if free is not None:
                self.transients.append(_TransientFit(model, blocks, idx, free[0].shape[-1]))
        # weighting "ml": each log's errors whitened jointly across its channels per point
        self.whitening: dict[int, _Whitening] = {} if not ml else {
            log: _Whitening(blocks, noise, _noise_points(self, log))
            for log, noise in enumerate(self.noises) if noise is not None}

    def full(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(x)
        out = np.repeat(self.base[None, :], x.shape[0], axis=0)
        out[:, self.free_idx] = np.exp(x)
        return out

    def predict(self, x: np.ndarray, transient: bool | str = True) -> list[np.ndarray]:
        """Model response per block, (k, n_b) for a batch x (k, n_free).

        ``transient``: with the record's transient terms fitted at x (the logs that
        carry a :class:`~sysid.identification.data.SweepKernel`), as the data hold them;
        ``"shared"``: with the basis of x[0] for the whole batch (a stencil around it).
        """
        vals = self.full(x)
        out: list[np.ndarray] = [None] * len(self.blocks)  # type: ignore[list-item]
        for model, f, idx in self.groups:
            chans = tuple(self.blocks[i].channel for i in idx)
            kern = self.blocks[idx[0]].kernel
            if kern is None:
                H = model.frequency_response(vals, f, chans)
            else:
                # the model through the estimate's own kernel, node by node: the two-point
                # form of Sampling.through_kernel is exact to σ², and its σ⁴ rest is 1e-4
                # of a 1/f² response at the lowest points of a 60-s sweep (3e-6 of b_s + b_p)
                Hn = model.sampled_response(vals, kern.nodes_hz.ravel(), chans)
                H = np.sum(Hn.reshape(Hn.shape[:2] + kern.nodes_hz.shape) * kern.weight, axis=-1)
                if np.any(kern.alias_gain != 1.0):
                    H = H + (kern.alias_gain - 1.0) * model.alias_response(vals, f, chans)
            for k, i in enumerate(idx):
                out[i] = H[:, k]
        if transient and self.transients:
            for tf in self.transients:
                wh = self.whitening.get(self.blocks[tf.idx[0]].index)
                errs = [self.blocks[i].w * (out[i] - self.blocks[i].H)
                        for i in (tf.idx if wh is None else wh.idx)]
                for i, T in zip(tf.idx, tf.terms(vals, errs, shared=transient == "shared",
                                                 whiten=wh), strict=True):
                    out[i] = out[i] + T
        return out

    def errors(self, x: np.ndarray, transient: bool | str = True) -> list[np.ndarray]:
        """The weighted errors w·(H_model − H) per block; weighting "ml": whitened per log."""
        out = [b.w * (Hm - b.H)
               for b, Hm in zip(self.blocks, self.predict(x, transient), strict=True)]
        for wh in self.whitening.values():
            for i, e in zip(wh.idx, wh.apply([out[i] for i in wh.idx]), strict=True):
                out[i] = e
        return out

    def adjoint(self, dE: list[np.ndarray]) -> list[np.ndarray]:
        """Derivatives of the whitened errors carried back onto the weighted errors (L⁻ᴴ).

        The noise enters the whitened error as L⁻¹ w·δĜ: the score Re Σ conj(d)·e weighs
        w·δĜ by conj(L⁻ᴴ d), which is what the known-noise covariance of the score needs.
        """
        out = list(dE)
        for wh in self.whitening.values():
            for i, g in zip(wh.idx, wh.adjoint([dE[i] for i in wh.idx]), strict=True):
                out[i] = g
        return out

    def costs(self, x: np.ndarray, transient: bool = True) -> np.ndarray:
        """Summed NRMSE (mean over logs) for a batch x (k, n_free).

        Evaluated :data:`_COST_BATCH` rows at a time: each row is computed alone, so the
        result is the same, and the temporaries stay in cache (768 rows at once made
        arrays of about 80 MB each and ran at memory speed, 3-4x slower).
        """
        x = np.atleast_2d(x)
        if x.shape[0] > _COST_BATCH:
            return np.concatenate([self.costs(x[i : i + _COST_BATCH], transient)
                                   for i in range(0, x.shape[0], _COST_BATCH)])
        total = 0.0
        for b, e in zip(self.blocks, self.errors(x, transient), strict=True):
            sq = np.sum(np.abs(e) ** 2, axis=-1)
            total = total + (sq if self.ml else np.sqrt(sq) / b.norm)
        return total / self.n_files

    def d_errors(self, x: np.ndarray, transient: bool = True
                 ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Errors at x and their central-difference derivatives (n_free, n_b) in log-parameters."""
        p = x.size
        X = np.concatenate([x[None, :], x + _LOG_STEP * np.eye(p), x - _LOG_STEP * np.eye(p)])
        E = self.errors(X, "shared" if transient else False)
        e0 = [Eb[0] for Eb in E]
        dE = [(Eb[1 : p + 1] - Eb[p + 1 :]) / (2 * _LOG_STEP) for Eb in E]
        return e0, dE

    # -- stage 1: sum of squared NRMSE (smooth, robust start) --------------------------------
    def res_sq(self, x, transient=True):
        out = [e / (b.norm * math.sqrt(self.n_files))
               for b, e in zip(self.blocks, self.errors(x[None, :], transient), strict=True)]
        z = np.concatenate([o[0] for o in out])
        return np.concatenate([z.real, z.imag])

    def jac_sq(self, x, transient=True):
        _, dE = self.d_errors(x, transient)
        J = np.concatenate([d / (b.norm * math.sqrt(self.n_files))
                            for b, d in zip(self.blocks, dE, strict=True)], axis=1)
        return np.concatenate([J.real, J.imag], axis=1).T

    # -- stage 2: the summed NRMSE itself, r_b = e_b / sqrt(n_files ‖e_b‖ ‖wH‖_b) ---------------
    def _a(self, b: _Block, e: np.ndarray) -> float:
        return self.n_files * max(float(np.linalg.norm(e)), 1e-12 * b.norm) * b.norm

    def res_sum(self, x, transient=True):
        z = np.concatenate([e[0] / math.sqrt(self._a(b, e[0])) for b, e
                            in zip(self.blocks, self.errors(x[None, :], transient), strict=True)])
        return np.concatenate([z.real, z.imag])

    def jac_sum(self, x, transient=True):
        e0, dE = self.d_errors(x, transient)
        cols = []
        for b, e, d in zip(self.blocks, e0, dE, strict=True):
            a = self._a(b, e)
            ne = max(float(np.linalg.norm(e)), 1e-12 * b.norm)
            da = self.n_files * b.norm * (np.real(np.conj(e)[None, :] * d).sum(axis=1)) / ne
            cols.append(d / math.sqrt(a) - 0.5 * e[None, :] * (da[:, None] / a**1.5))
        J = np.concatenate(cols, axis=1)
        return np.concatenate([J.real, J.imag], axis=1).T


def steering_model(data: Sequence[FitData], *, fit_c_p: bool | None = None) -> SteeringGreyBox:
    """The default grey box for measured steering data: the Table I preset with the known i_mot.

    The rack stiffness c_p is fitted (``fit_c_p`` None: decided from the data)
    when every log is open loop without a logged rack torque M_d and the system is
    the EPAS: the rack then stays in the loop, while a logged M_d is already in the
    net input (:func:`sysid.estimate`). ``fit_c_p=True`` asks for it, but never
    where M_d was logged or the loop was closed.

    Parameters
    ----------
    data : sequence of FitData
        With ``info["system"]`` and ``info["i_mot"]`` (as :func:`sysid.estimate` gives).
    fit_c_p : bool, optional
        Fit c_p; default decided as above.

    Returns
    -------
    SteeringGreyBox

    Raises
    ------
    FitError
        The system or i_mot is unknown, or the logs disagree on them.

    References
    ----------
    Eq. (1)–(2) and Table I; section II-C for c_p.
    """
    from sysid.system.presets import parameters_for

    if not data:
        raise FitError("fit: no measured data")
    unknown = [d.source for d in data if "system" not in d.info or "i_mot" not in d.info]
    if unknown:
        raise FitError(
            f"{unknown[0]}: the system and i_mot of the data are unknown; give model= (a "
            "GreyBoxModel, or SteeringParameters with the known i_mot)")
    systems = {d.info["system"] for d in data}
    if len(systems) != 1:
        raise FitError(f"the logs are of different systems {sorted(systems)}; fit them "
                       "separately (sysid fit --per-file)")
    i_mots = {float(d.info["i_mot"]) for d in data}
    if len(i_mots) != 1:
        raise FitError(f"the logs disagree on i_mot {sorted(i_mots)}")
    system, i_mot = systems.pop(), i_mots.pop()
    no_rack_torque = all(d.method == "open_loop" and not d.info.get("rack_torque", False)
                         for d in data)
    fit_c_p = (system == "epas") if fit_c_p is None else bool(fit_c_p)
    return SteeringGreyBox.create(parameters_for(system).replace(i_mot=i_mot),
                                  fit_c_p=fit_c_p and no_rack_torque)


def _measured(data: Any) -> list[FitData]:
    """The data as FitData; Recordings (alone or in a list) through the estimation stage."""
    # no Recording can exist before its module is imported: a fit of FitData (a worker
    # of sysid fit) does not import the readers and pandas for this test
    Recording = getattr(sys.modules.get("sysid.recording"), "Recording", None)
    if Recording is None:
        return as_fit_data(data)
    from sysid.estimation import estimate

    if isinstance(data, Recording):
        return [estimate(data)]
    if isinstance(data, Sequence) and not isinstance(data, str | bytes) and \
            any(isinstance(d, Recording) for d in data):
        return [fd for d in data for fd in _measured(d)]
    return as_fit_data(data)


def _resolve_model(model: Any, datasets: list[FitData]) -> GreyBoxModel:
    if isinstance(model, GreyBoxModel):
        return model
    if isinstance(model, SteeringParameters):
        return SteeringGreyBox.create(model)
    if model is None:
        return steering_model(datasets)
    raise FitError(
        f"model: expected a GreyBoxModel or SteeringParameters, got {type(model).__name__}"
    )


def _resolve_channels(channels, model: GreyBoxModel, datasets: list[FitData]):
    notes = []
    if channels is None or tuple(channels) == DEFAULT_CHANNELS:
        wanted = tuple(c for c in (channels or DEFAULT_CHANNELS) if c in model.channels)
        if not wanted:  # a user model: every measured channel it knows
            wanted = tuple(c for c in datasets[0].channels if c in model.channels)
        have = tuple(c for c in wanted if all(c in d.channels for d in datasets))
        if not have:
            raise FitError(
                f"fit: none of the channels {wanted or DEFAULT_CHANNELS} are in the data "
                f"(it has {datasets[0].channels})"
            )
        if len(have) < len(wanted):
            notes.append(f"channels {sorted(set(wanted) - set(have))} not measured; fitted {have}")
        return have, notes
    chans = (channels,) if isinstance(channels, str) else tuple(channels)
    model.check_channels(chans)
    for d in datasets:
        missing = [c for c in chans if c not in d.channels]
        if missing:
            raise FitError(f"{d.source}: channels {missing} not measured (it has {d.channels})")
    return chans, notes


def _variance_shape(cd, H: np.ndarray, noise: str = "auto") -> np.ndarray | None:
    """Per-real-component variance shape: from the FRF's variance or coherence.

    None means: use each point's own squared residual (heteroscedasticity-robust).
    """
    if noise == "constant":
        return np.ones(H.size)
    if noise in ("residual", "hac") or (cd.variance is None and cd.coherence is None):
        return None
    if cd.variance is not None:
        v = np.asarray(cd.variance, dtype=float) / 2.0
    elif cd.coherence is not None:
        g2 = np.clip(np.asarray(cd.coherence, dtype=float), 1e-6, 1.0)
        v = np.abs(H) ** 2 * (1.0 - g2) / g2
    else:
        return np.ones(H.size)
    pos = v[np.isfinite(v) & (v > 0)]
    if pos.size == 0:
        return None
    floor = 1e-6 * float(np.median(pos))
    return np.where(np.isfinite(v), np.maximum(v, floor), np.max(pos) * 1e6)


def _noise_variance(d: FitData, channel: str, c: Any) -> np.ndarray | None:
    """Var(Ĝ) of a channel's points that the "ml" weighting takes (None: no noise model).

    The noise model's, pooled over neighbouring points where it has few degrees of
    freedom (:func:`_weighting_covariance`).
    """
    if d.noise is None or channel not in d.noise.channels:
        return None
    i = d.noise.channels.index(channel)
    return np.real(_weighting_covariance(d.noise)[i, i, d.noise.positions(c.freq_hz)])


def _blocks(model, datasets, channels, band, weighting, min_coherence, min_points,
            noise="auto"):
    blocks = []
    for k, d in enumerate(datasets):
        if band is None:
            lo, hi = d.excited_band_hz or (-np.inf, np.inf)
        else:
            lo, hi = band
        m = model
        if model.sampling is None and d.sampling is not None:
            m = model.with_sampling(d.sampling)
        for ch in channels:
            cd = d.get(ch)
            keep = (cd.freq_hz >= lo) & (cd.freq_hz <= hi) & np.isfinite(cd.response)
            n_band = int(np.count_nonzero(keep))
            if n_band and cd.coherence is not None and min_coherence > 0:
                good = keep & (np.asarray(cd.coherence) >= min_coherence)
                if not good.any():
                    raise FitError(
                        f"{d.source}: {ch}: coherence below {min_coherence:g} everywhere in the "
                        f"band ({n_band} points, max {np.max(cd.coherence[keep]):.3g}); the log "
                        "holds no usable excitation for this channel"
                    )
                keep = good
            n = int(np.count_nonzero(keep))
            if n < min_points:
                raise FitError(
                    f"{d.source}: {ch}: only {n} frequency points in the band "
                    f"[{lo:g}, {hi:g}] Hz (need >= {min_points} for {len(model.free_names)} "
                    "free parameters); widen the band or use a finer frequency grid"
                )
            c = cd.mask(keep)
            if weighting in (None, "none"):
                w = np.ones(n)
            elif weighting == "relative":
                w = 1.0 / np.maximum(np.abs(np.asarray(c.response)), 1e-300)
                w = w / np.max(w)
            elif weighting == "coherence":
                if c.coherence is None:
                    raise FitError(f"{d.source}: {ch}: weighting='coherence' needs a coherence")
                w = np.clip(np.asarray(c.coherence), 0.0, 1.0)
            else:  # "ml": 1/σ of the estimator's noise model; the channels' correlation at
                # each point is whitened beside it (_Whitening)
                var = _noise_variance(d, ch, c)
                if var is None:
                    raise FitError(f"{d.source}: {ch}: weighting='ml' needs the estimator's "
                                   "noise model (FitData.noise, from sysid.estimate)")
                pos = var[np.isfinite(var) & (var > 0)]
                if pos.size == 0:
                    raise FitError(f"{d.source}: {ch}: no finite error bound in the band")
                var = np.where(np.isfinite(var), np.maximum(var, 1e-6 * np.median(pos)), np.inf)
                w = 1.0 / np.sqrt(var)
            H = np.asarray(c.response)
            norm = 1.0 if weighting == "ml" else float(np.linalg.norm(w * H))
            if norm == 0:
                raise FitError(f"{d.source}: {ch}: the measured response is zero in the band")
            blocks.append(_Block(k, ch, np.asarray(c.freq_hz), H, w,
                                 _variance_shape(c, H, noise), norm, m, c.kernel))
    return blocks


def _starts(problem: _Problem, datasets, n_random: int, rng, from_data: bool = True
            ) -> list[np.ndarray]:
    guesses: list[np.ndarray] = []
    for d in datasets[:3]:
        found = problem.model.initial_guesses(d) if from_data \
            else [problem.model.initial_values()]
        for g in found:
            x = np.log([g[n] for n in problem.free])
            x = np.clip(x, problem.lb + 1e-6, problem.ub - 1e-6)
            if not any(np.allclose(x, y, atol=1e-3) for y in guesses):
                guesses.append(x)
    starts = list(guesses)
    if n_random > 0:
        span = math.log(3.0)
        pts = np.concatenate([
            g + rng.uniform(-span, span, size=(n_random, g.size)) for g in guesses
        ])
        pts = np.clip(pts, problem.lb + 1e-6, problem.ub - 1e-6)
        cost = problem.costs(pts, transient=False)  # a screen: the terms are small
        order = np.argsort(np.where(np.isfinite(cost), cost, np.inf))
        picked = 0
        for i in order:
            if picked >= 2:
                break
            if not np.isfinite(cost[i]):
                break
            if all(np.max(np.abs(pts[i] - s)) > 0.05 for s in starts):
                starts.append(pts[i])
                picked += 1
    return starts


def _stage(problem: _Problem, x0: np.ndarray, max_nfev: int, summed: bool, tol: float = 1e-10,
           transient: bool = True):
    # LSMR trust-region steps: the Jacobian is tall and thin (2·n_points × n_free), and a
    # dense SVD of it per iteration costs more than the model itself
    kw = dict(bounds=(problem.lb, problem.ub), method="trf", x_scale="jac", xtol=tol,
              ftol=tol, gtol=tol, max_nfev=max_nfev, tr_solver="lsmr", args=(transient,))
    fun, jac = (problem.res_sum, problem.jac_sum) if summed else (problem.res_sq, problem.jac_sq)
    r = least_squares(fun, x0, jac=jac, **kw)
    x = np.clip(r.x, problem.lb, problem.ub)
    return x, float(problem.costs(x[None], transient)[0]), int(r.nfev)


def _search(problem: _Problem, starts: list[np.ndarray], max_nfev: int
            ) -> tuple[list[Candidate], int]:
    """Screen every start (sum of squared NRMSE, loose tolerance), then converge the best two.

    The two best are run to tight tolerance on the sum of squared NRMSE (stage 1)
    and then on the summed NRMSE itself (stage 2). Returns where every start ended
    (:class:`~sysid.identification.diagnostics.Candidate`, best first) and the number
    of model evaluations.
    """
    screened, nfev = [], 0
    for x0 in starts:
        try:  # the screen leaves the transient terms out: they are small, and cost 3x
            x, c, n = _stage(problem, x0, max(20, max_nfev // 3), summed=False, tol=1e-6,
                             transient=False)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError):
            continue
        nfev += n
        if np.isfinite(c):
            screened.append((c, x))
    screened.sort(key=lambda t: t[0])
    finals = []
    for k, (c, x) in enumerate(screened):
        if k < 2:
            for summed in (False,) if problem.ml else (False, True):
                try:
                    x2, c2, n = _stage(problem, x, max_nfev, summed=summed)
                except (ValueError, FloatingPointError, np.linalg.LinAlgError):
                    continue
                nfev += n
                if np.isfinite(c2) and c2 <= c:
                    c, x = c2, x2
        finals.append(Candidate(c, x))
    finals.sort(key=lambda t: t.cost)
    return finals, nfev


def _bartlett_lags(S: np.ndarray) -> int:
    """Newey–West lags for scores S (p, n) along frequency: Andrews' AR(1) plug-in.

    Andrews (1991), eq. (6.4) with the Bartlett kernel: an AR(1) is fitted to each
    score series, α = Σ 4ρ²σ⁴/((1−ρ)⁶(1+ρ)²) / Σ σ⁴/(1−ρ)⁴ and L = 1.1447·(α n)^(1/3).
    No lags unless the pooled lag-one correlation of the standardized scores
    exceeds its 5 % significance level 1.645/√n: on independent points the
    plug-in's lags only add the estimate's downward bias.
    """
    Z = S / np.maximum(np.sqrt(np.mean(S**2, axis=1, keepdims=True)), 1e-300)
    pooled = float(np.sum(Z[:, 1:] * Z[:, :-1]) / max(np.sum(Z[:, :-1] ** 2), 1e-300))
    if pooled <= 1.645 / math.sqrt(S.shape[1]):
        return 0
    num = den = 0.0
    for x in S:
        x0, x1 = x[:-1], x[1:]
        ss = float(x0 @ x0)
        if ss <= 0.0:
            continue
        rho = min(max(float(x1 @ x0) / ss, -0.97), 0.97)
        s2 = float(np.mean((x1 - rho * x0) ** 2))
        num += 4.0 * rho**2 * s2**2 / ((1.0 - rho) ** 6 * (1.0 + rho) ** 2)
        den += s2**2 / (1.0 - rho) ** 4
    alpha = num / den if den > 0 else 0.0
    return int(min(max(math.ceil(1.1447 * (alpha * S.shape[1]) ** (1.0 / 3.0)), 0),
                   S.shape[1] - 1))


def _hac(S: np.ndarray, lags: int, known: int = 0) -> np.ndarray:
    """Σ_i Σ_j k(|i−j|) s_i s_jᵀ with Bartlett weights k(l) = 1 − l/(L+1) (Newey–West 1987).

    Lags up to ``known`` — those the estimate itself correlates, neighbouring points that
    share DFT bins of its kernel — take the full weight 1 (a truncated kernel there: their
    covariance is a property of the estimator, not a smooth misfit to be damped).
    """
    B = S @ S.T  # Newey–West (positive semi-definite for any L), then the known lags' rest
    K = np.zeros_like(B)
    for lag in range(1, max(lags, known) + 1):
        G = S[:, lag:] @ S[:, :-lag].T
        bartlett = max(1.0 - lag / (lags + 1.0), 0.0)
        B += bartlett * (G + G.T)
        if lag <= known:
            K += (1.0 - bartlett) * (G + G.T)
    if known:
        # a truncated kernel need not be positive definite. In the directions where the
        # known lags' full weight would take B below half its Newey–West value (where the
        # fitted transient terms make neighbouring scores alternate) B is held at that
        # half; every other direction takes them in full. With K v = μ B v (V
        # B-orthonormal): B + K = B V diag(1 + μ) Vᵀ B, and 1 + μ is floored at 1/2.
        try:
            mu, V = scipy.linalg.eigh(K, B)
        except (np.linalg.LinAlgError, ValueError):
            return B
        BV = B @ V
        B = (BV * np.maximum(1.0 + mu, 0.5)) @ BV.T
    return B


def _shared_bins(kernel: SweepKernel | None) -> int:
    """1 when neighbouring points of a sweep estimate share a DFT bin of its kernel, else 0.

    An even number of fine bins per point puts a half-weight bin on each edge, shared with
    the next point: their errors correlate by w_edge²/Σw² (0.07 for four bins).
    """
    if kernel is None or len(kernel) < 2:
        return 0
    nodes = kernel.nodes_hz
    step = np.diff(nodes[0]).min() if nodes.shape[1] > 1 else np.inf
    return int(np.any(nodes[1:, 0] <= nodes[:-1, -1] + 0.5 * step))


def _noise_points(problem: _Problem, log: int):
    """Per block of one log: (block index, the noise model's point of each block point, row);
    found once per problem (the χ² minimum asks for them at every step)."""
    if log in problem.noise_points:
        return problem.noise_points[log]
    noise = problem.noises[log]
    out = []
    for i, b in enumerate(problem.blocks):
        if b.index != log:
            continue
        if b.channel not in noise.channels:
            raise FitError(f"{b.channel}: not a channel of the data's noise model "
                           f"{noise.channels}")
        out.append((i, noise.positions(b.freq_hz), noise.channels.index(b.channel)))
    problem.noise_points[log] = out
    return out


def _add_at(a: np.ndarray, at: np.ndarray, values: np.ndarray) -> None:
    """``a[..., at] += values``, also where ``at`` repeats an index (``np.add.at``); with
    distinct indices the plain indexed sum, which adds the same numbers (and is 3-5 times
    faster)."""
    if at.size < 2 or np.all(np.diff(at) > 0):
        a[..., at] += values
    else:
        np.add.at(a, (Ellipsis, at), values)


def _known_score_cov(problem: _Problem, dE: list[np.ndarray], weights: list[float]
                     ) -> np.ndarray:
    """Cov of the score Σ_b W_b Re Σ_p conj(d_bp) e_bp under the estimator's noise model.

    The noise enters e_bp = w_bp (H_model − Ĝ)_bp through Ĝ_bp = Σ_s M_p[c, s] Σ_j
    a_p(j) V_s(l_p + j) (``FitData.noise``, :class:`~sysid.identification.data.FrfNoise`),
    so the score is −Re Σ_l h(l) V(l) with h(l) = Σ_{b,p,j: l_p + j = l} W_b w_bp
    conj(d_bp) M_p[c_b, :] a_p(j), and with V circular and independent across lines,
    Cov = ½ Re Σ_l h(l) Σ_V(l) h(l)ᴴ (Pintelon & Schoukens 2012, §7.2, for the
    weighted least-squares sandwich). Neighbouring estimates that share lines are
    correlated through the shared a_p(j); that is what the sum over lines carries.
    ``dE`` are the derivatives of the (projected) weighted errors, so fitted
    transient terms are accounted for. Where the noise model has Σ_V line by line
    (``FrfNoise.line_cov``: a closed loop's output noise) each line takes its own.
    """
    p = dE[0].shape[0]
    B = np.zeros((p, p))
    for log, noise in enumerate(problem.noises):
        if noise is None:
            continue
        n_src = noise.mixing.shape[2]
        G = np.zeros((p, n_src, noise.freq_hz.size), dtype=complex)
        for i, pos, row in _noise_points(problem, log):
            b = problem.blocks[i]
            coef = weights[i] * b.w[None, :] * np.conj(dE[i])  # (p, n_b)
            _add_at(G, pos, coef[:, None, :] * noise.mixing[pos, row, :].T[None])
        W = noise.influence.shape[1]
        lo = int(noise.first_line.min())
        n_lines = int(noise.first_line.max()) + W - lo
        h = np.zeros((p, n_src, n_lines), dtype=complex)
        S = np.zeros((n_src, n_src, n_lines), dtype=complex)
        for j in range(W):
            at = noise.first_line - lo + j
            _add_at(h, at, G * noise.influence[None, None, :, j])
            S[..., at] = noise.source_cov  # a line's Σ_V: that of a window holding it
        if noise.line_cov is not None:
            S = noise.line_cov[..., lo - noise.line_first: lo - noise.line_first + n_lines]
        B += 0.5 * np.real(np.einsum("asl,stl,btl->ab", h, S, np.conj(h)))
    return B


#: What the χ² test takes from a noise model alone (its covariance, the overlaps of its
#: influences), kept per model: the joint fit and each log's consistency fit test against
#: the same logs' noise, and the overlaps were a tenth of an FFb fit's time.
_NOISE_PARTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _noise_parts(noise: Any) -> dict:
    parts = _NOISE_PARTS.get(noise)
    if parts is None:
        parts = _NOISE_PARTS[noise] = {}
    return parts


def _shared_correlation(noise: Any, lag: int) -> np.ndarray:
    """|ρ|² of the estimates ``lag`` points apart: the overlap of their influences."""
    parts = _noise_parts(noise)
    if ("rho2", lag) not in parts:
        parts["rho2", lag] = read_only(_influence_overlap(noise.influence, noise.first_line,
                                                          lag))
    return parts["rho2", lag]


def _influence_overlap(a: np.ndarray, first_line: np.ndarray, lag: int) -> np.ndarray:
    if lag >= a.shape[0]:
        return np.zeros(0)
    p, q = np.arange(a.shape[0] - lag), np.arange(lag, a.shape[0])
    shift = first_line[q] - first_line[p]  # q's window starts this many later
    overlap = np.zeros(p.size, dtype=complex)
    for j in range(a.shape[1]):
        jj = j - shift
        ok = (jj >= 0) & (jj < a.shape[1])
        overlap[ok] += a[p[ok], j] * np.conj(a[q[ok], jj[ok]])
    norm = np.sqrt(np.sum(np.abs(a[p]) ** 2, axis=1) * np.sum(np.abs(a[q]) ** 2, axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.nan_to_num(np.abs(overlap / norm) ** 2)


def _noise_covariance(noise: Any) -> np.ndarray:
    """``noise.covariance()``, computed once per noise model."""
    parts = _noise_parts(noise)
    if "cov" not in parts:
        parts["cov"] = read_only(noise.covariance())
    return parts["cov"]


#: Degrees of freedom a point's noise covariance needs before the "ml" weighting takes it
#: alone (:func:`_weighting_covariance`); fewer, and its neighbours' are pooled in. With ν
#: dof a sample variance is off by √(1/ν) (16 % at 40), and the inverse of a k×k sample
#: covariance is E[Ĉ⁻¹] = C⁻¹·ν/(ν − k) (Wishart; 1.08 at 40 for three channels). The
#: local polynomial noise models have 45-78 and are left alone; a periodic estimate over
#: 7 periods has 6: weighted by those alone, the whitening took spurious correlations of
#: |ρ| ≈ 0.35 between independent sensors for real (measured on the foreign rig's odd
#: multisines, 24 seeds: rms z 1.85, coverage 0.77, b_s's spread 2.6x the NRMSE fit's).
ML_THIN_DOF = 40.0
#: The dof a thin point's weighting covariance is pooled up to: its own sample is then a
#: twentieth of its weight, a correlation across channels resolved to about ±0.09. The
#: foreign rig's multisines (24 seeds): pooled to 40, rms z 1.12, coverage 0.91, b_s's
#: spread 1.16x the NRMSE fit's; to 120, 1.04, 0.965, 1.05x.
ML_POOLED_DOF = 120.0


def _pooled_window(nu: np.ndarray, p: int, want: float) -> slice:
    """The fewest points around p (alternately right, left) whose dof sum to ``want``.

    Examples
    --------
    >>> _pooled_window(np.full(9, 6.0), 4, 20.0), _pooled_window(np.full(9, 6.0), 0, 20.0)
    (slice(3, 7, None), slice(0, 4, None))
    """
    lo = hi = p
    total = float(nu[p])
    while total < want and (lo > 0 or hi < nu.size - 1):
        if hi < nu.size - 1 and (hi - p <= p - lo or lo == 0):
            hi += 1
            total += float(nu[hi])
        else:
            lo -= 1
            total += float(nu[lo])
    return slice(lo, hi + 1)


def _weighting_covariance(noise: Any) -> np.ndarray:
    """The covariance the "ml" weighting whitens by: the noise model's, pooled where thin.

    A point whose covariance has fewer than :data:`ML_THIN_DOF` dof takes its
    neighbours' on the noise model's grid (the fewest that sum to :data:`ML_POOLED_DOF`
    with it): their
    correlation across the channels averaged, weighted by dof (the sensors' noise, whose
    direction changes smoothly in frequency), and each channel's log-variance, less its
    sample bias E[log(σ̂²/σ²)] = ψ(ν) − log ν, fitted by a dof-weighted line in log f
    and read at the point (a spectrum smooth in frequency, its slope kept: a stepped
    sine's variance falls as its steps hold more periods). A weight from the point's own
    few-dof noise sample would weigh it by its own noise (the sample maximum-likelihood
    estimator's loss, Pintelon & Schoukens 2012, §10.3) and the covariance that takes it
    as known would be too small. The standard errors keep the noise model itself: the
    sandwich of the cost with it (``noise="known"``) is right for any fixed weighting.
    Computed once per noise model.
    """
    parts = _noise_parts(noise)
    if "ml_cov" in parts:
        return parts["ml_cov"]
    C = _noise_covariance(noise)
    nu = np.asarray(noise.dof, dtype=float)
    thin = np.flatnonzero(np.isfinite(nu) & (nu < ML_THIN_DOF))
    if thin.size == 0:
        parts["ml_cov"] = C
        return C
    var = np.real(np.diagonal(C, axis1=0, axis2=1)).T  # (k, n_p)
    good = np.all(np.isfinite(var) & (var > 0), axis=0) & np.all(np.isfinite(C), axis=(0, 1))
    d = np.sqrt(np.where(good, var, 1.0))
    R = C / (d[:, None, :] * d[None, :, :])
    w = np.where(good & ~np.isnan(nu), np.minimum(np.nan_to_num(nu, posinf=1e6), 1e6), 0.0)
    logf = np.log(np.maximum(np.asarray(noise.freq_hz, dtype=float), 1e-300))
    with np.errstate(divide="ignore", invalid="ignore"):
        logv = np.log(np.where(good, var, 1.0)) - np.where(
            good, scipy.special.digamma(np.maximum(w, 1.0)) - np.log(np.maximum(w, 1.0)), 0.0)
    out = np.array(C)
    for p in thin:
        if not good[p]:
            continue
        q = _pooled_window(np.where(good, nu, 0.0), int(p), ML_POOLED_DOF)
        wq = w[q]
        Rp = np.einsum("ijq,q->ij", R[:, :, q], wq) / wq.sum()
        x = logf[q] - logf[p]
        X = np.column_stack([wq, wq * x])
        coef = np.linalg.lstsq(X.T @ np.column_stack([np.ones_like(x), x]), X.T @ logv[:, q].T,
                               rcond=None)[0]
        dp = np.exp(0.5 * coef[0])  # the line at x = 0, per channel
        out[:, :, p] = Rp * dp[:, None] * dp[None, :]
    parts["ml_cov"] = read_only(out)
    return parts["ml_cov"]


def _whitened_sum(E: np.ndarray, C: np.ndarray, have: np.ndarray, stat: float) -> float:
    """``stat`` + Σ_p e_pᴴ C_p⁻¹ e_p over the points, each over the channels it has (``have``).

    The points of one set of channels are solved as one stack (the same LAPACK solve per
    point as one at a time, and summed in the points' order: the same number to the bit);
    a singular point is left out.
    """
    terms = np.zeros(E.shape[1])
    ok = np.zeros(E.shape[1], dtype=bool)
    for rows, pts in _point_patterns(have):
        A = np.moveaxis(C[np.ix_(rows, rows, pts)], 2, 0)
        e = E[np.ix_(rows, pts)].T
        try:
            x = np.linalg.solve(A, e[..., None])[..., 0]
        except np.linalg.LinAlgError:  # one singular point: each on its own
            for j, p in enumerate(pts):
                try:
                    terms[p] = float(np.real(np.conj(e[j]) @ np.linalg.solve(A[j], e[j])))
                    ok[p] = True
                except np.linalg.LinAlgError:
                    continue
            continue
        for j, p in enumerate(pts):
            terms[p] = float(np.real(np.conj(e[j]) @ x[j]))
            ok[p] = True
    for t in terms[ok].tolist():  # one by one, in the points' order
        stat += t
    return stat


#: Gauss–Newton steps of the χ² statistic's own minimum (:func:`_chi2_minimum`), and the
#: decrease, relative to the statistic, below which it is taken as reached.
_CHI2_STEPS = 8
_CHI2_RTOL = 1e-10


def _lack_of_fit(problem: _Problem, x: np.ndarray) -> LackOfFit | None:
    """The χ² test of the residuals against the noise model (:class:`LackOfFit`).

    The statistic is T at its own minimum over the parameters near ``x``
    (:func:`_chi2_minimum`), not at the fit's estimate: the default cost (the summed
    NRMSE, section II-B) is not the χ², and on the indirect route, whose noise varies by
    decades across the band, its estimate lies where T is hundreds above its minimum
    (measured on the foreign rig's FFb logs: T(θ̂) − min T 90–950, the χ² sd 165; 12 of
    24 seeds of a right model failed at 0.01). At the minimum T has the mean
    Σ_p k_p ν/(ν − k_p) − tr(H⁻¹ Cov g) (the second term n_θ/2 for independent points;
    g, H the gradient and Gauss–Newton Hessian of T/2, Cov g under the noise model, with
    the overlaps of neighbouring estimates) whatever the cost that found ``x`` (the
    weighted least-squares cost at its minimum, Pintelon & Schoukens 2012; the fit's own
    section II-B cost decides the estimate, this test only whether any θ fits the noise).
    """
    if not any(n is not None for n in problem.noises):
        return None
    at_estimate, stat, taken, have = _chi2_minimum(problem, x)
    mean = var = 0.0
    points = 0
    for noise, present in zip(problem.noises, have, strict=True):
        if noise is None:
            continue
        k = present.sum(axis=0)
        m, v = _chi2_point_moments(k, np.asarray(noise.dof, dtype=float))
        mean += float(np.sum(m))
        var += float(np.sum(v))
        for lag in range(1, noise.influence.shape[1] + 1):
            rho2 = _shared_correlation(noise, lag)
            if rho2.size:
                var += 2.0 * float(np.sum(np.minimum(k[:-lag], k[lag:]) * rho2))
        points += int(np.count_nonzero(k))
    mean -= taken
    return LackOfFit(stat, max(mean, 1e-300), math.sqrt(max(var, 1e-300)), points,
                     at_estimate=at_estimate)


def _chi2_point_moments(k: np.ndarray, nu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of e_pᴴ Ĉ_p⁻¹ e_p for k_p channels, Ĉ_p estimated on ν_p dof.

    e ~ CN(0, C) and ν Ĉ complex Wishart (ν, C), independent: T (ν − k + 1)/(k ν) is
    F(2k, 2(ν − k + 1)) (Hotelling's T², complex form), so E T = k ν/(ν − k) and
    Var T = k ν³/((ν − k)² (ν − k − 1)); k and k for a known covariance (ν = inf) and
    where ν ≤ k + 1 (no finite moments: the known-covariance ones, as before). A periodic
    estimate's 7 dof over 3 channels: variance 21.4, not 3 (the χ² spread 2.7 times its
    value; measured on the foreign rig's multisine logs: sd of z 3.3 over 24 seeds).

    Examples
    --------
    >>> m, v = _chi2_point_moments(np.array([3, 3, 2]), np.array([7.0, np.inf, 75.0]))
    >>> np.round(m, 4).tolist(), np.round(v, 4).tolist()
    ([5.25, 3.0, 2.0548], [21.4375, 3.0, 2.1991])
    """
    k = np.asarray(k, dtype=float)
    finite = np.isfinite(nu) & (nu > k + 1)
    n = np.where(finite, nu, k + 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        mean = np.where(finite, k * n / (n - k), k)
        var = np.where(finite, k * n**3 / ((n - k) ** 2 * (n - k - 1)), k)
    return mean, var


def _chi2_residuals(problem: _Problem, preds: list[np.ndarray], row: int = 0
                    ) -> list[np.ndarray | None]:
    """Per log, the residuals (model − measured) of its noise model's channels at its points
    (NaN where a channel has no point), from row ``row`` of the batch ``preds``; None for a
    log without a noise model."""
    out: list[np.ndarray | None] = []
    for log, noise in enumerate(problem.noises):
        if noise is None:
            out.append(None)
            continue
        E = np.full((len(noise.channels), noise.freq_hz.size), np.nan, dtype=complex)
        for i, pos, r in _noise_points(problem, log):
            E[r, pos] = preds[i][row] - problem.blocks[i].H
        out.append(E)
    return out


def _chi2_at(problem: _Problem, x: np.ndarray) -> float:
    """T(x) = Σ_p e_pᴴ C_p⁻¹ e_p over every log with a noise model."""
    stat = 0.0
    for noise, E in zip(problem.noises, _chi2_residuals(problem, problem.predict(x[None, :])),
                        strict=True):
        if noise is not None:
            stat = _whitened_sum(E, _noise_covariance(noise), np.isfinite(E), stat)
    return stat


def _chi2_normal(problem: _Problem, x: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray | None]]:
    """The gradient g = Re Σ_p J_pᴴ C_p⁻¹ e_p and Hessian H = Re Σ_p J_pᴴ C_p⁻¹ J_p of T/2 at
    ``x`` (J: central differences in log-parameters), per block the derivatives of the
    weighted errors that make the score Σ W Re conj(d)·e of :func:`_known_score_cov` this g,
    and per log the channels with a finite residual at each point (None: no noise model)."""
    p = x.size
    X = np.concatenate([x[None, :], x + _LOG_STEP * np.eye(p), x - _LOG_STEP * np.eye(p)])
    preds = problem.predict(X, "shared")
    g, H = np.zeros(p), np.zeros((p, p))
    d: list[np.ndarray] = [np.zeros((p, b.H.size), dtype=complex) for b in problem.blocks]
    R = [_chi2_residuals(problem, preds, row) for row in range(2 * p + 1)]
    present = [None if E is None else np.isfinite(E) for E in R[0]]
    for log, noise in enumerate(problem.noises):
        if noise is None:
            continue
        E = R[0][log]
        J = np.stack([(R[1 + i][log] - R[1 + p + i][log]) / (2 * _LOG_STEP) for i in range(p)])
        C = _noise_covariance(noise)
        D = np.zeros_like(J)  # C_p⁻¹ J_p per point
        have = present[log]
        for rows, pts in _point_patterns(have):
            A = np.moveaxis(C[np.ix_(rows, rows, pts)], 2, 0)  # (n_pts, r, r)
            Jp = np.moveaxis(J[:, rows][:, :, pts], 2, 0)  # (n_pts, p, r)
            try:
                Dp = np.linalg.solve(A, np.swapaxes(Jp, 1, 2))  # (n_pts, r, p)
            except np.linalg.LinAlgError:
                Dp = np.linalg.pinv(A) @ np.swapaxes(Jp, 1, 2)
            D[np.ix_(np.arange(p), rows, pts)] = np.moveaxis(Dp, 0, 2).transpose(1, 0, 2)
        Dz, Ez, Jz = (np.where(have, a, 0.0) for a in (D, E, J))
        g += np.real(np.einsum("ncp,cp->n", np.conj(Dz), Ez))
        H += np.real(np.einsum("ncp,mcp->nm", np.conj(Dz), Jz))
        for i, pos, r in _noise_points(problem, log):
            w = problem.blocks[i].w
            d[i] = np.divide(D[:, r, pos], w[None, :], out=np.zeros((p, pos.size), complex),
                             where=w[None, :] > 0)
    return g, 0.5 * (H + H.T), d, present


def _chi2_minimum(problem: _Problem, x: np.ndarray
                  ) -> tuple[float, float, float, list[np.ndarray | None]]:
    """The χ² statistic's minimum near ``x`` by Gauss–Newton within the bounds.

    Returns T at ``x``, T at the minimum, E[gᵀH⁻¹g] there (the decrease the minimum takes
    from a right model's T on average: tr(H⁻¹ Cov g), with Cov g under the noise model,
    :func:`_known_score_cov`; n_θ/2 for independent points), and per log the channels with
    a finite residual at each point there (:func:`_chi2_normal`'s, at the minimum).
    """
    at_estimate = stat = _chi2_at(problem, x)
    xk = np.array(x, dtype=float)
    for step in range(_CHI2_STEPS + 1):
        g, H, d, present = _chi2_normal(problem, xk)
        scale = np.sqrt(np.maximum(np.diag(H), 1e-300))
        Hinv = np.linalg.pinv(H / np.outer(scale, scale), rcond=1e-12) / np.outer(scale, scale)
        delta = -Hinv @ g
        if step == _CHI2_STEPS or float(g @ Hinv @ g) <= _CHI2_RTOL * max(stat, 1.0):
            break
        for t in (1.0, 0.5, 0.25, 0.125):
            trial = np.clip(xk + t * delta, problem.lb, problem.ub)
            value = _chi2_at(problem, trial)
            if value < stat:
                xk, stat = trial, value
                break
        else:
            break
    B = _known_score_cov(problem, d, [1.0] * len(problem.blocks))
    return at_estimate, stat, float(np.trace(Hinv @ B)), present


def _sandwich(A: np.ndarray, B: np.ndarray, held: np.ndarray) -> np.ndarray | None:
    """A⁻¹ B A⁻¹ over the parameters not ``held`` (those get inf); None when A is singular."""
    p = A.shape[0]
    keep = ~held
    scale = np.sqrt(np.maximum(np.diag(A), 1e-300))
    As = (A / np.outer(scale, scale))[np.ix_(keep, keep)]
    if np.linalg.cond(As) > 1e12:
        return None
    Ainv = np.linalg.inv(As) / np.outer(scale[keep], scale[keep])
    cov = np.zeros((p, p))
    cov[np.ix_(keep, keep)] = Ainv @ B[np.ix_(keep, keep)] @ Ainv
    cov[held, held] = np.inf  # held: no covariance with the others, no finite error
    return cov


def _envelope(known: np.ndarray, seen: np.ndarray) -> tuple[np.ndarray, float]:
    """The least covariance above both: ``known`` in every direction, ``seen`` where larger.

    With V from the generalized eigenproblem ``seen V = known V diag(μ)``
    (Vᵀ known V = I), ``known = K Kᵀ`` and ``seen = K diag(μ) Kᵀ`` with K = known V;
    the envelope is ``K diag(max(μ, 1)) Kᵀ``: per direction of the parameters the
    larger variance (a dispersion measured in the parameters' own metric, floored at 1).
    Returns it and the largest factor on a standard error, √max(μ, 1). Entries that are
    not finite in either (held parameters) stay ``known``'s.

    Examples
    --------
    >>> e, k = _envelope(np.diag([1.0, 4.0]), np.diag([9.0, 1.0]))
    >>> np.round(e, 12).tolist(), round(k, 12)
    ([[9.0, 0.0], [0.0, 4.0]], 3.0)
    >>> C = np.array([[1.0, 0.5], [0.5, 1.0]])   # seen 4·known: seen; seen ≤ known: known
    >>> bool(np.allclose(_envelope(C, 4 * C)[0], 4 * C)), np.allclose(_envelope(C, C / 2)[0], C)
    (True, True)
    """
    ok = np.isfinite(np.diag(known)) & np.isfinite(np.diag(seen))
    out = np.array(known, dtype=float)
    if not ok.any():
        return out, 1.0
    Ck, Cs = known[np.ix_(ok, ok)], seen[np.ix_(ok, ok)]
    scale = np.sqrt(np.maximum(np.diag(Ck) + np.diag(Cs), 1e-300))
    Ck, Cs = Ck / np.outer(scale, scale), Cs / np.outer(scale, scale)
    try:
        mu, V = scipy.linalg.eigh(Cs, Ck)
    except (np.linalg.LinAlgError, ValueError):  # known singular there: the sum bounds both
        out[np.ix_(ok, ok)] = (Ck + Cs) * np.outer(scale, scale)
        return out, math.inf
    K = Ck @ V
    env = (K * np.maximum(mu, 1.0)) @ K.T
    out[np.ix_(ok, ok)] = 0.5 * (env + env.T) * np.outer(scale, scale)
    return out, math.sqrt(max(float(mu.max()), 1.0))


def _statistics(problem: _Problem, x: np.ndarray, noise: str):
    """Sandwich covariance A⁻¹ B A⁻¹ of the log-parameters at the optimum.

    A is the Gauss–Newton Hessian of the summed NRMSE: per block (log, channel)
    ``W (J Jᵀ − g gᵀ/‖e‖²)`` with ``g = J e`` and ``W = 1/(n_logs ‖H‖ ‖e‖)``.
    B is the covariance of the score ``Σ W J e``:

    * ``"hac"`` — from the residuals themselves, with their correlation across
      frequency: per log the scores of its channels are summed per frequency and
      B is their Newey–West (Bartlett) long-run covariance, the lags chosen by
      Andrews' plug-in (neighbouring bins of an FRF estimate are correlated by the
      estimate's kernel and by any smooth misfit, so an independent-point
      estimate is too small); the lag at which a sweep estimate's neighbouring points
      share a DFT bin of its kernel (:func:`_shared_bins`) at full weight, whatever
      the plug-in says. Times n/(n − p). This is the default.
    * ``"residual"`` — the same with no plug-in lags (White), the kernel's lag kept.
    * ``"frf"``/``"constant"`` — ``J diag(σ²) Jᵀ`` with σ² the FRF's variance shape
      (or constant) per channel, scaled by the robust residual variance;
      independent frequencies.

    Returns the covariance, the correlation, whether A is singular, and the lags
    per log (``"hac"``).
    """
    e0, dE = problem.d_errors(x)
    p = x.size
    N = sum(2 * b.H.size for b in problem.blocks)
    dof = max(N - p, 1)
    A = np.zeros((p, p))
    B = np.zeros((p, p))
    lags: list[int] = []
    n_freq = sum(f.size for _, f, _ in problem.groups)
    # the cost's weight per block: 1/(n_logs ‖H‖ ‖e‖) for the summed NRMSE; 1 for "ml",
    # whose cost Σ‖w e‖² has the Gauss-Newton Hessian Σ J Jᵀ
    weights = [1.0 if problem.ml else 1.0 / problem._a(b, e)
               for b, e in zip(problem.blocks, e0, strict=True)]
    for _, f, idx in problem.groups:
        S = np.zeros((p, f.size))
        for i in idx:
            b, e, d = problem.blocks[i], e0[i], dE[i]
            W = weights[i]
            Jr = np.concatenate([d.real, d.imag], axis=1)  # (p, 2n)
            er = np.concatenate([e.real, e.imag])
            g = Jr @ er
            ee = float(er @ er)
            curvature = 0.0 if problem.ml or ee <= 0 else np.outer(g, g) / ee
            A += W * (Jr @ Jr.T - curvature)
            if noise == "known":
                continue
            if noise in ("hac", "residual"):
                S += W * np.real(d * np.conj(e)[None, :])
                continue
            if b.v is None:  # no variance shape known: each point's own residual
                sigma2 = er**2 * (N / dof)
            else:
                shape = np.concatenate([b.v * b.w**2, b.v * b.w**2])
                # robust scale: the median of the normalized squared residuals over the
                # χ²(1) median, so a few systematically misfit frequencies do not inflate it
                sigma2 = float(np.median(er**2 / shape)) / _CHI2_1_MEDIAN * (N / dof) * shape
            B += W**2 * (Jr * sigma2[None, :]) @ Jr.T
        if noise in ("hac", "residual"):
            L = _bartlett_lags(S) if noise == "hac" else 0
            known = _shared_bins(problem.blocks[idx[0]].kernel)
            lags.append(max(L, known))
            B += _hac(S, L, known) * (n_freq / max(n_freq - p, 1))
    if noise == "known":
        # the summed NRMSE's score per block is W·Re(dᴴe) with W ∝ 1/‖e‖: to first order in
        # the noise, δ(Re(dᴴe)/‖e‖) = Re(d̃ᴴδe)/‖e‖ with d̃ = d − e·Re(dᴴe)/‖e‖² (the same
        # projection as A's −g gᵀ/‖e‖² term); "ml" has no such term
        proj = problem.adjoint(dE) if problem.ml else [
            d - np.real(d @ np.conj(e))[:, None] * e[None, :] / max(float(np.vdot(e, e).real),
                                                                  1e-300)
            for d, e in zip(dE, e0, strict=True)]
        B = _known_score_cov(problem, proj, weights)
    # a parameter the plant lacks, found at its floor (MAY_VANISH), is held there: its
    # log-parameter moves the model by nothing, and its finite-difference column would
    # only add noise to the others' covariance (it inflated a free EPAS's by 2-3x)
    held = np.array([n in MAY_VANISH for n in problem.free], dtype=bool) & _at_floor(problem, x)
    cov = _sandwich(A, B, held)
    if cov is None:
        cov = np.full((p, p), np.inf)
        corr = np.full((p, p), np.nan)
        np.fill_diagonal(corr, 1.0)
        return cov, corr, True, lags
    # ... and so is one within 1.96 standard errors of zero: in log-parameters a value
    # consistent with zero has no linear neighbourhood, and its direction distorted the
    # others' covariance (a free EPAS's c_p ~1e-6 ± 2e-6 tripled their standard errors)
    vague = np.array([n in MAY_VANISH and not held[i] and np.diag(cov)[i] > (1 / 1.96) ** 2
                      for i, n in enumerate(problem.free)], dtype=bool)
    if vague.any():
        cov = _sandwich(A, B, held | vague)
        if cov is None:
            cov = np.full((p, p), np.inf)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(sd, sd)
    return cov, corr, False, lags


def _transient_summary(problem: _Problem, preds: list[np.ndarray], bare: list[np.ndarray] | None,
                       datasets: Sequence[FitData]) -> TransientTerms | None:
    """How large the fitted transient terms are: ‖T‖/‖H‖ per log and channel, and a note.

    ``preds``/``bare``: the model per block at the optimum with and without the terms.
    """
    if bare is None:
        return None
    size: dict[str, dict[str, float]] = {}
    for tf in problem.transients:
        for i in tf.idx:
            b = problem.blocks[i]
            rel = float(np.linalg.norm(preds[i][0] - bare[i][0]) / np.linalg.norm(b.H))
            size.setdefault(datasets[b.index].source, {})[b.channel] = rel
    src, ch = max(((s, c) for s, d in size.items() for c in d), key=lambda t: size[t[0]][t[1]])
    return TransientTerms(
        relative_size=size, terms_per_log=tuple(tf.n_terms for tf in problem.transients),
        text=(f"the record's transient (the plant moving at the record's ends) was fitted "
              "beside the parameters (the free responses from the states at both ends and "
              f"a level per channel); at most {size[src][ch]:.2%} of a channel's "
              f"response ({ch}, {Path(src).name})"))


def _without_transient(datasets: Sequence[FitData], problem: _Problem, preds: list[np.ndarray],
                       bare: list[np.ndarray]) -> list[FitData]:
    """The measured data with the fitted record transient taken out, for the figures."""
    out = list(datasets)
    for tf in problem.transients:
        for i in tf.idx:
            b = problem.blocks[i]
            d = out[b.index]
            c = d.get(b.channel)
            pos = np.searchsorted(c.freq_hz, b.freq_hz)
            H = np.array(c.response)
            H[pos] = H[pos] - (preds[i][0] - bare[i][0])
            chans = tuple(dataclasses.replace(cd, response=H) if cd.channel == b.channel else cd
                          for cd in d.channel_data)
            out[b.index] = d.replace(channel_data=chans)
    return out


def _pair_text(a: str, b: str, C: np.ndarray, rho: float) -> str:
    """What a strong correlation of ln a and ln b means: which combination the data fix."""
    rel_a, rel_b = math.sqrt(C[0, 0]), math.sqrt(C[1, 1])
    if rho > 0:  # they move together: their ratio is fixed
        sd, combo = math.sqrt(max(C[0, 0] + C[1, 1] - 2.0 * C[0, 1], 0.0)), f"{b}/{a}"
    else:
        sd, combo = math.sqrt(max(C[0, 0] + C[1, 1] + 2.0 * C[0, 1], 0.0)), f"{a}·{b}"
    return (f"{a} and {b} are correlated ({rho:+.3f}): {combo} is identified to "
            f"{_pct(sd)}, {a} alone to {_pct(rel_a)} and {b} to {_pct(rel_b)}")


def _pct(x: float) -> str:
    return f"{100.0 * x:.2g} %"


def _directions(names: Sequence[str], C: np.ndarray) -> Identifiability:
    """The best and the least identified combinations of the log-parameters.

    The eigenvectors of the log-parameter covariance (the inverse of the scaled
    Fisher matrix for a noise-only residual): along the eigenvector of the
    largest eigenvalue the data pin the parameters least; its square root is the
    relative standard error of that combination.
    """
    w, V = np.linalg.eigh(0.5 * (C + C.T))
    w = np.maximum(w, 0.0)

    def combo(v):
        v = v if v[np.argmax(np.abs(v))] > 0 else -v
        terms = [f"{c:+.2f} ln {n}" for c, n in zip(v, names, strict=True) if abs(c) >= 0.2]
        return " ".join(terms)

    worst, best = combo(V[:, -1]), combo(V[:, 0])
    sd_worst, sd_best = math.sqrt(max(w[-1], 0.0)), math.sqrt(max(w[0], 0.0))
    return Identifiability(
        eigenvalues=tuple(w.tolist()), names=tuple(names),
        least=Combination(worst, sd_worst), best=Combination(best, sd_best),
        text=(f"least identified combination {worst} (relative standard error "
              f"{_pct(sd_worst)}); best {best} ({_pct(sd_best)})"))


def _consistency(datasets: Sequence[FitData], gb: GreyBoxModel, x_joint: dict[str, float],
                 channels: tuple[str, ...], settings: FitSettings) -> Consistency:
    """A test that several logs are of one plant: the per-log fits, parameter by parameter.

    Each log is fitted alone (started at the joint optimum). For each
    parameter, with x_k its log-value in log k and s_k² its variance,
    ``Q_i = Σ_k (x_k − x̄)² / s_k²`` about the precision-weighted mean x̄ is χ²
    with K − 1 degrees of freedom when the logs share the parameter and its
    standard errors are right (Cochran's homogeneity test; for two logs Q_i is
    the squared difference over its combined variance). The test's p-value is
    the smallest p_i times the number of parameters (Bonferroni), so on logs
    of one plant the warning, at p < :data:`DISAGREE_ALPHA`, fires at most at
    that rate.

    Why per parameter and not the multivariate Q over the full covariances:
    that one also weighs the best-identified combinations (b_s + b_p to 5e-7
    relative on an EPAS sweep), where the method's own residual biases, a few
    1e-6 and different between a 120-s and a 60-s log, exceed the noise.
    Measured, it alarmed on 12 of 100 pairs of one plant at a stated 1 %.
    The per-parameter form rests only on each parameter's own standard error,
    whose coverage the coverage study measures (0.93-0.95 on every route).
    """
    # chi2.sf of scipy.stats is scipy.special's chdtrc; the special function spares the
    # fit scipy.stats' import (≈ 0.3 s of every ``sysid fit``)
    from scipy.special import chdtrc

    start = gb.with_specs(**{n: {"initial": math.exp(v)} for n, v in x_joint.items()})
    xs, ses, names = [], [], list(x_joint)
    # one local search from the joint optimum: on logs of one plant each log's optimum
    # lies beside it (the data's own guesses, screened as well before, ended there too:
    # a third of a joint fit's time); on logs of two plants a search from there finds
    # the log's own optimum or stays where the logs disagree, and the test fires either way
    alone = dataclasses.replace(settings, n_random=0, guesses="initial")
    for d in datasets:
        try:
            r = fit(d, model=start, channels=channels, options=alone)
        except FitError as exc:
            return Consistency(untested=f"{d.source} alone could not be fitted ({exc}); "
                                        "whether the logs are of one plant was not tested")
        C = r.log_covariance()
        if not np.all(np.isfinite(C)) or np.any(np.diag(C) <= 0.0):
            return Consistency(untested=f"{d.source} alone does not identify every parameter; "
                                        "whether the logs are of one plant was not tested")
        xs.append(np.log([r.values[n] for n in names]))
        ses.append(np.sqrt(np.diag(C)))
    X, S = np.array(xs), np.array(ses)  # (logs, parameters)
    P = 1.0 / S**2
    xbar = np.sum(P * X, axis=0) / np.sum(P, axis=0)
    Q = np.sum(P * (X - xbar) ** 2, axis=0)
    dof = len(xs) - 1
    p_each = chdtrc(dof, Q)
    pval = float(min(1.0, len(names) * float(p_each.min())))
    i = int(np.argmax(Q))
    n = names[i]
    # the pair of logs that differ most in that parameter, in combined standard errors
    z, a, b = max((((X[a, i] - X[b, i]) / math.hypot(S[a, i], S[b, i]), a, b)
                   for a in range(len(xs)) for b in range(a + 1, len(xs))),
                  key=lambda t: abs(t[0]))
    src = [Path(d.source).name for d in datasets]
    ratio = math.exp(X[a, i] - X[b, i]) - 1.0
    message = (f"the logs disagree: their separate fits differ by more than their standard "
               f"errors allow (most: {n} {100 * ratio:+.2g} % between {src[a]} and {src[b]}, "
               f"{abs(z):.1f} σ; p = {pval:.2g} over {len(names)} parameters): they may not be "
               "of one plant; compare them with --per-file")
    return Consistency(
        test="Cochran's Q per parameter, Bonferroni over the parameters",
        dof=dof, p_value=pval, alpha=DISAGREE_ALPHA,
        parameters={m: ParameterTest(float(q), float(pe))
                    for m, q, pe in zip(names, Q, p_each, strict=True)},
        largest=Disagreement(n, float(z), ratio, (src[a], src[b])),
        per_log={s: dict(zip(names, np.exp(x).tolist(), strict=True))
                 for s, x in zip(src, xs, strict=True)},
        per_log_log_stderr={s: dict(zip(names, se.tolist(), strict=True))
                            for s, se in zip(src, ses, strict=True)},
        message=message)


# -- the fit, in stages: prepare → search → statistics → quality → diagnose → result -----------
@dataclass(frozen=True, eq=False)
class _Prepared:
    """The fit's inputs resolved: the data, the model, the channels, the options, the problem."""

    datasets: tuple[FitData, ...]
    model: GreyBoxModel
    channels: tuple[str, ...]
    notes: tuple[str, ...]  # about the channels (the first warnings)
    settings: FitSettings  # min_points and the noise model resolved
    problem: _Problem


@dataclass(frozen=True, eq=False)
class _Multistart:
    """Where the local searches ended (best first), how many agreed, and their cost."""

    candidates: tuple[Candidate, ...]
    starts_tried: int
    agreeing: int
    nfev: int

    @property
    def best(self) -> Candidate:
        return self.candidates[0]


@dataclass(frozen=True, eq=False)
class _Statistics:
    """The covariance of the log-parameters at the optimum, and the values and stderrs."""

    cov: np.ndarray
    corr: np.ndarray
    singular: bool
    lags: tuple[int, ...]
    values: dict[str, float]
    stderr: dict[str, float | None]
    lack_of_fit: LackOfFit | None = None
    #: the largest factor the residuals' own covariance put on a standard error when the
    #: χ² test failed (None: the noise model's errors stand)
    inflation: float | None = None


@dataclass(frozen=True, eq=False)
class _Quality:
    """The fit quality at the optimum (unweighted, all logs together) and the transient."""

    preds: list[np.ndarray]
    bare: list[np.ndarray] | None  # the model without the transient terms
    rmse: dict[str, float]
    nrmse: dict[str, float]
    n_points: dict[str, int]
    band_hz: tuple[float, float]
    cost_per_file: tuple[float, ...]
    transient: TransientTerms | None


@dataclass(frozen=True, eq=False)
class _Diagnosis:
    """What the result says about itself: warnings, notes and the parameters they name."""

    warnings: tuple[str, ...]
    notes: tuple[str, ...]
    at_bound: tuple[str, ...]
    weak: tuple[str, ...]
    correlated: tuple[tuple[str, str], ...]
    consistency: Consistency | None
    identifiability: Identifiability | None
    characteristic_hz: dict[str, float]


def _prepare(data: Any, model: Any, channels: Sequence[str] | None,
             settings: FitSettings) -> _Prepared:
    """The data as FitData, the model, the channels and the fit grid's blocks."""
    datasets = _measured(data)
    gb = _resolve_model(model, datasets)
    if not gb.free_names:
        raise FitError(f"{type(gb).__name__}: every parameter is fixed; nothing to fit")
    chans, notes = _resolve_channels(channels, gb, datasets)
    band = settings.band
    if band is not None and not 0 <= band[0] < band[1]:
        raise FitError(f"band: expected 0 <= f0 < f1 Hz, got {band}")
    n_free = len(gb.free_names)
    min_points = max(6, n_free) if settings.min_points is None else int(settings.min_points)
    noise = settings.noise
    carried = all(d.noise is not None for d in datasets)
    if noise == "auto":
        # the estimator's noise model, except for the record's response ("sweep"), which
        # keeps the residual-based HAC covariance. Its noise model (the local polynomial
        # residuals with a logged rack torque regressed out as a second input, carried onto
        # the record's independent DFT lines) matches the true noise within 0.9-1.2 and
        # covers on 120-s sweeps, but on 60-s sweeps its b_s, b_p errors came out up to 2.2
        # times the HAC's and the z-scores' spread 0.67 over 20 seeds (bars too wide); on a
        # stepped sine read as a record it fails the χ² test by far. noise="known" asks.
        # Weighting "ml" takes it there too: its weights are that noise model's, and the
        # HAC of its whitened residuals came out too small (foreign rig, one stopped-sweep
        # plant, 40 noise draws: sd z 1.12-1.33 with the HAC, 1.00-1.14 with it)
        noise = "known" if carried and (settings.weighting == "ml" or all(
            d.noise.estimator != "sweep" for d in datasets)) else "hac"
    elif noise == "known" and not carried:
        raise FitError("noise='known': a log carries no noise model of its estimator "
                       "(FitData.noise); use noise='hac'")
    settings = dataclasses.replace(settings, min_points=min_points, noise=noise)
    blocks = _blocks(gb, datasets, chans, band, settings.weighting,
                     float(settings.min_coherence), min_points, settings.noise)
    problem = _Problem(gb, blocks, len(datasets), ml=settings.weighting == "ml",
                       noises=[d.noise for d in datasets] if carried else None)
    return _Prepared(tuple(datasets), gb, chans, tuple(notes), settings, problem)


def _multistart(prep: _Prepared) -> _Multistart:
    """The starts (physical guesses, the best of a random search) and the local searches."""
    problem, settings = prep.problem, prep.settings
    rng = np.random.default_rng(settings.seed)
    search = problem
    if problem.ml:
        # weighted by 1/σ, a misfit far from the optimum (a transient the screen leaves out)
        # outweighs everything; the summed NRMSE finds the basin, the likelihood then
        # refines it (a consistent start for the efficient estimator)
        search = _Problem(problem.model, _blocks(
            problem.model, list(prep.datasets), prep.channels, settings.band, None,
            float(settings.min_coherence), int(settings.min_points), settings.noise),
            problem.n_files)
    starts = _starts(search, list(prep.datasets), int(settings.n_random), rng,
                     from_data=settings.guesses == "data")
    finals, nfev = _search(search, starts, settings.max_nfev)
    if problem.ml and finals:
        refined = []
        for c in finals[:2]:
            x, cost, n = _stage(problem, c.log_values, settings.max_nfev, summed=False)
            nfev += n
            refined.append(Candidate(cost, x))
        finals = sorted(refined, key=lambda t: t.cost) + [
            Candidate(float(problem.costs(c.log_values[None])[0]), c.log_values)
            for c in finals[2:]]
    if not finals:
        raise FitError("fit: every local search failed (non-finite model response)")
    best = finals[0]
    tol = max(1e-3 * best.cost, 1e-6)
    agreeing = sum(1 for c in finals if c.cost <= best.cost + tol
                   and np.max(np.abs(c.log_values - best.log_values)) < 0.02)
    return _Multistart(tuple(finals), len(starts), int(agreeing), nfev)


def _statistics_at(prep: _Prepared, x: np.ndarray) -> _Statistics:
    """The sandwich covariance at ``x`` (:func:`_statistics`), the values and their stderrs."""
    problem = prep.problem
    cov, corr, singular, lags = _statistics(problem, x, prep.settings.noise)
    # the test needs a noise model the covariance trusts: with "hac" (no noise model, the
    # record's response by default, or asked for) there is none to test against
    lof = _lack_of_fit(problem, x) if prep.settings.noise == "known" else None
    inflation = None
    if lof is not None and not lof.passed and lof.dispersion > 1.0 and not singular:
        # model or estimator error: the residuals exceed the noise. The error bars take the
        # misfit in as the residuals show it, the HAC sandwich of the residuals themselves,
        # wherever that exceeds the noise model's (_envelope). Not the χ² dispersion: a
        # ratio in the noise's metric, it is set by the points the noise model trusts most;
        # on a noise-free closed-loop log (LPM noise ~1e-12 of the response, a misfit of
        # 1e-5 at the band's ends) it scaled the bars by 1e7, to 150-940 % for parameters
        # within 3e-4 of the truth
        seen, _, seen_singular, seen_lags = _statistics(problem, x, "hac")
        if seen_singular:  # no residual covariance to take: the misfit as extra noise
            cov = cov * lof.dispersion
        else:
            cov, inflation = _envelope(cov, seen)
            lags = seen_lags
            sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
            with np.errstate(divide="ignore", invalid="ignore"):
                corr = cov / np.outer(sd, sd)
    values = dict(zip(prep.model.names, problem.full(x)[0].tolist(), strict=True))
    stderr: dict[str, float | None] = {n: None for n in prep.model.names}
    for i, n in enumerate(problem.free):
        stderr[n] = float(values[n] * math.sqrt(cov[i, i])) if np.isfinite(cov[i, i]) \
            else math.inf
    return _Statistics(cov, corr, bool(singular), tuple(lags), values, stderr, lof, inflation)


def _quality(prep: _Prepared, x: np.ndarray) -> _Quality:
    """RMSE and NRMSE per channel, the band used, each log's cost and the transient's size."""
    problem, blocks = prep.problem, prep.problem.blocks
    preds = problem.predict(x[None, :])
    rmse, nrmse, npts = {}, {}, {}
    for ch in prep.channels:
        num = den = 0.0
        n = 0
        for b, Hm in zip(blocks, preds, strict=True):
            if b.channel == ch:
                num += float(np.sum(np.abs(Hm[0] - b.H) ** 2))
                den += float(np.sum(np.abs(b.H) ** 2))
                n += b.H.size
        rmse[ch], nrmse[ch], npts[ch] = math.sqrt(num / n), math.sqrt(num / den), n
    f_all = np.concatenate([b.freq_hz for b in blocks])
    bare = problem.predict(x[None, :], transient=False) if problem.transients else None
    per_file = np.zeros(len(prep.datasets))
    if problem.ml:  # the likelihood's own terms: each log's sum of squared whitened errors
        for b, e in zip(blocks, problem.errors(x[None, :]), strict=True):
            per_file[b.index] += float(np.sum(np.abs(e[0]) ** 2))
    else:
        for b, Hm in zip(blocks, preds, strict=True):
            per_file[b.index] += float(np.linalg.norm(b.w * (Hm[0] - b.H))) / b.norm
    return _Quality(preds, bare, rmse, nrmse, npts, (float(f_all.min()), float(f_all.max())),
                    tuple(per_file.tolist()),
                    _transient_summary(problem, preds, bare, prep.datasets))


def _at_floor(problem: _Problem, x: np.ndarray) -> np.ndarray:
    """Which free parameters ended on their lower bound (in log-parameters, within 1e-3)."""
    return x - problem.lb < 1e-3


def _bound_warnings(prep: _Prepared, x: np.ndarray) -> tuple[list[str], list[str]]:
    """The free parameters that ended on a bound, and a warning for each."""
    problem, gb = prep.problem, prep.model
    at_bound, warnings = [], []
    floor = _at_floor(problem, x)
    for i, n in enumerate(problem.free):
        if n in MAY_VANISH and floor[i]:
            warnings.append(f"{n} is at its floor {gb.spec(n).lower:g}: the data show no "
                            f"{gb.spec(n).meaning} (its lower bound stands for zero)")
        elif floor[i]:
            at_bound.append(n)
            warnings.append(f"{n} ended on its lower bound {gb.spec(n).lower:g}: the fit is "
                            "constrained there, the value is not an interior optimum")
        elif problem.ub[i] - x[i] < 1e-3:
            at_bound.append(n)
            warnings.append(f"{n} ended on its upper bound {gb.spec(n).upper:g}: the fit is "
                            "constrained there, the value is not an interior optimum")
    return at_bound, warnings


def _identifiability(free: tuple[str, ...], stats: _Statistics, weak: set[str]
                     ) -> tuple[list[str], list[str], list[tuple[str, str]],
                                Identifiability | None]:
    """Warnings and notes on weak and correlated parameters; adds the weak ones to ``weak``.

    Returns the warnings, the notes, the correlated pairs and the identified
    combinations (None when the Jacobian is singular).
    """
    warnings: list[str] = []
    notes: list[str] = []
    correlated: list[tuple[str, str]] = []
    if stats.singular:
        weak.update(free)
        warnings.append("the Jacobian is singular at the optimum: the parameters are not "
                        "identifiable from these channels")
        return warnings, notes, correlated, None
    values, cov, corr = stats.values, stats.cov, stats.corr
    for n in free:
        se = stats.stderr[n]
        if n in MAY_VANISH and se is not None and not math.isfinite(se):
            notes.append(f"{n} is consistent with zero: the data show no {n} (held at "
                         f"{values[n]:.3g} for the others' errors)")
            continue
        if se is not None and (not math.isfinite(se) or se / values[n] > _REL_STDERR_LIMIT):
            weak.add(n)
            warnings.append(f"{n} is weakly identifiable: relative standard error "
                            f"{se / values[n]:.0%}")
    for i, a in enumerate(free):
        for j in range(i + 1, len(free)):
            if abs(corr[i, j]) > _CORR_LIMIT:
                b_ = free[j]
                correlated.append((a, b_))
                text = _pair_text(a, b_, cov[np.ix_([i, j], [i, j])], corr[i, j])
                if a in weak or b_ in weak:
                    warnings.append(text + "; only that combination is usable")
                else:
                    notes.append(text)
    finite = np.isfinite(np.diag(cov))  # held parameters (MAY_VANISH) have no direction
    identifiability = _directions([n for n, f in zip(free, finite, strict=True) if f],
                                  cov[np.ix_(finite, finite)])
    if correlated:
        notes.append(identifiability.text)
    return warnings, notes, correlated, identifiability


def _band_warnings(prep: _Prepared, band_hz: tuple[float, float], values: dict[str, float],
                   weak: set[str]) -> tuple[dict[str, float], list[str]]:
    """Characteristic frequencies outside the fitted band: the parameters they set are weak."""
    gb, free = prep.model, prep.problem.free
    char = gb.characteristic_frequencies(values)
    sets = gb.characteristic_parameters()
    warnings = []
    for key, fk in char.items():
        if not band_hz[0] <= fk <= band_hz[1]:
            names = [n for n in sets.get(key, ()) if n in free]
            weak.update(names)
            warnings.append(f"{key.replace('_hz', '')} at {fk:.3g} Hz lies outside the fitted "
                            f"band {band_hz[0]:.3g}–{band_hz[1]:.3g} Hz: the parameters it "
                            f"sets ({', '.join(names) or 'none free'}) are weakly identifiable")
    return char, warnings


def _diagnose(prep: _Prepared, x: np.ndarray, stats: _Statistics, quality: _Quality
              ) -> _Diagnosis:
    """Warnings (what limits the result) and notes (what to know), in the result's order.

    Several logs: the consistency test (:func:`_consistency`); parameters on a bound;
    a singular Jacobian, weak and correlated parameters; characteristic frequencies
    outside the fitted band.
    """
    warnings = list(prep.notes)
    notes: list[str] = [quality.transient.text] if quality.transient else []
    consistency = None
    if len(prep.datasets) > 1 and not stats.singular:
        consistency = _consistency(
            prep.datasets, prep.model, dict(zip(prep.problem.free, x.tolist(), strict=True)),
            prep.channels, prep.settings)
        if consistency.untested:
            notes.append(consistency.untested)
        elif consistency.disagree:
            warnings.append(consistency.message)
    at_bound, bound_warnings = _bound_warnings(prep, x)
    warnings += bound_warnings
    weak: set[str] = set()
    ident_warnings, ident_notes, correlated, identifiability = _identifiability(
        prep.problem.free, stats, weak)
    warnings += ident_warnings
    notes += ident_notes
    char, band_warnings = _band_warnings(prep, quality.band_hz, stats.values, weak)
    warnings += band_warnings
    lof = stats.lack_of_fit
    if lof is not None:
        if lof.passed:
            notes.append(lof.text)
        else:
            warnings.append(_lack_of_fit_warning(lof, stats.inflation, quality.nrmse))
    return _Diagnosis(tuple(warnings), tuple(notes), tuple(at_bound),
                      tuple(n for n in prep.problem.free if n in weak), tuple(correlated),
                      consistency, identifiability, char)


#: A failed χ² test reads as a nearly noise-free log's when the residuals are this many
#: times the noise floor in amplitude and the misfit is below :data:`_SMALL_NRMSE`.
_NOISE_FREE_RATIO = 100.0
#: A misfit this small (NRMSE, a tenth of a per cent) is an approximation error's size.
_SMALL_NRMSE = 1e-3


def _lack_of_fit_warning(lof: LackOfFit, inflation: float | None,
                         nrmse: dict[str, float]) -> str:
    """What a failed χ² test means for the user: how far above the noise, and the bars.

    Examples
    --------
    >>> t = LackOfFit(statistic=4e12, expected=1000.0, std=50.0, points=500)
    >>> w = _lack_of_fit_warning(t, 12.0, {"G33": 8e-6})
    >>> "misfit NRMSE up to 8e-06, 6.32e+04 times the noise floor in amplitude" in w
    True
    >>> "nearly noise-free" in w, "(HAC) where larger than the noise model's, up to 12x" in w
    (True, True)
    >>> "nearly noise-free" in _lack_of_fit_warning(t, 12.0, {"G33": 0.05})
    False
    """
    ratio = math.sqrt(max(lof.dispersion, 1.0))
    worst = max((v for v in nrmse.values() if math.isfinite(v)), default=math.nan)
    if ratio > _NOISE_FREE_RATIO and worst < _SMALL_NRMSE:
        what = ("the log is nearly noise-free and the misfit small: the test sees an "
                "approximation error of that size in the model or the estimator")
    else:
        what = "model error, a nonlinearity or the estimator's approximation error"
    bars = (f"the standard errors are the residuals' own (HAC) where larger than the noise "
            f"model's, up to {inflation:.3g}x" if inflation is not None
            else f"the standard errors are scaled by {ratio:.3g}")
    return (f"{lof.text}: lack of fit beyond the noise floor (misfit NRMSE up to {worst:.2g}, "
            f"{ratio:.3g} times the noise floor in amplitude): {what}; {bars}; check the "
            "model in the time domain (sysid validate)")


def _result(prep: _Prepared, search: _Multistart, stats: _Statistics, quality: _Quality,
            diagnosis: _Diagnosis) -> FitResult:
    """The :class:`FitResult` of the staged fit."""
    gb, problem, settings = prep.model, prep.problem, prep.settings
    datasets = prep.datasets
    samp = problem.blocks[0].model.sampling
    shown = (_without_transient(datasets, problem, quality.preds, quality.bare)
             if quality.transient else datasets)
    diagnostics = FitDiagnostics(
        singular=stats.singular, noise_model=settings.noise, hac_lags=stats.lags,
        cost_per_file=dict(zip((d.source for d in datasets), quality.cost_per_file,
                               strict=True)),
        notes=diagnosis.notes, candidates=search.candidates,
        agreement=(f"{search.agreeing} of {search.starts_tried} local searches reached the "
                   "best cost (within 0.1 %, parameters within 2 %)"),
        consistency=diagnosis.consistency, transient=quality.transient,
        identifiability=diagnosis.identifiability, lack_of_fit=stats.lack_of_fit)
    return FitResult(
        values=stats.values, stderr=stats.stderr, free=problem.free, correlation=stats.corr,
        rmse=quality.rmse, nrmse=quality.nrmse, cost=float(search.best.cost),
        band_hz=quality.band_hz, channels=prep.channels,
        units={s.name: s.unit for s in gb.parameters},
        meanings={s.name: s.meaning for s in gb.parameters},
        n_points=quality.n_points, starts_tried=search.starts_tried,
        starts_agreeing=search.agreeing, warnings=diagnosis.warnings,
        at_bound=diagnosis.at_bound, weakly_identifiable=diagnosis.weak,
        correlated=diagnosis.correlated, method=settings.method or datasets[0].method,
        sampling=None if samp is None else samp.describe(),
        files=tuple(d.source for d in datasets), model=problem.blocks[0].model,
        data=tuple(d.subset(prep.channels) for d in shown), weighting=settings.weighting,
        nfev=search.nfev, system=settings.system or datasets[0].info.get("system"),
        characteristic_hz=diagnosis.characteristic_hz, diagnostics=diagnostics)


def fit(
    data: Any,
    model: GreyBoxModel | SteeringParameters | None = None,
    channels: Sequence[str] | None = DEFAULT_CHANNELS,
    *,
    options: FitSettings | None = None,
    **kwargs: Any,
) -> FitResult:
    """Fit a grey-box model to measured FRFs by minimizing the summed NRMSE (section II-B).

    The cost is the paper's (section II-B, the parameters "estimated by minimizing
    the sum of normalized RMSE in G23, G33 and G43 between the measured and the
    model FRF" of eq. (2)): J(θ) = Σ_c ‖w·(H_c(θ) − H_c,meas)‖₂ / ‖w·H_c,meas‖₂
    over the channels c, complex (phase counts), w the weighting (1: the NRMSE of
    ``docs/architecture.md``); several logs: the mean over the logs of each log's J.
    It is minimized in log-parameters within the specs' bounds from several starts.

    ``weighting="ml"``: the cost weighted by the inverse of the estimator's noise
    covariance (``FitData.noise``), J(θ) = Σ_p e_pᴴ C_p⁻¹ e_p with e_p the errors of a
    log's channels at frequency point p and C_p their covariance there (across the
    channels: the indirect route's G = T/(C_r − C_y T) mixes them), each point's
    errors whitened jointly, L_p⁻¹ e_p with C_p = L_p L_pᴴ (Cholesky; a correlation
    across the channels whose least eigenvalue lies below 1 % of its largest is floored
    there, as two channels correlated by 0.98); the record's transient terms are solved
    in the same metric. It is the maximum-likelihood cost of
    independent points, the efficient estimator when the points are independent; the
    estimates of neighbouring points are correlated too (a local polynomial estimate's
    windows share DFT lines), which the cost leaves out and the covariance
    (``noise="known"``, the sandwich over the lines) takes in: with a right noise model
    it is the inverse Fisher information, 2 Re Σ_p J_pᴴ C_p⁻¹ J_p, inverted, but for
    that correlation. The χ² lack-of-fit statistic is then the cost itself (summed over
    the logs) where no correlation is floored. A noise model estimated with few degrees
    of freedom at a point (below 40: a periodic estimate over 7 periods has 6) weighs
    that point by its neighbours' pooled with it (up to 120 dof), not by its own noise
    sample; the standard errors stay the sandwich with the noise model itself.

    Parameters
    ----------
    data : Recording, FitData, frf.FRF, mapping or list of them
        Measured FRFs: :class:`~sysid.identification.data.FitData` (e.g. from
        :func:`sysid.estimate`), a :class:`~sysid.recording.Recording` (estimated
        by :func:`sysid.estimate` with its defaults), an ``frf.FRF`` with steering
        signal names, ``{channel: (freq_hz, response)}``, or a list (several logs
        of one system, fitted together).
    model : GreyBoxModel or SteeringParameters, optional
        The model; ``SteeringParameters`` (with the known i_mot) means
        :class:`SteeringGreyBox` started there. Its specs are never changed.
        Default: :func:`steering_model` of the data (the logs' system and i_mot).
    channels : sequence of str
        Channels in the cost (default G23, G33, G43; a user model's own channels
        are used when it has none of these).
    options : FitSettings, optional
        How to fit (:class:`~sysid.identification.options.FitSettings`: band,
        weighting, min_coherence, min_points, n_random, seed, max_nfev, system,
        method, noise); default ``FitSettings()``.
    **kwargs
        Any field of :class:`~sysid.identification.options.FitSettings`, laid over
        ``options`` (``dataclasses.replace``): ``fit(d, band=(0.5, 15))`` is
        ``fit(d, options=FitSettings(band=(0.5, 15)))``.

    Returns
    -------
    FitResult
        With :attr:`~FitResult.diagnostics` (the singular flag, the multistart's
        candidates, the consistency test of several logs, …). For closed-loop logs
        the indirect fit; ``sysid fit``
        (:func:`sysid.identification.pipeline.fit_logs`) also reports the direct
        closed-loop fit beside it.

    Raises
    ------
    FitError
        Too few frequency points in the band, coherence below the threshold
        everywhere, channels not measured, nothing finite to fit, a band that is
        not 0 <= f0 < f1.
    ParameterError
        A bad option (an unknown weighting or noise model, …; see
        :class:`~sysid.identification.options.FitSettings`), a keyword that is not a
        field of FitSettings (it is named), ``options`` not a FitSettings.

    References
    ----------
    Paper section II-B (summed NRMSE of G23, G33, G43); eq. (1)–(2).

    Examples
    --------
    >>> import numpy as np
    >>> from sysid.identification import FitSettings, MassDamper, fit
    >>> md = MassDamper.create(m=1.0, b=1.0)
    >>> f = np.logspace(-1, 1, 40)
    >>> H = md.frequency_response({"m": 2.5, "b": 4.0}, f, ("x",))[0]
    >>> r = fit({"x": (f, H)}, model=md)
    >>> round(r.values["m"], 6), round(r.values["b"], 6)
    (2.5, 4.0)
    >>> quick = fit({"x": (f, H)}, model=md, options=FitSettings(n_random=0))
    >>> quick.starts_tried, quick.diagnostics.singular  # MassDamper's two guesses
    (2, False)
    """
    settings = with_overrides(options, FitSettings, kwargs, "fit")
    with one_blas_thread():  # small, many products; the same fit on any thread count
        prep = _prepare(data, model, channels, settings)
        search = _multistart(prep)
        x = search.best.log_values
        stats = _statistics_at(prep, x)
        quality = _quality(prep, x)
        return _result(prep, search, stats, quality, _diagnose(prep, x, stats, quality))
