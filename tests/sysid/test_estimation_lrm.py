"""The local rational estimator as an explicit choice of the estimation stage and the CLI."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.signal
import scipy.stats

import frf
import sysid
from sysid.cli import main
from sysid.errors import FitError, ParameterError
from sysid.estimation import estimate_frf
from sysid.recording import Recording, RecordingMetadata
from tests.foreign.simulator import (
    NOISE_RMS,
    TABLE_I,
    Plant,
    log_sweep,
    simulate,
    simulate_open_loop,
    write_log,
)

ROOT = Path(__file__).resolve().parents[2]
FS = 1000.0


def _resonance(f0=11.0, zeta=0.03):
    w0 = 2 * np.pi * f0
    b, a, _ = scipy.signal.cont2discrete(([w0**2], [1.0, 2 * zeta * w0, w0**2]), 1 / FS,
                                         method="zoh")
    return np.ravel(b), np.ravel(a)


def _stopped_sweep_log(seconds=40.0):
    """M_mot a log sweep 0.3 -> 20 Hz stopped at 93 % (15 Hz), M_tb a light resonance."""
    t = np.arange(0.0, 0.93 * seconds, 1 / FS)
    k = np.log(20.0 / 0.3) / seconds
    u = 0.4 * np.sin(2 * np.pi * 0.3 * (np.exp(k * t) - 1) / k)
    b, a = _resonance()
    columns = {"M_mot": u, "M_tb": scipy.signal.lfilter(b, a, u)}
    md = RecordingMetadata(source="test", format="csv", time_source="fs", start_time_ns=0,
                           fs_hz=FS)
    return Recording(pd.DataFrame(columns, index=np.arange(u.size) / FS), md), b, a


def test_estimate_frf_lrm_is_a_choice_and_resolves_the_resonance():
    rec, b, a = _stopped_sweep_log()
    h = estimate_frf(rec, estimator="lrm")
    lpm = estimate_frf(rec)  # the default stays the local polynomial estimate
    assert lpm.estimator == "lpm" and h.estimator == "lrm"
    assert tuple(h.settings["orders"]) == (2, 2, 2) and h.settings["denominator"] == "common"
    # q = 25 − 3 − 2 − 3 per window, pooled over 5 windows
    assert float(np.median(h.dof[h.excited])) == pytest.approx(85.0)
    ok = h.excited & np.isfinite(h.response_variance[0, 0])
    g = scipy.signal.freqz(b, a, worN=h.freq_hz, fs=FS)[1]
    err = np.abs(h.response[0, 0] / g - 1)
    err_lpm = np.abs(lpm.response[0, 0] / g - 1)
    near = ok & (np.abs(h.freq_hz - 11.0) < 0.5)
    assert near.sum() > 10
    assert err[ok].max() < 1e-4
    assert err[near].max() < 1e-2 * err_lpm[near].max()
    with pytest.raises(ParameterError, match="'lrm' is on the DFT's linear grid"):
        estimate_frf(rec, estimator="lrm", points_per_decade=20)


def test_sysid_estimate_lrm_recovers_the_shipped_logs_parameters():
    """The 60-s EPAS log of the datasets (rack load logged: one denominator per output),
    fitted: each parameter within 3e-4 of the simulation's true value."""
    log = ROOT / "datasets" / "epas_open_loop_p11_per_topic_json_zstd.mcap"
    manifest = tomllib.loads((ROOT / "datasets" / "manifest.toml").read_text())
    truth = manifest["files"][log.name]["parameters"]
    data = sysid.estimate(sysid.load(log), estimator="lrm")
    assert data.info["frf"]["denominator"] == "output" and data.noise is None
    assert data.info["frf"]["estimator"] == "lrm" and data.info["frf"]["dof_local"] == 17
    assert tuple(data.info["frf"]["orders"]) == (2, 2, 2)
    result = sysid.fit(data)
    values = result.summary()["parameters"]
    for name in ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p"):
        assert values[name]["value"] == pytest.approx(truth[name], rel=3e-4), name
    # one denominator per output: no FrfNoise, and the fits that need one say so
    with pytest.raises(FitError, match="weighting='ml' needs the estimator's noise model"):
        sysid.fit(data, weighting="ml")
    with pytest.raises(FitError, match="carries no noise model"):
        sysid.fit(data, noise="known")


