"""datasets/: the example logs match their manifest, decode completely, regenerate identically."""

from __future__ import annotations

import hashlib
import shlex
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sysid.cli import build_parser, main
from sysid.io.mcap_writer import decoded_messages, read_metadata
from sysid.io.paramfile import read_parameter_file
from sysid.simulation import perturb_parameters
from sysid.system.parameters import SteeringParameters
from sysid.system.presets import parameters_for

DATASETS = Path(__file__).resolve().parents[3] / "datasets"
MANIFEST = tomllib.loads((DATASETS / "manifest.toml").read_text(encoding="utf-8"))
FILES = MANIFEST["files"]


def _args(command: str) -> dict:
    argv = shlex.split(command)
    assert argv[:2] == ["sysid", "simulate"]
    ns = vars(build_parser().parse_args(argv[1:]))
    ns.pop("func")
    return ns


def test_manifest_covers_the_required_files_and_sizes():
    names = list(FILES)
    assert all(n.startswith(FILES[n]["system"] + "_") for n in names)
    sizes = {n: (DATASETS / n).stat().st_size for n in names}
    assert sum(sizes.values()) < 20e6
    assert all(2e5 < s < 6e6 for s in sizes.values()), sizes
    layouts = {(FILES[n]["system"], _args(FILES[n]["command"])["layout"],
                _args(FILES[n]["command"])["compression"]) for n in names}
    assert ("epas", "bundled", "zstd") in layouts
    assert ("ffb", "per_topic_ros2", "lz4") in layouts
    assert any(layout == "per_topic_json" for _, layout, _ in layouts)
    # all .mcap files in datasets/ (outside real/) are in the manifest
    assert sorted(p.name for p in DATASETS.glob("*.mcap")) == sorted(names)


@pytest.mark.parametrize("name", list(FILES))
def test_manifest_entry_matches_file_truth_and_metadata(name):
    entry = FILES[name]
    data = (DATASETS / name).read_bytes()
    assert len(data) == entry["bytes"]
    assert hashlib.sha256(data).hexdigest() == entry["sha256"]
    params = SteeringParameters.from_dict(entry["parameters"])
    truth = read_parameter_file(DATASETS / entry["truth_file"])
    assert truth.parameters == params and truth.system == entry["system"]
    assert truth.extra["truth"]["c_p"] == entry["c_p"]
    assert truth.extra["truth"]["J_arm"] == entry["J_arm"]
    args = _args(entry["command"])
    preset = parameters_for(entry["system"])
    expected = preset if args["perturb"] is None else perturb_parameters(preset, args["perturb"])
    assert params == expected
    if args["perturb"] is not None:  # a truth away from the presets
        ratios = [getattr(params, k) / getattr(preset, k) for k in preset.names() if k != "i_mot"]
        assert all(0.7 <= r <= 1.4 for r in ratios) and max(abs(r - 1) for r in ratios) > 0.1
    meta = read_metadata(DATASETS / name)
    assert meta["system"] == entry["system"] and meta["experiment"] == entry["experiment"]
    assert float(meta["i_mot"]) == params.i_mot
    assert ("controller" in meta) == (entry["experiment"] == "closed_loop")
    # the recorded generator is the manifest command with every default made explicit
    assert _args(meta["generator"]) == args


def test_some_datasets_are_away_from_the_presets():
    perturbed = [n for n in FILES if _args(FILES[n]["command"])["perturb"] is not None]
    assert {FILES[n]["system"] for n in perturbed} == {"epas", "ffb"}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(FILES))
def test_every_message_decodes(name):
    entry = FILES[name]
    d = decoded_messages(DATASETS / name)
    n = round(_args(entry["command"])["duration"] * 1000) + 1
    value_keys = [k for k in d if not k.endswith(":log_time")]
    assert value_keys and all(len(d[k]) == n and np.all(np.isfinite(d[k])) for k in value_keys)
    for k in (k for k in d if k.endswith(":log_time")):
        assert d[k][0] > 0 and np.all(np.diff(d[k]) == 1_000_000)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(FILES))
def test_manifest_command_regenerates_the_file(name, tmp_path, monkeypatch, capsys):
    entry = FILES[name]
    monkeypatch.chdir(tmp_path)
    assert main(shlex.split(entry["command"])[1:]) == 0
    capsys.readouterr()
    new = tmp_path / name
    assert read_metadata(new) == read_metadata(DATASETS / name)
    assert read_parameter_file(tmp_path / entry["truth_file"]) == read_parameter_file(
        DATASETS / entry["truth_file"])
    if hashlib.sha256(new.read_bytes()).hexdigest() == entry["sha256"]:
        return  # byte-identical (same library versions): the decoded contents are too
    a, b = decoded_messages(new), decoded_messages(DATASETS / name)
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
