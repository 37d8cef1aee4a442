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
    assert d.labels[:2] == ["measured", "model"] and "model 95 % band" in d.labels
    assert result.nrmse["G33"] < 0.05


def test_plot_fit_without_coherence_row(result):
    d = plotfit.plot_fit(result, channels=("G43",), show_coherence=False)
    assert d.axes.shape == (2, 1)
    assert d.axes[1, 0].get_xlabel() == "frequency [Hz]"


# -- confidence bands --------------------------------------------------------------------------
def _mc_quantiles(res, channel, f, n_draws, seed):
    """Second implementation: draw log-parameters from the covariance, take quantiles."""
    rng = np.random.default_rng(seed)
    names = tuple(res.model.names)
    base = np.array([res.values[n] for n in names])
    idx = [names.index(n) for n in res.free]
    x = rng.multivariate_normal(np.log(base[idx]), res.log_covariance(), size=n_draws)
    batch = np.repeat(base[None, :], n_draws, axis=0)
    batch[:, idx] = np.exp(x)
    H = np.asarray(res.model.frequency_response(batch, f, (channel,)))[:, 0, :]
    H0 = res.response(channel, f)
    ln_mag = np.log(np.abs(H))
    dph = np.angle(H / H0[None, :])  # phase relative to the fitted model, no wrapping issue
    q = (0.025, 0.975)
    return np.quantile(ln_mag, q, axis=0), np.quantile(dph, q, axis=0)


@pytest.fixture(scope="module")
def md_result():
    rng = np.random.default_rng(11)
    f = np.linspace(0.3, 6.0, 50)
    md = fitmod.MassDamper.create()
    H = md.frequency_response({"m": 2.0, "b": 3.0, "gain": 1.0}, f, ("v",))[0]
    H = H * (1 + 0.03 * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)))
    return fitmod.fit({"v": (f, H)}, model=md)


def test_response_band_by_hand_mass_damper(md_result):
    """v = 1/(m s + b): d ln v/d ln m = −m s/(m s + b), d ln v/d ln b = −b/(m s + b)."""
    r = md_result
    f = np.array([0.2, 0.48, 1.0, 5.0, 20.0])
    s = 2j * np.pi * f
    m, b = r.values["m"], r.values["b"]
    g = np.array([-m * s / (m * s + b), -b / (m * s + b)])  # order of r.free = (m, b)
    assert r.free == ("m", "b")
    C = r.log_covariance()
    se = np.array([r.stderr["m"] / m, r.stderr["b"] / b])
    np.testing.assert_allclose(np.diag(C), se**2, rtol=1e-12)
    band = r.response_band("v", f, level=0.95)
    np.testing.assert_allclose(band.mag_std_log**2, np.einsum("if,ij,jf->f", g.real, C, g.real),
                               rtol=1e-6)
    np.testing.assert_allclose(band.phase_std_rad**2,
                               np.einsum("if,ij,jf->f", g.imag, C, g.imag), rtol=1e-6)
    assert band.z == pytest.approx(1.959964, rel=1e-6)
    np.testing.assert_allclose(band.mag_lower * band.mag_upper, np.abs(band.response) ** 2,
                               rtol=1e-12)
    narrower = r.response_band("v", f, level=0.5)
    assert np.all(narrower.mag_upper < band.mag_upper)


