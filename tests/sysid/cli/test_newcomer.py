"""The newcomer's CLI items: ``compare --controller``, a log given as ``--params``,
progress on stderr, JSON outputs that agree across verbs, the ``frf --plot`` figure.

The verbs run in this process (``sysid.cli.main``); progress is drawn only when stderr
is a terminal, so the progress tests give the command a pseudo-terminal in a subprocess,
or a stderr that says it is one. The main job on one log runs as the ``sysid`` command.
"""

from __future__ import annotations

import json
import os
import pty
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sysid.cli import main

ROOT = Path(__file__).resolve().parents[3]
EPAS_LOG = ROOT / "datasets" / "epas_open_loop_p11_bundled_zstd.mcap"
FFB_LOG = ROOT / "datasets" / "ffb_closed_loop_p23_bundled_zstd.mcap"
#: Unit spellings the JSON outputs use (those of sysid.system.parameters).
UNITS = {"N*m", "N*m/rad", "N*m*s/rad", "kg*m^2", "rad", "rad/s", "-", "Hz", "s"}


def _sysid(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sysid.cli", *map(str, argv)],
                          capture_output=True, text=True, check=False, timeout=600)


def _sysid_tty(*argv: str) -> tuple[int, str, str]:
    """Run with stderr on a pseudo-terminal (progress drawn); (code, stdout, stderr)."""
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "sysid.cli", *map(str, argv)],
                            stdout=subprocess.PIPE, stderr=slave, text=True)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    out = proc.stdout.read()
    proc.wait(timeout=600)
    proc.stdout.close()
    os.close(master)
    return proc.returncode, out, b"".join(chunks).decode("utf-8", "replace")


def _tree(root: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(root)): None if p.is_dir() else p.read_bytes()
            for p in sorted(root.rglob("*"))}


