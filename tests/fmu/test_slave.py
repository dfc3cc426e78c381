"""GranuCond.fmu: build, modelDescription, stepping, superposition, state, errors (fmpy hosts).

The FMU is built once per session with `--scene` for a small static scene file (500 spheres
between the electrodes floor and lid) and run on that bed and its variants through its
scene_file parameter."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pythonfmu")
fmpy = pytest.importorskip("fmpy")

from fmpy.fmi1 import FMICallException  # noqa: E402

from tests.support import ROOT, testing  # noqa: E402

ERROR = r"failed with status 3 \(error\)"  # fmpy's message for fmi2Error


def same(a: dict, b: dict):
    """Equal dicts of floats, NaN equal to NaN."""
    assert a.keys() == b.keys()
    for k in a:
        assert (a[k] == b[k]) or (math.isnan(a[k]) and math.isnan(b[k])), (k, a[k], b[k])


# --- build and model description ----------------------------------------------------------------
def test_validate_reports_no_problem(fmu_path):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu_path)) == []


def test_model_description_complete(fmu_path):
    md = fmpy.read_model_description(str(fmu_path))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    v = {x.name: x for x in md.modelVariables}
    units = {u.name for u in md.unitDefinitions}
    for x in md.modelVariables:
        assert x.description, x.name
        if x.type == "Real":
            assert x.unit in units, x.name
            assert x.min is not None and x.max is not None, x.name
    assert v["floor.voltage"].causality == "input" and v["lid.voltage"].causality == "input"
    assert v["lid.voltage"].unit == "V"
    assert v["lid.current"].causality == "output" and v["lid.current"].unit == "A"
    for name in ("Y_floor_floor", "Y_floor_lid", "Y_lid_floor", "Y_lid_lid"):
        assert v[name].causality == "output" and v[name].unit == "S"
    for name, unit in (("electric_resistance", "Ohm"), ("joule_power", "W"),
                       ("temperature_mean", "K"), ("temperature_max", "K"), ("lid.fz", "N"),
                       ("lid.z", "m"), ("residual", "1")):
        assert v[name].unit == unit
    assert v["scene_file"].causality == "parameter" and v["scene_file"].type == "String"
    outputs = [x for x in md.modelVariables if x.causality == "output"]
    assert len(md.initialUnknowns) == len(outputs)


def test_module_name_is_unique(fmu_path):
    import zipfile

    with zipfile.ZipFile(fmu_path) as z:
        assert z.read("resources/slavemodule.txt").decode().strip() == "granucond_bed_slave"
        names = z.namelist()
    assert "resources/granucond_fmu/simulation/simulation.py" in names
    assert "resources/requirements.txt" in names


def test_build_scene_is_the_default_scene_file(fmu_path, scenes):
    """Built with --scene: scene_file starts empty, meaning the build scene's copy bundled in
    resources/scene/ (the same TOML keys, paths to the bundled files), the inputs at its electrode
    values."""
    import tomllib
    import zipfile

    v = {x.name: x for x in fmpy.read_model_description(str(fmu_path)).modelVariables}
    assert (v["scene_file"].start or "") == ""
    name = Path(scenes["heat"]).name
    with zipfile.ZipFile(fmu_path) as z:
        copy = tomllib.loads(z.read(f"resources/scene/{name}").decode())
        names = set(z.namelist())
    original = tomllib.loads(Path(scenes["heat"]).read_text())
    assert copy.keys() == original.keys()
    for m in copy["mesh"]:
        assert f"resources/scene/{m['file']}" in names
    assert f"resources/scene/{copy['particles']['file']}" in names
    assert float(v["lid.voltage"].start) == 0.01 and float(v["floor.voltage"].start) == 0.0
    assert "die.fz" not in v  # the meshes of that scene, not those of the default scene


def test_cli_build_without_a_scene_serves_the_default_scene(tmp_path):
    """`granucond fmu build -o PATH`: the FMU of gallery.default_scene() (the compaction die:
    floor and lid electrodes, the die wall a mesh of its own), scene_file empty."""
    from granucond_fmu import cli

    out = tmp_path / "x" / "GranuCond.fmu"
    assert cli.main(["fmu", "build", "-o", str(out)]) == 0
    v = {x.name: x for x in fmpy.read_model_description(str(out)).modelVariables}
    assert v["floor.voltage"].causality == "input" and v["lid.voltage"].causality == "input"
    assert float(v["lid.voltage"].start) == 0.05  # data/default_scene.toml
    assert v["die.fz"].causality == "output"
    assert (v["scene_file"].start or "") == ""


# --- stepping -----------------------------------------------------------------------------------
def reference(scene_file, lid_voltage):
    """The same bed through Simulation directly."""
    from granucond_fmu.scene import load_scene
    from granucond_fmu.simulation import Simulation

    sim = Simulation(load_scene(scene_file), want_ports=True)
    sim.initialize()
    sim.set_electrode("lid", lid_voltage)
    return sim.probe_values(), sim.port_conductances()


def test_hand_loop_superposition_matches_simulation(fmu_path, scenes):
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scenes["plain"]))
        solves0 = bed["solves"]
        currents = []
        for k, v in enumerate([0.01, 0.02, -0.005, 0.03]):
            bed.set(**{"lid.voltage": v})
            bed.step(1e-3 * (k + 1))  # any communication step size
            currents.append(bed["lid.current"])
        assert bed["solves"] == solves0  # unchanged network: no sparse solve
        row, Y = reference(scenes["plain"], 0.03)
        # the 500-sphere bed is solved directly (auto), refined to 64 eps of the span, so the
        # superposed outputs and the reference's solve agree to the Tellegen sums' rounding
        # (~20 eps; measured <= 1 eps). 1e-9 (the power: the solver tolerance 1e-7, which an
        # iterative solve would meet) still catches a superposition of a stale basis
        assert currents[-1] == pytest.approx(row["lid.current"], rel=1e-9)
        assert bed["floor.current"] == pytest.approx(row["floor.current"], rel=1e-9)
        assert bed["joule_power"] == pytest.approx(row["joule_power"], rel=1e-7)
        assert bed["electric_resistance"] == pytest.approx(row["electric_resistance"], rel=1e-9)
        # the same basis solves: a rounding per entry; 1e-12 = 4500 eps
        assert bed["Y_lid_lid"] == pytest.approx(Y[1, 1], rel=1e-12)
        assert bed["Y_floor_lid"] == pytest.approx(Y[0, 1], rel=1e-12)
        # linear: I = Y V, one rounding of the product (0.02 = 2 * 0.01 exactly)
        assert currents[1] == pytest.approx(2 * currents[0], rel=1e-9)
        assert currents[0] == pytest.approx(bed["Y_lid_lid"] * 0.01, rel=1e-9)
        assert bed.errors() == []
    finally:
        bed.close()


def test_simulate_fmu_with_inputs(fmu_path, scenes):
    t = np.array([0.0, 0.005, 0.005, 0.01])
    inp = np.array(list(zip(t, [0.0] * 4, [0.01, 0.01, 0.02, 0.02])),
                   dtype=[("time", float), ("floor.voltage", float), ("lid.voltage", float)])
    res = fmpy.simulate_fmu(str(fmu_path), start_time=0.0, stop_time=0.01, step_size=1e-3,
                            start_values={"scene_file": str(scenes["heat"])}, input=inp,
                            output=["lid.current", "electric_resistance", "temperature_mean",
                                    "temperature_max", "Y_lid_lid", "joule_power"])
    i = res["lid.current"]
    assert np.all(np.isfinite(i))
    # input doubled: I = Y u on the unchanged network, a rounding (measured 0.5 eps); 1e-12 =
    # 4500 eps catches an input applied a step late (i[-1] = i[0])
    assert i[-1] == pytest.approx(2 * i[0], rel=1e-12)
    # no rho(T): the same port relation throughout, R = 1 / G unchanged (measured to the bit)
    assert np.allclose(res["electric_resistance"], res["electric_resistance"][0], rtol=1e-15,
                       atol=0)
    T = res["temperature_mean"]
    # the mean of equal 293.15 K: its pairwise sum's rounding (~9 eps/2), within approx's 1e-6
    assert T[0] == pytest.approx(293.15) and T[-1] > T[0]  # the bed heats
    # the mean of 500 temperatures may exceed their max by its pairwise sum's rounding,
    # ~9 eps/2 of 293 K = 3e-13 K
    assert np.all(res["temperature_max"] >= T - 1e-12)


def test_heat_and_output_folder(fmu_path, scenes, tmp_path):
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scenes["heat"]), output_folder=str(tmp_path / "out"))
        T0 = bed["temperature_mean"]
        for _ in range(4):
            bed.step(2e-3)
        assert bed["temperature_mean"] > T0
        assert bed["joule_power"] > 0
    finally:
        bed.close()
    lines = (tmp_path / "out" / "probes.csv").read_text().splitlines()
    assert lines[0].startswith("time,") and len(lines) == 1 + 5
    assert (tmp_path / "out" / "particles.csv").is_file()


def test_parameters_applied(fmu_path, scenes):
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scenes["plain"]))
        R1 = bed["electric_resistance"]
    finally:
        bed.close()
    bed = testing.Slave(fmu_path)
    try:
        bed.init(**{"scene_file": str(scenes["plain"]),
                    "main_material.specificElectricalResistance": 3.4e-8,
                    "hypre_convergence_tolerance": 1e-9})
        # the wire law's G is 1 / rho times geometry: twice rho, twice R, to the direct solves'
        # rounding (Tellegen sums, ~20 eps; measured 0); 1e-12 = 4500 eps
        assert bed["electric_resistance"] == pytest.approx(2 * R1, rel=1e-12)
    finally:
        bed.close()


# --- state --------------------------------------------------------------------------------------
def test_get_set_state_rolls_back_everything(fmu_path, scenes):
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scenes["heat"]))
        bed.set(**{"lid.voltage": 0.02})
        bed.step(1e-3)
        s = bed.fmu.getFMUstate()
        t_saved = bed.time
        bed.set(**{"lid.voltage": 0.03})
        bed.step(2e-3)
        after = bed.reals()
        bed.fmu.setFMUstate(s)
        bed.time = t_saved
        # the input is part of the state: set it again as a host would before redoing the step
        bed.set(**{"lid.voltage": 0.03})
        bed.step(2e-3)
        same(after, bed.reals())
        # serialized state in a fresh instance (same outputs after the same step)
        blob = bed.fmu.serializeFMUstate(s)
        bed.fmu.freeFMUstate(s)
        fresh = testing.Slave(fmu_path, "fresh")
        try:
            fresh.init(scene_file=str(scenes["heat"]))
            st = fresh.fmu.deSerializeFMUstate(blob)
            fresh.fmu.setFMUstate(st)
            fresh.fmu.freeFMUstate(st)
            fresh.time = t_saved
            fresh.set(**{"lid.voltage": 0.03})
            fresh.step(2e-3)
            same(after, fresh.reals())
            assert fresh.errors() == []
        finally:
            fresh.close()
    finally:
        bed.close()


def test_state_restores_without_initialization(fmu_path, scenes):
    """A serialized state restores into an instance that was only instantiated."""
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scenes["heat"]))
        bed.step(1e-3)
        blob = bed.fmu.serializeFMUstate(bed.fmu.getFMUstate())
        bed.step(1e-3)
        want = bed.reals()
    finally:
        bed.close()
    fresh = testing.Slave(fmu_path, "fresh2")
    try:
        fresh.fmu.setupExperiment(startTime=0.0)
        fresh.fmu.enterInitializationMode()
        st = fresh.fmu.deSerializeFMUstate(blob)
        fresh.fmu.setFMUstate(st)
        fresh.fmu.exitInitializationMode()
        fresh.time = 1e-3
        fresh.step(1e-3)
        same(want, fresh.reals())
    finally:
        fresh.close()


# --- errors -------------------------------------------------------------------------------------
def test_bad_scene_file_is_reported_at_initialization(fmu_path, tmp_path):
    bed = testing.Slave(fmu_path)
    try:
        with pytest.raises(FMICallException, match=ERROR):  # an error, the host lives on
            bed.init(scene_file=str(tmp_path / "missing.toml"))
        errs = bed.errors()
        assert errs and "missing.toml" in errs[0] and "Traceback" in errs[0]
        with pytest.raises(FMICallException, match=ERROR):
            bed.step(1e-3)
        assert "not initialized" in bed.errors()[-1] and "missing.toml" in bed.errors()[-1]
    finally:
        bed.close()


def test_electrodes_must_match_the_fmu(fmu_path):
    bed = testing.Slave(fmu_path)
    try:
        with pytest.raises(FMICallException, match=ERROR):
            bed.init(scene_file=str(ROOT / "examples" / "seed_current" / "scene.toml"))
        errs = bed.errors()
        assert errs and "this FMU was built for floor (voltage), lid (voltage)" in errs[0]
    finally:
        bed.close()


def test_the_fmu_refuses_solver_petsc_and_loads_no_mpi(fmu_path, scenes, tmp_path):
    text = Path(scenes["plain"]).read_text().replace(
        "[enable_electrical_conductivity]", '[enable_electrical_conductivity]\nsolver = "petsc"')
    assert 'solver = "petsc"' in text
    scene = tmp_path / "petsc.toml"
    scene.write_text(text)
    bed = testing.Slave(fmu_path)
    try:
        with pytest.raises(FMICallException, match=ERROR):
            bed.init(scene_file=str(scene))
        assert any("solver = 'petsc' is not available in the FMU" in e for e in bed.errors())
        assert "petsc4py" not in sys.modules and "mpi4py" not in sys.modules
    finally:
        bed.close()


def test_bad_parameter_and_bad_calls_are_logged(fmu_path, scenes):
    bed = testing.Slave(fmu_path)
    try:
        with pytest.raises(FMICallException, match=ERROR):
            bed.init(**{"scene_file": str(scenes["plain"]),
                        "main_material.specificElectricalResistance": -1.0})
        assert any("specificElectricalResistance" in e for e in bed.errors())
    finally:
        bed.close()
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scenes["plain"]))
        with pytest.raises(FMICallException, match=ERROR):  # an output: fmi2Error, ignored
            bed.fmu.setReal([bed.vr("lid.current")], [1.0])
        assert any("is an output" in e and "Traceback" in e for e in bed.errors())
        with pytest.raises(FMICallException, match=ERROR):
            bed.fmu.doStep(0.0, -1.0)  # a negative step: fmi2Error, logged
        with pytest.raises(FMICallException, match=ERROR):
            bed.set(**{"lid.voltage": float("nan")})  # fmi2Error, logged, ignored
        assert any("is not finite" in e for e in bed.errors())
        bed.set(**{"lid.voltage": 0.01})
        bed.step(1e-3)  # the instance lives on
        assert math.isfinite(bed["lid.current"])
    finally:
        bed.close()


def test_wrapper_is_the_patched_one(fmu_path):
    """The FMU carries GranuCond's pythonfmu binary (fmu_src/wrapper), not the stock one."""
    import zipfile

    with zipfile.ZipFile(fmu_path) as z:
        assert z.read("resources/granucond_wrapper.txt").decode().startswith("patched")


