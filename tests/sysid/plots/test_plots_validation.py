"""The validation figure draws the result's own records and bounds, nothing recomputed."""

import numpy as np

from sysid.plots.validation import plot_validation
from sysid.simulation import Sweep, recording_from_simulation, simulate_epas_open_loop
from sysid.validation import validate


def test_the_figure_draws_the_results_records_and_bounds():
    sim = simulate_epas_open_loop(sweep=Sweep(1.0, 5.0, 4.0, 0.4), seed=2)
    v = validate(recording_from_simulation(sim), sim.parameters)
    d = plot_validation(v, channels=("omega_p", "M_tb"), n_points=10_000)
    assert d.axes.shape == (3, 2)
    ch = v.channels["M_tb"]
    np.testing.assert_array_equal(d.lines["M_tb:measured"][0].get_ydata(), ch.measured)
    np.testing.assert_array_equal(d.lines["M_tb:simulated"][0].get_ydata(), ch.simulated)
    upper = d.lines["M_tb:bound"][0].get_ydata()
    assert np.all(upper == ch.xcorr.bound) and ch.xcorr.bound > 0
    assert "fit" in d.axes[0, 1].get_title()
