"""Linear solvers for the Kirchhoff system A x = b of a contact network, behind one interface.

A is the symmetric positive definite M-matrix of the grounded unknowns [S], x the potentials [V],
b the injected currents [A]. Every solver works on the diagonally scaled matrix D^-1/2 A D^-1/2
(unit diagonal), which keeps a conductance contrast of 1e12 solvable.

`interface` (the `Solver` calls and the `SolveInfo` record), `scaling` (D^-1/2 A D^-1/2 and its
reference), `direct` (CHOLMOD or SuperLU factorisation), `cg` (CG with Jacobi or with AMG), `amg`
(the smoothed-aggregation AMG preconditioner and PCG in numba) and `registry` (the names `direct`,
`cg_jacobi`, `cg_amg`, `auto`; `choose` by size; `make`).

A backend (a distributed PETSc/hypre one, say) is one more module with a class built from A alone,
`cls(A)`, plus one entry in `registry.SOLVERS`. The class provides `name`, `exact` (True for a
factorisation) and two calls:

    solve(b, x0=None, *, atol, maxiter) -> (x, SolveInfo)
        x [V] for A x = b [A], stopped when the error estimate max|z| [V] <= atol
    precondition(r) -> z
        one application z = M^-1 r [V] of its preconditioner to a residual r [A], which the
        electrics' edge-form refinement uses as its correction step

Solvers see a symmetric sparse matrix and vectors only: this package may import numpy, scipy,
numba and `errors`, nothing of the network or the scene.
"""
