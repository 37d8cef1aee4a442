"""The parameter file of docs/architecture.md: round trip, validation, atomic writing."""

import pytest

from sysid.errors import ParameterError
from sysid.io.paramfile import ParameterFile, read_parameter_file, write_parameter_file
from sysid.system.presets import EPAS, FFB


def test_round_trip(tmp_path):
    pf = ParameterFile(
        "ffb", FFB, stderr={"J_s": 1e-4, "c_tb": 0.5},
        fit={"channels": ["G23", "G33"], "band_hz": [0.1, 15.0], "rmse": {"G33": 0.12}},
        extra={"truth": {"c_p": 0.0}},
    )
    path = tmp_path / "out" / "parameters.toml"
    write_parameter_file(path, pf)
    back = read_parameter_file(path)
    assert back.parameters == FFB
    assert dict(back.stderr) == {"J_s": 1e-4, "c_tb": 0.5}
    assert back.fit["band_hz"] == [0.1, 15.0]
    assert back.extra["truth"] == {"c_p": 0.0}
    assert [p.name for p in path.parent.iterdir()] == ["parameters.toml"]  # no temp file left


def test_nan_and_none_are_toml_safe():
    pf = ParameterFile("epas", EPAS, fit={"rmse": {"G23": float("nan"), "G33": None}})
    text = pf.to_toml()
    assert 'G23 = "nan"' in text and "G33" not in text


def test_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("system = 'epas'\n[parameters]\nb_s = 1.0\n")
    with pytest.raises(ParameterError, match="missing"):
        read_parameter_file(bad)
    bad.write_text("not toml = = =")
    with pytest.raises(ParameterError, match="TOML"):
        read_parameter_file(bad)
    with pytest.raises(FileNotFoundError):
        read_parameter_file(tmp_path / "none.toml")
    with pytest.raises(ParameterError, match="system"):
        ParameterFile("car", EPAS)
    with pytest.raises(ParameterError, match="stderr"):
        ParameterFile("epas", EPAS, stderr={"mass": 1.0})


def test_failed_write_keeps_old_file(tmp_path, monkeypatch):
    path = tmp_path / "p.toml"
    write_parameter_file(path, ParameterFile("epas", EPAS))
    before = path.read_bytes()

    def boom(self):
        raise RuntimeError("disk full")

    monkeypatch.setattr(ParameterFile, "to_toml", boom)
    with pytest.raises(RuntimeError):
        write_parameter_file(path, ParameterFile("ffb", FFB))
    assert path.read_bytes() == before


def test_verdict_round_trip_and_warning_on_read(tmp_path, caplog):
    reasons = ["the fit band 50–100 Hz lies outside the excited band 0.106–18.3 Hz of a.mcap",
               "G23: NRMSE 0.999 exceeds 0.2"]
    bad = ParameterFile("epas", EPAS, fit={"ok": False, "reasons": reasons, "cost": 2.4})
    good = ParameterFile("epas", EPAS, fit={"ok": True, "reasons": [], "cost": 0.06})
    for name, pf in (("bad", bad), ("good", good)):
        write_parameter_file(tmp_path / f"{name}.toml", pf)
    assert "ok = false" in (tmp_path / "bad.toml").read_text()
    caplog.clear()
    with caplog.at_level("WARNING", logger="sysid.io.paramfile"):
        back = read_parameter_file(tmp_path / "good.toml")
    assert back.ok is True and back.reasons == () and not caplog.records
    with caplog.at_level("WARNING", logger="sysid.io.paramfile"):
        back = read_parameter_file(tmp_path / "bad.toml")
    assert back.ok is False and back.reasons == tuple(reasons)
    assert len(caplog.records) == 1
    msg = caplog.records[0].getMessage()
    assert "failed its checks" in msg and "G23: NRMSE 0.999" in msg and "bad.toml" in msg
    assert ParameterFile("epas", EPAS).ok is None  # presets and hand-made files: no verdict


def test_verdict_types_are_checked():
    with pytest.raises(ParameterError, match="ok: expected true or false"):
        ParameterFile("epas", EPAS, fit={"ok": "yes"})
    with pytest.raises(ParameterError, match="reasons: expected a list of strings"):
        ParameterFile("epas", EPAS, fit={"ok": False, "reasons": "bad"})


def test_fit_result_verdict_round_trip(tmp_path):
    """FitResult.to_parameter_file carries ok and reasons; reading back preserves them."""
    import dataclasses

    import numpy as np

    from sysid.identification import FitData, SteeringGreyBox, fit

    f = np.logspace(-0.5, 1.3, 60)
    gb = SteeringGreyBox.create(EPAS)
    H = gb.frequency_response(EPAS.as_dict(), f, ("G33", "G43"))
    data = FitData.from_arrays(f, {"G33": H[0], "G43": H[1]}, excited_band_hz=(0.3, 20.0))
    res = fit(data, model=gb, channels=("G33", "G43"), n_random=0, system="epas")
    assert res.ok
    bad = dataclasses.replace(res, nrmse={"G33": 0.5, "G43": 0.01})
    for r in (res, bad):
        write_parameter_file(tmp_path / "p.toml", r.to_parameter_file())
        back = read_parameter_file(tmp_path / "p.toml")
        assert back.ok is r.ok and back.reasons == r.reasons
    assert back.reasons == ("G33: NRMSE 0.5 exceeds 0.2",)
