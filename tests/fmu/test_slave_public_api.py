"""The FMU slave maps FMI variables onto the Simulation and uses only the names that the
Simulation's module docstring lists as its public API (granucond_fmu/simulation/simulation.py):
a slave that reaches further (a private name, an engine, the port basis) computes what the
Simulation should answer. The check reads the sources with `ast` and fails on a planted breach."""

from __future__ import annotations

import ast
import re

from tests.support import ROOT

# the slaves and the BedCore they share (which holds the Simulation)
SLAVES = [ROOT / "fmu_src" / n for n in ("granucond_bed_core.py", "granucond_bed_slave.py",
                                         "granucond_bed_slave3.py")]
CORE = ROOT / "granucond_fmu" / "simulation" / "simulation.py"


def public_api() -> set[str]:
    """The names `sim.<name>` in the "Public API" block of the Simulation's module docstring."""
    doc = ast.get_docstring(ast.parse(CORE.read_text(encoding="utf-8")))
    block = doc[doc.index("Public API"):]
    return set(re.findall(r"\bsim\.([A-Za-z_]\w*)", block))


def simulation_names_used(source: str) -> dict[str, int]:
    """name -> first line of every attribute read on a Simulation in the slave's source: on
    `self.sim`, and on the local names bound to it (`s = self.sim`, `sim = ...Simulation(...)`)."""
    tree = ast.parse(source)
    aliases = {"sim"}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Attribute) and \
                node.value.attr == "sim" and isinstance(node.value.value, ast.Name):
            aliases.update(t.id for t in node.targets if isinstance(t, ast.Name))
    used: dict[str, int] = {}
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        v = node.value
        on_sim = (isinstance(v, ast.Attribute) and v.attr == "sim"
                  and isinstance(v.value, ast.Name) and v.value.id == "self") or \
                 (isinstance(v, ast.Name) and v.id in aliases)
        if on_sim:
            used.setdefault(node.attr, node.lineno)
    return used


def test_the_public_api_block_lists_the_step_calls():
    api = public_api()
    assert {"step", "outputs", "initialize", "get_state", "set_state", "set_electrodes"} <= api


def test_the_slave_uses_only_public_simulation_names():
    api = public_api()
    bad = []
    for slave in SLAVES:
        used = simulation_names_used(slave.read_text(encoding="utf-8"))
        if slave.name == "granucond_bed_core.py":
            assert used, "the checker found no Simulation use in BedCore: it reads the wrong thing"
        bad += [f"{slave.name}:{line}: {n}" for n, line in sorted(used.items(), key=lambda x: x[1])
                if n not in api]
    assert not bad, "the slave uses Simulation names outside its public API: " + ", ".join(bad)


def test_the_check_fails_on_a_planted_reach_in():
    planted = ("class S:\n    def f(self):\n        s = self.sim\n        s.ports_suffice()\n"
               "        return self.sim.electrics.ports\n")
    used = simulation_names_used(planted)
    assert {"ports_suffice", "electrics"} <= set(used)
    assert not {"ports_suffice", "electrics"} <= public_api()
