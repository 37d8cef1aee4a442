"""The fit's options in (FitSettings, keywords laid over them) and its diagnostics out."""

import dataclasses
import math

import numpy as np
import pytest

from sysid.errors import ParameterError
from sysid.identification import FitData, FitDiagnostics, FitSettings, MassDamper, fit
from sysid.identification.diagnostics import Candidate

M, B = 2.0, 3.0
F = np.linspace(0.5, 5.0, 60)


def _data(seed=1, noise=0.01, source="md.mcap"):
    rng = np.random.default_rng(seed)
    H = 1.0 / (M * 2j * np.pi * F + B)
    H = H * (1 + noise * (rng.standard_normal(F.size) + 1j * rng.standard_normal(F.size)))
    return FitData.from_arrays(F, {"v": H}, excited_band_hz=(0.5, 5.0), source=source)


@pytest.fixture(scope="module")
def two_logs():
    """A joint fit of two noisy logs of one mass-damper."""
    return fit([_data(1, source="a.mcap"), _data(2, source="b.mcap")],
               model=MassDamper.create(), n_random=8)


# -- options in ------------------------------------------------------------------------------
def test_settings_are_frozen_and_hold_the_documented_defaults():
    s = FitSettings()
    assert (s.band, s.weighting, s.min_coherence, s.min_points, s.n_random, s.seed,
            s.max_nfev, s.system, s.method, s.noise) == (None, None, 0.2, None, 256, 0, 80,
                                                          None, None, "auto")
    assert s.resolved_noise == "hac" and FitSettings(noise="frf").resolved_noise == "frf"
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.n_random = 0
    assert FitSettings(band=[1, 4]).band == (1.0, 4.0)


def test_keywords_are_laid_over_the_options():
    """A keyword is dataclasses.replace of the options: the same fit either way."""
    data = _data()
    base = FitSettings(n_random=4, seed=7, max_nfev=40)
    by_options = fit(data, model=MassDamper.create(), options=dataclasses.replace(base, seed=3))
    by_keywords = fit(data, model=MassDamper.create(), n_random=4, seed=3, max_nfev=40)
    mixed = fit(data, model=MassDamper.create(), options=base, seed=3)
    assert by_options.values == by_keywords.values == mixed.values
    assert by_options.starts_tried == mixed.starts_tried
    assert by_options.nfev == by_keywords.nfev == mixed.nfev
    assert base.seed == 7  # the options given are not changed
    # an option the result carries, given either way
    assert fit(data, model=MassDamper.create(), n_random=0, system="epas").system == "epas"
    assert fit(data, model=MassDamper.create(),
               options=FitSettings(n_random=0, system="epas")).system == "epas"


def test_unknown_option_names_what_was_expected_and_found():
    data = _data()
    with pytest.raises(ParameterError, match=r"unknown option 'nrandom': expected a field of "
                                             r"FitSettings \(band, .*n_random"):
        fit(data, model=MassDamper.create(), nrandom=0)
    with pytest.raises(ParameterError, match="options: expected a FitSettings, got dict"):
        fit(data, model=MassDamper.create(), options={"n_random": 0})


@pytest.mark.parametrize(("field", "value", "expected"), [
    ("weighting", "bogus", "weighting: expected one of"),
    ("noise", "white", "noise: expected one of"),
    ("band", "wide", r"band: expected \(f0, f1\)"),
    ("band", (1.0, math.inf), r"band: expected finite \(f0, f1\)"),
    ("min_coherence", 1.5, r"min_coherence: expected a number in \[0, 1\]"),
    ("min_coherence", math.nan, r"min_coherence: expected a number in \[0, 1\]"),
    ("n_random", -1, "n_random: expected an integer >= 0"),
    ("n_random", 2.5, "n_random: expected an integer >= 0"),
    ("max_nfev", 0, "max_nfev: expected an integer >= 1"),
    ("min_points", 0, "min_points: expected an integer >= 1"),
    ("seed", True, "seed: expected an integer >= 0"),
    ("system", 3, "system: expected a str or None"),
])
def test_bad_option_values_name_what_was_expected_and_found(field, value, expected):
    with pytest.raises(ParameterError, match=expected) as exc:
        FitSettings(**{field: value})
    assert repr(value) in str(exc.value)  # what was found
    with pytest.raises(ParameterError, match=expected):  # the same through the keywords
        fit(_data(), model=MassDamper.create(), **{field: value})


# -- diagnostics out -------------------------------------------------------------------------
def test_candidates_are_the_local_searches_best_first(two_logs):
    d = two_logs.diagnostics
    assert isinstance(d, FitDiagnostics) and not d.singular
    costs = [c.cost for c in d.candidates]
    assert costs == sorted(costs) and len(costs) <= two_logs.starts_tried
    best = d.candidates[0]
    assert isinstance(best, Candidate) and best.cost == two_logs.cost
    assert np.exp(best.log_values) == pytest.approx(
        [two_logs.values[n] for n in two_logs.free], rel=1e-12)
    assert d.agreement.startswith(f"{two_logs.starts_agreeing} of {two_logs.starts_tried} ")


def test_cost_per_file_is_each_logs_nrmse_and_their_mean_the_cost(two_logs):
    """Unweighted, a log's cost is its NRMSE ‖H(θ) − H_meas‖/‖H_meas‖ (one channel),
    recomputed here from the result's data and model; the joint cost is their mean."""
    d = two_logs.diagnostics
    assert list(d.cost_per_file) == ["a.mcap", "b.mcap"]
    for data in two_logs.data:
        cd = data.get("v")
        by_hand = (np.linalg.norm(two_logs.response("v", cd.freq_hz) - cd.response)
                   / np.linalg.norm(cd.response))
        assert d.cost_per_file[data.source] == pytest.approx(by_hand, rel=1e-9)
    assert np.mean(list(d.cost_per_file.values())) == pytest.approx(two_logs.cost, rel=1e-9)


def test_two_logs_of_one_plant_are_tested_and_agree(two_logs):
    c = two_logs.diagnostics.consistency
    assert c.untested is None and c.dof == 1 and not c.disagree
    assert set(c.per_log) == {"a.mcap", "b.mcap"} and set(c.parameters) == {"m", "b"}
    assert c.p_value == pytest.approx(min(1.0, 2 * min(t.p_value for t in c.parameters.values())))
    assert two_logs.diagnostics.noise_model == "hac"
    one = fit(_data(), model=MassDamper.create(), n_random=0, noise="residual")
    assert one.diagnostics.consistency is None and one.diagnostics.noise_model == "residual"


def test_extra_still_reads_and_warns(two_logs):
    """The mapping of earlier versions: the same contents, read-only, and deprecated."""
    with pytest.warns(DeprecationWarning, match="FitResult.diagnostics"):
        extra = two_logs.extra
    d = two_logs.diagnostics
    assert extra["cost_per_file"] == dict(d.cost_per_file)
    assert extra["noise_model"] == d.noise_model and extra["notes"] == d.notes
    assert extra["consistency"]["p_value"] == d.consistency.p_value
    assert extra["agreement"] == d.agreement and "direct" not in extra
    with pytest.raises(TypeError):
        extra["notes"] = ()
