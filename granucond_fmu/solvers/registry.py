"""Linear solvers of the reduced network system A x = b behind one interface.

A is the symmetric positive definite M-matrix of the grounded unknowns (units S), x the potentials
[V], b the injected currents [A]. Every solver works on the diagonally scaled matrix
D^-1/2 A D^-1/2 (unit diagonal), which is what keeps a conductance contrast of 1e12 solvable; the
iterative ones are CG on A with the preconditioner D^-1/2 M^-1 D^-1/2, so that the preconditioned
residual z = M^-1 r is in volts:

    direct     Cholesky (CHOLMOD, from scikit-sparse, when installed) or scipy's SuperLU in
               symmetric mode; exact to rounding; cost grows fast in 3D (fill-in)
    cg_jacobi  CG with Jacobi; z = r_i / A_ii is the per-node scaled residual; cheap per iteration,
               but the iteration count grows with the bed height and z misleads at high contrast
    cg_amg     CG with an aggregation AMG V-cycle (granucond_fmu.solvers.amg); z estimates the error itself

The iterative solvers stop when max_i |z_i| <= tolerance * voltage span (the seed's
hypre_convergence_tolerance, read as an error estimate relative to the applied span), or after
hypre_max_iterations. `auto` picks direct for small systems and cg_amg otherwise.

A distributed engine (PETSc + hypre BoomerAMG) fits behind the same narrow interface: a class in
SOLVERS built from A, with solve(b, x0, atol, maxiter) and precondition(r).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numba as nb
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

try:  # CHOLMOD: two orders of magnitude faster than SuperLU on 3D contact networks
    from sksparse.cholmod import cholesky as _cholmod
except Exception:  # pragma: no cover - depends on the machine
    _cholmod = None

DIRECT_LIMIT_CHOLMOD = 30_000  # unknowns; CHOLMOD factors an FCC network of 2e4 in ~0.4 s
DIRECT_LIMIT_SUPERLU = 3_000  # SuperLU needs ~7 s at 2e4 in 3D: keep it to small systems


@nb.njit(cache=True, parallel=True)
def _scale_entries(indptr, indices, data, s):
    """Entries a_ij (s_i s_j) of D^-1/2 A D^-1/2 in CSR order."""
    out = np.empty_like(data)
    for i in nb.prange(indptr.shape[0] - 1):
        si = s[i]
        for k in range(indptr[i], indptr[i + 1]):
            out[k] = data[k] * (si * s[indices[k]])
    return out


@dataclass
class SolveInfo:
    """What a solve did: method, iterations, the error estimate max|z| [V] it stopped on, seconds."""

    method: str
    iterations: int = 0
    converged: bool = True
    z_inf: float = 0.0
    setup_seconds: float = 0.0
    solve_seconds: float = 0.0
    history: list = field(default_factory=list)
    refinements: int = 0


class _Scaled:
    """A with its symmetric diagonal scaling s = 1/sqrt(diag A)."""

    def __init__(self, A: sp.csr_matrix, fast: bool = True):
        self.A = A.tocsr()
        d = self.A.diagonal()
        if not (d > 0).all():
            raise ValueError("the system has a row without conductance (zero diagonal)")
        self.s = 1.0 / np.sqrt(d)
        # a_ij (s_i s_j) in one pass over the entries; the product s_i s_j is the same number for
        # (i, j) and (j, i), so the scaled matrix stays exactly symmetric (S A S by two sparse
        # products costs 3x more and is 1 ulp off symmetric)
        A = self.A
        if fast:
            self.As = sp.csr_matrix((_scale_entries(A.indptr, A.indices, A.data, self.s),
                                     A.indices, A.indptr), shape=A.shape)
        else:
            # the factorisation keeps scipy's product: on a 1e4-node chain over 12 decades its
            # refinement then reaches 4e-15 of the span, with the one-pass scaling it stalled at
            # 3e-11 (measured; the rounding of the factor differs)
            S = sp.diags(self.s)
            self.As = (S @ A @ S).tocsr()


class DirectSolver:
    """Cholesky / LU factorisation of the scaled system; solve() costs two triangular sweeps."""

    name = "direct"
    exact = True  # refined to rounding, not to the tolerance

    def __init__(self, A, **_):
        t = time.perf_counter()
        self.sc = _Scaled(A, fast=False)
        As = self.sc.As
        if _cholmod is not None:
            self._factor = _cholmod(As.tocsc())
            self.backend = "cholmod"
        else:
            lu = spla.splu(As.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
            self._factor = lu.solve
            self.backend = "superlu"
        self.setup_seconds = time.perf_counter() - t

    def precondition(self, r):
        """The exact solve of the assembled (rounded) A: the refinement's preconditioner."""
        s = self.sc.s
        return s * self._factor(s * r)

    def solve(self, b, x0=None, *, atol, maxiter):
        t = time.perf_counter()
        s = self.sc.s
        x = s * self._factor(s * b)
        return x, SolveInfo(self.name, iterations=1, converged=True, z_inf=0.0,
                            setup_seconds=self.setup_seconds,
                            solve_seconds=time.perf_counter() - t)