@pytest.mark.parametrize("t, h, says", [
    (math.nan, 1e-3, "currentCommunicationPoint = nan s is not a finite time"),
    (1e-3, math.nan, "communicationStepSize = nan s"),
    (1e-3, -1e-3, "communicationStepSize = -0.001 s"),
    (1e-3, 0.0, "communicationStepSize = 0.0 s"),
    (1e-3, math.inf, "communicationStepSize = inf s"),
    (0.0, 1e-3, "currentCommunicationPoint = 0.0 s goes back: the last step ended at 0.001 s"),
    (5e-4, 1e-3, "currentCommunicationPoint = 0.0005 s goes back"),
    (3e-3, 1e-3, "currentCommunicationPoint = 0.003 s skips ahead: the last step ended at 0.001"),
])
def test_do_step_refuses_a_step_it_cannot_make(fmu_path, scenes, t, h, says):
    """FMI 2.0 co-simulation: h finite and > 0, and each step starts where the last one ended
    (enforced, to 2e-12 max(1 s, |t|)); otherwise fmi2Error with the value in the log, and the
    FMU unchanged: the right step then proceeds as if the wrong one had not been asked."""
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scenes["heat"]))
        bed.step(1e-3)
        before = bed.reals()
        with pytest.raises(FMICallException, match=ERROR):
            bed.fmu.doStep(t, h)
        assert says in bed.errors()[-1], bed.errors()
        same(before, bed.reals())  # nothing moved
        bed.step(1e-3)  # from 1e-3: accepted
        assert bed["temperature_mean"] > before["temperature_mean"]
    finally:
        bed.close()


