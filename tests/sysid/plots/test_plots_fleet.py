"""Fleet figures (sysid.plots.fleet): histogram counts, limit lines, the control chart's
robust band computed by hand, exactly the failing/outlier rows highlighted, the edge cases
(all failed, mixed systems, no pass column, NaN columns)."""

from __future__ import annotations

import matplotlib
import matplotlib.dates as mdates
import numpy as np
import pandas as pd
import pytest

from sysid.errors import ParameterError
from sysid.plots import fleet as F
from tests.sysid.fleet.fleet_data import (
    C_TB_HIGH,
    ERRORS,
    FIT_FAILED,
    J_S_HIGH,
    LIMITS,
    NRMSE_BAD,
    fleet_table,
)

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def table():
    return fleet_table()


def _ok(t: pd.DataFrame) -> pd.DataFrame:
    return t[t["ok"].map(lambda v: v is True)]


def _x(collection) -> set[float]:
    return {float(x) for x in np.asarray(collection.get_offsets())[:, 0]}


def test_histogram_counts_are_the_ok_rows_and_limits_are_nominal_pm_tol(table):
    d = F.parameter_histograms(table, LIMITS)
    n_ok = len(_ok(table))
    assert n_ok == 57
    params = ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")  # i_mot fixed: no panel
    assert [k.split(":")[0] for k in d.lines if k.endswith(":hist")] == list(params)
    for p in params:
        assert sum(b.get_height() for b in d.lines[f"{p}:hist"]) == n_ok
        heights = [b.get_height() for b in d.lines[f"{p}:hist"]]
        # equal bins over the range of the ok values
        counts, _ = np.histogram(_ok(table)[p], bins=len(heights))
        np.testing.assert_array_equal(heights, counts)
    for p, (lo, hi, nom) in {"c_tb": (144.0, 176.0, 160.0), "J_s": (0.030, 0.038, 0.034),
                             "b_p": (0.225, 0.375, 0.30)}.items():
        got = [ln.get_xdata()[0] for ln in d.lines[f"{p}:limits"]]
        np.testing.assert_allclose(got, [lo, hi], rtol=1e-12)
        assert d.lines[f"{p}:nominal"][0].get_xdata()[0] == pytest.approx(nom, rel=1e-12)
    assert "b_s:limits" not in d.lines  # no limit for b_s
    np.testing.assert_array_equal(d.lines["c_tb:failing"][0].get_xdata(), [185.0])
    assert list(d.lines["J_s:failing"][0].get_xdata()) == [0.040]
    flagged = table[table["outlier_params"].str.contains("c_tb")]["c_tb"]
    np.testing.assert_array_equal(d.lines["c_tb:outliers"][0].get_xdata(), flagged)


def test_control_chart_band_by_hand_and_highlights(table):
    t = table.assign(start_time=np.nan)  # over the production order
    d = F.control_chart(t, "c_tb", LIMITS)
    ok = _ok(t)
    # the batch's outlier rule: over the fitted rows (ok True or False), |z| > 3.5 with
    # z = 0.6745 (x - median) / MAD
    y = t[t["ok"].map(lambda v: v is not None)]["c_tb"].to_numpy()
    med = float(np.median(y))
    mad = float(np.median(np.abs(y - med)))
    assert d.lines["median"][0].get_ydata()[0] == pytest.approx(med, rel=1e-12)
    got = [ln.get_ydata()[0] for ln in d.lines["mad_band"]]
    np.testing.assert_allclose(got, [med - 3.5 / 0.6745 * mad, med + 3.5 / 0.6745 * mad],
                               rtol=1e-12)
    assert d.lines["mad_band"][0].get_label() == "outlier bounds median ± 3.5/0.6745·MAD"
    flagged = t["outlier_params"].str.split(",").map(lambda n: "c_tb" in n).to_numpy(bool)
    x = t["c_tb"].to_numpy()
    np.testing.assert_array_equal(flagged, (x < got[0]) | (x > got[1]))
    np.testing.assert_allclose([ln.get_ydata()[0] for ln in d.lines["limits"]], [144, 176])
    assert set(d.lines["points"][0].get_xdata()) == set(ok["order"].astype(float))
    assert _x(d.lines["failing"][0]) == {float(C_TB_HIGH)}
    assert _x(d.lines["failing_other"][0]) == {float(J_S_HIGH), float(NRMSE_BAD)}
    c_tb_outliers = t[t["outlier"] & t["outlier_params"].str.split(",").map(
        lambda n: "c_tb" in n)]["order"]
    assert _x(d.lines["outliers"][0]) == set(c_tb_outliers.astype(float)) == {C_TB_HIGH}
    assert _x(d.lines["not_fitted"][0]) == {float(k) for k in (FIT_FAILED, *ERRORS)}
    assert d.axes[0, 0].get_xlabel() == "production order"
    # error bars: one segment per point, ±1 standard error
    segs = d.axes[0, 0].containers[0].lines[2][0].get_segments()
    se = dict(zip(ok["order"], ok["c_tb_se"], strict=True))
    for s in segs:
        assert s[1, 1] - s[0, 1] == pytest.approx(2 * se[s[0, 0]], rel=1e-9)


