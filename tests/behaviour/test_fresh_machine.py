"""What the README promises a fresh machine: its first command installs everything `granucond run`
and `granucond fmu build` need, and the output columns it names are the ones written."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from granucond_fmu.gallery import write_seed_example
from granucond_fmu.io.outputs import write_all
from granucond_fmu.scene import load_scene
from granucond_fmu.simulation import Simulation

ROOT = Path(__file__).resolve().parents[2]


def _names(spec: str) -> str:
    return re.split(r"[<>=!~ ;\[]", spec, maxsplit=1)[0].lower()


def test_fmu_packages_are_core_dependencies():
    """`pip install -e .` (the README's first command) then `granucond fmu build` stopped with
    ModuleNotFoundError: pythonfmu; the FMU and fmpy (the README's snippet) are the project."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    core = {_names(d) for d in project["dependencies"]}
    assert {"pythonfmu", "fmpy", "numpy", "scipy", "numba", "matplotlib"} <= core


def test_readme_contact_network_columns_are_the_written_ones(tmp_path):
    """The Outputs section of the manual's Getting started page (docs/index.md) names the CSV
    headers as written (`id_i,id_j`, `id_particle,id_mesh`, not the seed's `ids`)."""
    readme = (ROOT / "docs" / "index.md").read_text(encoding="utf-8")
    section = readme.split("## Outputs", 1)[1].split("\n## ", 1)[0]
    section = re.sub(r"\s*\n\s*", "", section)  # a column list may wrap over lines
    write_seed_example(tmp_path / "bed", "seed_voltage")
    scene = load_scene(tmp_path / "bed" / "scene.toml")
    paths = write_all(tmp_path / "out", scene, Simulation(scene).solve())
    for p in paths[1:3]:
        header = p.read_text(encoding="utf-8").splitlines()[0]
        assert f"`{p.name}`" in section
        assert f"`{header}`" in section, (p.name, header)
