"""Run a SPICE netlist in ngspice and read the operating point at full double precision.

Two runners, one result type (`SpiceResult`: node potentials [V] and voltage-source branch currents
[A] by lower-case name, plus the wall time [s] and what ngspice printed):

    run_shared(text)   ngspice as a shared library (libngspice.so.0) through PySpice 1.5's
                       NgSpiceShared; the vectors are read from ngspice's memory (float64)
    run_batch(text)    `ngspice -b -r FILE` in a subprocess; the binary rawfile (float64) is parsed
                       by `read_rawfile`
    run(text, runner="auto")   the shared library when PySpice can load it, else the batch runner

Transients with EXTERNAL sources (spice/transient.py, the co-simulation of spice/cosim.py) use the
same shared instance: `shared_instance()` creates it with SendData on and routes PySpice's
GetVSRCData/GetISRCData/SendData callbacks to `_Shared.external`, a handler present only while
such a transient runs (otherwise external sources read 0 and accepted points are ignored).

Results are never read from ngspice's `print` output: it has 6 significant digits, which would make
every comparison below 1e-6 meaningless.

Quirks of PySpice 1.5 with Debian's ngspice 39, and how they are handled here:

1. PySpice looks for `libngspice.so` (the unversioned name of the -dev package); Debian's runtime
   package `libngspice0` ships only `libngspice.so.0`. `shared_library_path()` sets
   `NgSpiceShared.LIBRARY_PATH` to NGSPICE_LIBRARY_PATH if set, else to the first libngspice.so.0 /
   libngspice.so found in the usual library directories.
2. PySpice treats every stderr line that does not start with `Warning:` as fatal and raises
   NgSpiceCommandError. ngspice writes informational lines there too -- `Note: No compatibility mode
   selected!`, and the `Note: Starting dynamic gmin stepping` / `Note: ... completed` lines of its
   convergence aids (the load-time note is harmless in stock PySpice, whose flag is cleared before
   `run`; the notes printed during `run` abort it). `_Shared._send_char` replaces PySpice's
   callback: `Warning:` and `Note:` lines are kept (in `SpiceResult.messages`) but not fatal; any
   other stderr line, or a stdout line containing "error", makes the run fail with a `SpiceError`
   that quotes it.
   The lines of ngspice's gmin/source stepping ("Trying gmin = ...", "Supplies reduced ...") are
   progress, not errors, either. But a run whose messages say "singular matrix", "... stepping
   failed" or "Transient op" is refused (strict=True, both runners): ngspice then returns an answer
   with its 1e-12 S gmin shunts (or a transient pseudo operating point) in it -- measured here:
   a floating resistor pulls a 1 V node to 0.999999999999 V -- and exits 0. A resistor of 0 Ohm
   given without a value (ngspice: "Warning: r1: resistance to low, set to 1 mOhm") is refused the
   same way; an explicit `R1 a b 0` draws no message at all from ngspice 39 (it silently becomes
   1 mOhm), so `check_netlist` refuses it before the run.
3. PySpice's subprocess mode (NgSpiceSubprocess / the `ngspice-subprocess` simulator) parses
   ngspice's ASCII output, whose format changed by ngspice 39; it is not used. The batch runner here
   calls `ngspice -b` itself and reads the binary rawfile.

ngspice missing raises `SpiceNotInstalled` (a GranuCondError) that says how to install it.
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

from granucond_fmu.errors import GranuCondError

INSTALL_HINT = "install it with: apt-get install -y ngspice libngspice0"

# stderr lines that are progress or advice, not failure (PySpice 1.5 would abort on all but Warning:)
_BENIGN = ("Warning:", "Note:", "Trying gmin", "Supplies reduced")
# ...but these mean the operating point is not the plain linear solve: a node without a DC path
# (singular matrix), and ngspice's fallbacks then leave gmin shunts (1e-12 S to ground at every
# node) or a transient pseudo-operating point in the answer. Refused (strict=True).
_FATAL = ("singular matrix", "stepping failed", "Transient op", "timestep too small",
          "no convergence",
          # R = 0 (or a missing value): ngspice 39 says "resistance to low, set to 1 mOhm"
          "resistance to low", "resistance too low", "set to 1 mohm")

_LIB_DIRS = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib64", "/usr/lib",
             "/usr/local/lib")


class SpiceError(GranuCondError):
    """ngspice ran but failed (singular matrix, no convergence, a netlist it cannot parse)."""


class SpiceNotInstalled(SpiceError):
    """ngspice (binary or shared library) or PySpice is missing."""


@dataclass
class SpiceResult:
    """An operating point: potentials {node: V} (lower-case names, ground '0' not listed) and
    branch currents {source: A} of the voltage sources -- SPICE's sign: the current that flows into
    the source's + terminal from the circuit and through the source to its - terminal."""

    voltages: dict
    currents: dict
    seconds: float  # wall time of the ngspice run [s] (load + analysis + read-back)
    runner: str
    messages: list = field(default_factory=list)  # Note:/Warning: lines ngspice printed

    def potential(self, names) -> np.ndarray:
        """Potentials [V] of the given node names (ground '0' is 0 V; unknown names raise)."""
        v = self.voltages
        return np.array([0.0 if n == "0" else v[n.lower()] for n in names])


