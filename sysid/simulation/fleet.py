"""A simulated fleet: N short sweep logs of units drawn around a nominal plant.

Test data for :mod:`sysid.fleet` without shipping gigabytes. :func:`write_fleet` writes
``unit_0000.mcap`` ... into a directory, each unit's parameters (all but i_mot) the
nominal ones scaled by ``1 + spread * z``, z standard normal clipped to ±2; a few units
deliberately out of tolerance (one parameter off by 1.5 tolerances), optionally in-tolerance
outliers (one parameter 0.85 tolerances off, about 5 spreads: a robust z-score near 4.5),
and corrupt files (a valid log with a block of its compressed chunk zeroed: a
:class:`~sysid.errors.LogFormatError` on load). Beside them: ``truth.csv`` (the truth table
returned) and ``limits.toml``, the acceptance limits the fleet was drawn against (each
parameter nominal ± ``tolerance``, relative; default 6 spreads; ``max_nrmse`` 0.2), in the
format of :mod:`sysid.fleet.limits`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from sysid.errors import ParameterError
from sysid.simulation.experiments import (
    START_TIME_NS,
    simulate_epas_open_loop,
    simulate_ffb_closed_loop,
)
from sysid.simulation.sweep import Sweep
from sysid.system.parameters import SteeringParameters
from sysid.system.presets import parameters_for

__all__ = ["FLEET_PARAMETERS", "fleet_limits", "write_fleet"]

#: The parameters that vary over a fleet (i_mot is the design's gear ratio).
FLEET_PARAMETERS = ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")
#: Seconds between the recordings' start times of consecutive units.
UNIT_PERIOD_S = 600


def fleet_limits(nominal: SteeringParameters, tolerance: float, *, system: str,
                 max_nrmse: float = 0.2) -> dict:
    """The limits document (:mod:`sysid.fleet.limits`) of a fleet: every varying parameter
    ``nominal`` ± ``tolerance`` (relative)."""
    values = nominal.as_dict()
    return {"system": system, "max_nrmse": float(max_nrmse), "require_ok": True,
            "limits": {p: {"nominal": float(values[p]), "rel_tol": float(tolerance)}
                       for p in FLEET_PARAMETERS}}


def _corrupt(data: bytes, rng: np.random.Generator) -> bytes:
    """``data`` with 64 KiB inside its middle third zeroed (the chunk no longer decompresses)."""
    n = len(data)
    start = int(rng.integers(n // 3, max(n // 3 + 1, 2 * n // 3 - 65536)))
    return data[:start] + bytes(min(65536, n - start)) + data[start + 65536:]


def write_fleet(
    directory: str | os.PathLike,
    n: int,
    spread: float = 0.05,
    seed: int = 0,
    *,
    system: str = "epas",
    out_of_tolerance: int | Sequence[int] | None = None,
    outliers: int | Sequence[int] = 0,
    corrupt: int | Sequence[int] = 1,
    tolerance: float | None = None,
    duration_s: float = 30.0,
    f_start: float = 0.1,
    f_stop: float | None = None,
    nominal: SteeringParameters | None = None,
) -> pd.DataFrame:
    """Write ``n`` simulated sweep logs of a fleet and its truth table into ``directory``.

    Parameters
    ----------
    directory : str or Path
        Created if needed; ``unit_XXXX.mcap``, ``truth.csv``, ``limits.toml`` go there.
    n : int
        Number of units (files, the corrupt ones included).
    spread : float
        Relative standard deviation of each parameter over the in-tolerance units.
    seed : int
        Seed of everything random (unit parameters, which units are planted, noise).
    system : {"epas", "ffb"}
        EPAS open-loop or FFb closed-loop sweeps.
    out_of_tolerance : int or sequence of int, optional
        How many units get one parameter out of tolerance (chosen by the seed), or their
        indices; default ``max(1, n // 20)``.
    outliers : int or sequence of int
        Units within tolerance but far from the population (one parameter at 0.85 tolerances).
    corrupt : int or sequence of int
        Units whose file is made corrupt.
    tolerance : float, optional
        Relative tolerance of the limits (default ``6 * spread``).
    duration_s, f_start, f_stop : float
        The sweep (f_stop default 20 Hz for EPAS, 15 Hz for FFb).
    nominal : SteeringParameters, optional
        The nominal plant (default Table I of ``system``).

    Returns
    -------
    pandas.DataFrame
        The truth table (also ``truth.csv``): ``file`` (name in ``directory``),
        ``unit``, ``system``, ``seed``, ``corrupt``, ``out_of_tolerance`` (the parameter
        put out of tolerance, "" if none), ``planted_outlier`` (the parameter, ""),
        ``expected_pass`` (True, False; None for a corrupt file), ``start_time`` (POSIX
        s) and the true value of every parameter.

    Examples
    --------
    >>> import tempfile
    >>> truth = write_fleet(tempfile.mkdtemp(), 3, seed=1, corrupt=1, out_of_tolerance=1,
    ...                     duration_s=2.0, f_start=1.0, f_stop=5.0)
    >>> sorted(truth["expected_pass"].map(repr))
    ['False', 'None', 'True']
    """
    import tomli_w

    from sysid.io.atomic import atomic_path, write_text

    tol = _check_fleet(system, n, spread, tolerance)
    n = int(n)
    nominal = parameters_for(system) if nominal is None else nominal
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    free = list(range(n))
    bad_files = _pick_units(rng, free, n, corrupt, 1, "corrupt")
    off = _pick_units(rng, free, n, out_of_tolerance, max(1, n // 20), "out-of-tolerance")
    far = _pick_units(rng, free, n, outliers, 0, "outlier")
    values = nominal.as_dict()
    f_stop = f_stop if f_stop is not None else (20.0 if system == "epas" else 15.0)
    amplitude = 0.4 if system == "epas" else math.radians(1.0)
    sweep = Sweep(f_start, f_stop, duration_s, amplitude)
    rows = []
    for i in range(n):
        unit, planted_off, planted_far = _draw_unit(rng, values, spread, tol, i, off, far)
        params = SteeringParameters.from_dict(unit)
        name = f"unit_{i:04d}.mcap"
        start_ns = START_TIME_NS + i * UNIT_PERIOD_S * 1_000_000_000
        generator = (f"sysid.simulation.fleet.write_fleet(n={n}, spread={spread!r}, "
                     f"seed={seed}, system={system!r}, duration_s={duration_s!r}) unit {i}")
        sim_seed = int(seed) * 100_003 + i
        _write_unit(out / name, system, params, sweep, sim_seed, start_ns, generator,
                    rng if i in bad_files else None)
        rows.append({
            "file": name, "unit": i, "system": system, "seed": sim_seed,
            "corrupt": i in bad_files, "out_of_tolerance": planted_off,
            "planted_outlier": planted_far,
            "expected_pass": None if i in bad_files else not planted_off,
            "start_time": start_ns / 1e9, **params.as_dict(),
        })
    truth = pd.DataFrame(rows)
    truth["expected_pass"] = truth["expected_pass"].astype(object)
    with atomic_path(out / "truth.csv") as tmp:
        truth.to_csv(tmp, index=False)
    write_text(out / "limits.toml", tomli_w.dumps(fleet_limits(nominal, tol, system=system)))
    return truth


def _check_fleet(system: str, n: int, spread: float, tolerance: float | None) -> float:
    """Validate :func:`write_fleet`'s arguments; the relative tolerance of the limits."""
    if system not in ("epas", "ffb"):
        raise ParameterError(f"fleet: system must be 'epas' or 'ffb', got {system!r}")
    n = int(n)
    if n < 1:
        raise ParameterError(f"fleet: expected n >= 1 units, got {n}")
    if not (math.isfinite(spread) and spread >= 0):
        raise ParameterError(f"fleet: spread must be finite and >= 0, got {spread}")
    tol = 6.0 * spread if tolerance is None else float(tolerance)
    if not tol > 0:
        raise ParameterError("fleet: tolerance must be > 0 (give spread > 0 or tolerance=)")
    return tol


def _pick_units(rng: np.random.Generator, free: list[int], n: int,
                spec: int | Sequence[int] | None, default: int, what: str) -> list[int]:
    """The units planted as ``what``: ``spec`` of them drawn from ``free`` (a count, default
    ``default``) or the indices given; they leave ``free`` (which is updated in place)."""
    if spec is None:
        spec = default
    if isinstance(spec, int | np.integer):
        k = int(spec)
        if k > len(free):
            raise ParameterError(f"fleet: {k} {what} units asked, {len(free)} left of {n}")
        chosen = sorted(int(i) for i in rng.choice(free, size=k, replace=False))
    else:
        chosen = sorted(int(i) for i in spec)
        bad = [i for i in chosen if i not in free]
        if bad:
            raise ParameterError(f"fleet: {what} units {bad} out of range or already used")
    for i in chosen:
        free.remove(i)
    return chosen


def _draw_unit(rng: np.random.Generator, values: dict, spread: float, tol: float, i: int,
               off: list[int], far: list[int]) -> tuple[dict, str, str]:
    """Unit ``i``'s parameter values, with the parameter put out of tolerance (if ``i`` is in
    ``off``) or planted as an outlier (if in ``far``); "" where none."""
    z = np.clip(rng.standard_normal(len(FLEET_PARAMETERS)), -2.0, 2.0)
    unit = dict(values)
    for p, zi in zip(FLEET_PARAMETERS, z, strict=True):
        unit[p] = values[p] * (1.0 + spread * float(zi))
    planted_off = planted_far = ""
    sign = 1.0 if rng.uniform() < 0.5 else -1.0
    if i in off:
        planted_off = FLEET_PARAMETERS[off.index(i) % len(FLEET_PARAMETERS)]
        unit[planted_off] = values[planted_off] * (1.0 + sign * 1.5 * tol)
    elif i in far:
        planted_far = FLEET_PARAMETERS[(far.index(i) + 2) % len(FLEET_PARAMETERS)]
        unit[planted_far] = values[planted_far] * (1.0 + sign * 0.85 * tol)
    return unit, planted_off, planted_far


def _write_unit(path: Path, system: str, params: SteeringParameters, sweep: Sweep,
                sim_seed: int, start_ns: int, generator: str,
                corrupt_rng: np.random.Generator | None) -> None:
    """Simulate one unit's sweep into the log ``path``; corrupt it with ``corrupt_rng``."""
    from sysid.io.atomic import atomic_path
    from sysid.io.mcap_writer import write_mcap

    simulate = simulate_epas_open_loop if system == "epas" else simulate_ffb_closed_loop
    result = simulate(params, sweep=sweep, seed=sim_seed, start_time_ns=start_ns,
                      generator=generator)
    path = write_mcap(path, result, layout="bundled", compression="zstd",
                      message_index=False)
    if corrupt_rng is not None:
        data = _corrupt(path.read_bytes(), corrupt_rng)
        with atomic_path(path) as tmp:
            tmp.write_bytes(data)
