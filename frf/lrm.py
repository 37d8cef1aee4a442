"""The Local Rational Method: an FRF of one record, exact for a lightly damped mode.

One DFT of the whole record, as in :mod:`frf.lpm`: Y(k) = G(Ω_k) U(k) + T(Ω_k) + V(k),
T the transient (smooth in k: the response to the record's start and end states) and
V the output noise. At each line k the FRF and the transient are taken as *rational*
functions of the line offset r over the 2n + 1 lines k − n … k + n, with one
denominator,

    Y(k + r) = N_k(r)/D_k(r) · U(k + r) + M_k(r)/D_k(r) + V(k + r),   D_k(0) = 1,

N_k, D_k, M_k polynomials in ρ = r/n of degrees (nb, na, nm): the FRF and the
transient over one common denominator (McKelvey & Guérin, "Non-parametric frequency
response estimation using a local rational model", 16th IFAC Symposium on System
Identification, Brussels, 2012; Geerardyn, Lumori, Lataire, "FRF smoothing to improve
initial estimates for transfer function identification", IEEE Trans. Instrum. Meas.,
2015). Ĝ(k) = N_k(0), T̂(k) = M_k(0). A polynomial needs a window narrow against a
mode's 3-dB bandwidth B (the LPM's error is of order (B_LPM/B)^(R+2)); a rational
model of one mode is exact in the window for na ≥ 2: where a sweep is short at a
resonance, it keeps the resolution the LPM loses.

**Linearized least squares.** Multiplying out, D·Y = N·U + M + D·V, linear in the
coefficients: Y(k + r) = N(r) U(k + r) + M(r) − Σ_{s=1..na} d_s ρ^s Y(k + r) + e(r)
(Levy's linearization, as McKelvey & Guérin solve it). No Sanathanan–Koerner
iteration: the regressors −ρ^s Y hold the noise, so the estimate has a bias of order
σ_V²/|Y|² (the bias of the linearized least squares: Pintelon & Schoukens, *System
Identification: A Frequency Domain Approach*, 2nd ed., 2012, and their analysis of
the LRM's bias). Measured over 100 seeds on a ζ = 0.05 resonance at 11 Hz, a 40-s
random-input record, default orders: the bias stays below the random error of one
estimate, at most 0.34 σ_G at an SNR (output RMS over noise RMS) of 36 dB, 0.78 σ_G at
25 dB, 0.91 σ_G at 16 dB, where the variance estimate is 10 % above the Monte Carlo
variance (2 % at 36 dB and above). A bias-compensated least squares (the noise's part
of the reduced normal equations, σ_i² Σ_r ρ^(s+t) P_rr and σ_i² Σ_r ρ^s P_rr, taken out
with the first pass's Σ̂_V) was measured and not kept: on that record the compensated
Gram kept a margin of positive definiteness in only 6–10 % of the windows (the
denominator's projected columns are mostly noise there) and the largest bias moved
from 0.78 to 0.72 σ_G at 25 dB.

**The denominator.** ``denominator="common"`` (the default): one D_k for all outputs
of the input. With one input, every output of an LTI system shares the system's
poles (its characteristic polynomial), and so does the transient (the DFT of a
finite record of a discrete system is Y = (B U + I)/A, one A); a common D pools the
information on the poles across outputs and costs na coefficients per window
instead of na per output.
``denominator="output"``: one D per output, for outputs that are not of one system
(a filtered copy, a logged signal of another loop).

**The solution.** Frisch–Waugh–Lovell per window: the columns [U ρ^s, ρ^s] are the
same for every output; their projector P (from the eigenvectors of the column-scaled
2n+1 × p_A matrix's Gram, as in :mod:`frf.lpm`) takes them out of the denominator's
columns Z_i = −ρ^s Y_i, the na coefficients solve (Σ_i Z̃_iᴴ Z̃_i) d = Σ_i Z̃_iᴴ Y_i
over the outputs sharing D, and N, M follow from D·Y_i. To first order in the noise
the equation error at the true coefficients is D·V, so θ̂ − θ = X⁺ (D·V):
Ĝ_i(k) = Σ_j Σ_r a_ij(r) V_j(k + r) with the *influence*
a_ij(r) = [X⁺]_{n0,i; j,r} D̂(r) (kept in :class:`LocalRational`); a common
denominator makes Ĝ_i depend on every output's noise through d̂.

**The noise.** Σ̂_V always comes from the regressions with a denominator per output
(each output's residual then holds only its own noise; with one shared D̂, D̂'s error
times the other outputs' signal swamps the residual of an output whose SNR is far
above theirs: on the EPAS's stopped sweep, θp's Σ̂_V came out 10 times its true value,
up to 30 at some lines). Its residual e_i(r) ≈ [(I − K_i) P (D̂_i·V_i)](r), P the projector
off the columns of A, K_i = Z̃_i G_i⁻¹ Z̃_iᴴ the part the denominator's columns take; for
noise of covariance Σ_V white across the window, E Σ_r e_i conj(e_j) = Σ_V[i, j] t_ij with
t_ij = tr[(I − K_i) P Δ_ij P (I − K_j)ᴴ], Δ_ij = D̂_i conj(D̂_j) (exact for fixed
regressors; t_ij < √(t_ii t_jj) where the outputs' D̂ differ: that normalization took a
correlation of 0.6 to 0.5). Σ̂_V[i, j] = S_ij / t_ij, S_ij = Σ_r e_i conj(e_j), each
pooled over the ``noise_windows`` disjoint windows k + j(2n + 1) (as in
:mod:`frf.lpm`): the D-weighting of the linearization is undone by t, with D̂ for D.
Degrees of freedom per output q = 2n + 1 − (nb + 1) − na − (nm + 1) (more where a
window does not determine a direction of D — an output that is a smooth multiple of U,
a noise-free record in a window narrow against its modes — which the minimum-norm
solution leaves at zero: N(0) = G·D(0) does not depend on it; ``dof`` of the FRF: their
mean, pooled). That count overstates how well Σ̂_V is known: with |D̂| varying across
the window its Satterthwaite degrees of freedom (tr M)²/tr(M²), M the weighted residual
projector above, are 0.8–1.0 q (computed per window), and the spread of Σ̂_V over 100
seeds is 1.2–1.6 times that of a χ² with q degrees of freedom (the denominator fits some
of the noise, below; the LPM's on the same smooth plant: 1.0), an effective 0.6–0.8 q.

**The shared denominator's weighting.** With ``denominator="common"`` the outputs enter
the shared fit divided by their noise levels √Σ̂_V[i, i] (floored at
:data:`MIN_NOISE_LEVEL` of the output's RMS across the window): the least squares then
weighs each output's equation by its noise, as the maximum-likelihood cost would, rather
than letting the output of largest noise (M_tb's 2.5e-2 N·m beside θp's 1e-4 rad) fix
D̂. Ĝ, T̂ and the influence are scaled back to the outputs' units.

**Ĝ's covariance.** Cov(Ĝ_i, Ĝ_j) = Σ_{a,b} Σ_r a_ia(r) Σ̂_V[a, b] conj(a_jb(r)): across
outputs, with the denominator's own first-order noise. With D held at D̂ the influence
a_k(r) = [A⁺]₀(r) D̂_k(r) is the same for every output sharing D̂
(:attr:`LocalRational.held_influence`), the form of a noise model whose estimates of all
outputs are one linear combination of the window's lines; measured (the foreign rig's
EPAS, a 60-s log sweep stopped at 93 %, sensor noise with ωp and M_tb correlated by
0.6, 100 seeds, points 25 lines apart): the Monte Carlo variance of Ĝ over the held
influence's with the true Σ_V 1.01–1.03 on average (the denominator's noise adds 1–3 %),
with Σ̂_V 0.96–1.00 (Σ̂_V 3–6 % above the true noise), the predicted correlation of ωp
and M_tb 0.60 against the Monte Carlo 0.61; the cross-covariances differ from the Monte
Carlo ones by 0.04–0.11 of √(C_ii C_jj) pooled over the band (its standard error 0.02),
the same with the full influence: a bias of Σ̂_V's cross terms, not of the held
denominator. The first-order theory takes the regressors
as fixed; the denominator's columns −ρ^s Y hold the noise, and where G is nearly
polynomial across the window they are mostly noise and fit some of it: measured (ζ =
0.05 at 11 Hz, 40-s random-input record, 30 seeds), Σ̂_V is 3–7 % below the true noise
at an SNR of 45 dB (1–3 % with na = 1; the LPM's, na = 0, within 1 %) and within 5 % at
16 dB; the variance of Ĝ, the estimate's own, agrees with its Monte Carlo variance
within 2 % at 45 dB and is up to 10 % above it at 16 dB (above under the bias section).

**The band's edges.** A direction of the shared denominator is fitted only where its
projected signal (the columns −ρ^s Y off A's span, the outputs in units of their noise)
holds at least :data:`MIN_DENOMINATOR_SNR` times the noise's energy; elsewhere the
minimum-norm d̂ leaves it at zero (N/D there is the local polynomial model). Where a
sweep passes a line near the record's start or end, U(k + r) is nearly smooth in r, the
input's columns nearly those of the transient (the variance inflation rises towards its
limit), and little of ρ^s Y is left off A's span: there the Gram of the projected
columns, in noise units, is the noise's own (its eigenvalues 0.9–1.6 where the noise
alone gives about 1). d̂ is then a ratio of the noise's quadratic forms, whose mean is
not zero and does not depend on the noise level (the regressors' noise correlates with
the equation's), so that Ĝ = α·(D̂ Y) gets a bias that does not fall with the noise: in
standard errors it grows as the noise falls. Measured (the foreign rig's EPAS, a 120-s log
sweep 0.1–20 Hz stopped at 14 Hz, one plant, 60 noise seeds): with every direction the
condition number allows fitted, the mean of Ĝ − G grew over the top 0.85 Hz of the
resolved band (inflation 1.1–2.0) to 0.7 σ_G on θp, 0.35 on ωp and 1.6 on M_tb in its
top 0.35 Hz at the rig's noise, 1.2, 0.6 and 2.8 at half of it (5–23 Monte Carlo
standard errors), and nothing below; with this rule, within 0.1 σ_G (about one
standard error) on every line at both levels, the variance of Ĝ within 5 % of its Monte
Carlo one, and the same to
0.01 σ_G with the limit at 3 or 30 (the directions are either far above the noise or at
it). On that plant the modes are wide against the 0.22-Hz window: 70–80 % of the windows
fit no direction of D (55 % at a tenth of the noise). A denominator per output
(``denominator="output"``, and a single output) is fitted as before.

Hand-written because neither scipy nor python-control has a local rational (or any
local-model) FRF estimator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from frf.errors import FRFError, ShapeError
from frf.frequency_response import FRF
from frf.local import RecordDFT, pooled_sum, record_windows
from frf.lpm import (
    DEFAULT_HALF_WIDTH,
    DEFAULT_NOISE_WINDOWS,
    MAX_CONDITION,
    MAX_VARIANCE_INFLATION,
    MIN_LINE_OVER_HALF_WIDTH,
)

__all__ = ["DEFAULT_ORDERS", "DENOMINATORS", "LocalRational", "local_rational"]

#: Degrees (nb, na, nm) of the numerator, the denominator and the transient's numerator.
DEFAULT_ORDERS = (2, 2, 2)
#: One denominator for all outputs of the input, or one per output (the module notes).
DENOMINATORS = ("common", "output")
#: The least noise level a shared denominator's fit weights an output by, relative to the
#: output's RMS across the window (120 dB: below it, an output is taken as noise-free).
MIN_NOISE_LEVEL = 1e-6
#: The least projected signal energy, in units of the noise's, of a direction of a shared
#: denominator that the fit estimates (the module notes, "The band's edges").
MIN_DENOMINATOR_SNR = 10.0


@dataclass(frozen=True, eq=False)
class LocalRational:
    """A local-rational estimate: the FRF and the terms of its first-order noise model.

    Attributes
    ----------
    frf : FRF
        Outputs per input at the estimated lines, with ``response_variance``,
        ``output_covariance`` (Cov(Ĝ_i, Ĝ_j) per line), ``dof`` and a local coherence
        (the share of the D-weighted, transient-free window that N·U explains);
        estimator "lrm".
    lines : ndarray of int, shape (n_freq,)
        DFT line of each frequency (f = line · fs / n_fft).
    transient : ndarray, shape (n_out, n_freq)
        T̂(k) = M_k(0), the transient's DFT at each line.
    influence : ndarray, shape (n_out, n_freq, n_out, 2n + 1)
        a_ij(r): Ĝ_i(k) − G_i(k) ≈ Σ_j Σ_r a_ij(r) V_j(k + r), r = −n … n (zero for
        j ≠ i with a denominator per output).
    noise_covariance : ndarray, shape (n_out, n_out, n_freq)
        Σ̂_V at each line: the covariance of the output noise's DFT (pooled).
    denominator : ndarray, shape (n_out, n_freq, 2n + 1)
        D̂_k(r) over each window (the same row for every output with a common one).
    held_influence : ndarray, shape (n_freq, 2n + 1), or None
        a_k(r) = [A⁺]₀(r) D̂_k(r): the influence with the denominator held at its
        estimate, Ĝ_i(k) − G_i(k) ≈ Σ_r a_k(r) V_i(k + r), the same for every output
        that shares D̂ (the module notes, "The noise model"); None with a denominator
        per output and more than one output (each output has its own).
    """

    frf: FRF
    lines: np.ndarray
    transient: np.ndarray
    influence: np.ndarray
    noise_covariance: np.ndarray
    denominator: np.ndarray
    held_influence: np.ndarray | None = None

    @property
    def half_width(self) -> int:
        """n: the window is 2n + 1 lines."""
        return (self.influence.shape[-1] - 1) // 2

    def summary(self) -> dict[str, Any]:
        """JSON-safe: the FRF's summary, the window, and how far D̂ strays from 1.

        Examples
        --------
        >>> import json, numpy as np
        >>> u = np.random.default_rng(0).standard_normal(2000)
        >>> s = local_rational(u, 2.0 * u, 100.0, band=(5.0, 20.0)).summary()
        >>> s["half_width"], s["estimator"], len(json.dumps(s)) > 0
        (12, 'lrm', True)
        """
        D = np.abs(self.denominator)
        return {**self.frf.summary(), "estimator": "lrm", "half_width": self.half_width,
                "lines": int(self.lines.size),
                "denominator_abs_range": [float(D.min()), float(D.max())]}


@dataclass(frozen=True, eq=False)
class _Basis:
    """Per window, the columns shared by every output: A = [U ρ^s (s ≤ nb), ρ^s (s ≤ nm)]."""

    Q: np.ndarray  # (n_c, w, p_A): an orthonormal basis of A's columns
    pinv: np.ndarray  # (n_c, p_A, w): A⁺
    good: np.ndarray  # (n_c,) A well conditioned
    inflation: np.ndarray  # (n_c,) ‖A⁺ row 0‖² over [(A_Uᴴ A_U)⁻¹]₀₀: the transient's cost


def _basis(Uw: np.ndarray, rho: np.ndarray, nb: int, nm: int) -> _Basis:
    """The column-scaled A of every window at once: its span and pseudo-inverse.

    ``Uw`` (n_c, w), or (n_in, n_c, w) with further inputs (each its own numerator, after
    the first's columns); the transient's columns come last.
    """
    Pb = rho[:, None] ** np.arange(nb + 1)
    Pm = rho[:, None] ** np.arange(nm + 1)
    Uw = np.atleast_3d(Uw.T).T  # (n_in, n_c, w)
    _, n_c, w = Uw.shape
    A = np.concatenate([*(Ui[:, :, None] * Pb[None] for Ui in Uw),
                        np.broadcast_to(Pm.astype(complex), (n_c, w, nm + 1))], axis=2)
    scale = np.maximum(np.sqrt(np.mean(np.abs(A) ** 2, axis=1)), 1e-300)  # (n_c, p_A)
    As = A / scale[:, None, :]
    # the Gram's eigenvectors (as frf.lpm): an SVD of every window cost 3x as much
    lam, V = np.linalg.eigh(np.conj(As).transpose(0, 2, 1) @ As)
    kept = lam > lam[:, -1:] / MAX_CONDITION**2
    good = kept.all(axis=1)
    root = np.where(kept, 1.0 / np.sqrt(np.maximum(lam, 1e-300)), 0.0)
    Vr = V * root[:, None, :]
    Qs = As @ Vr  # orthonormal columns spanning A's
    pinv = (Vr @ np.conj(Qs).transpose(0, 2, 1)) / scale[:, :, None]  # V Λ^-½ Qᴴ, unscaled
    # Ĝ's variance gain were the transient known to be zero: [(A_Uᴴ A_U)⁻¹]₀₀ (as frf.lpm)
    Au = A[:, :, :nb + 1] / scale[:, None, :nb + 1]
    e0 = np.zeros((n_c, nb + 1, 1), dtype=complex)
    e0[:, 0] = 1.0
    with np.errstate(all="ignore"):
        try:
            alone = np.real(np.linalg.solve(np.conj(Au).transpose(0, 2, 1) @ Au, e0)[:, 0, 0])
        except np.linalg.LinAlgError:  # a singular window: no estimate there anyway
            alone = np.full(n_c, np.nan)
        inflation = np.sum(np.abs(pinv[:, 0, :]) ** 2, axis=1) / (alone / scale[:, 0] ** 2)
    return _Basis(Qs, pinv, good, np.where(good, inflation, np.inf))


def _project(Q: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(I − Q Qᴴ) X per window: Q (n_c, w, p), X (..., n_c, w, m)."""
    return X - Q @ (np.conj(Q).transpose(0, 2, 1) @ X)


@dataclass(frozen=True, eq=False)
class _RationalFit:
    g0: np.ndarray  # (g, n_c): Ĝ = N(0)
    t0: np.ndarray  # (g, n_c): T̂ = M(0)
    D: np.ndarray  # (n_c, w): D̂(r)
    resid: np.ndarray  # (g, n_c, w): e = P_⊥ (D̂·Y)
    explained: np.ndarray  # (g, n_c, w): D̂·Y − M̂, the window less its transient
    influence: np.ndarray  # (g, n_c, g, w): a_ij(r)
    held: np.ndarray  # (n_c, w): a(r) = [A⁺]₀(r) D̂(r), the influence with D held at D̂
    t: np.ndarray  # (g, n_c): E‖e_i‖² / σ²
    q: np.ndarray  # (g, n_c): residual degrees of freedom of each output
    good: np.ndarray  # (n_c,)
    inflation: np.ndarray  # (n_c,)
    # (k, k, n_c): E Σ_r e_i conj(e_j) / Σ_V[i, j] with a denominator per output, or None
    t_cross: np.ndarray | None = None
    # (Z̃ (g, n_c, w, na), G⁻¹ (n_c, na, na)): the denominator's projected columns, or None
    parts: tuple | None = None


def _rational_fit(B: _Basis, Yw: np.ndarray, n: int, orders: tuple[int, int, int],
                  noise_units: bool = False) -> _RationalFit:
    """The linearized local rational regressions of every window, D shared by the g outputs.

    ``B`` the windows' shared columns (:func:`_basis`), ``Yw`` (g, n_c, w) the outputs'
    DFT over each window; ``noise_units``: the outputs are divided by their noise levels
    (unit noise variance per line), and a direction of D needs a projected signal above
    :data:`MIN_DENOMINATOR_SNR` times the noise's to be fitted.
    """
    nb, na, nm = orders
    g, n_c, w = Yw.shape
    rho = np.arange(-n, n + 1) / n
    p_A = B.Q.shape[2]
    m0 = p_A - (nm + 1)  # the transient's first column
    alpha = B.pinv[:, 0, :]  # (n_c, w): Ĝ = α·(D̂ Y)
    lev = 1.0 - np.sum(np.abs(B.Q) ** 2, axis=2)  # (n_c, w): diag(P)
    good = B.good.copy()
    if na:
        powers = rho[:, None] ** np.arange(1, na + 1)
        Z = -Yw[..., None] * powers[None, None]  # (g, n_c, w, na)
        if noise_units:  # each column's noise norm: E‖P ρ^s V‖² = g Σ_r ρ^2s P_rr
            zs = np.sqrt(g * (lev @ powers**2))
        else:
            zs = np.sqrt(np.mean(np.abs(Z) ** 2, axis=(0, 2)))  # (n_c, na)
        zs = np.maximum(zs, 1e-300)
        Z = Z / zs[None, :, None, :]
        Zt = _project(B.Q, Z)
        ZtH = np.conj(Zt).swapaxes(-1, -2)  # (g, n_c, na, w)
        K = ZtH @ Zt  # (g, n_c, na, na)
        lam, V = np.linalg.eigh(K.sum(axis=0))
        # a direction of D that the columns of A already explain (an output that is a
        # smooth multiple of U) is not identified, and N(0) = G·D(0) does not depend on it:
        # the minimum-norm d leaves it at zero (Z's columns are scaled to g·w in the Gram)
        if noise_units:
            # ... nor is one whose projected signal is not well above the noise (the Gram's
            # noise part is about the identity in these units): fitted, D̂ would follow the
            # noise there, a bias of Ĝ that does not fall with the noise (the module notes)
            kept = (lam > lam[:, -1:] / MAX_CONDITION**2) & (lam > MIN_DENOMINATOR_SNR)
        else:
            kept = lam > g * w / MAX_CONDITION**2
        Ginv = (V * np.where(kept, 1.0 / np.maximum(lam, 1e-300), 0.0)[:, None, :]) \
            @ np.conj(V).transpose(0, 2, 1)
        dsc = (Ginv @ (ZtH @ Yw[..., None]).sum(axis=0))[..., 0]  # (n_c, na)
        DY = Yw - (Z @ dsc[None, :, :, None])[..., 0]
        D = 1.0 + (dsc / zs) @ (rho[:, None] ** np.arange(1, na + 1)).T  # (n_c, w)
        c = (alpha[None, :, None, :] @ Z) @ Ginv  # (g, n_c, 1, na): (α Z_i) G⁻¹
        L = -np.einsum("gcs,hcsr->gchr", c[:, :, 0], ZtH)  # (g, n_c, g, w)
        W = np.abs(D) ** 2
        C_diag = np.real(np.einsum("gcrs,cst,gcrt->gcr", Zt, Ginv, np.conj(Zt),
                                   optimize=True))  # (g, n_c, w)
        H = ((ZtH * W[None, :, None, :]) @ Zt).sum(axis=0)
        GHG = Ginv @ H @ Ginv
        t = np.sum(W * (lev - 2.0 * C_diag), axis=2) \
            + np.real(np.einsum("cst,gcts->gc", GHG, K))
        q = w - p_A - np.real(np.einsum("cst,gcts->gc", Ginv, K))
    else:
        DY, D = Yw, np.ones((n_c, w))
        L = np.zeros((g, n_c, g, w), dtype=complex)
        t = np.broadcast_to(lev.sum(axis=1), (g, n_c)).copy()
        q = np.full((g, n_c), float(w - p_A))
    idx = np.arange(g)
    L[idx, :, idx, :] += alpha[None]
    theta = (B.pinv[None] @ DY[..., None])[..., 0]  # (g, n_c, p_A)
    resid = _project(B.Q, DY[..., None])[..., 0]
    explained = DY - np.einsum("gcs,rs->gcr", theta[..., m0:],
                               rho[:, None] ** np.arange(nm + 1))
    return _RationalFit(theta[..., 0], theta[..., m0], D, resid, explained,
                        L * D[None, :, None, :], alpha * D, t, q, good, B.inflation,
                        parts=(Zt, Ginv) if na else None)


def _checked(orders: Any, half_width: Any, denominator: Any, noise_windows: Any
             ) -> tuple[tuple[int, int, int], int, int]:
    """The orders, n and the pooled windows, or the typed error naming what is wrong."""
    try:
        nb, na, nm = (int(o) for o in orders)
    except (TypeError, ValueError):
        raise ShapeError(f"local rational: orders: expected three integers (nb, na, nm), "
                         f"got {orders!r}") from None
    n = int(half_width)
    if min(nb, na, nm) < 0 or n < 1:
        raise ShapeError(f"local rational: expected orders >= 0 and half_width >= 1, got "
                         f"orders {(nb, na, nm)}, half_width {n}")
    q = 2 * n + 1 - (nb + 1) - na - (nm + 1)
    if q < 1:
        raise ShapeError(f"local rational: 2n + 1 = {2 * n + 1} lines cannot carry the "
                         f"{(nb + 1) + na + (nm + 1)} coefficients of orders {(nb, na, nm)} "
                         f"(q = {q}); widen half_width to at least "
                         f"{((nb + 1) + na + (nm + 1)) // 2}")
    if denominator not in DENOMINATORS:
        raise FRFError(f"local rational: denominator: expected one of {DENOMINATORS}, got "
                       f"{denominator!r}")
    windows = int(noise_windows)
    if windows < 1:
        raise ShapeError(f"local rational: noise_windows: expected >= 1, got {noise_windows!r}")
    return (nb, na, nm), n, windows


def _fit_outputs(Uw: np.ndarray, Yw: np.ndarray, n: int, orders: tuple[int, int, int],
                 denominator: str, noise_units: bool = False) -> _RationalFit:
    """The regressions of every output: one denominator shared, or one per output.

    ``Uw`` (n_c, w) the input's DFT over each window, or (n_in, n_c, w) with further
    inputs (each its own numerator N_o(r)/D(r)).
    """
    B = _basis(Uw, np.arange(-n, n + 1) / n, orders[0], orders[2])
    if denominator == "common" or Yw.shape[0] == 1:
        fit = _rational_fit(B, Yw, n, orders, noise_units)
        return _RationalFit(fit.g0, fit.t0, np.broadcast_to(fit.D, Yw.shape), fit.resid,
                            fit.explained, fit.influence, fit.held, fit.t, fit.q,
                            fit.good, fit.inflation)
    k, n_c, w = Yw.shape
    # each output its own regression: the outputs as further windows of one output
    tiled = _Basis(*(np.concatenate([x] * k) for x in (B.Q, B.pinv, B.good, B.inflation)))
    fit = _rational_fit(tiled, Yw.reshape(1, k * n_c, w), n, orders)
    influence = np.zeros((k, n_c, k, w), dtype=complex)
    idx = np.arange(k)
    influence[idx, :, idx, :] = fit.influence[0, :, 0, :].reshape(k, n_c, w)
    D = fit.D.reshape(k, n_c, w)
    return _RationalFit(fit.g0.reshape(k, n_c), fit.t0.reshape(k, n_c), D,
                        fit.resid.reshape(k, n_c, w), fit.explained.reshape(k, n_c, w),
                        influence, fit.held.reshape(k, n_c, w), fit.t.reshape(k, n_c),
                        fit.q.reshape(k, n_c), fit.good.reshape(k, n_c).all(axis=0),
                        fit.inflation[:n_c], _cross_t(B, D, fit.parts))


def _cross_t(B: _Basis, D: np.ndarray, parts: tuple | None) -> np.ndarray:
    """t_ij (k, k, n_c): E Σ_r e_i(r) conj(e_j(r)) = Σ_V[i, j] t_ij, a denominator per output.

    To first order e_i = (I − K_i) P (D̂_i·V_i), K_i = Z̃_i G_i⁻¹ Z̃_iᴴ, P the projector
    off A's columns, so with Δ = D̂_i conj(D̂_j): t_ij = tr(PΔ) − tr(G_i⁻¹ Z̃_iᴴ Δ Z̃_i)
    − tr(G_j⁻¹ Z̃_jᴴ Δ Z̃_j) + tr(G_i⁻¹ Z̃_iᴴ Δ Z̃_j G_j⁻¹ Z̃_jᴴ Z̃_i): below √(t_ii t_jj)
    where the outputs' D̂ differ, so that normalizing S_ij by √(t_ii t_jj) took 0.6 of a
    correlation to 0.5.
    """
    k, n_c, w = D.shape
    lev = 1.0 - np.sum(np.abs(B.Q) ** 2, axis=2)  # (n_c, w): diag(P)
    Delta = D[:, None] * np.conj(D)[None, :]  # (k, k, n_c, w)
    t = np.einsum("ijcr,cr->ijc", Delta, lev)
    if parts is None:
        return np.real(t) + 0j
    Zt = parts[0].reshape(k, n_c, w, -1)
    Gi = parts[1].reshape(k, n_c, *parts[1].shape[1:])
    ZtH = np.conj(Zt)
    Li = np.einsum("icrs,ijcr,icrt->ijcst", ZtH, Delta, Zt, optimize=True)
    Rj = np.einsum("jcrs,ijcr,jcrt->ijcst", ZtH, Delta, Zt, optimize=True)
    Cij = np.einsum("icrs,ijcr,jcrt->ijcst", ZtH, Delta, Zt, optimize=True)
    Gam = np.einsum("jcrs,icrt->ijcst", ZtH, Zt, optimize=True)  # Z̃_jᴴ Z̃_i
    t = t - np.einsum("icst,ijcts->ijc", Gi, Li) - np.einsum("jcst,ijcts->ijc", Gi, Rj)
    return t + np.einsum("icst,ijctu,jcuv,ijcvs->ijc", Gi, Cij, Gi, Gam, optimize=True)


def _scaled_fit(Uw: np.ndarray, Yw: np.ndarray, n: int, orders: tuple[int, int, int],
                scale: np.ndarray) -> _RationalFit:
    """The shared denominator's regressions of the outputs divided by ``scale`` (k, n_c).

    Ĝ, T̂ and the influence are returned in the outputs' own units; the residuals and
    the explained part stay those of the scaled outputs (the coherence is their ratio).
    """
    f = _fit_outputs(Uw, Yw / scale[..., None], n, orders, "common", noise_units=True)
    ratio = scale[:, :, None, None] / np.moveaxis(scale, 0, 1)[None, :, :, None]
    return _RationalFit(f.g0 * scale, f.t0 * scale, f.D, f.resid, f.explained,
                        f.influence * ratio, f.held, f.t, f.q, f.good, f.inflation)


def _noise(fit: _RationalFit, windows: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Σ̂_V (k, k, n_c) from a regression's residuals, pooled, and its degrees of freedom."""
    S = pooled_sum(np.einsum("icr,jcr->ijc", fit.resid, np.conj(fit.resid)), windows, step)
    t = np.maximum(pooled_sum(fit.t, windows, step), 1e-300)
    if fit.t_cross is None:
        sigma = S / np.sqrt(t[:, None, :] * t[None, :, :])
    else:
        tc = pooled_sum(fit.t_cross, windows, step)
        sigma = S / np.where(np.abs(tc) > 0, tc, 1e-300)
    return sigma, np.maximum(pooled_sum(fit.q, windows, step).mean(axis=0), 1.0)


def local_rational(
    u: Any,
    y: Any,
    fs: float,
    *,
    band: tuple[float, float] | None = None,
    half_width: int = DEFAULT_HALF_WIDTH,
    orders: tuple[int, int, int] = DEFAULT_ORDERS,
    denominator: str = "common",
    noise_windows: int = DEFAULT_NOISE_WINDOWS,
    noise_inputs: Any = None,
    input_name: str | None = None,
    output_names: Any = None,
    input_unit: str = "",
    output_units: Any = None,
    dft: RecordDFT | None = None,
) -> LocalRational:
    """The FRF of one record by the Local Rational Method (the module notes).

    Parameters
    ----------
    u : array_like, shape (n,)
        The input (the record as logged: no window, no padding).
    y : array_like, shape (n,) or (n, k)
        The outputs.
    fs : float
        Sampling rate, Hz.
    band : (f_lo, f_hi), optional
        The lines to estimate, Hz (default: every line with a full window, DC excluded).
    half_width : int
        n: 2n + 1 lines per window; needs q = 2n + 1 − (nb + 1) − na − (nm + 1) ≥ 1
        (8–10 or more for a usable noise estimate).
    orders : (nb, na, nm)
        Degrees in ρ = r/n of N (the FRF's numerator), D (the denominator, D(0) = 1)
        and M (the transient's numerator). na = 0 is the Local Polynomial Method of
        degrees nb and nm.
    denominator : {"common", "output"}
        One D for all outputs (they share the system's poles), or one per output.
    noise_windows : int
        Disjoint windows pooled into each noise-covariance estimate (odd; 1: none).
    noise_inputs : array_like, shape (n,) or (n, m), optional
        Further measured inputs regressed out of the noise only (as
        :func:`frf.lpm.noise_spectrum`): a second regression gives Σ̂_V, each of them
        with its own numerator N_o(r)/D(r) beside u's, so that a logged load whose random
        part the outputs answer to is not counted as noise (its q less m(nb + 1)); Ĝ,
        T̂ and the influence stay those of ``u`` alone.
    input_name, output_names, input_unit, output_units : optional
        Names and units carried into the FRF.
    dft : RecordDFT, optional
        The record's DFTs (:func:`frf.local.record_dft` of ``u``, ``y`` and
        ``noise_inputs``), when another estimate of the same record has made them.

    Returns
    -------
    LocalRational

    Raises
    ------
    ShapeError
        Invalid orders, half-width or ``noise_windows``, or no line of the band has a
        full window (and as :func:`frf.inputs.as_record` for the signals).
    FRFError
        An unknown ``denominator``.

    Examples
    --------
    A lightly damped resonance (ζ = 0.02 at 11 Hz) under a random input, the record
    cut while it rings: the rational model is exact for one mode.

    >>> import numpy as np, scipy.signal
    >>> fs, n = 100.0, 20_000
    >>> w0 = 2 * np.pi * 11.0
    >>> b, a, _ = scipy.signal.cont2discrete(([w0**2], [1, 2 * 0.02 * w0, w0**2]), 1 / fs)
    >>> b, a = np.ravel(b), np.ravel(a)
    >>> u = np.random.default_rng(0).standard_normal(n)
    >>> y = scipy.signal.lfilter(b, a, u)
    >>> est = local_rational(u, y, fs, band=(8.0, 14.0))
    >>> G = scipy.signal.freqz(b, a, worN=est.frf.freq_hz, fs=fs)[1]
    >>> bool(np.max(np.abs(est.frf.response[0, 0] / G - 1)) < 1e-4)
    True
    >>> est.frf.estimator, est.frf.settings["orders"], est.frf.settings["dof_local"]
    ('lrm', (2, 2, 2), 17)
    """
    orders, n, windows = _checked(orders, half_width, denominator, noise_windows)
    w = record_windows(u, y, fs, band, n, noise_inputs, who="local rational", dft=dft)
    lines = w.centres[:, None] + np.arange(-n, n + 1)[None, :]
    nb, na, nm = orders
    n_o = w.others.shape[0]
    if 2 * n + 1 - (nb + 1) * (1 + n_o) - na - (nm + 1) < 1:
        raise ShapeError(f"local rational: {n_o} noise input(s) with orders {orders} leave "
                         f"no degree of freedom in {2 * n + 1} lines; widen half_width")
    step = 2 * n + 1
    # Σ̂_V from a denominator per output (each output's residual is its own noise), also
    # with a common one: there D̂'s error times the other outputs' signal swamps their
    # residuals (the module notes), and the shared fit is weighted by these levels
    noise_fit = _fit_outputs(w.noise_inputs[:, lines] if n_o else w.U[lines], w.Yw, n,
                             orders, "output")
    sigma, dof = _noise(noise_fit, windows, step)
    if denominator == "common" and w.Yw.shape[0] > 1:
        # floored at MIN_NOISE_LEVEL of each window's output: a noise-free output (or one
        # far above the others) would hold the whole of D̂ and hide the others' poles
        level = np.sqrt(np.maximum(np.real(np.einsum("iic->ic", sigma)), 0.0))
        rms = np.sqrt(np.mean(np.abs(w.Yw) ** 2, axis=2))
        scale = np.maximum(level, MIN_NOISE_LEVEL * rms) + 1e-300
        fit = _scaled_fit(w.U[lines], w.Yw, n, orders, scale)
    elif n_o:
        fit = _fit_outputs(w.U[lines], w.Yw, n, orders, denominator)
    else:
        fit = noise_fit
    good = fit.good & (fit.inflation <= MAX_VARIANCE_INFLATION) \
        & (w.centres >= MIN_LINE_OVER_HALF_WIDTH * n)
    a = fit.influence
    cov = np.einsum("icar,abc,jcbr->ijc", a, sigma, np.conj(a), optimize=True) \
        * good[None, None, :]
    var = np.where(good[None], np.real(np.einsum("iic->ic", cov)), np.inf)
    with np.errstate(invalid="ignore", divide="ignore"):
        coh = 1.0 - np.sum(np.abs(fit.resid) ** 2, axis=-1) \
            / np.sum(np.abs(fit.explained) ** 2, axis=-1)
    coh = np.where(fit.good[None], np.clip(np.nan_to_num(coh, nan=0.0), 0.0, 1.0), np.nan)
    G = np.where(fit.good[None], fit.g0, np.nan)
    settings = {"fs": w.fs, "n_fft": w.n_fft, "orders": [nb, na, nm], "half_width": n,
                "denominator": denominator, "noise_windows": windows, "noise_inputs": n_o,
                "dof_local": 2 * n + 1 - (nb + 1) - na - (nm + 1),
                "window_hz": (2 * n + 1) * w.fs / w.n_fft,
                "unresolved_lines": int(np.count_nonzero(~good)),
                "max_variance_inflation": MAX_VARIANCE_INFLATION,
                "min_line_over_half_width": MIN_LINE_OVER_HALF_WIDTH,
                "method": "local rational (McKelvey & Guerin 2012): FRF and transient as "
                          "N/D and M/D over 2n+1 lines of one DFT of the record, "
                          "linearized least squares"}
    h = FRF(w.centres * w.fs / w.n_fft, G[:, None, :], coherence=coh[:, None, :],
            n_averages=1, input_names=None if input_name is None else [input_name],
            output_names=output_names, input_units=[input_unit] if input_unit else None,
            output_units=output_units, estimator="lrm", settings=settings,
            response_variance=var[:, None, :], output_covariance=cov, dof=dof)
    held = fit.held if fit.held.ndim == 2 else fit.held[0] if fit.held.shape[0] == 1 else None
    return LocalRational(h, w.centres, fit.t0, a, sigma, np.ascontiguousarray(fit.D),
                         None if held is None else np.ascontiguousarray(held))