# --------------------------------------------------------------------------------------------------
# binary rawfile
# --------------------------------------------------------------------------------------------------
def read_rawfile(path):
    """Parse an ngspice rawfile (binary or ASCII) into a list of plots.

    Each plot: dict(title, plotname, flags, names [list of str, as written], types [list],
    data: ndarray (points, variables) float64, or complex128 when flags say complex)."""
    with open(path, "rb") as fh:
        blob = fh.read()
    plots = []
    pos = 0
    while pos < len(blob):
        head = {}
        names, types = [], []
        nvar = npts = None
        # header lines up to "Binary:" or "Values:"
        while True:
            end = blob.index(b"\n", pos)
            line = blob[pos:end].decode("latin-1")
            pos = end + 1
            if line.startswith("Variables:"):
                rest = line[len("Variables:"):].strip()
                lines = [rest] if rest else []
                while len(lines) < nvar:
                    end = blob.index(b"\n", pos)
                    lines.append(blob[pos:end].decode("latin-1"))
                    pos = end + 1
                for ln in lines:
                    parts = ln.split()
                    names.append(parts[1])
                    types.append(parts[2] if len(parts) > 2 else "")
                continue
            if line.startswith("Binary:") or line.startswith("Values:"):
                kind = line.split(":")[0]
                break
            key, _, val = line.partition(":")
            head[key.strip().lower()] = val.strip()
            if key.strip() == "No. Variables":
                nvar = int(val)
            elif key.strip() == "No. Points":
                npts = int(val)
        if nvar is None or npts is None:
            raise SpiceError(f"{path}: not an ngspice rawfile (no variable or point count)")
        cplx = "complex" in head.get("flags", "")
        if kind == "Binary":
            dt = np.complex128 if cplx else np.float64
            nbytes = npts * nvar * np.dtype(dt).itemsize
            if pos + nbytes > len(blob):
                raise SpiceError(f"{path}: rawfile truncated ({len(blob) - pos} of {nbytes} data "
                                 "bytes)")
            data = np.frombuffer(blob, dt, npts * nvar, pos).reshape(npts, nvar).copy()
            pos += nbytes
            # another plot may follow after a newline
            while pos < len(blob) and blob[pos:pos + 1] in (b"\n", b"\r"):
                pos += 1
        else:
            vals = []
            text_end = blob.find(b"Title:", pos)
            chunk = blob[pos: len(blob) if text_end < 0 else text_end].decode("latin-1").split()
            pos = len(blob) if text_end < 0 else text_end
            k = 0
            for _ in range(npts):
                k += 1  # point index
                for _v in range(nvar):
                    tok = chunk[k]
                    k += 1
                    vals.append(complex(*map(float, tok.split(","))) if cplx else float(tok))
            data = np.array(vals).reshape(npts, nvar)
        plots.append(dict(title=head.get("title", ""), plotname=head.get("plotname", ""),
                          flags=head.get("flags", ""), names=names, types=types, data=data))
    return plots


