"""The DEM engine interface: both engines have every member of dem.interface.DEMEngine with a
compatible signature, and the Simulation package uses nothing else of an engine.

The checks are functions of a class or a source text, each also run on a planted breakage (a class
lacking a member, a signature that refuses the Protocol's call, a use of a non-member), so that a
check that silently passes everything fails here."""

from __future__ import annotations

import ast
import inspect
import textwrap

import numpy as np

from granucond_fmu.dem.engine import DEM, DEMSettings
from granucond_fmu.dem.interface import DEMEngine
from granucond_fmu.dem.lammps_engine import LammpsDEM

from tests.support import ROOT, R, dem_scene

DATA = sorted(DEMEngine.__annotations__)
METHODS = sorted(n for n, v in vars(DEMEngine).items()
                 if inspect.isfunction(v) and not n.startswith("_"))
MEMBERS = set(DATA) | set(METHODS)
# what uses an engine: the Simulation package (the run's writers in io/ get plain snapshots)
USERS = sorted((ROOT / "granucond_fmu" / "simulation").rglob("*.py"))


def assigned_attributes(cls) -> set[str]:
    """Names assigned as self.<name> in any method of cls or its bases (instance attributes)."""
    out = set()
    for klass in cls.__mro__:
        if klass is object:
            continue
        tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store)
                    and isinstance(node.value, ast.Name) and node.value.id == "self"):
                out.add(node.attr)
    return out


def signature_problems(proto_fn, fn) -> list[str]:
    """Why fn cannot be called as the Protocol's proto_fn is: a parameter of the Protocol the
    engine lacks (by name and kind), a default the Protocol has and the engine not (or another),
    an extra engine parameter without a default."""
    want = list(inspect.signature(proto_fn).parameters.values())[1:]  # without self
    have = {p.name: p for p in list(inspect.signature(fn).parameters.values())[1:]}
    bad = []
    for p in want:
        q = have.pop(p.name, None)
        if q is None:
            bad.append(f"no parameter {p.name}")
        elif q.kind != p.kind:
            bad.append(f"{p.name} is {q.kind.name}, the Protocol's {p.kind.name}")
        elif p.default is not p.empty and q.default is q.empty:
            bad.append(f"{p.name} has no default, the Protocol's is {p.default!r}")
        elif p.default is not p.empty and q.default != p.default:
            bad.append(f"{p.name} defaults to {q.default!r}, the Protocol's to {p.default!r}")
    bad += [f"extra parameter {q.name} without a default" for q in have.values()
            if q.default is q.empty and q.kind not in (q.VAR_POSITIONAL, q.VAR_KEYWORD)]
    return bad


def engine_problems(cls) -> list[str]:
    """The Protocol members cls lacks, or has with an incompatible signature."""
    bad = []
    own = assigned_attributes(cls)
    for name in DATA:
        if not (hasattr(cls, name) or name in own):
            bad.append(f"{cls.__name__}.{name}: missing")
    for name in METHODS:
        fn = getattr(cls, name, None)
        if not callable(fn):
            bad.append(f"{cls.__name__}.{name}(): missing")
            continue
        bad += [f"{cls.__name__}.{name}: {why}"
                for why in signature_problems(getattr(DEMEngine, name), fn)]
    return bad


def engine_uses(source: str, filename: str = "<source>") -> list[tuple[str, int]]:
    """(attribute, line) of every `dem.<name>` / `<anything>.dem.<name>` in the source: what it
    uses of an engine (an import of granucond_fmu.dem.<module> is no attribute and is not seen)."""
    out = []
    for node in ast.walk(ast.parse(source, filename=filename)):
        if isinstance(node, ast.Attribute):
            v = node.value
            if (isinstance(v, ast.Name) and v.id == "dem") or (
                    isinstance(v, ast.Attribute) and v.attr == "dem"):
                out.append((node.attr, node.lineno))
    return out


def test_both_engines_have_every_member_of_the_protocol_with_a_compatible_signature():
    assert {"step", "positions", "contacts", "export_state", "import_state"} <= set(METHODS)
    assert {"time", "steps", "dt", "n_builds", "heat"} <= set(DATA)
    for cls in (DEM, LammpsDEM):
        assert engine_problems(cls) == [], cls


def test_the_engine_check_fails_on_a_missing_member_and_an_incompatible_signature():
    class Broken(DEM):
        def step(self, n, every=None):  # no default for n: engine.step() is refused
            pass

        def mesh_force(self, mesh, frame):  # an extra parameter the Simulation never passes
            pass

        def contacts(self, order="electrodes"):  # mesh_order renamed: a call by keyword fails
            pass

    Broken.positions = None  # not callable: missing
    bad = engine_problems(Broken)
    assert "Broken.contacts: no parameter mesh_order" in bad
    assert "Broken.step: n has no default, the Protocol's is 1" in bad
    assert "Broken.mesh_force: extra parameter frame without a default" in bad
    assert "Broken.positions(): missing" in bad

    class NoClock:
        def __init__(self):
            self.steps = 0

    bad = engine_problems(NoClock)
    assert "NoClock.time: missing" in bad and "NoClock.steps: missing" not in bad


def test_a_built_dem_is_a_DEMEngine_at_run_time():
    """runtime_checkable isinstance: every member present on a built engine (two spheres)."""
    x = np.array([[0.0, 0.0, R], [0.0, 0.0, 3.1 * R]])
    dem = DEM(dem_scene(x), DEMSettings())
    assert isinstance(dem, DEMEngine)
    dem.step(2)
    assert dem.steps == 2 and dem.time == 2 * dem.dt


def test_the_simulation_uses_nothing_of_an_engine_but_the_protocol():
    used = {}
    for path in USERS:
        for name, line in engine_uses(path.read_text(encoding="utf-8"), str(path)):
            used.setdefault(name, []).append(f"{path.relative_to(ROOT)}:{line}")
    assert {"step", "positions", "heat"} <= set(used)  # the scan sees the uses it must
    bad = {n: w for n, w in used.items() if n not in MEMBERS}
    assert not bad, f"engine members used beyond dem.interface.DEMEngine: {bad}"


def test_the_use_scan_sees_a_use_beyond_the_protocol():
    planted = ("from granucond_fmu.dem.engine import DEM\n"
               "def f(self, sim, dem):\n"
               "    self.dem.step(3)\n"
               "    return sim.dem.forces(), dem.kinetic_energy()\n")
    uses = engine_uses(planted)
    assert ("step", 3) in uses
    assert {n for n, _ in uses if n not in MEMBERS} == {"forces", "kinetic_energy"}
