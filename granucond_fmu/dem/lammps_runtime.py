"""Loading LAMMPS (the `lammps` extra) and one handle over a LAMMPS instance.

The `lammps` extra is PyPI's LAMMPS wheel (22 Jul 2025: GRANULAR, OPENMP, MPI) with MPICH from
PyPI. Its liblammps.so needs MPICH's libmpi.so.12, which the wheel installs into the environment's
`lib` folder, not on the loader's path: `load()` opens that library first (RTLD_GLOBAL), so no
LD_LIBRARY_PATH is needed. mpi4py's wheels carry builds for MPICH and Open MPI and choose at import;
MPI4PY_MPIABI=mpich is set before mpi4py is imported here, so that mpi4py and LAMMPS share one MPI.

One MPI per process: the LAMMPS engine runs on MPICH (this wheel's), the `petsc` solver on Debian's
PETSc, which links Open MPI. A process never loads both (see README, "MPI").

`Handle` is the seam the engine talks through: LAMMPS input lines, gathers and scatters of per-atom
arrays in atom-id order, and global values of fixes, computes and variables. Under mpirun the
handle of rank 0 also sends every call to the other ranks (lammps_mpi.py), which execute it on
their part of the same instance; the engine does not know how many ranks there are.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.util
import os
import sys
from pathlib import Path

import numpy as np

from granucond_fmu.errors import MPI_CONFLICT, SetupError

INSTALL = 'pip install "granucond_fmu[lammps]"  (PyPI\'s LAMMPS 22 Jul 2025 with MPICH)'


def libmpi_candidates():
    """Where the mpich wheel puts libmpi.so.12: this environment's lib folder (venv or not)."""
    seen = []
    for base in (sys.prefix, sys.base_prefix, os.path.dirname(os.path.dirname(sys.executable))):
        p = Path(base) / "lib" / "libmpi.so.12"
        if p not in seen:
            seen.append(p)
    try:
        from importlib.metadata import PackageNotFoundError, files

        for f in files("mpich") or []:
            if f.name == "libmpi.so.12":
                p = Path(f.locate()).resolve()
                if p not in seen:
                    seen.append(p)
    except (ImportError, PackageNotFoundError):
        pass
    return seen


_LOADED = None


def loaded() -> bool:
    """True once `load` has loaded LAMMPS (and MPICH) into this process."""
    return _LOADED is not None


def load():
    """The `lammps` Python module, with MPICH opened first; SetupError naming the install command
    when it is missing or does not load."""
    global _LOADED
    if _LOADED is not None:
        return _LOADED
    if importlib.util.find_spec("lammps") is None:
        raise SetupError(f"engine 'lammps' needs the LAMMPS Python module: {INSTALL}")
    if "petsc4py.PETSc" in sys.modules:  # Open MPI is in this process already
        raise SetupError(f"engine 'lammps' after solver 'petsc' in one process: {MPI_CONFLICT}")
    # forced, not a default: an Open MPI choice inherited from a `petsc` process would make
    # mpi4py load Open MPI beside the MPICH that liblammps links (one MPI per process)
    os.environ["MPI4PY_MPIABI"] = "mpich"
    for p in libmpi_candidates():
        if p.is_file():
            ctypes.CDLL(str(p), mode=ctypes.RTLD_GLOBAL)
            break
    try:
        import lammps
    except OSError as e:  # pragma: no cover - a broken install
        raise SetupError(f"the LAMMPS module does not load ({e}): {INSTALL}") from e
    _LOADED = lammps
    return lammps


def available() -> str | None:
    """None when LAMMPS loads and has GRANULAR, else the reason (with the install command)."""
    try:
        lmp = Handle()
    except SetupError as e:
        return str(e)
    except Exception as e:  # pragma: no cover
        return f"LAMMPS does not start ({e}): {INSTALL}"
    try:
        if not lmp.lmp.has_package("GRANULAR"):
            return f"this LAMMPS has no GRANULAR package: {INSTALL}"
    finally:
        lmp.close()
    return None


def mpiexec() -> str | None:
    """MPICH's launcher of the lammps extra (its hydra mpiexec beside this Python), or None.
    Use it, not whatever `mpirun` comes first on PATH (Debian's is Open MPI's)."""
    for d in (Path(sys.executable).parent, Path(sys.prefix) / "bin"):
        for name in ("mpiexec.hydra", "mpiexec"):
            p = d / name
            if p.is_file() and os.access(p, os.X_OK):
                return str(p)
    return None


# rank 0's lammps_mpi.Session while `mpiexec -np N granucond run` runs (None otherwise): every
# Handle made then spans all ranks and announces each collective call to the followers first
SESSION = None


def _collective(method):
    """A Handle method that every rank must execute: under a Session, rank 0 announces
    (handle, method, args) to the follower ranks before executing it itself."""
    name = method.__name__

    @functools.wraps(method)
    def announced(self, *args, **kw):
        if self._session is not None:
            self._session.announce(self._key, name, args, kw)
        return method(self, *args, **kw)

    return announced


