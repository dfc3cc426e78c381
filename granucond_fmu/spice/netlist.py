"""Export a contact network as a SPICE netlist (DC operating point), for ngspice and other dialects.

    netlist_text(source, kinds=None, values=None, *, rshunt=None, title=None) -> str
    write_netlist(source, file, kinds=None, values=None, *, rshunt=None, title=None) -> Netlist
    build_netlist(...) -> Netlist        the text plus the map from network nodes to SPICE names

`source` is a `Simulation` (built or solved; electrode kinds and values from its scene), a `Scene`,
a solved `Result` (give `kinds`; values are read from its state), an `ElectricSystem` (give
`values`), or a bare `ContactNetwork` (give `kinds` and `values`). kinds: per mesh of
network.mesh_ids "voltage" or "current" (a zero-current electrode is "current" with value 0);
values: V for voltage meshes, A for current meshes.

Conventions (the same in every file written):

* Nodes. Particle node k (one per conducting body: the spheres of a multisphere body share one) is
  `n<k>`; electrode mesh m (index into network.mesh_ids) is `e<m>`; ground is `0`. Only letters and
  digits, starting with a letter: every SPICE dialect (ngspice, Xyce, LTspice, HSPICE, PSpice)
  accepts them, and they are case-insensitive-safe.
* Resistors. One per contact with positive conductance: particle-particle contact k is `R<k>`,
  particle-mesh contact k is `RW<k>`, value R = 1/G [Ohm] printed with repr(float) (17 significant
  digits, round-trips exactly). Never R = 0 (ngspice silently replaces it by 1 mOhm): G is finite,
  so R > 0. A contact with G = 0 (vanishing area) is an open circuit and is left out, exactly as
  GranuCond's connected-component analysis ignores it. Floor for vanishing contacts: a positive G so
  small that 1/G overflows (G < 1/R_MAX, subnormal) is written as R_MAX = 1e300 Ohm, so it still
  joins its nodes as it does in GranuCond. Contacts joining a node to itself carry no current and
  are left out.
* Sources. Voltage electrode m: `V<m> e<m> 0 DC <V>`; SPICE's branch current i(V<m>) flows from
  e<m> through the source to ground, so the current from the mesh into the bed is -i(V<m>).
  Current electrode m with I != 0: `I<m> 0 e<m> DC <I>` -- SPICE's `I n+ n- value` drives the
  current from n+ through the source to n-, so this pushes I from ground into e<m>, i.e. into the
  bed, as a mesh with `current = I` does in GranuCond. A zero-current electrode gets no source: its
  node e<m> only joins its contacts.
* Floating clusters (nodes with no path of positive conductance to a voltage electrode) are left
  out with their contacts, since SPICE cannot solve a node without a DC path to ground. With
  `rshunt` [Ohm] they are kept instead, and the lowest-numbered node of each cluster is tied to
  ground by `RS<c> <node> 0 <rshunt>`: no current flows through it (no source in the cluster), so
  the cluster sits at 0 V, where GranuCond reports NaN. A current electrode with I != 0 in a floating
  cluster, or a setup without a voltage electrode, is refused (`SetupError`) as GranuCond's solve
  refuses it.
* Analysis: `.op`, then `.end`. Comments start with `*`; the first line is the title.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granucond_fmu.electrics.system import ElectricSystem, grounded_components
from granucond_fmu.errors import GranuCondError, SetupError
from granucond_fmu.network.build import ContactNetwork
from granucond_fmu.scene import Scene

R_MAX = 1e300  # Ohm: written for a positive conductance whose reciprocal overflows


@dataclass
class Netlist:
    """A netlist and how to read SPICE results back onto the network.

    node_names: SPICE name per particle node ('' where left out, i.e. floating without rshunt);
    mesh_names: SPICE name per mesh ('' where left out); vsources: {mesh index: source name} of the
    voltage electrodes; isources: {mesh index: name} of the current electrodes with I != 0;
    pair_written / wall_written: bool per contact, written as a resistor; R / RW: the resistances
    [Ohm] written (NaN where not written)."""

    text: str
    node_names: list
    mesh_names: list
    vsources: dict
    isources: dict
    pair_written: np.ndarray
    wall_written: np.ndarray
    R: np.ndarray
    RW: np.ndarray
    floating_clusters: int
    floating_nodes: int
    kinds: list
    values: np.ndarray


def _resolve(source, kinds, values):
    """(network, kinds, values, title) of any supported source."""
    from granucond_fmu.simulation import Result, Simulation  # above spice in the layering

    title = None
    if isinstance(source, Scene):
        source = Simulation(source)
    if isinstance(source, Simulation):
        if source.network is None:
            source.build()
        title = source.scene.file
        net = source.network
        kinds = kinds or list(source.system.kinds)
        if values is None:
            values = source.electrode_values()
    elif isinstance(source, Result):
        net = source.network
        if kinds is None:
            raise GranuCondError("netlist of a Result: pass kinds=[...] ('voltage' or 'current' per "
                                 "mesh of network.mesh_ids), or export the Simulation instead")
        if values is None:
            st = source.state
            values = np.where(np.array(kinds) == "voltage", st.mesh_voltage, st.mesh_current)
    elif isinstance(source, ElectricSystem):
        net = source.net
        kinds = kinds or list(source.kinds)
        if values is None:
            raise GranuCondError("netlist of an ElectricSystem: pass values=[...] (V or A per mesh)")
    elif isinstance(source, ContactNetwork):
        net = source
        if kinds is None or values is None:
            raise GranuCondError("netlist of a ContactNetwork: pass kinds=[...] and values=[...]")
    else:
        raise TypeError(f"cannot export {type(source).__name__}: give a Simulation, Scene, Result, "
                        "ElectricSystem or ContactNetwork")
    kinds = list(kinds)
    values = np.asarray(values, float)
    if len(kinds) != net.n_meshes or values.shape != (net.n_meshes,):
        raise GranuCondError(f"netlist: {net.n_meshes} meshes need {net.n_meshes} kinds and "
                             f"values, got {len(kinds)} and {values.shape}")
    for k in kinds:
        if k not in ("voltage", "current"):
            raise GranuCondError(f"netlist: electrode kind must be 'voltage' or 'current', "
                                 f"got {k!r}")
    if not np.isfinite(values).all():
        raise SetupError(f"netlist: electrode values must be finite, got {values.tolist()}")
    return net, kinds, values, title


def _num(x: float) -> str:
    """A float as SPICE reads it back exactly: repr (17 significant digits, E notation)."""
    return repr(float(x))


def _resistance(g: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", over="ignore"):
        r = 1.0 / g
    return np.where(np.isfinite(r), r, R_MAX)


def build_netlist(source, kinds=None, values=None, *, rshunt=None, title=None) -> Netlist:
    """The netlist of `source` (see the module docstring for its conventions) and its node map."""
    net, kinds, values, auto_title = _resolve(source, kinds, values)
    if rshunt is not None and not (np.isfinite(rshunt) and rshunt > 0):
        raise GranuCondError(f"rshunt must be a positive finite resistance in Ohm, got {rshunt!r}")
    N, M = net.n_nodes, net.n_meshes
    is_v = np.array([k == "voltage" for k in kinds], bool)
    if not is_v.any():
        raise SetupError("no voltage electrode: the potentials have no reference (SPICE needs a DC "
                         "path to ground); give at least one mesh a voltage (e.g. the floor at 0 V)")
    label, grounded, n_floating_clusters = grounded_components(net, is_v)
    for m in np.flatnonzero(~is_v):
        if values[m] != 0.0 and not grounded[N + m]:
            raise SetupError(f"current electrode {net.mesh_ids[m]!r} ({values[m]:g} A) has no "
                             "conducting path to a voltage electrode: the current cannot flow")
    floating = ~grounded
    keep = grounded | (rshunt is not None)
    node_names = [f"n{k}" if keep[k] else "" for k in range(N)]
    mesh_names = [f"e{m}" if keep[N + m] else "" for m in range(M)]

    pw = (net.G > 0) & (net.ni != net.nj) & keep[net.ni] & keep[net.nj]
    ww = (net.wG > 0) & keep[net.wn] & keep[N + net.wm]
    R = np.full(len(net.G), np.nan)
    RW = np.full(len(net.wG), np.nan)
    R[pw] = _resistance(net.G[pw])
    RW[ww] = _resistance(net.wG[ww])

    t = title or auto_title or "contact network"
    lines = [f"GranuCond contact network: {t}".replace("\n", " ")[:200]]
    lines += [
        "* exported by granucond_fmu.spice.netlist: DC operating point of the contact network",
        f"* {N} particle nodes n<k>, {M} electrode nodes e<m>, ground 0",
        f"* {int(pw.sum())} particle-particle resistors R<k>, {int(ww.sum())} particle-mesh "
        "resistors RW<k>, R = 1/G [Ohm] (repr, 17 digits)",
        f"* left out: {int((net.G == 0).sum() + (net.wG == 0).sum())} contacts with G = 0 (open); "
        f"{int(floating[:N].sum())} floating nodes in {n_floating_clusters} clusters "
        + ("tied to ground by rshunt" if rshunt is not None else "(no path to a voltage electrode)"),
        "* current into the bed from a voltage electrode = -i(V<m>); I<m> 0 e<m> pushes I into the bed",
    ]
    for m in range(M):
        what = (f"voltage {_num(values[m])} V" if is_v[m] else
                f"current {_num(values[m])} A" if values[m] != 0 else "zero current")
        state = "" if mesh_names[m] else " (floating: left out)"
        lines.append(f"* electrode e{m} = mesh {net.mesh_ids[m]!r}: {what}{state}")
    vsrc, isrc = {}, {}
    for m in range(M):
        if is_v[m]:
            vsrc[m] = f"v{m}"
            lines.append(f"V{m} e{m} 0 DC {_num(values[m])}")
        elif values[m] != 0.0:
            isrc[m] = f"i{m}"
            lines.append(f"I{m} 0 e{m} DC {_num(values[m])}")
    idx = np.flatnonzero(pw)
    ni, nj, Rs = net.ni[idx], net.nj[idx], R[idx]
    lines.extend(f"R{k} n{a} n{b} {r!r}" for k, a, b, r in
                 zip(idx.tolist(), ni.tolist(), nj.tolist(), Rs.tolist()))
    idx = np.flatnonzero(ww)
    wn, wm, Rs = net.wn[idx], net.wm[idx], RW[idx]
    lines.extend(f"RW{k} e{m} n{a} {r!r}" for k, m, a, r in
                 zip(idx.tolist(), wm.tolist(), wn.tolist(), Rs.tolist()))
    if rshunt is not None and n_floating_clusters:
        # one tie per floating cluster, at its lowest-numbered node (a particle or a mesh node)
        lab = label.copy()
        lab[grounded] = -1
        order = np.argsort(lab, kind="stable")
        first = order[np.r_[True, lab[order][1:] != lab[order][:-1]]]
        first = first[lab[first] >= 0]
        for c, k in enumerate(first.tolist()):
            name = f"n{k}" if k < N else f"e{k - N}"
            lines.append(f"RS{c} {name} 0 {_num(rshunt)}")
    lines += [".op", ".end", ""]
    return Netlist(text="\n".join(lines), node_names=node_names, mesh_names=mesh_names,
                   vsources=vsrc, isources=isrc, pair_written=pw, wall_written=ww, R=R, RW=RW,
                   floating_clusters=n_floating_clusters, floating_nodes=int(floating[:N].sum()),
                   kinds=kinds, values=values)


def netlist_text(source, kinds=None, values=None, *, rshunt=None, title=None) -> str:
    """The SPICE netlist of `source` as a string (conventions: module docstring)."""
    return build_netlist(source, kinds, values, rshunt=rshunt, title=title).text


def write_netlist(source, file, kinds=None, values=None, *, rshunt=None, title=None) -> Netlist:
    """Write the netlist of `source` to `file` (a path or an open text file); returns the Netlist."""
    nl = build_netlist(source, kinds, values, rshunt=rshunt, title=title)
    if hasattr(file, "write"):
        file.write(nl.text)
    else:
        try:
            with open(file, "w") as fh:
                fh.write(nl.text)
        except OSError as e:
            raise GranuCondError(f"cannot write the netlist to {file}: {e.strerror or e}") from None
    return nl
