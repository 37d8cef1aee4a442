"""Every controller on every sampled plant: cut-off, peak, margins and stability, batched.

For m plants (samples × J_arm) and one controller, everything the comparison table of
``sysid compare`` reports is evaluated at once:

* stability: the eigenvalues of the closed loop (:func:`sysid.system.loops.closed_loop_poles`,
  the loop matrix of :func:`~sysid.system.loops.close_loop`, stacked);
* the tracking response from the closed forms of the plant (:func:`sysid.system.model.response`)
  and the controller's response u = H_r r + H_θ θp + H_ω ωp + H_M M_tb: with the loop
  gain broken at the motor torque L = −(H_θ G23 + H_ω G33 + H_M G43), G33 = s G23
  (:func:`sysid.system.loops.loop_gain_from_responses`, the one spelling of L, also behind
  :func:`sysid.analysis.plant_input_loop_gain`), θp/θp,ref = G23 H_r/(1 + L) and, for
  the torque PI, M_tb/M_tb,ref = G43 H_r/(1 + L) (eq. 17);
* the cut-off and peak on :data:`sysid.analysis.CUTOFF_GRID_HZ` with the definitions of
  :func:`sysid.analysis.tracking_metrics` (first fall through −3 dB solved to rounding;
  peak the grid maximum), the margins by :func:`sysid.analysis.margins_batch` and the
  balanced disk margins by :func:`sysid.analysis.disk_margins_batch` (0 where unstable,
  as :func:`sysid.analysis.margins`).

Nothing here is a second definition: the nominal row equals ``sysid compare``'s
(:func:`sysid.analysis.compare`) to rounding. Why not python-control: a ``feedback`` and
``poles`` per plant costs ≈ 1 ms and a margin search per plant more; thousands of plants
fit in one vectorized pass here (``benchmarks/bench_robustness.py`` measures the ratio).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from sysid.analysis import (
    CUTOFF_GRID_HZ,
    DISK_KEYS,
    HALF_POWER,
    LIMIT_HZ,
    MARGIN_GRID_HZ,
    ZERO_HZ,
    bisect_log_frequency,
    disk_margins_batch,
    margins_batch,
)
from sysid.errors import ParameterError
from sysid.robustness.distribution import (
    NAMES,
    PlantDistribution,
    PlantSamples,
    parameter_columns,
)
from sysid.system.loops import closed_loop_poles, loop_gain_from_responses
from sysid.system.model import response

__all__ = ["COLUMNS", "SampledComparison", "compare_samples", "evaluate_loops", "evaluate_samples",
           "summarize"]

#: Columns of the per-sample table of :func:`evaluate_samples`.
COLUMNS = ("sample", "controller", "J_arm", "stable", "max_real_pole", "cutoff_hz", "peak_db",
           "peak_hz", "phase_margin_deg", "gain_margin_db", "gain_crossover_hz",
           "phase_crossover_hz", *DISK_KEYS)
#: The metrics :func:`summarize` gives quantiles of.
METRICS = ("cutoff_hz", "peak_db", "phase_margin_deg", "gain_margin_db", "disk_margin")
#: The plant channels from M_mot that the loop needs; G33 = s·G23 (ωp = s θp, eq. 2).
_CHANNELS = ("G23", "G43")
#: Loops per vectorized pass (bounds the memory: ≈ 1 MB per loop).
CHUNK = 256


def _plant_grid(values: np.ndarray, J_arm: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(m, 2, n_f): G23, G43 of each plant on the grid f (Hz)."""
    return response(parameter_columns(values, column_axis=True), 2j * np.pi * f, _CHANNELS,
                    J_arm=J_arm[:, None])


