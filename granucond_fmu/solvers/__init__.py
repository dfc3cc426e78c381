"""Linear solvers for the Kirchhoff system A x = b of a contact network, behind one interface.

`registry` names every solver (`direct`, `cg_jacobi`, `cg_amg`, `auto`) and chooses one by size;
`amg` is the smoothed-aggregation AMG preconditioner and PCG in numba. A distributed backend
(PETSc/hypre) slots in as one more registry entry with the same two calls (setup, solve). Solvers
see a symmetric sparse matrix and vectors only: this package may import numpy, scipy, numba and
`errors`, nothing of the network or the scene.
"""
