"""The fleet report's computation (sysid.report.fleet) and its PDF: counts, verdicts,
robust bands by hand (the batch's outlier rule), limits files (the batch's parser),
malformed tables, mixed systems."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from sysid.errors import ParameterError
from sysid.fleet.limits import Limits, flag_outliers, read_limits
from sysid.report import fleet
from tests.sysid.fleet.fleet_data import (
    C_TB_HIGH,
    ERRORS,
    FIT_FAILED,
    J_S_HIGH,
    K_TB_OUTLIER,
    LIMITS,
    LIMITS_TOML,
    NRMSE_BAD,
    fleet_table,
)


@pytest.fixture(scope="module")
def table():
    return fleet_table()


@pytest.fixture(scope="module")
def content(table):
    return fleet.compute_fleet(table, LIMITS, sources={"table": "results.parquet",
                                                       "limits": "limits.toml"})


def test_robust_band_by_hand():
    b = fleet.robust_band([10.0, 12.0, 11.0, 50.0, 9.0, np.nan])
    # sorted finite: 9 10 11 12 50 -> median 11; |x - 11| = 2 1 0 1 39 -> MAD 1
    assert (b.median, b.mad, b.n) == (11.0, 1.0, 5)
    # the batch's rule: |0.6745 (x - median) / MAD| > 3.5
    assert b.lo == pytest.approx(11.0 - 3.5 / 0.6745, rel=1e-12)
    assert b.hi == pytest.approx(11.0 + 3.5 / 0.6745, rel=1e-12)
    assert b.z(50.0) == pytest.approx(0.6745 * 39.0, rel=1e-12)
    assert b.sigma == pytest.approx(1 / 0.6745, rel=1e-12)
    assert math.isnan(fleet.robust_band([np.nan]).median)


@pytest.mark.parametrize("seed", range(5))
def test_band_bounds_are_where_the_batch_flags(seed):
    """One rule: a value is flagged by sysid.fleet.limits.flag_outliers exactly when it
    lies outside the robust band the report draws."""
    rng = np.random.default_rng(seed)
    x = np.concatenate([rng.normal(100.0, 2.0, 40), rng.normal(100.0, 12.0, 8)])
    t = pd.DataFrame({"ok": [True] * x.size, "system": ["epas"] * x.size, "c_tb": x})
    flagged = flag_outliers(t, parameters=("c_tb",))["outlier"].to_numpy(bool)
    b = fleet.robust_band(x)
    np.testing.assert_array_equal(flagged, (x < b.lo) | (x > b.hi))
    assert flagged.any()


def test_the_test_tables_outliers_are_the_batchs():
    """The planted ``outlier`` column (written out in fleet_data) is what the batch's own
    flag_outliers gives for the same rows, with and without a pass column."""
    for with_pass in (False, True):
        t = fleet_table(with_pass=with_pass)
        got = flag_outliers(t.drop(columns=["outlier", "outlier_params"]))
        pd.testing.assert_series_equal(got["outlier"], t["outlier"])
        assert got["outlier_params"].tolist() == t["outlier_params"].tolist()
    t = fleet_table()
    assert set(t.loc[t["outlier"], "order"]) >= {C_TB_HIGH, J_S_HIGH, K_TB_OUTLIER}


def test_limits_bounds_and_bad_limits(tmp_path):
    lim = Limits.from_dict(LIMITS)
    assert (lim.parameters["c_tb"].lo, lim.parameters["c_tb"].hi) == pytest.approx((144, 176))
    assert (lim.parameters["J_s"].lo, lim.parameters["J_s"].hi) == pytest.approx((0.030, 0.038))
    assert lim.max_nrmse == 0.15 and lim.system == "epas"
    assert fleet.limits_from(LIMITS) == lim and fleet.limits_from(lim) is lim
    path = tmp_path / "limits.toml"
    path.write_text(LIMITS_TOML)
    assert read_limits(path) == lim
    bad = [{"limits": {"c_tb": {"nominal": 160.0, "rel_tol": 0.1, "abs_tol": 1.0}}},
           {"limits": {"c_tb": {"nominal": 160.0}}},
           {"limits": {"c_tb": {"nominal": 160.0, "rel_tol": -0.1}}},
           {"limits": {"stiffness": {"nominal": 1.0, "rel_tol": 0.1}}},
           {"limits": {"c_tb": {"nominal": "high", "rel_tol": 0.1}}},
           {"limits": {"c_tb": {"nominal": True, "rel_tol": 0.1}}},
           {"max_nrmse": 0.0}, {"max_nrmse": "0.1"}, {"system": "car"}, {"maxnrmse": 0.1},
           {"require_ok": "yes"}]
    for doc in bad:
        with pytest.raises(ParameterError):
            fleet.limits_from(doc)
    path.write_text("[limits.c_tb\nnominal = 1")
    with pytest.raises(ParameterError, match="cannot parse") as exc:
        read_limits(path)
    assert "\n" not in str(exc.value)


def test_counts(content):
    c = content.counts
    assert c["logs"] == 60 and c["errors"] == 2 and c["fit_failed"] == 1 and c["ok"] == 57
    # fail: c_tb high, J_s high, NRMSE of G33, the failed fit; pass: the other ok rows
    assert c["fail"] == 4 and c["pass"] == 57 - 3 and c["pass_unknown"] == 2
    assert c["outliers"] == int(fleet_table()["outlier"].sum())
    assert content.system == "epas" and content.verdict_source == "limits"
    assert content.parameters == ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")  # i_mot fixed
    assert content.time_span == (1.7e9, 1.7e9 + 59 * 3600.0)
    assert dict(content.error_types) == {"LogFormatError": 1, "MissingSignalError": 1}
    json.dumps(content.summary())


def test_verdicts_name_what_fails(table):
    t = fleet.check_fleet_table(table)
    v = fleet.row_verdicts(t, LIMITS)
    by_order = dict(zip(t["order"], zip(v["pass"], v["failing"], strict=True), strict=True))
    assert by_order[C_TB_HIGH] == (False, ("c_tb",))
    assert by_order[J_S_HIGH] == (False, ("J_s",))
    assert by_order[NRMSE_BAD] == (False, ("nrmse",))
    assert by_order[FIT_FAILED] == (False, ("ok",))
    assert by_order[K_TB_OUTLIER] == (True, ())  # an outlier, but k_tb has no limit
    for k in ERRORS:
        assert by_order[k] == (None, ())
    # the same pass/failing as the batch's apply_limits
    from sysid.fleet.limits import apply_limits
    batch = apply_limits(t, Limits.from_dict(LIMITS))
    assert v["pass"].tolist() == batch["pass"].tolist()
    assert [",".join(f) for f in v["failing"]] == batch["failing"].tolist()
    why = dict(zip(t["order"], v["reasons"], strict=True))
    assert why[NRMSE_BAD] == ("nrmse_G33 = 0.31 > 0.15",)


def test_failure_rows_in_order_with_first_reason(content):
    f = content.failures
    assert list(f["order"]) == sorted([C_TB_HIGH, J_S_HIGH, NRMSE_BAD, FIT_FAILED, *ERRORS])
    kinds = dict(zip(f["order"], f["kind"], strict=True))
    assert kinds[5] == kinds[50] == "error" and kinds[FIT_FAILED] == "fit failed"
    assert kinds[C_TB_HIGH] == "out of limits"
    reason = dict(zip(f["order"], f["reason"], strict=True))
    assert reason[C_TB_HIGH] == "c_tb = 185 outside 144..176 N*m/rad"
    assert reason[5].startswith("LogFormatError: unit_005.mcap: truncated")
    assert reason[FIT_FAILED] == "fit failed its checks: coherence below 0.5 over 40 % of the band"


def test_outlier_rows_with_robust_z(table, content):
    o = content.outliers
    assert set(o["order"]) == set(fleet.check_fleet_table(table).query("outlier")["order"])
    fitted = table[table["ok"].map(lambda v: v is not None)]  # the batch's population
    med = float(np.median(fitted["c_tb"]))
    mad = float(np.median(np.abs(fitted["c_tb"] - med)))
    detail = o.set_index("order").loc[C_TB_HIGH, "detail"]
    assert detail == f"c_tb = 185 (z = {0.6745 * (185.0 - med) / mad:+.1f})"


def test_table_pass_column_used_without_limits_and_checked_with_them():
    t = fleet_table(with_pass=True)
    c = fleet.compute_fleet(t)
    assert c.verdict_source == "table" and (c.counts["pass"], c.counts["fail"]) == (54, 4)
    assert c.counts["pass_unknown"] == 2
    t.loc[t["order"] == 3, "pass"] = False  # disagrees with the limits
    c2 = fleet.compute_fleet(t, LIMITS)
    assert any("disagrees" in n and "unit_003.mcap" in n for n in c2.notes)
    c3 = fleet.compute_fleet(fleet_table())
    assert c3.verdict_source is None and c3.counts["pass"] is None
    assert list(c3.failures["kind"]) == ["error", "fit failed", "error"]


def test_all_rows_failed():
    t = fleet_table()
    t["ok"] = None
    for p in fleet.FLEET_PARAMETERS:
        t[p] = np.nan
    c = fleet.compute_fleet(t, LIMITS)
    assert c.counts["ok"] == 0 and c.counts["errors"] == 60 and c.parameters == ()
    assert len(c.failures) == 60 and any("No log was fitted" in n for n in c.notes)


def test_mixed_systems_refused_or_selected():
    t = pd.concat([fleet_table(), fleet_table(system="ffb").assign(
        order=lambda d: d["order"] + 60)], ignore_index=True)
    with pytest.raises(ParameterError, match="mixes systems: epas .*ffb"):
        fleet.compute_fleet(t)
    c = fleet.compute_fleet(t, system="ffb")
    # the ffb rows; the error rows name no system and are left out of a mixed table
    assert c.system == "ffb" and c.counts["logs"] == 58
    assert any("another system" in n for n in c.notes)
    with pytest.raises(ParameterError, match="limits are for system 'epas'"):
        fleet.compute_fleet(fleet_table(system="ffb"), LIMITS)
    # the limits' system selects the rows
    assert fleet.compute_fleet(t, LIMITS).system == "epas"


@pytest.mark.parametrize("change, message", [
    (lambda t: t.drop(columns=["c_tb", "ok"]), "missing column.*ok.*c_tb"),
    (lambda t: t.iloc[:0], "no rows"),
    (lambda t: t.assign(order=0), "duplicate"),
    (lambda t: t.assign(ok="maybe"), "column 'ok'"),
    (lambda t: t.assign(c_tb="stiff"), "column 'c_tb'"),
])
def test_malformed_tables(table, change, message):
    with pytest.raises(ParameterError, match=message):
        fleet.check_fleet_table(change(table))


def test_csv_and_parquet_read_the_same(tmp_path, table):
    table.to_parquet(tmp_path / "t.parquet")
    table.to_csv(tmp_path / "t.csv", index=False)
    a = fleet.read_fleet_table(tmp_path / "t.parquet")
    b = fleet.read_fleet_table(tmp_path / "t.csv")
    cols = ["order", "file", "ok", "outlier", "outlier_params", "system", *fleet.FLEET_PARAMETERS]
    pd.testing.assert_frame_equal(a[cols], b[cols], check_dtype=False)
    assert list(a["order"]) == list(range(60))
    pd.testing.assert_frame_equal(fleet.check_fleet_table(a), a)
    (tmp_path / "bad.parquet").write_bytes(b"not parquet")
    with pytest.raises(ParameterError, match="bad.parquet: not a readable parquet"):
        fleet.read_fleet_table(tmp_path / "bad.parquet")
    with pytest.raises(ParameterError, match=r"\.parquet or \.csv"):
        fleet.read_fleet_table(tmp_path / "t.xlsx")


def test_pages_titles_and_the_title_page_counts(content):
    """The pages as drawn (the PDF itself, its text, is checked by the CLI test)."""
    import matplotlib
    from matplotlib.table import Table

    from sysid.plots.fleet import FLEET_PAGES, ROWS_PER_PAGE, fleet_title_page
    from sysid.plots.pages import REPORT_RC

    with matplotlib.rc_context(dict(REPORT_RC)):
        figs = []
        for build in FLEET_PAGES:
            out = build(content)
            figs += out if isinstance(out, list) else [out]
        title = fleet_title_page(content)
    titles = [f.texts[0].get_text() for f in figs]
    n_pages = (1 + 1 + len(content.parameters) + math.ceil(len(content.failures) / ROWS_PER_PAGE)
               + math.ceil(len(content.outliers) / ROWS_PER_PAGE))
    assert len(titles) == n_pages == 10
    assert titles[0] == "Fleet report - EPAS, 60 logs"
    assert titles[2:8] == [f"Control chart {p} - EPAS" for p in content.parameters]
    assert titles[8] == "Failures - EPAS, 6 of 60 logs"
    cells = {}
    for table in title.findobj(Table):
        d = table.get_celld()
        cells.update({d[(r, 0)].get_text().get_text(): d[(r, 1)].get_text().get_text()
                      for (r, c) in d if c == 0 and (r, 1) in d})
    assert cells["logs"] == "60" and cells["ok fits"] == "57  (95 %)"
    assert cells["errors (not fitted)"] == "2  (3 %)" and cells["fail"] == "4  (7 %)"
    # outliers: the planted c_tb, J_s and k_tb units (|z| > 3.5), nothing of the bulk
    assert cells["pass"] == "54  (90 %)" and cells["outliers"] == "3  (5 %)"
    assert cells["time span"].replace("\n", " ") == (
        "2023-11-14 22:13:20 UTC to 2023-11-17 09:13:20 UTC")


def test_require_ok_false_lets_a_failed_fit_pass_on_its_limits(table):
    lim = {**LIMITS, "require_ok": False}
    t = fleet.check_fleet_table(table)
    v = fleet.row_verdicts(t, lim).set_index(t["order"])
    assert v.loc[FIT_FAILED, "pass"] is True and v.loc[C_TB_HIGH, "failing"] == ("c_tb",)
    with pytest.raises(ParameterError, match="require_ok"):
        fleet.limits_from({"require_ok": "yes"})