def _plant_at(values: np.ndarray, J_arm: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(q, 2): G23, G43 of plant q at its own frequency f[q] (Hz)."""
    return response(parameter_columns(values, column_axis=True), 2j * np.pi * f[:, None],
                    _CHANNELS, J_arm=J_arm[:, None])[:, :, 0]


def evaluate_loops(values: np.ndarray, J_arm: np.ndarray, controllers: Mapping[str, Any]
                   ) -> dict[str, dict[str, np.ndarray]]:
    """The comparison metrics of each controller on m plants (module docstring).

    Parameters
    ----------
    values : numpy.ndarray
        (m, 7) plant parameters (columns of :meth:`SteeringParameters.names`).
    J_arm : numpy.ndarray
        (m,) arm inertia per plant, kg·m².
    controllers : mapping name -> controller
        Controllers of :mod:`sysid.controllers`; the plants' responses are evaluated once
        for all of them.

    Returns
    -------
    dict name -> dict of (m,) arrays
        ``stable``, ``max_real_pole``, ``cutoff_hz``, ``peak_db``, ``peak_hz`` (NaN when
        unstable, as in :func:`sysid.analysis.compare`), the margins of
        :func:`sysid.analysis.margins_batch` and the balanced disk margins of
        :func:`sysid.analysis.disk_margins_batch` (α = 0 where unstable).
    """
    values = np.asarray(values, dtype=float)
    J_arm = np.asarray(J_arm, dtype=float)
    m = values.shape[0]
    fm = MARGIN_GRID_HZ
    cut = np.nonzero(np.isin(fm, CUTOFF_GRID_HZ))[0]        # the cut-off grid inside it
    f = fm[cut]
    G = _plant_grid(values, J_arm, fm)                       # (m, 2, n_f): G23, G43
    sm = 2j * np.pi * fm
    x = np.log10(f)
    out = {}
    for name, controller in controllers.items():
        r = controller.realization()
        tracked = 1 if controller.reference == "M_tb_ref" else 0      # G43 or G23
        lam = closed_loop_poles(parameter_columns(values), controller, J_arm=J_arm)
        max_real = lam.real.max(axis=-1)
        stable = max_real < 0.0

        def at(q: np.ndarray, fq: np.ndarray, r=r, tracked=tracked
               ) -> tuple[np.ndarray, np.ndarray]:
            Gq = _plant_at(values[q], J_arm[q], fq)
            H = r.response(fq)
            L = loop_gain_from_responses(H, (Gq[:, 0], 2j * np.pi * fq * Gq[:, 0], Gq[:, 1]))
            return L, H[0] * Gq[:, tracked]

        H = r.response(fm)
        L = loop_gain_from_responses(H, (G[:, 0], sm * G[:, 0], G[:, 1]))     # (m, n_f)
        # tracking response on the cut-off grid, as tracking_metrics
        mag = np.abs(H[0, cut] * G[:, tracked, cut] / (1.0 + L[:, cut]))
        ipk = np.argmax(mag, axis=1)
        peak_db = 20.0 * np.log10(mag[np.arange(m), ipk])
        peak_hz = f[ipk]
        below = mag < HALF_POWER
        q = np.nonzero(below.any(axis=1) & ~below[:, 0])[0]
        i = np.argmax(below[q], axis=1)

        def excess(qq: np.ndarray, fq: np.ndarray, at=at) -> np.ndarray:
            Lq, Nq = at(qq, fq)
            return np.abs(Nq / (1.0 + Lq)) - HALF_POWER

        cutoff = np.full(m, np.nan)
        cutoff[q] = 10.0 ** bisect_log_frequency(excess, q, x[i - 1], x[i])
        mar = margins_batch(lambda qq, fq, at=at: at(qq, fq)[0], L, fm)
        for a in (cutoff, peak_db, peak_hz):
            a[~stable] = np.nan
        out[name] = {"stable": stable, "max_real_pole": max_real, "cutoff_hz": cutoff,
                     "peak_db": peak_db, "peak_hz": peak_hz, **mar,
                     **_disk(at, L, fm, stable)}
    return out


def _disk(at: Any, L: np.ndarray, f: np.ndarray, stable: np.ndarray) -> dict[str, np.ndarray]:
    """Balanced disk margins of the m loops (the ends f → 0 and f → ∞ included)."""
    q = np.arange(L.shape[0])
    disk = disk_margins_batch(lambda qq, fq: at(qq, fq)[0], L, f,
                              L_limit=at(q, np.full(q.size, LIMIT_HZ))[0],
                              L_zero=at(q, np.full(q.size, ZERO_HZ))[0])
    for k in DISK_KEYS:
        disk[k][~stable] = np.nan if k == "disk_margin_hz" else 0.0
    return disk


def _evaluate_chunk(values: np.ndarray, J_arm: np.ndarray, controllers: Mapping[str, Any]
                    ) -> dict[str, dict[str, np.ndarray]]:
    parts = [evaluate_loops(values[a:a + CHUNK], J_arm[a:a + CHUNK], controllers)
             for a in range(0, values.shape[0], CHUNK)]
    return {name: {k: np.concatenate([p[name][k] for p in parts]) for k in parts[0][name]}
            for name in controllers}


def evaluate_samples(samples: PlantSamples | np.ndarray, controllers: Mapping[str, Any],
                     J_arm: Sequence[float] = (0.0,), *, workers: int = 1, client: Any = None,
                     tasks: int | None = None, progress: Any = None) -> pd.DataFrame:
    """Cut-off, peak, margins and stability of every controller on every sample and J_arm.

    Parameters
    ----------
    samples : PlantSamples or numpy.ndarray
        The plants ((n, 7) parameters).
    controllers : mapping name -> controller
        Controllers of :mod:`sysid.controllers` (designed on the nominal plant: they do not
        change with the sample).
    J_arm : sequence of float
        Arm inertias, kg·m² (≥ 0).
    workers : int, default 1
        Local worker processes (the plants are split into ``tasks`` parts).
    client : distributed.Client, optional
        A Dask cluster to run the parts on instead (:mod:`sysid.fleet.executors`).
    tasks : int, optional
        Number of parts (default: one per worker, 4 per Dask worker).
    progress : callable, optional
        Called with (parts done, parts) as parts finish.

    Returns
    -------
    pandas.DataFrame
        One row per (sample, controller, J_arm), columns :data:`COLUMNS`; ``sample`` is the
        row of ``samples``.

    Examples
    --------
    >>> from sysid.analysis import controller_metrics
    >>> from sysid.controllers import ClassicalPosition
    >>> from sysid.system.model import SteeringModel
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> k = ClassicalPosition.from_gains(EPAS_GAINS)
    >>> s = PlantSamples(np.array([list(EPAS.as_dict().values())]), EPAS)
    >>> df = evaluate_samples(s, {"classical": k})
    >>> one = controller_metrics(SteeringModel(EPAS), k).cutoff_hz
    >>> bool(df["stable"].iloc[0]), bool(abs(df["cutoff_hz"].iloc[0] - one) < 1e-9 * one)
    (True, True)
    """
    values = samples.values if isinstance(samples, PlantSamples) else np.asarray(samples, float)
    if values.ndim != 2 or values.shape[1] != len(NAMES):
        raise ParameterError(f"samples: expected (n, {len(NAMES)}) parameters, got shape "
                             f"{values.shape}")
    J = np.asarray(J_arm, dtype=float).reshape(-1)
    if J.size == 0 or not np.all(np.isfinite(J) & (J >= 0)):
        raise ParameterError(f"J_arm: expected finite values >= 0 kg*m^2, got {list(J)}")
    if not controllers:
        raise ParameterError("controllers: expected at least one controller")
    n = values.shape[0]
    # loops ordered sample-major: loop = sample * len(J) + j
    V = np.repeat(values, J.size, axis=0)
    JJ = np.tile(J, n)
    from sysid.fleet.executors import map_parts

    parts = max(1, int(tasks) if tasks else (4 * len(client.scheduler_info()["workers"])
                                              if client is not None else int(workers)))
    parts = min(parts, V.shape[0])
    bounds = np.linspace(0, V.shape[0], parts + 1).astype(int)
    args = [(V[a:b], JJ[a:b], dict(controllers)) for a, b in zip(bounds[:-1], bounds[1:],
                                                                  strict=True)]
    results = map_parts(_evaluate_chunk, args, workers=workers, client=client,
                        progress=progress)
    frames = []
    for name in controllers:
        cols = {k: np.concatenate([res[name][k] for res in results]) for k in results[0][name]}
        frames.append(pd.DataFrame({"sample": np.repeat(np.arange(n), J.size),
                                    "controller": name, "J_arm": JJ, **cols}))
    df = pd.concat(frames, ignore_index=True)
    df["stable"] = df["stable"].astype(bool)
    return df[list(COLUMNS)]


def summarize(table: pd.DataFrame, nominal: pd.DataFrame | None = None, *,
              quantiles: tuple[float, float] = (0.05, 0.95)) -> pd.DataFrame:
    """Per controller and J_arm: the median and quantiles of each metric, the probability of
    instability and the worst case with the sample that causes it.

    Quantiles of cut-off and peak are over the stable samples (an unstable loop has none);
    ``p_unstable`` is the fraction of unstable samples, ``worst_sample`` the sample with the
    largest closed-loop real part (``worst_max_real_pole``), ``lowest_cutoff_sample`` the
    stable sample of the lowest cut-off. With ``nominal`` (the table of the nominal plant,
    one sample) its values are given beside them (``<metric>_nominal``).

    Returns
    -------
    pandas.DataFrame
        One row per (controller, J_arm), controllers in their order of appearance.
    """
    lo, hi = quantiles
    rows = []
    for (name, j), g in table.groupby(["controller", "J_arm"], sort=False):
        row: dict[str, Any] = {"controller": name, "J_arm": float(j), "samples": len(g)}
        for k in METRICS:
            v = g[k].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            row[f"{k}_median"] = float(np.median(v)) if v.size else math.nan
            row[f"{k}_q{round(100 * lo):02d}"] = float(np.quantile(v, lo)) if v.size else math.nan
            row[f"{k}_q{round(100 * hi):02d}"] = float(np.quantile(v, hi)) if v.size else math.nan
        row["p_unstable"] = float(1.0 - g["stable"].mean())
        w = int(np.argmax(g["max_real_pole"].to_numpy()))
        row["worst_max_real_pole"] = float(g["max_real_pole"].iloc[w])
        row["worst_sample"] = int(g["sample"].iloc[w])
        c = g["cutoff_hz"].to_numpy(dtype=float)
        ok = np.isfinite(c)
        row["lowest_cutoff_sample"] = int(g["sample"].to_numpy()[ok][np.argmin(c[ok])]) \
            if ok.any() else None
        if nominal is not None:
            nom = nominal[(nominal["controller"] == name) & (nominal["J_arm"] == j)]
            for k in (*METRICS, "stable"):
                row[f"{k}_nominal"] = nom[k].iloc[0] if len(nom) else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


@dataclass(frozen=True, eq=False)
class SampledComparison:
    """The controllers on plants drawn from the fitted distribution (:func:`compare_samples`).

    Attributes
    ----------
    distribution : PlantDistribution
    samples : PlantSamples
    table : pandas.DataFrame
        Per sample, controller and J_arm (:data:`COLUMNS`).
    nominal : pandas.DataFrame
        The same for the nominal plant (sample 0 of one).
    summary : pandas.DataFrame
        :func:`summarize` of ``table`` with the nominal values beside.
    """

    distribution: PlantDistribution
    samples: PlantSamples
    table: pd.DataFrame
    nominal: pd.DataFrame
    summary: pd.DataFrame

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the distribution, the sampling and the summary rows."""
        return {"distribution": self.distribution.summary(),
                "samples": len(self.samples), "seed": self.samples.seed,
                "summary": self.summary.to_dict(orient="records")}


def compare_samples(distribution: PlantDistribution, controllers: Mapping[str, Any],
                    J_arm: Sequence[float], *, n: int = 500, seed: int | None = 0,
                    workers: int = 1, client: Any = None, progress: Any = None
                    ) -> SampledComparison:
    """Draw ``n`` plants and evaluate every controller on them and on the nominal plant.

    Examples
    --------
    >>> from sysid.controllers import TorquePI
    >>> from sysid.system.presets import EPAS, EPAS_GAINS
    >>> d = PlantDistribution(EPAS, ("c_tb",), np.array([[0.0]]))
    >>> r = compare_samples(d, {"pi": TorquePI.from_gains(EPAS_GAINS)}, [0.0], n=20)
    >>> s = r.summary.iloc[0]
    >>> bool(s["cutoff_hz_median"] == s["cutoff_hz_nominal"]), float(s["p_unstable"])
    (True, 0.0)
    """
    samples = distribution.sample(n, seed=seed)
    table = evaluate_samples(samples, controllers, J_arm, workers=workers, client=client,
                             progress=progress)
    nominal_s = PlantSamples(np.array([[getattr(distribution.nominal, k) for k in NAMES]]),
                             distribution.nominal)
    nominal = evaluate_samples(nominal_s, controllers, J_arm)
    return SampledComparison(distribution, samples, table, nominal, summarize(table, nominal))
