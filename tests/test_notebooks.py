"""Execute the notebooks of ``notebooks/`` top to bottom (nbclient, a fresh python3 kernel).

A notebook is skipped, with the reason, only when something it needs is not installed or
not shipped (a module of the package, a data file, the kernel); any error inside a cell
fails the test. Each notebook must also finish within its time budget and show figures.
"""

from __future__ import annotations

import importlib
import importlib.util
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"
REAL = (REPO / "datasets" / "real",)

#: What each notebook needs: modules, files (any of the alternatives), time budget in s.
NEEDS = {
    "01_identification.ipynb": {
        "modules": ("sysid.io", "sysid.estimation", "sysid.plots.fit", "frf"),
        "files": ((REPO / "datasets" / "epas_open_loop_p11_per_topic_json_zstd.mcap",),
                  (REPO / "datasets" / "ffb_closed_loop_p23_bundled_zstd.mcap",),
                  (REPO / "datasets" / "manifest.toml",)),
        "budget_s": 90.0,
    },
    "02_controller_design.ipynb": {
        "modules": ("sysid.controllers.synthesis", "sysid.robustness"),
        "files": (),
        "budget_s": 90.0,
    },
    "03_real_data.ipynb": {
        "modules": ("frf", "sysid.identification", "scipy.io"),
        "files": (tuple(d / "MultisineTypeA.mat" for d in REAL),),
        "budget_s": 60.0,
    },
}


def _missing(name: str) -> str | None:
    for mod in ("nbformat", "nbclient", "ipykernel"):
        if importlib.util.find_spec(mod) is None:
            return f"{mod} is not installed (pip install steering-sysid[notebooks])"
    from jupyter_client.kernelspec import KernelSpecManager

    if "python3" not in KernelSpecManager().find_kernel_specs():
        return "no 'python3' Jupyter kernel is installed"
    return None


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(NEEDS))
def test_notebook_runs_top_to_bottom(name):
    path = NOTEBOOKS / name
    assert path.is_file(), f"{path} missing (python notebooks/make_notebooks.py)"
    reason = _missing(name)
    if reason:
        pytest.skip(reason)
    # everything a notebook needs is part of the project: a missing piece is a failure
    for mod in NEEDS[name]["modules"]:
        importlib.import_module(mod)
    for alternatives in NEEDS[name]["files"]:
        assert any(p.is_file() for p in alternatives), f"{name} needs {alternatives[0]}"
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOKS)}})
    t0 = time.perf_counter()
    client.execute()  # raises CellExecutionError with the traceback on any failing cell
    elapsed = time.perf_counter() - t0
    assert elapsed < NEEDS[name]["budget_s"], f"{name} took {elapsed:.1f} s"
    images = sum("image/png" in out.get("data", {})
                 for cell in nb.cells if cell.cell_type == "code"
                 for out in cell.get("outputs", []))
    assert images >= 2, f"{name} drew {images} figures"
    errors = [out for cell in nb.cells if cell.cell_type == "code"
              for out in cell.get("outputs", []) if out.get("output_type") == "error"]
    assert not errors


def test_notebooks_are_generated_from_the_script():
    """The stored notebooks are exactly what make_notebooks.py writes (no stale copies)."""
    if importlib.util.find_spec("nbformat") is None:
        pytest.skip("nbformat is not installed")
    import nbformat

    spec = importlib.util.spec_from_file_location("make_notebooks",
                                                  NOTEBOOKS / "make_notebooks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for name, cells in (("01_identification.ipynb", mod.NB1),
                        ("02_controller_design.ipynb", mod.NB2),
                        ("03_real_data.ipynb", mod.NB3)):
        stored = nbformat.read(NOTEBOOKS / name, as_version=4)
        assert [c.source for c in stored.cells] == [c.source for c in cells], name
        assert all(not c.get("outputs") for c in stored.cells if c.cell_type == "code")
