"""The package's shape: no import cycle between modules, none between packages beyond the
engine's known one, no engine or study module importing the reports, and no module over
~400 lines but the ones listed with a reason. The graph is read from the source (every
``import``, inside functions too), so nothing is imported to check it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "jaxquad"

#: The packages that may import :mod:`jaxquad.reports`: the runners, the reports themselves,
#: the command line.
MAY_IMPORT_REPORTS = ("jaxquad.runs", "jaxquad.reports", "jaxquad.cli")
MAX_LINES = 400
#: Modules allowed past MAX_LINES, and why.
LONG_MODULES = {
    "jaxquad/sim/batch.py": "simulate_batch's validation, precision, keys, chunks, sharding "
    "and guarded re-run: one entry point",
}


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(name: str) -> str:
    """The module of a dotted import target (``jaxquad.a.b.NAME`` -> ``jaxquad.a.b``)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name


def _imports(module: str, path: Path) -> set[str]:
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {_resolve(a.name) for a in node.names if a.name.startswith("jaxquad")}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            if base.split(".")[0] != "jaxquad":
                continue
            for a in node.names:
                full = f"{base}.{a.name}"
                out.add(full if full in MODULES else _resolve(base))
    return out - {module, ""}


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def _package(module: str) -> str:
    """``jaxquad.X`` of a module (the root modules, ``jaxquad.errors``, are their own)."""
    return ".".join(module.split(".")[:2])


def _cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one node (Tarjan, iterative)."""
    index, low, stack, on, found = {}, {}, [], set(), []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    component = set()
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        component.add(w)
                        if w == v:
                            break
                    if len(component) > 1:
                        found.append(component)
    return found


def test_the_graph_is_read():
    assert "jaxquad.store.folder" in GRAPH["jaxquad.runs.tune"]
    assert "jaxquad.reports.tuning" in GRAPH["jaxquad.runs.tune"]  # an import in a function
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]


def test_no_import_cycle_between_modules():
    assert _cycles(GRAPH) == []


#: The one cycle between packages (none between modules): ``physics/params.py`` assembles the
#: tree from the plug-ins' parameter modules (``environment/*_params.py``,
#: ``sensing/sensor_params.py``), which build on ``physics/param_base.py`` and
#: ``physics/state.py``; the plug-ins own their parameters, the tree is assembled in one place.
PARAMETER_TREE = {"jaxquad.physics", "jaxquad.environment", "jaxquad.sensing"}


def test_no_import_cycle_between_packages_but_the_parameter_trees():
    packages: dict[str, set[str]] = {}
    for module, targets in GRAPH.items():
        own = _package(module)
        packages.setdefault(own, set()).update(_package(t) for t in targets if _package(t) != own)
    for cycle in _cycles(packages):
        assert cycle <= PARAMETER_TREE, sorted(cycle)
    # and within it only through the parameter modules
    for module, targets in GRAPH.items():
        if _package(module) == "jaxquad.physics":
            plugins = {t for t in targets if _package(t) in PARAMETER_TREE - {"jaxquad.physics"}}
            assert all(t.endswith("_params") for t in plugins), (module, plugins)


@pytest.mark.parametrize(
    "module", sorted(m for m in MODULES if not m.startswith(MAY_IMPORT_REPORTS))
)
def test_no_engine_or_study_module_imports_the_reports(module):
    assert not {t for t in GRAPH[module] if t.startswith("jaxquad.reports")}


def test_the_reports_import_no_runner():
    for module, targets in GRAPH.items():
        if module.startswith("jaxquad.reports"):
            assert not {t for t in targets if t.startswith("jaxquad.runs")}, module


def test_no_module_is_longer_than_400_lines_but_the_listed_ones():
    lines = {
        str(p.relative_to(ROOT.parent)): len(p.read_text().splitlines()) for p in ROOT.rglob("*.py")
    }
    long = {name: n for name, n in lines.items() if n > MAX_LINES}
    assert set(long) <= set(LONG_MODULES), long


MAX_FUNCTION_LINES = 60
#: Functions allowed past MAX_FUNCTION_LINES (a few lines), and why.
LONG_FUNCTIONS = {
    ("jaxquad/reports/sweep.py", "_run_lines"): "'What was run': one bullet per kind of axis, "
    "in the order the summary prints them",
    ("jaxquad/spec/sweep.py", "parse_spec"): "one call per section, in the order their errors "
    "are reported",
    ("jaxquad/reports/realism.py", "_readme"): "the realism README: one document, in order",
}


def test_no_function_is_longer_than_60_lines_but_the_listed_ones():
    import ast

    long = {}
    for path in ROOT.rglob("*.py"):
        name = str(path.relative_to(ROOT.parent))
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long[(name, node.name)] = n
    assert set(long) <= set(LONG_FUNCTIONS), long
    assert max(long.values(), default=0) <= MAX_FUNCTION_LINES + 10, long