def check_messages(lines, runner, strict=True):
    bad = [ln.strip() for ln in lines if any(f.lower() in ln.lower() for f in _FATAL)]
    if strict and bad:
        raise SpiceError(f"ngspice ({runner}) did not solve the circuit as a plain linear operating "
                         f"point: {' | '.join(list(dict.fromkeys(bad))[:3])} -- a node without a DC path to "
                         "ground, or conductances beyond what Sparse 1.3 can pivot")


def check_netlist(text: str):
    """Refuse resistors of value 0 (plain numbers only): ngspice 39 replaces R = 0 by 1 mOhm without
    a word (measured: `R1 a b 0` in series with 1 Ohm gives v(b) = 0.999000999 V, no warning)."""
    for k, ln in enumerate(text.splitlines()[1:], start=2):
        if ln[:1] in "Rr":
            tok = ln.split()
            if len(tok) >= 4:
                try:
                    v = float(tok[3])
                except ValueError:
                    continue
                if v == 0.0:
                    raise SpiceError(f"netlist line {k}: {ln.strip()!r}: R = 0 (ngspice would "
                                     "silently use 1 mOhm); leave a vanishing contact out or give "
                                     "it a positive resistance")


def _split_vectors(names, values):
    """{node: V} and {source: A} from ngspice vector names 'v(n1)' / 'n1' and 'i(v1)' / 'v1#branch'."""
    volt, cur = {}, {}
    for name, val in zip(names, values):
        n = name.lower()
        if n.startswith("i(") and n.endswith(")"):
            cur[n[2:-1]] = float(val)
        elif n.endswith("#branch"):
            cur[n[:-7]] = float(val)
        elif n.startswith("v(") and n.endswith(")"):
            volt[n[2:-1]] = float(val)
        elif n.startswith("@"):
            continue  # device parameters
        else:
            volt[n] = float(val)
    return volt, cur


# --------------------------------------------------------------------------------------------------
# batch runner
# --------------------------------------------------------------------------------------------------
def ngspice_binary() -> str:
    """Path of the ngspice executable, or SpiceNotInstalled."""
    exe = os.environ.get("NGSPICE") or shutil.which("ngspice")
    if not exe:
        raise SpiceNotInstalled(f"ngspice is not installed (no `ngspice` on PATH); {INSTALL_HINT}")
    return exe


def run_batch(text: str, *, timeout: float | None = None, keep_dir: str | None = None,
              strict: bool = True) -> SpiceResult:
    """Run netlist `text` with `ngspice -b -r out.raw` and read the operating point from the
    binary rawfile (SPICE_ASCIIRAWFILE is forced off, so it is float64 whatever the user's
    environment says). timeout [s]: kill ngspice after that long (SpiceError). strict: refuse a
    result that ngspice reached only through its convergence fallbacks (module docstring)."""
    exe = ngspice_binary()
    if strict:
        check_netlist(text)
    tmp = keep_dir or tempfile.mkdtemp(prefix="granucond_spice_")
    cir = os.path.join(tmp, "net.cir")
    raw = os.path.join(tmp, "out.raw")
    with open(cir, "w") as fh:
        fh.write(text)
    env = dict(os.environ, SPICE_ASCIIRAWFILE="0")
    t = time.perf_counter()
    try:
        p = subprocess.run([exe, "-b", "-r", raw, cir], capture_output=True, text=True,
                           timeout=timeout, env=env, cwd=tmp)
    except subprocess.TimeoutExpired:
        raise SpiceError(f"ngspice -b did not finish within {timeout:g} s") from None
    try:
        if not os.path.exists(raw) or os.path.getsize(raw) == 0:
            out = (p.stdout + p.stderr).strip().splitlines()
            errs = [ln for ln in out if "error" in ln.lower()] or out[-5:]
            raise SpiceError("ngspice -b wrote no results (exit code %d): %s"
                             % (p.returncode, " | ".join(errs)))
        plots = [pl for pl in read_rawfile(raw) if "operating point" in pl["plotname"].lower()]
        if not plots:
            raise SpiceError("ngspice -b: the rawfile has no operating point (does the netlist "
                             "have `.op`?)")
        seconds = time.perf_counter() - t
        pl = plots[-1]
        volt, cur = _split_vectors(pl["names"], pl["data"][0].real)
        lines = (p.stdout + "\n" + p.stderr).splitlines()
        check_messages(lines, "batch", strict)
        msgs = [ln for ln in lines if ln.startswith(_BENIGN)]
        return SpiceResult(volt, cur, seconds, "batch", msgs)
    finally:
        if keep_dir is None:
            shutil.rmtree(tmp, ignore_errors=True)


