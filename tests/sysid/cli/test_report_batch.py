"""``sysid report --batch``: the fleet report of a batch table; bad input exits 2 with one
line and writes nothing."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sysid.cli import main
from tests.sysid.fleet.fleet_data import (
    C_TB_HIGH,
    ERRORS,
    FIT_FAILED,
    J_S_HIGH,
    LIMITS_TOML,
    NRMSE_BAD,
    fleet_table,
)


def _main(capsys, *argv) -> tuple[int, str, str]:
    """``sysid ARGV`` in this process: (exit code, stdout, stderr)."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def inputs(tmp_path: Path) -> tuple[Path, Path]:
    t = fleet_table()
    # the three limited parameters fitted keep the report short (3 pages of control charts
    # fewer); a limited parameter without a value would fail every unit, as in the batch
    t[["b_s", "k_tb", "J_p"]] = np.nan
    t.to_parquet(tmp_path / "results.parquet")
    (tmp_path / "limits.toml").write_text(LIMITS_TOML)
    return tmp_path / "results.parquet", tmp_path / "limits.toml"


@pytest.mark.slow
def test_batch_report(inputs, tmp_path, capsys):
    table, limits = inputs
    out = tmp_path / "fleet.pdf"
    code, stdout, err = _main(capsys, "report", "--batch", table, "--limits", limits, "-o", out,
                              "--json")
    assert code == 0, err
    doc = json.loads(stdout)
    assert doc["counts"]["logs"] == 60 and doc["counts"]["errors"] == 2
    assert doc["counts"]["fail"] == 4 and doc["system"] == "epas"
    # title, histograms, charts of J_s, c_tb and b_p, failures, outliers
    assert doc["pages"][2:5] == ["Control chart J_s - EPAS", "Control chart c_tb - EPAS",
                                 "Control chart b_p - EPAS"]
    assert len(doc["pages"]) == 7
    assert out.read_bytes()[:4] == b"%PDF"
    if shutil.which("pdftotext"):
        text = subprocess.run(["pdftotext", "-layout", str(out), "-"], check=True,
                              capture_output=True, text=True).stdout
        assert text.count("\f") == 7
        flat = " ".join(text.split())
        for line in ("Fleet report - EPAS, 60 logs", "ok fits 57 (95 %)",
                     "errors (not fitted) 2 (3 %)", "fail 4 (7 %)", "pass 54 (90 %)",
                     "2023-11-14 22:13:20 UTC", "Failures - EPAS, 6 of 60 logs"):
            assert line in flat, line
        for k in (C_TB_HIGH, J_S_HIGH, NRMSE_BAD, FIT_FAILED, *ERRORS):
            assert f"unit_{k:03d}.mcap" in text


def test_bad_table_exits_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "results.csv"
    fleet_table().drop(columns=["ok"]).to_csv(bad, index=False)
    out = tmp_path / "fleet.pdf"
    code, stdout, err = _main(capsys, "report", "--batch", bad, "-o", out)
    assert code == 2 and stdout == ""
    assert err.count("\n") == 1 and "missing column(s) ok" in err
    assert err.startswith("sysid report: error: --batch ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv"]


@pytest.mark.parametrize("case", ["missing", "not parquet", "params too", "limits alone",
                                  "bad limits", "mixed", "output is a dir", "json table"])
def test_bad_input_exits_2_and_writes_nothing(case, inputs, tmp_path, capsys):
    table, limits = inputs
    out = tmp_path / "fleet.pdf"
    argv = ["report", "--batch", str(table), "-o", str(out)]
    if case == "missing":
        argv[2] = str(tmp_path / "nope.parquet")
    elif case == "not parquet":
        (tmp_path / "x.parquet").write_text("order,file\n1,a\n")
        argv[2] = str(tmp_path / "x.parquet")
    elif case == "params too":
        argv += ["--params", str(limits)]
    elif case == "limits alone":
        argv = ["report", "--limits", str(limits), "-o", str(out)]
    elif case == "bad limits":
        limits.write_text("[limits.c_tb]\nnominal = 160.0\n")
        argv += ["--limits", str(limits)]
    elif case == "mixed":
        t = pd.read_parquet(table)
        t2 = t.assign(system=t["system"].where(t["order"] < 30, "ffb"))
        t2.to_parquet(table)
    elif case == "output is a dir":
        out.mkdir()
        argv[-1] = str(out)
    elif case == "json table":
        (tmp_path / "t.json").write_text("{}")
        argv[2] = str(tmp_path / "t.json")
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sysid report: error: "), err
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    if case == "mixed":
        assert "mixes systems" in err and "--system" in err
