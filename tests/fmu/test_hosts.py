"""GranuCond.fmu in other hosts: libcosimpy (libcosim, a C++ master on the FMI Library) alone and
coupled to a second pythonfmu FMU, and the fmpy co-simulation example (two FMUs, one process)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")

from tests.support import ROOT, testing  # noqa: E402
NS = 1_000_000_000  # libcosim counts time in nanoseconds


@pytest.fixture(scope="session")
def source_fmu(tmp_path_factory):
    from pythonfmu import FmuBuilder

    return Path(FmuBuilder.build_FMU(
        ROOT / "examples" / "cosim" / "granucond_example_power_electronics.py",
        dest=tmp_path_factory.mktemp("source") / "PowerElectronics.fmu"))


def _vrs(path):
    from fmpy import read_model_description

    return {v.name: v.valueReference for v in read_model_description(str(path)).modelVariables}


def _libcosim():
    return pytest.importorskip("libcosimpy.CosimExecution")


def test_libcosim_steps_the_bed(fmu_path, heat_scene):
    _libcosim()
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    vr = _vrs(fmu_path)
    ex = CosimExecution.from_step_size(step_size=NS // 1000)
    bed = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu_path), instance_name="bed"))
    ex.string_initial_value(bed, vr["scene_file"], str(heat_scene))
    ex.real_initial_value(bed, vr["lid.voltage"], 0.02)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.simulate_until(10 * NS // 1000)
    names = ["lid.current", "floor.current", "Y_lid_lid", "electric_resistance",
             "temperature_mean", "joule_power"]
    got = dict(zip(names, obs.last_real_values(bed, [vr[n] for n in names])))
    # I = Y u of the port relation, and I_floor = -I_lid by Tellegen's two-electrode current:
    # a rounding or two; 1e-9 (the rho(T)-free bed never re-solves) catches a stale or lost value
    assert got["lid.current"] == pytest.approx(got["Y_lid_lid"] * 0.02, rel=1e-9)
    assert got["floor.current"] == pytest.approx(-got["lid.current"], rel=1e-9)
    assert got["temperature_mean"] > 293.15
    # P = V I: at worst the network solver's tolerance (hypre_convergence_tolerance 1e-7); the
    # direct solve of this bed meets it to rounding
    assert got["joule_power"] == pytest.approx(0.02 * got["lid.current"], rel=1e-7)


def test_libcosim_capacitor_discharges_through_the_bed(fmu_path, source_fmu, heat_scene):
    _libcosim()
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    vb, vs = _vrs(fmu_path), _vrs(source_fmu)
    h = 5e-4
    ex = CosimExecution.from_step_size(step_size=int(h * NS))
    bed = ex.add_local_slave(CosimLocalSlave(fmu_path=str(fmu_path), instance_name="bed"))
    src = ex.add_local_slave(CosimLocalSlave(fmu_path=str(source_fmu), instance_name="bank"))
    ex.string_initial_value(bed, vb["scene_file"], str(heat_scene))
    ex.real_initial_value(bed, vb["lid.voltage"], 0.0)
    C, V0, Rs = 500.0, 0.2, 2e-5
    ex.integer_initial_value(src, vs["mode"], 0)
    for name, x in (("C", C), ("V0", V0), ("R_series", Rs)):
        ex.real_initial_value(src, vs[name], x)
    ex.connect_real_variables(src, vs["V"], bed, vb["lid.voltage"])
    ex.connect_real_variables(bed, vb["lid.current"], src, vs["I"])
    ex.connect_real_variables(bed, vb["Y_lid_lid"], src, vs["G"])
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    t_end = 0.02
    assert ex.simulate_until(int(round(t_end / h)) * int(h * NS))
    Vc, E = obs.last_real_values(src, [vs["V_c"], vs["E"]])
    G, T = obs.last_real_values(bed, [vb["Y_lid_lid"], vb["temperature_mean"]])
    # the implicit discharge: V_c = V0 exp(-t G' / C), G' = G / (1 + Rs G) (G constant: static bed;
    # the first step runs before G reaches the bank, so allow one step of slack)
    g = G / (1 + Rs * G)
    assert V0 * math.exp(-t_end * g / C) <= Vc <= V0 * math.exp(-(t_end - h) * g / C) * 1.0001
    assert 0 < E < 0.5 * C * (V0 ** 2 - Vc ** 2)  # the series resistance takes its share
    assert T > 293.15  # the bed heats


def test_fmpy_example_two_fmus_in_one_process(fmu_path, source_fmu):
    sys.path.insert(0, str(ROOT / "examples" / "cosim"))
    try:
        import run_cosim
    finally:
        sys.path.remove(str(ROOT / "examples" / "cosim"))
    rows = run_cosim.cosimulate(fmu_path, source_fmu, 0, 0.01, 5e-4, C=500.0, V0=0.2,
                                R_series=2e-5)
    assert all(b < a for a, b in zip(rows["V_c"], rows["V_c"][1:]))  # the charge drains
    assert all(b < a for a, b in zip(rows["I"], rows["I"][1:]))
    assert rows["T_mean"][-1] > rows["T_mean"][0]
    pwm = run_cosim.cosimulate(fmu_path, source_fmu, 1, 0.01, 2.5e-4, V_pwm=0.05, f_pwm=200.0,
                               duty=0.3, R_series=2e-5)
    on = [v for v in pwm["V"] if v > 0]
    assert on and len(on) < len(pwm["V"])  # the source switches
