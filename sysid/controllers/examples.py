"""Textbook H∞ synthesis problems and seeded random regular plants, shared by the tests
(``tests/sysid/controllers/test_hinf_engines.py``) and the benchmark
(``benchmarks/bench_hinf.py``).

Every factory returns a continuous ``control.StateSpace`` generalized plant with inputs
[w, u] and outputs [z, ν] (u = K ν, as SLICOT and python-control ``hinfsyn``).

References
----------
Skogestad, S. and Postlethwaite, I. (2005). *Multivariable Feedback Control*, 2nd ed.,
Wiley: Example 2.11 (p. 62) and Example 3.8 (p. 92).
Scherer, C., Gahinet, P. and Chilali, M. (1997). Multiobjective output-feedback control
via LMI optimization. *IEEE TAC* 42(7), 896–911: Example 7 (p. 907).
"""

from __future__ import annotations

import warnings

import numpy as np


def skogestad_ex211():
    """Skogestad & Postlethwaite (2005), Example 2.11: mixed sensitivity S/KS of
    G = 200/((10s + 1)(0.05s + 1)²) with W_P = (s/1.5 + 10)/(s + 1e-3), W_u = 1; 4 states,
    one measurement, one control. SLICOT γ = 1.365925.

    Examples
    --------
    >>> skogestad_ex211().nstates
    4
    """
    import control

    s = control.tf("s")
    g = 200 / ((10 * s + 1) * (0.05 * s + 1) ** 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return control.augw(g, (s / 1.5 + 10) / (s + 1e-3), control.tf(1, 1))


def skogestad_ex38(wb1: float, wb2: float):
    """Skogestad & Postlethwaite (2005), Example 3.8: the 2×2 plant
    G = [[1, 1], [1 + 2s, 2]]/(0.2s² + 1.2s + 1), S/KS with W_P,i = (s/1.5 + ω_b,i)/(s +
    1e-4·ω_b,i) of bandwidths ``wb1``, ``wb2`` [rad/s], W_u = I; two measurements, two
    controls. The book's cases: (a) 0.25/0.25, (b) 0.25/25, (c) 25/0.25 (SLICOT γ 2.7955,
    2.9162, 6.7228).

    Examples
    --------
    >>> skogestad_ex38(0.25, 25).ninputs
    4
    """
    import control

    G = control.ss(control.tf([[[1], [1]], [[2, 1], [2]]], [[[0.2, 1.2, 1]] * 2] * 2))
    W1 = control.append(control.ss(control.tf([1 / 1.5, wb1], [1, 1e-4 * wb1])),
                        control.ss(control.tf([1 / 1.5, wb2], [1, 1e-4 * wb2])))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return control.augw(G, W1, control.ss([], [], [], np.eye(2)))


def scherer1997_ex7():
    """Scherer, Gahinet & Chilali (1997), Example 7 (p. 907): 3 states, one measurement,
    one control. Matrices as in dkpy ``example_scherer1997_p907`` (decargroup/dkpy,
    ``src/dkpy/utilities.py``); SLICOT γ = 9.50809.

    Examples
    --------
    >>> scherer1997_ex7().nstates
    3
    """
    import control

    A = np.array([[0.0, 10, 2], [-1, 1, 0], [0, 2, -5]])
    B1 = np.array([[1.0], [0], [1]])
    B2 = np.array([[0.0], [1], [0]])
    C1 = np.array([[1.0, 0, 0], [0, 0, 0]])
    C2 = np.array([[0.0, 1, 0]])
    D11, D12 = np.zeros((2, 1)), np.array([[0.0], [1]])
    D21, D22 = np.array([[2.0]]), np.zeros((1, 1))
    return control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                      np.block([[D11, D12], [D21, D22]]))


#: name → (plant factory, nmeas, ncon, SLICOT γ as published / measured with python-control
#: ``hinfsyn``): the textbook cases of the tests and the benchmark.
TEXTBOOK = {
    "ex2.11": (skogestad_ex211, 1, 1, 1.365925),
    "ex3.8a": (lambda: skogestad_ex38(0.25, 0.25), 2, 2, 2.7955),
    "ex3.8b": (lambda: skogestad_ex38(0.25, 25), 2, 2, 2.9162),
    "ex3.8c": (lambda: skogestad_ex38(25, 0.25), 2, 2, 6.7228),
    "sgc97ex7": (scherer1997_ex7, 1, 1, 9.50809),
}


