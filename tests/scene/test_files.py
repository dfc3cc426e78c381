"""scene.files: the files a scene names (through the schema's path keys) and the scene's
self-contained copy."""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from granucond_fmu.errors import SceneError
from granucond_fmu.scene import load_scene, schema
from granucond_fmu.scene.files import bundle_scene, dumps_toml, named_files

SEED = Path(__file__).resolve().parents[2] / "examples" / "seed_voltage"


def seed_copy(folder: Path) -> Path:
    """The seed's scene (floor.stl, lid.stl, particles.csv beside it) copied into folder."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("scene.toml", "floor.stl", "lid.stl", "particles.csv"):
        shutil.copy2(SEED / name, folder / name)
    return folder / "scene.toml"


def test_every_path_key_of_the_schema_is_a_string_key():
    keys = [(t, k) for t, (_, table) in schema.TABLES.items() for k, s in table.items() if s.path]
    assert ("mesh", "file") in keys and ("particles", "file") in keys
    assert ("particles", "contacts") in keys
    assert all(schema.TABLES[t][1][k].kind == "str" for t, k in keys)


def test_named_files_of_the_seed(tmp_path):
    scene = seed_copy(tmp_path / "a")
    got = [(f.table, f.index, f.key, f.file.name) for f in named_files(scene)]
    assert got == [("mesh", 0, "file", "floor.stl"), ("mesh", 1, "file", "lid.stl"),
                   ("particles", None, "file", "particles.csv")]


def test_a_missing_file_names_its_key(tmp_path):
    scene = seed_copy(tmp_path / "a")
    (tmp_path / "a" / "lid.stl").unlink()
    with pytest.raises(SceneError, match=r"\[\[mesh\]\] #2 file: file not found"):
        named_files(scene)


def test_bundle_reads_as_the_same_scene_after_the_original_is_gone(tmp_path):
    scene = seed_copy(tmp_path / "a")
    before = load_scene(scene)
    copy = bundle_scene(scene, tmp_path / "bundle")
    shutil.rmtree(tmp_path / "a")
    after = load_scene(copy)
    assert sorted(p.name for p in (tmp_path / "bundle" / "files").iterdir()) == [
        "floor.stl", "lid.stl", "particles.csv"]
    np.testing.assert_array_equal(after.particles.x, before.particles.x)
    np.testing.assert_array_equal(after.particles.radius, before.particles.radius)
    for m0, m1 in zip(before.meshes, after.meshes):
        np.testing.assert_array_equal(m1.triangles, m0.triangles)
        assert (m1.id, m1.voltage) == (m0.id, m0.voltage)
    doc = tomllib.loads(copy.read_text())
    assert [m["file"] for m in doc["mesh"]] == ["files/floor.stl", "files/lid.stl"]


def test_a_file_named_twice_is_copied_once_and_clashing_names_are_numbered(tmp_path):
    """The floor names sub/floor.stl (the lid's triangles), the lid ./floor.stl: two files of one
    name, two copies (floor.stl, floor_2.stl); then both name sub/floor.stl, by two spellings:
    one copy."""
    scene = seed_copy(tmp_path / "a")
    (tmp_path / "a" / "sub").mkdir()
    shutil.copy2(SEED / "lid.stl", tmp_path / "a" / "sub" / "floor.stl")
    seed = scene.read_text()
    scene.write_text(seed.replace('file = "floor.stl"', 'file = "sub/floor.stl"')
                     .replace('file = "lid.stl"', 'file = "./floor.stl"'))
    before = load_scene(scene)
    copy = bundle_scene(scene, tmp_path / "bundle")
    doc = tomllib.loads(copy.read_text())
    assert [m["file"] for m in doc["mesh"]] == ["files/floor.stl", "files/floor_2.stl"]
    after = load_scene(copy)
    for m0, m1 in zip(before.meshes, after.meshes):
        np.testing.assert_array_equal(m1.triangles, m0.triangles)
    scene.write_text(seed.replace('file = "floor.stl"', 'file = "sub/floor.stl"')
                     .replace('file = "lid.stl"', 'file = "sub/../sub/floor.stl"'))
    copy = bundle_scene(scene, tmp_path / "bundle2")
    assert sorted(p.name for p in (tmp_path / "bundle2" / "files").iterdir()) == [
        "floor.stl", "particles.csv"]
    assert [m["file"] for m in tomllib.loads(copy.read_text())["mesh"]] == [
        "files/floor.stl", "files/floor.stl"]


def test_dumps_toml_round_trips_the_value_types():
    doc = {"a": {"s": 'q"\\\x7f é', "b": True, "i": -3, "f": 1e-07, "l": [1.0, 2.0],
                 "t": {"1": "copper", "x y": [[1, 2], [3, 4]]}},
           "arr": [{"k": 1}, {"k": 2, "m": {"kind": "servo"}}]}
    assert tomllib.loads(dumps_toml(doc)) == doc


def test_named_files_says_a_directory_or_device_is_one(tmp_path):
    scene = seed_copy(tmp_path / "a")
    (tmp_path / "a" / "sub").mkdir()
    text = scene.read_text()
    scene.write_text(text.replace('"lid.stl"', '"sub"'))
    with pytest.raises(SceneError, match=r"\[\[mesh\]\] #2 file: file is a directory, not a "
                                         r"file: "):
        named_files(scene)
    scene.write_text(text.replace('"lid.stl"', '"/dev/zero"'))
    with pytest.raises(SceneError, match=r"\[\[mesh\]\] #2 file: file is not a regular file"):
        named_files(scene)
    with pytest.raises(SceneError, match=r"scene file is not a regular file"):
        bundle_scene("/dev/zero", tmp_path / "copy")