def test_after_terminate_only_get_is_allowed(fmu_path, scenes):
    """FMI 2.0: after fmi2Terminate the outputs can be read (the final values); a step or a set
    is fmi2Error, logged."""
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scenes["plain"]))
        bed.step(1e-3)
        i = bed["lid.current"]
        bed.fmu.terminate()
        with pytest.raises(FMICallException, match=ERROR):
            bed.fmu.doStep(1e-3, 1e-3)
        assert "the FMU is terminated" in bed.errors()[-1]
        with pytest.raises(FMICallException, match=ERROR):
            bed.set(**{"lid.voltage": 0.02})
        assert "'lid.voltage' = [0.02] refused: the FMU is terminated" in bed.errors()[-1]
        assert bed["lid.current"] == i  # get: allowed, the final value
        with pytest.raises(FMICallException, match=ERROR):
            bed.fmu.terminate()
    finally:
        bed.fmu.freeInstance()


# --- a small dynamic bed (DEM) ------------------------------------------------------------------
def test_dynamic_bed_steps_resolves_and_rolls_back(fmu_path, tmp_path):
    scene = testing.dynamic_scene_toml(tmp_path / "dyn.toml")
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scene))
        assert bed.errors() == []
        z0, solves0 = bed["lid.z"], bed["solves"]
        assert math.isfinite(bed["lid.fz"])  # the DEM gives mesh forces
        h = 2e-6
        bed.step(h)
        s = bed.fmu.getFMUstate()
        t_saved = bed.time
        bed.step(h)
        after = bed.reals()
        assert bed["solves"] > solves0  # the particles moved: re-solved
        assert after["lid.z"] != z0  # the lid moves
        bed.fmu.setFMUstate(s)
        bed.time = t_saved
        bed.step(h)
        same(after, bed.reals())  # DEM, network and electric state rolled back
        bed.fmu.freeFMUstate(s)
    finally:
        bed.close()


