"""Conjugate gradients on the network system A x = b with a preconditioner applied as
D^-1/2 M^-1 D^-1/2 to the scaled matrix, so that the preconditioned residual z = M^-1 r is in
volts and max|z| is the error estimate the iteration stops on:

    cg_jacobi  Jacobi: z = r_i / A_ii is the per-node scaled residual; cheap per iteration, but the
               iteration count grows with the bed height and z misleads at high contrast
    cg_amg     an aggregation AMG V-cycle (granucond_fmu.solvers.amg); z estimates the error itself
"""

from __future__ import annotations

import time

from granucond_fmu.solvers.amg import AMGPreconditioner, pcg
from granucond_fmu.solvers.interface import SolveInfo
from granucond_fmu.solvers.scaling import Scaled


class _CGSolver:
    """PCG with `self.precond` (set by each subclass's __init__) on the unscaled A."""

    name = "cg"
    exact = False

    def precondition(self, r):
        """One application of the preconditioner [V per A] (the refinement's preconditioner)."""
        return self.precond(r)

    def solve(self, b, x0=None, *, atol, maxiter):
        """x [V] from x0 (default 0) until max|z| <= atol / 3 [V] or maxiter iterations."""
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

    def __init__(self, A):
        t = time.perf_counter()
        self.sc = Scaled(A)
        inv = self.sc.s * self.sc.s
        self.precond = lambda r: inv * r
        self.setup_seconds = time.perf_counter() - t


class AMGCG(_CGSolver):
    """CG with an aggregation-AMG V-cycle built on the scaled system; `tuning`: keyword arguments
    of AMGPreconditioner (theta, omega, ...), checked by it."""

    name = "cg_amg"

    def __init__(self, A, **tuning):
        t = time.perf_counter()
        self.sc = Scaled(A)
        # the near-null space of the scaled system is 1/s (a constant potential, scaled): exact
        # and free, where AMG's own search for weakly linked clusters costs a sparse LU
        tuning.setdefault("near_null", 1.0 / self.sc.s)
        self.amg = AMGPreconditioner(self.sc.As, **tuning)
        s = self.sc.s
        amg = self.amg
        self.precond = lambda r: s * amg(s * r)
        self.setup_seconds = time.perf_counter() - t
