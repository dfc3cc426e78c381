"""PETSc's CG with hypre BoomerAMG (through petsc4py) on the network system, serial or with its
rows distributed over MPI ranks (`granucond_fmu.solvers.petsc_mpi`).

It stops on the error estimate cg_amg stops on, in volts: max|z| with z = M^-1 r, M one BoomerAMG
V-cycle, at a third of the tolerance. PETSc's own test (the 2-norm of the preconditioned residual
relative to the first) misleads at high contrast, where the nodes of tiny conductance carry the
error: `KSPEngine.converged` replaces it. The edge-form refinement and the certification of
`ElectricSystem` (edge-sum residual, current and power balance) then run on it as on every other
solver, with `precondition` one V-cycle.

The scaling. CG runs on A itself, as cg_amg's pcg does, and BoomerAMG is built on A, not on
D^-1/2 A D^-1/2: classical AMG interpolation reproduces constant vectors, which are A's near-null
space (a cluster of huge contacts at one potential), while the scaled matrix's is 1/s
(s = 1/sqrt(diag A)); cg_amg gives its aggregation AMG that 1/s, BoomerAMG takes no such vector.
Measured on `settled(400, contrast=1e12)` of validation/cases.py at tolerance 1e-9: BoomerAMG on
the scaled matrix stopped after 96 iterations with max|z| 1.4e-10 of the span while the potentials
were 1.9e-3 of the span off (its V-cycle does not see the cluster modes, and the refinement
certified it); on A it stops after 16 with the potentials 1.9e-10 of the span from the direct
solve. BoomerAMG's strength of connection, interpolation weights and smoother are ratios within a
row, so the contrast costs it nothing; the residuals that decide are the edge sums of the electrics.

petsc4py (and mpi4py under mpirun) is imported only when this solver is set up: the default path
and the FMU never load MPI. Install: the `mpi` extra (README, "PETSc/hypre over MPI").
"""

from __future__ import annotations

import sys
import time

import numpy as np

from granucond_fmu.errors import MPI_CONFLICT, SetupError
from granucond_fmu.solvers.interface import SolveInfo

INSTALL = ("apt-get install -y libpetsc-real3.18-dev openmpi-bin && bash .ci/build-petsc4py && "
           "pip install -e \".[mpi]\" (from a source checkout: .ci/build-petsc4py builds "
           "petsc4py 3.18.5 with setuptools<70 against Debian's PETSc and Open MPI)")

# BoomerAMG settings for 3D contact networks unless PETSC_OPTIONS gives others: HMIS coarsening
# with ext+i interpolation (truncated to 4 entries) and strong threshold 0.5 are hypre's advice for
# 3D problems; PETSc's defaults (Falgout, classical, 0.25) build denser coarse levels
BOOMERAMG_DEFAULTS = {
    "pc_hypre_boomeramg_coarsen_type": "HMIS",
    "pc_hypre_boomeramg_interp_type": "ext+i",
    "pc_hypre_boomeramg_P_max": "4",
    "pc_hypre_boomeramg_strong_threshold": "0.5",
}


# rank 0's driver of the other ranks (a petsc_mpi.Driver) while `mpirun ... granucond solve` runs,
# set by petsc_mpi.run_distributed; None otherwise
DRIVER = None


def installed() -> bool:
    """True when petsc4py can be imported (looked up without importing it)."""
    import importlib.util

    return importlib.util.find_spec("petsc4py") is not None


def other_mpi_loaded() -> str | None:
    """What in this process holds an MPI other than PETSc's Open MPI (LAMMPS on MPICH, or mpi4py
    on MPICH), or None; looked up in sys.modules, nothing is imported."""
    runtime = sys.modules.get("granucond_fmu.dem.lammps_runtime")
    if "lammps" in sys.modules or (runtime is not None and runtime.loaded()):
        return "LAMMPS"
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is not None and "petsc4py.PETSc" not in sys.modules:
        lib = mpi.Get_library_version().strip().splitlines()[0].strip()
        if "Open MPI" not in lib:
            return f"mpi4py on {lib}"
    return None


