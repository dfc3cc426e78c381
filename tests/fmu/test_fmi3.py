"""GranuCond3.fmu (FMI 3.0, pythonfmu3) against GranuCond.fmu (FMI 2.0) of the same scene.

Both slaves compute with one BedCore (fmu_src/granucond_bed_core.py) on the same scalar values,
so every output of the 3.0 FMU, arrays element by element, must equal the 2.0 FMU's at every
communication point of the same input sequence, before and after FMU state round trips (get/set
and serialize/deserialize); fmpy's validation reports nothing on the 3.0 FMU; its stock binary
returns fmi3Error from a refused or failed step. Scenes: the small static bed (floor and lid
voltage electrodes) and the same bed with a third, current, electrode (testing's
three_electrode_scene_toml: the current_electrodes arrays). Skipped without pythonfmu3.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from fmu_src import testing

pytest.importorskip("pythonfmu3", reason="the FMI 3.0 FMU is built with pythonfmu3 (the fmi3 "
                                         "extra: pip install 'granucond_fmu[fmi3]')")
pytest.importorskip("pythonfmu", reason="the FMI 2.0 FMU, the reference, needs pythonfmu")

# The same code on the same float64 inputs gives the same bits (no reduction order differs between
# the two FMUs: one BedCore, one Simulation path), so any difference is a mapping error; 1e-15
# relative (below 5 ulp) is the bound the FMI 3.0 FMU promises against the FMI 2.0 one.
REL = 1e-15


@pytest.fixture(scope="module")
def three_toml(tmp_path_factory) -> Path:
    return testing.three_electrode_scene_toml(tmp_path_factory.mktemp("three") / "three.toml")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, static_bed_fmu, static_bed_toml, three_toml) -> dict:
    """{scene: (GranuCond.fmu, GranuCond3.fmu)} for "static" (the session's 2.0 FMU) and
    "three"."""
    build = testing.build_module()
    out = {}
    for name, toml, fmu2 in (("static", static_bed_toml, static_bed_fmu), ("three", three_toml,
                                                                           None)):
        folder = tmp_path_factory.mktemp(f"fmi3_{name}")
        fmu2 = fmu2 or build.build(folder / "GranuCond.fmu", str(toml))
        out[name] = (fmu2, build.build(folder / "GranuCond3.fmu", str(toml), fmi=3))
    return out


def fmi3_groups(bed3: testing.Slave3) -> list:
    """The FMI 3.0 variables of the FMU with the FMI 2.0 names they hold (the layout table)."""
    table = json.loads((Path(bed3.unzip_dir) / "resources" / "granucond_bed_layout.json")
                       .read_text())
    return table["fmi3"]


def outputs_pairs(bed2: testing.Slave, bed3: testing.Slave3, groups) -> list:
    """(name, 2.0 value, 3.0 value) of every output element (arrays row-major) and of time."""
    out = []
    for g in groups:
        if g["causality"] != "output":
            continue
        got = bed3[g["name"]]
        got = got if isinstance(got, list) else [got]
        assert len(got) == len(g["slots"]), g["name"]
        out += [(f"{g['name']}[{i}] = {n}", bed2[n], x) for i, (n, x) in enumerate(zip(
            g["slots"], got))]
    out.append(("time", bed2.time, bed3["time"]))
    return out


def assert_equal(pairs, where: str) -> None:
    bad = [(n, a, b) for n, a, b in pairs
           if not (a == b or abs(a - b) <= REL * max(abs(a), abs(b)))]
    assert not bad, f"{where}: FMI 3.0 outputs differ from FMI 2.0: {bad[:5]}"
    assert all(math.isfinite(b) for _, _, b in pairs), where


def inputs_at(k: int, groups) -> tuple[dict, dict]:
    """The inputs of step k for both FMUs: the lid's voltage ramps (10 mV to 50 mV), a current
    electrode's current steps (1 mA, 2 mA), the floor stays at 0 V; (2.0 values, 3.0 values)."""
    v2, v3 = {}, {}
    for g in groups:
        if g["causality"] != "input":
            continue
        xs = []
        for n in g["slots"]:
            mesh, q = n.split(".")
            x = (0.0 if mesh == "floor" else 0.01 * (1 + k)) if q == "voltage" else \
                1e-3 * (1 + k % 2)
            v2[n] = x
            xs.append(x)
        v3[g["name"]] = xs
    return v2, v3


@pytest.mark.parametrize("scene", ["static", "three"])
def test_fmpy_validation_reports_nothing(fmus, scene):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmus[scene][1])) == []


