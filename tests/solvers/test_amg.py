"""Tests of granucond_fmu.solvers.amg: smoothed-aggregation AMG preconditioner and PCG."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from granucond_fmu.solvers.amg import (AMGPreconditioner, build_prolongation, galerkin, galerkin_reference, pcg)
from granucond_fmu.geometry.neighbors import sphere_pairs
from granucond_fmu.geometry.packings import fcc_block
from tests.support import EPS, roundings

# e - z = (I - M A) e for an error e and its preconditioned residual z = M A e, so
# ||e||_A <= ||z||_A / (1 - rho) with rho the V-cycle's A-norm contraction, below 0.6 on these
# networks (test_vcycle_convergence_factor); taken for max|e| against max|z| it is an estimate
# (measured 1.2 .. 2.0 on the 2e4-sphere bed; 2.8 on the 200k one, whose test allows for it)
Z_TO_ERROR = 1.0 / (1.0 - 0.6)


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


def inverse_norm(A):
    """||A^-1||_inf of a grounded Laplacian: an M-matrix, whose inverse is >= 0, so that it is the
    largest entry of A^-1 1 (the potentials of a unit injection everywhere)."""
    return float(spla.spsolve(A.tocsc(), np.ones(A.shape[0])).max())


def direct_rounding(A, x):
    """The rounding of a direct solve of A x = b [units of x]: eps kappa_inf max|x|, the forward
    error of a backward-stable solve (Higham, Thm 7.2) with its dimension-dependent constant taken
    as 1 (random-sign accumulation)."""
    return EPS * inverse_norm(A) * float(abs(A).sum(axis=1).max()) * float(np.abs(x).max())


def product_rounding(A, P):
    """The rounding of R A P (R = P^T) at one entry, evaluated in two orders: sqrt(m) EPS times the
    largest entry of |P|^T |A| |P| (the absolute terms; the entries cancel, diagonals against the
    off-diagonals), m the most products summed into one entry, sqrt for rounding errors of random
    sign (Higham & Mary 2019; the worst case is m)."""
    one = lambda M: abs(M).astype(bool).astype(float)  # noqa: E731
    m = float((one(P).T @ one(A) @ one(P)).max())
    return float(np.sqrt(m)) * EPS * float((abs(P).T @ abs(A) @ abs(P)).max())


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
    # the stop (max|z| <= atol_z in y = x / s) and the reference's own rounding, span 1 V
    assert np.abs(s * y - x_ref).max() <= Z_TO_ERROR * 1e-12 * s.max() + direct_rounding(A, x_ref)
    # the residual recomputed by numba and by scipy: each entry b_i - sum_j a_ij y_j of <= k terms
    # rounds to (k + 1) EPS/2 of |b_i| + sum |a_ij y_j| either way (Higham, sec. 3.1)
    k = int(np.diff(As.indptr).max())
    scale = np.linalg.norm(np.abs(bs) + abs(As) @ np.abs(y))
    assert abs(info["residual_norm"] - np.linalg.norm(bs - As @ y)) <= roundings(2 * (k + 1), scale)


def test_fcc_network_matches_direct():
    A, b = fcc_network(8000)
    As, bs, s = scaled(A, b)
    x_ref = s * spla.splu(As.tocsc()).solve(bs)
    M = AMGPreconditioner(As)
    y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=100)
    assert info["converged"] and info["iterations"] <= 15
    # the stop at 1e-8 in y = x / s, in volts, and SuperLU's rounding of the reference
    assert np.abs(s * y - x_ref).max() <= (Z_TO_ERROR * 1e-8 * s.max()
                                           + direct_rounding(As, x_ref / s) * s.max())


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
            # measured 0.4 EPS of max |P|^T|A||P| here, against sqrt(m) = 25 EPS
            assert abs(Ac - ref).max() <= product_rounding(As, P)
            assert abs(Ac - Ac.T).max() <= product_rounding(As, P)  # c_IJ, c_JI: two orders
        # second level, built on the coarse matrix and candidate
        P2, _, _ = build_prolongation(ref, 0.05, 2.0 / 3.0, wc)
        ref2 = galerkin_reference(ref, P2)
        assert abs(galerkin(ref, P2) - ref2).max() <= product_rounding(ref, P2)


def test_prolongation_reproduces_candidate():
    """Away from the smoothing, P0 wc = w: check the tentative part via omega = 0."""
    A, b = fcc_network(4000)
    As, _, s = scaled(A, b)
    P, agg, wc = build_prolongation(As, 0.05, 0.0, 1.0 / s)
    v = P @ wc
    mask = agg >= 0
    # (w / ||w_agg||) ||w_agg||, one nonzero per row of P0: two roundings, (1 + u)^2 - 1 < 3 u
    assert np.allclose(v[mask], (1.0 / s)[mask], rtol=roundings(3), atol=0)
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
        # the exact cycle is symmetric (R = P^T, the post-smoother the pre-smoother's adjoint): the
        # difference is rounding, of the cycle and of two length-n inner products, bounded against
        # their absolute terms with c = sqrt(n) for random-sign errors (as the SuperLU test in
        # test_registry; measured 0.012 EPS-units here); an unsymmetric cycle is off by O(1e-2)
        scale = float(np.abs(Mu) @ np.abs(v) + np.abs(u) @ np.abs(Mv))
        assert abs(Mu @ v - u @ Mv) <= np.sqrt(len(u)) * EPS * scale
        assert Mu @ u > 0.0
        # linear: M(u + 2v) = Mu + 2 Mv to the cycle's rounding, about 100 roundings an entry (3
        # levels, a forward and a backward sweep over rows of <= 13 entries, R and P) at the scale
        # of |M(u + 2v)| <= 3 max|Mu|: 1e-12 = 4500 EPS/2 covers it (measured 5 EPS); a state kept
        # between calls would be O(1)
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
    assert info["z_inf"] == info["history"][-1] <= 1e-6 / s.max()  # the stopping test itself
    # z estimates the error: Z_TO_ERROR (measured 1.2 max|z| s.max here)
    y_ref, _ = pcg(As, bs, y, M, atol_z=1e-14 / s.max(), maxiter=100)
    assert np.abs(s * (y - y_ref)).max() <= Z_TO_ERROR * 1e-6


# --------------------------------------------------------------------------------------------------
# pcg edge cases
# --------------------------------------------------------------------------------------------------
def test_warm_start(fcc20k):
    As, bs, s, M = fcc20k
    y, info = pcg(As, bs, None, M, atol_z=1e-13, maxiter=100)
    y2, info2 = pcg(As, bs, y, M, atol_z=1e-11, maxiter=100)
    assert info2["iterations"] <= 1 and info2["converged"]
    # a start with max|z| <= 1e-13 moves by at most one step, ~ Z_TO_ERROR 1e-13 (measured: 0 steps)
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
    # As has a unit diagonal: z = r for both, and the error A^-1 r is at most ||As^-1||_inf atol_z
    # in y (840 here: 4.8e-10 V with s.max), plus the reference's rounding (4e-13 V); measured
    # 1.5e-12 V
    bound = inverse_norm(As) * 1e-12 * s.max() + direct_rounding(A, x_ref)
    for M in (None, lambda r: r / d):
        y, info = pcg(As, bs, None, M, atol_z=1e-12, maxiter=2000)
        assert info["converged"]
        assert np.abs(s * y - x_ref).max() <= bound


def test_weighted_stopping_test(fcc20k):
    As, bs, s, M = fcc20k
    y, info = pcg(As, bs, None, M, atol_z=1e-6, maxiter=100, z_weights=s)
    assert info["converged"] and info["z_inf"] <= 1e-6  # the stopping test itself
    y_ref, _ = pcg(As, bs, y, M, atol_z=1e-14, maxiter=100, z_weights=s)
    # max|z| estimates, not bounds, the error: measured 1.55e-6 V here for max|s z| = 0.76e-6,
    # 2.0 max|s z| = 1 / (1 - 0.52), the asymptotic V-cycle factor; bound with rho = 0.6
    assert np.abs(s * (y - y_ref)).max() <= Z_TO_ERROR * 1e-6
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
    # eps x contrast = 2.2e-8 V: the assembled diagonal rounds the weak links to that; the
    # reference is good to 1/10 of the 1e-6 V checked
    assert noise < 1e-7
    M = AMGPreconditioner(As)
    assert M.n_clusters > 50
    y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=200)
    assert info["converged"] and info["iterations"] <= 60
    # 1e-6 V, the accuracy this case promises, is above the stop's Z_TO_ERROR 1e-8 s.max (2e-10 V;
    # 2.5e-8 V with the test in volts below) plus the reference's noise (< 1e-7 V); measured 2e-8 V
    assert np.abs(s * y - x_ref).max() < 1e-6
    y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=200, z_weights=s)  # test in volts
    assert info["converged"] and info["iterations"] <= 60
    assert np.abs(s * y - x_ref).max() < 1e-6  # as above
    for kw in (dict(near_null=1.0 / s), dict(keep_isolated=True)):
        M = AMGPreconditioner(As, **kw)
        y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=200)
        assert info["converged"] and info["iterations"] <= 60
        assert np.abs(s * y - x_ref).max() < 1e-6  # as above
    # the test is discriminating: the constant candidate does not get there
    M = AMGPreconditioner(As, near_null=None)
    y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=60)
    assert np.abs(s * y - x_ref).max() > 1e-5  # 10x the accepted error; measured 0.5 V


def test_contrast_1e12_to_noise_floor():
    """At contrast 1e12 an assembled float64 matrix fixes the potentials only to ~1e-4 V (two direct
    solves disagree by that much; rounding of a_ii ~ 1e12 G against G-sized links). The AMG-PCG
    must land within that noise of the direct solution, where the constant candidate is 5e-2 V off."""
    As, bs, s, x_ref, noise = contrast_case(1e12)
    # eps x contrast = 2.2e-4 V (measured 2.1e-4): well above 1e-7 (the problem is ill-determined,
    # the premise), below 1e-3 (within a factor 5 of the prediction)
    assert 1e-7 < noise < 1e-3
    M = AMGPreconditioner(As)
    y, info = pcg(As, bs, None, M, atol_z=1e-8, maxiter=200)
    assert info["converged"] and info["iterations"] <= 80
    err = np.abs(s * y - x_ref).max()
    # the reference and the AMG each carry about `noise` of float64 error, the AMG's stop ~2e-10 V
    # (Z_TO_ERROR 1e-8 s.max); 1e-6 V the promised accuracy where the noise is small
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
    assert np.abs(s * (y - y_ref)).max() < 1e-6  # 3.3e-7 x 2.8 (measured) = 9.2e-7 V
