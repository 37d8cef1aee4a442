"""Fig. 6 figure functions (root locus, loop gains), style helpers and tables."""

from __future__ import annotations

import numpy as np
import pytest

from sysid import analysis
from sysid.errors import ParameterError
from sysid.plots import plot_loop_gains, plot_root_locus, plot_table
from sysid.plots.style import CONTROLLER_STYLES, mag_db, phase_deg, styles_for
from sysid.plots.tables import plot_text
from sysid.system.loops import close_loop
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS


@pytest.fixture(scope="module")
def locus(controllers):
    J = np.array([0.0, 0.01, 0.1, 1.0])
    poles = np.array([np.sort_complex(close_loop(SteeringModel(EPAS, J_arm=j),
                                                 controllers["classical"]).poles()) for j in J])
    return J, poles


def test_root_locus(locus):
    J, poles = locus
    d = plot_root_locus(J, poles, title="EPAS", xlim=(-50, 5), ylim=(-80, 80))
    d.fig.canvas.draw()
    a = d.axes[0, 0]
    assert a.get_xlabel() == "real part [rad/s]" and a.get_ylabel() == "imaginary part [rad/s]"
    assert a.get_xlim() == (-50, 5)
    offsets = d.lines["locus"][0].get_offsets()
    assert offsets.shape == (poles.size, 2)
    np.testing.assert_allclose(np.sort(offsets[:, 0]), np.sort(poles.real.ravel()))
    np.testing.assert_allclose(d.lines["start"][0].get_offsets()[:, 1], poles[0].imag)
    assert d.labels == ["$J_{arm}$ = 0 kg m$^2$", "$J_{arm}$ = 1 kg m$^2$"]
    assert len(d.fig.axes) == 2  # the axis and its colour bar
    assert "J_{arm}" in d.fig.axes[1].get_ylabel()


def test_root_locus_ragged_and_infinite_limit():
    J = [0.0, np.inf]
    poles = [np.array([-1 + 2j, -1 - 2j, -5]), np.array([0.0, 0.0])]
    d = plot_root_locus(J, poles, colorbar=False)
    assert len(d.fig.axes) == 1
    assert r"$J_{arm}\to\infty$" in d.labels
    assert d.lines["locus"][0].get_offsets().shape == (5, 2)
    with pytest.raises(ParameterError, match="one row of eigenvalues per J_arm"):
        plot_root_locus([0.0, 1.0], [np.array([-1.0])])


def test_loop_gains(controllers, freq_hz):
    m = SteeringModel(EPAS)
    gains = {k: analysis.loop_gains(m, c, freq_hz)["L1"] for k, c in controllers.items()}
    d = plot_loop_gains(freq_hz, gains, title="EPAS")
    d.fig.canvas.draw()
    assert d.axes.shape == (2, 1)
    assert "[dB]" in d.axes[0, 0].get_ylabel() and "[deg]" in d.axes[1, 0].get_ylabel()
    assert d.axes[1, 0].get_xlabel() == "frequency [Hz]"
    assert d.labels == ["$L_0$ classical", "$L_1$ static torque feedback"]
    mag, ph = d.lines["classical"]
    np.testing.assert_allclose(mag.get_ydata(), mag_db(gains["classical"]))
    # the phase starts on the (-360, 0] branch, whatever np.angle gave
    assert -360.0 < ph.get_ydata()[0] <= 0.0
    np.testing.assert_allclose(np.exp(1j * np.radians(ph.get_ydata())),
                               np.exp(1j * np.angle(gains["classical"])), atol=1e-9)
    with pytest.raises(ParameterError, match="grid has"):
        plot_loop_gains(freq_hz[:-2], gains)


def test_styles_are_fixed_and_deterministic():
    s = styles_for(["hinf", "x", "classical", "y"], labels={"classical": "mine"})
    assert s["hinf"].color == CONTROLLER_STYLES["hinf"].color
    assert s["classical"].label == "mine" and s["classical"].color == "#1f77b4"
    assert s["x"].color != s["y"].color
    assert styles_for(["x"])["x"].color == s["x"].color


def test_phase_branch_hand_values():
    h = np.exp(1j * np.radians([170.0, -170.0, -150.0]))
    np.testing.assert_allclose(phase_deg(h), [170.0, 190.0, 210.0], atol=1e-9)
    np.testing.assert_allclose(phase_deg(h, start=(-360.0, 0.0)), [-190.0, -170.0, -150.0],
                               atol=1e-9)
    np.testing.assert_allclose(mag_db(np.array([10.0, 0.1])), [20.0, -20.0])


def test_table_and_text():
    d = plot_table([["J_s", "0.0337", "kg·m²"], ["c_tb", "143.2", "N·m/rad"]],
                   ["symbol", "value", "unit"], title="parameters", note="from Table I",
                   col_widths=[1, 1, 2])
    d.fig.canvas.draw()
    cells = d.lines["table"][0].get_celld()
    assert cells[(0, 2)].get_text().get_text() == "unit"
    assert cells[(2, 1)].get_text().get_text() == "143.2"
    assert d.lines["note"][0].get_text() == "from Table I"
    assert not d.axes[0, 0].axison
    with pytest.raises(ParameterError, match="expected 3 cells"):
        plot_table([["a"]], ["a", "b", "c"])
    t = plot_text("hello", title="T")
    assert t.lines["text"][0].get_text() == "hello"


def test_pages_and_deterministic_pdf():
    from sysid.plots.pages import A4_LANDSCAPE, caption_lines, page, pdf_bytes

    caption = "word " * 80
    fig = page("Title", caption)
    assert tuple(fig.get_size_inches()) == A4_LANDSCAPE
    assert fig.texts[0].get_text() == "Title"
    assert fig.texts[1].get_text().count("\n") + 1 == caption_lines(caption) == 3
    meta = {"CreationDate": None, "ModDate": None, "Producer": "test"}

    def build():
        f = page("P1")
        f.add_subplot().plot([0, 1], [1, 0], label="x")
        return [f, page("P2")]

    pdf1, titles = pdf_bytes([build], meta)
    pdf2, _ = pdf_bytes([build], meta)
    assert titles == ["P1", "P2"] and pdf1 == pdf2 and b"CreationDate" not in pdf1


def test_variant_keys_inherit_the_base_colour():
    s = styles_for(["classical:logged", "hinf:full"])
    assert s["classical:logged"].color == CONTROLLER_STYLES["classical"].color
    assert s["classical:logged"].linestyle == ":"
    assert s["classical:logged"].label.endswith("(logged)")
    assert s["hinf:full"].color == CONTROLLER_STYLES["hinf"].color