# --------------------------------------------------------------------------------------------------
# shared-library runner (PySpice)
# --------------------------------------------------------------------------------------------------
def shared_library_path() -> str:
    """The libngspice to load: NGSPICE_LIBRARY_PATH if set, else libngspice.so.0 (Debian's
    libngspice0) or libngspice.so from the usual library directories."""
    env = os.environ.get("NGSPICE_LIBRARY_PATH")
    if env:
        if not os.path.exists(env):
            raise SpiceNotInstalled(f"NGSPICE_LIBRARY_PATH={env} does not exist; {INSTALL_HINT}")
        return env
    for d in _LIB_DIRS:
        for name in ("libngspice.so.0", "libngspice.so"):
            p = os.path.join(d, name)
            if os.path.exists(p):
                return p
    found = sorted(glob.glob("/usr/lib*/**/libngspice.so*", recursive=True))
    if found:
        return found[0]
    raise SpiceNotInstalled(f"the ngspice shared library (libngspice.so.0) was not found; "
                            f"{INSTALL_HINT}, or set NGSPICE_LIBRARY_PATH")


_SHARED = None


def shared_instance():
    """The one NgSpiceShared instance of this process (ngspice's library is a singleton)."""
    global _SHARED
    if _SHARED is not None:
        return _SHARED
    try:
        from PySpice.Spice.NgSpice.Shared import NgSpiceShared, ffi, ffi_string_utf8
    except ImportError:
        raise SpiceNotInstalled("PySpice is not installed: pip install 'PySpice>=1.5' (or use "
                                "runner='batch')") from None
    import logging

    # PySpice logs every stderr line at ERROR level; the lines are kept in SpiceResult instead
    logging.getLogger("PySpice").setLevel(logging.CRITICAL)

    class _Shared(NgSpiceShared):
        """NgSpiceShared whose stderr filter knows ngspice's `Note:` lines (quirk 2)."""

        @staticmethod
        def _send_char(message_c, ngspice_id, user_data):
            self = ffi.from_handle(user_data)
            message = ffi_string_utf8(message_c)
            prefix, _, content = message.partition(" ")
            if prefix == "stderr":
                self._stderr.append(content)
                if content.startswith(_BENIGN) or not content.strip():
                    self.notes.append(content)
                else:
                    self._error_in_stderr = True
                    self.errors.append(content)
            else:
                self._stdout.append(content)
                if "error" in content.lower():
                    self._error_in_stdout = True
                    self.errors.append(content)
                elif content.startswith(_BENIGN):
                    self.notes.append(content)
            return 0

        # EXTERNAL sources and accepted time points, for the transient runner (spice/transient.py):
        # PySpice registers GetVSRCData/GetISRCData (ngSpice_Init_Sync) and, with send_data=True,
        # SendData once for the whole process; they are routed to _Shared.external, a handler set
        # only while a transient runs (None: sources read 0, accepted points are ignored at once,
        # so run_shared's operating points cost nothing more)
        external = None

        def get_vsrc_data(self, voltage, time, node, ngspice_id):
            h = _Shared.external
            voltage[0] = h.source(node, time) if h is not None else 0.0
            return 0

        def get_isrc_data(self, current, time, node, ngspice_id):
            h = _Shared.external
            current[0] = h.source(node, time) if h is not None else 0.0
            return 0

        @staticmethod
        def _send_data(data, number_of_vectors, ngspice_id, user_data):
            h = _Shared.external
            if h is not None:
                h.accepted(data, int(number_of_vectors))
            return 0

    _Shared.LIBRARY_PATH = shared_library_path()  # quirk 1: never the unversioned default
    _Shared.notes = []
    _Shared.errors = []
    try:
        inst = _Shared.new_instance(send_data=True)  # SendData: spice/transient.py
    except OSError as e:
        raise SpiceNotInstalled(f"cannot load {_Shared.LIBRARY_PATH}: {e}; {INSTALL_HINT}") from None
    _SHARED = (inst, ffi, ffi_string_utf8)
    return _SHARED


