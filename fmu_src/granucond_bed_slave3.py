"""GranuCond's FMI 3.0 co-simulation slave (pythonfmu3): the FMI 2.0 slave's `BedCore` behind
FMI 3.0 variables, the electrodes' ports and Y as arrays.

The computing is `BedCore`'s (granucond_bed_core.py), the same code as the FMI 2.0 slave's, on the
same scalar values; this class only maps FMI 3.0 variables onto them: the groups of
variables3.fmi3_variables that build.py wrote into the variable table (table["fmi3"]), each a
list of scalar value references (an array: one per element, row-major). The structural
parameters (the arrays' sizes) are fixed by the build scene: a host that sets another value is
refused (logged, status error).

Errors with pythonfmu3's stock binary (no GranuCond patches): do_step returns its status itself
(Fmi3StepResult: the worst status logged during the call, so fmi3Error when a step is refused or
fails); the other calls log the error with status error but their FMI function returns fmi3OK
(a refused input keeps its old value). pythonfmu3 0.3.4's fmi3EnterInitializationMode does not
pass startTime on: the FMU's time starts at 0 s.
"""

from __future__ import annotations

import weakref

from pythonfmu3 import Fmi3Slave
from pythonfmu3.default_experiment import DefaultExperiment
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Status, Fmi3Variability
from pythonfmu3.fmi3slave import Fmi3StepResult
from pythonfmu3.variables import Dimension, Float64, Int32, String, UInt64

try:  # in the FMU: beside this script in its resources (on sys.path)
    from granucond_bed_core import BedCore
except ModuleNotFoundError:  # in a checkout or an installed fmu_src
    from fmu_src.granucond_bed_core import BedCore

STRUCTURAL_TYPE = "UInt64"  # the structural parameters' type (variables3.STRUCTURAL)
_TYPES = {"Float64": Float64, "Int32": Int32, "UInt64": UInt64, "String": String}
_SCALAR = {"Float64": "Real", "Int32": "Integer", "String": "String"}  # the table's type names