def test_sysid_frf_cli_takes_lrm(tmp_path, capsys):
    rec, b, a = _stopped_sweep_log(20.0)
    path = tmp_path / "sweep.csv"
    pd.DataFrame({"time": rec.signals.index.to_numpy(), **rec.signals}).to_csv(path,
                                                                              index=False)
    assert main(["frf", str(path), "--estimator", "lrm", "-o", str(tmp_path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)["logs"][0]
    h = frf.load(info["file"])
    assert h.estimator == "lrm" and h.dof is not None and h.output_covariance is not None


def test_sysid_estimate_lrm_on_a_closed_loop_log_takes_the_indirect_route():
    """The shipped FFB closed-loop log: the responses from θp,ref by the local rational
    method, the controller taken out, its noise model carried through the indirect
    route; each parameter within 1 % of the true value (the local polynomial estimate's
    errors on this log reach 0.5 %, the rational one's 0.43 %; 1.8 % on k_tb, 2 of its
    standard errors, before its shared denominator was weighted by the outputs' noise)."""
    log = ROOT / "datasets" / "ffb_closed_loop_p23_bundled_zstd.mcap"
    truth = tomllib.loads((ROOT / "datasets" / "manifest.toml").read_text()
                          )["files"][log.name]["parameters"]
    data = sysid.estimate(sysid.load(log), estimator="lrm")
    assert data.method == "indirect" and data.info["frf"]["estimator"] == "lrm"
    assert data.info["frf"]["denominator"] == "common"  # no rack torque among the outputs
    assert data.closed.noise.estimator == "lrm" and data.noise is not None
    values = sysid.fit(data).summary()["parameters"]
    for name in ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p"):
        assert values[name]["value"] == pytest.approx(truth[name], rel=1e-2), name


def _rig_sweep(seconds=60.0):
    """The foreign rig's EPAS (Table I) under a log sweep 0.3 -> 20 Hz stopped at 93 %,
    noise-free: M_mot and the states' outputs (its own RK4 simulator, not sysid's)."""
    plant = Plant(**TABLE_I["epas"])
    u = log_sweep(0.3, 20.0, seconds, 0.03, FS, stop_fraction=0.93)
    x = simulate_open_loop(plant, u, FS)
    return u, {"theta_p": x[:, 2], "omega_p": x[:, 3], "M_tb": plant.torsion_torque(x)}


def _log(u, outputs):
    md = RecordingMetadata(source="mc", format="csv", time_source="fs", start_time_ns=0,
                           fs_hz=FS, system="epas", experiment="open_loop", i_mot=25.0)
    return Recording(pd.DataFrame({"M_mot": u, **outputs}, index=np.arange(u.size) / FS), md)


def _log_of(signals, i_mot):
    """The foreign log's signals as an EPAS open-loop Recording of gear ratio ``i_mot``."""
    md = RecordingMetadata(source="mc", format="csv", time_source="fs", start_time_ns=0,
                           fs_hz=FS, system="epas", experiment="open_loop", i_mot=i_mot)
    n = len(signals["M_mot"])
    return Recording(pd.DataFrame(dict(signals), index=np.arange(n) / FS), md)


def _neighbour_covariance(noise, i, j, lag):
    """Cov(Ĝ_i(p), Ĝ_j(p + lag)) from FrfNoise's definition: M_p Σ_V M_p'ᴴ times the
    overlap Σ_l a_p(l) conj(a_p'(l + l_p − l_p')) of the two points' influences."""
    a, first = noise.influence, noise.first_line
    p, q = np.arange(a.shape[0] - lag), np.arange(lag, a.shape[0])
    shift = first[q] - first[p]
    overlap = np.zeros(p.size, dtype=complex)
    for m in range(a.shape[1]):
        mm = m - shift
        ok = (mm >= 0) & (mm < a.shape[1])
        overlap[ok] += a[p[ok], m] * np.conj(a[q[ok], mm[ok]])
    Mi, Mj = noise.mixing[p, i, :], noise.mixing[q, j, :]
    S = np.moveaxis(noise.source_cov, 2, 0)[p]
    return np.einsum("ps,pst,pt->p", Mi, S, np.conj(Mj)) * overlap


@pytest.mark.slow
def test_lrm_noise_model_agrees_with_monte_carlo_with_noise_correlated_across_outputs():
    """120 seeds of sensor noise correlated across the outputs (ωp and M_tb by 0.6, θp and
    M_tb by −0.3) on the rig's stopped sweep: the sample covariance of Ĝ over the seeds
    against the mean of FrfNoise.covariance(), at points 25 lines apart (windows that share
    no line). A variance: M·2·ratio ~ χ²(2(M − 1)) (circular complex normal); a covariance
    normalized by √(C_ii C_jj): √M |ĉ − c| is Rayleigh, P(> x) = exp(−x²); both at a family
    level of 1e-3 (Bonferroni). The pooled means within 4 of their standard errors plus
    the model's own error, 0.05: measured on these seeds, the variance ratios 0.98, 0.95,
    1.01 (Σ̂_V 3–6 % above the true noise; the denominator's own noise, left out of the
    influence, 1–3 %), the pooled cross-covariance differences 0.11, 0.08, 0.08 of
    √(C_ii C_jj) (standard error 0.02: a bias of the cross terms of Σ̂_V that the full
    first-order influence, the denominator's noise included, leaves as it is).
    Neighbouring points (1 and 5 lines apart, their windows sharing 24 and 20 lines) from
    FrfNoise's influences alike."""
    u, y0 = _rig_sweep()
    sd = np.array([1e-4, 1e-2, 2.5e-2])  # the rig's sensor noise (θp, ωp, M_tb)
    R = np.array([[1.0, 0.0, -0.3], [0.0, 1.0, 0.6], [-0.3, 0.6, 1.0]])
    L = np.linalg.cholesky(R * np.outer(sd, sd))
    M = 120
    rng = np.random.default_rng(7)
    G, C, lags = [], [], {1: [], 5: []}
    for m in range(M):
        e = rng.standard_normal((u.size, 3)) @ L.T
        d = sysid.estimate(_log(u, {k: v + e[:, i] for i, (k, v) in enumerate(y0.items())}),
                           estimator="lrm")
        if m == 0:
            f, chans = d.freq_hz("G33"), d.noise.channels
            assert chans == ("G23", "G33", "G43") and d.noise.estimator == "lrm"
        assert np.array_equal(d.freq_hz("G33"), f)
        G.append(np.array([d.response(c) for c in chans]))
        C.append(d.noise.covariance())
        for lag in lags:
            lags[lag].append([_neighbour_covariance(d.noise, i, i, lag) for i in range(3)])
    G, C = np.array(G), np.mean(C, axis=0)
    Gc = G - G.mean(axis=0)
    mc = np.einsum("mic,mjc->ijc", Gc, np.conj(Gc)) / (M - 1)
    sel = np.arange(12, f.size - 12, 25)
    m_pts, alpha = sel.size, 1e-3
    assert m_pts >= 15
    nu = 2 * (M - 1)
    lo, hi = scipy.stats.chi2.ppf([alpha / (6 * m_pts), 1 - alpha / (6 * m_pts)], nu) / nu
    x_max = np.sqrt(np.log(6 * m_pts / alpha))
    se_mean = np.sqrt(1.0 / (M - 1) / m_pts)
    for i in range(3):
        ratio = mc[i, i, sel].real / C[i, i, sel].real
        assert np.all((ratio > lo) & (ratio < hi)), (chans[i], ratio.min(), ratio.max())
        assert abs(ratio.mean() - 1.0) < 4 * se_mean + 0.05, (chans[i], ratio.mean())
    for i, j in ((0, 1), (0, 2), (1, 2)):
        nrm = np.sqrt(C[i, i, sel].real * C[j, j, sel].real)
        z = np.sqrt(M) * np.abs(mc[i, j, sel] - C[i, j, sel]) / nrm
        assert z.max() < x_max, (chans[i], chans[j], z.max())
        assert abs(np.mean((mc[i, j, sel] - C[i, j, sel]) / nrm)) < 4 / np.sqrt(M * m_pts) \
            + 0.05
    # the cross terms are there to be tested: ωp and M_tb's estimates correlate
    assert np.mean(np.abs(C[1, 2, sel]) / np.sqrt(C[1, 1, sel].real * C[2, 2, sel].real)) > 0.4
    for lag, values in lags.items():
        pred = np.mean(values, axis=0)  # (3, n_p − lag)
        for i in range(3):
            mcl = np.mean(Gc[:, i, sel] * np.conj(Gc[:, i, sel + lag]), axis=0) * M / (M - 1)
            nrm = np.sqrt(C[i, i, sel].real * C[i, i, sel + lag].real)
            assert np.all(np.sqrt(M) * np.abs(mcl - pred[i, sel]) / nrm < x_max), (lag, i)
            rho = np.abs(pred[i, sel]) / nrm
            assert rho.mean() > (0.5 if lag == 5 else 0.9)  # correlated: it is tested


_TABLE_I_FREE = ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")


def _rig_fits(seed, noise_scale, directory):
    """z = (estimate − truth)/SE and the relative error per parameter of one foreign
    stopped sweep (written as the user's CSV and read back), per (estimator, weighting)."""
    log = simulate("sweep_stopped", seed, noise_scale)
    truth = log.truth.parameters()
    files = write_log(log, directory, stem=f"rig{seed}")
    rec = sysid.load(files.csv, signals=str(files.signals))
    out = {}
    for estimator in ("lrm", "lpm"):
        data = sysid.estimate(rec, system="epas", i_mot=log.truth.i_mot, estimator=estimator)
        assert data.noise is not None and data.noise.estimator == estimator
        for weighting in ("nrmse", "ml"):
            r = sysid.fit(data, **({"weighting": "ml"} if weighting == "ml" else {}))
            out[estimator, weighting] = {
                n: ((r.values[n] - truth[n]) / r.stderr[n], r.values[n] / truth[n] - 1.0)
                for n in _TABLE_I_FREE}
    return out


@pytest.mark.slow
def test_lrm_fit_error_bars_on_foreign_stopped_sweeps_beside_the_lpm(tmp_path):
    """12 seeds of the foreign rig's stopped sweep (``sweep_stopped``: EPAS drawn ±25 %
    around Table I, 0.1-20 Hz over 120 s cut at 90-95 %): with the LRM's noise model the
    fit's default error bars ("known": the sandwich over the lines) and the ML fit's cover.
    Measured on these seeds (coverage of ±1.96 SE, rms z, pooled over the six parameters):
    LRM default 0.96, 0.95; LRM ML 0.96, 1.00; LPM default 1.00, 0.94; LPM ML 0.90, 1.07.
    k_tb, the torsion bar's damping: mean z −0.15 (LRM default), −0.25 (LRM ML), −0.14 and
    −0.29 (LPM), relative errors up to 10 % and 17 %. Before the shared denominator needed
    its signal above the noise (``frf.lrm``'s notes, "The band's edges"), the LRM's k_tb
    had mean z +2.2 and +2.0 (+3.7 and +3.6 at half the noise), from a bias of Ĝ at the top
    0.85 Hz of the band that did not fall with the noise
    (``test_lrm_frf_is_unbiased_at_the_top_of_a_stopped_sweeps_band``).
    Noise-free logs: the plant to 1e-5."""
    fits = [_rig_fits(seed, 1.0, tmp_path) for seed in range(12)]
    for key in (("lrm", "nrmse"), ("lrm", "ml"), ("lpm", "nrmse"), ("lpm", "ml")):
        z = np.array([f[key][n][0] for f in fits for n in _TABLE_I_FREE])
        assert np.all(np.isfinite(z)) and z.size == 72
        assert np.mean(np.abs(z) <= 1.96) >= 0.85, key
        assert 0.6 < np.sqrt(np.mean(z**2)) < 1.4, key
        k_tb = np.array([f[key]["k_tb"][0] for f in fits])
        assert abs(np.mean(k_tb)) < 0.6, (key, np.mean(k_tb))
    for weighting in ("nrmse", "ml"):
        rel = np.array([f["lrm", weighting]["k_tb"][1] for f in fits])
        assert np.max(np.abs(rel)) < 0.2
    for seed in (0, 1):
        clean = _rig_fits(seed, 0.0, tmp_path)
        for n in _TABLE_I_FREE:
            assert abs(clean["lrm", "nrmse"][n][1]) < 1e-5, (seed, n)


def _with_noise(log, scale, rng):
    """The signals of a noise-free foreign log with fresh white sensor noise of ``scale``."""
    sig = {k: np.asarray(v, dtype=float) for k, v in log.signals.items()}
    for name, rms in NOISE_RMS.items():
        sig[name] = sig[name] + rng.standard_normal(sig[name].size) * (rms * scale)
    return sig


@pytest.mark.slow  # about 40 s: 61 local rational estimates of a 112-s log
def test_lrm_frf_is_unbiased_at_the_top_of_a_stopped_sweeps_band():
    """One plant of the foreign rig's stopped sweep (seed 0: the sweep cut at 13.8 Hz, the
    resolved band 0.86-9.35 Hz), 30 noise seeds at the rig's noise and at half of it: the
    mean over the seeds of (Ĝ − Ĝ₀)/σ̂_G averaged over the top 0.85 Hz of the band (Ĝ₀ the
    estimate of the noise-free log; the lines where the input is nearly collinear with the
    transient, the variance inflation 1.1-2.0) within 4 of its Monte Carlo standard errors
    plus 0.15, per channel. Measured before the shared denominator needed its signal above
    the noise there: θp 0.42, ωp 0.21, M_tb 1.01 σ_G at the rig's noise (standard errors
    0.06), the bias in σ_G growing as the noise falls (``frf.lrm``'s notes, "The band's
    edges")."""
    clean = simulate("sweep_stopped", 0, 0.0)
    i_mot = clean.truth.i_mot

    def estimate(sig):
        return sysid.estimate(_log_of(sig, i_mot), system="epas", i_mot=i_mot, estimator="lrm")

    chans = ("G23", "G33", "G43")
    d0 = estimate({k: np.asarray(v, dtype=float) for k, v in clean.signals.items()})
    f = d0.freq_hz("G33")
    G0 = np.array([d0.response(c) for c in chans])
    top = f >= f[-1] - 0.85
    assert 60 < top.sum() < 120 and 9.0 < f[-1] < 9.6
    rng = np.random.default_rng(11)
    for scale in (1.0, 0.5):
        x = []
        for _ in range(30):
            d = estimate(_with_noise(clean, scale, rng))
            assert np.array_equal(d.freq_hz("G33"), f)
            G = np.array([d.response(c) for c in chans])
            sd = np.sqrt(np.real(np.diagonal(d.noise.covariance(), axis1=0, axis2=1)).T)
            x.append(np.mean((G - G0)[:, top] / sd[:, top], axis=1))
        x = np.array(x)  # (seeds, channels): each seed's mean normalized error at the top
        se = np.sqrt(np.sum(np.abs(x - x.mean(axis=0)) ** 2, axis=0) / (x.shape[0] - 1)
                     / x.shape[0])
        bias = np.abs(x.mean(axis=0))
        assert np.all(se > 0.02), (scale, se)  # the noise is there to be measured
        assert np.all(bias < 4 * se + 0.15), (scale, bias, se)