def _main(capsys, *argv) -> tuple[int, str, str]:
    """``sysid ARGV`` in this process: (exit code, stdout, stderr)."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _one_line_error(run: tuple[int, str, str], verb: str, *needles: str) -> None:
    code, out, err = run
    assert code == 2, err
    assert out == ""
    assert err.count("\n") == 1 and err.startswith(f"sysid {verb}: error: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, err


def _bar_lines(stderr: str) -> list[str]:
    """The successive states of the progress bar (carriage-return separated)."""
    return [s.strip() for s in stderr.replace("\r\n", "\r").split("\r") if s.strip()]


def _walk(obj, path=""):
    """(path, key, value) of every mapping entry in a JSON document."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield path, k, v
            yield from _walk(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _walk(v, f"{path}[{i}]")


def _check_agreed(doc: dict, verb: str) -> None:
    """Units in one spelling, ``system`` present, ``stable_up_to`` a number or null."""
    text = json.dumps(doc)
    assert "Infinity" not in text and "NaN" not in text
    assert "system" in doc or all("system" in f for f in doc.get("fits", [None])), verb
    for where, key, value in _walk(doc):
        if key == "unit":
            assert value in UNITS, (verb, where, value)
        elif key == "units":
            assert all(u in UNITS for u in value.values()), (verb, where, value)
        elif key == "stable_up_to":
            values = value.values() if isinstance(value, dict) else [value]
            assert all(v is None or isinstance(v, int | float) for v in values), (where, value)
        assert not (isinstance(value, str) and value.startswith("inf")), (verb, where, value)


@pytest.fixture
def epas_controller(default_controller) -> tuple[Path, dict]:
    """``sysid synth --system epas -o k.json --json``, run once per test run (tests/conftest.py):
    (file, JSON summary)."""
    return default_controller("epas")


# --- 1. compare --controller ------------------------------------------------------------


def _hinf_rows(doc: dict) -> list[dict]:
    return [r for r in doc["results"] if r["controller"] == "hinf"]


@pytest.mark.slow  # compare's own synthesis (the file's is shared)
def test_compare_with_the_synth_controller_gives_the_synthesized_rows(epas_controller,
                                                                      capsys):
    path, _ = epas_controller
    arm = "0,0.057"
    own = _main(capsys, "compare", "--system", "epas", "--arm-inertia", arm, "--json")
    given = _main(capsys, "compare", "--system", "epas", "--arm-inertia", arm,
                  "--controller", path, "--json")
    assert own[0] == 0 and given[0] == 0, (own[2], given[2])
    a, b = _hinf_rows(json.loads(own[1])), _hinf_rows(json.loads(given[1]))
    assert len(a) == len(b) == 2
    for ra, rb in zip(a, b, strict=True):
        assert ra["J_arm"] == rb["J_arm"] and ra["stable"] == rb["stable"]
        for k in ("cutoff_hz", "peak_db", "phase_margin_deg", "gain_margin_db"):
            if ra[k] is None:
                assert rb[k] is None, k
            else:
                np.testing.assert_allclose(rb[k], ra[k], rtol=1e-6, atol=1e-9, err_msg=k)
    assert json.loads(given[1])["hinf_source"] == str(path)


def test_compare_refuses_a_controller_of_the_other_system(epas_controller, capsys):
    path, _ = epas_controller
    run = _main(capsys, "compare", "--system", "ffb", "--controller", path, "--json")
    _one_line_error(run, "compare", str(path), "'epas'", "'ffb'")


def test_compare_refuses_a_file_that_is_no_controller(tmp_path, capsys):
    bad = tmp_path / "k.json"
    bad.write_text('{"gains": 1}\n')
    _one_line_error(_main(capsys, "compare", "--system", "epas", "--controller", bad),
                    "compare", "k.json")
    _one_line_error(_main(capsys, "compare", "--system", "epas", "--controller",
                          tmp_path / "missing.json"), "compare", "missing.json")


# --- 2. a log given as --params ---------------------------------------------------------


@pytest.mark.parametrize("verb, extra", [
    ("compare", ["--no-hinf"]),
    ("synth", ["-o", "k.json"]),
    ("report", ["-o", "r.pdf"]),
])
def test_a_log_as_params_is_one_line_naming_it(tmp_path, capsys, monkeypatch, verb, extra):
    monkeypatch.chdir(tmp_path)
    before = _tree(tmp_path)
    run = _main(capsys, verb, "--params", EPAS_LOG, *extra)
    _one_line_error(run, verb, str(EPAS_LOG), "binary")
    assert "utf-8" not in run[2].lower()
    assert _tree(tmp_path) == before


# --- 3. progress on stderr --------------------------------------------------------------


def test_no_progress_when_stderr_is_not_a_terminal(tmp_path, capsys):
    code, _, err = _main(capsys, "simulate", "--system", "epas", "--duration", "5",
                         "-o", tmp_path / "s.mcap")
    assert code == 0 and err == ""


@pytest.mark.slow  # the synthesis itself, reporting its stages (not the shared file)
def test_synth_shows_its_stages(tmp_path):
    code, out, err = _sysid_tty("synth", "--system", "epas", "-o", tmp_path / "k.json")
    assert code == 0, err
    states = _bar_lines(err)
    for stage in ("parameters and weights", "H-inf", "gamma* (Riccati)", "verify",
                  "write controller file"):
        assert any(stage in s for s in states), (stage, states)
    assert "3/3 done" in states[-1]


def test_simulate_shows_its_stages(tmp_path, terminal_stderr):
    stderr = terminal_stderr()
    code = main(["simulate", "--system", "ffb", "--duration", "5", "-o", str(tmp_path / "s.mcap")])
    err = stderr.getvalue()
    assert code == 0, err
    states = _bar_lines(err)
    for stage in ("simulate ffb 5 s", "write s.mcap", "write s.truth.toml"):
        assert any(stage in s for s in states), (stage, states)
    assert "3/3 done" in states[-1]


@pytest.mark.slow
def test_frf_shows_its_stages(tmp_path):
    code, out, err = _sysid_tty("frf", EPAS_LOG, "-o", tmp_path, "--plot")
    assert code == 0, err
    states = _bar_lines(err)
    name = EPAS_LOG.name
    stem = name.rsplit(".", 1)[0]
    for stage in (f"load {name}", f"FRF {name}", f"save {stem}.frf.npz",
                  f"plot {stem}.frf.png"):
        assert any(stage[:30] in s for s in states), (stage, states)
    assert "4/4 done" in states[-1]


@pytest.mark.slow
def test_report_shows_its_stages_and_completes(tmp_path, epas_controller, coarse_report,
                                               terminal_stderr):
    path, _ = epas_controller
    stderr = terminal_stderr()
    code = main(["report", "--system", "epas", "--controller", str(path),
                 "-o", str(tmp_path / "r.pdf")])
    err = stderr.getvalue()
    assert code == 0, err
    states = _bar_lines(err)
    for stage in ("read inputs", "H-infinity controller file", "compute", "render PDF"):
        assert any(stage in s for s in states), (stage, states)
    done = [s for s in states if "done" in s]
    assert done and "4/4 done" in done[-1]


# --- 4. JSON outputs that agree ---------------------------------------------------------


def test_synth_json_has_the_system_and_a_numeric_stable_up_to(epas_controller):
    _, doc = epas_controller
    _check_agreed(doc, "synth")
    assert doc["system"] == "epas"
    assert set(doc["stable_up_to"]) == {"full", "reduced"}
    assert "null" in doc["stable_up_to_null"]


def test_compare_json_agrees(epas_controller, capsys):
    path, _ = epas_controller
    code, out, err = _main(capsys, "compare", "--system", "epas", "--arm-inertia", "0",
                           "--controller", path, "--json")
    assert code == 0, err
    doc = json.loads(out)
    _check_agreed(doc, "compare")
    assert doc["system"] == "epas" and doc["units"] == {"J_arm": "kg*m^2"}


def test_frf_json_agrees(tmp_path, capsys):
    code, out, err = _main(capsys, "frf", FFB_LOG, "-o", tmp_path, "--json")
    assert code == 0, err
    doc = json.loads(out)
    _check_agreed(doc, "frf")
    assert doc["system"] == "ffb" and doc["logs"][0]["system"] == "ffb"
    assert doc["logs"][0]["frf"]["units"]["M_tb"] == "N*m"


@pytest.mark.slow
def test_fit_json_lists_the_files_written(tmp_path):
    """The main job as the ``sysid`` command (a subprocess), on one log."""
    out = tmp_path / "fit-out"
    proc = _sysid("fit", EPAS_LOG, "-o", out, "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    _check_agreed(doc, "fit")
    assert doc["system"] == "epas"
    written = sorted(doc["written"])
    assert written == sorted(str(p) for p in (out / "epas").iterdir())
    assert str(out / "epas" / "parameters.toml") in written


@pytest.mark.slow
def test_simulate_and_report_json_agree(tmp_path, epas_controller, coarse_report, capsys):
    path, _ = epas_controller
    code, out, err = _main(capsys, "simulate", "--system", "epas", "--duration", "5",
                           "-o", tmp_path / "s.mcap", "--json")
    assert code == 0, err
    _check_agreed(json.loads(out), "simulate")
    code, out, err = _main(capsys, "report", "--system", "epas", "--controller", path,
                           "-o", tmp_path / "r.pdf", "--json")
    assert code == 0, err
    doc = json.loads(out)
    _check_agreed(doc, "report")
    assert doc["system"] == "epas"


# --- 5. frf --plot ----------------------------------------------------------------------


def test_frf_plot_spans_the_excited_band():
    import matplotlib

    matplotlib.use("Agg")
    import sysid
    from sysid.estimation import estimate_frf
    from sysid.plots.frf import NOTES, excited_band, plot_frf

    h = estimate_frf(sysid.load(FFB_LOG))
    band = excited_band(h)
    assert band is not None and band[0] < 1.0 < 10.0 < band[1]
    drawn = plot_frf(h)
    ax_m, ax_p = drawn.axes[0, 0], drawn.axes[1, 0]
    lo, hi = ax_m.get_xlim()
    assert band[0] / 3.5 < lo <= band[0] and band[1] <= hi < band[1] * 3.5
    # the phase inside the band is unwrapped and stays on one branch (no -1000 deg)
    phase = drawn.lines["theta_p/M_mot"][1].get_ydata()
    assert np.all(np.abs(phase) < 360.0)
    assert -400.0 < ax_p.get_ylim()[0] and ax_p.get_ylim()[1] < 400.0
    # one legend for the figure (placed at draw time where it covers least); the error band's size
    # per panel in its title
    assert len(drawn.fig.legends) == 1 and all(a.get_legend() is None for a in drawn.fig.axes)
    labels = [t.get_text() for t in drawn.fig.legends[0].get_texts()]
    assert any(t.startswith("excited band") for t in labels)
    assert any(t.startswith("±2σ random error") for t in labels)
    assert "±2σ median ±" in ax_m.get_title()
    assert NOTES["joint_io"].split(":")[0] in drawn.fig.get_suptitle().replace("\n", " ")
