"""DC electrics of a contact network: electrode boundary conditions, connected components, the
reduced Kirchhoff system, its solve, and the certified result.

Nodes are the particle nodes 0..N-1 of the network and one node per electrode mesh, N..N+M-1.
A voltage electrode is a Dirichlet node; a current electrode (a zero-current one included) is one
unknown node whose Kirchhoff row is its current balance, so the prescribed current is met to solver
precision. Only nodes that a path of positive conductance joins to a voltage electrode are unknowns;
the rest are floating: their potential is NaN and their currents zero.

Checks reported with every solve (docs/architecture.md): the per-node scaled residual
max |b - A x|_u / (A_uu span), the error estimate the solver stopped on, the balance of the electrode
currents |sum_m I_m| / max |I_m| (fails for an unconverged solve), and the power balance
sum G dV^2 = sum V_m I_m (holds even for unconverged CG, so it certifies the bookkeeping only).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numba as nb
import numpy as np
import scipy.sparse as sp

from granucond_fmu.errors import SetupError, SolverError
from granucond_fmu.network.assembly import laplacian
from granucond_fmu.network.build import ContactNetwork
from granucond_fmu.solvers import registry as solvers
from granucond_fmu.solvers.interface import SolveInfo


@nb.njit(cache=True)
def _find(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@nb.njit(cache=True)
def _union(parent, eu, ev, g):
    """Join, in the union-find forest `parent`, the ends of the edges (eu, ev) with g [S] > 0."""
    for e in range(eu.shape[0]):
        if g[e] > 0.0:
            a = _find(parent, eu[e])
            b = _find(parent, ev[e])
            if a != b:
                if a < b:
                    parent[b] = a
                else:
                    parent[a] = b


@nb.njit(cache=True)
def _roots(parent):
    for k in range(parent.shape[0]):
        parent[k] = _find(parent, k)
    return parent


@nb.njit(cache=True)
def components(n, eu, ev, g):
    """Component label of each node 0..n-1 over the edges (eu, ev) of positive conductance g [S]:
    the smallest node id of its component (union-find)."""
    parent = np.arange(n)
    _union(parent, eu, ev, g)
    return _roots(parent)


@nb.njit(cache=True)
def _edge_flux(a, b, g, phi, out):
    """out[b] += f, out[a] -= f for the edge currents f = g (phi_a - phi_b) [A]: the net current
    into each node, summed from potential differences (serial: the scatter has no races)."""
    for e in range(a.shape[0]):
        f = g[e] * (phi[a[e]] - phi[b[e]])
        out[b[e]] += f
        out[a[e]] -= f


def components_reference(n, eu, ev, g):
    """Reference of `components` with scipy.sparse.csgraph (labels differ, partition equal)."""
    from scipy.sparse.csgraph import connected_components

    m = g > 0
    adj = sp.coo_matrix((np.ones(m.sum()), (eu[m], ev[m])), shape=(n, n))
    return connected_components(adj, directed=False)[1]


def grounded_components(net: ContactNetwork, is_voltage) -> tuple[np.ndarray, np.ndarray, int]:
    """Which nodes of `net` a path of positive conductance joins to a voltage electrode.

    The graph has the particle nodes 0..N-1 and one node per electrode mesh, N..N+M-1; its edges
    are the particle-particle and particle-mesh contacts with G > 0 (a G = 0 contact is open).
    is_voltage: (M,) bool, True for a voltage electrode. Returns

        labels (N+M,)        component label of each node (`components`)
        grounded (N+M,)      True where the component holds a voltage electrode
        n_floating_clusters  the number of components of particle nodes that hold none (an
                             electrode alone in its component is no cluster)

    The unknowns of the Kirchhoff system and the nodes a SPICE netlist keeps are the grounded
    ones; the floating ones have no potential (NaN) and carry no current."""
    N, M = net.n_nodes, net.n_meshes
    # the pairs and the wall contacts joined group by group: no concatenated copy of the pairs
    labels = np.arange(N + M)
    _union(labels, np.asarray(net.ni), np.asarray(net.nj), np.asarray(net.G, float))
    _union(labels, np.asarray(net.wn), N + np.asarray(net.wm), np.asarray(net.wG, float))
    labels = _roots(labels)
    grounded = np.isin(labels, np.unique(labels[N + np.flatnonzero(is_voltage)]))
    n_floating_clusters = int(len(np.unique(labels[:N][~grounded[:N]])))
    return labels, grounded, n_floating_clusters


def untouched_electrodes(net: ContactNetwork) -> list[str]:
    """The electrode meshes of `net` (in mesh_ids order) that no contact of G > 0 touches: they
    carry no current whatever their value (in a static bed a voltage electrode there gives
    R = inf; `granucond solve` refuses it, as it refuses a current electrode cut off)."""
    touched = np.zeros(net.n_meshes, bool)
    touched[np.asarray(net.wm)[np.asarray(net.wG) > 0]] = True
    return [m for m, t in zip(net.mesh_ids, touched) if not t]


@dataclass
class ElectricState:
    """Result of one solve; potentials [V], currents [A], conductance-weighted checks [-]."""

    potential: np.ndarray  # (N_nodes,) node potentials, NaN where floating
    mesh_ids: list
    mesh_voltage: np.ndarray  # (M,) [V], NaN for a floating non-voltage electrode
    mesh_current: np.ndarray  # (M,) [A] from the mesh into the bed (prescribed for current meshes)
    mesh_current_kirchhoff: np.ndarray  # (M,) [A] summed over the mesh's contacts
    current: np.ndarray  # (k,) [A] particle-particle, from node ni to node nj
    wall_current: np.ndarray  # (kw,) [A] from the mesh into the particle
    method: str
    iterations: int
    converged: bool
    residual: float  # max per-node scaled residual / span
    error_estimate: float  # max |z| / span the iterative solver stopped on (0 for direct)
    power_balance: float  # |sum G dV^2 - sum V I| / sum G dV^2
    current_balance: float  # |sum_m I_m| / max_m |I_m|
    joule_power_unit: float  # sum G dV^2 [W] (beta = 1)
    span: float  # voltage span the tolerances refer to [V]
    n_unknowns: int
    floating_nodes: int
    floating_clusters: int
    setup_seconds: float = 0.0
    solve_seconds: float = 0.0
    history: list = field(default_factory=list)

    def mesh(self, mesh_id):
        k = self.mesh_ids.index(mesh_id)
        return float(self.mesh_voltage[k]), float(self.mesh_current[k])

    # --- saved state (simulation/saved_state.py composes the parts) ---------------------------
    def export_state(self) -> tuple[dict, dict]:
        """(plain values, arrays) of the state: the array fields as entries, the others as values,
        with the list of array entries ("arrays")."""
        meta, arrays = {}, {}
        for f in dataclasses.fields(self):
            a = getattr(self, f.name)
            if isinstance(a, np.ndarray):
                arrays[f.name] = a
            else:
                meta[f.name] = a
        meta["arrays"] = list(arrays)
        return meta, arrays

    @staticmethod
    def import_state(meta: dict, reader, net, where: str = "state") -> "ElectricState":
        """The ElectricState of `export_state` on network `net` (shapes checked against it);
        reader: a state_file.Reader over its entries, `meta` with its plain values restored."""
        M = net.n_meshes
        shapes = {"potential": (net.n_nodes,), "mesh_voltage": (M,), "mesh_current": (M,),
                  "mesh_current_kirchhoff": (M,), "current": (len(net.G),),
                  "wall_current": (len(net.wG),)}
        kw = {name: reader.array(name, "fi", shape=shape) for name, shape in shapes.items()}
        for name, types in (("mesh_ids", list), ("method", str), ("iterations", int),
                            ("converged", bool), ("residual", float), ("error_estimate", float),
                            ("power_balance", float), ("current_balance", float),
                            ("joule_power_unit", float), ("span", float), ("n_unknowns", int),
                            ("floating_nodes", int), ("floating_clusters", int),
                            ("setup_seconds", float), ("solve_seconds", float),
                            ("history", list)):
            kw[name] = reader.value(meta, name, types, where)
        return ElectricState(**kw)


class ElectricSystem:
    """The Kirchhoff system of one network with fixed electrode kinds; electrode values may change
    between solves without re-assembly (only the right-hand side depends on them).

    kinds: per mesh of net.mesh_ids, "voltage" or "current" (a zero-current electrode is "current"
    with value 0). The solver is set up at the first solve and kept."""

    def __init__(self, net: ContactNetwork, kinds, *, solver: str = "auto", tol: float = 1e-7,
                 maxiter: int = 10000, log=None, full_output: bool = False):
        t0 = time.perf_counter()
        self.net = net
        self.kinds = list(kinds)
        if len(self.kinds) != net.n_meshes:
            raise ValueError("one kind per electrode mesh is needed")
        for k in self.kinds:
            if k not in ("voltage", "current"):
                raise ValueError(f"electrode kind must be 'voltage' or 'current', got {k!r}")
        self.solver_name, self.tol, self.maxiter = solver, tol, maxiter
        self.log, self.full_output = log, full_output
        N, M = net.n_nodes, net.n_meshes
        self.is_voltage = np.array([k == "voltage" for k in self.kinds], bool)
        if not self.is_voltage.any():
            raise SetupError("no voltage electrode: the potentials have no reference; give at "
                             "least one mesh a voltage (e.g. the floor at 0 V)")
        label, grounded, self.floating_clusters = grounded_components(net, self.is_voltage)
        self.mesh_component = label[N:].copy()
        self.mesh_grounded = grounded[N:]
        unknown = grounded.copy()
        unknown[N + np.flatnonzero(self.is_voltage)] = False
        self.uidx = np.full(N + M, -1, np.int64)
        self.unknown_nodes = np.flatnonzero(unknown)
        self.uidx[self.unknown_nodes] = np.arange(len(self.unknown_nodes))
        self.n_unknowns = len(self.unknown_nodes)
        self.floating_nodes = int((~grounded[:N]).sum())
        # reduced system: particle-particle and wall edges in unknown indices (-1 = Dirichlet)
        # a zero-conductance edge may join a grounded node to a floating one: both ends must be in
        if grounded[:N].all():
            # every particle node is an unknown, numbered as the nodes (the particles come first):
            # the network's own arrays serve, no copies (1.4 GB at 1e7 spheres)
            pa, pb, pg = net.ni, net.nj, net.G
        else:
            pe = grounded[net.ni] & grounded[net.nj]
            pa, pb, pg = self.uidx[net.ni[pe]], self.uidx[net.nj[pe]], net.G[pe]
        we = grounded[net.wn] & grounded[N + net.wm]
        wu = self.uidx[net.wn[we]]
        wv = self.uidx[N + net.wm[we]]
        wg = net.wG[we]
        self.A = laplacian(self.n_unknowns, pa, pb, pg, more=[(wu, wv, wg)])
        # right-hand side = C @ mesh voltages + injected currents
        wm = net.wm[we]
        vmask = self.is_voltage[wm]
        # edge form of the system, for residuals that keep a tiny conductance beside a huge one:
        # in A's diagonal (1e6 + 1e-6) the small one has lost most of its digits; the voltage
        # electrodes are the slots n_unknowns.. of the potential vector
        self.vmeshes = np.flatnonzero(self.is_voltage)
        vslot = np.full(M, -1, np.int64)
        vslot[self.vmeshes] = self.n_unknowns + np.arange(len(self.vmeshes))
        wb = wv.copy()
        wb[vmask] = vslot[wm[vmask]]
        # edges: (end a, end b, conductance [S]) of the particle-particle, then the wall edges
        self.edges = ((pa, pb, pg), (wu, wb, wg))
        self.C = sp.csr_matrix((wg[vmask], (wu[vmask], wm[vmask])),
                               shape=(self.n_unknowns, M))
        self.assembly_seconds = time.perf_counter() - t0
        self._solver = None
        self._x = None

    @property
    def method(self) -> str:
        """The solver method this system's solves use ("direct", "cg_amg", ...): the scene's
        `solver` with "auto" resolved by the system's size."""
        return solvers.choose(self.n_unknowns, self.solver_name)

    @property
    def solver(self):
        """The solver set up at the first solve (a `solvers.interface.Solver`), None before."""
        return self._solver

    @property
    def solution(self) -> np.ndarray | None:
        """The unknown vector x [V] of the last solve (the warm start of the next), None before."""
        return self._x

    def set_solution(self, x) -> None:
        """Set the unknown vector [V] that the next solve warm-starts from (a restored state)."""
        x = np.asarray(x, float)
        if x.shape != (self.n_unknowns,):
            raise ValueError(f"solution of shape {x.shape}, expected ({self.n_unknowns},)")
        self._x = x.copy()

    # ------------------------------------------------------------------------------------------
    def _add_injected(self, b, values):
        """b[u] += I_m at the unknown node of each current electrode m (values: V or A per mesh)."""
        N = self.net.n_nodes
        for m in np.flatnonzero(~self.is_voltage):
            u = self.uidx[N + m]
            if u >= 0:
                b[u] += values[m]

    def rhs(self, values) -> np.ndarray:
        """b [A] for electrode values (V for voltage meshes, A for current meshes)."""
        values = np.asarray(values, float)
        b = self.C @ np.where(self.is_voltage, values, 0.0)
        self._add_injected(b, values)
        return b

    def residual(self, x, values) -> np.ndarray:
        """Kirchhoff residual [A] at the unknowns, b - A x, summed edge by edge from potential
        differences, so that it is accurate where A's assembled diagonal is not."""
        nU = self.n_unknowns
        phi = np.concatenate([x, np.asarray(values, float)[self.vmeshes]])
        r = np.zeros(nU + len(self.vmeshes))
        for a, b, g in self.edges:
            _edge_flux(a, b, g, phi, r)
        r = r[:nU]
        self._add_injected(r, values)
        return r

    def check_values(self, values) -> np.ndarray:
        """`values` (V for voltage meshes, A for current meshes) as a float array, or SetupError
        for a non-finite value or a nonzero current at an electrode cut off from every voltage
        electrode (ValueError for the wrong count)."""
        values = np.asarray(values, float)
        if values.shape != (self.net.n_meshes,):
            raise ValueError(f"expected {self.net.n_meshes} electrode values, got {values.shape}")
        for m, v in enumerate(values):
            if not np.isfinite(v):
                raise SetupError(f"electrode {self.net.mesh_ids[m]!r}: value {v!r} is not finite")
            if not self.is_voltage[m] and v != 0.0 and not self.mesh_grounded[m]:
                raise SetupError(
                    f"current electrode {self.net.mesh_ids[m]!r} ({v:g} A) has no conducting path "
                    "to a voltage electrode: the current cannot flow (the bed does not join them)")
        return values

    def span(self, values) -> float:
        """The voltage span [V] that the tolerances and checks of a solve at `values` refer to:
        the spread of the electrode voltages, or for equal voltages a lower bound of the drop the
        currents cause, or else max(|V|, 1 V)."""
        values = np.asarray(values, float)
        v = values[self.is_voltage]
        span = float(v.max() - v.min())
        if span > 0:
            return span
        cur = np.abs(values[~self.is_voltage])
        if cur.size and cur.max() > 0:
            # a lower bound of the drop that the currents cause: the drop across their own contacts
            N = self.net.n_nodes
            gm = np.bincount(self.net.wm, weights=self.net.wG, minlength=self.net.n_meshes)
            drops = [abs(values[m]) / gm[m] for m in np.flatnonzero(~self.is_voltage)
                     if gm[m] > 0 and values[m] != 0 and self.uidx[N + m] >= 0]
            if drops:
                return float(min(drops))
        return max(float(np.abs(v).max()), 1.0)

    def solve(self, values, x0=None) -> ElectricState:
        """Potentials and currents for electrode `values`; x0: node potentials (N + M,) or unknown
        vector to warm-start from (default: the previous solution of this system)."""
        values = self.check_values(values)
        N, M = self.net.n_nodes, self.net.n_meshes
        b = self.rhs(values)
        span = self.span(values)
        if x0 is not None:
            x0 = np.asarray(x0, float)
            if x0.shape == (N + M,) or x0.shape == (N,):
                full = np.zeros(N + M)
                full[: len(x0)] = np.nan_to_num(x0)
                x0 = full[self.unknown_nodes]
            elif x0.shape != (self.n_unknowns,):
                raise ValueError("x0 must hold node potentials or the unknown vector")
        elif self._x is not None:
            x0 = self._x
        if self._solver is None:
            self._solver = solvers.make(self.method, self.A) if self.n_unknowns else None
        if self.n_unknowns == 0:
            x = np.zeros(0)
            info = SolveInfo("none")
        else:
            atol = self.tol * span
            x, info = self._solver.solve(b, x0, atol=atol, maxiter=self.maxiter)
            x, info = self._refine(x, values, info, atol, span)
        self._x = x
        if np.ptp(values[self.is_voltage]) == 0.0 and x.size:
            # current-driven: the span is known only now; tolerances are reported against it
            span = max(span, float(np.ptp(np.r_[x, values[self.is_voltage]])))
        state = self.state_from(x, values, info, span)
        if self.log is not None:
            self.log(f"electrics: {state.method} {state.iterations} it, residual "
                     f"{state.residual:.2e}, error estimate {state.error_estimate:.2e}, current "
                     f"balance {state.current_balance:.2e}, {state.solve_seconds:.3f} s")
            if self.full_output:
                for k, z in enumerate(info.history):
                    self.log(f"  iteration {k + 1}: max|z|/span = {z / span:.3e}")
        if not info.converged:
            raise SolverError(
                f"{info.method} did not reach hypre_convergence_tolerance = {self.tol:g} in "
                f"hypre_max_iterations = {self.maxiter} (error estimate "
                f"{info.z_inf / span:.2e} of the span); raise hypre_max_iterations or choose "
                "solver = 'direct' or 'cg_amg'", result=state)
        return state

    def apply_edges(self, p) -> np.ndarray:
        """A p [A] for a correction p [V] (Dirichlet nodes held at 0), summed edge by edge."""
        phi = np.concatenate([p, np.zeros(len(self.vmeshes))])
        y = np.zeros(len(phi))
        for a, b, g in self.edges:
            _edge_flux(a, b, g, phi, y)
        return -y[: self.n_unknowns]

    def _refine(self, x, values, info, atol, span, max_steps=200):
        """Refinement as preconditioned CG on the edge-form operator, preconditioned by the solver
        itself (the factorisation of the assembled A, or one AMG / Jacobi cycle).

        The assembled A has rounded away the small conductances of a node that also has huge ones;
        the edge form has not. Plain fixed-point refinement x += A_rounded^-1 r contracts only
        while eps * kappa stays below one, which long series paths over 12 decades exceed (it
        diverged on a 1e5-node chain); CG on top of the same correction converges there. Stops when
        the preconditioned residual (the correction, in volts) is below the tolerance or rounding.
        """
        floor = 64 * np.finfo(float).eps * span
        # a factorisation is refined to rounding: its steps are cheap, and it is the reference
        tol = floor if getattr(self._solver, "exact", False) else max(atol, floor)
        M = self._solver.precondition
        t = time.perf_counter()

        def correction(x):
            """Edge-form residual r [A], its preconditioned correction z [V] and max|z| [V]."""
            r = self.residual(x, values)
            z = M(r)
            return r, z, float(np.max(np.abs(z))) if z.size else 0.0

        r, z, zmax = correction(x)
        steps = 0
        best = (zmax, x)
        since_best = 0
        # fixed-point steps first, while they contract well: each uses a fresh residual, so they
        # reach rounding where CG's recurrences would be disturbed by it
        while best[0] > tol and steps < max_steps:
            x_new = x + z
            steps += 1
            _, z_new, zmax_new = correction(x_new)
            if zmax_new < best[0]:
                best = (zmax_new, x_new)
            if not zmax_new < 0.25 * zmax:
                break  # slow or diverging: CG from the best point
            x, z, zmax = x_new, z_new, zmax_new
        # CG from the best point, restarted there (p = z afresh) after 4 steps without a new best;
        # it stops at the tolerance, or when a whole restart brings no new best (rounding). The
        # residual is recomputed edge by edge each step while M inverts the assembled, rounded A,
        # so the recurrences lose conjugacy: without restarts CG stalled at 1e-10..5e-11 of the
        # span on 1e4-node chains over 12 decades, with SuperLU, with CHOLMOD (seed 2) and with an
        # exactly symmetric LDL^T; restarted it reaches 1e-15 there in ~20 steps (measured)
        improved = True
        while best[0] > tol and steps < max_steps and improved:
            improved = False
            x = best[1]
            r, z, _ = correction(x)
            p = z.copy()
            rz = float(r @ z)
            since_best = 0
            while steps < max_steps and since_best < 4:
                q = self.apply_edges(p)
                pq = float(p @ q)
                if not pq > 0.0:
                    break
                x = x + (rz / pq) * p
                steps += 1
                r, z, zmax = correction(x)
                if zmax < best[0]:
                    best = (zmax, x)
                    since_best = 0
                    improved = True
                else:
                    since_best += 1
                if zmax <= tol:
                    break
                rz_new = float(r @ z)
                p = z + (rz_new / rz) * p
                rz = rz_new
        x = best[1]
        info.refinements = steps
        info.iterations += steps
        info.solve_seconds += time.perf_counter() - t
        info.z_inf = max(info.z_inf if steps == 0 else 0.0, best[0])
        if best[0] > max(atol, floor):
            info.converged = False
        return x, info

    def _two_electrode_current(self, phi, values) -> np.ndarray:
        """Mesh currents [A] of a two-voltage-electrode bed by Tellegen's theorem,
        I = sum_e G_e dV_e dpsi_e / (V_0 - V_1), for a test potential psi that equals V but is
        constant across every contact whose drop is at rounding level.

        A Kirchhoff sum over one mesh's contacts loses every digit when the bottleneck of the bed
        lies elsewhere (its own drops fall below eps V), and so does the power P/dV (noise drops
        of huge contacts, G (eps V)^2, swamp a tiny P). Contracting the rounding-level contacts
        leaves only drops that carry digits; with psi = V where nothing is contracted this is P/dV,
        equal to the Kirchhoff sums to rounding."""
        net = self.net
        N = net.n_nodes
        if self.mesh_component[0] != self.mesh_component[1]:
            return np.zeros(2)  # no path joins the electrodes: no current, not a rounding residue
        a = np.concatenate([net.ni, net.wn])
        b = np.concatenate([net.nj, N + net.wm])
        g = np.concatenate([net.G, net.wG])
        ok = np.isfinite(phi[a]) & np.isfinite(phi[b]) & (g > 0)
        a, b, g = a[ok], b[ok], g[ok]
        dv = phi[a] - phi[b]
        scale = np.maximum(np.abs(phi[a]), np.abs(phi[b]))
        noise = np.abs(dv) <= 16 * np.finfo(float).eps * scale
        if noise.any():
            root = components(N + 2, a[noise], b[noise], np.ones(int(noise.sum())))
            if root[N] == root[N + 1]:
                return np.array([np.nan, np.nan])  # the electrodes are shorted at rounding level
            psi = phi.copy()
            # each contracted cluster takes the potential of its root node; the electrodes' own
            # clusters take the electrode values, so psi keeps the boundary values exactly
            psi = psi[root]
            for m in (0, 1):
                psi[root == root[N + m]] = values[m]
        else:
            psi = phi
        dpsi = psi[a] - psi[b]
        i0 = float(np.sum(g * dv * dpsi)) / (values[0] - values[1])
        return np.array([i0, -i0])

    def state_from(self, x, values, info: SolveInfo, span: float) -> ElectricState:
        """The certified ElectricState of the unknown vector x [V] at electrode `values` (checked
        values, see `check_values`): potentials, contact and mesh currents, and the checks (edge
        residual, power balance, current balance) evaluated for x; `info` is what produced x and
        `span` [V] what the checks are relative to."""
        values = np.asarray(values, float)
        net = self.net
        N, M = net.n_nodes, net.n_meshes
        phi = np.full(N + M, np.nan)
        phi[self.unknown_nodes] = x
        phi[N + np.flatnonzero(self.is_voltage)] = values[self.is_voltage]
        with np.errstate(invalid="ignore"):
            cur = (phi[net.ni] - phi[net.nj]) * net.G
            wcur = (phi[N + net.wm] - phi[net.wn]) * net.wG
        cur = np.where(np.isfinite(cur), cur, 0.0)
        wcur = np.where(np.isfinite(wcur), wcur, 0.0)
        kirchhoff = np.bincount(net.wm, weights=wcur, minlength=M)
        mesh_current = np.where(self.is_voltage, kirchhoff, values)
        if M == 2 and self.is_voltage.all() and values[0] != values[1]:
            mesh_current = self._two_electrode_current(phi, values)
        mesh_voltage = phi[N:].copy()
        # residual per node, scaled by its conductance: the potential correction it implies [V]
        if self.n_unknowns:
            r = self.residual(x, values)
            residual = float(np.max(np.abs(r) / self.A.diagonal())) / span
        else:
            residual = 0.0
        with np.errstate(invalid="ignore"):
            p_edges = float(np.nansum(net.G * (phi[net.ni] - phi[net.nj]) ** 2)
                            + np.nansum(net.wG * (phi[N + net.wm] - phi[net.wn]) ** 2))
        vm = np.nan_to_num(mesh_voltage)
        p_mesh = float(np.sum(vm * kirchhoff))
        power_balance = abs(p_edges - p_mesh) / p_edges if p_edges > 0 else 0.0
        imax = float(np.max(np.abs(kirchhoff)))  # M >= 1: __init__ requires a voltage electrode
        # currents at rounding level (no path from electrode to electrode) make the ratio of two
        # noise values: there is no current to balance then
        noise = 64 * np.finfo(float).eps * span * float(net.wG.sum())
        current_balance = abs(float(kirchhoff.sum())) / imax if imax > noise else 0.0
        return ElectricState(
            potential=phi[:N], mesh_ids=list(net.mesh_ids), mesh_voltage=mesh_voltage,
            mesh_current=mesh_current, mesh_current_kirchhoff=kirchhoff, current=cur,
            wall_current=wcur, method=info.method, iterations=info.iterations,
            converged=info.converged, residual=residual, error_estimate=info.z_inf / span,
            power_balance=power_balance, current_balance=current_balance,
            joule_power_unit=p_edges, span=span, n_unknowns=self.n_unknowns,
            floating_nodes=self.floating_nodes, floating_clusters=self.floating_clusters,
            setup_seconds=info.setup_seconds, solve_seconds=info.solve_seconds,
            history=info.history)
