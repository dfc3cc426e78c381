"""The solver package: one registry of names, the scaling kernel against its reference, and every
registered solver behind the same two calls (solve, precondition)."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg  # noqa: F401  (sp.linalg)

from granucond_fmu.network.assembly import laplacian
from granucond_fmu.scene import schema
from granucond_fmu.solvers import registry
from granucond_fmu.solvers.scaling import Scaled, scale_reference
from tests.support import EPS, REFINE_FLOOR, roundings


def _grounded_grid(n=12, seed=0, contrast=1e6):
    """The reduced Laplacian [S] of an n x n grid whose first row is tied to a 0 V plate."""
    rng = np.random.default_rng(seed)
    idx = np.arange(n * n).reshape(n, n)
    a = np.r_[idx[:, :-1].ravel(), idx[:-1, :].ravel()]
    b = np.r_[idx[:, 1:].ravel(), idx[1:, :].ravel()]
    g = 10.0 ** rng.uniform(0, np.log10(contrast), len(a))
    # the plate: Dirichlet ends are -1 in the laplacian's edge list
    a = np.r_[a, idx[0]]
    b = np.r_[b, np.full(n, -1)]
    g = np.r_[g, np.ones(n)]
    return laplacian(n * n, a, b, g).tocsr()


def test_scene_and_registry_share_one_list_of_names():
    assert schema.SOLVERS == registry.NAMES == ("auto", *registry.SOLVERS)
    assert schema.ELECTRICAL_CONDUCTIVITY["solver"].choices == registry.NAMES
    for name, cls in registry.SOLVERS.items():
        assert cls.name == name


def test_unknown_solver_names_the_value_and_the_closest_name():
    with pytest.raises(ValueError, match=r"unknown solver 'cg_amq'.*auto, direct.*'cg_amg'"):
        registry.choose(10, "cg_amq")


def test_auto_factors_small_systems_and_iterates_on_large_ones():
    assert registry.choose(10) == "direct"
    assert registry.choose(registry.direct_limit() + 1) == "cg_amg"
    assert registry.choose(10**7, "cg_jacobi") == "cg_jacobi"
    assert registry.direct_backend() in ("cholmod", "superlu")


def test_scaling_kernel_matches_the_two_products():
    A = _grounded_grid(seed=1)
    s = 1.0 / np.sqrt(A.diagonal())
    fast = Scaled(A).As
    ref = scale_reference(A, s)
    # a_ij s_i s_j either way: two products, one rounding each, in both (4 roundings relative)
    assert np.allclose(fast.toarray(), ref.toarray(), rtol=roundings(4), atol=0)
    assert np.allclose(fast.diagonal(), 1.0, rtol=roundings(4), atol=0)  # a_ii (1/sqrt a_ii)^2: 4
    assert (fast != fast.T).nnz == 0  # exactly symmetric
    # the one pass: each entry a_ij (s_i s_j) in CSR order, the kernel's arithmetic to the bit
    row = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
    assert np.array_equal(A.data * (s[row] * s[A.indices]), fast.data)
    with pytest.raises(ValueError, match="zero diagonal"):
        Scaled(sp.csr_matrix(np.diag([1.0, 0.0])))


@pytest.mark.parametrize("name", list(registry.SOLVERS))
def test_every_registered_solver_solves_and_preconditions(name):
    if name not in registry.available():
        pytest.skip(f"{name}: backend not installed (petsc: the `mpi` extra, README)")
    A = _grounded_grid(seed=2, contrast=1e3)
    x_true = np.random.default_rng(5).random(A.shape[0])
    b = A @ x_true
    solver = registry.make(name, A)
    x, info = solver.solve(b, None, atol=1e-10, maxiter=5000)  # a setting: the stop [V]
    assert info.method == name and info.converged
    # what the stop max|z| <= atol [V] implies for max|x - x_true| (A is an M-matrix: A^-1 >= 0,
    # so ||A^-1 diag(d)||_inf is the largest entry of A^-1 d): Jacobi's z = D^-1 r gives
    # e = A^-1 D z, at most ||A^-1 D||_inf atol (7.6e-7 V here, measured 8e-12); a multigrid z is
    # the error to the cycle's factor, 1 / (1 - 0.6) (test_amg's Z_TO_ERROR; petsc's hypre cycle is
    # not measured here: the Jacobi bound); a factorisation leaves eps kappa_inf max|x| (1.7e-11)
    inv = lambda d: float(sp.linalg.spsolve(A.tocsc(), d).max())  # noqa: E731
    jacobi = inv(A.diagonal()) * 1e-10
    bound = {"direct": EPS * inv(np.ones(len(b))) * float(abs(A).sum(axis=1).max()),
             "cg_jacobi": jacobi, "cg_amg": 2.5e-10, "petsc": jacobi}[name]
    assert np.max(np.abs(x - x_true)) <= bound
    z = solver.precondition(b - A @ np.zeros_like(b))
    assert z.shape == b.shape and np.all(np.isfinite(z))
    assert solver.exact == (name == "direct")
    if solver.exact:
        assert np.array_equal(z, x)  # both s * factor(s b): b - A 0 is b to the bit


@pytest.fixture
def superlu(monkeypatch):
    """The direct solver as on a machine without scikit-sparse: SuperLU instead of CHOLMOD."""
    from granucond_fmu.solvers import direct
    monkeypatch.setattr(direct, "cholmod_cholesky", None)
    monkeypatch.setattr(direct, "BACKEND", "superlu")
    assert registry.direct_backend() == "superlu"
    return direct


def test_superlu_preconditioner_is_symmetric_to_rounding(superlu):
    """z1.r2 = r1.z2 (z = M r) to the rounding of the two inner products and of the sweeps.

    Where the bound comes from: the exact M = S As^-1 S is symmetric, so z1.r2 - r1.z2 is rounding
    only. The computed z carries the sweeps' rounding, which enters each inner product as a sum of
    n terms, so the difference is bounded by the rounding of a length-n inner product over the
    absolute products, c eps (|z1|.|r2| + |r1|.|z2|), with c = n in the worst case (Higham, Thm
    3.1) and c ~ sqrt(n) for rounding errors of random sign (Higham & Mary 2019, the
    probabilistic bound with its constant ~1). A bound relative to |z1.r2| (1e-14 |a| before) is
    not a rounding bound: z1.r2 cancels (it is 19.7 here for an absolute sum of 272), and numpy
    2.4.6 / scipy 1.17.1 gave 6.7e-15 against 6.3e-15. Measured with c = sqrt(n) = 12 on this
    grid over 50 seeds: the symmetric-mode factor reaches 0.48 eps-units, a factor with partial
    pivoting (COLAMD, perm_r != perm_c, not symmetric to rounding) 485: the test tells them apart.
    """
    A = _grounded_grid(contrast=1e12)
    s = superlu.DirectSolver(A)
    assert s.backend == "superlu"
    n = A.shape[0]
    eps = np.finfo(float).eps
    rng = np.random.default_rng(1)
    for _ in range(3):
        r1, r2 = rng.standard_normal((2, n))
        z1, z2 = s.precondition(r1), s.precondition(r2)
        a, b = float(z1 @ r2), float(r1 @ z2)
        scale = float(np.abs(z1) @ np.abs(r2) + np.abs(r1) @ np.abs(z2))
        assert abs(a - b) <= np.sqrt(n) * eps * scale


@pytest.mark.parametrize("seed", [0, 2])
def test_default_backend_refines_a_12_decade_chain_to_rounding(seed):
    """The same chain with the machine's direct backend (CHOLMOD where scikit-sparse is installed,
    else SuperLU), against the exact partial series sums; the plain fixed-point refinement stopped
    at 1.8e-5 of the span (before electrics commit 6d2774e), unrestarted CG at 7.4e-11 with CHOLMOD
    on seed 2. Needs no ngspice: it sat in test_validation_fast.py, skipped without ngspice."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the top-level validation/
    from validation import cases, compare

    r = compare.run_case(cases.random_chain(10_000, 12, seed=seed), "shared", with_spice=False)
    assert r.passed, r.failures
    assert r.gc["dV"] <= REFINE_FLOOR  # the refinement's floor, 64 eps of the span


@pytest.mark.parametrize("seed", [0, 2])
def test_superlu_refines_a_12_decade_chain_to_rounding(superlu, seed):
    """1e4 nodes in series over 12 decades: eps kappa of the assembled A is ~0.3, so even its
    exact inverse contracts the fixed-point refinement only by 0.27 per step (SuperLU's factor
    0.53, CHOLMOD's 0.23 by luck of rounding) and the refinement goes on by CG, which stalled at
    5e-11 of the span without restarts (seed 0 with SuperLU, seed 2 with CHOLMOD too)."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the top-level validation/
    from validation import cases, compare

    c = cases.random_chain(10_000, 12, seed=seed)
    r = compare.run_case(c, "shared", with_spice=False)
    assert r.passed, r.failures
    assert r.gc["dV"] <= REFINE_FLOOR  # the refinement's floor, 64 eps of the span
