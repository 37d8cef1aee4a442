"""The fit's statistics: error bars per route, the "logs disagree" test, what correlations mean."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

import sysid
from sysid.identification.fitter import DISAGREE_ALPHA
from sysid.identification.pipeline import fit_logs
from tests.sysid.identification.coverage_harness import ROUTES, disagreement_trial, trial

DATASETS = Path(sysid.__file__).parents[1] / "datasets"


@pytest.fixture(scope="module")
def epas_shipped():
    logs = [sysid.estimate(sysid.load(p)) for p in sorted(DATASETS.glob("epas_*.mcap"))]
    return fit_logs(logs)


@pytest.mark.slow
@pytest.mark.parametrize("route", ROUTES)
def test_error_bars_cover_the_truth_on_every_route(route):
    """Nominal 95 %; 12 seeds (about 24 independent draws: a seed's parameters move
    together), so the binomial 3σ band is ±0.13: fail below 0.82 or at 1.0 only if
    the bars were far too wide (every one of ≥ 72 z-scores inside ±1.5)."""
    z = np.array([(est - truth) / se for seed in range(500, 512)
                  for _, est, se, truth in trial(route, seed)])
    cover = np.mean(np.abs(z) <= 1.96)
    assert 0.82 <= cover, (route, cover)
    assert np.mean(np.abs(z) <= 1.5) < 1.0, (route, "error bars far too wide")


@pytest.mark.slow
def test_logs_disagree_fires_on_different_plants_and_rarely_on_one():
    """Stated false-alarm rate at most 1 %: over 8 pairs of one plant, 2 or more alarms
    would have probability 0.3 %; logs of plants 10 % apart in c_tb are hundreds of σ apart."""
    same = sum(disagreement_trial(seed) for seed in range(700, 708))
    assert same <= 1, same
    assert all(disagreement_trial(seed, c_tb_ratio=1.1) for seed in range(700, 703))


@pytest.mark.slow
def test_no_disagreement_on_the_shipped_logs_of_one_plant(epas_shipped):
    from scipy.stats import chi2

    c = epas_shipped.diagnostics.consistency
    assert c.untested is None and c.dof == 1 and c.alpha == DISAGREE_ALPHA
    assert c.p_value >= DISAGREE_ALPHA and not c.disagree
    assert not any(w.startswith("the logs disagree") for w in epas_shipped.warnings)
    logs = sorted(c.per_log)
    assert logs == sorted(p.name for p in DATASETS.glob("epas_*.mcap"))
    # the statistic by hand: per parameter, two logs, Q = (ln x_a - ln x_b)^2 / (s_a^2 + s_b^2)
    (a, b), s = logs, c.per_log_log_stderr
    p_each = {}
    for n, v in c.parameters.items():
        q = math.log(c.per_log[a][n] / c.per_log[b][n]) ** 2 / (s[a][n] ** 2 + s[b][n] ** 2)
        assert v.chi2 == pytest.approx(q, rel=1e-9)
        assert v.p_value == pytest.approx(chi2.sf(q, 1), rel=1e-9)
        p_each[n] = chi2.sf(q, 1)
    assert len(p_each) == 6
    assert c.p_value == pytest.approx(min(1.0, 6 * min(p_each.values())), rel=1e-9)
    assert c.largest.parameter == max(p_each, key=lambda n: c.parameters[n].chi2)
    assert set(c.largest.logs) == set(logs)
    # the summary writes the same test as plain containers
    assert epas_shipped.summary()["consistency"]["largest"]["parameter"] == c.largest.parameter


@pytest.mark.slow
def test_correlation_notes_say_which_combination_is_fixed(epas_shipped):
    """A pair that moves together (the shipped EPAS log: b_s and b_p, the low-frequency
    line fixes their total) is named with its combination (ratio for ρ > 0, product for
    ρ < 0, in log-parameters) and that combination's standard error, as the covariance
    gives it."""
    r = epas_shipped
    assert r.correlated
    a, b = r.correlated[0]
    C = r.log_covariance()
    i, j = r.free.index(a), r.free.index(b)
    rho = C[i, j] / math.sqrt(C[i, i] * C[j, j])
    assert abs(rho) > 0.99
    note = next(n for n in r.diagnostics.notes if n.startswith(f"{a} and {b}"))
    combo = f"{b}/{a}" if rho > 0 else f"{a}·{b}"
    assert f"{combo} is identified to" in note
    assert not any(w.startswith(f"{a} and {b}") for w in r.warnings)  # both are usable
    sd_combo = math.sqrt(C[i, i] + C[j, j] - 2 * math.copysign(1.0, rho) * C[i, j])
    stated = float(re.search(r"is identified to ([0-9.eE+-]+) %", note).group(1)) / 100
    assert stated == pytest.approx(sd_combo, rel=0.05)  # printed to two digits
    # the least identified combination is the covariance's top eigenvector
    ident = r.diagnostics.identifiability
    w = np.linalg.eigvalsh(C)
    assert ident.names == r.free
    assert ident.least.stderr == pytest.approx(math.sqrt(w[-1]), rel=1e-6)
    assert ident.best.stderr == pytest.approx(math.sqrt(max(w[0], 0.0)), rel=1e-3)
    assert ident.text in r.diagnostics.notes  # printed, since a pair is correlated


@pytest.mark.slow
def test_shipped_fits_cover_their_truth(epas_shipped):
    """The shipped EPAS logs: every parameter within 3 σ of the manifest's truth."""
    import tomllib

    truth = tomllib.loads((DATASETS / "manifest.toml").read_text())["files"][
        "epas_open_loop_p11_bundled_zstd.mcap"]["parameters"]
    for n in epas_shipped.free:
        z = (epas_shipped.values[n] - truth[n]) / epas_shipped.stderr[n]
        assert abs(z) < 3.0, (n, z)
