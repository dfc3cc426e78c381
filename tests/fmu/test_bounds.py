"""Every output of GranuCond.fmu is finite and within the [min, max] its modelDescription.xml
declares, at every communication point (read from the XML, not from build.py's table); inputs
beyond their range and crafted FMU states are refused with fmi2Error, the instance usable after.

The beds: the session's static bed FMU on its heat scene and its plain scene (no heat transfer:
temperatures 0 K), on the small dynamic bed (DEM forces), and the default scene's FMU,
whose bed is open for its first milliseconds (the spheres are still falling)."""

from __future__ import annotations

import math
import zipfile
from xml.etree import ElementTree as ET

import pytest

pytest.importorskip("pythonfmu")
fmpy = pytest.importorskip("fmpy")

from fmpy.fmi1 import FMICallException  # noqa: E402

from tests.support import testing  # noqa: E402

ERROR = r"failed with status 3 \(error\)"  # fmpy's message for fmi2Error
R_OPEN = 1e30  # [Ohm] build.R_OPEN: electric_resistance of an open bed


def declared(fmu) -> dict:
    """{output name: (min, max)} of the FMU's modelDescription.xml (absent bounds: +-inf)."""
    root = ET.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
    out = {}
    for sv in root.find("ModelVariables"):
        if sv.get("causality") == "output":
            t = sv[0]
            out[sv.get("name")] = (float(t.get("min", "-inf")), float(t.get("max", "inf")))
    return out


def check_outputs(bed, bounds: dict, where: str) -> dict:
    """The outputs of bed, each asserted finite and within its declared bounds."""
    vals = {n: (bed[n]) for n in bounds}
    for n, x in vals.items():
        lo, hi = bounds[n]
        assert math.isfinite(x) and lo <= x <= hi, (where, n, x, lo, hi)
    return vals


@pytest.mark.parametrize("scene", ["heat", "plain"])
def test_static_bed_outputs_are_finite_and_in_range(fmu_path, scenes, scene):
    """Several steps at 10 mV, 0 V and -20 mV: every output in range; R = 1/G is the network's
    (the same at 0 V, where (V_a - V_b)/I_a is 0/0) and equals (V_lid - V_floor)/I_lid at
    10 mV to 1e-12 (the port relation is linear: rounding only); static bed: forces 0 N; without
    heat transfer: temperatures 0 K."""
    bounds = declared(fmu_path)
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scenes[scene]))
        first = check_outputs(bed, bounds, "init")
        g = first["electric_conductance"]
        # R is the slave's 1.0 / G: the same one rounding here, so equal to the last bit
        assert g > 0.0 and first["electric_resistance"] == 1.0 / g
        # a few roundings each (I = Y u, R = 1 / G, G and Y from one port relation): ~4 eps;
        # 1e-12 = 4500 eps still catches a G taken from another state than the current
        assert 0.01 / first["lid.current"] == pytest.approx(first["electric_resistance"],
                                                            rel=1e-12)
        assert first["electric_conductance"] == pytest.approx(
            -first["Y_lid_floor"], rel=1e-12)  # as above
        assert first["lid.fz"] == 0.0 and first["floor.fx"] == 0.0
        if scene == "plain":
            assert first["temperature_mean"] == 0.0 == first["temperature_max"]
        else:
            # the mean of equal 293.15 K rounds by ~9 eps/2 of it (pairwise sum): 3e-13 K
            assert first["temperature_mean"] >= 293.15 - 1e-9
        for k, v in enumerate((0.01, 0.0, 0.0, -0.02, 0.01)):
            bed.set(**{"lid.voltage": v})
            bed.step(1e-3)
            now = check_outputs(bed, bounds, f"step {k} at {v} V")
            # no rho(T) in either scene (temperature coefficient 0): the network and its port
            # relation are kept, R is the same 1 / G (measured: equal to the bit, heat or not);
            # 1e-15 allows one rounding more (4.5 eps)
            assert now["electric_resistance"] == pytest.approx(first["electric_resistance"],
                                                               rel=1e-15)
        assert bed.errors() == []
    finally:
        bed.close()


def test_dynamic_bed_outputs_are_finite_and_in_range(fmu_path, tmp_path):
    """The small DEM bed (lid oscillating): forces from the DEM, every output in range at
    every step."""
    bounds = declared(fmu_path)
    scene = testing.dynamic_scene_toml(tmp_path / "dyn.toml")
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scene))
        check_outputs(bed, bounds, "init")
        for k in range(4):
            bed.step(2e-6)
            out = check_outputs(bed, bounds, f"step {k}")
        assert out["lid.fz"] != 0.0  # the packing pushes on the lid
        assert bed.errors() == []
    finally:
        bed.close()


