"""The fleet feature end to end: simulated logs (write_fleet) -> sysid.batch with the
fleet's limits -> ``sysid report --batch ... --limits ...`` in a subprocess -> the PDF
names the planted out-of-tolerance units and the corrupt log."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

import sysid
from sysid.simulation.fleet import write_fleet

N = 8


@pytest.fixture(scope="module")
def fleet(tmp_path_factory) -> tuple[Path, pd.DataFrame, pd.DataFrame]:
    d = tmp_path_factory.mktemp("fleet")
    truth = write_fleet(d, N, 0.05, seed=4, out_of_tolerance=2, corrupt=1, duration_s=20.0,
                        f_start=0.1)
    table = sysid.batch([str(d / f) for f in truth["file"]], d / "results.parquet",
                        workers=1, limits=d / "limits.toml", progress=False)
    return d, truth, table


@pytest.mark.slow
def test_batch_then_report_names_the_planted_units(fleet):
    d, truth, table = fleet
    off = truth.loc[truth["out_of_tolerance"] != "", ["file", "out_of_tolerance"]]
    bad = truth.loc[truth["corrupt"], "file"].tolist()
    assert len(off) == 2 and len(bad) == 1
    # the batch found exactly the planted units (what the report is then given)
    assert table["pass"].tolist() == truth["expected_pass"].tolist()

    out = d / "fleet.pdf"
    proc = subprocess.run([sys.executable, "-m", "sysid.cli", "report", "--batch",
                           str(d / "results.parquet"), "--limits", str(d / "limits.toml"),
                           "-o", str(out), "--json"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file() and out.read_bytes()[:4] == b"%PDF"
    doc = json.loads(proc.stdout)
    assert (doc["counts"]["logs"], doc["counts"]["errors"]) == (N, 1)
    assert (doc["counts"]["pass"], doc["counts"]["fail"]) == (N - 3, 2)
    failures = {f["file"]: f for f in doc["failures"]}
    assert {Path(f).name for f in failures} == {*off["file"], *bad}
    for name, p in zip(off["file"], off["out_of_tolerance"], strict=True):
        f = next(f for k, f in failures.items() if Path(k).name == name)
        assert (f["kind"], f["failing"]) == ("out of limits", p)
    assert next(f for k, f in failures.items() if Path(k).name == bad[0])["error_type"] \
        == "LogFormatError"

    if not shutil.which("pdftotext"):
        pytest.skip("pdftotext not installed: the PDF's text is not checked")
    text = subprocess.run(["pdftotext", "-layout", str(out), "-"], check=True,
                          capture_output=True, text=True).stdout
    lines = text.splitlines()
    for name, p in zip(off["file"], off["out_of_tolerance"], strict=True):
        row = [ln for ln in lines if name in ln and "out of limits" in ln]
        assert row and p in row[0], (name, p)
    assert any(bad[0] in ln and "LogFormatError" in ln for ln in lines), bad[0]
    assert f"Failures - EPAS, 3 of {N} logs" in text
