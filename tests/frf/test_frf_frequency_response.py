"""frf.FRF: validation, views, selection, indexing, arithmetic, python-control, save/load."""

from __future__ import annotations

import json

import numpy as np
import pytest

import frf
from frf.errors import FRFError, GridMismatchError, NonFiniteError, ShapeError

F = np.array([0.5, 1.0, 2.0, 4.0])


def _frf(**kw):
    resp = kw.pop("response", np.array([[[1 + 1j, 2j, -1, -0.5j]], [[1, 1, 1, 1]]]))
    base = dict(
        coherence=np.full(resp.shape, 0.9),
        n_averages=10,
        input_names=["M_mot"],
        output_names=["theta_p", "M_tb"],
        input_units=["Nm"],
        output_units=["rad", "Nm"],
        n_independent=np.full(4, 9.5),
        response_variance=np.full(resp.shape, 0.01),
        excited=np.array([False, True, True, True]),
        settings={"fs": 100.0},
    )
    base.update(kw)
    return frf.FRF(F, resp, **base)


def test_frozen_and_read_only():
    h = _frf()
    with pytest.raises(AttributeError):
        h.n_averages = 3  # type: ignore[misc]
    with pytest.raises(ValueError):
        h.response[0, 0, 0] = 0.0
    with pytest.raises(ValueError):
        h.freq_hz[0] = 0.0


def test_settings_are_read_only_and_survive_pickle_and_copy():
    import copy
    import pickle

    given = {"nperseg": 256, "band_hz": [0.5, 20.0], "segment": {"parts": 2}}
    h = _frf(settings=given)
    with pytest.raises(TypeError):
        h.settings["nperseg"] = 512  # type: ignore[index]
    with pytest.raises(TypeError):
        del h.settings["nperseg"]  # type: ignore[attr-defined]
    with pytest.raises(TypeError):  # read-only all the way down
        h.settings["band_hz"][0] = 1.0  # type: ignore[index]
    with pytest.raises(TypeError):
        h.settings["segment"]["parts"] = 3  # type: ignore[index]
    given["nperseg"] = 1  # the caller's dict stays theirs: the FRF holds a copy
    assert h.settings["nperseg"] == 256
    assert {**h.settings, "x": 1} == {"nperseg": 256, "band_hz": (0.5, 20.0),
                                      "segment": h.settings["segment"], "x": 1}
    assert h.summary()["settings"] == {"nperseg": 256, "band_hz": [0.5, 20.0],
                                       "segment": {"parts": 2}}
    for back in (pickle.loads(pickle.dumps(h)), copy.deepcopy(h)):
        assert dict(back.settings) == dict(h.settings)
        with pytest.raises(TypeError):
            back.settings["nperseg"] = 1  # type: ignore[index]
        assert not back.response.flags.writeable
        np.testing.assert_array_equal(back.response, h.response)


def test_views():
    h = _frf()
    np.testing.assert_allclose(h.magnitude[0, 0], [np.sqrt(2), 2, 1, 0.5], rtol=1e-15)
    np.testing.assert_allclose(h.magnitude_db[1, 0], 0.0, atol=1e-15)
    # unwrapped: pi/4, pi/2, pi, 3 pi/2 (the last is -pi/2 without unwrapping)
    np.testing.assert_allclose(h.phase[0, 0], [np.pi / 4, np.pi / 2, np.pi, 1.5 * np.pi],
                               rtol=1e-14)
    np.testing.assert_allclose(h.phase_deg[0, 0, 0], 45.0, rtol=1e-14)
    np.testing.assert_allclose(h.omega_rad_s, 2 * np.pi * F, rtol=1e-15)
    # response_variance 0.01 -> eps = sqrt(0.005) / |H|
    np.testing.assert_allclose(h.magnitude_rel_error[0, 0], np.sqrt(0.005) / h.magnitude[0, 0],
                               rtol=1e-14)
    np.testing.assert_allclose(h.response_std, 0.1, rtol=1e-14)
    assert h.units == {"theta_p": "rad", "M_tb": "Nm", "M_mot": "Nm"}
    assert h.response_units == (("rad/Nm",), ("Nm/Nm",))


def test_validation_errors():
    with pytest.raises(ShapeError, match="strictly increasing"):
        frf.FRF([1.0, 1.0], [1, 2])
    with pytest.raises(NonFiniteError, match="freq_hz"):
        frf.FRF([1.0, np.nan], [1, 2])
    with pytest.raises(ShapeError, match="response"):
        frf.FRF([1.0, 2.0], np.ones((1, 1, 3)))
    with pytest.raises(ShapeError, match="coherence"):
        frf.FRF([1.0, 2.0], [1, 2], coherence=[0.5, 1.5])
    with pytest.raises(ShapeError, match="output_names"):
        frf.FRF([1.0, 2.0], np.ones((2, 1, 2)), output_names=["a"])
    with pytest.raises(ShapeError, match="unique"):
        frf.FRF([1.0, 2.0], np.ones((2, 1, 2)), output_names=["a", "a"])
    with pytest.raises(NonFiniteError, match="inf"):
        frf.FRF([1.0, 2.0], [1, np.inf])
    with pytest.raises(ShapeError, match="n_averages"):
        frf.FRF([1.0, 2.0], [1, 2], n_averages=0)
    with pytest.raises(NonFiniteError, match="response_variance"):
        frf.FRF([1.0, 2.0], [1, 2], response_variance=np.array([[[-1.0, 0.0]]]))
    assert issubclass(ShapeError, FRFError) and issubclass(ShapeError, ValueError)


