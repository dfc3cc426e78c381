"""Tests of granucond_fmu.solvers.amg: smoothed-aggregation AMG preconditioner and PCG."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from granucond_fmu.solvers.amg import (AMGPreconditioner, build_prolongation, galerkin, galerkin_reference, pcg)
from granucond_fmu.geometry.neighbors import sphere_pairs
from granucond_fmu.geometry.packings import fcc_block


# --------------------------------------------------------------------------------------------------
# test networks
# --------------------------------------------------------------------------------------------------
def scaled(A, b):
    s = 1.0 / np.sqrt(A.diagonal())
    return (sp.diags(s) @ A @ sp.diags(s)).tocsr(), b * s, s


def grid_laplacian(shape, g=1.0):
    """Unit-conductance grid, first x-layer tied to 0 V and last to 1 V through conductance g."""
    dims = [sp.diags([-np.ones(m - 1), -np.ones(m - 1)], [-1, 1], shape=(m, m)) for m in shape]
    n = int(np.prod(shape))
    L = sp.csr_matrix((n, n))
    for k, Dk in enumerate(dims):
        ops = [sp.identity(m) for m in shape]
        ops[k] = Dk
        M = ops[0]
        for o in ops[1:]:
            M = sp.kron(M, o)
        L = L + M
    L = L.tocsr()
    idx = np.arange(n).reshape(shape)
    lo = np.zeros(n, bool)
    hi = np.zeros(n, bool)
    lo[idx[0].ravel()] = True
    hi[idx[-1].ravel()] = True
    A = (L + sp.diags(-np.asarray(L.sum(axis=1)).ravel() + g * (lo | hi))).tocsr()
    return A, g * hi * 1.0


def fcc_network(N, contrast=None, frac=0.15, nblobs=3, blob=0.12, seed=1):
    """The benchmark network (perturbed FCC, plates at the floor 0 V and the lid 1 V). With contrast:
    material B (spatial blobs plus a random fraction of the spheres) has contacts `contrast` times
    more conductive between two B spheres and about 2x (series of two half contacts) for mixed ones,
    i.e. highly conductive clusters hanging on comparatively weak links."""
    r = 0.5e-3
    x = fcc_block(N, r, 0.999, 0.3e-6, seed=seed)
    n = len(x)
    i, j, d = sphere_pairs(x, np.full(n, r))
    a2 = ((2 * r) ** 2 - d ** 2) * d ** 2 / (4 * d ** 2)
    G = np.pi * np.sqrt(a2) / 1.7e-8
    z = x[:, 2]
    bot = z < z.min() + 0.3 * r
    top = z > z.max() - 0.3 * r
    Gw = np.pi * np.sqrt(r ** 2 - (r - 1e-6) ** 2) / 1.7e-8
    if contrast is not None:
        rng = np.random.default_rng(seed)
        lo, hi = x.min(0), x.max(0)
        B = rng.uniform(size=n) < frac
        for _ in range(nblobs):
            c = lo + rng.uniform(0.2, 0.8, 3) * (hi - lo)
            B |= np.linalg.norm(x - c, axis=1) < blob * (hi - lo).min()
        G = G * np.where(B[i] & B[j], contrast, 1.0) * np.where(B[i] ^ B[j], 2.0 / (1.0 + 1.0 / contrast), 1.0)
    L = sp.coo_matrix((np.r_[-G, -G], (np.r_[i, j], np.r_[j, i])), shape=(n, n)).tocsr()
    A = (L + sp.diags(-np.asarray(L.sum(axis=1)).ravel() + Gw * (bot | top))).tocsr()
    return A, Gw * top * 1.0


@pytest.fixture(scope="module")
def fcc20k():
    A, b = fcc_network(20000)
    As, bs, s = scaled(A, b)
    return As, bs, s, AMGPreconditioner(As)


def a_norm(A, e):
    return float(np.sqrt(e @ (A @ e)))


# --------------------------------------------------------------------------------------------------
# accuracy against direct solves
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(100, 100), (24, 24, 24)])
def test_grid_laplacian_matches_spsolve(shape):
    A, b = grid_laplacian(shape)
    As, bs, s = scaled(A, b)
    x_ref = spla.spsolve(A.tocsc(), b)
    M = AMGPreconditioner(As)
    assert M.n_levels >= 3
    y, info = pcg(As, bs, None, M, atol_z=1e-12, maxiter=100)
    assert info["converged"]
    assert info["iterations"] <= 25
    assert np.abs(s * y - x_ref).max() < 1e-8  # span 1 V
    assert abs(info["residual_norm"] - np.linalg.norm(bs - As @ y)) <= 1e-14 * np.linalg.norm(bs)


def test_fcc_network_matches_direct():
    A, b = fcc_network(8000)
    As, bs, s = scaled(A, b)
    x_ref = s * spla.splu(As.tocsc()).solve(bs)
    M = AMGPreconditioner(As)
    y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=100)
    assert info["converged"] and info["iterations"] <= 15
    assert np.abs(s * y - x_ref).max() < 1e-8


# --------------------------------------------------------------------------------------------------
# the fast kernels against the slow references
# --------------------------------------------------------------------------------------------------
def test_galerkin_matches_scipy_reference():
    A, b = fcc_network(6000)
    As, _, s = scaled(A, b)
    for w in (None, 1.0 / s):  # constant and non-constant candidate
        P, agg, wc = build_prolongation(As, 0.05, 2.0 / 3.0, w)
        assert P.shape[1] == agg.max() + 1 and P.shape[1] < As.shape[0] / 5
        for parallel in (True, False):
            Ac = galerkin(As, P, parallel)
            ref = galerkin_reference(As, P)
            assert abs(Ac - ref).max() <= 1e-14 * abs(ref).max()
            assert abs(Ac - Ac.T).max() <= 1e-14 * abs(ref).max()
        # second level, built on the coarse matrix and candidate
        P2, _, _ = build_prolongation(ref, 0.05, 2.0 / 3.0, wc)
        ref2 = galerkin_reference(ref, P2)
        assert abs(galerkin(ref, P2) - ref2).max() <= 1e-14 * abs(ref2).max()


def test_prolongation_reproduces_candidate():
    """Away from the smoothing, P0 wc = w: check the tentative part via omega = 0."""
    A, b = fcc_network(4000)
    As, _, s = scaled(A, b)
    P, agg, wc = build_prolongation(As, 0.05, 0.0, 1.0 / s)
    v = P @ wc
    mask = agg >= 0
    assert np.allclose(v[mask], (1.0 / s)[mask], rtol=1e-13)
    assert np.all(v[~mask] == 0.0)


# --------------------------------------------------------------------------------------------------
# the preconditioner as an operator
# --------------------------------------------------------------------------------------------------
def test_preconditioner_symmetric_positive_definite(fcc20k):
    As, _, _, M = fcc20k
    rng = np.random.default_rng(3)
    for _ in range(3):
        u, v = rng.standard_normal((2, As.shape[0]))
        Mu, Mv = M(u), M(v)
        scale = np.sqrt((Mu @ u) * (Mv @ v))
        assert abs(Mu @ v - u @ Mv) <= 1e-12 * scale
        assert Mu @ u > 0.0
        # linear: M(u + 2v) = Mu + 2 Mv
        assert np.abs(M(u + 2.0 * v) - (Mu + 2.0 * Mv)).max() <= 1e-12 * np.abs(Mu).max()
        # does not modify its argument and is repeatable
        u0 = u.copy()
        assert np.array_equal(M(u), Mu) and np.array_equal(u, u0)


def test_vcycle_convergence_factor(fcc20k):
    """Stationary V-cycle iteration e <- (I - M^-1 A) e from a random error: the measured A-norm
    reduction per cycle on this network rises from 0.05 (first cycle) to an asymptotic 0.52; assert
    every one of 12 cycles reduces the A-norm error by at least 1/0.6. Under CG the measured mean
    reduction of max|z| per iteration is 0.18 (16 iterations to atol 1e-9); assert < 0.25."""
    As, _, _, M = fcc20k
    rng = np.random.default_rng(5)
    e = rng.standard_normal(As.shape[0])
    na = a_norm(As, e)
    factors = []
    for _ in range(12):
        e = e - M(As @ e)
        nb = a_norm(As, e)
        factors.append(nb / na)
        na = nb
    assert max(factors) < 0.6, factors
    assert M.operator_complexity < 1.3
    assert M.n_levels >= 3
    _, bs, s, _ = fcc20k
    _, info = pcg(As, bs, None, M, atol_z=1e-9, maxiter=100)
    h = info["history"]
    assert (h[-1] / h[0]) ** (1.0 / info["iterations"]) < 0.25


def test_pcg_iterations_and_history(fcc20k):
    As, bs, s, M = fcc20k
    y, info = pcg(As, bs, None, M, atol_z=1e-6 / s.max(), maxiter=100)
    assert info["converged"] and info["iterations"] <= 12
    assert len(info["history"]) == info["iterations"] + 1
    assert info["z_inf"] == info["history"][-1] <= 1e-6 / s.max()
    # z estimates the error: the true error is of the same order as the final z
    y_ref, _ = pcg(As, bs, y, M, atol_z=1e-14 / s.max(), maxiter=100)
    assert np.abs(s * (y - y_ref)).max() < 1e-6


# --------------------------------------------------------------------------------------------------
# pcg edge cases
# --------------------------------------------------------------------------------------------------
def test_warm_start(fcc20k):
    As, bs, s, M = fcc20k
    y, info = pcg(As, bs, None, M, atol_z=1e-13, maxiter=100)
    y2, info2 = pcg(As, bs, y, M, atol_z=1e-11, maxiter=100)
    assert info2["iterations"] <= 1 and info2["converged"]
    assert np.abs(y2 - y).max() < 1e-10
    # a close start needs fewer iterations than a cold one
    cold = pcg(As, bs, None, M, atol_z=1e-9, maxiter=100)[1]["iterations"]
    warm = pcg(As, bs, y * (1 + 1e-4), M, atol_z=1e-9, maxiter=100)[1]["iterations"]
    assert warm < cold


def test_zero_rhs_and_maxiter(fcc20k):
    As, bs, s, M = fcc20k
    x, info = pcg(As, np.zeros_like(bs), None, M, atol_z=1e-9, maxiter=10)
    assert info["iterations"] == 0 and info["converged"] and not x.any()
    x, info = pcg(As, np.zeros_like(bs), np.ones_like(bs), M, atol_z=1e-9, maxiter=10)
    assert info["iterations"] == 0 and not x.any()
    x, info = pcg(As, bs, None, M, atol_z=1e-14, maxiter=3)
    assert not info["converged"] and info["iterations"] == 3 and np.all(np.isfinite(x))
    assert info["residual_norm"] < np.linalg.norm(bs)


def test_other_preconditioners():
    A, b = grid_laplacian((40, 40))
    As, bs, s = scaled(A, b)
    x_ref = spla.spsolve(A.tocsc(), b)
    d = As.diagonal()
    for M in (None, lambda r: r / d):
        y, info = pcg(As, bs, None, M, atol_z=1e-12, maxiter=2000)
        assert info["converged"]
        assert np.abs(s * y - x_ref).max() < 1e-8


def test_weighted_stopping_test(fcc20k):
    As, bs, s, M = fcc20k
    y, info = pcg(As, bs, None, M, atol_z=1e-6, maxiter=100, z_weights=s)
    assert info["converged"] and info["z_inf"] <= 1e-6
    y_ref, _ = pcg(As, bs, y, M, atol_z=1e-14, maxiter=100, z_weights=s)
    # max|z| estimates, not bounds, the error: measured 1.55e-6 V here for max|s z| <= 1e-6
    assert np.abs(s * (y - y_ref)).max() < 3e-6
    with pytest.raises(ValueError):
        pcg(As, bs, None, M, atol_z=1e-6, maxiter=10, z_weights=s[:-1])


def test_bad_input():
    A, b = grid_laplacian((10, 10))
    with pytest.raises(TypeError):
        AMGPreconditioner(A, no_such_option=1)
    with pytest.raises(ValueError):
        AMGPreconditioner(A, near_null=-np.ones(100))


# --------------------------------------------------------------------------------------------------
# two-material networks: highly conductive clusters on weak links
# --------------------------------------------------------------------------------------------------
def contrast_case(contrast):
    A, b = fcc_network(5000, contrast=contrast)
    As, bs, s = scaled(A, b)
    x_ref = s * spla.splu(As.tocsc()).solve(bs)
    # an independent direct solve (unscaled system): their disagreement is the float64 noise floor
    x_ref2 = spla.splu(A.tocsc()).solve(b)
    return As, bs, s, x_ref, float(np.abs(x_ref - x_ref2).max())


def test_contrast_1e8_within_1e6():
    """At contrast 1e8 the float64 problem is determined to ~1e-8 V, so 1e-6 V is checkable. The
    clusters' shift modes defeat the constant candidate (measured: no convergence in 300 iterations,
    1e-4 V off); the automatic candidate (one sparse LU over the weakly hung clusters) and the exact
    one (sqrt of the unscaled diagonal) both meet 1e-6 V."""
    As, bs, s, x_ref, noise = contrast_case(1e8)
    assert noise < 1e-7
    M = AMGPreconditioner(As)
    assert M.n_clusters > 50
    y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=200)
    assert info["converged"] and info["iterations"] <= 60
    assert np.abs(s * y - x_ref).max() < 1e-6
    y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=200, z_weights=s)  # test in volts
    assert info["converged"] and info["iterations"] <= 60
    assert np.abs(s * y - x_ref).max() < 1e-6
    for kw in (dict(near_null=1.0 / s), dict(keep_isolated=True)):
        M = AMGPreconditioner(As, **kw)
        y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=200)
        assert info["converged"] and info["iterations"] <= 60
        assert np.abs(s * y - x_ref).max() < 1e-6
    # the test is discriminating: the constant candidate does not get there
    M = AMGPreconditioner(As, near_null=None)
    y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=60)
    assert np.abs(s * y - x_ref).max() > 1e-5


def test_contrast_1e12_to_noise_floor():
    """At contrast 1e12 an assembled float64 matrix fixes the potentials only to ~1e-4 V (two direct
    solves disagree by that much; rounding of a_ii ~ 1e12 G against G-sized links). The AMG-PCG
    must land within that noise of the direct solution, where the constant candidate is 5e-2 V off."""
    As, bs, s, x_ref, noise = contrast_case(1e12)
    assert 1e-7 < noise < 1e-3
    M = AMGPreconditioner(As)
    y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=200)
    assert info["converged"] and info["iterations"] <= 80
    err = np.abs(s * y - x_ref).max()
    assert err < 2.0 * noise + 1e-6
    M = AMGPreconditioner(As, near_null=None)
    y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=80)
    assert np.abs(s * y - x_ref).max() > 10 * noise


@pytest.mark.slow
def test_benchmark_200k_network():
    A, b = fcc_network(200000)
    As, bs, s = scaled(A, b)
    M = AMGPreconditioner(As)
    # measured here: error = 2.5-2.8 x max|s z| at every iteration 6..15 (z estimates, it does not
    # bound the error; ~1/(1 - 0.52), the asymptotic V-cycle factor): stop at 1/3 of the target
    y, info = pcg(As, bs, None, M, atol_z=3.3e-7, maxiter=100, z_weights=s)
    assert info["converged"] and info["iterations"] <= 14
    y_ref, _ = pcg(As, bs, y, M, atol_z=1e-14, maxiter=100, z_weights=s)
    assert np.abs(s * (y - y_ref)).max() < 1e-6
