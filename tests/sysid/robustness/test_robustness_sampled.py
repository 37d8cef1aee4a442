"""The controllers over the fitted uncertainty (sysid.robustness.distribution / .sampled).

Checked against: the nominal comparison of sysid.analysis (one plant at a time), python-
control (cut-off and phase margin of proper loops), a closed loop written by hand from
eq. (1)-(3), and sample statistics of the log-normal draw.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sysid import analysis
from sysid.controllers import ClassicalPosition, StaticTorqueFeedback, TorquePI
from sysid.errors import ParameterError
from sysid.io.paramfile import ParameterFile
from sysid.robustness import (
    PlantDistribution,
    PlantSamples,
    compare_samples,
    evaluate_samples,
)
from sysid.robustness.distribution import NAMES
from sysid.system.loops import closed_loop_poles
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, EPAS_GAINS, FFB, FFB_GAINS

J_ARM = (0.0, 0.03, 0.057, 0.1)
FREE = ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")


def _controllers(gains):
    return {"classical": ClassicalPosition.from_gains(gains),
            "classical:W_f": ClassicalPosition.from_gains(gains, reference_derivatives="filtered"),
            "stf": StaticTorqueFeedback.from_gains(gains),
            "torque_pi": TorquePI.from_gains(gains)}


def _rel(a, b):
    return abs(a - b) / max(abs(b), 1e-300)


@pytest.mark.parametrize("params, gains", [(EPAS, EPAS_GAINS), (FFB, FFB_GAINS)],
                         ids=["epas", "ffb"])
def test_zero_covariance_gives_the_nominal_and_the_nominal_is_sysid_compare(params, gains):
    ctrls = _controllers(gains)
    dist = PlantDistribution(params, FREE, np.zeros((6, 6)))
    res = compare_samples(dist, ctrls, J_ARM, n=40, seed=3)
    for _, row in res.summary.iterrows():
        for k in analysis_keys()[:5]:     # those summarize gives quantiles of
            nom = row[f"{k}_nominal"]
            for q in ("median", "q05", "q95"):
                v = row[f"{k}_{q}"]
                assert (math.isnan(v) and math.isnan(nom)) or _rel(v, nom) <= 1e-9, (row, k, q)
        assert row["p_unstable"] == (0.0 if row["stable_nominal"] else 1.0)
    # the nominal rows are those of `sysid compare` (one plant at a time), to rounding
    for name, ctrl in ctrls.items():
        for ref in analysis.compare(params, {name: ctrl}, J_ARM):
            got = res.nominal[(res.nominal.controller == name)
                              & (res.nominal.J_arm == ref["J_arm"])].iloc[0]
            assert bool(got["stable"]) == ref["stable"]
            for k in analysis_keys():
                a = math.nan if ref[k] is None else ref[k]
                b = got[k]
                assert (math.isnan(a) and math.isnan(b)) or _rel(b, a) <= 1e-9, (name, k, a, b)
            a, b = ref["disk_margin_hz"], got["disk_margin_hz"]   # a flat maximum's place
            assert (a is None and math.isnan(b)) or _rel(b, a) <= 1e-6, (name, a, b)


def analysis_keys():
    return ("cutoff_hz", "peak_db", "phase_margin_deg", "gain_margin_db", "disk_margin",
            "disk_gain_margin_high_db", "disk_phase_margin_deg")


def test_proper_loops_agree_with_python_control():
    """Cut-off from python-control's evaluation of the tracking system, phase margin from
    control.stability_margins of the loop broken at the motor torque."""
    import control

    ctrls = {"pi": TorquePI.from_gains(EPAS_GAINS),
             "filtered": ClassicalPosition.from_gains(EPAS_GAINS, omega_filter_hz=15.0,
                                                      reference_derivatives="filtered")}
    rng = np.random.default_rng(7)
    values = np.array([list(EPAS.as_dict().values())] * 3)
    values[:, :6] *= np.exp(0.05 * rng.standard_normal((3, 6)))
    df = evaluate_samples(values, ctrls, (0.0, 0.02))
    assert df["stable"].sum() >= 6
    for _, row in df.iterrows():
        s = row["sample"]
        params = EPAS.replace(**dict(zip(NAMES, values[s], strict=True)))
        model = SteeringModel(params, J_arm=row["J_arm"])
        ctrl = ctrls[row["controller"]]
        if not row["stable"]:
            continue
        T = analysis.tracking(model, ctrl)            # control.StateSpace
        assert _rel(row["cutoff_hz"], analysis.cutoff_hz(T)) <= 1e-9
        plant = control.ss(*model.matrices())[1:, 2]    # M_mot -> θp, ωp, M_tb
        K = ctrl.state_space()[0, 1:]                   # u from θp, ωp, M_tb
        L = -K * plant
        pm = control.stability_margins(L)[1]
        assert abs(row["phase_margin_deg"] - pm) <= 1e-6 * max(1.0, pm)
        f = np.sort(np.concatenate([np.logspace(-3, np.log10(2000.0), 2001),
                                    np.linspace(0.98, 1.02, 1001) * row["disk_margin_hz"]]))
        DM, _, DPM = control.disk_margins(L, 2 * np.pi * f)
        assert _rel(row["disk_margin"], DM) <= 1e-6
        assert _rel(row["disk_phase_margin_deg"], DPM) <= 1e-6


def _hand_loop(v: dict, J_arm: float, k: ClassicalPosition) -> np.ndarray:
    """The classical PID of eq. (3) on the plant of eq. (1), written out by hand:
    M_mot = β0 ∫e + β1 e − β2 ωp − β3 ω̇p + α1' M_tb, e = −θp (no reference), states
    [θs, ωs, θp, ωp, ∫e]; the ω̇p term moves to the left: (J_p + i_mot β3) ω̇p = …"""
    c, kt, im = v["c_tb"], v["k_tb"], v["i_mot"]
    Jw, Jp = v["J_s"] + J_arm, v["J_p"] + im * k.beta3
    a1 = k.alpha1p_value
    mtb = np.array([c, kt, -c, -kt, 0.0])                      # M_tb over the states
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1] = (-mtb - np.array([0, v["b_s"], 0, 0, 0])) / Jw
    A[2, 3] = 1.0
    A[3] = ((1 + im * a1) * mtb + np.array([0, 0, -im * k.beta1, -v["b_p"] - im * k.beta2,
                                            im * k.beta0])) / Jp
    A[4, 2] = -1.0
    return np.linalg.eigvals(A)


@pytest.mark.slow
def test_ffb_classical_instability_probability_and_hand_check(shipped_fits):
    """The shipped FFb fit's covariance, scaled until the classical loop fails on 5-95 %
    of the samples near its J_arm limit; ten samples closed by hand agree one by one."""
    base = PlantDistribution.from_parameter_file(shipped_fits["ffb"])
    nominal = base.nominal
    k = ClassicalPosition.from_gains(FFB_GAINS)
    # J_arm just below the nominal loop's stability limit: the fitted spread then decides
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        stable = closed_loop_poles(nominal, k, J_arm=mid).real.max() < 0
        lo, hi = (mid, hi) if stable else (lo, mid)
    J = 0.98 * lo
    for scale in 2.0 ** np.arange(13):
        res = compare_samples(base.scaled(scale), {"classical": k}, [J], n=400, seed=11)
        p = float(res.summary["p_unstable"].iloc[0])
        if 0.05 <= p <= 0.95:
            break
    assert 0.05 <= p <= 0.95, p
    for i in range(10):
        v = dict(zip(NAMES, res.samples.values[i], strict=True))
        lam = _hand_loop(v, J, k)
        row = res.table[res.table["sample"] == i].iloc[0]
        assert bool(row["stable"]) == bool(lam.real.max() < 0)
        assert abs(row["max_real_pole"] - lam.real.max()) <= 1e-8 * np.abs(lam).max()


def test_lognormal_draw_has_the_stated_median_spread_and_correlation():
    corr = np.array([[1.0, 0.6], [0.6, 1.0]])
    sd = np.array([0.02, 0.05])
    d = PlantDistribution(EPAS, ("J_s", "c_tb"), corr * np.outer(sd, sd))
    n = 6000
    s = d.sample(n, seed=5)
    x = np.log(s.values[:, [1, 2]] / np.array([EPAS.J_s, EPAS.c_tb]))
    # sampling errors: sd of the median ≈ 1.25 σ/√n, of the std σ/√(2n), of r ≈ (1−r²)/√n
    assert np.all(np.abs(np.median(x, axis=0)) < 4 * 1.25 * sd / math.sqrt(n))
    assert np.all(np.abs(x.std(axis=0, ddof=1) / sd - 1) < 4 / math.sqrt(2 * n))
    assert abs(np.corrcoef(x.T)[0, 1] - 0.6) < 4 * (1 - 0.36) / math.sqrt(n)
    fixed = [i for i, n_ in enumerate(NAMES) if n_ not in ("J_s", "c_tb")]
    assert np.all(s.values[:, fixed] == np.array(list(EPAS.as_dict().values()))[fixed])
    assert np.all(s.values > 0)
    # the same seed, the same plants
    assert np.array_equal(d.sample(10, seed=5).values, s.values[:10])


def test_principal_plants_sit_at_k_sigma_along_the_covariance():
    C = np.array([[4e-4, 1e-4], [1e-4, 1e-4]])
    d = PlantDistribution(EPAS, ("J_s", "c_tb"), C)
    pl = d.principal_plants(2.0)
    assert len(pl) == 5
    assert np.array_equal(pl.values[0], np.array(list(EPAS.as_dict().values())))
    x = np.log(pl.values[1:, [1, 2]] / np.array([EPAS.J_s, EPAS.c_tb]))
    # each vertex has Mahalanobis distance 2 (k σ), and ± vertices are opposite
    maha = np.sqrt(np.einsum("ij,jk,ik->i", x, np.linalg.inv(C), x))
    assert np.allclose(maha, 2.0, rtol=1e-12)
    assert np.allclose(x[0::2], -x[1::2], rtol=1e-12)


def test_parameter_file_covariance_round_trip_and_distribution():
    pf = ParameterFile("epas", EPAS, stderr={"J_s": 0.001, "c_tb": 3.0},
                       correlation={"names": ["c_tb", "J_s"], "matrix": [[1.0, -0.4],
                                                                         [-0.4, 1.0]]})
    back = ParameterFile.from_toml(pf.to_toml())
    names, cov = back.covariance()
    assert names == ("J_s", "c_tb")
    assert cov[0, 1] == pytest.approx(-0.4 * 0.001 * 3.0, rel=1e-15)
    d = PlantDistribution.from_parameter_file(back)
    assert d.relative_stderr()["J_s"] == pytest.approx(0.001 / EPAS.J_s, rel=1e-12)
    assert d.log_covariance[0, 1] == pytest.approx(-0.4 * 0.001 / EPAS.J_s * 3.0 / EPAS.c_tb,
                                                   rel=1e-12)
    with pytest.raises(ParameterError, match="no \\[stderr\\]"):
        PlantDistribution.from_parameter_file(ParameterFile("epas", EPAS))
    for bad in ({"names": ["J_s", "c_tb"], "matrix": [[1.0, 0.5], [0.4, 1.0]]},
                {"names": ["J_s", "b_s"], "matrix": [[1.0, 0.0], [0.0, 1.0]]},
                {"names": ["J_s"], "matrix": [[1.0, 0.0]]}):
        with pytest.raises(ParameterError, match="correlation"):
            ParameterFile("epas", EPAS, stderr={"J_s": 0.001, "c_tb": 3.0}, correlation=bad)


def test_from_fits_adds_the_between_log_scatter_to_the_within_covariance():
    a = ParameterFile("epas", EPAS.replace(J_s=0.030), stderr={"J_s": 0.0003})
    b = ParameterFile("epas", EPAS.replace(J_s=0.036), stderr={"J_s": 0.00036})
    d = PlantDistribution.from_fits([a, b])
    assert d.names == ("J_s",)
    assert d.nominal.J_s == pytest.approx(math.sqrt(0.030 * 0.036), rel=1e-12)
    between = (math.log(0.036) - math.log(0.030)) ** 2 / 2         # ddof 1 of two values
    within = 0.01 ** 2                                              # 1 % each
    assert d.log_covariance[0, 0] == pytest.approx(between + within, rel=1e-12)
    with pytest.raises(ParameterError, match="at least 2"):
        PlantDistribution.from_fits([a])


def test_bad_inputs_are_typed_errors():
    with pytest.raises(ParameterError, match="not finite"):
        PlantDistribution(EPAS, ("J_s",), np.array([[np.inf]]))
    with pytest.raises(ParameterError, match="semi-definite"):
        PlantDistribution(EPAS, ("J_s", "c_tb"), np.array([[1e-4, 2e-4], [2e-4, 1e-4]]))
    with pytest.raises(ParameterError, match="unknown"):
        PlantDistribution(EPAS, ("J_x",), np.zeros((1, 1)))
    with pytest.raises(ParameterError, match="positive"):
        PlantSamples(np.zeros((2, 7)), EPAS)
    with pytest.raises(ParameterError, match="J_arm"):
        evaluate_samples(np.array([list(EPAS.as_dict().values())]),
                         {"pi": TorquePI.from_gains(EPAS_GAINS)}, (-1.0,))


@pytest.mark.slow
def test_worker_processes_and_a_local_dask_cluster_give_the_serial_table():
    distributed = pytest.importorskip("distributed")
    d = PlantDistribution(FFB, FREE, np.diag([0.03 ** 2] * 6))
    s = d.sample(60, seed=2)
    ctrls = {"classical": ClassicalPosition.from_gains(FFB_GAINS),
             "torque_pi": TorquePI.from_gains(FFB_GAINS)}
    serial = evaluate_samples(s, ctrls, (0.0, 0.057))
    procs = evaluate_samples(s, ctrls, (0.0, 0.057), workers=2)
    assert serial.equals(procs)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster, \
            distributed.Client(cluster) as client:
        dask = evaluate_samples(s, ctrls, (0.0, 0.057), client=client)
    assert serial.equals(dask)


@pytest.fixture(scope="module")
def shipped_fits(tmp_path_factory):
    """Parameter files of `sysid fit` on one shipped log of each system ([correlation] in)."""
    from pathlib import Path

    from sysid.cli import main
    from sysid.io.paramfile import read_parameter_file

    data = Path(__file__).resolve().parents[3] / "datasets"
    out = tmp_path_factory.mktemp("fits")
    logs = [data / "epas_open_loop_p11_bundled_zstd.mcap",
            data / "ffb_closed_loop_p23_bundled_zstd.mcap"]
    assert main(["fit", *map(str, logs), "-o", str(out)]) == 0
    return {s: read_parameter_file(out / s / "parameters.toml") for s in ("epas", "ffb")}


@pytest.mark.slow
def test_shipped_epas_fit_median_cutoff_is_the_nominal_within_2_percent(shipped_fits):
    pf = shipped_fits["epas"]
    assert set(pf.correlation["names"]) == set(FREE)
    dist = PlantDistribution.from_parameter_file(pf)
    ctrls = _controllers(EPAS_GAINS)
    res = compare_samples(dist, ctrls, J_ARM, n=300, seed=9)
    for _, r in res.summary.iterrows():
        if r["stable_nominal"]:
            assert abs(r["cutoff_hz_median"] / r["cutoff_hz_nominal"] - 1) < 0.02, r


@pytest.mark.slow
def test_fitted_covariance_is_the_fit_results(shipped_fits):
    """The distribution's log-covariance is FitResult.log_covariance() of the same fit
    (through the parameter file's [stderr] and [correlation])."""
    import sysid

    pf = shipped_fits["epas"]
    log = pf.fit["files"][0]
    result = sysid.fit(sysid.load(log))
    C = result.log_covariance()
    d = PlantDistribution.from_parameter_file(pf)
    order = [result.free.index(n) for n in d.names]
    np.testing.assert_allclose(d.log_covariance, C[np.ix_(order, order)], rtol=1e-6,
                               atol=1e-6 * np.abs(C).max())