def test_default_scene_fmu_outputs_are_finite_and_in_range(tmp_path):
    """The default scene's FMU (the compaction die): its spheres fall for the first ms, so the
    bed is open: G = 0, R = R_OPEN; every output in range at each of a few steps."""
    fmu = testing.build_once(tmp_path)
    bounds = declared(fmu)
    bed = testing.Slave(fmu)
    try:
        bed.init()
        for k in range(3):
            out = check_outputs(bed, bounds, f"step {k}")
            bed.step(1e-3)
        assert out["electric_conductance"] == 0.0 and out["electric_resistance"] == R_OPEN
        assert out["lid.current"] == 0.0
        assert bed.errors() == []
    finally:
        bed.close()


def test_an_input_beyond_its_range_is_refused(fmu_path, scenes):
    """setReal of 1e300 V (lid.voltage is declared within +-1e6 V): fmi2Error naming the variable
    and the value; the input keeps its value and the instance steps on."""
    bounds = declared(fmu_path)
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scenes["plain"]))
        before = bed["lid.current"]
        for many in (False, True):
            with pytest.raises(FMICallException, match=ERROR):
                if many:
                    bed.fmu.setReal([bed.vr("floor.voltage"), bed.vr("lid.voltage")],
                                    [0.0, 1e300])
                else:
                    bed.fmu.setReal([bed.vr("lid.voltage")], [1e300])
            assert "'lid.voltage' = 1e+300 V is outside its range [-1e+06, 1e+06]" in \
                bed.errors()[-1]
        assert bed["lid.voltage"] == 0.01
        bed.step(1e-3)
        # the same voltage: the same current, to rounding (another path of the port relation)
        assert check_outputs(bed, bounds, "after")["lid.current"] == pytest.approx(before,
                                                                                   rel=1e-12)
    finally:
        bed.close()


def crafted(blob: bytes, change) -> bytes:
    """The serialized FMU state blob with change(the fmu entry of its header, the header's
    Simulation entry) applied."""
    from granucond_fmu.io import state_file

    header, arrays = state_file.loads(blob)
    extra = state_file.from_plain(header["extra"])
    change(extra["fmu"], header["sim"])
    header = {k: v for k, v in header.items() if k not in ("format", "version")}
    header["extra"] = state_file.plain(extra)
    return state_file.dumps(header, arrays)


def test_crafted_states_with_nan_are_refused(fmu_path, scenes):
    """A serialized state whose start time or input (the slave's or the Simulation's) is NaN:
    setFMUstate is fmi2Error naming it;
    the instance keeps its state (the next step is that of an untouched instance) and a good
    state still restores."""
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(scenes["plain"]))
        bed.step(1e-3)
        s = bed.fmu.getFMUstate()
        blob = bed.fmu.serializeFMUstate(s)
        names = [v.name for v in bed.md.modelVariables]
        vr = bed.vr("lid.voltage")
        assert names.index("lid.voltage") == vr  # the table's order is the value references'

        def nan_time(f, sim):
            f["start_time"] = math.nan

        def nan_input(f, sim):
            f["values"][vr] = math.nan

        def nan_simulation_input(f, sim):
            sim["values"][1] = math.nan

        for change, says in ((nan_time, "start time nan s is not finite"),
                             (nan_input, "input 'lid.voltage' = nan is not finite"),
                             (nan_simulation_input, "sim.values[1] = nan: the value of electrode")):
            bad = bed.fmu.deSerializeFMUstate(crafted(bytes(blob), change))
            with pytest.raises(FMICallException, match=ERROR):
                bed.fmu.setFMUstate(bad)
            bed.fmu.freeFMUstate(bad)
            assert says in bed.errors()[-1]
        bed.step(1e-3)  # from where it was: t = 1 ms
        want = bed.reals()
        bed.fmu.setFMUstate(s)
        bed.time = 1e-3
        bed.step(1e-3)
        assert bed.reals() == want
        with pytest.raises(FMICallException, match=ERROR):  # the time check is on
            bed.fmu.doStep(5.0, 1e-3)
        bed.fmu.freeFMUstate(s)
    finally:
        bed.close()
