"""The package's layout holds: stages import only the stages below them, no import cycles, nothing
below the CLI imports the CLI or the FMU, and no module reaches into another module's private names.

These checks read the source with `ast` (no import is executed), so they fail on the line that breaks
the layering, whatever the test run imports. The allowed dependencies are the README's design section
in executable form: adding an arrow here is a design change and belongs in the README too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PKG = "granucond_fmu"

# stage -> the stages it may import (besides itself). Lowest stages first.
ALLOWED = {
    "errors": set(),
    "geometry": {"errors"},
    "solvers": {"errors"},
    "scene": {"errors", "geometry"},
    "materials": {"errors", "scene"},
    "network": {"errors", "geometry", "scene", "materials"},
    "electrics": {"errors", "scene", "network", "solvers"},
    "thermal": {"errors", "geometry", "scene", "materials", "network"},
    "dem": {"errors", "geometry", "scene", "materials", "network", "thermal"},
    "io": {"errors", "scene"},
    "simulation": {"errors", "geometry", "scene", "materials", "network", "solvers", "electrics",
                   "thermal", "dem", "io"},
    "spice": {"errors", "scene", "network", "electrics", "simulation"},
    "gallery": {"errors", "geometry", "scene"},
    "bench": {"errors", "geometry", "scene", "materials", "network", "solvers", "electrics",
              "thermal", "dem", "gallery"},
    "cli": {"errors", "geometry", "scene", "materials", "network", "solvers", "electrics", "thermal",
            "dem", "io", "simulation", "spice", "gallery", "bench"},
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted((ROOT / PKG).rglob("*.py"))}
TREES = {m: ast.parse(p.read_text(encoding="utf-8"), filename=str(p)) for m, p in MODULES.items()}


def _stage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "(package)"


def _imports(module: str):
    """(imported granucond_fmu module, line) of every import in `module`, at any depth (a lazy import
    inside a function is still a dependency)."""
    for node in ast.walk(TREES[module]):
        if isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{MODULES[module]}:{node.lineno}: relative import; use " \
                                    "the absolute granucond_fmu.<stage>... path"
            if node.module and (node.module == PKG or node.module.startswith(PKG + ".")):
                yield node.module, node.lineno
                for a in node.names:
                    if f"{node.module}.{a.name}" in MODULES:
                        yield f"{node.module}.{a.name}", node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith(PKG + ".") or a.name == PKG:
                    yield a.name, node.lineno


def _graph():
    return {m: {(t, line) for t, line in _imports(m) if t in MODULES and t != m} for m in MODULES}


def test_every_stage_is_known_and_documented():
    """Each subpackage is a stage of ALLOWED and opens with a docstring saying what it holds."""
    for m, tree in TREES.items():
        stage = _stage(m)
        if stage == "(package)":
            continue
        assert stage in ALLOWED, f"{MODULES[m]}: stage {stage!r} is not in the layout table"
        if MODULES[m].name == "__init__.py" or m.count(".") == 1:
            doc = ast.get_docstring(tree)
            assert doc and len(doc) > 60, f"{MODULES[m]} needs a docstring saying what it holds"


def test_stages_import_only_the_stages_below_them():
    bad = []
    for m, targets in _graph().items():
        s = _stage(m)
        for t, line in targets:
            ts = _stage(t)
            if ts not in (s, "(package)") and ts not in ALLOWED.get(s, set()):
                bad.append(f"{MODULES[m].relative_to(ROOT)}:{line}: {s} imports {ts} ({t})")
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_no_import_cycles_between_modules():
    """Tarjan's strongly connected components of the module graph: every component is one module."""
    graph = {m: sorted({t for t, _ in ts}) for m, ts in _graph().items()}
    # a package imports its own submodules to re-export them; that is not a cycle of dependencies
    graph = {m: [t for t in ts if not t.startswith(m + ".")] for m, ts in graph.items()}
    index, low, stack, on, cycles, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_nothing_below_the_cli_imports_the_cli_or_the_fmu():
    bad = []
    for m, targets in _graph().items():
        if m == f"{PKG}.cli":
            continue
        bad += [f"{MODULES[m]}:{line}" for t, line in targets if t == f"{PKG}.cli"]
        for node in ast.walk(TREES[m]):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [node.module] if isinstance(node, ast.ImportFrom) else \
                    [a.name for a in node.names]
                bad += [f"{MODULES[m]}:{node.lineno}: {n}" for n in names
                        if n and (n.startswith("fmu_src") or n.startswith("granucond_bed_slave"))]
    assert not bad, "the library imports its shells: " + ", ".join(bad)


def _private_names_defined(tree) -> set[str]:
    """Underscore names a module defines: functions, classes, attributes it assigns on any object."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            out.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
    return {n for n in out if n.startswith("_")}


# third-party private attributes used on purpose, each with its reason
THIRD_PARTY_PRIVATE = {
    "_ngspice_shared": "PySpice's handle of libngspice: the runner calls ngSpice_Command on it "
                       "directly to keep ngspice's own error messages",
    "_stdout": "PySpice's NgSpiceShared collects ngspice's stdout lines there; the runner reads "
               "them for the notes ngspice prints on stdout",
}


@pytest.mark.parametrize("where", [PKG, "fmu_src"])
def test_no_module_uses_another_modules_private_names(where):
    """`from x import _name` of a GranuCond module, or `obj._name` on anything but self/cls where the
    module itself never defines `_name`, is a reach-in across modules."""
    files = sorted((ROOT / where).rglob("*.py"))
    bad = []
    for path in files:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        own = _private_names_defined(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith(PKG):
                bad += [f"{path.relative_to(ROOT)}:{node.lineno}: from {node.module} import "
                        f"{a.name}" for a in node.names if a.name.startswith("_")]
            elif (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                  and not node.attr.startswith("__")):
                v = node.value
                if isinstance(v, ast.Name) and v.id in ("self", "cls"):
                    continue
                if node.attr in own or node.attr in THIRD_PARTY_PRIVATE:
                    continue
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)}")
    assert not bad, "private names used across modules:\n" + "\n".join(bad)


def test_every_granucond_import_in_the_repository_resolves():
    """Each `from granucond_fmu.x import name` anywhere in the repository (lazy imports inside
    functions, validation, examples, benchmarks and the FMU sources included) names a module and an
    attribute that exist: a moved module breaks here, not in a rarely run code path."""
    import importlib
    import importlib.util

    bad = []
    for where in (PKG, "fmu_src", "validation", "tests", "examples", "benchmarks"):
        for path in sorted((ROOT / where).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and (
                        node.module == PKG or node.module.startswith(PKG + ".")):
                    mods = [(node.module, [a.name for a in node.names])]
                elif isinstance(node, ast.Import):
                    mods = [(a.name, []) for a in node.names if a.name.startswith(PKG)]
                else:
                    continue
                for mod, names in mods:
                    where_ = f"{path.relative_to(ROOT)}:{node.lineno}"
                    try:
                        m = importlib.import_module(mod)
                    except ImportError as e:
                        bad.append(f"{where_}: {mod}: {e}")
                        continue
                    for n in names:
                        if n != "*" and not hasattr(m, n) and \
                                importlib.util.find_spec(f"{mod}.{n}") is None:
                            bad.append(f"{where_}: {mod} has no {n}")
    assert not bad, "imports that do not resolve:\n" + "\n".join(bad)
