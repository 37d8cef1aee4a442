"""Fixtures of the report tests: a quick report content and a controller file."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from sysid import report
from sysid.controllers import ClassicalPosition
from sysid.controllers.controller_file import ControllerFile, write_controller
from sysid.controllers.statespace import StateSpaceController
from sysid.io.paramfile import ParameterFile
from sysid.system.presets import EPAS, EPAS_GAINS


@pytest.fixture(scope="session")
def fast_options(coarse_report_grids) -> report.ReportOptions:
    """Coarse grids (tests/conftest.py): the content of every page, in a few seconds."""
    return report.ReportOptions(date="test", samples=60, **coarse_report_grids)


@pytest.fixture(scope="session")
def epas_data(fast_options):
    """The content of an EPAS report from a parameter file with stderr and fit quality."""
    pf = ParameterFile("epas", EPAS.replace(J_s=0.035), stderr={"J_s": 0.0007},
                       fit={"rmse": {"G33": 0.456, "G43": 0.541}, "nrmse": {"G33": 0.05},
                            "band_hz": [0.1, 20.0]})
    return report.compute_report(pf, options=fast_options, sources=["a.mcap"])


@pytest.fixture
def controller_file(tmp_path):
    """(path, controller): a controller file holding a filtered classical PID."""
    c = ClassicalPosition.from_gains(EPAS_GAINS, omega_filter_hz=40.0,
                                     reference_derivatives="filtered")
    r = c.realization()
    content = ControllerFile(StateSpaceController(A=r.A, B=r.B, C=r.C, D=r.D0),
                             gamma_design=2.5, gamma_achieved=2.4, order=2, order_full=4,
                             weights="paper", reduction_error=0.04, reduction_error_hz=9.8)
    path = tmp_path / "controller.json"
    write_controller(path, content)
    return path, c


@pytest.fixture
def pdf_text(tmp_path):
    """A function: the text of PDF bytes (pdftotext, poppler-utils)."""
    if shutil.which("pdftotext") is None:
        pytest.skip("pdftotext (poppler-utils) not installed")

    def text(pdf: bytes) -> str:
        p = tmp_path / "text-of.pdf"
        p.write_bytes(pdf)
        return subprocess.run(["pdftotext", "-layout", str(p), "-"], check=True,
                              capture_output=True, text=True).stdout

    return text
