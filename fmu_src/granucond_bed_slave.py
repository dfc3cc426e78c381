"""GranuCond's FMI 2.0 co-simulation slave (pythonfmu): a `Simulation` behind FMI variables.

Everything but the FMI 2.0 names is `BedCore`'s (granucond_bed_core.py, shared with the FMI 3.0
slave granucond_bed_slave3.py: life cycle, checks, stepping, FMU states): this class registers one
pythonfmu variable per entry of the variable table that build.py wrote for the build scene
(granucond_bed_layout.json in the FMU resources: parameters, one input and one output per
electrode mesh, the port conductances Y_a_b, probes) and gives the per-step set/get fast paths.

Errors: pythonfmu 0.7 turns a Python exception into fmi2Fatal and releases the Python instance, so
no exception leaves this class. Every FMI call catches, logs the reason (with the traceback where
there is one) through the FMI logger with status error, and the FMU's binary (GranuCond's patched
pythonfmu wrapper, fmu_src/wrapper) returns the worst status logged during the call: fmi2Error.
With pythonfmu's stock binary (an FMU built without a C++ compiler) the same messages are logged,
but the statuses are fmi2Discard (do_step) and fmi2OK.
"""

from __future__ import annotations

import weakref

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Integer, Real, String

try:  # in the FMU: beside this script in its resources (on sys.path)
    from granucond_bed_core import BedCore
except ModuleNotFoundError:  # in a checkout or an installed fmu_src
    from fmu_src.granucond_bed_core import BedCore

_TYPES = {"Real": Real, "Integer": Integer, "String": String}

if locals() is not globals():
    # Executed a second time by the *stock* pythonfmu 0.7 binary (an FMU built without a C++
    # compiler; build.py puts the patched one in the FMU otherwise): its findClass runs this
    # script again with this module's dict as globals and then releases that dict, a borrowed
    # reference, so every instantiation leaves the dict one reference short and it is freed
    # while the module and its functions still use it (heap corruption at exit). Take the
    # reference it will drop (fmu_src/wrapper/README.md).
    import ctypes

    ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))


class GranuCondBedFMU(BedCore, Fmi2Slave):
    Status = Fmi2Status
    PRINTF_LOG = True  # pythonfmu 0.7: the message is the FMI 2.0 logger's printf format
    author = "GranuCond"
    description = ("DC current and Joule heating through the contact network of a granular bed "
                   "(GranuCond); electrode voltages/currents in, the other of each pair, port "
                   "conductances, conductance, resistance, power, temperatures and forces out. "
                   "Binary for Linux x86-64 only; see documentation/index.html")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "GranuCond"
        self.init_core()
        # the variables' getters and setters reach the instance through a weak reference: with
        # `self` in them the instance was a reference cycle, which fmi2FreeInstance does not free,
        # so the Simulation outlived it until a garbage collection, at worst the interpreter's
        # finalization (BedCore._release)
        me = weakref.ref(self)
        for vr, v in enumerate(self.spec):
            kw = dict(causality=Fmi2Causality[v["causality"]],
                      variability=Fmi2Variability[v["variability"]],
                      description=v.get("description"))
            if v.get("initial"):
                kw["initial"] = Fmi2Initial[v["initial"]]
            self.register_variable(_TYPES[v["type"]](
                v["name"], **kw, getter=(lambda vr=vr: me().values[vr]),
                setter=(lambda x, vr=vr: me().set_scalar(vr, x))), nested=False)

    def set_real(self, vrs, values):
        # the fast path of a co-simulation step: Real inputs within their declared [min, max]
        # (finite bounds: NaN and inf fail the comparison); anything else goes through
        # _set_many's checks and messages
        try:
            if self.fast_paths and not self.terminated and len(vrs) == len(values):
                lo, hi = self.lo, self.hi
                if len(vrs) == 1:  # the usual case: one input a call
                    vr, x = vrs[0], float(values[0])
                    if vr in self._real_inputs and lo[vr] <= x <= hi[vr]:
                        self.values[vr] = x
                        self.is_set.add(vr)
                        self.dirty = True
                        return
                elif self._real_inputs.issuperset(vrs):
                    xs = [float(x) for x in values]
                    if all(lo[vr] <= x <= hi[vr] for vr, x in zip(vrs, xs)):
                        vals = self.values
                        for vr, x in zip(vrs, xs):
                            vals[vr] = x
                        self.is_set.update(vrs)
                        self.dirty = True
                        return
        except Exception:  # noqa: BLE001, S110 (not numbers: _set_many says what is wrong)
            pass
        self._set_many(vrs, values, "Real")

    def set_integer(self, vrs, values):
        self._set_many(vrs, values, "Integer")

    def set_string(self, vrs, values):
        self._set_many(vrs, values, "String")

    def set_boolean(self, vrs, values):
        self._error("set_boolean: this FMU has no Boolean variables")

    def get_real(self, vrs):
        if not self.dirty and self.fast_paths and self._reals.issuperset(vrs):  # per step
            vals = self.values
            return [vals[vr] for vr in vrs]
        return self._get_many(vrs, "Real", float)

    def get_integer(self, vrs):
        return self._get_many(vrs, "Integer", int)

    def get_string(self, vrs):
        return self._get_many(vrs, "String", str)

    def get_boolean(self, vrs):
        self._error("get_boolean: this FMU has no Boolean variables")
        return [False for _ in vrs]

