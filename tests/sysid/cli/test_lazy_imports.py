"""What starts light: ``import sysid`` and the command line's parser import neither numpy
nor pandas, the choices the verbs spell agree with the library's constants, the public
``sysid.presets`` module, and the exit statuses of an interrupted run."""

from __future__ import annotations

import argparse
import inspect
import json
import subprocess
import sys
import textwrap

import pytest

import sysid.cli

#: Modules that building the parser, ``--help`` and a usage error must not import.
HEAVY = ("numpy", "pandas", "scipy", "matplotlib", "sysid.io")


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    """The parser of each verb, by name, in the order ``sysid --help`` lists them."""
    parser = sysid.cli.build_parser()
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _python(code: str) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter (the modules this one imported do not count)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=120, check=False)


def test_import_sysid_loads_neither_numpy_nor_pandas():
    done = _python("""
        import sys, sysid
        print(sorted(m for m in ("numpy", "pandas", "sysid.io") if m in sys.modules))
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_parser_help_and_usage_errors_import_no_heavy_module():
    """One fresh interpreter runs each step in turn and reports the heavy modules loaded
    after it (a step that imports one shows at that step)."""
    verbs = list(_subparsers())
    assert len(verbs) == 10
    steps = [["--help"], *([v, "--help"] for v in verbs), ["fit"],
             ["simulate", "--system", "nope", "-o", "x.mcap"], ["frf", "--method", "nope", "x"]]
    done = _python(f"""
        import contextlib, io, json, sys
        import sysid.cli
        heavy = {HEAVY!r}
        loaded = lambda: sorted(m for m in heavy if m in sys.modules)
        sysid.cli.build_parser()
        seen = {{"build_parser": [loaded(), None]}}
        for argv in {steps!r}:
            out, err = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    code = sysid.cli.main(argv)
                except SystemExit as exc:
                    code = exc.code
            seen[" ".join(argv)] = [loaded(), code]
        sys.stdout.write(json.dumps(seen))
    """)
    assert done.returncode == 0, done.stderr
    seen = json.loads(done.stdout)
    assert seen == {
        "build_parser": [[], None], "--help": [[], 0],
        **{f"{v} --help": [[], 0] for v in verbs},
        "fit": [[], 2], "simulate --system nope -o x.mcap": [[], 2],
        "frf --method nope x": [[], 2],
    }


def _options(flag: str) -> dict[str, argparse.Action]:
    """The action of option ``flag`` in each verb that has it."""
    return {verb: action for verb, p in _subparsers().items()
            for action in p._actions if flag in action.option_strings}


def test_every_system_option_offers_the_presets_systems():
    from sysid.system.presets import SYSTEMS

    actions = _options("--system")
    assert set(actions) == {"fit", "batch", "frf", "simulate", "compare", "synth", "report",
                            "validate", "export"}
    assert {verb: tuple(a.choices) for verb, a in actions.items()} == {
        verb: SYSTEMS for verb in actions}


def test_frf_choices_are_the_estimation_constants():
    import sysid.cli.frf as cli_frf
    from sysid import estimation

    assert cli_frf.METHODS == estimation.METHODS
    assert cli_frf.PLANT_OUTPUTS == estimation.PLANT_OUTPUTS
    assert tuple(_options("--method")["frf"].choices) == estimation.METHODS
    assert cli_frf.ESTIMATORS == estimation.ESTIMATORS
    assert tuple(_options("--estimator")["frf"].choices) == estimation.ESTIMATORS


def test_simulate_choices_are_the_writer_and_sweep_constants():
    from sysid.io.mcap_writer import COMPRESSIONS, LAYOUTS
    from sysid.simulation.sweep import SWEEP_KINDS

    assert tuple(_options("--layout")["simulate"].choices) == LAYOUTS
    assert tuple(_options("--compression")["simulate"].choices) == tuple(COMPRESSIONS)
    assert tuple(_options("--sweep")["simulate"].choices) == SWEEP_KINDS


# --- sysid.presets: a module of its own, holding the objects of sysid.system.presets -----

def test_presets_is_a_real_module_with_the_same_objects():
    import sysid.presets
    import sysid.system.presets as home
    from sysid.presets import EPAS

    assert EPAS is home.EPAS
    assert sysid.presets.EPAS is home.EPAS
    assert sysid.presets is not home and sysid.presets.__name__ == "sysid.presets"
    public = {n for n, v in vars(home).items() if not n.startswith("_") and (
        n.isupper() or inspect.isfunction(v) and v.__module__ == home.__name__)}
    assert set(sysid.presets.__all__) == public
    assert all(getattr(sysid.presets, n) is getattr(home, n) for n in public)


def test_presets_is_a_lazy_attribute_of_sysid():
    done = _python("""
        import sys, sysid
        before = "sysid.presets" in sys.modules
        print(before, sysid.presets is sys.modules["sysid.presets"], sysid.presets.__name__)
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["False", "True", "sysid.presets"]


# --- exit statuses of an interrupted run --------------------------------------------------

def test_ctrl_c_exits_130_with_one_line(monkeypatch, capsys, tmp_path):
    import sysid.cli.simulate

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(sysid.cli.simulate, "run", interrupted)
    code = sysid.cli.main(["simulate", "--system", "epas", "-o", str(tmp_path / "x.mcap")])
    assert code == 130
    assert capsys.readouterr().err == "sysid simulate: interrupted\n"


@pytest.mark.parametrize(("signal_exc", "code", "line"),
                         [(KeyboardInterrupt, 130, "sysid simulate: interrupted\n"),
                          (sysid.cli.Terminated, 143, "sysid simulate: terminated (SIGTERM)\n")])
def test_a_signal_inside_an_extensions_import_exits_as_the_signal(monkeypatch, capsys,
                                                                  tmp_path, signal_exc,
                                                                  code, line):
    """A signal while an extension module initializes surfaces as that import's
    ImportError, the signal's exception its cause (matplotlib's _backend_agg under
    SIGTERM: exit 1 and a traceback): the command exits as the signal's, with one line;
    an ImportError of its own still propagates."""
    import sysid.cli.simulate

    def importing(args):
        try:
            raise signal_exc()
        except BaseException as exc:
            raise ImportError("initialization failed") from exc

    monkeypatch.setattr(sysid.cli.simulate, "run", importing)
    out = str(tmp_path / "x.mcap")
    assert sysid.cli.main(["simulate", "--system", "epas", "-o", out]) == code
    assert capsys.readouterr().err == line

    def missing(args):
        raise ImportError("No module named 'nothing'")

    monkeypatch.setattr(sysid.cli.simulate, "run", missing)
    with pytest.raises(ImportError, match="nothing"):
        sysid.cli.main(["simulate", "--system", "epas", "-o", out])


def test_sigterm_exits_143_with_one_line_and_restores_the_handler():
    """A verb that receives SIGTERM: exit 143 (128 + 15), one line on stderr, and the
    handler in place before main() is back afterwards (in a fresh interpreter: a signal
    handler is process state)."""
    done = _python("""
        import os, signal, sys, time
        import sysid.cli, sysid.cli.simulate

        def terminated(args):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(30)  # the handler raises before this ends
            return 0

        sysid.cli.simulate.run = terminated
        before = signal.getsignal(signal.SIGTERM)
        code = sysid.cli.main(["simulate", "--system", "epas", "-o", "x.mcap"])
        print(code, signal.getsignal(signal.SIGTERM) is before)
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["143", "True"]
    assert done.stderr == "sysid simulate: terminated (SIGTERM)\n"


def test_the_fit_path_imports_neither_scipy_signal_nor_scipy_stats():
    """Together ≈ 0.7 s of every ``sysid fit`` (measured): the estimators, the fit and its
    figure get by without them (a Hann window, chi2.sf and norm.ppf from scipy.special)."""
    done = _python("""
        import sys
        import sysid.cli.fit, sysid.identification.prepare, sysid.identification.pipeline
        import sysid.plots.fit, sysid.io.paramfile
        print(sorted(m for m in ("scipy.signal", "scipy.stats") if m in sys.modules))
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_preparing_a_log_does_not_import_the_fitter():
    """``sysid fit``'s workers prepare the logs while the fit stage (the fitter, with
    scipy.optimize) is imported beside them; the package's names still resolve."""
    done = _python("""
        import sys
        import sysid.identification.prepare
        print(sorted(m for m in ("scipy.optimize", "sysid.identification.fitter")
                     if m in sys.modules))
        from sysid.identification import FitResult, fit
        print(fit.__module__, FitResult.__module__)
    """)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:2] == [
        "[]", "sysid.identification.fitter sysid.identification.result"]


def test_the_command_ends_with_its_exit_handlers_run_and_its_output_flushed(tmp_path):
    """``console`` ends the process without the interpreter's teardown, but only after the
    exit handlers ran and the streams were flushed; the status is the verb's."""
    done = _python(f"""
        import atexit, sys
        from sysid.cli import console
        atexit.register(lambda: print("exit handler ran"))
        print("written before the end", end="")  # no newline: still in the buffer
        console(["fit", {str(tmp_path / "missing.mcap")!r}])
    """)
    assert done.returncode == 2
    assert done.stdout == "written before the endexit handler ran\n"
    assert "log not found" in done.stderr
