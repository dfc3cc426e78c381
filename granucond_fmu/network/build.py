"""The contact network: electric nodes (one per conducting body) and edges with conductances.

The network does not know where its contacts came from (docs/architecture.md): `build_network` makes it
from a Scene and its geometric contacts; `ContactNetwork(...)` takes arrays exported by any DEM code.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from granucond_fmu.network import electrical_contact as law
from granucond_fmu.geometry.contacts import PairContacts, WallContacts, wall_contacts
from granucond_fmu.network.scene_contacts import scene_pair_contacts
from granucond_fmu.errors import SceneError
from granucond_fmu.materials import (PairTable, material_indices, pair_table, resistivity_laws,
                                     sphere_resistivity)


@dataclass
class ContactNetwork:
    """Nodes and edges of the electric network; all arrays plain numpy, SI units.

    Particle-particle edges join nodes ni-nj (spheres pi-pj) with conductance G [S], heating prefactor
    beta [-] and contact point pos [m]; wall edges join node wn (sphere wp) to electrode mesh wm
    (index into mesh_ids) with wG, wbeta, wpos. node_of_particle maps each sphere to its node
    (-1: not conducting); spheres of one rigid body share a node. s, f (pairs) and ws, wf (walls)
    factor each contact's resistance as R = rho_c s + f (s [1/m], f [Ohm]; electrical_contact.py),
    so that `update_resistivity` gives the conductances at new resistivities without a contact
    search; None for a network given as bare edges."""

    n_nodes: int
    node_of_particle: np.ndarray
    node_pos: np.ndarray
    mesh_ids: list
    pi: np.ndarray
    pj: np.ndarray
    ni: np.ndarray
    nj: np.ndarray
    G: np.ndarray
    beta: np.ndarray | None  # None: no heating asked for
    pos_cache: np.ndarray | None  # the contact points once computed (`pos`); None until then
    wp: np.ndarray
    wn: np.ndarray
    wm: np.ndarray
    wG: np.ndarray
    wbeta: np.ndarray | None
    wpos: np.ndarray
    pd: np.ndarray | None = None  # centre distances [m] of the pairs, for the contact points
    x: np.ndarray | None = None  # sphere centres [m] (a reference, not a copy)
    r: np.ndarray | None = None
    # image shifts (k, 3) [m] of the pairs in a periodic box: sphere pj's image touching pi sits
    # at x[pj] + pshift (the branch vector is node_pos[nj] + pshift - node_pos[ni]); None: no box
    pshift: np.ndarray | None = None
    s: np.ndarray | None = None  # shape factors [1/m] of the pairs: R = rho_c s + f
    f: np.ndarray | None = None  # film resistances [Ohm] of the pairs
    ws: np.ndarray | None = None  # the same for the wall contacts
    wf: np.ndarray | None = None

    @property
    def pos(self) -> np.ndarray:
        """Contact points (k, 3) [m] of the particle pairs, computed when first asked for."""
        if self.pos_cache is None:
            self.pos_cache = law.pair_contact_points(self.pi, self.pj, self.pd, self.x, self.r)
            k = (np.flatnonzero(np.any(self.pshift != 0.0, axis=1)) if self.pshift is not None
                 else ())
            if len(k):  # across a periodic face: on the centre line to j's image
                i, j, d = self.pi[k], self.pj[k], self.pd[k]
                t = (self.r[i] - 0.5 * (self.r[i] + self.r[j] - d)) / d
                self.pos_cache[k] = self.x[i] + (self.x[j] + self.pshift[k] - self.x[i]) * t[:, None]
        return self.pos_cache

    @property
    def n_meshes(self) -> int:
        return len(self.mesh_ids)

    @property
    def n_edges(self) -> int:
        return len(self.G) + len(self.wG)

    # --- saved state (simulation/saved_state.py composes the parts) ---------------------------
    def export_state(self) -> tuple[dict, dict]:
        """(plain values, arrays) of the network: every array field under its entry name, the other
        fields as values, and the list of array entries ("arrays"). The contact points' cache is
        the entry "_pos" (the name state files of format 3 give it)."""
        meta, arrays = {}, {}
        for f in dataclasses.fields(self):
            a = getattr(self, f.name)
            name = _ENTRY.get(f.name, f.name)
            if isinstance(a, np.ndarray):
                arrays[name] = a
            else:
                meta[name] = a
        meta["arrays"] = list(arrays)
        return meta, arrays

    @staticmethod
    def import_state(meta: dict, reader, n: int, k: int) -> "ContactNetwork":
        """The network of `export_state` (n particles, k electrodes): reader is a
        state_file.Reader over its entries (shapes, dtypes and index ranges checked: the indices
        reach compiled kernels)."""
        N = reader.value(meta, "n_nodes", int, "network")
        mesh_ids = reader.value(meta, "mesh_ids", list, "network")
        if len(mesh_ids) != k:
            reader.fail(f"the network has {len(mesh_ids)} electrodes, the scene {k}")
        have = set(reader.value(meta, "arrays", list, "network"))
        pi = reader.index("pi", n)
        kp = len(pi)
        wp = reader.index("wp", n)
        kw = len(wp)

        def opt(name, shape):
            return reader.array(name, "f", shape=shape) if name in have else None

        return ContactNetwork(
            n_nodes=N, node_of_particle=reader.index("node_of_particle", N, lo=-1, length=n),
            node_pos=reader.array("node_pos", "f", shape=(N, 3)),
            mesh_ids=[str(m) for m in mesh_ids], pi=pi, pj=reader.index("pj", n, length=kp),
            ni=reader.index("ni", N, length=kp), nj=reader.index("nj", N, length=kp),
            G=reader.array("G", "f", shape=(kp,)), beta=opt("beta", (kp,)),
            pos_cache=opt("_pos", (kp, 3)), wp=wp, wn=reader.index("wn", N, length=kw),
            wm=reader.index("wm", k, length=kw), wG=reader.array("wG", "f", shape=(kw,)),
            wbeta=opt("wbeta", (kw,)), wpos=reader.array("wpos", "f", shape=(kw, 3)),
            pd=opt("pd", (kp,)), x=opt("x", (n, 3)), r=opt("r", (n,)),
            pshift=opt("pshift", (kp, 3)), s=opt("s", (kp,)), f=opt("f", (kp,)),
            ws=opt("ws", (kw,)), wf=opt("wf", (kw,)))

    @staticmethod
    def from_edges(n_nodes, mesh_ids, ni, nj, G, wn, wm, wG, *, beta=None, wbeta=None,
                   node_pos=None) -> "ContactNetwork":
        """A network given as bare edge lists (nodes 0..n_nodes-1; meshes by index into mesh_ids),
        as another DEM engine or a circuit would give it; spheres = nodes."""
        ni, nj, wn, wm = (np.asarray(a, np.int64) for a in (ni, nj, wn, wm))
        G, wG = np.asarray(G, float), np.asarray(wG, float)
        for name, g in (("G", G), ("wG", wG)):
            if len(g) and not (np.isfinite(g).all() and (g >= 0).all()):
                raise SceneError(f"network conductances {name} must be finite and >= 0",
                                 key=name, value=float(g[~(np.isfinite(g) & (g >= 0))][0]))
        return ContactNetwork(
            n_nodes=int(n_nodes), node_of_particle=np.arange(n_nodes, dtype=np.int64),
            node_pos=np.zeros((n_nodes, 3)) if node_pos is None else np.asarray(node_pos, float),
            mesh_ids=list(mesh_ids), pi=ni, pj=nj, ni=ni, nj=nj, G=G,
            beta=np.ones(len(G)) if beta is None else np.asarray(beta, float),
            pos_cache=np.zeros((len(G), 3)), wp=wn, wn=wn, wm=wm, wG=wG,
            wbeta=np.ones(len(wG)) if wbeta is None else np.asarray(wbeta, float),
            wpos=np.zeros((len(wG), 3)))


_ENTRY = {"pos_cache": "_pos"}  # field -> saved-state entry, where they differ


def _check_pairs(scene, tab: PairTable, mat, i, j, what, mat_j=None, need_alpha=True):
    """A contact between materials without [[material_interaction]] (or without the prefactor the
    solve needs) is an error naming the pair. Contacts are sphere i with sphere j, or with mesh j
    (mat_j: the mesh materials)."""
    names = [m.name for m in scene.materials]
    nm = len(names)
    if len(i) == 0:
        return
    mat_j = mat if mat_j is None else mat_j
    if nm == 1 and len(mat_j) and (mat_j == 0).all():
        present = np.array([0])
    else:
        present = np.unique(mat[i] * nm + mat_j[j])
    for code in present:
        a, b = divmod(int(code), nm)
        pair = f"materials = [{names[a]!r}, {names[b]!r}]"
        if not tab.defined[a, b]:
            raise SceneError(f"{what} of {names[a]!r} and {names[b]!r} touch, but no "
                             f"[[material_interaction]] has {pair}", key="material_interaction",
                             value=[names[a], names[b]], file=scene.file)
        if need_alpha and np.isnan(tab.alpha[a, b]):
            raise SceneError(f"[[material_interaction]] {pair} needs contactResistancePrefactor",
                             key="contactResistancePrefactor", value=None, file=scene.file)
        if np.isnan(tab.beta[a, b]):
            raise SceneError(f"[[material_interaction]] {pair} needs electricHeatingPrefactor "
                             "(enable_electric_heating is on)", key="electricHeatingPrefactor",
                             value=None, file=scene.file)


def _body_nodes(scene, conducting_sphere):
    """Node index per sphere (-1 if not conducting) and the node positions [m]: one node per body,
    at the centre of the smallest sphere enclosing its conducting spheres, as the seed places it
    (geometry.multisphere.bounding_spheres: exact for one or two spheres)."""
    p = scene.particles
    n = len(p.radius)
    node = np.full(n, -1, np.int64)
    if p.body is None:
        idx = np.flatnonzero(conducting_sphere)
        node[idx] = np.arange(len(idx))
        return node, np.asarray(p.x, float)[idx]
    body = np.asarray(p.body, np.int64)
    cond_bodies, inv = np.unique(body[conducting_sphere], return_inverse=True)
    node[conducting_sphere] = inv
    from granucond_fmu.geometry.multisphere import bounding_spheres

    centre, _ = bounding_spheres(np.asarray(p.x, float)[conducting_sphere],
                                 np.asarray(p.radius, float)[conducting_sphere], inv)
    return node, centre


def build_network(scene, pairs: PairContacts | None = None, walls: WallContacts | None = None,
                  meshes=None, rho_sphere=None, rho_mesh=None) -> ContactNetwork:
    """The electric contact network of a scene: conductances from the contact area model
    (`contact_area`, corrected by `use_heat_conduction_area`), the contact law
    (`contact_resistance_model`: the wire with the length model `use_central_distance`, or Holm)
    and the resistivities rho_sphere (N,) [Ohm m] of the spheres and rho_mesh (M,) of the
    electrodes (default: each material's rho at its referenceTemperature; the Simulation passes
    rho(T) at the temperatures now). A contact's resistivity is the mean of its two sides.
    Contacts are detected unless given; `meshes` are the TriMesh objects of the electrodes (built
    from the scene when None)."""
    p = scene.particles
    x = np.asarray(p.x, float)
    r = np.asarray(p.radius, float)
    c = scene.conductivity
    holm = c.contact_resistance_model == "holm"
    midx = scene.material_index()
    mat = material_indices(scene)
    if scene.conductivity.particle_group == "all":
        # the materials the spheres are made of, from their indices (Scene.conducting_materials
        # makes a set of N name objects: 0.07 s at 1e6 spheres)
        present = np.flatnonzero(np.bincount(mat, minlength=len(scene.materials)))
        conducting_names = {scene.materials[k].name for k in present}
    else:
        conducting_names = scene.conducting_materials()
    conducting_mat = np.array([m.name in conducting_names for m in scene.materials])
    conducting = conducting_mat[mat]
    node, node_pos = _body_nodes(scene, conducting)
    tab = pair_table(scene)
    electrodes = scene.electrodes()
    mesh_mat = np.array([midx[m.material] for m in electrodes], np.int64)
    laws = resistivity_laws(scene)
    if rho_sphere is None:
        rho_sphere = sphere_resistivity(laws, mat)
    if rho_mesh is None:
        rho_mesh = sphere_resistivity(laws, mesh_mat)
    rho_sphere = np.ascontiguousarray(rho_sphere, float)
    rho_mesh = np.ascontiguousarray(rho_mesh, float)
    film = tab.film

    # --- particle-particle ---------------------------------------------------------------------
    if pairs is None:
        pairs = scene_pair_contacts(scene)
    i, j, d, shift = pairs.i, pairs.j, pairs.d, pairs.shift
    if not (conducting.all() and p.body is None):
        keep = conducting[i] & conducting[j] & (node[i] != node[j])
        i, j, d = i[keep], j[keep], d[keep]
        shift = shift[keep] if shift is not None else None
    _check_pairs(scene, tab, mat, i, j, "particles", need_alpha=not holm)
    G, s, f = law.pair_laws(i, j, d, r, mat, tab.alpha, rho_sphere, tab.ratio, film,
                            c.contact_area == "hertz", c.use_central_distance, holm,
                            per_sphere=True)
    beta = tab.beta[mat[i], mat[j]] if c.enable_electric_heating else None
    if p.body is None and conducting.all():
        ni, nj = i, j  # node = sphere: the pair arrays themselves (0.9 GB of copies at 1e7)
    else:
        ni, nj = node[i], node[j]
    body_wire = p.body is not None and c.use_central_distance and not holm
    if body_wire:
        # the wire runs between the body nodes, not the sphere centres: G = A/(alpha l rho)
        # scales with d / l_body (a single sphere's node is its centre: l_body = d)
        cp = law.pair_contact_points(i, j, d, x, r)
        if shift is not None:
            k = np.flatnonzero(np.any(shift != 0.0, axis=1))
            t = (r[i[k]] - 0.5 * (r[i[k]] + r[j[k]] - d[k])) / d[k]
            cp[k] = x[i[k]] + (x[j[k]] + shift[k] - x[i[k]]) * t[:, None]
        xj = node_pos[nj] if shift is None else node_pos[nj] + shift
        lp = np.linalg.norm(node_pos[ni] - cp, axis=1) + np.linalg.norm(xj - cp, axis=1)
        ok = (lp > 0) & (d > 0)
        G = np.where(ok, G * d / np.where(ok, lp, 1.0), 0.0)
        s = np.where(ok, s * lp / np.where(ok, d, 1.0), np.inf)

    # --- particle-mesh -------------------------------------------------------------------------
    if walls is None:
        if meshes is None:
            meshes = electrode_trimeshes(scene)
        walls = wall_contacts(x, r, meshes)
    wp, wm, h = walls.particle, walls.mesh, walls.h
    keep = conducting[wp]
    wp, wm, h, wpos = wp[keep], wm[keep], h[keep], walls.point[keep]
    mwa, mwb = mat[wp], mesh_mat[wm] if len(wm) else np.zeros(0, np.int64)
    _check_pairs(scene, tab, mat, wp, wm, "particles and meshes", mat_j=mesh_mat,
                 need_alpha=not holm)
    warea = law.wall_contact_area(r[wp], h, tab.ratio[mwa, mwb], c.contact_area == "hertz")
    walpha = tab.alpha[mwa, mwb]
    wrho_a, wrho_b = rho_sphere[wp], rho_mesh[wm]
    if holm:
        ws, wf = law.shape_factor(warea, None, walpha, "holm", film[mwa, mwb])
        wG = law.conductance_from_shape_reference(wrho_a, wrho_b, ws, wf)
    else:
        wrho = 0.5 * (wrho_a + wrho_b)
        if c.use_central_distance:
            wG = law.conductance(warea, h, walpha, wrho)
        else:
            wG = law.conductance_contact_radius(warea, walpha, wrho)
        ws, wf = law.shape_factor(warea, h if c.use_central_distance else None, walpha, "wire")
        if body_wire and len(wp):
            lw = np.linalg.norm(node_pos[node[wp]] - wpos, axis=1)
            ok = (lw > 0) & (h > 0)
            wG = np.where(ok, wG * h / np.where(ok, lw, 1.0), 0.0)
            ws = np.where(ok, ws * lw / np.where(ok, h, 1.0), np.inf)
    return ContactNetwork(
        n_nodes=len(node_pos), node_of_particle=node, node_pos=node_pos,
        mesh_ids=[m.id for m in electrodes], pi=i, pj=j, ni=ni, nj=nj, G=G,
        beta=beta, pos_cache=None, wp=wp, wn=node[wp], wm=wm, wG=wG,
        wbeta=tab.beta[mwa, mwb] if c.enable_electric_heating else None, wpos=wpos,
        pd=d, x=x, r=r, pshift=shift, s=s, f=f, ws=ws, wf=wf)


def update_resistivity(net: ContactNetwork, rho_sphere, rho_mesh) -> ContactNetwork:
    """A new ContactNetwork: `net` with the conductances G = 1/((rho_a + rho_b)/2 s + f) at the
    spheres' resistivities rho_sphere (N,) [Ohm m] and the electrodes' rho_mesh (M,), the same
    contacts and shape factors (no contact search). `net` itself is left as it was."""
    if net.s is None:
        raise ValueError("the network has no shape factors (given as bare edges): rebuild it")
    rho_sphere = np.ascontiguousarray(rho_sphere, float)
    rho_mesh = np.ascontiguousarray(rho_mesh, float)
    G = law.conductance_from_shape(rho_sphere[net.pi], rho_sphere[net.pj], net.s, net.f)
    wG = law.conductance_from_shape(rho_sphere[net.wp], rho_mesh[net.wm], net.ws, net.wf)
    return dataclasses.replace(net, G=G, wG=wG)


def electrode_trimeshes(scene):
    """TriMesh objects of the scene's electrode meshes, in the order of conductivity.meshes."""
    from granucond_fmu.geometry.mesh_contacts import TriMesh

    return [TriMesh(np.asarray(m.triangles, float)) for m in scene.electrodes()]