def test_build_for_a_current_electrode_scene(tmp_path):
    """`granucond fmu build --scene FILE`: the variables follow the scene's electrodes (a current
    electrode: its current in, its voltage out)."""
    from granucond_fmu import cli
    from fmpy.validation import validate_fmu

    scene = ROOT / "examples" / "seed_current" / "scene.toml"
    out = tmp_path / "Current.fmu"
    assert cli.main(["fmu", "build", "--scene", str(scene), "-o", str(out)]) == 0
    assert validate_fmu(str(out)) == []
    v = {x.name: x for x in fmpy.read_model_description(str(out)).modelVariables}
    assert v["lid.current"].causality == "input" and v["lid.voltage"].causality == "output"
    assert v["floor.voltage"].causality == "input"
    bed = testing.Slave(out, "current")
    try:
        bed.init()  # scene_file defaults to the build scene
        assert bed.errors() == []
        i = bed["lid.current"]
        bed.set(**{"lid.current": 2 * i})
        bed.step(1e-3)
        Y = bed["Y_lid_lid"]
        assert bed["lid.voltage"] * Y == pytest.approx(2 * i, rel=1e-6)  # floor at 0 V
    finally:
        bed.close()


# --- the README's fmpy snippet and the C host of examples/c_host --------------------------------
def _readme_block(path, lang, must_contain):
    """The fenced `lang` code block of the Markdown file `path` that contains must_contain."""
    import re

    blocks = re.findall(rf"```{lang}\n(.*?)```", path.read_text(encoding="utf-8"), flags=re.S)
    hits = [b for b in blocks if must_contain in b]
    assert len(hits) == 1, f"{path.name}: {len(hits)} {lang} blocks with {must_contain!r}"
    return hits[0]


