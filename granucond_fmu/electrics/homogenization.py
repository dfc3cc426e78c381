"""Effective conductivity tensor of a periodic cell of the contact network (periodic homogenisation).

The cell is a box of sides L (volume V = L_x L_y L_z) periodic along all three axes; each contact e
joins node i to the image of node j with branch vector b_e = x_j + s_e - x_i [m] (s_e the image
shift, `ContactNetwork.pshift`). Under a macroscopic field E [V/m] the potential is
phi_i = -E.x_i + w_i with a periodic fluctuation w [V]; the current of contact e from i to j is

    I_e = G_e (phi_i - phi_j(image)) = G_e (E.b_e + w_i - w_j)                          [A]

Kirchhoff at every node, A^T I = 0 with the incidence A (A_ei = 1, A_ej = -1), gives

    L w = -A^T G B E,     L = A^T G A (the Laplacian of the periodic graph)

and the mean current density is J = (1/V) sum_e I_e b_e = sigma_eff E with

    sigma_eff = (1/V) B^T (G - G A L^+ A^T G) B = (1/V) sum_e G_e d_e d_e^T           [S/m]

where d_e (3,) are the contact's drops under the three unit fields (columns of D = B + A W, W the
fluctuations of E = e_x, e_y, e_z). The last form (the dissipation, E^T sigma E = power per volume)
is what is returned: a Gram matrix, symmetric positive semi-definite by construction; the flux form
(1/V) B^T G D equals it for an exact W and is reported as a check.

L is singular: w is defined up to a constant on each connected component. A component that does not
wrap around the box (no cycle with a nonzero net image shift: a finite cluster) carries no current
under any E (its exact fluctuation is w = E.u, u the unwrapped positions); it is found by unwrapping
each component along a breadth-first tree and left out (`unwrap_components`). Each wrapping component
gets one node pinned at w = 0; the rest is the grounded Laplacian the package's solvers take (direct
or CG-AMG, one set-up for the three right-hand sides), refined with residuals summed contact by
contact and certified by the per-node scaled residual.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numba as nb
import numpy as np

from granucond_fmu.errors import SceneError, SetupError, SolverError
from granucond_fmu.network.assembly import laplacian
from granucond_fmu.solvers import registry as solvers


@dataclass
class EffectiveConductivity:
    """sigma_eff of a periodic cell and what certifies it (SI units)."""

    sigma: np.ndarray  # (3, 3) [S/m], symmetric positive semi-definite
    eigenvalues: np.ndarray  # (3,) [S/m], ascending
    eigenvectors: np.ndarray  # (3, 3), columns: the principal axes
    volume: float  # cell volume V [m^3]
    n_contacts: int  # contacts of G > 0
    n_nodes: int
    wrapping_nodes: int  # nodes in components that wrap around the box (can carry current)
    wrapping_components: int
    method: str
    iterations: int
    residual: float  # max per-node |Kirchhoff residual| / (L_ii |E| L_max) over the three fields
    flux_mismatch: float  # max |flux form - energy form| / max |sigma| (0 when sigma = 0)


def branch_vectors(net) -> np.ndarray:
    """b_e = node_pos[nj] + pshift - node_pos[ni] (k, 3) [m] of the particle-particle contacts."""
    if net.pshift is None:
        raise SetupError("the contact network has no periodic image shifts (pshift): build it "
                         "with the contacts of a periodic box (Scene.periodic_cell)")
    pos = np.asarray(net.node_pos, float)
    return pos[net.nj] + np.asarray(net.pshift, float) - pos[net.ni]


def _adjacency(n, a, b):
    """CSR adjacency of the undirected edges (a_e, b_e): indptr, neighbour, edge, sign (+1 when the
    neighbour is the edge's b end)."""
    ends = np.concatenate([a, b])
    nbr = np.concatenate([b, a])
    edge = np.concatenate([np.arange(len(a)), np.arange(len(a))])
    sign = np.concatenate([np.ones(len(a)), -np.ones(len(a))])
    order = np.argsort(ends, kind="stable")
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(ends, minlength=n), out=indptr[1:])
    return (indptr, nbr[order].astype(np.int64), edge[order].astype(np.int64), sign[order])


