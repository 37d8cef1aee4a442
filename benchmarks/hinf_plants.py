"""Generalized plants for ``bench_hinf.py``: textbook cases, seeded random regular plants
and the paper's regularized eq. (16).

Every plant is a :class:`Case`: a continuous ``control.StateSpace`` with inputs [w, u] and
outputs [z, ν], the numbers of measurements and controls, and the pole region (if any)
our engines are asked to respect.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import control
import numpy as np

from sysid.controllers.lft import Disc


@dataclass(frozen=True)
class Case:
    """One synthesis problem of the benchmark."""

    group: str
    name: str
    P: control.StateSpace
    nmeas: int
    ncon: int
    region: Disc | None = None


# ---------------------------------------------------------------------------------------------
# textbook cases (the factories of tests/sysid/controllers/test_hinf_engines.py)
# ---------------------------------------------------------------------------------------------
def ex211() -> control.StateSpace:
    """Skogestad & Postlethwaite (2005), Example 2.11: mixed sensitivity S/KS, 4 states."""
    s = control.tf("s")
    g = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return control.augw(g, (s / 1.5 + 10) / (s + 1e-3), control.tf(1, 1))


def ex38(wb1: float, wb2: float) -> control.StateSpace:
    """Skogestad & Postlethwaite (2005), Example 3.8: 2×2 plant, S/KS with bandwidths
    ``wb1``, ``wb2`` (rad/s)."""
    G = control.ss(control.tf([[[1], [1]], [[2, 1], [2]]], [[[0.2, 1.2, 1]] * 2] * 2))
    W1 = control.append(control.ss(control.tf([1 / 1.5, wb1], [1, 1e-4 * wb1])),
                        control.ss(control.tf([1 / 1.5, wb2], [1, 1e-4 * wb2])))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return control.augw(G, W1, control.ss([], [], [], np.eye(2)))


def scherer1997_ex7() -> control.StateSpace:
    """Scherer, Gahinet & Chilali (1997), Example 7 (p. 907), one measurement, one control.

    Matrices as in dkpy ``example_scherer1997_p907`` (decargroup/dkpy,
    ``src/dkpy/utilities.py``); the LMI optimum dkpy documents for it is γ = 9.51.
    """
    A = np.array([[0.0, 10, 2], [-1, 1, 0], [0, 2, -5]])
    B1 = np.array([[1.0], [0], [1]])
    B2 = np.array([[0.0], [1], [0]])
    C1 = np.array([[1.0, 0, 0], [0, 0, 0]])
    C2 = np.array([[0.0, 1, 0]])
    D11, D12 = np.zeros((2, 1)), np.array([[0.0], [1]])
    D21, D22 = np.array([[2.0]]), np.zeros((1, 1))
    return control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                      np.block([[D11, D12], [D21, D22]]))


def textbook_cases() -> list[Case]:
    return [
        Case("textbook", "S&P ex2.11", ex211(), 1, 1),
        Case("textbook", "S&P ex3.8a", ex38(0.25, 0.25), 2, 2),
        Case("textbook", "S&P ex3.8b", ex38(0.25, 25), 2, 2),
        Case("textbook", "S&P ex3.8c", ex38(25, 0.25), 2, 2),
        Case("textbook", "SGC97 ex7", scherer1997_ex7(), 1, 1),
    ]


# ---------------------------------------------------------------------------------------------
# seeded random regular plants
# ---------------------------------------------------------------------------------------------
def _full_rank_on(M_of_lambda, eigs: np.ndarray, rank: int, tol: float = 1e-8) -> bool:
    """PBH test: M(λ) has ``rank`` singular values above ``tol`` for every λ in ``eigs``."""
    for lam in eigs:
        sv = np.linalg.svd(M_of_lambda(lam), compute_uv=False)
        if np.sum(sv > tol * max(sv[0], 1.0)) < rank:
            return False
    return True


def random_regular_plant(rng: np.random.Generator, n_states: int
                         ) -> tuple[control.StateSpace, int, int]:
    """One random plant of ``n_states`` states meant to satisfy the standard H∞ assumptions.

    A is Gaussian with its spectrum shifted so that the rightmost eigenvalue lies in
    [−1, 1] (open-loop unstable plants included); B, C Gaussian; D12 = [0; I] and
    D21 = [0, I] plus 0.1·noise (full column/row rank); D11 = 0.1·noise; D22 = 0;
    1–2 controls, 1–3 measurements, 1–2 more exogenous inputs and performance outputs
    than those. Returns ``(P, nmeas, ncon)``.

    Raises
    ------
    ValueError
        (A, B2) is not stabilizable or (C2, A) not detectable (PBH test on the unstable
        eigenvalues). The jω-axis conditions are left to :func:`slicot_accepts`.
    """
    n = n_states
    ncon = int(rng.integers(1, 3))
    nmeas = int(rng.integers(1, 4))
    nw = nmeas + int(rng.integers(1, 3))
    nz = ncon + int(rng.integers(1, 3))
    A = rng.standard_normal((n, n)) / np.sqrt(n)
    A -= (np.max(np.linalg.eigvals(A).real) - rng.uniform(-1.0, 1.0)) * np.eye(n)
    B1 = rng.standard_normal((n, nw))
    B2 = rng.standard_normal((n, ncon))
    C1 = rng.standard_normal((nz, n))
    C2 = rng.standard_normal((nmeas, n))
    D11 = 0.1 * rng.standard_normal((nz, nw))
    D12 = np.vstack([np.zeros((nz - ncon, ncon)), np.eye(ncon)])
    D12 += 0.1 * rng.standard_normal(D12.shape)
    D21 = np.hstack([np.zeros((nmeas, nw - nmeas)), np.eye(nmeas)])
    D21 += 0.1 * rng.standard_normal(D21.shape)
    D22 = np.zeros((nmeas, ncon))
    unstable = np.linalg.eigvals(A)
    unstable = unstable[unstable.real >= 0]
    eye = np.eye(n)
    if not (_full_rank_on(lambda s: np.hstack([A - s * eye, B2]), unstable, n)
            and _full_rank_on(lambda s: np.vstack([A - s * eye, C2]), unstable, n)):
        raise ValueError("not stabilizable/detectable")
    P = control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                   np.block([[D11, D12], [D21, D22]]))
    return P, nmeas, ncon


def slicot_accepts(P: control.StateSpace, nmeas: int, ncon: int, gamma: float = 1e6) -> bool:
    """Whether SLICOT ``sb10ad`` solves P at the fixed γ = ``gamma`` without bisection.

    It runs the rank tests python-control's ``hinfsyn`` relies on (D12 full column rank,
    D21 full row rank, the two jω-axis conditions) and the Riccati solves, as
    ``control.hinfsyn`` would, without its γ bisection from 1e100 (seconds to a minute
    per plant here: 375 s for the 30 plants of the default seed).
    """
    import slycot

    try:
        slycot.sb10ad(P.nstates, P.ninputs, P.noutputs, ncon, nmeas, gamma,
                      P.A, P.B, P.C, P.D, job=4)
    except (slycot.exceptions.SlycotError, ValueError, np.linalg.LinAlgError):
        return False
    return True


def random_cases(count: int, seed: int = 20240, n_min: int = 2, n_max: int = 15
                 ) -> tuple[list[Case], int]:
    """``count`` random plants of ``n_min``–``n_max`` states (cycling), plant ``k`` drawn
    with ``np.random.default_rng([seed, k, attempt])``; a draw that fails the PBH tests or
    :func:`slicot_accepts` is rejected and redrawn with the next ``attempt``.

    Returns the cases and the number of rejected draws.
    """
    cases, rejected = [], 0
    for k in range(count):
        n_states = n_min + k % (n_max - n_min + 1)
        for attempt in range(100):
            try:
                P, nmeas, ncon = random_regular_plant(
                    np.random.default_rng([seed, k, attempt]), n_states)
            except ValueError:
                rejected += 1
                continue
            if not slicot_accepts(P, nmeas, ncon):
                rejected += 1
                continue
            cases.append(Case("random", f"rand{k:02d}.{attempt}", P, nmeas, ncon))
            break
        else:
            raise RuntimeError(f"random plant {k}: no regular draw in 100 attempts")
    return cases, rejected


# ---------------------------------------------------------------------------------------------
# the paper's regularized eq. (16)
# ---------------------------------------------------------------------------------------------
def paper_cases(h_s: float = 1e-3) -> list[Case]:
    """Regularized eq. (16) for EPAS and FFb (nmeas = 3, ncon = 1), without region and with
    ``Disc(h_s)``."""
    from sysid.controllers.augmentation import Regularization, generalized_plant
    from sysid.controllers.weights import paper_weights
    from sysid.system.presets import parameters_for

    cases = []
    for system in ("epas", "ffb"):
        P = generalized_plant(parameters_for(system), paper_weights(system),
                              regularization=Regularization())
        cases.append(Case("paper", f"{system} reg", P, 3, 1))
        cases.append(Case("paper", f"{system} reg disc", P, 3, 1, region=Disc(h_s)))
    return cases
