"""plot_frf: rendered off-screen; checks layout, labels, units and the data drawn."""

from pathlib import Path

import numpy as np
import pytest

import frf
from sysid.plots.frf import plot_frf


@pytest.fixture
def estimate():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(20000)
    y = np.column_stack([np.convolve(u, [1.0, 0.5], "same"), np.convolve(u, [0.2], "same")])
    return frf.estimate(u, y, 1000.0, nperseg=1000, input_name="M_mot",
                        output_names=["theta_p", "M_tb"],
                        input_unit="N*m", output_units=["rad", "N*m"])


def test_layout_labels_units_and_data(estimate):
    drawn = plot_frf(estimate)
    assert drawn.axes.shape == (3, 2)
    assert set(drawn.lines) == {"theta_p/M_mot", "M_tb/M_mot"}
    ax_m, ax_p, ax_c = drawn.axes[:, 0]
    assert ax_m.get_xscale() == "log" and "rad/N·m" in ax_m.get_ylabel()
    assert ax_p.get_ylabel() == "phase [deg]" and ax_c.get_ylabel() == "coherence [-]"
    assert ax_c.get_xlabel() == "frequency [Hz]"
    mag_line = drawn.lines["theta_p/M_mot"][0]
    np.testing.assert_allclose(mag_line.get_ydata(), estimate.magnitude_db[0, 0])
    np.testing.assert_allclose(drawn.lines["M_tb/M_mot"][2].get_ydata(), estimate.coherence[1, 0])
    assert "measured" in drawn.labels
    drawn.fig.canvas.draw()  # renders


@pytest.mark.slow
def test_cli_plot_writes_png(tmp_path):
    from sysid.cli import main

    logs = sorted((Path(__file__).parents[3] / "datasets").glob("epas_*.mcap"))
    if not logs:
        pytest.skip("no shipped EPAS log")
    assert main(["frf", str(logs[0]), "-o", str(tmp_path), "--plot"]) == 0
    pngs = list(tmp_path.glob("*.png"))
    assert pngs and pngs[0].stat().st_size > 10_000
