"""Generalized plants for ``bench_hinf.py``: textbook cases, seeded random regular plants
and the paper's regularized eq. (16).

The plant factories live in :mod:`sysid.controllers.examples` (shared with the tests);
this module wraps them. Every plant is a :class:`Case`: a continuous
``control.StateSpace`` with inputs [w, u] and outputs [z, ν], the numbers of measurements
and controls, and the pole region (if any) our engines are asked to respect.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from sysid.controllers.examples import (
    paper_plant,
    random_regular_plant,
    scherer1997_ex7,
    skogestad_ex38,
    skogestad_ex211,
)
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
# textbook cases (sysid.controllers.examples, shared with the tests)
# ---------------------------------------------------------------------------------------------
def textbook_cases() -> list[Case]:
    return [
        Case("textbook", "S&P ex2.11", skogestad_ex211(), 1, 1),
        Case("textbook", "S&P ex3.8a", skogestad_ex38(0.25, 0.25), 2, 2),
        Case("textbook", "S&P ex3.8b", skogestad_ex38(0.25, 25), 2, 2),
        Case("textbook", "S&P ex3.8c", skogestad_ex38(25, 0.25), 2, 2),
        Case("textbook", "SGC97 ex7", scherer1997_ex7(), 1, 1),
    ]


# ---------------------------------------------------------------------------------------------
# seeded random regular plants
# ---------------------------------------------------------------------------------------------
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
    cases = []
    for system in ("epas", "ffb"):
        P = paper_plant(system)
        cases.append(Case("paper", f"{system} reg", P, 3, 1))
        cases.append(Case("paper", f"{system} reg disc", P, 3, 1, region=Disc(h_s)))
    return cases
