"""Benchmark the exported controller step (``sysid export``) against the 1 ms budget of the rig.

Exports the default H∞ controller of a system (``sysid synth``'s, synthesized in process)
as double, float32 and fixed-point C, compiles each with a small timing harness (``-O2``,
the machine's C compiler) and prints the time per step of each against the sample time
h = 1 ms, beside the numpy model of the same arithmetic (what ``sysid export --check``
runs without a compiler). Each harness also checks its last output against the numpy
model, so that a timing never comes from a step that computes something else.

Run: ``python benchmarks/bench_export.py [--system epas] [--steps 10000000]``.
Target: every C step below 1 % of h on a desktop core (10 µs).
"""

from __future__ import annotations

import argparse
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

HARNESS = r"""
#include <stdio.h>
#include <time.h>
#include "%(hdr)s"
int main(void)
{
    %(state)s s;
    %(t)s in[4];
    %(t)s y = 0;
    long k, n = %(n)ld;
    clock_t c0;
    double sec;
    %(init)s(&s);
    c0 = clock();
    for (k = 0; k < n; ++k) {
        in[0] = (%(t)s)(%(scale)s * (k %% 1000));
        in[1] = (%(t)s)(%(scale)s * ((k + 300) %% 1000));
        in[2] = (%(t)s)(%(scale)s * 10 * (k %% 37));
        in[3] = (%(t)s)(%(scale)s * 5 * (k %% 11));
        y = %(step)s(&s, in);
    }
    sec = (double)(clock() - c0) / CLOCKS_PER_SEC;
    printf("%%.6g %%.17g\n", 1e9 * sec / (double)n, (double)y);
    return 0;
}
"""


def _inputs(k: np.ndarray, scale: float) -> np.ndarray:
    return np.column_stack([scale * (k % 1000), scale * ((k + 300) % 1000),
                            scale * 10 * (k % 37), scale * 5 * (k % 11)])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--system", default="epas", choices=("epas", "ffb"))
    ap.add_argument("--steps", type=int, default=10_000_000)
    args = ap.parse_args()

    from sysid.controllers import export_c
    from sysid.controllers.codegen.check import Stepper, find_compiler
    from sysid.controllers.codegen.fixedpoint import FixedStepper
    from sysid.controllers.controller_file import write_controller
    from sysid.controllers.synthesis import default_hinf_synthesis

    cc = find_compiler()
    if cc is None:
        raise SystemExit("no C compiler found")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        write_controller(d / "k.json", default_hinf_synthesis(args.system), system=args.system)
        res = export_c(d / "k.json", d / "dbl", "k", fixed_point=True)
        export_c(d / "k.json", d / "flt", "k", float32=True)
        fp = res.fixed_point
        cases = {
            "double": (d / "dbl", "k.h", "k_state", "double", "k_init", "k_step", "k.c", 1e-5),
            "float32": (d / "flt", "k.h", "k_state", "float", "k_init", "k_step", "k.c", 1e-5),
            "fixed": (d / "dbl", "k_q.h", "k_q_state", "int32_t", "k_q_init", "k_q_step",
                      "k_q.c", None),
        }
        n_check = 20_000
        print(f"{args.system}: {res.realization.order} states, h = 1 ms, {args.steps} steps")
        for label, (where, hdr, state, t, init, step, src, scale) in cases.items():
            if scale is None:  # counts: the same SI inputs as the double harness
                scale_text = f"{1e-5 / fp.in_lsb[0]:.17g}"
            else:
                scale_text = f"{scale:.17g}"
            harness = where / f"bench_{label}.c"
            exe = where / f"bench_{label}"
            for n, out in ((args.steps, exe), (n_check, where / f"check_{label}")):
                harness.write_text(HARNESS % {"hdr": hdr, "state": state, "t": t, "init": init,
                                              "step": step, "n": n, "scale": scale_text})
                subprocess.run([cc, "-std=c99", "-O2", "-I", str(where), str(harness),
                                str(where / src), "-o", str(out)], check=True)
            ns, _ = map(float, subprocess.run([str(exe)], capture_output=True, text=True,
                                              check=True).stdout.split())
            _, y_last = map(float, subprocess.run([str(where / f"check_{label}")],
                                                  capture_output=True, text=True,
                                                  check=True).stdout.split())
            k = np.arange(n_check)
            t0 = time.perf_counter()
            if label == "fixed":
                model = FixedStepper(fp)
                u = np.trunc(_inputs(k, float(scale_text))).astype(np.int64)
                y_model = [model.step(row) for row in u][-1]
            else:
                model = Stepper(res.realization, precision="float" if t == "float" else "double")
                y_model = [model.step(row) for row in _inputs(k, 1e-5).astype(
                    np.float32 if t == "float" else float)][-1]
            numpy_ns = 1e9 * (time.perf_counter() - t0) / n_check
            same = "same" if float(y_model) == y_last else f"DIFFERS ({y_model} vs {y_last})"
            print(f"  {label:8s} C {ns:8.1f} ns/step ({ns / 1e6:.4%} of h)   numpy model "
                  f"{numpy_ns / 1e3:8.1f} us/step ({numpy_ns / ns:6.0f}x)   last output {same}")


if __name__ == "__main__":
    main()
