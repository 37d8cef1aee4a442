"""Fig. 2b–e (sysid.plots.fit.plot_fit) rendered off-screen: layout, labels, units, data."""

from __future__ import annotations

import numpy as np
import pytest

import sysid.identification as fitmod
import sysid.plots.fit as plotfit
from sysid.plots.style import mag_db  # noqa: E402
from sysid.system.model import SteeringModel  # noqa: E402
from sysid.system.presets import EPAS  # noqa: E402

CHANNELS = ("G23", "G33", "G43")


@pytest.fixture(scope="module")
def result():
    rng = np.random.default_rng(3)
    f = np.logspace(-0.5, 1.3, 80)
    H = SteeringModel(EPAS).frequency_response(f, CHANNELS)
    H = H * (1 + 0.01 * rng.standard_normal(H.shape))
    coh = {ch: np.full(f.size, 0.98) for ch in CHANNELS}
    data = fitmod.FitData.from_arrays(f, dict(zip(CHANNELS, H, strict=True)), coherence=coh,
                                      source="synthetic")
    return fitmod.fit(data, model=EPAS, channels=CHANNELS, n_random=0, system="epas")


def test_plot_fit_layout_units_and_data(result):
    d = plotfit.plot_fit(result, title="")
    d.fig.canvas.draw()
    assert d.axes.shape == (3, 3)
    for c, ch in enumerate(CHANNELS):
        mag, ph, coh = d.axes[:, c]
        assert mag.get_xscale() == ph.get_xscale() == coh.get_xscale() == "log"
        assert "dB" in mag.get_ylabel() and "[deg]" in ph.get_ylabel()
        assert "coherence" in coh.get_ylabel() and coh.get_xlabel() == "frequency [Hz]"
        assert ch in mag.get_title()
        meas = d.lines[f"measured:{ch}"][0]
        cd = result.data[0].get(ch)
        np.testing.assert_allclose(meas.get_ydata(), mag_db(cd.response))
        assert f"model:{ch}" in d.lines
    assert "(rad/s)" in d.axes[0, 1].get_ylabel()
    assert d.labels == ["measured", "model"]
    assert result.nrmse["G33"] < 0.05


def test_plot_fit_without_coherence_row(result):
    d = plotfit.plot_fit(result, channels=("G43",), show_coherence=False)
    assert d.axes.shape == (2, 1)
    assert d.axes[1, 0].get_xlabel() == "frequency [Hz]"