class _CGSolver:
    name = "cg"

    def precondition(self, r):
        """One application of the preconditioner [V per A] (the refinement's preconditioner)."""
        return self.precond(r)

    def solve(self, b, x0=None, *, atol, maxiter):
        from granucond_fmu.solvers.amg import pcg

        t = time.perf_counter()
        # max|z| underestimates the error of an AMG-CG iterate by 2.5-2.8x (measured at 2e5
        # spheres): stop at a third of the tolerance
        x, info = pcg(self.sc.A, b, x0, self.precond, atol_z=atol / 3.0, maxiter=maxiter)
        return x, SolveInfo(self.name, iterations=int(info["iterations"]),
                            converged=bool(info["converged"]), z_inf=float(info["z_inf"]),
                            setup_seconds=self.setup_seconds,
                            solve_seconds=time.perf_counter() - t, history=info["history"])


class JacobiCG(_CGSolver):
    """CG with the Jacobi preconditioner: no setup, many cheap iterations."""

    name = "cg_jacobi"

    def __init__(self, A, **_):
        t = time.perf_counter()
        self.sc = _Scaled(A)
        inv = self.sc.s * self.sc.s
        self.precond = lambda r: inv * r
        self.setup_seconds = time.perf_counter() - t


class AMGCG(_CGSolver):
    """CG with an aggregation-AMG V-cycle built on the scaled system."""

    name = "cg_amg"

    def __init__(self, A, **tuning):
        from granucond_fmu.solvers.amg import AMGPreconditioner

        t = time.perf_counter()
        self.sc = _Scaled(A)
        # the near-null space of the scaled system is 1/s (a constant potential, scaled): exact
        # and free, where AMG's own search for weakly linked clusters costs a sparse LU
        tuning.setdefault("near_null", 1.0 / self.sc.s)
        self.amg = AMGPreconditioner(self.sc.As, **tuning)
        s = self.sc.s
        amg = self.amg
        self.precond = lambda r: s * amg(s * r)
        self.setup_seconds = time.perf_counter() - t


SOLVERS = {"direct": DirectSolver, "cg_jacobi": JacobiCG, "cg_amg": AMGCG}


def choose(n_unknowns: int, requested: str = "auto") -> str:
    """The solver name for a system of n unknowns: the requested one, or for `auto` a direct
    factorisation while it is cheap and CG with AMG beyond."""
    if requested != "auto":
        if requested not in SOLVERS:
            raise ValueError(f"unknown solver {requested!r}; choose from auto, "
                             + ", ".join(SOLVERS))
        return requested
    limit = DIRECT_LIMIT_CHOLMOD if _cholmod is not None else DIRECT_LIMIT_SUPERLU
    return "direct" if n_unknowns <= limit else "cg_amg"


def direct_backend() -> str:
    return "cholmod" if _cholmod is not None else "superlu"
