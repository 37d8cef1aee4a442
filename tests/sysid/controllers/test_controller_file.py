"""The controller file: one writer and one reader that agree on every field."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from sysid.controllers import ClassicalPosition
from sysid.controllers.controller_file import (
    KEYS,
    ControllerFile,
    load_controller,
    write_controller,
    write_controller_mat,
)
from sysid.controllers.statespace import StateSpaceController
from sysid.controllers.synthesis import default_hinf_synthesis
from sysid.controllers.weights import EPAS_WEIGHTS
from sysid.errors import ParameterError
from sysid.system.loops import close_loop, euler
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, EPAS_GAINS


def _proper(omega_filter_hz: float) -> StateSpaceController:
    r = ClassicalPosition.from_gains(EPAS_GAINS, omega_filter_hz=omega_filter_hz,
                                     reference_derivatives="filtered").realization()
    return StateSpaceController(A=r.A, B=r.B, C=r.C, D=r.D0)


@pytest.fixture
def full_content() -> ControllerFile:
    """A content with every field set (a filtered classical PID stands in for K)."""
    k, k_full = _proper(40.0), _proper(15.0)
    return ControllerFile(
        controller=k, full_order=k_full,
        discrete=euler(np.asarray(k.A), np.asarray(k.B), np.asarray(k.C), np.asarray(k.D),
                       1e-3),
        h=1e-3, system="epas", gamma_design=2.5, gamma_achieved=2.4, order=2, order_full=4,
        reduction_error=0.04, reduction_error_hz=9.8, weights="paper",
        robust={"sigma": 2.0, "design_plants": 7, "verified_stable": 1999,
                "verified_samples": 2000, "source": "fit covariance"}, source="k.json")


def _fields(cf: ControllerFile) -> dict:
    return {f.name: getattr(cf, f.name) for f in dataclasses.fields(cf)}


def test_write_then_read_round_trips_every_field(full_content, tmp_path):
    path = tmp_path / "k.json"
    written = write_controller(path, full_content)
    doc = json.loads(path.read_text())
    # every key the reader understands is written
    assert list(doc) == list(KEYS)
    back = load_controller(path)
    for name, value in _fields(written).items():
        got = getattr(back, name)
        if name == "discrete":
            for a, b in zip(value, got, strict=True):
                np.testing.assert_array_equal(a, b)
        elif isinstance(value, StateSpaceController):
            assert got == value  # matrices, exactly
        else:
            assert got == value, name
    # and back to the same bytes
    write_controller(tmp_path / "again.json", back)
    assert (tmp_path / "again.json").read_text() == path.read_text()


def test_content_is_read_only(full_content):
    with pytest.raises(dataclasses.FrozenInstanceError):
        full_content.order = 3
    with pytest.raises(ValueError):
        full_content.discrete[0][0, 0] = 1.0
    with pytest.raises(ValueError):
        full_content.controller.A[0, 0] = 1.0


def test_a_bare_controller_writes_only_its_matrices(tmp_path):
    k = _proper(40.0)
    write_controller(tmp_path / "k.json", k)
    doc = json.loads((tmp_path / "k.json").read_text())
    assert set(doc) == {"inputs", "outputs", "continuous"}
    cf = load_controller(tmp_path / "k.json")
    assert cf.controller == k and cf.gamma_design is None and cf.discrete is None
    assert cf.design_weights("epas") is None and cf.source == "k.json"
    json.dumps(cf.summary(), allow_nan=False)


def test_loaded_controller_closes_the_loop(full_content, tmp_path):
    write_controller(tmp_path / "k.json", full_content)
    k = load_controller(tmp_path / "k.json").controller
    m = SteeringModel(EPAS)
    ref = close_loop(m, full_content.controller)
    np.testing.assert_allclose(np.sort_complex(close_loop(m, k).poles()),
                               np.sort_complex(ref.poles()), rtol=1e-12)


def test_design_weights_by_name(full_content):
    assert full_content.design_weights() == EPAS_WEIGHTS          # "paper", the file's system
    assert dataclasses.replace(full_content, system=None).design_weights() is None
    assert dataclasses.replace(full_content, system=None).design_weights("epas") == EPAS_WEIGHTS
    tuned = dataclasses.replace(full_content, weights="tuned").design_weights()
    assert tuned.name == "tuned"
    assert dataclasses.replace(full_content, weights="classical").design_weights() is None


@pytest.mark.slow
def test_a_synthesis_writes_what_it_knows(tmp_path):
    """What `sysid synth` writes: the synthesis, reduction error included, loads back."""
    import scipy.io

    res = default_hinf_synthesis("epas")
    written = write_controller(tmp_path / "k.json", res, system="epas")
    cf = load_controller(tmp_path / "k.json")
    assert cf.controller == res.controller and cf.full_order == res.controller_full
    assert (cf.order, cf.order_full, cf.weights, cf.system, cf.h) == (
        res.order, res.order_full, "tuned", "epas", res.h)
    assert cf.gamma_design == res.gamma_design and cf.gamma_achieved == res.gamma_achieved
    assert cf.reduction_error == res.reduction_error
    assert cf.reduction_error_hz == res.reduction_error_hz
    for a, b in zip(cf.discrete, res.discrete, strict=True):
        np.testing.assert_array_equal(a, b)
    A = np.asarray(res.controller.A)
    np.testing.assert_allclose(cf.discrete[0], np.eye(A.shape[0]) + res.h * A, rtol=0,
                               atol=1e-15)
    write_controller_mat(tmp_path / "k.mat", written)
    m = scipy.io.loadmat(str(tmp_path / "k.mat"))
    np.testing.assert_array_equal(m["Ad"], cf.discrete[0])
    np.testing.assert_array_equal(m["A_full"], np.asarray(res.controller_full.A))
    assert float(m["dt"].ravel()[0]) == res.h


def test_mat_needs_the_discrete_form(tmp_path):
    with pytest.raises(ParameterError, match="discrete"):
        write_controller_mat(tmp_path / "k.mat", ControllerFile(_proper(40.0)))


def _error(tmp_path, text: str | bytes) -> str:
    p = tmp_path / "bad.json"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ParameterError) as info:
        load_controller(p)
    msg = str(info.value)
    assert "\n" not in msg and len(msg) < 400, msg
    return msg


def test_bad_files_give_one_line_typed_errors(full_content, tmp_path):
    good = full_content.to_document()
    text = json.dumps(good, indent=2)
    # a truncated 13 kB-like file: the message quotes one line, never the file
    long = json.dumps({**good, "continuous": {k: np.ones((40, 40)).tolist() for k in "ABCD"}},
                      indent=2)
    msg = _error(tmp_path, long[: len(long) // 2])
    assert "line" in msg
    assert "bad.json" in _error(tmp_path, "{not json")
    assert "UTF-8" in _error(tmp_path, b"\x89PNG\x00\xff")
    assert "JSON object" in _error(tmp_path, "[1, 2]")
    assert "sysid synth controller file" in _error(tmp_path, json.dumps({"inputs": ["x"]}))
    assert "sysid synth controller file" in _error(tmp_path, json.dumps({"order": 5}))
    assert "unknown keys ['comment']" in _error(tmp_path, json.dumps({**good, "comment": "x"}))
    assert "outputs" in _error(tmp_path, json.dumps({**good, "outputs": ["u"]}))
    assert "gamma_design" in _error(tmp_path, json.dumps({**good, "gamma_design": "big"}))
    assert "lacks matrices ['D']" in _error(tmp_path, json.dumps(
        {**good, "continuous": {k: good["continuous"][k] for k in "ABC"}}))
    assert "'continuous'" in _error(tmp_path, json.dumps(
        {**good, "continuous": {**good["continuous"], "B": [[1.0, 2.0]]}}))
    assert "'dt'" in _error(tmp_path, json.dumps(
        {**good, "discrete": {k: v for k, v in good["discrete"].items() if k != "dt"}}))
    assert "discrete" in _error(tmp_path, json.dumps(
        {**good, "discrete": {**good["discrete"], "A": [[1.0]]}}))
    assert "system" in _error(tmp_path, json.dumps({**good, "system": "car"}))
    assert "order" in _error(tmp_path, json.dumps({**good, "order": 2.5}))
    assert "weights" in _error(tmp_path, json.dumps({**good, "weights": {"w_z1": 1}}))
    huge = {**good, "continuous": {**good["continuous"], "A": "x" * 20000}}
    assert len(_error(tmp_path, json.dumps(huge))) < 400
    assert text  # the good document itself loads
    (tmp_path / "ok.json").write_text(text)
    assert load_controller(tmp_path / "ok.json").order == 2


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="controller file not found"):
        load_controller(tmp_path / "missing.json")
