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
