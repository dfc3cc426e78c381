"""Scratch timing for granucond_fmu.solvers.amg (not part of the package)."""
import sys, time, resource, os
import numpy as np, scipy.sparse as sp
from granucond_fmu.geometry.neighbors import sphere_pairs
from granucond_fmu.geometry.packings import fcc_block


def build(N, contrast=None, seed=1, frac=0.05, nblobs=6, blob=0.15, insulating=False):
    r = 0.5e-3; x = fcc_block(N, r, 0.999, 0.3e-6, seed=seed); n = len(x)
    i, j, d = sphere_pairs(x, np.full(n, r))
    a2 = ((2*r)**2 - d**2) * d**2 / (4*d**2); G = np.pi*np.sqrt(a2)/1.7e-8
    z = x[:, 2]; bot = z < z.min() + 0.3*r; top = z > z.max() - 0.3*r
    Gw = np.pi*np.sqrt(r**2 - (r - 1e-6)**2)/1.7e-8
    if contrast is not None:
        # spatial blobs of material B (highly conductive), weakly linked via mixed edges
        rng = np.random.default_rng(seed)
        lo, hi = x.min(0), x.max(0)
        B = np.zeros(n, bool)
        for _ in range(nblobs):
            c = lo + rng.uniform(0.2, 0.8, 3)*(hi - lo); rad = blob*(hi - lo).min()
            B |= np.linalg.norm(x - c, axis=1) < rad
        B |= rng.uniform(size=n) < frac
        bb = B[i] & B[j]; mix = B[i] ^ B[j]
        if insulating:  # material B is 1/contrast times as conductive: the clusters hang on weak links
            G = G * np.where(bb, 1.0/contrast, 1.0) * np.where(mix, 2.0/(1.0 + contrast), 1.0)
        else:
            G = G * np.where(bb, contrast, 1.0) * np.where(mix, 2.0/(1.0 + 1.0/contrast), 1.0)
    L = sp.coo_matrix((np.r_[-G, -G], (np.r_[i, j], np.r_[j, i])), shape=(n, n)).tocsr()
    A = (L + sp.diags(-np.asarray(L.sum(axis=1)).ravel() + Gw*(bot | top))).tocsr(); b = Gw*top*1.0
    s = 1/np.sqrt(A.diagonal()); As = (sp.diags(s) @ A @ sp.diags(s)).tocsr(); bs = b*s
    return As, bs, s


def rss_gb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def main(N, tol_v=3.3e-7, pyamg_tol=1e-6, theta=0.05, exact_candidate=False, reps=3):
    """Stops at max|s z| <= tol_v [V] (the error measured 2.5-2.8x max|s z|: 3x margin for 1e-6 V)."""
    from granucond_fmu.solvers.amg import AMGPreconditioner, pcg
    t = time.perf_counter(); A, b, s = build(N); tb = time.perf_counter() - t
    n = A.shape[0]
    print(f"N={N} n={n} nnz/row={A.nnz/n:.2f} build {tb:.2f}s rss {rss_gb():.2f} GB", flush=True)
    nn = 1.0 / s if exact_candidate else "auto"
    runs = []
    for rep in range(reps):  # the machine is shared: report the best of `reps` runs (all listed)
        t = time.perf_counter(); M = AMGPreconditioner(A, strength_theta=theta, near_null=nn); tset = time.perf_counter() - t
        t = time.perf_counter(); y, info = pcg(A, b, None, M, atol_z=tol_v, maxiter=500, z_weights=s); tsol = time.perf_counter() - t
        runs.append((tset + tsol, tset, tsol))
    print("  runs (total, setup, solve):", [tuple(round(v, 2) for v in r) for r in runs])
    _, tset, tsol = min(runs)
    rss_mine = rss_gb()
    yref, iref = pcg(A, b, y, M, atol_z=1e-14, maxiter=500, z_weights=s)
    err = np.abs(s * (y - yref)).max()
    print(f"amg   setup {tset:.2f} solve {tsol:.2f} total {tset+tsol:.2f} it {info['iterations']} lev {M.n_levels} "
          f"oc {M.operator_complexity:.3f} err {err:.2e} peak RSS {rss_mine:.2f} GB  (ref: {iref['iterations']} more its, z {iref['z_inf']:.1e})", flush=True)
    del M
    import pyamg
    runs = []
    for rep in range(reps):
        t = time.perf_counter(); ml = pyamg.smoothed_aggregation_solver(A); tps = time.perf_counter() - t
        res = []
        t = time.perf_counter(); yp = ml.solve(b, tol=pyamg_tol, accel="cg", residuals=res, maxiter=500); tpsol = time.perf_counter() - t
        runs.append((tps + tpsol, tps, tpsol))
    print("  runs (total, setup, solve):", [tuple(round(v, 2) for v in r) for r in runs])
    _, tps, tpsol = min(runs)
    errp = np.abs(s * (yp - yref)).max()
    print(f"pyamg SA setup {tps:.2f} solve {tpsol:.2f} total {tps+tpsol:.2f} it {len(res)-1} lev {len(ml.levels)} "
          f"oc {ml.operator_complexity():.3f} err {errp:.2e} peak RSS {rss_gb():.2f} GB; ratio total {(tps+tpsol)/(tset+tsol):.2f}", flush=True)


if __name__ == "__main__":
    main(int(float(sys.argv[1])), **(eval(sys.argv[2]) if len(sys.argv) > 2 else {}))