def test_control_chart_over_start_time_when_every_row_has_one(table):
    d = F.control_chart(table, "J_s", LIMITS)
    assert d.axes[0, 0].get_xlabel() == "start time (UTC)"
    t0 = mdates.date2num(np.datetime64(int(1.7e12 + 3600e3 * J_S_HIGH), "ms"))
    assert list(_x(d.lines["failing"][0])) == pytest.approx([t0], rel=1e-12)
    one_missing = table.copy()
    one_missing.loc[0, "start_time"] = np.nan
    assert F.control_chart(one_missing, "J_s").axes[0, 0].get_xlabel() == "production order"


def test_highlights_from_the_tables_pass_column_without_limits():
    t = fleet_table(with_pass=True)
    m = F.highlight_masks(t, "c_tb")
    checked = t.sort_values("order").reset_index(drop=True)
    assert list(checked["order"][m["failing"]]) == [C_TB_HIGH]
    assert set(checked["order"][m["failing_other"]]) == {J_S_HIGH, NRMSE_BAD}
    d = F.parameter_histograms(fleet_table())  # no limits, no pass column
    assert not [k for k in d.lines if k.endswith((":limits", ":nominal"))]
    assert all(len(d.lines[k][0].get_xdata()) == 0 for k in d.lines if k.endswith(":failing"))


def test_all_rows_failed_draws_a_message():
    t = fleet_table()
    t["ok"] = False
    for p in F.FLEET_PARAMETERS:
        t[p] = np.nan
    d = F.parameter_histograms(t, LIMITS)
    assert "No successful fit among the 60 logs" in d.lines["message"][0].get_text()
    assert "no ok row" in F.control_chart(t, "c_tb").lines["message"][0].get_text()
    rows = F.failures_table(t, LIMITS).lines["rows"][0]
    assert len(rows) == 60 and {r[2] for r in rows} == {"fit failed"}


def test_mixed_systems_are_refused(table):
    mixed = pd.concat([table, fleet_table(system="ffb").assign(order=lambda d: d.order + 60)])
    for draw in (lambda: F.parameter_histograms(mixed), lambda: F.control_chart(mixed, "J_s"),
                 lambda: F.failures_table(mixed), lambda: F.outliers_table(mixed)):
        with pytest.raises(ParameterError, match="mixes systems"):
            draw()
    with pytest.raises(ParameterError, match="unknown parameter"):
        F.control_chart(table, "stiffness")


def test_nan_columns_and_tables(table):
    t = table.assign(c_tb_se=np.nan, nrmse_G23=np.nan, warnings=np.nan)
    d = F.control_chart(t, "c_tb", LIMITS)
    assert len(d.lines["points"][0].get_xdata()) == 57
    rows = F.failures_table(t, LIMITS).lines["rows"][0]
    assert [r[1] for r in rows] == [f"unit_{k:03d}.mcap" for k in
                                    sorted((C_TB_HIGH, J_S_HIGH, NRMSE_BAD, FIT_FAILED, *ERRORS))]
    assert rows[1] == ["10", "unit_010.mcap", "out of limits", "c_tb",
                       "c_tb = 185 outside 144..176 N·m/rad"]
    out = F.outliers_table(t).lines["rows"][0]
    assert [int(r[0]) for r in out] == sorted(t.loc[t["outlier"], "order"])
    none = F.outliers_table(t.assign(outlier=False, outlier_params="")).lines["rows"][0]
    assert none == [["–", "none", "", "", "no unit was flagged as an outlier"]]