@pytest.mark.parametrize("scene", ["static", "three"])
def test_documentation_lists_every_variable_and_the_licences(fmus, scene):
    import html
    import zipfile

    with zipfile.ZipFile(fmus[scene][1]) as z:
        names = set(z.namelist())
        index = z.read("documentation/index.html").decode()
        table = json.loads(z.read("resources/granucond_bed_layout.json"))
        overview = z.read("documentation/licenses/license.txt").decode()
    assert all(f"<code>{html.escape(v['name'])}</code>" in index for v in table["fmi3"])
    assert {"documentation/licenses/GranuCond-LICENSE.txt",
            "documentation/licenses/pythonfmu3-LICENSE.txt"} <= names
    assert "pythonfmu3" in overview and "no licence text" not in overview
    assert not any(n.startswith("binaries/") and not n.startswith("binaries/x86_64-linux/")
                   for n in names)


@pytest.mark.parametrize("scene", ["static", "three"])
def test_outputs_equal_the_fmi2_fmus_at_every_point_with_state_round_trips(fmus, scene):
    fmu2, fmu3 = fmus[scene]
    bed2, bed3 = testing.Slave(fmu2, "ref2"), testing.Slave3(fmu3, "bed3")
    try:
        groups = fmi3_groups(bed3)
        names = {g["name"] for g in groups}
        assert "Y" in names and "voltage_electrodes.voltage" in names
        assert ("current_electrodes.current" in names) == (scene == "three")
        # Y is row-major, Y[a, b] = dI(a)/dV(b): the network's Y is symmetric, so the values
        # cannot tell a transpose; the slots say which scalar each element is
        ids = [n.split(".")[0] for g in groups
               if g["name"].endswith(".voltage") for n in g["slots"]]
        y = next(g for g in groups if g["name"] == "Y")
        order = json.loads((Path(bed3.unzip_dir) / "resources" / "granucond_bed_layout.json")
                           .read_text())["electrodes"]
        assert sorted(ids) == sorted(order)
        assert y["slots"] == [f"Y_{a}_{b}" for a in order for b in order]
        assert bed3.size("Y") == len(order) ** 2
        bed2.init()
        bed3.init()
        assert_equal(outputs_pairs(bed2, bed3, groups), "after initialization")
        h = 1e-3
        saved = None
        for k in range(8):
            v2, v3 = inputs_at(k, groups)
            bed2.set_values(v2)
            bed3.set_values(v3)
            if k == 3:  # the state before step 3's do_step, inputs set (both FMUs)
                saved = (bed2.fmu.getFMUstate(), bed3.fmu.getFMUState(), bed2.time)
            bed2.step(h)
            event, terminate, early, last = bed3.step(h)
            assert not (event or terminate or early) and last == bed2.time
            assert_equal(outputs_pairs(bed2, bed3, groups), f"step {k}")
        final = outputs_pairs(bed2, bed3, groups)
        # get/set: back to before step 3, the same steps again: the same outputs as the first pass
        s2, s3, t = saved
        bed2.fmu.setFMUstate(s2)
        bed3.fmu.setFMUState(s3)
        bed2.time = bed3.time = t
        for k in range(3, 8):
            bed2.set_values(inputs_at(k, groups)[0])
            bed3.set_values(inputs_at(k, groups)[1])
            bed2.step(h)
            bed3.step(h)
            assert_equal(outputs_pairs(bed2, bed3, groups), f"step {k} after set FMU state")
        assert_equal([(n, a, b) for (n, a, _), (_, _, b) in zip(
            final, outputs_pairs(bed2, bed3, groups))], "the rerun against the first pass")
        # serialize/deserialize: the saved state into a new FMI 3.0 instance, which reruns alike
        blob = bed3.fmu.serializeFMUState(s3)
        assert isinstance(blob, bytes) and len(blob) > 0
        other = testing.Slave3(fmu3, "copy3")
        try:
            other.fmu.enterInitializationMode()
            other.fmu.setFMUState(other.fmu.deserializeFMUState(blob))
            other.fmu.exitInitializationMode()
            other.time = t
            for k in range(3, 8):
                other.set_values(inputs_at(k, groups)[1])
                other.step(h)
            assert_equal([(n, a, b) for (n, a, _), (_, _, b) in zip(
                final, outputs_pairs(bed2, other, groups))], "a deserialized state's rerun")
            assert other.errors() == []
        finally:
            other.close()
        assert bed2.errors() == [] and bed3.errors() == []
    finally:
        bed3.close()
        bed2.close()