def reset_instance(ng) -> None:
    """Free the shared instance's previous plots and circuit (a new plot is then unambiguous)
    and clear its message lists."""
    for free in (ng.destroy, ng.remove_circuit):
        try:
            free()
        except Exception:  # nothing to free yet
            pass
    ng.notes.clear()
    ng.errors.clear()


def load_and_run(ng, text: str, before_run=None) -> None:
    """Load netlist `text` into the shared instance `ng` (its previous plots and circuit freed)
    and run it; before_run(lib), when given, runs between the two (the transient's breakpoints).
    Every failure is a SpiceError with ngspice's own error lines."""
    from PySpice.Spice.NgSpice.Shared import NgSpiceCommandError

    reset_instance(ng)
    try:
        ng.load_circuit(text)
        if ng.errors:
            raise SpiceError("ngspice rejected the netlist: " + " | ".join(ng.errors[:5]))
        if before_run is not None:
            before_run(ng._ngspice_shared)
        ng.run()
    except NgSpiceCommandError:
        raise SpiceError("ngspice failed: " + " | ".join(ng.errors[:5])) from None
    except SpiceError:
        raise
    except Exception as e:  # PySpice raises NameError / NgSpiceCircuitError on a bad netlist
        raise SpiceError(f"ngspice failed: {e} " + " | ".join(ng.errors[:5])) from None


def run_shared(text: str, *, strict: bool = True) -> SpiceResult:
    """Run netlist `text` in the shared ngspice library and read the operating-point vectors
    (float64) straight from ngspice's memory."""
    ng, ffi, ffi_string = shared_instance()
    if strict:
        check_netlist(text)
    lib = ng._ngspice_shared
    t = time.perf_counter()
    load_and_run(ng, text)
    plot = ng.last_plot
    if not plot.lower().startswith("op"):
        raise SpiceError(f"ngspice produced plot {plot!r}, not an operating point (does the "
                         "netlist have `.op`?)")
    vecs = lib.ngSpice_AllVecs(plot.encode())
    names, values = [], []
    i = 0
    while vecs[i] != ffi.NULL:
        name = ffi_string(vecs[i])
        i += 1
        info = lib.ngGet_Vec_Info(f"{plot}.{name}".encode())
        if info == ffi.NULL or info.v_length < 1:
            continue
        if info.v_realdata != ffi.NULL:
            val = np.frombuffer(ffi.buffer(info.v_realdata, info.v_length * 8), np.float64)[0]
        else:
            val = info.v_compdata[0].cx_real
        names.append(name)
        values.append(float(val))
    seconds = time.perf_counter() - t
    check_messages(ng.notes + ng._stdout, "shared", strict)
    volt, cur = _split_vectors(names, values)
    return SpiceResult(volt, cur, seconds, "shared", list(ng.notes))


def shared_available() -> bool:
    try:
        shared_instance()
        return True
    except SpiceNotInstalled:
        return False


def available() -> bool:
    """True when ngspice can be run by at least one runner."""
    try:
        ngspice_binary()
        return True
    except SpiceNotInstalled:
        return shared_available()


def run(text: str, runner: str = "auto", **kw) -> SpiceResult:
    """Run with `runner` = 'shared', 'batch' or 'auto' (shared if loadable, else batch)."""
    if runner == "auto":
        runner = "shared" if shared_available() else "batch"
    if runner == "shared":
        return run_shared(text)
    if runner == "batch":
        return run_batch(text, **kw)
    raise ValueError(f"runner must be 'shared', 'batch' or 'auto', got {runner!r}")
