"""What the README promises about installing and opening the notebooks holds."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _extra(extras: dict, name: str) -> set[str]:
    """Requirement names of an extra, self-references (steering-sysid[a,b]) expanded."""
    out: set[str] = set()
    for req in extras[name]:
        m = re.match(r"steering-sysid\[(.*)\]", req)
        if m:
            for sub in m.group(1).split(","):
                out |= _extra(extras, sub.strip())
        else:
            out.add(re.split(r"[<>=!~ \[]", req, maxsplit=1)[0].lower())
    return out


def test_all_extra_installs_jupyter_and_readme_says_how_to_open():
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    everything = _extra(extras, "all")
    assert {"jupyterlab", "ipykernel", "asammdf", "pyarrow"} <= everything
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert 'python -m pip install -e ".[all]"' in readme
    assert "jupyter lab notebooks/" in readme


def test_docs_referenced_from_readme_exist():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for doc in set(re.findall(r"`(docs/[\w./-]+\.md)`", readme)):
        assert (ROOT / doc).is_file(), doc
    assert "docs/signal-maps.md" in readme


def test_robustness_guide_example_runs(tmp_path, monkeypatch):
    """The Python block of docs/robustness.md, on a parameter file with [stderr]."""
    from sysid.io.paramfile import ParameterFile, write_parameter_file
    from sysid.system.presets import EPAS

    text = (ROOT / "docs" / "robustness.md").read_text(encoding="utf-8")
    (block,) = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    (tmp_path / "fit-out" / "epas").mkdir(parents=True)
    se = {n: 0.01 * getattr(EPAS, n) for n in ("b_s", "J_s", "c_tb", "k_tb", "b_p", "J_p")}
    write_parameter_file(tmp_path / "fit-out" / "epas" / "parameters.toml",
                         ParameterFile("epas", EPAS, stderr=se))
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block, "docs/robustness.md", "exec"), scope)  # noqa: S102 - the doc's code
    res = scope["res"]
    assert len(res.table) == 500 * 2 * 2
    assert set(res.summary["controller"]) == {"classical", "torque_pi"}
