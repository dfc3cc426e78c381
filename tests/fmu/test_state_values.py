"""The FMU's serialized state is checked by value (simulation/saved_state.py, through the slave's
setFMUstate): a state of the small static bed with heat transfer whose shapes are valid but whose
temperatures are -50 K, whose time is 1e300 s or whose header is nested 100 000 deep is fmi2Error
naming the field and its value, and the instance keeps its own state: the next step gives the
outputs of a step from the state it had, to the last bit. Before: the -50 K state was accepted
(probes at -48.6 K), the deep header was a RecursionError traceback in the log."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pythonfmu")
pytest.importorskip("fmpy")

from fmpy.fmi1 import FMICallException  # noqa: E402

from tests.support import deep, redump, testing  # noqa: E402

ERROR = r"failed with status 3 \(error\)"  # fmpy's message for fmi2Error


def cold(a):
    a["heat/T"] = np.full_like(a["heat/T"], -50.0)


CASES = [
    (lambda b: redump(b, arrays=cold), "FMU state: heat/T[0] = -50.0: not a temperature [K] > 0"),
    (lambda b: redump(b, lambda h: h["sim"].update(time=1e300)),
     "FMU state: sim.time = 1e+300: not the heat transfer's clock, sim.heat.time = 0.001 s"),
    (lambda b: redump(b, lambda h: h["sim"].update(time=math.nan)),
     "FMU state: sim.time = nan: the Simulation's time [s] is not a finite number >= 0"),
    (deep, "FMU state: __header__ nesting depth = 100001: deeper than the 64 levels"),
]


def test_states_with_bad_values_are_refused_and_the_instance_steps_on(fmu_path, heat_scene):
    bed = testing.Slave(fmu_path)
    try:
        bed.init(scene_file=str(heat_scene))
        bed.step(1e-3)
        s = bed.fmu.getFMUstate()
        blob = bytes(bed.fmu.serializeFMUstate(s))
        for edit, says in CASES:
            bad = bed.fmu.deSerializeFMUstate(edit(blob))
            n = len(bed.errors())
            with pytest.raises(FMICallException, match=ERROR):
                bed.fmu.setFMUstate(bad)
            bed.fmu.freeFMUstate(bad)
            assert len(bed.errors()) == n + 1, bed.errors()
            last = bed.errors()[-1]
            assert says in last and "Traceback" not in last and len(last.splitlines()) == 1, last
        bed.step(1e-3)  # from where it was, t = 1 ms, as if no state had been offered
        after = bed.reals()
        bed.fmu.setFMUstate(s)
        bed.time = 1e-3
        bed.step(1e-3)
        again = bed.reals()
        assert after.keys() == again.keys()
        for k in after:  # the same outputs to the last bit (NaN where both are NaN)
            assert after[k] == again[k] or (math.isnan(after[k]) and math.isnan(again[k])), k
        assert 200.0 < after["temperature_mean"] < 400.0  # the bed's 293 K, not -50 K
        bed.fmu.freeFMUstate(s)
    finally:
        bed.close()