class GranuCondBed3FMU(BedCore, Fmi3Slave):
    Status = Fmi3Status
    PRINTF_LOG = False  # pythonfmu3 passes the message to the FMI 3.0 logger as it is
    FMI, FMI_PREFIX = "FMI 3.0", "fmi3"
    # (pythonfmu3's stock fmi3ExitInitializationMode returns fmi3OK whatever the slave logged)
    FAILED_INIT = "every later do_step returns fmi3Error"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "GranuCond3"
        self.author = "GranuCond"
        self.description = (
            "DC current and Joule heating through the contact network of a granular bed "
            "(GranuCond), FMI 3.0: electrode voltages/currents in and out as arrays, the port "
            "conductance matrix Y, conductance, resistance, power, temperatures and forces out. "
            "Binary for Linux x86-64 only; see documentation/index.html")
        self.worst = Fmi3Status.ok  # the worst status logged during the current do_step
        self.init_core()
        ex = self.layout.get("default_experiment") or {}
        self.default_experiment = DefaultExperiment(ex.get("startTime"), ex.get("stopTime"),
                                                    ex.get("stepSize"))
        self.groups = list(self.layout["fmi3"])
        # FMI 3.0 value reference -> the scalar value references it holds
        self.slots = [[self.index[n] for n in g["slots"]] for g in self.groups]
        vr_of = {g["name"]: vr for vr, g in enumerate(self.groups)}
        self.vr_time = vr_of["time"]
        for vr, g in enumerate(self.groups):
            kw = dict(causality=Fmi3Causality[g["causality"]],
                      variability=Fmi3Variability[g["variability"]],
                      description=g.get("description"))
            if g.get("initial"):
                kw["initial"] = Fmi3Initial[g["initial"]]
            if g.get("dims"):
                kw["dimensions"] = [Dimension(valueReference=str(vr_of[d])) for d in g["dims"]]
            if g["type"] == "Float64" and g.get("unit"):
                kw["unit"] = g["unit"]
            if g["type"] == STRUCTURAL_TYPE:
                kw["start"] = int(g["start"])
            var = _TYPES[g["type"]](g["name"], **kw)
            self.register_variable(var, nested=False)
            # (the getters are pythonfmu3's way to the start values in modelDescription.xml)
            var.getter = self._getter(vr, g)
            var.setter = None
            # pythonfmu3 numbers the variables in registration order: the group's index
            assert var.value_reference == vr, (var.name, var.value_reference, vr)

    def _getter(self, vr: int, g: dict):
        """The pythonfmu3 getter of variable vr, through a weak reference (as the FMI 2.0
        slave's: no reference cycle keeps a freed instance's Simulation alive)."""
        if g["type"] == STRUCTURAL_TYPE:
            return lambda n=int(g["start"]): n
        me = weakref.ref(self)
        if g["causality"] == "independent":
            return lambda: me().time_now()
        slots = self.slots[vr]
        if g.get("dims"):
            return lambda: [me().values[s] for s in slots]
        return lambda: me().values[slots[0]]

    def log(self, msg, status=None, category=None, debug=None):
        status = Fmi3Status.ok if status is None else status
        if status > self.worst:
            self.worst = status
        super().log(msg, status, category, debug)

    # --- values ------------------------------------------------------------------------------
    def _scalars(self, vrs, fmi3_type: str) -> list:
        """The scalar value references of FMI 3.0 value references of one type (TypeError
        naming one of another type or unknown)."""
        out = []
        for vr in vrs:
            if not 0 <= vr < len(self.groups) or self.groups[vr]["type"] != fmi3_type:
                what = repr(self.groups[vr]["name"]) if 0 <= vr < len(self.groups) else "unknown"
                raise TypeError(f"value reference {vr} ({what}) is not a {fmi3_type}")
            out += self.slots[vr]
        return out

    def _set3(self, vrs, values, fmi3_type: str) -> None:
        try:
            scalars = self._scalars(vrs, fmi3_type)
            if len(scalars) != len(values):
                raise ValueError(f"set {fmi3_type} of value references {list(vrs)}: "
                                 f"{len(values)} values for {len(scalars)} elements")
        except Exception as e:  # noqa: BLE001 (no exception may reach pythonfmu3)
            self._error(f"set {fmi3_type}", e)
            return
        self._set_many(scalars, list(values), _SCALAR[fmi3_type])

    def _get3(self, vrs, fmi3_type: str, conv):
        try:
            scalars = self._scalars(vrs, fmi3_type)
        except Exception as e:  # noqa: BLE001
            self._error(f"get {fmi3_type}", e)
            return []
        return self._get_many(scalars, _SCALAR[fmi3_type], conv)

    def time_now(self) -> float:
        """The independent variable time [s]: the end of the last step (the start time before
        the first)."""
        return self.start_time + (self.sim.time if self.sim is not None else 0.0)

    def set_float64(self, vrs, values):
        if self.vr_time in vrs:
            self._error("set 'time' refused: the independent variable is not set by a host")
            return
        self._set3(vrs, values, "Float64")

    def get_float64(self, vrs):
        if self.vr_time not in vrs:
            return self._get3(vrs, "Float64", float)
        out = []
        for vr in vrs:  # (time has no slot: it is the Simulation's)
            out += [self.time_now()] if vr == self.vr_time else self._get3([vr], "Float64", float)
        return out

    def set_int32(self, vrs, values):
        self._set3(vrs, values, "Int32")

    def get_int32(self, vrs):
        return self._get3(vrs, "Int32", int)

    def set_string(self, vrs, values):
        self._set3(vrs, values, "String")

    def get_string(self, vrs):
        return self._get3(vrs, "String", str)

    def set_uint64(self, vrs, values):
        # only the structural parameters are UInt64, and the build scene fixes them
        for vr, x in zip(vrs, values):
            g = self.groups[vr] if 0 <= vr < len(self.groups) else None
            n = getattr(x, "value", x)
            if g is None or g["type"] != STRUCTURAL_TYPE or int(n) != int(g["start"]):
                name = repr(g["name"]) if g else f"value reference {vr}"
                self._error(f"set {name} = {n!r} refused: the array sizes are those of the "
                            "build scene (build an FMU for another scene with `granucond fmu "
                            "build --fmi 3 --scene FILE`)")

    def get_uint64(self, vrs):
        import ctypes

        out = []
        for vr in vrs:
            if 0 <= vr < len(self.groups) and self.groups[vr]["type"] == STRUCTURAL_TYPE:
                out.append(ctypes.c_uint64(int(self.groups[vr]["start"])))
            else:
                self._error(f"get UInt64: value reference {vr} is not a UInt64")
                out.append(ctypes.c_uint64(0))
        return out

    def set_boolean(self, vrs, values):
        self._error("set_boolean: this FMU has no Boolean variables")

    def get_boolean(self, vrs):
        self._error("get_boolean: this FMU has no Boolean variables")
        return [False for _ in vrs]

    # --- stepping ----------------------------------------------------------------------------
    def do_step(self, current_time, step_size):
        """BedCore.do_step, its status returned to the host (the worst logged during the
        step; fmi3Error when the step is refused or fails)."""
        self.worst = Fmi3Status.ok
        ok = super().do_step(current_time, step_size)
        status = self.worst if ok else max(self.worst, Fmi3Status.error)
        return Fmi3StepResult(status=Fmi3Status(status))