def import_petsc():
    """The petsc4py.PETSc module, initialised without the command line (granucond's arguments are
    not PETSc options; PETSC_OPTIONS still reaches it), or SetupError with the install command,
    or SetupError when another MPI is in this process (other_mpi_loaded)."""
    if "petsc4py.PETSc" not in sys.modules:
        # one MPI per process: Debian's PETSc loads Open MPI, which beside LAMMPS's MPICH crashes
        # the process (a segfault, measured), in the Python API and the FMU as in the CLI
        other = other_mpi_loaded()
        if other == "LAMMPS":
            raise SetupError(f"solver 'petsc' after engine 'lammps' in one process: "
                             f"{MPI_CONFLICT}")
        if other is not None:
            raise SetupError(f"solver 'petsc' in a process whose MPI is {other}: PETSc (Debian's) "
                             "links Open MPI and one process holds one MPI; use solver 'cg_amg' "
                             "or 'direct' here, or solve with petsc in a process of its own")
    try:
        import petsc4py
    except ImportError:
        raise SetupError("solver = 'petsc' needs petsc4py built against PETSc with hypre (the "
                         f"`mpi` extra): {INSTALL}") from None
    if "petsc4py.PETSc" not in sys.modules:
        petsc4py.init([sys.argv[0] if sys.argv else "granucond"])
    from petsc4py import PETSc

    return PETSc


