"""The one reader and normalizer of batch tables (sysid.fleet.store) and read-only limits."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pandas as pd
import pytest

from sysid.errors import LogFormatError, ParameterError
from sysid.fleet import Limits
from sysid.fleet.store import normalize, read_raw_table, read_table, write_table


def _rows() -> pd.DataFrame:
    return pd.DataFrame({
        "file": ["b.mcap", "a.mcap", "c.mcap"], "order": [1.0, 0.0, 2.0],
        "hash": ["h1", "h0", ""], "ok": [True, "false", None], "c_tb": ["160.5", 150, None],
        "error": ["", None, "LogFormatError: truncated"], "reasons": [None, "NRMSE", ""],
        "outlier": [0, 1, ""], "extra": ["x", "y", "z"]})


def test_normalize_reads_every_spelling_of_the_schema():
    t = normalize(_rows())
    # schema columns in schema order, others after, as they are
    assert list(t.columns) == ["order", "file", "hash", "ok", "error", "c_tb", "reasons",
                               "outlier", "extra"]
    assert t["order"].dtype == np.int64 and t["order"].tolist() == [1, 0, 2]
    assert t["ok"].tolist() == [True, False, None]
    assert t["c_tb"].dtype == np.float64
    np.testing.assert_array_equal(t["c_tb"], [160.5, 150.0, np.nan])
    assert t["hash"].tolist() == ["h1", "h0", None]  # "" is absent: None
    assert t["error"].tolist() == [None, None, "LogFormatError: truncated"]
    assert t["reasons"].tolist() == ["", "NRMSE", ""]  # the texts are "" when empty
    assert t["outlier"].dtype == bool and t["outlier"].tolist() == [False, True, False]
    pd.testing.assert_frame_equal(normalize(t), t)  # applying it twice changes nothing


@pytest.mark.parametrize("column, value, message", [
    ("ok", "maybe", "column 'ok': expected true/false or empty, got 'maybe' \\(row 2\\)"),
    ("outlier", 7, "column 'outlier'"),
    ("c_tb", "stiff", "column 'c_tb': expected numbers"),
    ("order", 1.5, "column 'order': expected integers"),
])
def test_strict_refuses_what_the_lenient_reads_as_missing(column, value, message):
    t = _rows()
    t.loc[2, column] = value
    with pytest.raises(ParameterError, match=message):
        normalize(t, strict=True)
    if column != "order":  # the lenient reading keeps the row, the value missing
        lenient = normalize(t)
        assert lenient.loc[2, column] in (None, True) or np.isnan(lenient.loc[2, column])


def test_csv_and_parquet_read_back_the_same_table(tmp_path):
    t = normalize(_rows().drop(columns="extra"))
    for name in ("t.csv", "t.parquet"):
        write_table(t, tmp_path / name)
        pd.testing.assert_frame_equal(read_table(tmp_path / name), t)
    raw = read_raw_table(tmp_path / "t.csv")  # as stored: text stays text
    assert raw.loc[2, "hash"] == "" and raw["c_tb"].dtype == np.float64


def test_unreadable_and_incomplete_tables_are_log_format_errors(tmp_path):
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"not parquet")
    with pytest.raises(LogFormatError, match="bad.parquet: not a readable parquet table"):
        read_table(bad)
    pd.DataFrame({"order": [0], "file": ["a"]}).to_csv(tmp_path / "t.csv", index=False)
    with pytest.raises(LogFormatError, match="not a batch table \\(no column hash\\)"):
        read_table(tmp_path / "t.csv")
    with pytest.raises(FileNotFoundError):
        read_table(tmp_path / "missing.csv")


def test_limits_parameters_are_read_only():
    given = {"limits": {"c_tb": {"nominal": 160.0, "rel_tol": 0.1}}}
    lim = Limits.from_dict(given)
    with pytest.raises(TypeError):
        lim.parameters["J_s"] = lim.parameters["c_tb"]  # type: ignore[index]
    params = {"c_tb": lim.parameters["c_tb"]}
    direct = Limits(params)
    params.clear()  # the caller's dict stays theirs
    assert list(direct.parameters) == ["c_tb"]
    with pytest.raises(TypeError):
        direct.parameters["c_tb"] = None  # type: ignore[index]
    for back in (pickle.loads(pickle.dumps(lim)), copy.deepcopy(lim)):
        assert back == lim and back.to_dict() == lim.to_dict()
        with pytest.raises(TypeError):
            back.parameters["c_tb"] = None  # type: ignore[index]
    # everything that reads them still works
    assert lim.failing({"ok": True, "system": "epas", "c_tb": 190.0}) == ["c_tb"]
    assert Limits.from_dict(lim.to_dict()) == lim
