"""Direct solve of the scaled network system: Cholesky (CHOLMOD, from scikit-sparse, when
installed) or scipy's SuperLU in symmetric mode; exact to rounding, cost grows fast in 3D (fill-in).
"""

from __future__ import annotations

import time

import scipy.sparse.linalg as spla

from granucond_fmu.solvers.interface import SolveInfo
from granucond_fmu.solvers.scaling import Scaled

try:  # CHOLMOD: two orders of magnitude faster than SuperLU on 3D contact networks
    from sksparse.cholmod import cholesky as cholmod_cholesky
except Exception:  # pragma: no cover - depends on the machine
    cholmod_cholesky = None
# cholmod_cholesky: scikit-sparse's factorisation, None without it (DirectSolver then uses SuperLU);
# public so that a test can stand for a machine without scikit-sparse by setting it to None

BACKEND = "cholmod" if cholmod_cholesky is not None else "superlu"  # what DirectSolver factors with


class DirectSolver:
    """Cholesky / LU factorisation of the scaled system; solve() costs two triangular sweeps."""

    name = "direct"
    exact = True  # refined to rounding, not to the tolerance

    def __init__(self, A):
        t = time.perf_counter()
        self.sc = Scaled(A, fast=False)
        As = self.sc.As
        if cholmod_cholesky is not None:
            self._factor = cholmod_cholesky(As.tocsc())
        else:
            # symmetric mode, diagonal pivots only: the factor of an SPD matrix is L D L^T in LU
            # form (U = D L^T to rounding), which keeps precondition() symmetric (see there)
            lu = spla.splu(As.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
            self._factor = lu.solve
        self.backend = BACKEND
        self.setup_seconds = time.perf_counter() - t

    def __del__(self):
        # scikit-sparse's Factor (a Cython class without no_gc_clear) must not be freed by the
        # cyclic garbage collector: its tp_clear sets its Common to None and its dealloc then
        # frees through None (CHOLMOD_INVALID written into libpython's static data, the factor
        # leaked). Finalizers run before any tp_clear, so dropping it here frees it by
        # reference count, with its Common (fmu_src/wrapper/README.md; not shown to be the cause of
        # the FMU's crash at exit).
        self._factor = None

    def precondition(self, r):
        """The exact solve of the assembled (rounded) A: the refinement's preconditioner,
        z = S (P^T L^-T D^-1 L^-1 P) S r with S = diag(s).

        It is symmetric to rounding with either backend: CHOLMOD applies L^-T L^-1; SuperLU runs
        in symmetric mode with diagonal pivots only (diag_pivot_thresh=0: perm_r == perm_c), so
        P A P^T = L U with U = D L^T to 1 ulp and U^-1 L^-1 is the same map as L^-T D^-1 L^-1 to
        rounding. Measured on a 1e4-node chain over 12 decades: |z1.r2 - r1.z2| / |z1.r2| is
        2e-15 with SuperLU, 4e-15 with CHOLMOD. An explicit L^-T D^-1 L^-1 from SuperLU's lu.L and
        diag(lu.U) (spsolve_triangular) changed nothing there (fixed-point contraction 0.534 both,
        the same failure) at the cost of slower sweeps, so lu.solve is kept: the refinement's
        trouble on that chain was its CG (electrics.system._refine), not this operator's symmetry.
        """
        s = self.sc.s
        return s * self._factor(s * r)

    def solve(self, b, x0=None, *, atol, maxiter):
        """x = A^-1 b [V] by the factorisation; x0, atol and maxiter are not needed."""
        t = time.perf_counter()
        s = self.sc.s
        x = s * self._factor(s * b)
        return x, SolveInfo(self.name, iterations=1, converged=True, z_inf=0.0,
                            setup_seconds=self.setup_seconds,
                            solve_seconds=time.perf_counter() - t)