def test_select_and_excited():
    h = _frf()
    s = h.select(1.0, 2.0)
    np.testing.assert_array_equal(s.freq_hz, [1.0, 2.0])
    assert s.response.shape == (2, 1, 2)
    assert s.coherence.shape == (2, 1, 2) and s.n_independent.shape == (2,)
    np.testing.assert_array_equal(h.select(f_min=3.0).freq_hz, [4.0])
    with pytest.raises(ShapeError, match="no frequency"):
        h.select(5.0, 6.0)
    np.testing.assert_array_equal(h.excited_only().freq_hz, [1.0, 2.0, 4.0])


def test_indexing_by_name():
    h = _frf()
    tb = h["M_tb"]
    assert tb.output_names == ("M_tb",) and tb.output_units == ("Nm",)
    np.testing.assert_array_equal(tb.response, h.response[1:2])
    np.testing.assert_array_equal(h["theta_p", "M_mot"].response, h.response[:1])
    np.testing.assert_array_equal(h[0].response, h.response[:1])
    np.testing.assert_array_equal(h.channel("M_tb", "M_mot"), h.response[1, 0])
    with pytest.raises(KeyError, match="omega_p"):
        h["omega_p"]


def test_arithmetic_checks_grid():
    h = _frf()
    d = h - h
    np.testing.assert_array_equal(d.response, 0.0)
    assert d.estimator == "arithmetic" and d.output_names == h.output_names
    assert d.units == h.units
    q = h / h["M_tb"]  # broadcast one output over both
    np.testing.assert_allclose(q.response, h.response / 1.0, rtol=1e-15)
    np.testing.assert_allclose((2.0 * h).response, 2 * h.response, rtol=1e-15)
    np.testing.assert_allclose((h + np.ones(4)).response, h.response + 1, rtol=1e-15)
    other = frf.FRF(F * 1.01, h.response)
    with pytest.raises(GridMismatchError, match="grids differ"):
        h + other
    with pytest.raises(GridMismatchError, match="n_freq"):
        h * np.ones(3)
    with pytest.raises(GridMismatchError):
        h["M_tb"] + frf.FRF(F, np.ones((3, 1, 4)))
    z = h / frf.FRF(F, np.zeros((2, 1, 4)))
    assert np.all(np.isnan(z.response))


def test_control_round_trip():
    pytest.importorskip("control")
    import control

    h = _frf()
    sys = h.to_control()
    assert isinstance(sys, control.FrequencyResponseData)
    np.testing.assert_allclose(sys.omega, 2 * np.pi * F, rtol=1e-15)
    assert list(sys.output_labels) == ["theta_p", "M_tb"]
    back = frf.FRF.from_control(sys)
    np.testing.assert_allclose(back.freq_hz, F, rtol=1e-14)
    np.testing.assert_allclose(back.response, h.response, rtol=1e-15)
    assert back.output_names == h.output_names and back.input_names == ("M_mot",)
    # a transfer function evaluated on a grid: 1 / (s + 1)
    g = frf.FRF.from_control(control.tf([1.0], [1.0, 1.0]), F)
    np.testing.assert_allclose(g.response[0, 0], 1.0 / (2j * np.pi * F + 1.0), rtol=1e-14)


def test_save_load_round_trip(tmp_path):
    h = _frf()
    path = tmp_path / "sub" / "g.npz"
    h.save(path)
    back = frf.load(path)
    for name in ("freq_hz", "response", "coherence", "n_independent", "response_variance",
                 "excited"):
        np.testing.assert_array_equal(getattr(back, name), getattr(h, name))
    assert back.output_names == h.output_names and back.units == h.units
    assert back.settings == h.settings and back.n_averages == 10
    # no coherence / variance: still fine
    bare = frf.FRF(F, np.ones(4))
    bare.save(tmp_path / "b.npz")
    assert frf.FRF.load(tmp_path / "b.npz").coherence is None
    np.savez(tmp_path / "x.npz", a=np.ones(2))
    with pytest.raises(ShapeError, match="not an FRF file"):
        frf.load(tmp_path / "x.npz")
    assert not list((tmp_path / "sub").glob(".*.tmp"))


def test_summary_is_json_safe():
    h = _frf(coherence=np.where(np.arange(4) == 0, np.nan, 0.9) * np.ones((2, 1, 4)),
             response=np.array([[[np.nan, 2j, -1, 0.5]], [[np.nan, 1, 1, 1]]]))
    s = h.summary()
    text = json.dumps(s, allow_nan=False)
    assert json.loads(text)["excited_hz"] == [1.0, 4.0]
    np.testing.assert_allclose(s["median_coherence"], [[0.9], [0.9]], rtol=1e-15)