class Handle:
    """One LAMMPS instance (the lammps extra), quiet: no log file, no screen output.

    command(line) / commands(lines): LAMMPS input; gather(name, count) -> (natoms, count) float or
    int array in atom-id order (collective over the ranks); scatter(name, a) the reverse;
    fix_global(id, i) / compute_global(id, i) / variable(name): global scalars or vector entries;
    natoms(). Errors of LAMMPS come back as SetupError with LAMMPS's message.

    Made on rank 0 of `mpiexec -np N granucond run` (SESSION set, comm None), the instance spans
    all N ranks: the followers (lammps_mpi.follow) make their part of it and execute every call
    marked collective as rank 0 makes it; results are rank 0's. Use only these methods (never
    `.lmp` directly: a call the followers do not see leaves rank 0 alone in a collective)."""

    def __init__(self, comm=None, log=None):
        lammps = load()
        self._session, self._key = (SESSION, None) if comm is None else (None, None)
        if self._session is not None:  # the followers make their parts of it first
            self._key = self._session.open(self, log)
            comm = self._session.comm
        args = ["-log", str(log) if log else "none", "-screen", "none", "-nocite"]
        kw = {"cmdargs": args}
        if comm is not None:
            kw["comm"] = comm
        self.lmp = lammps.lammps(**kw)
        self._lammps = lammps

    # --- input -----------------------------------------------------------------------------
    @_collective
    def command(self, line: str) -> None:
        try:
            self.lmp.command(line)
        except Exception as e:
            raise SetupError(f"LAMMPS refused {line!r}: {e}") from e

    @_collective
    def commands(self, lines) -> None:
        lines = list(lines)  # announced as one message, then run line by line (unannounced)
        for line in lines:
            Handle.command.__wrapped__(self, line)

    # --- per-atom arrays (atom-id order) ---------------------------------------------------
    @_collective
    def gather(self, name: str, count: int, integer: bool = False) -> np.ndarray:
        """Per-atom `name` ("x", "v", "omega", "radius", "id", "f", "torque", ...) of every atom,
        sorted by atom id, shape (natoms, count) (count 1: (natoms,))."""
        n = self.natoms()
        c = self.lmp.gather_atoms(name, 0 if integer else 1, count)
        # astype copies out of LAMMPS's buffer (a second .copy() was one pass too many)
        a = (np.ctypeslib.as_array(c, shape=(n * count,)) if n else np.zeros(0)).astype(
            np.int64 if integer else np.float64)
        return a.reshape(n, count) if count > 1 else a

    @_collective
    def scatter(self, name: str, a, integer: bool = False) -> None:
        """Set per-atom `name` of every atom from a (natoms, count) array in atom-id order (the
        setup must have `atom_modify map array`, as LAMMPS's scatter needs mapped ids)."""
        a = np.ascontiguousarray(a, np.int32 if integer else np.float64)
        count = 1 if a.ndim == 1 else a.shape[1]
        ct = ctypes.c_int if integer else ctypes.c_double
        buf = (ct * a.size)(*a.ravel().tolist())
        self.lmp.scatter_atoms(name, 0 if integer else 1, count, buf)

    # --- global values (collective: a compute or variable may reduce over the ranks) ---------
    @_collective
    def fix_global(self, fix_id: str, index: int | None = None) -> float:
        """Global scalar (index None) or vector entry `index` of a fix."""
        L = self._lammps
        if index is None:
            return float(self.lmp.extract_fix(fix_id, L.LMP_STYLE_GLOBAL, L.LMP_TYPE_SCALAR))
        return float(self.lmp.extract_fix(fix_id, L.LMP_STYLE_GLOBAL, L.LMP_TYPE_VECTOR, index))

    @_collective
    def compute_global(self, compute_id: str, index: int | None = None) -> float:
        """Global scalar (index None) or vector entry `index` of a compute."""
        L = self._lammps
        if index is None:
            return float(self.lmp.extract_compute(compute_id, L.LMP_STYLE_GLOBAL,
                                                  L.LMP_TYPE_SCALAR))
        v = self.lmp.extract_compute(compute_id, L.LMP_STYLE_GLOBAL, L.LMP_TYPE_VECTOR)
        return float(v[index])

    @_collective
    def variable(self, name: str) -> float:
        """An equal-style variable's value now."""
        return float(self.lmp.extract_variable(name, None, self._lammps.LMP_VAR_EQUAL))

    def natoms(self) -> int:
        """Atoms of the whole instance (a count every rank holds: not announced)."""
        return int(self.lmp.get_natoms())

    def close(self) -> None:
        """Free the instance (collective under a Session: the followers free their parts)."""
        if getattr(self, "lmp", None) is None:
            return
        if self._session is not None:
            self._session.announce(self._key, "close", (), {})
            self._session.forget(self._key)
            self._session = None
        self.lmp.close()
        self.lmp = None