@nb.njit(cache=True)
def _unwrap(n, indptr, nbr, edge, sign, bvec, tol2):
    """Breadth-first unwrapping: root (n,) of each node's component, wraps (n,) True where the
    component has a cycle of nonzero net image shift, u (n, 3) unwrapped positions from the root."""
    u = np.zeros((n, 3))
    root = np.full(n, -1, np.int64)
    wraps = np.zeros(n, np.bool_)
    queue = np.empty(n, np.int64)
    for s in range(n):
        if root[s] >= 0:
            continue
        root[s] = s
        head = 0
        tail = 1
        queue[0] = s
        while head < tail:
            i = queue[head]
            head += 1
            for k in range(indptr[i], indptr[i + 1]):
                j = nbr[k]
                e = edge[k]
                if root[j] < 0:
                    root[j] = s
                    for c in range(3):
                        u[j, c] = u[i, c] + sign[k] * bvec[e, c]
                    queue[tail] = j
                    tail += 1
                else:
                    w2 = 0.0
                    for c in range(3):
                        w = u[i, c] + sign[k] * bvec[e, c] - u[j, c]
                        w2 += w * w
                    if w2 > tol2:
                        wraps[s] = True
    out = np.empty(n, np.bool_)
    for i in range(n):
        out[i] = wraps[root[i]]
    return root, out, u


def unwrap_components(n, a, b, bvec, side):
    """Components of the graph of n nodes and edges a -> b with branch vectors bvec (k, 3) [m] in a
    periodic box of sides `side` (3,) [m]: (root (n,) the component's first node, wraps (n,) bool,
    u (n, 3) [m] positions unwrapped from the root). A cycle's net shift is a lattice vector of the
    box, so a winding longer than half the shortest side is a wrap (rounding is far below it)."""
    indptr, nbr, edge, sign = _adjacency(n, np.asarray(a, np.int64), np.asarray(b, np.int64))
    tol = 0.5 * float(np.min(side))
    return _unwrap(n, indptr, nbr, edge, sign, np.ascontiguousarray(bvec, float), tol * tol)


def unwrap_components_reference(n, a, b, bvec, side):
    """Slow, obvious reference of `unwrap_components` (plain Python breadth-first search)."""
    adj = [[] for _ in range(n)]
    for e, (i, j) in enumerate(zip(np.asarray(a).tolist(), np.asarray(b).tolist())):
        adj[i].append((j, e, 1.0))
        adj[j].append((i, e, -1.0))
    tol = 0.5 * float(np.min(side))
    root = np.full(n, -1, np.int64)
    u = np.zeros((n, 3))
    wraps_of = {}
    for s in range(n):
        if root[s] >= 0:
            continue
        root[s] = s
        wraps_of[s] = False
        q = deque([s])
        while q:
            i = q.popleft()
            for j, e, sg in adj[i]:
                if root[j] < 0:
                    root[j] = s
                    u[j] = u[i] + sg * bvec[e]
                    q.append(j)
                elif np.linalg.norm(u[i] + sg * bvec[e] - u[j]) > tol:
                    wraps_of[s] = True
    return root, np.array([wraps_of[root[i]] for i in range(n)], bool), u


def _check_bodies(net, side):
    """SetupError for a rigid body (a node of several spheres) as wide as half the periodic cell
    along an axis: its spheres were wrapped to opposite faces (or it is too large for the cell),
    so its node position is not that of one image."""
    node = np.asarray(net.node_of_particle, np.int64)
    if net.x is None or len(node) == net.n_nodes:
        return  # one sphere per node
    ok = node >= 0
    x = np.asarray(net.x, float)[ok]
    lo = np.full((net.n_nodes, 3), np.inf)
    hi = np.full((net.n_nodes, 3), -np.inf)
    np.minimum.at(lo, node[ok], x)
    np.maximum.at(hi, node[ok], x)
    bad = np.flatnonzero(np.any(hi - lo >= 0.5 * np.asarray(side), axis=1))
    if len(bad):
        k = int(bad[0])
        raise SetupError(f"node {k}: a rigid body whose spheres lie {np.max(hi[k] - lo[k]):.6g} m "
                         "apart, half the periodic cell or more: give the spheres of each body "
                         "unwrapped (as one piece, narrower than half the cell)")


def _inflow(n, a, b, current):
    """Net current into each node [A] of edge currents from a to b."""
    return np.bincount(b, current, minlength=n) - np.bincount(a, current, minlength=n)


