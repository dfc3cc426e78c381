"""The scene-key reference (docs/scene-keys.md) is the text scene.reference generates from the
schema, and the schema gives it what it needs: a meaning with a unit for every key."""

import subprocess
import sys

import pytest

from granucond_fmu.scene import reference, schema
from tests.support import ROOT

ALL_TABLES = {**{name: keys for name, (_, keys) in schema.TABLES.items()},
              "mesh.motion": schema.MOTION}
# kinds whose values are numbers: their meaning names the unit in brackets ([m], [-], ...)
NUMERIC = {"float", "positive", "nonnegative", "int", "posint", "vec3", "vec2", "numlist",
           "numpairs", "spheres", "auto_positive"}


def test_the_committed_reference_is_the_generated_one():
    committed = (ROOT / "docs" / "scene-keys.md").read_text(encoding="utf-8")
    assert committed == reference.markdown(), \
        "docs/scene-keys.md is stale: python -m granucond_fmu.scene.reference -o docs/scene-keys.md"


@pytest.mark.parametrize("table", list(ALL_TABLES))
def test_every_key_has_a_meaning_with_its_unit_and_a_listed_kind(table):
    for name, key in ALL_TABLES[table].items():
        assert key.doc, f"[{table}] {name} has no doc"
        assert key.kind in reference.KINDS, f"[{table}] {name}: kind {key.kind!r} not described"
        if key.kind in NUMERIC:
            assert "[" in key.doc, f"[{table}] {name}: the doc {key.doc!r} names no unit"


def test_every_table_and_key_appears_in_the_reference():
    text = reference.markdown()
    for table, keys in ALL_TABLES.items():
        assert f"[{table}]" in text
        for name in keys:
            assert f"| `{name}` |" in text


def test_the_command_writes_the_file(tmp_path):
    out = tmp_path / "keys.md"
    subprocess.run([sys.executable, "-m", "granucond_fmu.scene.reference", "-o", str(out)],
                   check=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert out.read_text(encoding="utf-8") == reference.markdown()


def test_the_readme_example_scene_reads(tmp_path):
    """The example of the "Scene file (TOML)" section of the manual (docs/scene.md) is a scene that reads and
    validates, given its files: two plates and a column of three copper spheres of r = 1 mm."""
    import numpy as np

    from granucond_fmu.geometry.primitives import plate
    from granucond_fmu.geometry.stl import write_stl
    from granucond_fmu.scene import load_scene

    readme = (ROOT / "docs" / "scene.md").read_text(encoding="utf-8")
    section = readme.split("## Scene file (TOML)", 1)[1]
    text = section.split("```toml\n", 1)[1].split("```", 1)[0]
    r = 1e-3
    (tmp_path / "meshes").mkdir()
    write_stl(tmp_path / "meshes" / "floor.stl", plate((0, 0, 0.0), 4 * r, 4 * r, "z"))
    write_stl(tmp_path / "meshes" / "lid.stl", plate((0, 0, 6 * r), 4 * r, 4 * r, "z", flip=True))
    z = np.array([0.999, 2.999, 4.999]) * r  # 1 um into each plate
    np.savetxt(tmp_path / "particles.csv", np.c_[np.zeros((3, 2)), z, np.full(3, r)],
               delimiter=",", header="x,y,z,radius", comments="")
    (tmp_path / "scene.toml").write_text(text, encoding="utf-8")
    sc = load_scene(tmp_path / "scene.toml")
    assert [m.voltage for m in sc.electrodes()] == [0.0, 100.0]
    assert len(sc.particles.radius) == 3 and sc.conductivity.solver == "auto"