@pytest.mark.parametrize("which", ["mass_damper", "steering"])
def test_response_band_against_monte_carlo(which, md_result, result):
    """Linearized band vs quantiles of responses at parameter draws from the covariance."""
    if which == "mass_damper":
        res, ch, f = md_result, "v", np.array([0.3, 0.48, 1.0, 3.0, 6.0])
    else:
        res, ch, f = result, "G33", np.array([0.5, 2.0, 5.0, 10.0, 18.0])
    band = res.response_band(ch, f, level=0.95)
    (ln_lo, ln_hi), (ph_lo, ph_hi) = _mc_quantiles(res, ch, f, 20_000, seed=5)
    ln0 = np.log(np.abs(band.response))
    assert np.all(band.mag_std_log > 0)
    # half-widths within 5 % (Monte Carlo quantile error ≈ 1 %, linearization the rest)
    np.testing.assert_allclose(np.log(band.mag_upper) - ln0, ln_hi - ln0, rtol=0.05)
    np.testing.assert_allclose(ln0 - np.log(band.mag_lower), ln0 - ln_lo, rtol=0.05)
    np.testing.assert_allclose(band.z * band.phase_std_rad, ph_hi, rtol=0.05)
    np.testing.assert_allclose(band.z * band.phase_std_rad, -ph_lo, rtol=0.05)


def test_response_band_not_identifiable_is_nan(md_result):
    import dataclasses

    r = dataclasses.replace(md_result, stderr={**md_result.stderr, "m": float("inf")})
    band = r.response_band("v", [1.0, 2.0])
    assert np.all(np.isnan(band.mag_lower)) and np.all(np.isfinite(band.response))
    with pytest.raises(ValueError, match="level"):
        md_result.response_band("v", [1.0], level=1.5)


def test_plot_fit_draws_the_bands(result):
    d = plotfit.plot_fit(result, title="")
    for c, ch in enumerate(CHANNELS):
        mag_ax = d.axes[0, c]
        band_mag, band_ph = d.lines[f"model_band:{ch}"]
        assert band_mag.axes is mag_ax and band_ph.axes is d.axes[1, c]
        # the shaded model band encloses the model curve
        model = d.lines[f"model:{ch}"][0]
        fm, ym = np.asarray(model.get_xdata()), np.asarray(model.get_ydata())
        verts = band_mag.get_paths()[0].vertices
        lo = np.interp(fm, *_edge(verts, lower=True))
        hi = np.interp(fm, *_edge(verts, lower=False))
        inner = slice(2, -2)
        assert np.all(lo[inner] <= ym[inner] + 1e-9) and np.all(ym[inner] <= hi[inner] + 1e-9)
        assert np.any(hi[inner] - lo[inner] > 1e-6)
    assert "model 95 % band" in d.labels
    assert plotfit.plot_fit(result, level=None).lines.keys() == {
        f"{k}:{ch}" for k in ("measured", "model") for ch in CHANNELS}


def _edge(verts, *, lower):
    """x, y of the lower or upper edge of a fill_between polygon (x ascending)."""
    x, y = verts[:, 0], verts[:, 1]
    n = (len(x) - 1) // 2
    xs, ys = (x[1:n + 1], y[1:n + 1]) if lower else (x[n + 1:-1][::-1], y[n + 1:-1][::-1])
    order = np.argsort(xs)
    return xs[order], ys[order]


def test_plot_fit_measured_random_error_band():
    """With a variance the measured band is |H|(1 ± z ε), ε = sqrt(var/2)/|H| (frf.FRF)."""
    f = np.logspace(-0.5, 1.0, 40)
    gb = fitmod.SteeringGreyBox.create(EPAS)
    H = gb.frequency_response(EPAS.as_dict(), f, ("G33",))[0]
    eps = np.full(f.size, 0.02)
    data = fitmod.FitData.from_arrays(f, {"G33": H}, variance={"G33": 2 * eps**2 * abs(H) ** 2})
    res = fitmod.fit(data, model=gb, channels=("G33",), n_random=0)
    d = plotfit.plot_fit(res, level=0.95)
    mag_band = d.lines["measured_band:G33"][0]
    verts = mag_band.get_paths()[0].vertices
    x, hi = _edge(verts, lower=False)
    np.testing.assert_allclose(hi, mag_db(np.abs(np.interp(x, f, np.abs(H))) * (1 + 1.959964 *
                                                                              0.02)), atol=1e-3)
    assert "measured ±1.96σ" in d.labels
