"""Write the three notebooks of ``notebooks/`` from the cell sources below (nbformat v4).

Run from the repository root or from ``notebooks/``::

    python notebooks/make_notebooks.py

The notebooks are stored without outputs; ``tests/test_notebooks.py`` executes them.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

SETUP = """\
%matplotlib inline
from pathlib import Path
import logging
import numpy as np

logging.getLogger("sysid").setLevel(logging.ERROR)   # the loaders' unit notes
REPO = Path.cwd() if (Path.cwd() / "datasets").is_dir() else Path.cwd().parent
DATASETS = REPO / "datasets"
"""

NB1 = [
    new_markdown_cell("""\
# 01 · Identification: log → FRF → fit → residuals

The toolkit's main job on the shipped example logs (`datasets/`, made by `sysid simulate`,
true parameters in `datasets/manifest.toml`): load a sine-sweep log into a `Recording`,
estimate the frequency responses (with coherence), fit the 2-DOF steering model
(paper section II-B) and look at the residuals. The same as `sysid fit LOG`, in three public
calls: `sysid.load`, `sysid.estimate`, `sysid.fit` (`sysid.fit(rec)` alone does all three,
with the defaults of `sysid fit`)."""),
    new_code_cell(SETUP),
    new_code_cell("""\
import tomllib
import sysid

log_file = DATASETS / "epas_open_loop_p11_per_topic_json_zstd.mcap"
rec = sysid.load(log_file)
print(rec.metadata.system, rec.metadata.experiment, f"{rec.duration_s:.0f} s at {rec.fs:g} Hz")
rec.signals.head()"""),
    new_markdown_cell("""\
## FRFs of the open-loop sweep
`sysid.estimate` — the estimation stage of both `sysid fit` and `sysid frf` — estimates
G23 = θp/M_mot, G33 = ωp/M_mot and G43 = M_tb/M_mot (the whole-record sweep response on the
linear DFT grid of Hann segments of a third of the record, with the Welch coherence of
that grid), inside the sweep band found from the recorded excitation."""),
    new_code_cell("""\
frfs = sysid.estimate(rec)
for ch in frfs.channels:
    d = frfs.get(ch)
    print(f"{ch}: {d.freq_hz.size} points, {d.freq_hz[0]:.2f}-{d.freq_hz[-1]:.1f} Hz, "
          f"median coherence {np.median(d.coherence):.3f}")"""),
    new_markdown_cell("## Fit (summed NRMSE over G23, G33, G43) against the true parameters"),
    new_code_cell("""\
result = sysid.fit(frfs)          # sysid.fit(rec) gives the same fit
print(result.table())
manifest = tomllib.loads((DATASETS / "manifest.toml").read_text())
truth = manifest["files"][log_file.name]["parameters"]
for name in ("J_s", "J_p", "c_tb"):
    print(f"{name}: fitted {result.values[name]:.4g}, true {truth[name]:.4g}, "
          f"error {100 * (result.values[name] / truth[name] - 1):+.2f} %")"""),
    new_code_cell("""\
from sysid.plots.fit import plot_fit

plot_fit(result).fig"""),
    new_markdown_cell("""\
## Residuals
The model at the fitted values against the measured FRF, per channel: the relative complex
error |H_model − H_meas| / |H_meas| (its RMS over the grid is the NRMSE)."""),
    new_code_cell("""\
from sysid.plots.style import figure, freq_axis

fig, axes = figure(1, 1, size=(7.0, 3.4))
ax = axes[0, 0]
for ch in result.channels:
    d = result.data[0].get(ch)
    rel = np.abs(result.response(ch, d.freq_hz) - d.response) / np.abs(d.response)
    ax.plot(d.freq_hz, 100 * rel, label=f"{ch} (NRMSE {result.nrmse[ch]:.3f})")
freq_axis(ax)
ax.set_ylabel("relative residual [%]")
ax.set_yscale("log")
ax.legend()
fig"""),
    new_markdown_cell("""\
