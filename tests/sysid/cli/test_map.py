"""``sysid map``: the drafted map on stdout or in a file, exit statuses 0 / 3 / 2, the input
left alone, and the map passed unchanged to ``sysid fit``."""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import sysid
from sysid.cli import main
from sysid.io.map_draft import draft_signal_map

ROOT = Path(__file__).resolve().parents[3]
DATASETS = ROOT / "datasets"
LOG = DATASETS / "epas_open_loop_p11_per_topic_json_zstd.mcap"
DEG = 180.0 / math.pi


def _run(capsys, *argv) -> tuple[int, str, str]:
    code = main(["map", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


def _foreign_csv(path: Path, signals: pd.DataFrame) -> Path:
    """The known SI signals under names a bench logger might write, in its units."""
    pd.DataFrame({
        "Time": signals.index.to_numpy(),
        "PinionAngle_deg": signals["theta_p"].to_numpy() * DEG,
        "pinion_speed[deg/s]": signals["omega_p"].to_numpy() * DEG,
        "MotTrq_mNm": signals["M_mot"].to_numpy() * 1e3,
        "tbar_torque": signals["M_tb"].to_numpy(),
        "SupplyVoltage": np.full(len(signals), 12.0),
    }).to_csv(path, index=False, float_format="%.17g")
    return path


@pytest.fixture(scope="module")
def known() -> pd.DataFrame:
    return sysid.load(LOG).signals


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_stdout_and_file_hold_the_same_map_exit_0(tmp_path, capsys, known):
    log = _foreign_csv(tmp_path / "bench.csv", known.iloc[:2000])
    before = _digest(log)
    code, out, err = _run(capsys, log)
    assert code == 0 and err == ""
    m = tomllib.loads(out)
    assert m["M_mot"] == {"source": "MotTrq_mNm", "scale": 1e-3}
    assert m["theta_p"]["scale"] == math.pi / 180.0
    assert '#   "SupplyVoltage"' in out  # unmatched, listed as a comment
    target = tmp_path / "out" / "map.toml"
    code, out2, _ = _run(capsys, log, "-o", target)
    assert code == 0 and str(target) in out2
    assert target.read_text(encoding="utf-8") == out
    assert [p.name for p in target.parent.iterdir()] == ["map.toml"]  # no temporary left
    assert _digest(log) == before


def test_json_summary(tmp_path, capsys, known):
    log = _foreign_csv(tmp_path / "bench.csv", known.iloc[:200])
    code, out, _ = _run(capsys, log, "--json")
    s = json.loads(out)
    assert code == 0 and s["fit_ready"] and s["written"] is None
    assert s["map"] == draft_signal_map(log).mapping
    assert s["unmatched"] == ["SupplyVoltage"]
    assert "unit mNm" in s["guesses"]["M_mot"]["reason"]


def test_not_a_steering_log_exits_3_with_its_variables_listed(capsys):
    code, out, err = _run(capsys, DATASETS / "real" / "MultisineTypeA.mat")
    assert code == 3
    assert "neither the motor torque M_mot nor" in err and len(err.splitlines()) == 1
    for var in ("theta_mx", "iq_adx", "omega_max"):
        assert f'#   "{var}"' in out
    assert tomllib.loads(out) == {"time": "time"}


@pytest.mark.parametrize("path", sorted(DATASETS.glob("*.mcap")),
                         ids=lambda p: p.name)
def test_shipped_logs_exit_0(capsys, path):
    code, out, _ = _run(capsys, path)
    assert code == 0
    m = tomllib.loads(out)
    assert m == dict(sysid.load(path).metadata.sources)


def test_bad_input_exits_2(tmp_path, capsys, known):
    junk = tmp_path / "junk.bin"
    junk.write_bytes(bytes(range(256)) * 4)
    code, out, err = _run(capsys, junk)
    assert code == 2 and out == "" and "unknown format" in err
    code, _, err = _run(capsys, tmp_path / "absent.csv")
    assert code == 2 and "no such file" in err
    a = _foreign_csv(tmp_path / "a.csv", known.iloc[:50])
    before = _digest(a)
    code, _, err = _run(capsys, a, "-o", a)
    assert code == 2 and "is one of the logs" in err and _digest(a) == before
    b = tmp_path / "b.csv"
    pd.read_csv(a).rename(columns={"MotTrq_mNm": "MotTrq_Nm"}).to_csv(b, index=False)
    code, _, err = _run(capsys, a, b, "-o", tmp_path / "m.toml")
    assert code == 2 and "need different maps: M_mot" in err
    assert not (tmp_path / "m.toml").exists()


def test_several_logs_of_one_layout_one_map(tmp_path, capsys, known):
    a = _foreign_csv(tmp_path / "a.csv", known.iloc[:50])
    b = _foreign_csv(tmp_path / "b.csv", known.iloc[50:100])
    code, out, _ = _run(capsys, a, b)
    assert code == 0 and "from a.csv, b.csv" in out


@pytest.mark.slow
def test_drafted_map_passed_unchanged_to_fit(tmp_path, capsys, known):
    """The whole log under foreign names: ``sysid map`` then ``sysid fit --signals`` fits
    the plant that made it (the manifest's true parameters)."""
    log = _foreign_csv(tmp_path / "bench.csv", known)
    assert _run(capsys, log, "-o", tmp_path / "map.toml")[0] == 0
    rec = sysid.load(log, signals=tmp_path / "map.toml")
    for name in ("theta_p", "omega_p", "M_mot", "M_tb"):
        np.testing.assert_allclose(rec.signals[name].to_numpy(), known[name].to_numpy(),
                                   rtol=1e-12, atol=1e-14)
    code = main(["fit", str(log), "--signals", str(tmp_path / "map.toml"), "--system", "epas",
                 "--i-mot", "25", "-o", str(tmp_path / "fit"), "--json"])
    out, _ = capsys.readouterr()
    assert code == 0
    s = json.loads(out)
    truth = tomllib.loads((DATASETS / "manifest.toml").read_text())["files"][LOG.name]
    for name in ("J_s", "c_tb", "b_p", "J_p"):
        assert s["parameters"][name]["value"] == pytest.approx(truth["parameters"][name],
                                                               rel=0.02)


def test_the_guide_shows_what_sysid_map_prints(tmp_path, capsys):
    """docs/signal-maps.md's drafted bench map is the verb's output for those columns."""
    import re

    doc = (ROOT / "docs" / "signal-maps.md").read_text(encoding="utf-8")
    block = next(b for b in re.findall(r"```toml\n(.*?)```", doc, flags=re.S)
                 if "MotTrq_mNm" in b)
    cols = ["Time", "PinionAngle_deg", "pinion_speed[deg/s]", "MotTrq_mNm", "MotTrqCmd_mNm",
            "tbar_torque", "SupplyVoltage"]
    log = tmp_path / "bench.csv"
    pd.DataFrame({c: np.arange(5) * 1e-3 for c in cols}).to_csv(log, index=False)
    code, out, _ = _run(capsys, log)
    assert code == 0
    assert block.strip() in out
