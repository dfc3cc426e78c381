"""What every solver of the reduced network system A x = b provides: the `Solver` calls and the
`SolveInfo` record a solve returns.

A is the symmetric positive definite M-matrix of the grounded unknowns [S], b the injected
currents [A], x the potentials [V]. A backend is a class built from A alone (`cls(A)`, setup
included); it offers the two calls of `Solver` and its `name` (the registry key).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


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


class Solver(Protocol):
    """The interface the electrics call (`ElectricSystem.solve` and its refinement).

    exact: True for a factorisation, whose refinement then runs to rounding rather than to the
    tolerance."""

    name: str
    exact: bool
    setup_seconds: float

    def solve(self, b: np.ndarray, x0: np.ndarray | None = None, *, atol: float,
              maxiter: int) -> tuple[np.ndarray, SolveInfo]:
        """x [V] with A x = b [A], stopped when the error estimate max|z| [V] <= atol or after
        maxiter iterations (a direct solver ignores both)."""
        ...

    def precondition(self, r: np.ndarray) -> np.ndarray:
        """One application z = M^-1 r [V] of the preconditioner to a residual r [A]: the
        correction step of the edge-form refinement (exact solve of the assembled A for a
        factorisation, one cycle for an iterative solver)."""
        ...