def _full_rank_on(M_of_lambda, eigs: np.ndarray, rank: int, tol: float = 1e-8) -> bool:
    """PBH test: M(λ) has ``rank`` singular values above ``tol`` for every λ in ``eigs``."""
    for lam in eigs:
        sv = np.linalg.svd(M_of_lambda(lam), compute_uv=False)
        if np.sum(sv > tol * max(sv[0], 1.0)) < rank:
            return False
    return True


def random_regular_plant(rng: np.random.Generator, n_states: int):
    """One random plant of ``n_states`` states meant to satisfy the standard H∞ assumptions
    (the benchmark's generator).

    A is Gaussian with its spectrum shifted so that the rightmost eigenvalue lies in
    [−1, 1] (open-loop unstable plants included); B, C Gaussian; D12 = [0; I] and
    D21 = [0, I] plus 0.1·noise (full column/row rank); D11 = 0.1·noise; D22 = 0;
    1–2 controls, 1–3 measurements, 1–2 more exogenous inputs and performance outputs
    than those. Returns ``(P, nmeas, ncon)``.

    Raises
    ------
    ValueError
        (A, B2) is not stabilizable or (C2, A) not detectable (PBH test on the unstable
        eigenvalues). The jω-axis conditions are left to the caller (the benchmark asks
        SLICOT ``sb10ad`` at a large fixed γ).

    Examples
    --------
    >>> P, nmeas, ncon = random_regular_plant(np.random.default_rng([20240, 0, 0]), 2)
    >>> P.nstates, nmeas >= 1, ncon >= 1
    (2, True, True)
    """
    import control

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


def seeded_regular_plant(seed: int, gamma_limit: float = 1e3):
    """The tests' seeded plant of 2 + seed % 14 states meeting the standard H∞ assumptions
    generically: A Gaussian/√n − 0.5·I (a few unstable poles), B, C Gaussian (so (A, B2)
    stabilizable and (C2, A) detectable), D12 = [I; 0.3·noise] of full column rank,
    D21 = [0.3·noise, I] of full row rank, D11 = 0.1·noise ≠ 0, D22 = 0.

    A draw whose verified Riccati γ* exceeds ``gamma_limit`` (an unstable mode nearly
    uncontrollable or unobservable: the edge of regularity, measured γ* 2.6e3 and 6.3e3
    on two of the first 34 seeds) is replaced by the next draw of the same generator, so
    every seed still names one plant. Returns ``(P, nmeas, ncon)``.
    """
    import control

    from sysid.controllers.hinf import hinfsyn

    rng = np.random.default_rng(seed)
    n = 2 + seed % 14
    while True:
        nu, ny = rng.integers(1, 3, size=2)
        nw, nz = ny + rng.integers(1, 3), nu + rng.integers(1, 3)
        A = rng.standard_normal((n, n)) / np.sqrt(n) - 0.5 * np.eye(n)
        B = rng.standard_normal((n, nw + nu))
        C = rng.standard_normal((nz + ny, n))
        D = np.zeros((nz + ny, nw + nu))
        D[:nz, :nw] = 0.1 * rng.standard_normal((nz, nw))
        D[:nz, nw:] = np.vstack([np.eye(nu), 0.3 * rng.standard_normal((nz - nu, nu))])
        D[nz:, :nw] = np.hstack([0.3 * rng.standard_normal((ny, nw - ny)), np.eye(ny)])
        P = control.ss(A, B, C, D)
        if hinfsyn(P, int(ny), int(nu), method="riccati").gamma_achieved <= gamma_limit:
            return P, int(ny), int(nu)


def paper_plant(system: str):
    """The paper's generalized plant, eq. (16), for ``system`` ("epas" or "ffb") with the
    Appendix C weights and the default synthesis regularization
    (:class:`sysid.controllers.augmentation.Regularization`); nmeas = 3, ncon = 1."""
    from sysid.controllers.augmentation import Regularization, generalized_plant
    from sysid.controllers.weights import paper_weights
    from sysid.system.presets import parameters_for

    return generalized_plant(parameters_for(system), paper_weights(system),
                             regularization=Regularization())