def effective_conductivity(net, lo, hi, *, solver: str = "auto", tol: float = 1e-7,
                           maxiter: int = 10000) -> EffectiveConductivity:
    """sigma_eff [S/m] of the periodic cell [lo, hi] (3,) [m] of `net` (see the module docstring):
    three unit-field solves on one solver set-up (`solver`: a registry name or auto; `tol` the
    error of the fluctuations relative to |E| L_max, iterative solvers; a factorisation is refined
    to rounding)."""
    side = np.asarray(hi, float) - np.asarray(lo, float)
    V = float(np.prod(side))
    N = int(net.n_nodes)
    G = np.asarray(net.G, float)
    on = G > 0.0
    a = np.asarray(net.ni, np.int64)[on]
    b = np.asarray(net.nj, np.int64)[on]
    G = G[on]
    bvec = branch_vectors(net)[on]
    _check_bodies(net, side)
    root, wraps, _ = unwrap_components(N, a, b, bvec, side)
    keep = wraps[a]  # both ends share the component
    a, b, G, bvec = a[keep], b[keep], G[keep], bvec[keep]
    pinned = wraps & (root == np.arange(N))
    unknown = wraps & ~pinned
    uidx = np.full(N, -1, np.int64)
    uidx[unknown] = np.arange(int(unknown.sum()))
    n_u = int(unknown.sum())
    span = float(np.max(side))  # |E| L_max [V] for a unit field
    D = np.zeros((len(G), 3))  # the drops of the three unit fields
    method, iterations, residual = "none", 0, 0.0
    if n_u:
        A = laplacian(n_u, uidx[a], uidx[b], G)
        name = solvers.choose(n_u, solver)
        slv = solvers.make(name, A)
        floor = 64 * np.finfo(float).eps * span
        target = floor if getattr(slv, "exact", False) else max(tol * span, floor)
        method = slv.name
        for k in range(3):
            w = np.zeros(N)
            rhs = _inflow(N, a, b, G * bvec[:, k])[unknown]
            x, info = slv.solve(rhs, None, atol=target, maxiter=maxiter)
            iterations += info.iterations
            w[unknown] = x
            # refinement with the residual summed contact by contact (the assembled L rounds the
            # small conductances of a node with huge ones away)
            best = (np.inf, w.copy())
            for _ in range(50):
                r = _inflow(N, a, b, G * (bvec[:, k] + w[a] - w[b]))[unknown]
                z = slv.precondition(r)
                zmax = float(np.max(np.abs(z)))
                if not zmax < best[0]:
                    break  # rounding reached: the correction no longer shrinks
                best = (zmax, w.copy())
                if zmax <= target:
                    break
                w[unknown] += z
                iterations += 1
            w = best[1]
            if best[0] > max(tol * span, floor):
                raise SolverError(f"the effective-conductivity solve along {'xyz'[k]} did not "
                                  f"reach hypre_convergence_tolerance = {tol:g} (error estimate "
                                  f"{best[0] / span:.2e} of |E| L); raise hypre_max_iterations or "
                                  "choose solver = 'direct'")
            D[:, k] = bvec[:, k] + w[a] - w[b]
            r = _inflow(N, a, b, G * D[:, k])[unknown]
            residual = max(residual, float(np.max(np.abs(r) / A.diagonal())) / span)
    GD = G[:, None] * D
    sigma = np.zeros((3, 3))
    for k in range(3):
        for m in range(k, 3):
            sigma[k, m] = sigma[m, k] = float(D[:, k] @ GD[:, m]) / V
    flux = bvec.T @ GD / V
    smax = float(np.max(np.abs(sigma)))
    mismatch = float(np.max(np.abs(flux - sigma))) / smax if smax > 0 else 0.0
    ev, evec = np.linalg.eigh(sigma)
    return EffectiveConductivity(
        sigma=sigma, eigenvalues=ev, eigenvectors=evec, volume=V, n_contacts=int(on.sum()),
        n_nodes=N, wrapping_nodes=int(wraps.sum()), wrapping_components=int(pinned.sum()),
        method=method, iterations=iterations, residual=residual, flux_mismatch=mismatch)


def scene_effective_conductivity(scene, network) -> EffectiveConductivity:
    """sigma_eff [S/m] of the scene's periodic cell, of the network that network() builds (called
    once the cell is checked), with the scene's solver settings; SceneError unless the scene has
    a box periodic along x, y and z."""
    cell = scene.periodic_cell()
    if cell is None or not np.all(cell[2]):
        got = ("no periodic box" if cell is None else
               "periodic = [" + ", ".join(str(bool(v)).lower() for v in cell[2]) + "]")
        raise SceneError(f"the effective conductivity needs a periodic cell, got {got}: "
                         "periodic = [true, true, true] with box_lo and box_hi ([particles] "
                         "of a static packing, [simulation] of a moving one)", key="periodic",
                         value=None if cell is None else cell[2].tolist(), file=scene.file)
    c = scene.conductivity
    return effective_conductivity(network(), cell[0], cell[1], solver=c.solver,
                                  tol=c.hypre_convergence_tolerance,
                                  maxiter=c.hypre_max_iterations)
