"""Shared test configuration: matplotlib off-screen, one BLAS thread per xdist worker, the
slow items no decorator marks, the path to the real data, the default H∞ controller files
(synthesized once per run) and the coarse grids of the report."""

import os
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

#: BLAS/OpenMP thread variables given to pytest-xdist workers (and what they start)
ONE_THREAD = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def pytest_configure(config):
    """Under pytest-xdist (``-n``, the default in pyproject.toml) every worker gets one BLAS
    thread: n workers on n cores, not n × n threads fighting for them. Set here, in the
    controller before it starts the workers, so that each worker's OpenBLAS loads with it;
    a variable the caller set is kept (``.ci/run`` reruns with other thread counts)."""
    workers = getattr(config.option, "numprocesses", None)
    if workers and not os.environ.get("PYTEST_XDIST_WORKER"):
        for name in ONE_THREAD:
            os.environ.setdefault(name, "1")


#: Items measured over about 2 s of CPU (the ``slow`` marker) that no decorator can
#: carry: doctests, and test modules without ``import pytest``.
SLOW_ITEMS = frozenset({
    "sysid/plots/report_pages.py::sysid.plots.report_pages.report_pdf_bytes",
    "tests/test_docs.py::test_robustness_guide_example_runs",
})


def pytest_collection_modifyitems(config, items):
    """Mark :data:`SLOW_ITEMS` slow (before ``-m`` selects)."""
    for item in items:
        if item.nodeid in SLOW_ITEMS:
            item.add_marker(pytest.mark.slow)


REPO = Path(__file__).resolve().parents[1]
#: Public real measurements the repository holds (see datasets/real/ATTRIBUTION.md).
REAL_DATA = REPO / "datasets" / "real"


@pytest.fixture(scope="session")
def real_data_dir() -> Path:
    """``datasets/real/`` of this checkout: the real measurements (always present)."""
    return REAL_DATA


@pytest.fixture(scope="session")
def default_controller(tmp_path_factory):
    """A function ``system -> (path, summary)``: ``sysid synth --system <system> -o
    <system>.json --mat <system>.mat --json`` run once per test run, its controller file
    (the ``.mat`` beside it) and its JSON summary.

    The synthesis (EPAS ≈ 20 s, FFb ≈ 12 s of CPU) runs in process, in the first worker
    that asks; under pytest-xdist the files sit in the directory the workers share (the
    parent of each worker's base temp) and an ``fcntl`` lock makes the other workers wait
    for them and read them.
    """
    import contextlib
    import fcntl
    import io
    import json

    from sysid.cli import main

    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # one run's directory, shared by its workers
    shared = root / "default-controllers"
    shared.mkdir(exist_ok=True)

    def controller(system: str) -> tuple[Path, dict]:
        path, summary = shared / f"{system}.json", shared / f"{system}.summary.json"
        with open(shared / f"{system}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
            if not summary.is_file():
                out = io.StringIO()
                with contextlib.redirect_stdout(out):
                    code = main(["synth", "--system", system, "-o", str(path),
                                 "--mat", str(path.with_suffix(".mat")), "--json"])
                assert code == 0, f"sysid synth --system {system} exited {code}"
                part = summary.with_suffix(".part")
                part.write_text(out.getvalue())
                part.replace(summary)  # the summary last: its presence means both are whole
        return path, json.loads(summary.read_text())

    return controller


@pytest.fixture(scope="session")
def coarse_report_grids() -> dict:
    """Coarse J_arm/c_p grids of :class:`sysid.report.ReportOptions`: every page of the
    report with its content, in a few seconds instead of the default grids' tens."""
    import math

    return {"J_arm": (0.0, 0.057, 0.1), "table_J_arm": (0.0, 0.057), "c_p": (0.0, 50.0),
            "fig3_J_arm": (0.0, 0.1), "locus_J_arm": (0.0, 0.01, 0.1, 1.0, math.inf),
            "robust_J_arm": (0.0, 0.057, 0.1)}
