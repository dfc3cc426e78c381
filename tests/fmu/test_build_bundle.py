"""A --scene FMU holds its scene and every file the scene names (resources/scene/): it runs the
same after the scene's folder is gone; and the archive's metadata (DefaultExperiment, platforms,
documentation/, licences)."""

from __future__ import annotations

import math
import shutil
import tomllib
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

pytest.importorskip("pythonfmu")
fmpy = pytest.importorskip("fmpy")

from tests.support import ROOT, testing  # noqa: E402

SEED = ROOT / "examples" / "seed_voltage"


def run(fmu, **start) -> dict:
    """fmpy.simulate_fmu of 3 steps of 1 ms: {output: its values at each point}."""
    md = fmpy.read_model_description(str(fmu))
    outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    r = fmpy.simulate_fmu(str(fmu), start_time=0.0, stop_time=3e-3, step_size=1e-3,
                          start_values=start, output=outs)
    return {n: [float(x) for x in r[n]] for n in outs}


def test_the_bundled_scene_is_the_build_scene(fmu_path, scenes):
    """The session FMU (built from heat.toml): scene_file empty (its bundled copy) gives the
    outputs of scene_file = the original file, exactly."""
    assert run(fmu_path) == run(fmu_path, scene_file=str(scenes["heat"]))


def test_a_scene_fmu_runs_after_its_scene_folder_is_deleted(tmp_path):
    """The seed's scene (floor.stl, lid.stl, particles.csv beside it, named relatively) in a
    folder of its own: build, run, delete the folder, run again: the same outputs."""
    folder = tmp_path / "scene"
    folder.mkdir()
    for name in ("scene.toml", "floor.stl", "lid.stl", "particles.csv"):
        shutil.copy2(SEED / name, folder / name)
    fmu = testing.build_module().build(tmp_path / "fmu" / "Seed.fmu", str(folder / "scene.toml"))
    before = run(fmu)
    shutil.rmtree(folder)
    assert run(fmu) == before
    assert before["floor.current"][-1] < 0.0 < before["lid.current"][-1]  # 100 V on the lid
    with zipfile.ZipFile(fmu) as z:
        doc = tomllib.loads(z.read("resources/scene/scene.toml").decode())
        names = set(z.namelist())
    assert [m["file"] for m in doc["mesh"]] == ["files/floor.stl", "files/lid.stl"]
    assert {"resources/scene/files/floor.stl", "resources/scene/files/lid.stl",
            "resources/scene/files/particles.csv"} <= names


def test_archive_metadata(fmu_path):
    """Only binaries/linux64 (the patched wrapper's platform); documentation/index.html lists
    every variable with its causality, unit and range; the licence texts (pythonfmu's MIT
    licence and GranuCond's LICENSE, verbatim); a static scene's DefaultExperiment is startTime
    0 only (no duration)."""
    with zipfile.ZipFile(fmu_path) as z:
        names = z.namelist()
        page = z.read("documentation/index.html").decode()
        lic = z.read("documentation/licenses/pythonfmu-LICENSE.txt").decode()
        own = z.read("documentation/licenses/GranuCond-LICENSE.txt").decode()
        overview = z.read("documentation/licenses/license.txt").decode()
        root = ET.fromstring(z.read("modelDescription.xml"))
    assert {n.split("/")[1] for n in names if n.startswith("binaries/")} == {"linux64"}
    assert lic == (ROOT / "fmu_src" / "wrapper" / "LICENSE.PythonFMU").read_text()
    assert "pythonfmu-LICENSE.txt" in overview and "MIT" in overview
    assert own == (ROOT / "LICENSE").read_text() and "GranuCond-LICENSE.txt" in overview
    for sv in root.find("ModelVariables"):
        assert f"<code>{sv.get('name')}</code></td><td>{sv.get('causality')}</td>" in page
        t = sv[0]
        if t.get("unit"):
            assert f"<td>{t.get('unit')}</td>" in page
    assert "Linux x86-64 only" in page and "Linux x86-64 only" in root.get("description")
    exp = root.find("DefaultExperiment")
    assert exp is not None and exp.attrib == {"startTime": "0"}
    tags = [c.tag for c in root]
    assert tags.index("DefaultExperiment") < tags.index("ModelVariables")


def test_default_experiment_of_a_moving_scene():
    """[simulation] duration and output_interval become stopTime and stepSize (the default
    scene: 0.12 s and its output_interval)."""
    from granucond_fmu.gallery import default_scene

    build = testing.build_module()
    scene = default_scene()
    exp = build.default_experiment(scene)
    assert exp == {"startTime": 0.0, "stopTime": 0.12,
                   "stepSize": scene.simulation["output_interval"] or 0.12 / 100}
    md = build.modeldescription
    xml = b'<fmiModelDescription><CoSimulation/><ModelVariables/><ModelStructure/>' \
          b'</fmiModelDescription>'
    root = ET.fromstring(md.complete_xml(xml, {"variables": [], "default_experiment": exp}))
    assert [c.tag for c in root] == ["CoSimulation", "UnitDefinitions", "DefaultExperiment",
                                     "ModelVariables", "ModelStructure"]
    assert math.isclose(float(root.find("DefaultExperiment").get("stopTime")), 0.12)
