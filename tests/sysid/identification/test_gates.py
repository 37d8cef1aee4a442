"""Sanity gates (sysid.identification.gates) and the fit's verdict (FitResult.ok, .reasons)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np
import pytest

import sysid
from sysid.errors import FitError, ParameterError
from sysid.identification import FitData, MassDamper, fit
from sysid.identification.gates import BAND_TOLERANCE, band_excess, check_band, check_system
from sysid.identification.result import NRMSE_LIMIT, REL_STDERR_LIMIT

ROOT = Path(__file__).resolve().parents[3]
EPAS_LOG = ROOT / "datasets" / "epas_open_loop_p11_bundled_zstd.mcap"

M, B = 2.0, 3.0


def _data(f, *, noise=0.01, seed=1, excited=None, source="md.mcap"):
    rng = np.random.default_rng(seed)
    H = 1.0 / (M * 2j * np.pi * f + B)
    H = H * (1 + noise * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)))
    return FitData.from_arrays(f, {"v": H}, excited_band_hz=excited, source=source)


@pytest.fixture(scope="module")
def clean():
    """A MassDamper fit that passes every check (1 % noise, the whole band excited)."""
    return fit(_data(np.linspace(0.5, 5.0, 60), excited=(0.5, 5.0)), model=MassDamper.create())


# -- band_excess / check_band ----------------------------------------------------------------
def test_band_excess_at_the_stated_tolerance():
    low, high = BAND_TOLERANCE
    ex = (1.0, 10.0)
    assert not band_excess((1.0, 10.0), ex)
    assert not band_excess(((1 - low) * 1.0 * (1 + 1e-9), (1 + high) * 10.0 * (1 - 1e-9)), ex)
    assert band_excess(((1 - low) * 1.0 * (1 - 1e-6), 5.0), ex)
    assert band_excess((2.0, (1 + high) * 10.0 * (1 + 1e-6)), ex)
    assert band_excess((50.0, 100.0), (0.106, 18.3))
    assert not band_excess((50.0, 100.0), None)  # unknown excited band: nothing to check
    assert not band_excess((0.5, 20.0), ex, tolerance=(0.5, 1.0))


def test_check_band_names_band_excited_band_and_log_in_one_line():
    good = FitData.from_arrays([1.0, 2.0], {"v": [1.0, 1.0]}, excited_band_hz=(0.1, 120.0),
                               source="/x/good.mcap")
    bad = FitData.from_arrays([1.0, 2.0], {"v": [1.0, 1.0]}, excited_band_hz=(0.12, 18.4),
                              source="/x/epas_run.mcap")
    unknown = FitData.from_arrays([1.0, 2.0], {"v": [1.0, 1.0]}, source="u.csv")
    check_band(None, [bad])
    check_band((0.5, 18.0), [good, bad, unknown])
    check_band((50.0, 100.0), [good, unknown])
    with pytest.raises(FitError) as exc:
        check_band((50.0, 100.0), [good, unknown, bad, bad], label="--band",
                   hint="pass --force to fit anyway")
    msg = str(exc.value)
    assert msg == ("--band 50–100 Hz lies outside the excited band 0.12–18.4 Hz of "
                   "epas_run.mcap; pass --force to fit anyway")
    assert "\n" not in msg


def test_check_band_on_the_shipped_log_detected_band():
    data = sysid.estimate(sysid.load(EPAS_LOG))
    lo, hi = data.excited_band_hz
    assert 0.09 < lo < 0.13 and 17.0 < hi < 19.3  # the sweep runs 0.05–19.3 Hz
    check_band((0.1, 19.0), [data])
    with pytest.raises(FitError, match="lies outside the excited band"):
        check_band((50.0, 100.0), [data])


def test_check_system():
    rec = NS(metadata=NS(system="epas", source="/logs/a.mcap"))
    check_system(None, rec)
    check_system("epas", rec)
    check_system("EPAS", rec)
    check_system("ffb", NS(metadata=NS(system=None, source="bench.csv")))  # nothing recorded
    with pytest.raises(ParameterError) as exc:
        check_system("ffb", rec, label="--system")
    assert str(exc.value) == "--system ffb contradicts the system 'epas' recorded in a.mcap"


def test_check_system_on_the_shipped_log():
    rec = sysid.load(EPAS_LOG)
    check_system("epas", rec)
    with pytest.raises(ParameterError, match="contradicts the system 'epas'"):
        check_system("ffb", rec)


# -- the verdict -----------------------------------------------------------------------------
def test_clean_fit_is_ok(clean):
    assert clean.ok and clean.reasons == ()
    assert max(clean.relative_stderr(n) for n in clean.free) < 0.05
    s = clean.summary()
    assert s["ok"] is True and s["reasons"] == []
    assert not clean.table().startswith("NOT A RESULT")


def test_nrmse_rule(clean):
    just_over = dataclasses.replace(clean, nrmse={"v": NRMSE_LIMIT * 1.01})
    just_under = dataclasses.replace(clean, nrmse={"v": NRMSE_LIMIT * 0.99})
    assert not just_over.ok and just_over.reasons == ("v: NRMSE 0.202 exceeds 0.2",)
    assert just_under.ok
    # a real misfit: a response the model cannot follow
    f = np.linspace(0.5, 5.0, 60)
    H = 1.0 / (M * 2j * np.pi * f + B) * (1 + 0.6 * np.cos(6 * f))
    bad = fit({"v": (f, H)}, model=MassDamper.create())
    assert bad.nrmse["v"] > NRMSE_LIMIT
    assert any(r.startswith("v: NRMSE") for r in bad.reasons)


def test_relative_stderr_rule(clean):
    m = clean.values["m"]
    over = dataclasses.replace(clean, stderr={**clean.stderr, "m": 1.01 * REL_STDERR_LIMIT * m})
    under = dataclasses.replace(clean, stderr={**clean.stderr, "m": 0.99 * REL_STDERR_LIMIT * m})
    inf = dataclasses.replace(clean, stderr={**clean.stderr, "b": math.inf})
    assert over.reasons == ("m: relative standard error 101 % exceeds 100 %",)
    assert under.ok
    assert inf.reasons == ("b is not identifiable (standard error not finite)",)


def test_at_bound_rule():
    f = np.linspace(0.5, 5.0, 60)
    md = MassDamper.create().with_specs(b={"upper": 2.0})  # the truth b = 3 lies beyond
    r = fit(_data(f), model=md)
    assert "b" in r.at_bound
    assert "b ended on a bound of its allowed range" in r.reasons and not r.ok


def test_singular_jacobian_rule(clean):
    """The diagnostics' flag says the Jacobian was singular, not the warnings' wording."""
    n = len(clean.free)
    corr = np.full((n, n), np.nan)
    np.fill_diagonal(corr, 1.0)
    sing = dataclasses.replace(
        clean, stderr={k: (math.inf if k in clean.free else None) for k in clean.values},
        correlation=corr, diagnostics=dataclasses.replace(clean.diagnostics, singular=True))
    assert sing.reasons == ("the Jacobian is singular at the optimum: no parameter is "
                            "identifiable",)  # said once, not once per parameter
    worded = dataclasses.replace(
        clean, warnings=("the Jacobian is singular at the optimum: the parameters are not "
                         "identifiable from these channels",))
    assert worded.ok  # a warning's text is no verdict


def test_a_singular_fit_sets_the_flag():
    """v/F = g/(m s + b) is unchanged when g, m and b are scaled alike: with the gain
    free, ln g - ln m and ln g - ln b are all the data fix, so the Jacobian in
    log-parameters has the null direction (1, 1, 1)."""
    f = np.linspace(0.5, 5.0, 60)
    md = MassDamper.create().with_specs(gain={"fixed": False, "lower": 1e-3, "upper": 1e3})
    r = fit(_data(f, excited=(0.5, 5.0)), model=md, n_random=0)
    assert r.diagnostics.singular and r.diagnostics.identifiability is None
    assert set(r.weakly_identifiable) == {"m", "b", "gain"}
    assert r.reasons == ("the Jacobian is singular at the optimum: no parameter is "
                         "identifiable",)
    # what the data do fix: the ratios, b/m = 3/2 and g/m = 1/2 for the truth m = 2, b = 3
    assert r.values["b"] / r.values["m"] == pytest.approx(B / M, rel=0.02)
    assert r.values["gain"] / r.values["m"] == pytest.approx(1.0 / M, rel=0.02)


def test_band_rule_fires_only_outside_the_excited_band():
    f = np.linspace(0.5, 10.0, 80)
    inside = fit(_data(f, excited=(0.5, 10.0)), model=MassDamper.create(), band=(1.0, 9.0))
    assert inside.ok
    data = _data(f, excited=(0.5, 4.0), source="/logs/short_sweep.mcap")
    forced = fit(data, model=MassDamper.create(), band=(0.5, 10.0))
    assert forced.nrmse["v"] < 0.05  # a fine fit of these data, yet outside the sweep
    assert forced.reasons == ("the fit band 0.5–10 Hz lies outside the excited band 0.5–4 Hz "
                              "of short_sweep.mcap",)
    assert forced.summary()["ok"] is False


def test_band_rule_per_log_in_a_joint_fit():
    """Logs with different excited bands fitted together, each in its own band: ok."""
    a = _data(np.linspace(0.5, 10.0, 80), excited=(0.5, 10.0), source="a")
    b = _data(np.linspace(1.0, 10.0, 80), excited=(1.0, 10.0), seed=2, source="b")
    r = fit([a.select(0.5, 10.0), b.select(1.0, 10.0)], model=MassDamper.create())
    assert r.band_hz[0] == pytest.approx(0.5)
    assert r.ok, r.reasons


def test_table_banner_and_multistart_line(clean):
    bad = dataclasses.replace(clean, nrmse={"v": 0.5}, starts_tried=5, starts_agreeing=1)
    lines = bad.table().splitlines()
    assert lines[0] == "NOT A RESULT — the fit failed its checks:"
    assert lines[1] == "  ! v: NRMSE 0.5 exceeds 0.2"
    ms = [ln for ln in lines if ln.startswith("multistart:")]
    assert ms == ["multistart: only 1 of 5 local searches reached the best cost (cost within "
                  "0.1 %, parameters within 2 %): the optimum was found once, so it may be a "
                  "local minimum"]
    two = dataclasses.replace(clean, starts_tried=5, starts_agreeing=2)
    assert "multistart: 2 of 5 local searches reached the best cost (cost within 0.1 %, " \
           "parameters within 2 %)" in two.table().splitlines()
    assert "starts agree" not in two.table()
