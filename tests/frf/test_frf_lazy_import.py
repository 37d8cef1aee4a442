"""``import frf`` is light: its public names load their modules on first use, and the
estimators need ``scipy.signal`` only for a window other than Hann.

So that ``sysid.io.atomic``, which is built on frf's atomic writer, costs no estimator
imports, and every public name still resolves as before.
"""

import subprocess
import sys

import frf


def _loaded(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return out.stdout.strip()


def test_import_frf_loads_no_estimator_until_a_name_is_used():
    code = ("import sys, frf; a = 'frf.spectral' in sys.modules; frf.estimate; "
            "print(a, 'frf.spectral' in sys.modules)")
    assert _loaded(code) == "False True"


def test_a_hann_estimate_needs_no_scipy_signal_and_another_window_loads_it():
    code = ("import sys, numpy as np, frf; u = np.random.default_rng(0).standard_normal(4096); "
            "frf.estimate(u, u, fs=1000.0, nperseg=512); a = 'scipy.signal' in sys.modules; "
            "frf.estimate(u, u, fs=1000.0, nperseg=512, window='hamming'); "
            "print(a, 'scipy.signal' in sys.modules)")
    assert _loaded(code) == "False True"


def test_sysid_atomic_writer_loads_no_estimator():
    code = ("import sys, sysid.io.atomic; "
            "print(any(m in sys.modules for m in ('scipy.signal', 'frf.spectral')))")
    assert _loaded(code) == "False"


def test_every_public_name_resolves_to_its_module_object():
    import importlib

    for name in frf.__all__:
        value = getattr(frf, name)
        module = importlib.import_module(f"frf.{name}") if name in {
            "closed_loop", "errors", "excitation", "grid", "periodic", "spectral",
            "uncertainty"} else None
        assert value is not None
        if module is not None:
            assert value is module
    assert frf.estimate is importlib.import_module("frf.spectral").estimate
    assert frf.FRF is importlib.import_module("frf.frequency_response").FRF
