"""CLI: output paths checked before the work, ``fit`` always writes
``DIR/<system>/``, ``synth --order`` range-checked, ``sysid --version``, ``--params``
given a log. Every refusal: exit 2, one line on stderr, nothing written."""

from __future__ import annotations

import importlib.metadata
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sysid.cli import main
from sysid.io.paramfile import read_parameter_file

ROOT = Path(__file__).resolve().parents[3]
EPAS_LOG = ROOT / "datasets" / "epas_open_loop_p11_bundled_zstd.mcap"
EPAS_LOGS = sorted((ROOT / "datasets").glob("epas_*.mcap"))


def _tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its content (None for a directory)."""
    return {str(p.relative_to(root)): None if p.is_dir() else p.read_bytes()
            for p in sorted(root.rglob("*"))}


def _refused(capsys, tmp_path: Path, argv: list[str], *needles: str) -> str:
    """Run ``argv``; assert exit 2, one line on stderr, nothing on stdout, tmp_path untouched."""
    before = _tree(tmp_path)
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert code == 2, err
    assert out == ""
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith(f"sysid {argv[0]}: error: ")
    assert ".tmp" not in err and "Traceback" not in err
    for needle in needles:
        assert needle in err, err
    assert _tree(tmp_path) == before  # nothing written, nothing created
    return err


def _subprocess(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sysid.cli", *argv], capture_output=True,
                          text=True, check=False)


# --- 1. output paths checked before the work starts -------------------------------------


def test_fit_output_an_existing_file_is_refused_before_the_fit(tmp_path, capsys):
    target = tmp_path / "existing_file"
    target.write_text("keep me\n")
    err = _refused(capsys, tmp_path, ["fit", EPAS_LOG, "-o", target])
    assert err == f"sysid fit: error: -o {target}: exists and is a file, not a directory\n"
    assert target.read_text() == "keep me\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["existing_file"]


@pytest.mark.parametrize("verb_argv", [
    lambda d: ["fit", EPAS_LOG, "-o", d / "afile" / "out"],
    lambda d: ["frf", EPAS_LOG, "-o", d / "afile"],
    lambda d: ["simulate", "--system", "epas", "-o", d / "afile" / "x.mcap"],
    lambda d: ["synth", "--system", "epas", "-o", d / "afile" / "k.json"],
    lambda d: ["report", "--system", "epas", "--no-hinf", "-o", d / "afile" / "r.pdf"],
], ids=["fit", "frf", "simulate", "synth", "report"])
def test_a_file_where_a_directory_is_needed(tmp_path, capsys, verb_argv):
    (tmp_path / "afile").write_text("x")
    _refused(capsys, tmp_path, verb_argv(tmp_path), "afile")


@pytest.mark.parametrize("verb_argv", [
    lambda d: ["simulate", "--system", "epas", "-o", d / "adir"],
    lambda d: ["simulate", "--system", "epas", "-o", d / "x.mcap"],      # x.truth.toml a dir
    lambda d: ["synth", "--system", "epas", "-o", d / "adir"],
    lambda d: ["synth", "--system", "epas", "-o", d / "k.json", "--mat", d / "adir"],
    lambda d: ["report", "--system", "epas", "--no-hinf", "-o", d / "adir"],
    lambda d: ["frf", EPAS_LOG, "-o", d, "--plot"],      # <stem>.frf.png a directory
], ids=["simulate", "simulate-truth", "synth", "synth-mat", "report", "frf-plot"])
def test_a_directory_where_a_file_is_needed(tmp_path, capsys, verb_argv):
    (tmp_path / "adir").mkdir()
    (tmp_path / "x.truth.toml").mkdir()
    (tmp_path / f"{EPAS_LOG.stem}.frf.png").mkdir()
    _refused(capsys, tmp_path, verb_argv(tmp_path), "is a directory, expected a file name")


@pytest.mark.parametrize("verb_argv", [
    lambda d: ["fit", EPAS_LOG, "-o", d / "ro" / "out"],
    lambda d: ["frf", EPAS_LOG, "-o", d / "ro"],
    lambda d: ["simulate", "--system", "ffb", "-o", d / "ro" / "x.mcap"],
    lambda d: ["synth", "--system", "ffb", "-o", d / "ro" / "k.json"],
    lambda d: ["report", "--system", "ffb", "--no-hinf", "-o", d / "ro" / "r.pdf"],
], ids=["fit", "frf", "simulate", "synth", "report"])
def test_a_directory_that_is_not_writable(tmp_path, capsys, monkeypatch, verb_argv):
    ro = tmp_path / "ro"
    ro.mkdir()
    real_access = os.access
    # chmod does not stop root (the CI user here), so the permission check is what is faked
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: Path(p) != ro and real_access(
        p, mode, **kw))
    _refused(capsys, tmp_path, verb_argv(tmp_path), f"the directory {ro} is not writable")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only directory")
def test_a_read_only_directory_for_real(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        code = main(["synth", "--system", "epas", "-o", str(ro / "k.json")])
    finally:
        ro.chmod(0o755)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "not writable" in err and list(ro.iterdir()) == []


@pytest.mark.parametrize("blocker, kind", [("epas", "file"),
                                           ("epas/parameters.toml", "dir"),
                                           ("epas/fit.png", "dir")])
def test_fit_checks_the_system_directory_before_fitting(tmp_path, capsys, blocker, kind):
    out = tmp_path / "out"
    out.mkdir()
    if kind == "file":
        (out / blocker).write_text("x")
    else:
        (out / blocker).mkdir(parents=True)
    err = _refused(capsys, tmp_path, ["fit", EPAS_LOG, "-o", out], str(out / blocker))
    assert "NOT A RESULT" not in err


@pytest.mark.parametrize("exc, line", [
    (PermissionError(13, "Permission denied", ".parameters.toml.k2j3l.tmp"),
     "cannot write in {out}: Permission denied"),
    (OSError(28, "No space left on device", "k.json"), "{out}/k.json: No space left on device"),
    (FileExistsError("-o x: exists\nsecond line"), "-o x: exists"),
])
def test_os_errors_are_one_line_without_temporary_file_names(tmp_path, capsys, monkeypatch,
                                                             exc, line):
    """A verb failing with an OS error: exit 2 and one line on stderr naming the file the
    user asked for, never the atomic writer's temporary file."""
    import sysid.cli.fit

    out = tmp_path / "out"
    if exc.filename:
        exc.filename = str(out / exc.filename)

    def failing(args):
        raise exc

    monkeypatch.setattr(sysid.cli.fit, "run", failing)
    assert main(["fit", str(EPAS_LOG), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == f"sysid fit: error: {line.format(out=out)}\n"


# --- 2. fit writes DIR/<system>/, however many systems -----------------------------------


@pytest.mark.slow
def test_fit_of_one_system_writes_the_system_directory_the_readme_reads(tmp_path, capsys):
    """README: `sysid fit datasets/epas_*.mcap -o fit-out`, then
    `sysid compare --params fit-out/epas/parameters.toml ...`."""
    out = tmp_path / "fit-out"
    assert main(["fit", *map(str, EPAS_LOGS), "-o", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["epas"]
    assert sorted(p.name for p in (out / "epas").iterdir()) == ["fit.png", "parameters.toml"]
    stdout = capsys.readouterr().out
    assert f"wrote {out / 'epas' / 'parameters.toml'}, {out / 'epas' / 'fit.png'}" in stdout
    assert main(["compare", "--params", str(out / "epas" / "parameters.toml"),
                 "--arm-inertia", "0", "--no-hinf"]) == 0
    assert "system: epas" in capsys.readouterr().out


@pytest.mark.slow
def test_fit_per_file_writes_system_and_log_directories(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["fit", str(EPAS_LOG), "-o", str(out), "--per-file"]) == 0
    d = out / "epas" / EPAS_LOG.stem
    assert sorted(p.name for p in d.iterdir()) == ["fit.png", "parameters.toml"]
    assert sorted(p.name for p in out.iterdir()) == ["epas"]
    assert read_parameter_file(d / "parameters.toml").system == "epas"


def test_fit_per_file_refuses_two_logs_of_one_name(tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        d.mkdir()
        (d / EPAS_LOG.name).symlink_to(EPAS_LOG)
    _refused(capsys, tmp_path, ["fit", a / EPAS_LOG.name, b / EPAS_LOG.name, "--per-file",
                                "-o", tmp_path / "o"], "distinct file names")


# --- 3. synth --order range-checked before the synthesis ---------------------------------


@pytest.mark.parametrize("order", ["0", "-1", "14", "99"])
def test_synth_order_out_of_range(tmp_path, capsys, order):
    _refused(capsys, tmp_path, ["synth", "--system", "epas", "--order", order,
                                "-o", tmp_path / "k.json"],
             f"--order: expected 1 <= order <= 13 (the full order of K0 with the tuned "
             f"weights), got {order}")


def test_synth_order_zero_ffb(tmp_path, capsys):
    err = _refused(capsys, tmp_path, ["synth", "--system", "ffb", "--order", "0",
                                      "-o", tmp_path / "k"], "--order")
    assert len(err) < 200
    assert list(tmp_path.iterdir()) == []


# --- 4. sysid --version -------------------------------------------------------------------


def test_version_and_help_subprocess():
    proc = _subprocess("--version")
    assert proc.returncode == 0
    assert proc.stdout == f"sysid {importlib.metadata.version('steering-sysid')}\n"
    proc = _subprocess("--help")
    assert proc.returncode == 0 and proc.stderr == ""
    for verb in ("fit", "batch", "frf", "simulate", "compare", "synth", "report", "map",
                 "validate"):
        assert f"    {verb} " in proc.stdout, proc.stdout


# --- 5. --params given something that is not a parameter file ----------------------------


@pytest.mark.parametrize("verb_argv", [
    lambda d: ["compare", "--params", EPAS_LOG, "--no-hinf"],
    lambda d: ["synth", "--params", EPAS_LOG, "-o", d / "k.json"],
    lambda d: ["report", "--params", EPAS_LOG, "--no-hinf", "-o", d / "r.pdf"],
    lambda d: ["simulate", "--system", "epas", "--params", EPAS_LOG, "-o", d / "x.mcap"],
    lambda d: ["validate", EPAS_LOG, "--params", EPAS_LOG],
], ids=["compare", "synth", "report", "simulate", "validate"])
def test_params_given_a_log(tmp_path, capsys, verb_argv):
    _refused(capsys, tmp_path, verb_argv(tmp_path),
             f"--params {EPAS_LOG}: expected a parameter file (TOML text",
             "found binary data")


def test_compare_params_given_a_log_subprocess():
    proc = _subprocess("compare", "--params", str(EPAS_LOG))
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr == (f"sysid compare: error: --params {EPAS_LOG}: expected a parameter "
                           "file (TOML text, as written by `sysid fit`), found binary data\n")
