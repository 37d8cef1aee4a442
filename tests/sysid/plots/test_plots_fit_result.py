"""The Fig. 2b–e fit figure: draws the measured data and the model it is given (Agg backend)."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

from sysid.identification import FitData, SteeringGreyBox, fit  # noqa: E402
from sysid.plots.fit import plot_fit  # noqa: E402
from sysid.plots.style import mag_db  # noqa: E402
from sysid.system.presets import EPAS  # noqa: E402


def test_plot_fit_draws_measured_and_model(tmp_path):
    f = np.logspace(-0.5, 1.3, 80)
    gb = SteeringGreyBox.create(EPAS)
    H = gb.frequency_response(EPAS.as_dict(), f, ("G33", "G43"))
    data = FitData.from_arrays(f, {"G33": H[0], "G43": H[1]},
                               coherence={"G33": np.full(f.size, 0.97), "G43": np.ones(f.size)})
    res = fit(data, model=gb.with_specs(J_s={"initial": 0.04}), channels=("G33", "G43"))
    d = plot_fit(res)
    assert d.axes.shape == (3, 2)
    meas = d.lines["measured:G33"][0]
    np.testing.assert_allclose(meas.get_xdata(), f)
    np.testing.assert_allclose(meas.get_ydata(), mag_db(H[0]))
    model = d.lines["model:G43"][0]
    fm = np.asarray(model.get_xdata())
    np.testing.assert_allclose(model.get_ydata(), mag_db(res.response("G43", fm)), rtol=1e-12)
    coh = d.lines["measured:G33"][-1]
    np.testing.assert_allclose(coh.get_ydata(), 0.97)
    assert "measured" in d.labels and "model" in d.labels
    d.fig.savefig(tmp_path / "fit.png")
    assert (tmp_path / "fit.png").stat().st_size > 5000