def ownership(n: int, size: int) -> np.ndarray:
    """Row ranges of `size` ranks over n rows, (size + 1,) offsets: contiguous blocks, the first
    n % size ranks one row longer (PETSc's PETSC_DECIDE split)."""
    counts = np.full(size, n // size, np.int64)
    counts[: n % size] += 1
    return np.concatenate([[0], np.cumsum(counts)])


def row_block(A, lo: int, hi: int):
    """Rows lo..hi-1 of the CSR matrix A as CSR arrays (indptr from 0, global column indices):
    what one rank assembles."""
    a, b = A.indptr[lo], A.indptr[hi]
    return A.indptr[lo: hi + 1] - a, A.indices[a:b].copy(), A.data[a:b].copy()


class KSPEngine:
    """KSP CG + PC hypre/BoomerAMG on this rank's rows lo..hi-1 of the n x n network matrix [S].

    The same object runs serially (comm of one rank) and on every rank of a distributed solve;
    all its calls are collective over `comm`. Vectors: b (right-hand side [A]), y (unknown [V]),
    r and z (a residual [A] and its preconditioned correction [V])."""

    def __init__(self, PETSc, comm, n, lo, hi, indptr, indices, data):
        self.PETSc = PETSc
        it = PETSc.IntType
        nloc = hi - lo
        self.A = PETSc.Mat().createAIJ(
            size=((nloc, n), (nloc, n)), comm=comm,
            csr=(np.asarray(indptr, it), np.asarray(indices, it), np.asarray(data, float)))
        self.A.assemble()
        self.A.setOption(PETSc.Mat.Option.SYMMETRIC, True)
        self.A.setOption(PETSc.Mat.Option.SPD, True)
        self.y, self.b = self.A.createVecs()
        self.r, self.z = self.b.duplicate(), self.b.duplicate()
        opts = PETSc.Options()
        for k, v in BOOMERAMG_DEFAULTS.items():
            if not opts.hasName(k):
                opts.setValue(k, v)
        self.ksp = PETSc.KSP().create(comm=comm)
        self.ksp.setOperators(self.A)
        self.ksp.setType("cg")
        self.ksp.setNormType(PETSc.KSP.NormType.PRECONDITIONED)
        self.pc = self.ksp.getPC()
        self.pc.setType("hypre")
        self.pc.setHYPREType("boomeramg")
        self.ksp.setFromOptions()
        self.ksp.setConvergenceTest(self.converged)
        self.ksp.setUp()
        self.history = []
        self.atol_z = 0.0

    def z_inf(self) -> float:
        """max|z| [V] of the current iterate: z = M^-1 (b - A y) (a matvec and a V-cycle)."""
        self.ksp.buildResidual(self.r)
        self.pc.apply(self.r, self.z)
        return float(self.z.norm(self.PETSc.NormType.NORM_INFINITY))

    def converged(self, ksp, its, rnorm):
        """KSP's convergence test: converged when max|z| [V] <= atol_z.

        max|z| costs a matvec and a V-cycle beyond CG's own, so it is evaluated where it can
        decide: first, and then when CG's preconditioned 2-norm `rnorm` times the last measured
        ratio max|z| / rnorm predicts convergence, or has fallen 8x since the last evaluation (the
        ratio drifts). The history holds max|z| [V], measured or predicted, per iteration."""
        K = self.PETSc.KSP.ConvergedReason
        if its == 0 or rnorm <= self._rnorm_checked / 8.0 or self._ratio * rnorm <= 2 * self.atol_z:
            zi = self.z_inf()
            self._rnorm_checked = rnorm
            self._ratio = zi / rnorm if rnorm > 0 else 1.0
            self.zi = zi
        else:
            self.zi = self._ratio * rnorm
        if its > 0:
            self.history.append(self.zi)
        if self.zi <= self.atol_z and self._rnorm_checked == rnorm:
            return K.CONVERGED_ATOL
        return K.ITERATING

    def solve(self, atol_z, maxiter, nonzero):
        """CG from y (zero unless `nonzero`) on b until max|z| <= atol_z [V] or maxiter
        iterations: (iterations, converged, max|z| [V], history)."""
        self.atol_z = float(atol_z)
        self.history = []
        self._rnorm_checked, self._ratio, self.zi = np.inf, 1.0, np.inf
        self.ksp.setTolerances(rtol=0.0, atol=0.0, divtol=1e300, max_it=max(int(maxiter), 1))
        self.ksp.setInitialGuessNonzero(bool(nonzero))
        self.ksp.solve(self.b, self.y)
        reason = self.ksp.getConvergedReason()
        return int(self.ksp.getIterationNumber()), reason > 0, float(self.zi), self.history

    def apply(self):
        """z = M^-1 r: one BoomerAMG V-cycle (the refinement's step)."""
        self.pc.apply(self.r, self.z)

    def destroy(self):
        for o in (self.ksp, self.A, self.y, self.b, self.r, self.z):
            o.destroy()


class PetscSolver:
    """CG + BoomerAMG by PETSc/hypre on the network matrix A [S], behind the `Solver` interface.

    Serial in one process. Under `mpirun -np N granucond solve` (petsc_mpi.session active on rank
    0) the rows are split over the ranks: rank 0 holds A, sends each rank its row block, and every
    vector of solve() and precondition() is scattered from and gathered to rank 0, where the
    electrics refine and certify the answer."""

    name = "petsc"
    exact = False

    def __init__(self, A):
        t = time.perf_counter()
        PETSc = import_petsc()
        self.A = A.tocsr()
        if not (self.A.diagonal() > 0).all():
            raise ValueError("the system has a row without conductance (zero diagonal)")
        n = A.shape[0]
        size = PETSc.COMM_WORLD.getSize()
        self.dist = DRIVER if size > 1 else None
        if size > 1 and self.dist is None:
            raise SetupError(f"solver = 'petsc' under MPI with {size} ranks: only `granucond "
                             "solve` distributes the system over ranks; run this command without "
                             "mpirun (petsc then runs serially)")
        if self.dist is None:
            self.eng = KSPEngine(PETSc, PETSc.COMM_SELF, n, 0, n, *row_block(self.A, 0, n))
        else:
            self.eng = self.dist.setup(self.A)
        self.setup_seconds = time.perf_counter() - t

    def _put(self, vec, full):
        """Set a distributed vector from the full array on rank 0 (serial: the array itself)."""
        if self.dist is None:
            vec.setArray(full)
        else:
            self.dist.scatter(self.eng, vec, full)

    def _get(self, vec) -> np.ndarray:
        if self.dist is None:
            return vec.getArray().copy()
        return self.dist.gather(self.eng, vec)

    def precondition(self, r):
        """z = M^-1 r [V] for a residual r [A]: one V-cycle (the refinement's step)."""
        if self.dist is not None:
            self.dist.command("apply", self.eng)
        self._put(self.eng.r, np.asarray(r, float))
        self.eng.apply()
        return self._get(self.eng.z)

    def solve(self, b, x0=None, *, atol, maxiter):
        """x [V] from x0 (default 0) until max|z| <= atol / 3 [V] or maxiter iterations (a third,
        as cg_amg: max|z| of an AMG-CG iterate underestimates the error)."""
        t = time.perf_counter()
        nonzero = x0 is not None
        if self.dist is not None:
            self.dist.command("solve", self.eng, atol / 3.0, maxiter, nonzero)
        self._put(self.eng.b, np.asarray(b, float))
        self._put(self.eng.y, np.asarray(x0, float) if nonzero else np.zeros(self.A.shape[0]))
        its, ok, zi, hist = self.eng.solve(atol / 3.0, maxiter, nonzero)
        x = self._get(self.eng.y)
        return x, SolveInfo(self.name, iterations=its, converged=ok, z_inf=zi,
                            setup_seconds=self.setup_seconds,
                            solve_seconds=time.perf_counter() - t, history=list(hist))
