"""Shared test configuration: matplotlib off-screen, the path to the real data."""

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

REPO = Path(__file__).resolve().parents[1]
#: Public real measurements the repository holds (see datasets/real/ATTRIBUTION.md).
REAL_DATA = REPO / "datasets" / "real"


@pytest.fixture(scope="session")
def real_data_dir() -> Path:
    """``datasets/real/`` of this checkout: the real measurements (always present)."""
    return REAL_DATA
