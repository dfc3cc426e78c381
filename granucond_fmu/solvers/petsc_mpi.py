"""The distributed path of solver `petsc`: `mpirun -np N granucond solve SCENE --solver petsc`.

Rank 0 reads the scene, builds the network and the Kirchhoff system as in one process and drives
the solve; ranks 1..N-1 `serve`: each receives its contiguous block of rows of the network matrix
(PETSc's split of the unknowns, petsc.ownership), assembles its rows of the distributed AIJ
matrix, and takes part in every collective call of the KSP (setup, CG + BoomerAMG, V-cycles).
Vectors go from rank 0 to the ranks and back by PETSc's scatter to zero; rank 0 refines and
certifies the gathered answer (ElectricSystem) and writes the outputs. The network build stays
serial on rank 0: MPI here distributes the solver's memory and work, not the build.

Commands reach the workers by point-to-point messages that they poll with a sleep, so a waiting
rank does not spin a core while rank 0 builds the network. Imported only for solver `petsc`.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time

import numpy as np

from granucond_fmu.errors import LOG
from granucond_fmu.solvers import petsc as petsc_solver


_TAG = 11


def launched_ranks() -> int:
    """The number of ranks an MPI launcher (Open MPI's mpirun, MPICH's hydra) says this process
    belongs to, from its environment (1 when none), without loading MPI."""
    for key in ("OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"):
        v = os.environ.get(key, "")
        if v.isdigit():
            return int(v)
    return 1


OPENMPI_INSTALL = "apt-get install -y openmpi-bin"


def is_openmpi_launcher(cmd: str) -> bool:
    """True when the launcher `cmd` says it is Open MPI's (`cmd --version`: "Open MPI" or
    "OpenRTE"); False for MPICH's hydra, a missing file or one that does not answer in 30 s."""
    if not cmd or not os.access(cmd, os.X_OK):
        return False
    try:
        v = subprocess.run([cmd, "--version"], capture_output=True, text=True, timeout=30,
                           check=False)
    except (OSError, subprocess.TimeoutExpired):
        return False
    text = v.stdout + v.stderr
    return "Open MPI" in text or "OpenRTE" in text


def openmpi_launcher(path: str | None = None) -> str | None:
    """Open MPI's mpirun, the launcher of solver petsc (Debian's PETSc links Open MPI), or None.

    Never simply the first `mpirun` on PATH: the lammps extra puts MPICH's hydra `mpirun` and
    `mpiexec` beside this Python, ahead of /usr/bin, and hydra rejects Open MPI's flags (and its
    ranks are not ranks to Open MPI). Tried in order, each checked by its --version:
    `mpirun.openmpi` on `path` (default PATH), /usr/bin/mpirun.openmpi, /usr/bin/mpirun, then
    `mpirun` and `mpiexec` on `path`."""
    seen = []
    for cand in (shutil.which("mpirun.openmpi", path=path), "/usr/bin/mpirun.openmpi",
                 "/usr/bin/mpirun", shutil.which("mpirun", path=path),
                 shutil.which("mpiexec", path=path)):
        if cand and cand not in seen:
            seen.append(cand)
            if is_openmpi_launcher(cand):
                return cand
    return None


def _mpi():
    """mpi4py's MPI and petsc4py's PETSc, or SetupError with the install command."""
    # mpi4py's wheel holds an MPICH and an Open MPI build and picks one at import; Debian's PETSc
    # links Open MPI, and the lammps extra's MPICH (libmpi.so.12, its mpiexec first on PATH, and
    # MPI4PY_MPIABI=mpich inherited from a process that loaded LAMMPS) must not win here
    os.environ["MPI4PY_MPIABI"] = "openmpi"
    try:
        from mpi4py import MPI
    except ImportError:
        from granucond_fmu.errors import SetupError

        raise SetupError("mpirun with solver 'petsc' needs mpi4py and petsc4py (the `mpi` "
                         f"extra): {petsc_solver.INSTALL}") from None
    return MPI, petsc_solver.import_petsc()


def world_size() -> int:
    """Ranks of MPI_COMM_WORLD as PETSc sees it (loads petsc4py, not mpi4py)."""
    return petsc_solver.import_petsc().COMM_WORLD.getSize()


class _Engines:
    """What the ranks share for each solver set up: its engine and its scatter to rank 0."""

    def __init__(self, PETSc):
        self.PETSc = PETSc
        self.scatters = {}

    def attach(self, eng):
        sc, v0 = self.PETSc.Scatter.toZero(eng.b)
        self.scatters[id(eng)] = (sc, v0)
        return eng

    def scatter(self, eng, vec, full=None):
        """vec <- full (given on rank 0), collective."""
        sc, v0 = self.scatters[id(eng)]
        if full is not None:
            v0.setArray(full)
        sc.scatter(v0, vec, addv=self.PETSc.InsertMode.INSERT_VALUES,
                   mode=self.PETSc.ScatterMode.REVERSE)

    def gather(self, eng, vec):
        """The full vector on rank 0 (an empty array elsewhere), collective."""
        sc, v0 = self.scatters[id(eng)]
        sc.scatter(vec, v0, addv=self.PETSc.InsertMode.INSERT_VALUES,
                   mode=self.PETSc.ScatterMode.FORWARD)
        return v0.getArray().copy()


