"""The solvers of the reduced network system A x = b by name, and the choice among them.

    SOLVERS   {name: solver class}: direct (solvers.direct), cg_jacobi and cg_amg (solvers.cg),
              petsc (solvers.petsc: PETSc CG + hypre BoomerAMG, serial or over MPI ranks)
    NAMES     "auto" and every key of SOLVERS: the values the scene key `solver` and the CLI accept
    choose    the name for a system of n unknowns (`auto`: direct while cheap, cg_amg beyond)
    make      the solver of a name, set up on A

The iterative solvers stop when max_i |z_i| <= tolerance * voltage span (the seed's
hypre_convergence_tolerance, read as an error estimate relative to the applied span), or after
hypre_max_iterations. A new backend is one module with a class of the `Solver` interface
(solvers.interface), one entry in SOLVERS and its name in scene.schema.SOLVERS, the vocabulary of
the scene's `solver` key (the scene is read before anything is solved and does not import this
module; tests/solvers/test_registry.py holds NAMES equal to it).
"""

from __future__ import annotations

from granucond_fmu.errors import closest
from granucond_fmu.solvers import direct
from granucond_fmu.solvers.cg import AMGCG, JacobiCG
from granucond_fmu.solvers.direct import DirectSolver
from granucond_fmu.solvers.interface import Solver
from granucond_fmu.solvers.petsc import PetscSolver  # imports petsc4py only when set up

SOLVERS = {"direct": DirectSolver, "cg_jacobi": JacobiCG, "cg_amg": AMGCG, "petsc": PetscSolver}
NAMES = ("auto", *SOLVERS)

DIRECT_LIMIT_CHOLMOD = 30_000  # unknowns; CHOLMOD factors an FCC network of 2e4 in ~0.4 s
DIRECT_LIMIT_SUPERLU = 3_000  # SuperLU needs ~7 s at 2e4 in 3D: keep it to small systems


def available() -> tuple:
    """The names of SOLVERS whose backend is installed here (petsc needs the `mpi` extra), found
    without importing it: what a sweep over every solver runs."""
    from granucond_fmu.solvers import petsc

    return tuple(n for n in SOLVERS if n != "petsc" or petsc.installed())


def direct_limit() -> int:
    """The largest system (unknowns) that `auto` factors with the installed direct backend."""
    return DIRECT_LIMIT_CHOLMOD if direct.BACKEND == "cholmod" else DIRECT_LIMIT_SUPERLU


def direct_backend() -> str:
    """'cholmod' or 'superlu': the factorisation the direct solver uses on this machine."""
    return direct.BACKEND


def choose(n_unknowns: int, requested: str = "auto") -> str:
    """The solver name for a system of n unknowns: the requested one, or for `auto` a direct
    factorisation while it is cheap and CG with AMG beyond."""
    if requested != "auto":
        if requested not in SOLVERS:
            hint = closest(requested, NAMES)
            raise ValueError(f"unknown solver {requested!r}; choose from "
                             + ", ".join(NAMES) + (f"; {hint}" if hint else ""))
        return requested
    return "direct" if n_unknowns <= direct_limit() else "cg_amg"


def make(name: str, A) -> Solver:
    """The solver `name` (a key of SOLVERS) set up on the network matrix A [S]."""
    return SOLVERS[choose(A.shape[0], name)](A)
