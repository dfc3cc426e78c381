"""What GranuCond's FMI 2.0 and FMI 3.0 co-simulation slaves share: a `Simulation` behind a
table of scalar FMI variables (no pythonfmu import here: each slave brings its own).

`BedCore` holds one `granucond_fmu.simulation.Simulation(scene, want_ports=True)` and maps the
scalar variables of the table that build.py wrote for the build scene (granucond_bed_layout.json
in the FMU resources: parameters, one input and one output per electrode mesh, the port
conductances Y_a_b, probes) onto its public methods; it contains no physics (outputs,
superposition, parameter checks and temperature statistics are the Simulation's and the scene's).
A slave mixes it in before its pythonfmu base class, sets `Status` (the FMI status enum of its
pythonfmu: both number ok..fatal 0..4) and `PRINTF_LOG` (pythonfmu 0.7 passes a message as the
FMI 2.0 logger's printf format, pythonfmu3's FMI 3.0 logger takes it as it is), calls
`init_core()` in its constructor and registers its FMI variables onto the scalar value
references: one each (granucond_bed_slave.py, FMI 2.0) or several an array (granucond_bed_slave3.py,
FMI 3.0). Both FMUs therefore compute every output by the same code.

Life cycle: `init_core` only reads the table (pythonfmu instantiates the class at build time);
exit_initialization_mode loads the scene (parameter scene_file; empty: the build scene, its copy
in resources/scene/ for a --scene FMU, else the built-in default scene `gallery.default_scene()`),
checks it against the table, applies the parameters and inputs and initializes the Simulation (the
first network solve). do_step(t, h) is `Simulation.step(t + h, inputs)` with the inputs held,
which chooses the cheapest sufficient path itself (on an unchanged static network the port
relation alone, O(k^2)) and returns what changed; a get after a set is
`Simulation.outputs(inputs)`. Only the Simulation's public API is used (the list in
granucond_fmu/simulation/simulation.py; tests/fmu/test_slave_public_api.py checks it). Inputs are
checked (finite, within their declared min/max) once, when they are set. Every output is finite
and within its declared range: what does not exist in a run has the value its description names
(an open bed's R = R_OPEN, 0 N forces without DEM, 0 K without heat transfer), and `_guard`
clips, with a logged error, anything else beyond a bound.

Errors: no exception leaves these methods (pythonfmu turns one into a fatal status and releases
the Python instance). Every call catches, logs the reason (with the traceback where there is one)
through the FMI logger with status error; what the host then sees is the binary's business (the
slaves' docstrings). do_step also returns False; get calls return NaN for what failed; a failed
initialization makes every later do_step an error. do_step refuses (the value named in the log) a
time that is not finite, a step size that is not finite and > 0, a time that is not the end of
the last step (steps follow each other; roll back with an FMU state), and any step or set after
terminate (get stays allowed).
"""

from __future__ import annotations

import gc
import hashlib
import json
import logging
import math
import os
import shutil
import sys
import time
import traceback
import weakref
from pathlib import Path

LAYOUT_NAME = "granucond_bed_layout.json"
_INF = math.inf