class Driver:
    """Rank 0's side: sends commands and row blocks, scatters and gathers the vectors."""

    def __init__(self, comm, PETSc):
        self.comm, self.PETSc = comm, PETSc
        self.shared = _Engines(PETSc)

    def command(self, what, eng, *args):
        """Start `what` ("setup", "solve", "apply", "stop") on every worker."""
        for k in range(1, self.comm.Get_size()):
            self.comm.send((what, None if eng is None else eng.key, args), dest=k, tag=_TAG)

    def setup(self, A):
        """Send each rank its rows of the network matrix A [S]; all assemble and set up."""
        comm = self.comm
        size = comm.Get_size()
        n = A.shape[0]
        off = petsc_solver.ownership(n, size)
        key = time.perf_counter_ns()
        LOG.info(f"petsc: {n} unknowns over {size} ranks, rows per rank "
                 + " ".join(str(int(c)) for c in np.diff(off)))
        for k in range(1, size):
            comm.send(("setup", key, (n, int(off[k]), int(off[k + 1]))), dest=k, tag=_TAG)
            _send_block(comm, k, petsc_solver.row_block(A, off[k], off[k + 1]))
        eng = petsc_solver.KSPEngine(self.PETSc, self.PETSc.COMM_WORLD, n, 0, int(off[1]),
                                *petsc_solver.row_block(A, 0, off[1]))
        eng.key = key
        return self.shared.attach(eng)

    def scatter(self, eng, vec, full):
        """vec of engine `eng` <- the full array `full` on rank 0."""
        self.shared.scatter(eng, vec, np.ascontiguousarray(full, float))

    def gather(self, eng, vec) -> np.ndarray:
        """The full array of vec of engine `eng`, on rank 0."""
        return self.shared.gather(eng, vec)

    def stop(self):
        self.command("stop", None)


def _send_block(comm, dest, block):
    indptr, indices, data = block
    comm.send((len(indptr), len(indices)), dest=dest, tag=_TAG + 1)
    comm.Send(np.ascontiguousarray(indptr, np.int64), dest=dest, tag=_TAG + 2)
    comm.Send(np.ascontiguousarray(indices, np.int64), dest=dest, tag=_TAG + 3)
    comm.Send(np.ascontiguousarray(data, np.float64), dest=dest, tag=_TAG + 4)


def _recv_block(comm):
    n_ptr, nnz = comm.recv(source=0, tag=_TAG + 1)
    out = []
    for tag, size, dt in ((2, n_ptr, np.int64), (3, nnz, np.int64), (4, nnz, np.float64)):
        a = np.empty(size, dt)
        comm.Recv(a, source=0, tag=_TAG + tag)
        out.append(a)
    return out


def _poll(comm, pause=0.002):
    """The next command from rank 0, waiting with a sleep (no busy spin)."""
    req = comm.irecv(source=0, tag=_TAG)
    while True:
        done, msg = req.test()
        if done:
            return msg
        time.sleep(pause)


def serve(comm, PETSc) -> int:
    """A worker rank: assemble its rows and join every collective call until rank 0 stops."""
    shared = _Engines(PETSc)
    engines = {}
    while True:
        what, key, args = _poll(comm)
        if what == "stop":
            for eng in engines.values():
                eng.destroy()
            return 0
        if what == "setup":
            n, lo, hi = args
            eng = petsc_solver.KSPEngine(PETSc, PETSc.COMM_WORLD, n, lo, hi, *_recv_block(comm))
            engines[key] = shared.attach(eng)
        elif what == "solve":
            eng = engines[key]
            atol_z, maxiter, nonzero = args
            shared.scatter(eng, eng.b)
            shared.scatter(eng, eng.y)
            eng.solve(atol_z, maxiter, nonzero)
            shared.gather(eng, eng.y)
        elif what == "apply":
            eng = engines[key]
            shared.scatter(eng, eng.r)
            eng.apply()
            shared.gather(eng, eng.z)


def run_distributed(fn) -> int:
    """Run `fn()` (the solve command) on rank 0 as the driver of the other ranks, which serve it;
    returns fn's exit code on rank 0 and 0 on the others."""
    MPI, PETSc = _mpi()
    comm = MPI.COMM_WORLD
    if comm.Get_rank() != 0:
        try:
            return serve(comm, PETSc)
        except BaseException as e:  # a worker that fails leaves rank 0 waiting in a collective
            LOG.error(f"granucond: rank {comm.Get_rank()}: {type(e).__name__}: {e}")
            comm.Abort(1)
            raise
    petsc_solver.DRIVER = Driver(comm, PETSc)
    try:
        return fn()
    finally:
        petsc_solver.DRIVER.stop()
        petsc_solver.DRIVER = None
