"""The estimation stage (sysid/estimation.py): the defaults ``sysid frf`` and ``sysid fit`` share.

Tiers: (a) the defaults and the hold correction by hand; (b) ``sysid frf`` and
``sysid fit`` see the same FRF on the shipped logs; (c) a seeded simulated plant
recovered through the public calls ``sysid.estimate`` and ``sysid.fit``.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.signal

import frf
import sysid
from sysid.cli import main
from sysid.errors import FitError, MissingSignalError, ParameterError
from sysid.estimation import (
    MIN_NPERSEG,
    SEGMENT_DIVISOR,
    WINDOW,
    estimate,
    estimate_frf,
    hold_correction,
    segment_length,
    usable_band,
)
from sysid.identification import FitData, Sampling
from sysid.identification.pipeline import fit_logs
from sysid.recording import Gap, Recording, RecordingMetadata
from sysid.simulation import recording_from_simulation, simulate_for_fit
from sysid.system.model import SteeringModel

ROOT = Path(__file__).resolve().parents[2]
DATASETS = sorted((ROOT / "datasets").glob("*.mcap"))
FS = 1000.0


def _recording(columns: dict, fs: float = FS, **meta) -> Recording:
    n = len(next(iter(columns.values())))
    md = RecordingMetadata(source="test", format="csv", time_source="fs", start_time_ns=0,
                           fs_hz=fs, **meta)
    return Recording(pd.DataFrame(columns, index=np.arange(n) / fs), md)


def _sweep(duration_s: float = 40.0, f0: float = 0.3, f1: float = 20.0) -> np.ndarray:
    t = np.arange(0.0, duration_s, 1.0 / FS)
    return 0.4 * scipy.signal.chirp(t, f0, duration_s, f1, method="logarithmic", phi=-90)


# -- (a) the defaults, by hand --------------------------------------------------------------
def test_defaults_are_the_fits():
    assert WINDOW == "hann" and SEGMENT_DIVISOR == 3.0
    assert segment_length(60_001) == 20_000  # a third of the record
    assert segment_length(90) == MIN_NPERSEG
    assert segment_length(60_001, 4096) == 4096
    with pytest.raises(ParameterError, match="longer than the log"):
        segment_length(1000, 1001)
    # the sweep without its first octave and last 5 %, never below four bins
    assert usable_band((0.2, 20.0), 1000.0, 20_000) == (0.4, 19.0)
    assert usable_band((0.01, 20.0), 1000.0, 20_000) == (0.2, 19.0)
    assert usable_band(None, 1000.0, 20_000) is None


def test_the_default_estimate_is_the_local_polynomial_one():
    """M_tb = 2 M_mot: a flat FRF of 2 at every resolved line, with the band and its dof."""
    u = _sweep(30.0)
    rec = _recording({"M_mot": u, "M_tb": 2.0 * u})
    h = estimate_frf(rec)
    assert h.estimator == "lpm" and h.settings["n_fft"] == u.size
    inside = h.excited_only()
    np.testing.assert_allclose(inside.response, 2.0, rtol=1e-9)
    lo, hi = h.settings["band_hz"]
    assert inside.freq_hz[0] == lo and inside.freq_hz[-1] == hi
    # the sweep's 0.3-20 Hz, from 8 half-widths (96 lines: 3.2 Hz on 30 s) to what its end hides
    assert lo == pytest.approx(96 / 30.0) and hi > 12.0
    assert np.all(h.dof[h.excited] >= h.settings["dof_local"])


def test_one_estimate_with_the_welch_defaults_by_hand():
    """M_tb = 2 M_mot: a flat FRF of 2, Hann thirds, half overlap, padded, band marked."""
    u = _sweep(30.0)
    rec = _recording({"M_mot": u, "M_tb": 2.0 * u})
    h = estimate_frf(rec, estimator="sweep")
    n = u.size
    assert h.settings["nperseg"] == n // 3 and h.settings["noverlap"] == n // 6
    assert h.settings["window"] == "hann" and h.settings["padding"] == n // 6
    assert h.n_averages == 7  # (n + nperseg) / (nperseg / 2) - 1: n and the padding
    lo, hi = h.settings["band_hz"]
    assert lo == pytest.approx(0.6, rel=0.02) and hi == pytest.approx(19.0, rel=0.02)
    inside = h.excited_only()
    assert inside.freq_hz[0] >= lo and inside.freq_hz[-1] <= hi
    np.testing.assert_allclose(inside.response, 2.0, rtol=1e-9)
    assert estimate_frf(rec, estimator="sweep", detect_band=False).excited is None


def test_hold_correction_by_hand():
    """H_d = 0 (no rack torque): nothing to correct; else θ/u · Z / (Z + (Z − 1) H_d)."""
    f = np.array([0.0, 5.0, 50.0])
    H = frf.FRF(f, np.array([1.0, 2.0, 3.0]) + 0j, response_variance=np.ones((1, 1, 3)))
    zero = frf.FRF(f, np.zeros(3) + 0j)
    same = hold_correction(H, zero, FS)
    np.testing.assert_allclose(same.response, H.response, rtol=1e-15)
    H_d = frf.FRF(f, np.full(3, 0.5 + 0j))
    Z = Sampling(1.0 / FS).factor(f)
    kappa = Z / (Z + (Z - 1.0) * 0.5)
    got = hold_correction(H, H_d, FS)
    np.testing.assert_allclose(got.response[0, 0], H.response[0, 0] * kappa, rtol=1e-15)
    np.testing.assert_allclose(got.response_variance[0, 0], np.abs(kappa) ** 2, rtol=1e-15)
    assert "hold_correction" in got.settings


def test_a_log_with_gaps_is_estimated_on_its_longest_part():
    u = _sweep(30.0)
    t = np.arange(u.size) / FS
    keep = (t < 5.0) | (t >= 6.0)  # one second missing after 5 s
    md = RecordingMetadata(source="gappy", format="csv", time_source="fs", start_time_ns=0,
                           fs_hz=FS, gaps=(Gap(5.0 - 1 / FS, 6.0, "M_mot"),))
    rec = Recording(pd.DataFrame({"M_mot": u[keep], "M_tb": 2.0 * u[keep]}, index=t[keep]), md)
    h = estimate_frf(rec)
    assert h.settings["segment"]["parts"] == 2
    assert h.settings["segment"]["start_s"] == pytest.approx(6.0)
    assert h.settings["n_fft"] == int(np.count_nonzero(t >= 6.0))


def test_typed_errors():
    u = _sweep(10.0)
    rec = _recording({"M_mot": u, "M_tb": u})
    with pytest.raises(MissingSignalError, match="theta_p_ref"):
        estimate_frf(rec, method="reference")
    with pytest.raises(MissingSignalError, match="omega_s"):
        estimate_frf(rec, outputs=["omega_s"])
    with pytest.raises(ParameterError, match="method"):
        estimate_frf(rec, method="magic")
    with pytest.raises(ParameterError, match="estimator"):
        estimate_frf(_recording({"theta_p_ref": u, "M_mot": u, "M_tb": u}), method="joint_io",
                     estimator="H2")
    with pytest.raises(ParameterError, match="estimator"):
        estimate_frf(rec, estimator="H3")
    with pytest.raises(ParameterError, match="i_mot"):  # the net input needs the gear ratio
        estimate_frf(_recording({"M_mot": u, "M_d": 0.1 * u, "M_tb": u}))
    with pytest.raises(FitError, match="system"):
        estimate(rec)
    with pytest.raises(FitError, match="controller"):
        estimate(_recording({"theta_p_ref": u, "M_mot": u, "theta_p": u, "omega_p": u,
                             "M_tb": u}, system="ffb"), closed_loop=True)


# -- (b) sysid frf and sysid fit see the same FRF -------------------------------------------
@pytest.mark.parametrize("log", [p for p in DATASETS if "open_loop" in p.name],
                         ids=lambda p: p.stem)
def test_frf_and_fit_see_the_same_open_loop_frf(log, tmp_path, capsys):
    assert main(["frf", str(log), "-o", str(tmp_path), "--json", "--estimator", "sweep"]) == 0
    info = json.loads(capsys.readouterr().out)["logs"][0]
    h = frf.load(info["file"])
    data = sysid.estimate(sysid.load(log))
    assert data.excited_band_hz == tuple(info["band_hz"])
    for output, channel in (("theta_p", "G23"), ("omega_p", "G33"), ("M_tb", "G43")):
        measured = data.get(channel)
        idx = np.searchsorted(h.freq_hz, measured.freq_hz)
        np.testing.assert_array_equal(h.freq_hz[idx], measured.freq_hz)
        np.testing.assert_array_equal(h[output].coherence[0, 0, idx], measured.coherence)
        assert np.all(h.excited[idx])
        # the response: sysid frf pads the record with its end values, the fit extends it
        # with zeros and solves for the transient (the rack load keeps these logs moving)
        assert measured.kernel is not None and len(measured.kernel) == measured.freq_hz.size


@pytest.mark.parametrize("log", [p for p in DATASETS if "closed_loop" in p.name],
                         ids=lambda p: p.stem)
def test_frf_and_fit_see_the_same_closed_loop_frf(log, tmp_path, capsys):
    assert main(["frf", str(log), "--method", "reference", "-o", str(tmp_path), "--json"]) == 0
    h = frf.load(json.loads(capsys.readouterr().out)["logs"][0]["file"])
    data = sysid.estimate(sysid.load(log))
    assert data.method == "indirect" and data.closed is not None
    assert data.controller is not None and data.controller.reference == "theta_p_ref"
    for output in ("theta_p", "omega_p", "M_tb"):
        measured = data.closed.get(f"{output}/theta_p_ref")
        idx = np.searchsorted(h.freq_hz, measured.freq_hz)
        np.testing.assert_array_equal(h[output].response[0, 0, idx], measured.response)


# -- (c) a known simulated plant, through the public calls ----------------------------------
@pytest.fixture(scope="module")
def epas_sim():
    return simulate_for_fit("epas", 31, duration_s=90.0)


def test_estimate_recovers_a_simulated_plant(epas_sim):
    true, sim = epas_sim
    rec = recording_from_simulation(sim)
    data = sysid.estimate(rec)
    assert isinstance(data, FitData) and data.channels == ("G23", "G33", "G43")
    assert data.method == "open_loop" and data.sampling.zoh
    assert data.info["rack_torque"] and data.info["input"].startswith("M_mot - M_d/i_mot")
    for ch in data.channels:
        d = data.get(ch)
        model = SteeringModel(true).frequency_response(d.freq_hz, (ch,))[0]
        model = model * data.sampling.factor(d.freq_hz)  # the ZOH of the log
        rel = np.abs(d.response / model - 1)
        assert np.median(rel) < 0.01, (ch, np.median(rel))


@pytest.mark.slow
def test_sysid_fit_takes_recordings(epas_sim):
    true, sim = epas_sim
    rec = recording_from_simulation(sim)
    res = sysid.fit(rec)
    assert res.method == "open_loop" and res.system == "epas"
    for name in ("J_s", "J_p", "c_tb"):
        assert res.values[name] == pytest.approx(getattr(true, name), rel=0.05)
    # the same fit as sysid fit's route, to the last digit
    ref = fit_logs([sysid.estimate(rec)])
    assert dict(res.values) == dict(ref.values)
    assert sysid.fit([rec]).values == res.values


def test_public_names():
    assert inspect.isfunction(sysid.estimate) and sysid.estimate is estimate
    params = inspect.signature(sysid.estimate).parameters
    assert list(params)[0] == "recording"
    assert all(p.kind is p.KEYWORD_ONLY for p in list(params.values())[1:])