## Closed loop (FFb): indirect identification and measured tracking
The FFb log is a reference sweep under the known classical controller (its spec is in the
log's metadata); the controller is taken out (indirect route) and the same fit follows.
The measured θp/θp,ref is drawn against the prediction of the fitted model."""),
    new_code_cell("""\
from sysid import analysis
from sysid.plots import plot_tracking

ffb_log = DATASETS / "ffb_closed_loop_p23_bundled_zstd.mcap"
ffb = sysid.estimate(sysid.load(ffb_log))
ffb_fit = sysid.fit(ffb)
print(ffb_fit.table())
meas = ffb.closed.select(*ffb.closed.excited_band_hz).get("theta_p/theta_p_ref")
f = np.logspace(-1, 1.6, 300)
model_T = analysis.tracking_response(sysid.SteeringModel(ffb_fit.parameters()), ffb.controller,
                                     f)
plot_tracking(f, {"classical": model_T},
              {"classical": (meas.freq_hz, meas.response, meas.coherence)},
              title=f"FFb tracking, controller in the log: {ffb.controller.label}",
              show_coherence=True).fig"""),
]

NB2 = [
    new_markdown_cell("""\
# 02 · Controller design: classical, static torque feedback, H∞; robustness over J_arm

Paper sections II-C, III and IV-C on the Table I presets: the classical PID (eq. 3), the
static torque feedback (eq. 5) with α1′ < 0 (Proposition 3.1) and the LMI/Riccati H∞
controller with the disc |1 + hλ| ≤ 1 (section III-B), compared by tracking, loop gains,
robust stability and cut-off over the arm inertia J_arm."""),
    new_code_cell(SETUP),
    new_code_cell("""\
import pandas as pd
from sysid import analysis
from sysid.controllers import ClassicalPosition, StaticTorqueFeedback, TorquePI
from sysid.controllers import choose_negative_alpha1p
from sysid.controllers.synthesis import default_hinf_synthesis
from sysid.system.model import SteeringModel
from sysid.system.presets import EPAS, FFB, EPAS_GAINS, FFB_GAINS
from sysid import plots

systems = {"epas": (EPAS, EPAS_GAINS), "ffb": (FFB, FFB_GAINS)}
choice = choose_negative_alpha1p(FFB, FFB_GAINS)
print(choice.sentence("ffb"))"""),
    new_markdown_cell("""\
## The H∞ designs (default weights of `sysid synth`), verified
γ design against the recomputed closed-loop norm, orders, reduction error."""),
    new_code_cell("""\
designs = {name: default_hinf_synthesis(name) for name in systems}
pd.DataFrame({name: {k: v for k, v in d.summary().items() if not isinstance(v, dict)}
              for name, d in designs.items()})"""),
    new_code_cell("""\
controllers = {}
for name, (p, g) in systems.items():
    a1 = g["alpha1p"] if g["alpha1p"] < 0 else choice.value
    controllers[name] = {
        "classical": ClassicalPosition.from_gains(g),
        "torque_feedback": StaticTorqueFeedback.from_gains(g, alpha1p=a1),
        "hinf": designs[name].controller,
    }
f = np.logspace(-1, 2, 400)"""),
    new_markdown_cell("## Fig. 8 (model): tracking θp/θp,ref, J_arm = 0"),
    new_code_cell("""\
fig, axes = plots.style.figure(2, 2, size=(12, 6), sharex="col")
for k, (name, (p, g)) in enumerate(systems.items()):
    m = SteeringModel(p)
    T = {key: analysis.tracking_response(m, c, f) for key, c in controllers[name].items()}
    plots.plot_tracking(f, T, title=name.upper(), ax=axes[:, k])
fig"""),
    new_markdown_cell("## Fig. 5: closed-loop responses (eq. 17) and the H∞ targets "
                      "(inverse weights)"),
    new_code_cell("""\
fig, axes = plots.style.figure(2, 3, size=(13, 7))
for k, (name, (p, g)) in enumerate(systems.items()):
    m = SteeringModel(p)
    cl = {key: analysis.closed_loop_responses(m, c, f, ("omega_s", "e", "M_tb"))
          for key, c in controllers[name].items() if key != "hinf"}
    w = designs[name].weights
    targets = {"omega_s": 1 / w.response("W_zd", f), "e": 1 / w.response("W_z1", f),
               "M_tb": 1 / w.response("W_z2", f)}
    plots.plot_closed_loop_targets(f, cl, targets, title=name.upper(), ax=axes[k])
fig"""),
    new_markdown_cell("""\
## Fig. 6: robust stability over J_arm ∈ [0, ∞) and the loop gains
Eigenvalues of A′cl(p), p = 1/(J_s + J_arm) → 0 included (Remark 3.2), and L0, L1, L1,H∞."""),
    new_code_cell("""\
from sysid.robustness import driver_port_root_locus

fig, axes = plots.style.figure(1, 2, size=(12, 4.4))
for k, (name, (p, g)) in enumerate(systems.items()):
    loc = driver_port_root_locus(p, designs[name].controller)
    plots.plot_root_locus(loc["J_arm"], loc["poles"], title=f"{name.upper()} H∞ root locus",
                          xlim=(-60, 5), ylim=(-60, 60), ax=axes[0, k])
    print(name, "stable up to J_arm =", designs[name].stable_up_to)
fig2, axes2 = plots.style.figure(2, 2, size=(12, 6), sharex="col")
for k, (name, (p, g)) in enumerate(systems.items()):
    m = SteeringModel(p)
    L = {key: analysis.loop_gains(m, c, f)["L1"] for key, c in controllers[name].items()}
    plots.plot_loop_gains(f, L, title=f"{name.upper()} loop gains", ax=axes2[:, k])
fig"""),
    new_code_cell("fig2"),
    new_markdown_cell("## Fig. 9: cut-off over J_arm and step responses at J_arm = 0 and "
                      "0.057 kg·m²"),
    new_code_cell("""\
J = np.round(np.linspace(0.0, 0.4, 9), 3)
fig, axes = plots.style.figure(2, 3, size=(15, 7))
rows = []
for k, (name, (p, g)) in enumerate(systems.items()):
    sweep = analysis.sweep_arm_inertia(p, controllers[name], J_arm=J)
    plots.plot_cutoff_vs_arm_inertia(sweep, title=f"{name.upper()} cut-off", ax=axes[k, 0])
    for c, j in enumerate((0.0, 0.057)):
        m = SteeringModel(p, J_arm=j)
        steps = {key: analysis.step_response(m, ctrl, t_end_s=0.8, dt_s=5e-4)
                 for key, ctrl in controllers[name].items()}
        plots.plot_step_responses(steps, title=f"{name.upper()}, J_arm = {j} kg m²",
                                  ax=axes[k, c + 1])
    rows += analysis.compare(p, controllers[name], [0.0, 0.057])
fig"""),
    new_code_cell("""\
table = pd.DataFrame(rows)
table["system"] = ["epas"] * 6 + ["ffb"] * 6
table.pivot_table(index=["system", "J_arm"], columns="controller", values="cutoff_hz")"""),
    new_markdown_cell("## Fig. 3: cut-off change over c_p and J_arm, position vs torque control"),
    new_code_cell("""\
cp, ja = [], []
for name, (p, g) in systems.items():
    cp.append(analysis.sweep_rack_stiffness(p, {"classical": ClassicalPosition.from_gains(g)},
                                            c_p=np.linspace(0, 50, 11)).assign(system=name))
    ja.append(analysis.sweep_arm_inertia(p, {"classical": ClassicalPosition.from_gains(g),
                                             "torque_pi": TorquePI.from_gains(g)},
                                         J_arm=np.linspace(0, 0.1, 11)).assign(system=name))
plots.plot_cutoff_change(pd.concat(cp), pd.concat(ja)).fig"""),
]

NB3 = [
    new_markdown_cell("""\
# 03 · Real data: a two-inertia motor bench and the EMPS positioning system

Public measurements nobody here generated (attribution in `datasets/real/ATTRIBUTION.md`):

* **MultisineTypeA** — motor and load coupled by a flexible shaft, current-driven, open
  loop, Schroeder multisine 11–250 Hz, 20 periods: periodic FRF, two-inertia fit.
* **EMPS** — a prismatic joint under a known position/velocity controller (closed loop):
  the FRF of the plant from the reference (joint input–output), and the rigid-body model
  M q̈ = F − Fv q̇ − Fc sign(q̇) − offset of the benchmark, against its published
  M = 95.11 kg and Fv = 203.5 N·s/m."""),
    new_code_cell(SETUP),
    new_code_cell("""\
import scipy.io as sio
import frf
from sysid.identification import fit, TwoInertia, MassDamper
from sysid.plots.style import bode_axes, mag_db, phase_deg, legend


def real_file(name):
    path = DATASETS / "real" / name
    return path if path.is_file() else None


ms = sio.loadmat(real_file("MultisineTypeA.mat"))
fs, period = float(ms["fs"][0, 0]), int(ms["nrofs"][0, 0])
# the load encoder counts the other way
h = frf.estimate_periodic(ms["iq_adx"].ravel(),
                          np.column_stack([ms["theta_mx"].ravel(), -ms["theta_my"].ravel()]),
                          fs, period=period, n_transient=1, input_name="iq_adx",
                          output_names=["theta_m", "theta_l"], input_unit="A",
                          output_units="rad")
print(h.n_averages, "periods averaged,", h.freq_hz.size, "lines, min coherence",
      round(float(h.coherence.min()), 4))"""),
    new_code_cell("""\
bench = fit({"theta_m": (h.freq_hz, h.response[0, 0]), "theta_l": (h.freq_hz, h.response[1, 0])},
            model=TwoInertia.create(J_m=1e-4, J_l=1e-4, c=10.0), channels=("theta_m", "theta_l"))
modes = TwoInertia.create().characteristic_frequencies(bench.values)
mag = np.abs(h.response[0, 0])
f = h.freq_hz
f_anti = f[(f >= 40) & (f <= 65)][np.argmin(mag[(f >= 40) & (f <= 65)])]
f_res = f[(f >= 65) & (f <= 100)][np.argmax(mag[(f >= 65) & (f <= 100)])]
print({k: round(v, 4) for k, v in bench.values.items()}, bench.nrmse)
print(f"antiresonance: measured {f_anti:g} Hz, model {modes['antiresonance_hz']:.1f} Hz; "
      f"resonance: measured {f_res:g} Hz, model {modes['resonance_hz']:.1f} Hz")"""),
    new_code_cell("""\
fig, axes = bode_axes(n_cols=2, with_coherence=True)
for c, ch in enumerate(("theta_m", "theta_l")):
    H = h.response[c, 0]
    model = bench.response(ch, f)
    axes[0, c].plot(f, mag_db(H), "k.", ms=3, label="measured")
    axes[0, c].plot(f, mag_db(model), "r-", label="two-inertia fit")
    axes[1, c].plot(f, phase_deg(H), "k.", ms=3)
    axes[1, c].plot(f, phase_deg(model), "r-")
    axes[2, c].plot(f, h.coherence[c, 0], "k-", lw=1)
    axes[0, c].set_title(f"{ch} / iq")
    axes[0, c].set_ylabel("magnitude [dB re 1 rad/A]")
    axes[1, c].set_ylabel("phase [deg]")
    axes[2, c].set_ylabel("coherence [-]")
legend(axes[0, 0])
fig"""),
    new_markdown_cell("""\
## EMPS (closed loop, known controller)
`vir = kv (kp (qg − qm) − dq)`, force = gtau·vir. The plant FRF from the reference is
the ratio of the two closed-loop FRFs qm/qg and F/qg (joint input–output, not biased by
the feedback); the rigid-body parameters come from the benchmark's own inverse-dynamics
least squares on the filtered signals (Coulomb friction is not linear, so an FRF fit
alone cannot give them)."""),
    new_code_cell("""\
from scipy.signal import butter, filtfilt

emps_file = real_file("DATA_EMPS.mat")
if emps_file is None:
    print("DATA_EMPS.mat not found; skipping the EMPS part")
else:
    e = sio.loadmat(emps_file)
    t = e["t"].ravel()
    fs_e = 1.0 / np.median(np.diff(t))
    q, F = e["qm"].ravel(), e["gtau"][0, 0] * e["vir"].ravel()
    b, a = butter(4, 20.0 / (fs_e / 2))
    qf, Ff = filtfilt(b, a, q), filtfilt(b, a, F)
    v = np.gradient(qf, 1 / fs_e)
    acc = np.gradient(v, 1 / fs_e)
    X = np.column_stack([acc, v, np.sign(v), np.ones_like(v)])[100:-100]
    (M, Fv, Fc, off), *_ = np.linalg.lstsq(X, Ff[100:-100], rcond=None)
    print(f"M = {M:.2f} kg (published 95.11, {100 * (M / 95.11 - 1):+.1f} %), "
          f"Fv = {Fv:.1f} N s/m (published 203.5), Fc = {Fc:.1f} N, offset = {off:.2f} N")
    he = frf.estimate(e["qg"].ravel(), np.column_stack([q, F]), fs_e, nperseg=4096)
    G = he.response[0, 0] / he.response[1, 0]
    keep = (he.freq_hz > 0.3) & (he.freq_hz < 20)
    fe = he.freq_hz[keep]
    s = 2j * np.pi * fe
    fig, axes = bode_axes(with_coherence=False)
    axes[0, 0].plot(fe, mag_db(G[keep]), "k.", ms=3, label="measured qm/F (joint I/O)")
    axes[0, 0].plot(fe, mag_db(1 / (M * s**2 + Fv * s)), "r-", label="1/(M s² + Fv s)")
    axes[1, 0].plot(fe, phase_deg(G[keep]), "k.", ms=3)
    axes[1, 0].plot(fe, phase_deg(1 / (M * s**2 + Fv * s)), "r-")
    axes[0, 0].set_ylabel("magnitude [dB re 1 m/N]")
    axes[1, 0].set_ylabel("phase [deg]")
    legend(axes[0, 0])
fig"""),
]


def write(name: str, cells: list) -> Path:
    nb = new_notebook(cells=cells, metadata={
        "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
        "language_info": {"name": "python"},
    })
    path = HERE / name
    nbformat.write(nb, path)
    return path


if __name__ == "__main__":
    for name, cells in (("01_identification.ipynb", NB1), ("02_controller_design.ipynb", NB2),
                        ("03_real_data.ipynb", NB3)):
        print(write(name, cells))