def _import_package(resources: str | None) -> str:
    """Import granucond_fmu, preferring a stable copy of the bundled package.

    numba caches its compiled kernels beside the sources; the FMU's resources are extracted to a
    new temporary folder by most hosts, so the bundled package would compile on every start. The
    bundled sources are therefore copied once to a folder named by their content hash under
    $GRANUCOND_FMU_CACHE (default ~/.cache/granucond/fmu) and imported from there. A package that
    the host process has already imported is used as it is."""
    note = ""
    if "granucond_fmu" in sys.modules:
        return f"granucond_fmu was imported by the host process ({sys.modules['granucond_fmu']!r})"
    bundled = Path(resources) / "granucond_fmu" if resources else None
    if bundled is not None and bundled.is_dir():
        try:
            files = sorted(p for p in bundled.rglob("*") if p.is_file()
                           and "__pycache__" not in p.parts)
            h = hashlib.sha256()
            for p in files:
                h.update(str(p.relative_to(bundled)).encode())
                h.update(p.read_bytes())
            base = Path(os.environ.get("GRANUCOND_FMU_CACHE")
                        or Path.home() / ".cache" / "granucond" / "fmu")
            home = base / h.hexdigest()[:16]
            if not (home / "granucond_fmu" / "__init__.py").is_file():
                tmp = base / f".{h.hexdigest()[:16]}.{os.getpid()}"
                shutil.rmtree(tmp, ignore_errors=True)
                shutil.copytree(bundled, tmp / "granucond_fmu")
                try:
                    tmp.rename(home)
                except OSError:  # another process was first
                    shutil.rmtree(tmp, ignore_errors=True)
            sys.path.insert(0, str(home))
        except OSError as e:  # not writable: import the bundled package (resources, sys.path[0])
            note = f"numba cache: {e}; using the bundled package"
    import granucond_fmu  # noqa: F401  (the import is the point: it binds the package found above)

    return note


class FmiNotes(logging.Handler):
    """The library's notes as messages of an instance's FMI logger (status ok), through a weak
    reference (the handler must not keep the instance alive)."""

    def __init__(self, slave):
        super().__init__()
        self.slave = weakref.ref(slave)

    def emit(self, record):
        slave = self.slave()
        if slave is not None:
            slave.log(record.getMessage(), slave.Status.ok)



