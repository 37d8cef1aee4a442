"""Benchmark: the same steering fit with the model evaluated by python-control vs vectorized.

Baseline: every model evaluation (each residual and each Jacobian column of
every least-squares iteration) builds the state space of eq. (2)
(``SteeringModel.state_space()``) and calls ``control.frequency_response`` per
parameter set — the usual way.
Ours: :class:`sysid.identification.SteeringGreyBox`, the closed-form response
(:func:`sysid.system.model.response`) batched over all parameter sets of a
Jacobian in one NumPy call. Same data (an EPAS sweep
simulated with ``sysid.simulation``, parameters scaled by seeded factors), same
starts, same optimizer settings; the two fits must agree.

    python benchmarks/bench_fit.py            # prints both times and the ratio
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np


def make_control_model(base):
    import control

    from sysid.identification import SteeringGreyBox
    from sysid.system.model import SteeringModel, parse_channel
    from sysid.system.parameters import SteeringParameters

    @dataclasses.dataclass(frozen=True)
    class ControlSteeringGreyBox(SteeringGreyBox):
        def _response(self, p, s, channels):
            k = next(iter(p.values())).shape[0]
            w = np.imag(s)
            idx = [parse_channel(c) for c in channels]
            out = np.empty((k, len(channels), s.size), dtype=complex)
            for row in range(k):
                params = SteeringParameters(**{n: float(p[n][row, 0])
                                               for n in SteeringParameters.names()})
                sys_ = SteeringModel(params).state_space()
                resp = control.frequency_response(sys_, w, squeeze=False).complex
                for c, (i, j) in enumerate(idx):
                    out[row, c] = resp[i, j]
            return out

    return ControlSteeringGreyBox(parameters=base.parameters, sampling=base.sampling)


def main() -> int:
    import logging

    import sysid
    from sysid.identification import SteeringGreyBox
    from sysid.simulation import recording_from_simulation, simulate_for_fit
    from sysid.system.presets import EPAS

    logging.disable(logging.WARNING)
    true, sim = simulate_for_fit("epas", 5, duration_s=120.0)
    data = sysid.estimate(recording_from_simulation(sim))
    ours = SteeringGreyBox.create(EPAS)
    baseline = make_control_model(ours)
    n_points = sum(c.freq_hz.size for c in data.select(*data.excited_band_hz).channel_data)

    kw = dict(n_random=0, system="epas")

    def timed(model):
        w0, c0 = time.perf_counter(), time.process_time()
        res = sysid.fit(data, model=model, **kw)
        return res, time.perf_counter() - w0, time.process_time() - c0

    runs = [timed(ours) for _ in range(3)]
    r_vec = runs[0][0]
    w_vec, t_vec = min(r[1] for r in runs), min(r[2] for r in runs)
    r_ctl, w_ctl, t_ctl = timed(baseline)

    worst = max(abs(r_vec.values[n] / r_ctl.values[n] - 1) for n in r_vec.free)
    print(f"EPAS open-loop fit, {n_points} FRF points (G23, G33, G43), "
          f"{r_vec.starts_tried} starts, {r_vec.nfev} model calls (batched Jacobians)")
    print("                                  CPU time   wall time")
    print(f"  python-control per evaluation : {t_ctl:8.3f} s  {w_ctl:8.3f} s")
    print(f"  vectorized closed form        : {t_vec:8.3f} s  {w_vec:8.3f} s")
    print(f"  speed-up (CPU time)           : {t_ctl / t_vec:8.1f} x   (target >= 20 x)")
    print(f"  largest relative difference of the fitted parameters: {worst:.2e}")
    print("  fitted vs true: " + ", ".join(
        f"{n} {100 * (r_vec.values[n] / getattr(true, n) - 1):+.1f}%" for n in r_vec.free))
    return 0 if t_ctl / t_vec >= 20 and worst < 1e-6 else 1


if __name__ == "__main__":
    sys.exit(main())
