"""The package's layout holds: stages import only the stages below them, no import cycles, nothing
below the CLI imports the CLI or the FMU, no module reaches into another module's private names
(the tests included), no module is imported by name at run time (`__import__`, importlib), no
function is longer than 120 lines nor the Simulation class than 500, and the tests are laid out
like the package (tests/<stage>/test_<module>.py).

These checks read the source with `ast` (no import is executed), so they fail on the line that breaks
the layering, whatever the test run imports. The allowed dependencies are the README's design section
in executable form: adding an arrow here is a design change and belongs in the README too. Each rule
is a function of a source tree (or of a list of paths), also run here on planted breakage, so that
a rule that silently passes everything fails; the known offenders each rule still tolerates are in
named lists, each with who removes them.
"""

from __future__ import annotations

import ast
import re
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


# modules of the package itself, not stages: what its __init__ needs before any stage is imported
# (numba's cache folder, set before a kernel is decorated)
PACKAGE_MODULES = {"numba_cache"}


def _stage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] not in PACKAGE_MODULES else "(package)"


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
    "_send_char": "PySpice's callback of ngspice's output lines, which the runner overrides to keep "
                  "'Note:' lines out of the errors; tests/spice/test_ngspice.py calls PySpice's and "
                  "ours on one line to show the difference",
    "_self_c": "PySpice's C handle of its NgSpiceShared, the argument its callbacks take (the same "
               "test calls the callbacks)",
    "_actions": "argparse's list of a parser's arguments (it has no public accessor): "
                "tests/test_cli.py walks every option for its help text",
    "_SubParsersAction": "argparse's class of a group of sub-commands (the same walk)",
    "_error_in_stderr": "PySpice's flag that a line of ngspice's stderr was an error: what the "
                        "overridden callback must leave unset for a Note (the same test)",
}




def private_reaches(tree) -> list[tuple[int, str]]:
    """(line, use) of every reach into another module's private names in `tree`: `from x import
    _name` of a GranuCond module (or of the tests' own modules), or `obj._name` on anything but
    self/cls where the module itself never defines `_name` (THIRD_PARTY_PRIVATE excepted)."""
    own = _private_names_defined(tree)
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and (
                node.module.startswith(PKG) or node.module.split(".")[0] == "tests"):
            out += [(node.lineno, f"from {node.module} import {a.name}") for a in node.names
                    if a.name.startswith("_") and not a.name.endswith("__")]  # __version__
        elif (isinstance(node, ast.Attribute) and node.attr.startswith("_")
              and not node.attr.startswith("__")):
            v = node.value
            if isinstance(v, ast.Name) and v.id in ("self", "cls"):
                continue
            if node.attr in own or node.attr in THIRD_PARTY_PRIVATE:
                continue
            out.append((node.lineno, ast.unparse(node)))
    return out


@pytest.mark.parametrize("where", [PKG, "fmu_src", "tests"])
def test_no_module_uses_another_modules_private_names(where):
    """The package, the FMU sources and the tests use only public names of other modules (the
    tests test through the public API)."""
    bad = []
    for path in sorted((ROOT / where).rglob("*.py")):
        rel = path.relative_to(ROOT).as_posix()
        bad += [f"{rel}:{line}: {use}" for line, use in
                private_reaches(ast.parse(path.read_text(encoding="utf-8")))]
    assert not bad, "private names used across modules:\n" + "\n".join(bad)


def test_the_private_name_rule_fails_on_a_planted_reach():
    planted = ast.parse("from granucond_fmu.io.state_file import _canonical\n"
                        "from tests.support import _helper\n"
                        "def f(sim):\n"
                        "    self._ok = sim._x_solved\n"
                        "    return self._ok, sim._ok, dem.__class__\n")
    assert private_reaches(planted) == [
        (1, "from granucond_fmu.io.state_file import _canonical"),
        (2, "from tests.support import _helper"), (4, "sim._x_solved")]


# --- no module imported by name at run time --------------------------------------------------
# the import machinery's ways of importing a module by a name or a path; importlib.util.find_spec
# (is a package installed?), importlib.resources and importlib.metadata stay allowed
RUNTIME_IMPORTERS = {"__import__", "import_module", "spec_from_file_location", "spec_from_loader",
                     "module_from_spec", "exec_module", "load_module"}
# (module path, name) -> why it may
RUNTIME_IMPORT_EXEMPTIONS: dict[tuple[str, str], str] = {}