class BedCore:
    """The FMI-independent part of GranuCond's slaves (module docstring): the variables' values by
    scalar value reference (`values`, `spec`, `index`), their checks, the Simulation's life
    cycle, stepping and FMU states."""

    # False on an instance: none of the per-step fast paths (set/get/do_step, the heat sources by
    # their quadratic form), the generic checked path instead (the benchmark's before/after and
    # the tests' reference; the outputs agree)
    fast_paths = True
    Status = None  # the slave's FMI status enum (ok, warning, discard, error, fatal = 0..4)
    PRINTF_LOG = True  # the FMI logger takes the message as a printf format ('%' doubled)
    # the slave's FMI version, as its messages name it and its functions
    FMI, FMI_PREFIX = "FMI 2.0", "fmi2"
    FAILED_INIT = "exitInitializationMode and every later do_step return fmi2Error"

    def init_core(self):
        """Read the variable table from the resources (build.py's granucond_bed_layout.json) and
        set every value to its start (NaN for an output without one); no Simulation yet."""
        self.layout = json.loads((Path(self.resources) / LAYOUT_NAME).read_text())
        self.electrodes = list(self.layout["electrodes"])
        self.kinds = list(self.layout["kinds"])
        self.spec = list(self.layout["variables"])
        self.values = []  # by value reference
        self.index = {}
        for vr, v in enumerate(self.spec):
            if v["type"] == "String":
                start = v.get("start", "")
            elif "start" in v:
                start = v["start"]
            else:
                start = math.nan if v["type"] == "Real" else 0
            self.values.append(start)
            self.index[v["name"]] = vr
        self.input_vr = [self.index[f"{m}.{'voltage' if k == 'voltage' else 'current'}"]
                         for m, k in zip(self.electrodes, self.kinds)]
        self.output_vr = [self.index[f"{m}.{'current' if k == 'voltage' else 'voltage'}"]
                          for m, k in zip(self.electrodes, self.kinds)]
        self.vr_power = self.index["joule_power"]
        # value references by type and causality, for the per-step set/get fast paths
        self._reals = frozenset(vr for vr, v in enumerate(self.spec) if v["type"] == "Real")
        self._real_inputs = frozenset(vr for vr in self._reals
                                      if self.spec[vr]["causality"] == "input")
        self.vr_resistance = self.index["electric_resistance"]
        self.vr_conductance = self.index["electric_conductance"]
        # [min, max] of every Real and Integer that declares them (inputs refused beyond them,
        # outputs checked within them: _guard)
        self.lo = {vr: float(v["min"]) for vr, v in enumerate(self.spec) if "min" in v}
        self.hi = {vr: float(v["max"]) for vr, v in enumerate(self.spec) if "max" in v}
        # the port conductance pair whose negative is the bed conductance (two electrodes)
        self.vr_pair = ((self.index[f"Y_{self.electrodes[0]}_{self.electrodes[1]}"],
                         self.index[f"Y_{self.electrodes[1]}_{self.electrodes[0]}"])
                        if len(self.electrodes) == 2 else None)
        self.r_open = float(self.spec[self.vr_resistance]["max"])
        self.vr_temperature = (self.index["temperature_mean"], self.index["temperature_max"])
        self.is_set = set()  # value references the host has set
        self.sim = None
        self.imported = False  # granucond_fmu imported (see _import_package)
        self.start_time = 0.0
        self.failed = None  # the error message of a failed initialization
        self.dirty = False  # inputs changed since the outputs were computed
        self.out_dir = None
        self._probe_file = None
        self._probe_cols = None  # the columns of probes.csv, fixed by its first row
        self.terminated = False  # terminate was called: no step, no set

    # --- errors ------------------------------------------------------------------------------
    def log(self, msg, status=None, category=None, debug=None):
        """The FMI logger (status None: ok). pythonfmu 0.7 passes the message as the FMI 2.0
        logger's printf format, so there every '%' is doubled (a traceback may hold one)."""
        text = str(msg).replace("%", "%%") if self.PRINTF_LOG else str(msg)
        super().log(text, self.Status.ok if status is None else status, category)

    def _error(self, where: str, exc: BaseException | None = None) -> None:
        text = "".join(traceback.format_exception(exc)) if exc is not None else ""
        self.log(f"GranuCond {where}: {exc}\n{text}" if exc is not None else f"GranuCond {where}",
                 self.Status.error)

    # --- values ------------------------------------------------------------------------------
    def set_scalar(self, vr: int, value) -> None:
        """Set the scalar variable vr (a host's set: checked, ValueError naming what is refused)."""
        v = self.spec[vr]
        if v["causality"] == "output":
            raise ValueError(f"{v['name']!r} is an output and cannot be set")
        if v["causality"] == "parameter" and self.sim is not None:
            raise ValueError(f"parameter {v['name']!r} is fixed after initialization")
        if v["type"] == "Real":
            value = float(value)
            if v["causality"] == "input" and not math.isfinite(value):
                raise ValueError(f"input {v['name']!r} = {value!r} is not finite (ignored)")
            if not self.lo.get(vr, -_INF) <= value <= self.hi.get(vr, _INF):
                raise ValueError(f"{v['causality']} {v['name']!r} = {value!r} {v.get('unit', '')}"
                                 f" is outside its range [{self.lo.get(vr, -_INF):g}, "
                                 f"{self.hi.get(vr, _INF):g}] (ignored: it keeps "
                                 f"{self.values[vr]!r})")
        self.values[vr] = value
        self.is_set.add(vr)
        if v["causality"] == "input":
            self.dirty = True

    def _set_many(self, vrs, values, kind: str) -> None:
        try:
            if self.terminated:
                names = ", ".join(repr(self.spec[vr]["name"]) if 0 <= vr < len(self.spec)
                                  else str(vr) for vr in vrs)
                raise RuntimeError(f"set {names} = {list(values)!r} refused: the FMU is "
                                   f"terminated ({self.FMI} allows only get* after "
                                   f"{self.FMI_PREFIX}Terminate)")
            for vr, x in zip(vrs, values):
                if self.spec[vr]["type"] != kind:
                    raise TypeError(f"value reference {vr} ({self.spec[vr]['name']!r}) is not "
                                    f"a {kind}")
                self.set_scalar(vr, x)
        except Exception as e:  # noqa: BLE001 (no exception may reach pythonfmu)
            self._error(f"set {kind}", e)

    def _get_many(self, vrs, kind: str, conv):
        try:
            if self.dirty and self.sim is not None:
                self._refresh()
            return [conv(self.values[vr]) for vr in vrs]
        except Exception as e:  # noqa: BLE001
            self._error(f"get {kind}", e)
            bad = {"Real": math.nan, "Integer": 0, "String": ""}[kind]
            out = []
            for vr in vrs:
                try:
                    out.append(conv(self.values[vr]))
                except Exception:  # noqa: BLE001
                    out.append(bad)
            return out

    def _param(self, name):
        return self.values[self.index[name]]

    # --- initialization ----------------------------------------------------------------------
    def _refuse_after_terminate(self, call: str) -> None:
        if self.terminated:
            raise RuntimeError(f"{call} refused: the FMU is terminated ({self.FMI_PREFIX}Reset "
                               "or a new instance starts again)")

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self._refuse_after_terminate("setup_experiment")
            self.start_time = float(start_time or 0.0)
        except Exception as e:  # noqa: BLE001
            self._error("setup_experiment", e)

    def enter_initialization_mode(self):
        try:
            self._refuse_after_terminate("enter_initialization_mode")
        except Exception as e:  # noqa: BLE001
            self._error("enter_initialization_mode", e)

    def exit_initialization_mode(self):
        if self.terminated:
            self._error("exit_initialization_mode refused: the FMU is terminated")
            return
        try:
            self._initialize()
        except Exception as e:  # noqa: BLE001
            self.failed = f"initialization failed: {e}"
            self.sim = None
            self._error(f"initialization failed ({self.FAILED_INIT})", e)

    def _import(self):
        """Import granucond_fmu once per instance (see _import_package)."""
        if self.imported:
            return
        note = _import_package(self.resources)
        self.imported = True
        if note:
            self.log(f"GranuCond: {note}", self.Status.ok)

    def _new_simulation(self):
        """_make_simulation, with the library's notes while the scene loads (logger "granucond":
        what a dump file gave, spheres moved into a periodic box) passed to the FMI logger."""
        from granucond_fmu.errors import LOG

        handler = FmiNotes(self)
        level = LOG.level
        LOG.addHandler(handler)
        if LOG.getEffectiveLevel() > logging.INFO:
            LOG.setLevel(logging.INFO)
        try:
            return self._make_simulation()
        finally:
            LOG.removeHandler(handler)
            LOG.setLevel(level)

    def _make_simulation(self):
        """The Simulation of the parameters (not initialized): the scene of scene_file, checked
        against the FMU's electrodes; parameters and inputs set by the host applied, the inputs
        the host left alone showing the scene's own values."""
        from granucond_fmu.errors import SceneError
        from granucond_fmu.gallery import default_scene
        from granucond_fmu.scene import load_scene
        from granucond_fmu.simulation import Simulation

        path = str(self._param("scene_file") or "").strip()
        if path and not Path(path).is_file():
            raise SceneError(f"parameter scene_file: {path!r} is not a file (give a scene TOML, "
                             "or empty for this FMU's build scene)", key="scene_file",
                             value=path)
        bundled = self.layout.get("bundled_scene")
        if not path and bundled:  # the build scene's copy in the resources (build.py)
            path = str(Path(self.resources) / bundled)
            if not Path(path).is_file():
                raise SceneError(f"the FMU's bundled scene {path!r} is missing (the FMU archive "
                                 "is incomplete: build it again)", key="scene_file", value=path)
        scene = load_scene(path) if path else default_scene()
        if scene.conductivity.solver == "petsc":
            # the FMU keeps MPI out of its host's process: petsc4py would initialise MPI there
            raise SceneError(f"scene {path!r}: solver = 'petsc' is not available in the FMU (it "
                             "would load MPI into the host's process); use 'auto' or 'cg_amg' "
                             "here, and petsc with `granucond solve`", key="solver",
                             value="petsc")
        sim = Simulation(scene, want_ports=True)
        ids = sim.electrode_ids
        kinds = [sim.electrode_kind(m) for m in ids]
        if ids != self.electrodes or kinds != self.kinds:
            have = ", ".join(f"{m} ({k})" for m, k in zip(ids, kinds)) or "none"
            want = ", ".join(f"{m} ({k})" for m, k in zip(self.electrodes, self.kinds))
            raise SceneError(f"scene {path or '<built-in default scene>'!r} has the electrodes "
                             f"{have}, but this FMU was built for {want}: build an FMU for this "
                             "scene with `granucond fmu build --scene FILE`",
                             key="scene_file", value=path)
        # the parameters change the scene before the Simulation's first network build
        vr = self.index["main_material.specificElectricalResistance"]
        if vr in self.is_set:
            scene.override_material(scene.main_material(),
                                    specificElectricalResistance=float(self.values[vr]))
        vr = self.index["hypre_convergence_tolerance"]
        if vr in self.is_set:
            scene.override_conductivity(hypre_convergence_tolerance=float(self.values[vr]))
        sim.set_electrodes([float(self.values[vr]) if vr in self.is_set else float(own)
                            for vr, own in zip(self.input_vr, sim.values)])
        for vr, x in zip(self.input_vr, sim.values):
            self.values[vr] = float(x)
        return sim

    def _initialize(self):
        if self.sim is not None:  # a state was set during initialization mode
            return
        self._import()
        t0 = time.perf_counter()
        sim = self._new_simulation()
        out = str(self._param("output_folder") or "").strip()
        sim.initialize()
        self.sim = sim
        scene = sim.scene
        self._open_output(out)
        self.dirty = True
        self._write_row(self._refresh(full=True).row)
        import granucond_fmu

        self.log(f"GranuCond: initialized in {time.perf_counter() - t0:.2f} s (package "
                 f"{Path(granucond_fmu.__file__).parent}, {len(scene.particles.radius)} "
                 f"particles, electrodes {', '.join(self.electrodes)})", self.Status.ok)

    # --- outputs -----------------------------------------------------------------------------
    def _inputs(self) -> list:
        return [float(self.values[vr]) for vr in self.input_vr]

    def _full(self) -> bool:
        """The host wants the full state every step: a probes.csv row (output folder)."""
        return self.out_dir is not None

    def _sync(self):
        """Bring the Simulation's full state up to the inputs (a no-op when it holds them)."""
        self.sim.set_electrodes(self._inputs())

    def _refresh(self, full: bool = False):
        """The outputs for the inputs at the time reached (Simulation.outputs chooses the path);
        returns them (Simulation.StepOutputs)."""
        out = self.sim.outputs(self._inputs() if self.dirty else None, full or self._full(),
                               self.fast_paths)
        self._apply(out)
        return out

    def _apply(self, out):
        """Map a Simulation.StepOutputs onto the FMU's variables (None fields: unchanged)."""
        vals = self.values
        changed = []
        if out.ports is not None:
            y, _, _, power, _ = out.ports  # (R: from the port conductances below)
            for vr, ym in zip(self.output_vr, y):
                vals[vr] = ym
            vals[self.vr_power] = power
            changed += self.output_vr
            changed.append(self.vr_power)
        if out.temperatures is not None:
            vals[self.vr_temperature[0]], vals[self.vr_temperature[1]] = out.temperatures
            changed += self.vr_temperature
        row = out.row
        if row is not None:
            changed += self._apply_row(row)
        if out.Y is not None:
            for a, ma in enumerate(self.electrodes):
                for b, mb in enumerate(self.electrodes):
                    vals[self.index[f"Y_{ma}_{mb}"]] = float(out.Y[a, b])
                    changed.append(self.index[f"Y_{ma}_{mb}"])
        if out.Y is not None or row is not None:
            self._apply_conductance()
            changed += (self.vr_conductance, self.vr_resistance)
        self.dirty = False
        self._guard(changed)

    def _apply_row(self, row: dict) -> list:
        """The probes.csv row's values onto the variables, what does not exist in this run as
        the values the descriptions name (0 K without heat transfer, 0 N without DEM, 0 for a
        residual before any solve); returns the value references set."""
        vals, index = self.values, self.index
        for mid in self.electrodes:
            vals[index[f"{mid}.voltage"]] = row[f"{mid}.voltage"]
            vals[index[f"{mid}.current"]] = row[f"{mid}.current"]
        vals[index["joule_power"]] = row["joule_power"]
        for name in ("temperature_mean", "temperature_max", "residual"):
            x = row[name]
            vals[index[name]] = 0.0 if math.isnan(x) else x
        vals[index["solves"]] = int(row["solves"])
        for mid in self.layout["meshes"]:  # a mesh of the build scene absent here: 0
            for c in ("fx", "fy", "fz", "z"):
                x = row.get(f"{mid}.{c}", 0.0)
                vals[index[f"{mid}.{c}"]] = 0.0 if math.isnan(x) else x
        return [index[n] for n in ("joule_power", "temperature_mean", "temperature_max",
                                   "residual", "solves")] + [
            index[f"{m}.{c}"] for m in self.layout["meshes"] for c in ("fx", "fy", "fz", "z")] + [
            index[f"{m}.{q}"] for m in self.electrodes for q in ("voltage", "current")]

    def _apply_conductance(self) -> None:
        """electric_conductance G [S] of a two-electrode bed from the port conductances (G =
        -Y_ab, the mean of the two off-diagonal entries: a property of the network, defined at
        0 V too; 0 when open) and electric_resistance 1/G [Ohm], R_OPEN (the declared maximum)
        when G = 0 or the scene has not exactly two electrodes."""
        vals = self.values
        g = 0.0
        if self.vr_pair is not None:
            g = -0.5 * (vals[self.vr_pair[0]] + vals[self.vr_pair[1]])
            g = g if g > 0.0 else 0.0  # (NaN: 0, the guard's business)
        vals[self.vr_conductance] = g
        vals[self.vr_resistance] = 1.0 / g if g > 1.0 / self.r_open else self.r_open

    def _guard(self, vrs) -> None:
        """Every output set is finite and within its declared [min, max]: one that is not is
        logged with status error (fmi2Error: the value is named) and set to the nearest bound
        (NaN: to the bound nearer 0), so that a get never returns a value outside the range."""
        vals, lo, hi = self.values, self.lo, self.hi
        for vr in vrs:
            x = vals[vr]
            if lo[vr] <= x <= hi[vr]:
                continue
            if math.isnan(x):
                y = min(max(0.0, lo[vr]), hi[vr])
            else:
                y = lo[vr] if x < lo[vr] else hi[vr]
            v = self.spec[vr]
            self.log(f"GranuCond: output {v['name']!r} = {x!r} {v.get('unit', '')} is outside "
                     f"its range [{lo[vr]:g}, {hi[vr]:g}]: set to {y!r}", self.Status.error)
            vals[vr] = int(y) if v["type"] == "Integer" else y

    # --- output folder -----------------------------------------------------------------------
    def _open_output(self, folder: str):
        if not folder:
            self.out_dir = None
            return
        self.out_dir = Path(folder)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._probe_file = open(self.out_dir / "probes.csv", "w", encoding="utf-8")
        self._probe_cols = None

    def _write_row(self, row: dict | None):
        """The probes.csv row of the Simulation's row (the full outputs of the step)."""
        if self.out_dir is None or self._probe_file is None or row is None:
            return
        row = dict(row, time=self.sim.time + self.start_time)
        if self._probe_cols is None:
            self._probe_cols = list(row)
            self._probe_file.write(",".join(self._probe_cols) + "\n")
        self._probe_file.write(",".join(f"{row[c]:.17g}" for c in self._probe_cols) + "\n")
        self._probe_file.flush()

    def _close_output(self):
        if self._probe_file is not None:
            self._probe_file.close()
            self._probe_file = None
        if self.out_dir is not None and self.sim is not None and self.sim.result is not None:
            from granucond_fmu.io.outputs import write_particles

            self._sync()
            write_particles(self.out_dir / "particles.csv", self.sim.scene, self.sim.result)

    # --- stepping ----------------------------------------------------------------------------
    def _refuse_step(self, t: float, h: float) -> str | None:
        """Why do_step(t, h) cannot be made (None: it can). FMI 2.0 co-simulation: h > 0, and t
        is the end of the last step (the start time before the first, the saved time after a
        set FMU state), within twice the Simulation's time resolution, 2e-12 max(1 s, |t|)."""
        if self.terminated:
            return (f"the FMU is terminated (after {self.FMI_PREFIX}Terminate only get*, FMU "
                    "states, reset and freeInstance are allowed)")
        if self.sim is None:
            return "the FMU is not initialized" + (f" ({self.failed})" if self.failed else "")
        if not math.isfinite(t):
            return f"currentCommunicationPoint = {t!r} s is not a finite time"
        if not (math.isfinite(h) and h > 0.0):
            return f"communicationStepSize = {h!r} s: give a finite step size > 0"
        expected = self.start_time + self.sim.time
        if abs(t - expected) > 2e-12 * max(1.0, abs(expected)):
            way = "goes back" if t < expected else "skips ahead"
            return (f"currentCommunicationPoint = {t!r} s {way}: the last step ended at "
                    f"{expected!r} s ({self.FMI}: a step starts where the last one ended; roll "
                    "back with an FMU state)")
        return None

    def do_step(self, current_time, step_size):
        # the per-step fast path: a step that starts exactly where the last one ended (so t is
        # finite and in order) with a finite step size > 0 (NaN fails both comparisons) goes
        # straight to Simulation.step, which chooses the cheapest sufficient path itself;
        # everything else, refusals included, takes the checked path below
        s = self.sim
        try:
            # (a terminated instance has no Simulation: terminate released it)
            if s is not None and current_time == self.start_time + s.time and 0.0 < step_size < _INF:
                t, h = current_time, step_size
            else:
                t, h = float(current_time), float(step_size)
                why = self._refuse_step(t, h)
                if why is not None:
                    self.log(f"GranuCond do_step(t={current_time!r}, h={step_size!r}) refused: "
                             f"{why}", self.Status.error)
                    return False
                s = self.sim
            full = self.out_dir is not None  # (self._full(), spelled out: every step)
            out = s.step(t + h - self.start_time, self._inputs() if self.dirty else None, full,
                         self.fast_paths)
            if out is not s.UNCHANGED:
                self._apply(out)
            if full:
                self._write_row(out.row)
            return True
        except Exception as e:  # noqa: BLE001
            self._error(f"do_step(t={current_time!r}, h={step_size!r})", e)
            return False

    def terminate(self):
        try:
            if self.terminated:
                raise RuntimeError("the FMU is terminated already")
            self.terminated = True
            if self.dirty and self.sim is not None:
                self._refresh()  # the outputs a host may still get (FMI 2.0)
            self._close_output()
        except Exception as e:  # noqa: BLE001
            self._error("terminate", e)
        finally:
            self._release()

    def _release(self):
        """Free the Simulation now (numba arrays, factorisations, scipy and CHOLMOD objects) and
        collect its garbage while the interpreter is whole: left to the interpreter's
        finalization, freeing it there corrupted the heap (README of fmu_src/wrapper)."""
        self.sim = None
        gc.collect()

    def __del__(self):
        # fmi2FreeInstance without fmi2Terminate: release here (the instance is freed at once:
        # no reference cycle, see __init__)
        if getattr(self, "sim", None) is not None:
            self._release()

    # --- FMU state ---------------------------------------------------------------------------
    def _get_fmu_state(self):
        """The whole state as bytes of GranuCond's data-only state format (io/state_file.py: an
        .npz of arrays with a JSON header, no pickle): the Simulation's get_state() (particles,
        network, electric and thermal state) with the slave's variables (every value, which ones
        the host set, the start time) in the header's "fmu" entry."""
        try:
            self._import()
            from granucond_fmu.io import state_file

            if self.sim is not None:
                self._sync()
            fmu = {"values": list(self.values), "is_set": sorted(self.is_set),
                   "start_time": float(self.start_time), "failed": self.failed,
                   "dirty": bool(self.dirty), "names": [v["name"] for v in self.spec]}
            if self.sim is not None:
                return self.sim.get_state(extra={"fmu": fmu})
            return state_file.dumps({"scene": None, "sim": None,
                                     "extra": state_file.plain({"fmu": fmu})}, {})
        except Exception as e:  # noqa: BLE001
            self._error("get FMU state", e)
            return b""

    def _set_fmu_state(self, state):
        """Restore bytes of _get_fmu_state. Bytes that are not such a state (another scene or
        FMU, another version, truncated, corrupt, a pickle) are refused with a logged error
        (status error) and the instance is left as it was; nothing in them is executed."""
        try:
            self._import()
            from granucond_fmu.io import state_file

            blob = bytes(state or b"")
            if not blob:
                raise ValueError("empty FMU state (its get failed: see the log)")
            header, _ = state_file.loads(blob, "FMU state")
            extra = state_file.from_plain(header.get("extra"))
            fmu = extra.get("fmu") if isinstance(extra, dict) else None
            names = [v["name"] for v in self.spec]
            if not isinstance(fmu, dict) or fmu.get("names") != names:
                raise ValueError("the FMU state is of another GranuCond FMU (its variables "
                                 "differ) or not of an FMU")
            values = fmu.get("values")
            is_set = fmu.get("is_set")
            if (not isinstance(values, list) or len(values) != len(names)
                    or not isinstance(is_set, list)
                    or not all(isinstance(k, int) and 0 <= k < len(names) for k in is_set)
                    or not isinstance(fmu.get("start_time"), (int, float))):
                raise ValueError("the FMU state's variables are malformed")
            self._check_state_values(values, fmu["start_time"], header.get("sim") is not None)
            sim = self.sim
            if header.get("sim") is not None:
                if sim is None:  # a fresh instance: rebuild the scene, no solve
                    sim = self._new_simulation()
                sim.set_state(blob, source="FMU state")
            else:
                sim = None
            opened = self.sim is None and sim is not None
            self.values = list(values)
            self.is_set = set(is_set)
            self.start_time = float(fmu["start_time"])
            self.failed = fmu.get("failed") if isinstance(fmu.get("failed"), str) else None
            self.sim = sim
            if opened:
                self._open_output(str(self._param("output_folder") or "").strip())
            self.dirty = bool(fmu.get("dirty"))
        except ValueError as e:  # bytes that are not a state of this FMU: refused, one line
            self.log(f"GranuCond set FMU state: refused: {e}", self.Status.error)
        except Exception as e:  # noqa: BLE001
            self._error("set FMU state", e)

    def _check_state_values(self, values: list, start_time, initialized: bool) -> None:
        """ValueError naming the first value of a saved state that this FMU would not accept
        from a host: a start time that is not finite (it would switch off do_step's time check),
        a value of the wrong type, a Real input or parameter that is not finite or outside its
        declared [min, max] (as set_real refuses it), and, in the state of an initialized
        instance, an output outside them (as _guard keeps them; before initialization the
        outputs are NaN, not computed)."""
        if (isinstance(start_time, bool) or not isinstance(start_time, (int, float))
                or not math.isfinite(start_time)):
            raise ValueError(f"the FMU state's start time {start_time!r} s is not finite")
        for vr, (v, x) in enumerate(zip(self.spec, values)):
            kind = v["type"]
            number = isinstance(x, (int, float)) and not isinstance(x, bool)
            if not (isinstance(x, str) if kind == "String" else number
                    and (kind == "Real" or isinstance(x, int))):
                raise ValueError(f"the FMU state's {v['name']!r} = {x!r} is not a {kind}")
            if kind == "String" or (v["causality"] == "output" and not initialized):
                continue
            lo, hi = self.lo.get(vr, -_INF), self.hi.get(vr, _INF)
            if not (math.isfinite(x) and lo <= x <= hi):
                raise ValueError(f"the FMU state's {v['causality']} {v['name']!r} = {x!r} is "
                                 f"not finite or outside its range [{lo:g}, {hi:g}]")

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return state if isinstance(state, bytes) else bytes(state or b"")

    @staticmethod
    def _fmu_state_from_bytes(state: bytes):
        return bytes(state)