def test_readme_fmpy_snippet_runs_as_written(fmu_path, tmp_path, monkeypatch, capsys):
    """The README's five-line fmpy snippet, its text taken from README.md, runs on the session's
    FMU (copied to ./GranuCond.fmu, as `granucond fmu build` writes it) and prints a row per
    communication point with the bed's resistance."""
    import shutil

    code = _readme_block(ROOT / "README.md", "python", 'simulate_fmu("GranuCond.fmu"')
    assert len(code.strip().splitlines()) == 5
    shutil.copy(fmu_path, tmp_path / "GranuCond.fmu")
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 13 and all(ln.startswith("t = ") for ln in lines)
    assert lines[-1].startswith("t = 0.12 s")
    R = [float(ln.split("R_bed ")[1].split(" Ohm")[0]) for ln in lines]
    assert all(math.isfinite(r) and r > 0 for r in R)  # the static bed conducts at once


def test_c_host_example_builds_and_runs(fmu_path, tmp_path):
    """examples/c_host: built and run with the commands of its README on the session's FMU, from
    a copy of the repository's layout; it prints the same lid current as fmpy's host, and leaves
    nothing but examples/c_host/out/ (git-ignored) behind."""
    import shutil
    import subprocess

    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc) on this machine")
    here = ROOT / "examples" / "c_host"
    script = _readme_block(here / "README.md", "bash", "c_host.c")
    lines = [ln.split("#")[0].rstrip() for ln in script.splitlines()
             if not ln.startswith("granucond fmu build")]  # the session's FMU stands for it
    (tmp_path / "examples" / "c_host").mkdir(parents=True)
    shutil.copy(here / "c_host.c", tmp_path / "examples" / "c_host" / "c_host.c")
    out = tmp_path / "examples" / "c_host" / "out"
    out.mkdir()
    shutil.copy(fmu_path, out / "GranuCond.fmu")
    r = subprocess.run(["bash", "-e", "-c", "\n".join(lines)], cwd=tmp_path, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["examples"]  # nothing in the root
    assert {"c_host", "GranuCond", "GranuCond.fmu"} <= {p.name for p in out.iterdir()}
    rows = r.stdout.splitlines()
    assert rows[0].startswith("time [s],lid.voltage [V],lid.current [A]")
    table = np.array([[float(x) for x in row.split(",")] for row in rows[1:]])
    # the host's clock, a sum of 12 steps, printed %.10g: <= 5e-10 relative, within approx's 1e-6
    assert table.shape == (13, 4) and table[-1, 0] == pytest.approx(0.12)
    bed = testing.Slave(fmu_path, "c_host_reference")
    try:
        bed.init()  # the build scene, as the C host runs it
        # the same FMU, scene and calls in another process, printed with %.17g: the same
        # arithmetic (1e-12 = 4500 eps leaves room for a BLAS of another summation order)
        assert table[0, 2] == pytest.approx(bed["lid.current"], rel=1e-12)
    finally:
        bed.close()


def test_the_librarys_notes_on_loading_reach_the_fmi_logger(tmp_path):
    """A scene whose particles are a LAMMPS dump of two frames: the library notes which frame it
    took (logger "granucond"); in the FMU that note is a message of the FMI logger (status ok),
    as the CLI prints it on stderr, and no error is logged."""
    from granucond_fmu.gallery import periodic_bcc_slab
    from tests.scene.test_particles_lammps import dump_text, write_scene

    gal, _ = periodic_bcc_slab(3, 2, 3)
    x, r = gal.particles.x, gal.particles.radius
    lo, hi = np.array(gal.box["box_lo"]), np.array(gal.box["box_hi"])
    scene = write_scene(tmp_path, dump_text(x + [1e-5, 0, 0], r, lo, hi, step=0)
                        + dump_text(x, r, lo, hi, step=500))
    fmu = testing.build_once(tmp_path / "fmu", str(scene))
    s = testing.Slave(fmu, instance_name="notes")
    try:
        s.init(scene_file=str(scene))
        s.step(1e-3)
        notes = [m for status, m in s.messages if status == 0 and "timestep 500" in m]
        assert notes and "(the last of 2 frames)" in notes[0], s.messages
        assert not s.errors()
    finally:
        s.close()


def test_a_heated_moving_bed_gives_the_same_outputs_however_the_host_steps(fmu_path, tmp_path):
    """The small copper bed with heat transfer, its lid oscillating on the packing (every chunk
    of 50 DEM steps re-solves), stepped to the same time in one doStep and in 37 doSteps (not
    commensurate with the DEM step: most end inside one): every output is the same to the bit,
    the temperatures included. The DEM does not see the cut; the communication points' solves
    are reported and feed no heat, so the heat sources change at the same grid times in both
    (resolve.py); the direct solver makes each solve the same floating-point operations."""
    text = testing.static_scene_toml(tmp_path / "heated.toml", heat=True).read_text()
    text = text.replace('voltage = 0.01\n', 'voltage = 0.01\n\n[mesh.motion]\nkind = "oscillation"\n'
                        'direction = [0.0, 0.0, -1.0]\namplitude = 2e-7\nfrequency = 200.0\n', 1)
    text = text.replace('enable_electric_heating = "yes"\n',
                        'enable_electric_heating = "yes"\nskin_distance = 1e-12\n', 1)
    text += '\n[simulation]\nduration = 1.0\ntimestep = "auto"\ngravity = [0.0, 0.0, 0.0]\n'
    scene = tmp_path / "heated_moving.toml"
    scene.write_text(text)
    outs = []
    for n in (1, 37):
        bed = testing.Slave(fmu_path)
        try:
            bed.init(scene_file=str(scene))
            t_end = 2e-4
            for k in range(1, n + 1):
                bed.fmu.doStep(currentCommunicationPoint=t_end * (k - 1) / n,
                               communicationStepSize=t_end * k / n - t_end * (k - 1) / n)
            assert bed.errors() == []
            outs.append((bed.reals(), bed["solves"]))
        finally:
            bed.close()
    (one, solves_one), (cut, solves_cut) = outs
    assert solves_cut > solves_one  # the 37 points were solved (and reported)
    assert one["temperature_max"] > 293.15  # it heats
    assert {k: (one[k], cut[k]) for k in one if not one[k] == cut[k]} == {}