def runtime_imports(tree) -> list[tuple[int, str]]:
    """(line, name) of every use of the import machinery in `tree` (RUNTIME_IMPORTERS): a call
    of `__import__`, importlib's import_module, spec_from_file_location / module_from_spec /
    exec_module, as an attribute or imported by name. Such an import hides a dependency (and a
    cycle) from the layering checks, which read only import statements."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id in RUNTIME_IMPORTERS:
            out.append((node.lineno, node.id))
        elif isinstance(node, ast.Attribute) and node.attr in RUNTIME_IMPORTERS:
            out.append((node.lineno, node.attr))
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("importlib"):
            out += [(node.lineno, a.name) for a in node.names if a.name in RUNTIME_IMPORTERS]
    return sorted(set(out))


def test_no_module_is_imported_by_name_at_run_time():
    bad, used = [], set()
    for m, tree in TREES.items():
        rel = MODULES[m].relative_to(ROOT).as_posix()
        for line, name in runtime_imports(tree):
            if (rel, name) in RUNTIME_IMPORT_EXEMPTIONS:
                used.add((rel, name))
            else:
                bad.append(f"{rel}:{line}: {name}")
    assert not bad, "modules imported by name (import them with an import statement):\n" + \
        "\n".join(bad)
    assert used == set(RUNTIME_IMPORT_EXEMPTIONS), \
        f"exemptions no longer needed: {sorted(set(RUNTIME_IMPORT_EXEMPTIONS) - used)}"


def test_the_runtime_import_rule_fails_on_planted_imports_and_spares_the_probes():
    planted = ast.parse(
        "import importlib\nimport importlib.util\nfrom importlib import import_module\n"
        "from importlib.resources import files\nfrom importlib.metadata import version\n"
        "m = __import__('granucond_fmu.bench.dem_lammps', fromlist=['main'])\n"
        "n = importlib.import_module('granucond_fmu.cli')\n"
        "spec = importlib.util.spec_from_file_location('b', 'fmu_src/build.py')\n"
        "spec.loader.exec_module(importlib.util.module_from_spec(spec))\n"
        "ok = importlib.util.find_spec('petsc4py') is not None\n")
    assert runtime_imports(planted) == [
        (3, "import_module"), (6, "__import__"), (7, "import_module"),
        (8, "spec_from_file_location"), (9, "exec_module"), (9, "module_from_spec")]


# --- short functions, a Simulation of at most 500 lines -------------------------------------
FUNCTION_MAX_LINES = 120
CLASS_MAX_LINES = {("granucond_fmu/simulation/simulation.py", "Simulation"): 500}


def definition_lengths(tree) -> dict[str, tuple[str, int]]:
    """{qualified name: (kind "function" or "class", lines from its `def`/`class` line to its
    last line)} of every function and class in `tree`, methods and nested ones included."""
    out = {}

    def visit(node, prefix):
        for ch in ast.iter_child_nodes(node):
            if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = prefix + ch.name
                kind = "class" if isinstance(ch, ast.ClassDef) else "function"
                out[name] = (kind, ch.end_lineno - ch.lineno + 1)
                visit(ch, name + ".")
            else:
                visit(ch, prefix)

    visit(tree, "")
    return out


def too_long(rel: str, tree) -> list[str]:
    """The functions of `tree` (module path rel) longer than FUNCTION_MAX_LINES, and the classes
    longer than CLASS_MAX_LINES gives them."""
    bad = []
    for name, (kind, n) in definition_lengths(tree).items():
        if kind == "function":
            limit = FUNCTION_MAX_LINES
        elif (rel, name) in CLASS_MAX_LINES:
            limit = CLASS_MAX_LINES[(rel, name)]
        else:
            continue
        if n > limit:
            bad.append(f"{rel}: {kind} {name} has {n} lines (at most {limit})")
    return bad


def test_no_function_is_longer_than_120_lines_nor_the_simulation_class_than_500():
    bad = []
    for m, tree in TREES.items():
        bad += too_long(MODULES[m].relative_to(ROOT).as_posix(), tree)
    assert not bad, "too long (split it by what its parts compute):\n" + "\n".join(bad)
    assert any(m.endswith(".simulation.simulation") for m in TREES)  # the class is where it is


def test_the_length_rule_fails_on_a_planted_long_function_and_class():
    body = "\n".join(f"    a{k} = {k}" for k in range(120))
    long_fn = ast.parse(f"def f():\n{body}\n")  # 121 lines with its def line
    assert definition_lengths(long_fn) == {"f": ("function", 121)}
    assert too_long("granucond_fmu/x.py", long_fn) == [
        "granucond_fmu/x.py: function f has 121 lines (at most 120)"]
    short = "\n".join(f"    a{k} = {k}" for k in range(119))
    assert too_long("granucond_fmu/x.py", ast.parse(f"def f():\n{short}\n")) == []  # 120: allowed
    methods = "\n".join(f"    def m{k}(self):\n        return {k}\n" for k in range(200))
    big = ast.parse(f"class Simulation:\n{methods}")
    rel = "granucond_fmu/simulation/simulation.py"
    n = definition_lengths(big)["Simulation"][1]
    assert n > 500 and too_long("granucond_fmu/other.py", big) == []  # the rule names one class
    assert too_long(rel, big) == [f"{rel}: class Simulation has {n} lines (at most 500)"]


# --- tests laid out like the package ---------------------------------------------------------
# test folders that are not stages: the CLI's, the runs' and the examples' behaviour, the FMU
TEST_FOLDERS_BEYOND_STAGES = {"behaviour", "fmu"}
# top-level test files that name no module: the package's layout as a whole (this file) and the
# manual (test_docs.py: mkdocs.yml, docs/, README.md)
TOP_LEVEL_TESTS_BEYOND_MODULES = {"test_layout.py", "test_docs.py", "test_tolerance_sources.py"}


def package_modules(pkg_dir: Path) -> tuple[dict[str, set[str]], set[str]]:
    """({stage folder: its module names}, top-level module names) of the package at pkg_dir."""
    stages = {d.name: {p.stem for p in d.glob("*.py") if p.stem != "__init__"}
              for d in pkg_dir.iterdir() if (d / "__init__.py").is_file()}
    top = {p.stem for p in pkg_dir.glob("*.py") if p.stem != "__init__"}
    return stages, top


def misplaced_tests(test_files, stages: dict[str, set[str]], top: set[str]) -> list[str]:
    """The test files (paths relative to tests/, as strings) not laid out like the package: each
    is tests/<stage>/test_<module>[_<aspect>].py for a module of that stage, tests/behaviour/ or
    tests/fmu/ (any name), or a top-level tests/test_<top-level module>.py."""
    bad = []
    for f in sorted(test_files):
        parts = Path(f).parts
        name = Path(f).stem.removeprefix("test_")
        if len(parts) == 1:
            if parts[0] not in TOP_LEVEL_TESTS_BEYOND_MODULES and name not in top:
                bad.append(f"tests/{f}: names no top-level module of {PKG}")
        elif len(parts) == 2 and parts[0] in TEST_FOLDERS_BEYOND_STAGES:
            continue
        elif len(parts) == 2 and parts[0] in stages and parts[0] in ALLOWED:
            mods = stages[parts[0]]
            if not any(name == m or name.startswith(m + "_") for m in mods):
                bad.append(f"tests/{f}: names no module of {PKG}/{parts[0]}/ "
                           f"(test_<module>.py or test_<module>_<aspect>.py)")
        else:
            bad.append(f"tests/{f}: not in a folder of a stage of the layout table")
    return bad


def test_the_tests_are_laid_out_like_the_package():
    stages, top = package_modules(ROOT / PKG)
    files = [p.relative_to(ROOT / "tests").as_posix() for p in (ROOT / "tests").rglob("test_*.py")]
    assert "test_layout.py" in files and len(files) > 40
    bad = misplaced_tests(files, stages, top)
    assert not bad, "tests out of the package's layout:\n" + "\n".join(bad)


def test_the_test_layout_rule_fails_on_planted_misplaced_tests():
    stages = {"dem": {"walls", "engine"}, "scene": {"model"}}
    top = {"cli", "materials"}
    files = ["test_cli.py", "test_layout.py", "test_materials.py", "dem/test_walls.py",
             "dem/test_walls_rotation.py", "behaviour/test_anything.py", "fmu/test_slave.py",
             "test_walls.py", "dem/test_wallsrotation.py", "dem/test_model.py",
             "misc/test_engine.py", "dem/sub/test_engine.py"]
    assert misplaced_tests(files, stages, top) == [
        "tests/dem/sub/test_engine.py: not in a folder of a stage of the layout table",
        "tests/dem/test_model.py: names no module of granucond_fmu/dem/ "
        "(test_<module>.py or test_<module>_<aspect>.py)",
        "tests/dem/test_wallsrotation.py: names no module of granucond_fmu/dem/ "
        "(test_<module>.py or test_<module>_<aspect>.py)",
        "tests/misc/test_engine.py: not in a folder of a stage of the layout table",
        "tests/test_walls.py: names no top-level module of granucond_fmu"]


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


def architecture_table(text: str) -> dict[str, set[str]]:
    """{stage: the stages it may import} of the stage table of docs/architecture.md: its rows
    `| \\`stage\\` | holds | a, b, c |` with one stage in the first cell ("—": none)."""
    out = {}
    for line in text.splitlines():
        m = re.match(r"\|\s*`(\w+)`\s*\|[^|]*\|\s*([^|]*)\|\s*$", line)
        if m:
            cell = m.group(2).strip()
            out[m.group(1)] = set() if cell in ("—", "-", "") else {
                s.strip() for s in cell.split(",")}
    return out


def test_the_architecture_page_states_the_layering_this_test_checks():
    """docs/architecture.md's stage table says what ALLOWED says: the page cannot drift from the
    rules (a row the page leaves to this file, `gallery`, `bench`, `cli`, names several stages)."""
    table = architecture_table((ROOT / "docs" / "architecture.md").read_text(encoding="utf-8"))
    assert len(table) >= 10
    wrong = {s: (deps, ALLOWED.get(s)) for s, deps in table.items() if ALLOWED.get(s) != deps
             and "every stage above" not in deps}
    assert not wrong, f"docs/architecture.md and ALLOWED disagree: {wrong}"
    assert table["simulation"] == {"every stage above"} and \
        ALLOWED["simulation"] >= set(ALLOWED) - {"simulation", "spice", "gallery", "bench", "cli"}


def test_the_architecture_table_reader_sees_a_planted_disagreement():
    planted = "| `scene` | the key tables | errors, geometry, solvers |\n| `errors` | x | — |\n"
    table = architecture_table(planted)
    assert table == {"scene": {"errors", "geometry", "solvers"}, "errors": set()}
    assert table["scene"] != ALLOWED["scene"]
