"""The steps before the fit (sysid.identification.prepare.prepare_log): the gates fire with
the messages of the gates themselves, and a fit band keeps the excited band of the
unrestricted estimate."""

from __future__ import annotations

import numpy as np
import pytest

import sysid
from sysid.errors import FitError, LogFormatError, ParameterError
from sysid.identification.gates import check_band, check_system
from sysid.identification.prepare import prepare_log
from sysid.io.mcap_writer import write_mcap
from sysid.simulation import (
    Sweep,
    recording_from_simulation,
    simulate_epas_open_loop,
    simulate_ffb_closed_loop,
)

SWEEP = Sweep(0.5, 10.0, 10.0, 0.4)


@pytest.fixture(scope="module")
def epas_sim():
    return simulate_epas_open_loop(sweep=SWEEP, seed=0)


@pytest.fixture(scope="module")
def epas(epas_sim):
    return recording_from_simulation(epas_sim)


@pytest.fixture(scope="module")
def ffb():
    return recording_from_simulation(simulate_ffb_closed_loop(sweep=SWEEP, seed=1))


def _same_channels(a, b) -> None:
    assert a.channels == b.channels
    for ca, cb in zip(a.channel_data, b.channel_data, strict=True):
        np.testing.assert_array_equal(ca.freq_hz, cb.freq_hz)
        np.testing.assert_array_equal(ca.response, cb.response)


def _message(call) -> tuple[type, str]:
    with pytest.raises(Exception) as exc:  # noqa: PT011 - the type is compared below
        call()
    return type(exc.value), str(exc.value)


def test_system_gate_fires_with_the_message_of_check_system(epas):
    got = _message(lambda: prepare_log(epas, system="ffb", system_label="--system"))
    assert got[0] is ParameterError
    assert got == _message(lambda: check_system("ffb", epas, label="--system"))
    assert "--system ffb contradicts the system 'epas'" in got[1]
    # the same system in another spelling passes
    assert prepare_log(epas, system="EPAS").data.system == "epas"


def test_band_gate_fires_with_the_message_of_check_band(epas):
    unrestricted = sysid.estimate(epas)
    band = (50.0, 100.0)  # far above the 10 Hz sweep
    got = _message(lambda: prepare_log(epas, band=band, band_label="--band",
                                       band_hint="pass --force to fit anyway"))
    assert got[0] is FitError
    assert got == _message(lambda: check_band(band, [unrestricted], label="--band",
                                              hint="pass --force to fit anyway"))
    assert got[1].startswith("--band 50–100 Hz lies outside the excited band")
    assert got[1].endswith("; pass --force to fit anyway")


def test_forced_band_is_estimated_over_the_band_and_keeps_the_excited_band(epas):
    excited = sysid.estimate(epas).excited_band_hz
    lo, hi = excited
    assert 0.5 <= lo < hi <= 10.5  # the sweep's band, detected from the log
    band = (20.0, 40.0)
    data = prepare_log(epas, band=band, force=True).data
    assert data.excited_band_hz == excited
    for c in data.channel_data:
        assert c.freq_hz.min() >= band[0] and c.freq_hz.max() <= band[1]


def test_band_inside_gives_the_band_estimate_with_the_unrestricted_excited_band(epas):
    full = sysid.estimate(epas)
    band = (2.0, 8.0)
    inside = sysid.estimate(epas, band=band)
    data = prepare_log(epas, band=band).data
    # the frequencies and responses of the estimate over the band ...
    _same_channels(data, inside)
    for c in data.channel_data:
        assert c.freq_hz.min() >= band[0] and c.freq_hz.max() <= band[1]
    # ... and the excited band detected over the whole log, not the band's
    assert data.excited_band_hz == full.excited_band_hz
    assert inside.excited_band_hz != full.excited_band_hz


def test_closed_loop_data_keeps_the_excited_band_too(ffb):
    full = sysid.estimate(ffb)
    assert full.closed is not None
    band = (1.5, 8.0)
    data = prepare_log(ffb, band=band).data
    assert data.closed is not None
    assert data.excited_band_hz == full.excited_band_hz
    assert data.closed.excited_band_hz == full.excited_band_hz


def test_without_a_band_it_is_the_plain_estimate(epas):
    full = sysid.estimate(epas)
    data = prepare_log(epas).data
    _same_channels(data, full)
    assert data.excited_band_hz == full.excited_band_hz
    assert data.method == "open_loop"


def test_a_path_is_loaded_with_progress(epas_sim, tmp_path):
    path = write_mcap(tmp_path / "run.mcap", epas_sim)
    stages: list[str] = []
    prepared = prepare_log(path, progress=stages.append)
    assert stages == ["load run.mcap", "FRF run.mcap"]
    assert prepared.recording.metadata.system == "epas"
    _same_channels(prepared.data, sysid.estimate(sysid.load(path)))
    with pytest.raises(LogFormatError, match="missing.mcap: cannot read"):
        prepare_log(tmp_path / "missing.mcap")
