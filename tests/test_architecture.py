"""The import rules of docs/architecture.md, checked on the source tree.

Every ``import`` and ``from ... import`` of the project's own modules is read with
:mod:`ast`, including those inside functions (a function-level import is still a
dependency), so a cycle cannot hide behind a lazy import.
"""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sysid", "frf")


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


MODULES = _modules()


def _imports(module: str) -> list[tuple[str, str | None, int]]:
    """(imported module, imported name or None, line) for every project import of ``module``."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([node.module] if node.module else [])])
            found += [(base, a.name, node.lineno) for a in node.names]
    return [f for f in found if f[0].split(".")[0] in PACKAGES]


def _targets(module: str) -> set[str]:
    """The project modules ``module`` depends on (a ``from pkg import sub`` counts as sub)."""
    out = set()
    for base, name, _ in _imports(module):
        target = f"{base}.{name}" if name and f"{base}.{name}" in MODULES else base
        if target in MODULES and target != module:
            out.add(target)
    return out


GRAPH = {m: _targets(m) for m in MODULES}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles_counting_function_level_imports():
    assert _cycles(GRAPH) == []


def _violations(rule) -> list[str]:
    return [f"{m} imports {t}" for m, targets in GRAPH.items() for t in sorted(targets)
            if rule(m, t)]


def test_frf_never_imports_sysid():
    assert _violations(lambda m, t: m.startswith("frf") and t.startswith("sysid")) == []


def test_only_the_cli_imports_the_cli():
    assert _violations(lambda m, t: not m.startswith("sysid.cli")
                       and t.startswith("sysid.cli")) == []


def _reachable(module: str) -> set[str]:
    seen: set[str] = set()
    todo = [module]
    while todo:
        for target in GRAPH[todo.pop()] - seen:
            seen.add(target)
            todo.append(target)
    return seen


def test_io_never_imports_controllers_even_through_another_module():
    bad = {m: sorted(t for t in _reachable(m) if t.startswith("sysid.controllers"))
           for m in GRAPH if m.startswith("sysid.io")}
    assert {m: t for m, t in bad.items() if t} == {}


def test_the_physical_system_imports_nothing_above_it():
    allowed = ("sysid.system", "sysid.errors", "sysid.frozen")
    assert _violations(lambda m, t: m.startswith("sysid.system")
                       and not t.startswith(allowed)) == []


def test_only_report_cli_and_plots_import_plots():
    allowed = ("sysid.plots", "sysid.cli", "sysid.report")
    assert _violations(lambda m, t: t.startswith("sysid.plots") and not m.startswith(allowed)) == []


def test_matplotlib_only_under_plots():
    bad = []
    for module, path in MODULES.items():
        if module.startswith("sysid.plots"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            bad += [f"{module}:{node.lineno}" for n in names if n.split(".")[0] == "matplotlib"]
    assert bad == []


def test_no_private_name_imported_from_another_module():
    bad = [f"{m}:{line} imports {name} from {base}"
           for m in MODULES for base, name, line in _imports(m)
           if name and name.startswith("_") and not name.startswith("__")
           and f"{base}.{name}" not in MODULES]
    assert bad == []


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _private_uses(source: str, modules=MODULES) -> list[tuple[int, str]]:
    """(line, what) for every private name of a project module that ``source`` reaches for.

    Counted: ``from sysid.x import _y`` and ``import``/``from`` of a private module
    (``sysid.cli._common``); an attribute ``m._y`` (or ``getattr(m, "_y")``,
    ``monkeypatch.setattr(m, "_y", ...)``) where ``m`` is bound to a module of ``modules``
    (``import sysid.x as m``, ``from sysid import x``, or the dotted ``sysid.x._y``). A test's
    own helpers and the names of anything but sysid and frf are not counted.
    """
    tree = ast.parse(source)
    bound: dict[str, str] = {}        # local name -> project module it is bound to
    found: list[tuple[int, str]] = []

    def own(module: str) -> bool:
        return module.split(".")[0] in PACKAGES

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if not own(a.name):
                    continue
                if any(_private(part) for part in a.name.split(".")):
                    found.append((node.lineno, f"import {a.name}"))
                if a.asname:
                    bound[a.asname] = a.name
                else:
                    bound[a.name.split(".")[0]] = a.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and not node.level and own(node.module or ""):
            for a in node.names:
                if any(_private(part) for part in [*node.module.split("."), a.name]):
                    found.append((node.lineno, f"from {node.module} import {a.name}"))
                if f"{node.module}.{a.name}" in modules:
                    bound[a.asname or a.name] = f"{node.module}.{a.name}"

    def module_of(expr: ast.AST) -> str | None:
        if isinstance(expr, ast.Name):
            return bound.get(expr.id)
        if isinstance(expr, ast.Attribute):
            base = module_of(expr.value)
            if base is not None and f"{base}.{expr.attr}" in modules:
                return f"{base}.{expr.attr}"
        return None

    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            base = module_of(node.value)
            if base is not None:
                found.append((node.lineno, f"{base}.{node.attr}"))
        elif (isinstance(node, ast.Call) and len(node.args) >= 2
              and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str)
              and _private(node.args[1].value)
              and (isinstance(node.func, ast.Name) and node.func.id in ("getattr", "setattr")
                   or isinstance(node.func, ast.Attribute) and node.func.attr == "setattr")):
            base = module_of(node.args[0])
            if base is not None:
                found.append((node.lineno, f"{base}.{node.args[1].value}"))
    return sorted(set(found))


def test_the_private_name_finder_finds_each_form():
    source = "\n".join([
        "import sysid.system.loops as L",
        "from sysid.system import model",
        "from sysid.controllers.weights import _TARGETS, fit_target",
        "from sysid.cli import _common",
        "import frf",
        "from tests.helpers import _local",
        "def _mine(): return 1",
        "x = L._plant_outputs, model.STATES, frf.estimate._welch, getattr(model, '_c')",
        "monkeypatch.setattr(model, '_d', 1); _mine(); L.__name__; fit_target._cache",
    ])
    modules = {"sysid.system.loops", "sysid.system.model", "sysid.controllers.weights",
               "sysid.cli._common", "frf", "frf.estimate"}
    assert _private_uses(source, modules) == [
        (3, "from sysid.controllers.weights import _TARGETS"),
        (4, "from sysid.cli import _common"),
        (8, "frf.estimate._welch"), (8, "sysid.system.loops._plant_outputs"),
        (8, "sysid.system.model._c"),
        (9, "sysid.system.model._d"),
    ]


def test_tests_import_no_private_name_of_the_packages():
    """Tests go through the public API: no ``_name`` of sysid or frf, imported or reached
    as a module attribute (the tests' own helpers may be private)."""
    bad = [f"{path.relative_to(ROOT)}:{line}: {what}"
           for path in sorted((ROOT / "tests").rglob("*.py"))
           for line, what in _private_uses(path.read_text(encoding="utf-8"))]
    assert bad == []


def test_no_exported_name_is_also_a_submodule():
    bad = []
    for pkg_name in [m for m, p in MODULES.items() if p.name == "__init__.py"]:
        pkg = importlib.import_module(pkg_name)
        subs = {m.name for m in pkgutil.iter_modules(pkg.__path__)}
        exported = set(getattr(pkg, "__all__", ())) | set(getattr(pkg, "_LAZY", {}))
        for name in sorted(exported & subs):
            if getattr(pkg, name) is not importlib.import_module(f"{pkg_name}.{name}"):
                bad.append(f"{pkg_name}.{name}")
    assert bad == []


@pytest.mark.parametrize("package", PACKAGES)
def test_every_module_imports(package):
    pkg = importlib.import_module(package)
    for info in pkgutil.walk_packages(pkg.__path__, f"{package}."):
        if not info.name.endswith("__main__"):
            importlib.import_module(info.name)


#: The longest function body of the packages, in lines, docstring excluded.
MAX_BODY_LINES = 80


def _body_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """Lines from a function's first statement after its docstring to its last."""
    body = fn.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str):
        body = body[1:]
    return body[-1].end_lineno - body[0].lineno + 1 if body else 0


def test_the_body_counter_counts_lines_without_the_docstring():
    tree = ast.parse('def f():\n    """Doc\n    string."""\n    a = 1\n\n    return (a +\n'
                     '            1)\n\ndef g():\n    """Only a docstring."""\n')
    f, g = tree.body
    assert (_body_lines(f), _body_lines(g)) == (4, 0)


def test_no_function_body_is_longer_than_80_lines():
    long = []
    for module, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = _body_lines(node)
                if n > MAX_BODY_LINES:
                    long.append(f"{module}:{node.lineno} {node.name}: {n} lines")
    assert long == []