def test_a_refused_step_and_a_failed_initialization_return_fmi3_error(fmus):
    from fmpy.fmi1 import FMICallException

    fmu3 = fmus["static"][1]
    bed = testing.Slave3(fmu3, "bad3")
    try:
        bed.init()
        with pytest.raises(FMICallException) as e:  # fmpy raises on a status above warning
            bed.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=-1.0)
        assert e.value.status == 3  # fmi3Error
        assert any("communicationStepSize = -1.0 s" in m for m in bed.errors()), bed.messages
        # an input beyond its range: logged (status error) and refused, the value kept; the stock
        # binary's fmi3SetFloat64 itself returns fmi3OK
        before = bed["voltage_electrodes.voltage"]
        bed.set_values({"voltage_electrodes.voltage": [0.0, 1e300]})
        assert bed["voltage_electrodes.voltage"] == before
        assert any("'lid.voltage' = 1e+300 V is outside its range" in m for m in bed.errors())
        # the array sizes are the build scene's
        n = len(bed.errors())
        bed.set_values({"n_electrodes": 5})
        assert len(bed.errors()) == n + 1 and "refused" in bed.errors()[-1]
        assert bed["n_electrodes"] == 2
        bed.step(1e-3)  # the instance stays usable
    finally:
        bed.close()
    bed = testing.Slave3(fmu3, "noscene3")
    try:
        bed.init(scene_file="/nonexistent/scene.toml")
        assert any("'/nonexistent/scene.toml' is not a file" in m for m in bed.errors())
        with pytest.raises(FMICallException) as e:
            bed.step(1e-3)
        assert e.value.status == 3
    finally:
        bed.close()
    bed = testing.Slave3(fmu3, "done3")
    try:
        bed.init()
        bed.step(1e-3)
        bed.fmu.terminate()
        with pytest.raises(FMICallException) as e:  # FMI 3.0: no step after fmi3Terminate
            bed.step(1e-3)
        assert e.value.status == 3
        assert any("after fmi3Terminate only get*" in m for m in bed.errors()), bed.messages
    finally:
        bed.fmu.freeInstance()


def test_the_cli_builds_the_fmi3_fmu_of_the_default_scene(tmp_path, capsys):
    from granucond_fmu.cli import main

    assert main(["fmu", "build", "--fmi", "3", "-o", str(tmp_path)]) == 0
    fmu = tmp_path / "GranuCond3.fmu"
    assert f"wrote {fmu}" in capsys.readouterr().out
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    assert md.fmiVersion == "3.0" and md.coSimulation.modelIdentifier == "GranuCond3"
    y = next(v for v in md.modelVariables if v.name == "Y")
    # the default scene (the compaction die) has the floor and lid electrodes: Y is 2 x 2
    assert [int(next(v for v in md.modelVariables if v.valueReference == d.valueReference)
                .start) for d in y.dimensions] == [2, 2]


def test_fmpy_simulate_fmu_runs_it_and_the_process_exits_cleanly(fmus, tmp_path):
    """fmpy's FMI 3.0 simulate_fmu in a fresh process (the array output recorded whole): the
    outputs it prints are the physics; then the process exits with 0. The FMU's binary is the
    patched library of fmu_src/wrapper3 (not pythonfmu3's stock one, which releases its PyState
    twice at exit and aborted about 1 fresh process in 8: wrapper3/README.md)."""
    import subprocess
    import sys

    script = tmp_path / "sim3.py"
    script.write_text(
        "import fmpy\n"
        f"r = fmpy.simulate_fmu({str(fmus['static'][1])!r}, start_time=0.0, stop_time=0.005, "
        "step_size=1e-3, output=['voltage_electrodes.current', 'joule_power'])\n"
        "i = r['voltage_electrodes.current'][-1]\n"
        "print(repr(float(i[0])), repr(float(i[1])), repr(float(r['joule_power'][-1])))\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=600, cwd=tmp_path, env=testing.empty_env(numerics=True))
    floor, lid, power = map(float, out.stdout.strip().splitlines()[-1].split())
    # the lid at 10 mV drives the current into the bed, the floor takes it out; P = V I of the
    # lid's port (the floor at 0 V), to the direct solve's refinement (~1e-13: test_speed.py)
    assert lid > 0.0 and floor < 0.0
    assert power == pytest.approx(0.01 * lid, rel=1e-9)
    assert out.returncode == 0, out.stderr[-2000:]


def test_the_fmu_carries_the_patched_binary(fmus):
    """GranuCond3.fmu's x86_64-linux binary is fmu_src/wrapper3 compiled here (build3
    .export_library3), not pythonfmu3's stock library."""
    import zipfile
    from pathlib import Path

    import pythonfmu3

    from fmu_src import build3

    lib, why = build3.export_library3()
    if lib is None:
        pytest.skip(f"no patched binary on this machine: {why}")
    with zipfile.ZipFile(fmus["static"][1]) as z:
        binary = z.read("binaries/x86_64-linux/GranuCond3.so")
    stock = (Path(pythonfmu3.__file__).parent / "resources" / "binaries" / "x86_64-linux"
             / "libpythonfmu-export.so").read_bytes()
    assert binary == lib.read_bytes() and binary != stock

