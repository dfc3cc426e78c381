"""Export a contact network as a SPICE netlist (DC operating point), for ngspice and other dialects.

    netlist_text(source, kinds=None, values=None, *, rshunt=None, title=None) -> str
    write_netlist(source, file, kinds=None, values=None, *, rshunt=None, title=None) -> Netlist
    build_netlist(...) -> Netlist        the text plus the map from network nodes to SPICE names

The bed as a subcircuit for the user's own circuit (`.include` it, then `X1 <nodes> NAME`):

    build_subckt(source, name, *, reduced=False, rshunt=None) -> Subckt
    subckt_text(source, name, *, reduced=False, rshunt=None) -> str
    write_subckt(source, file, name, *, reduced=False, rshunt=None) -> Subckt

`.subckt NAME <one pin per electrode mesh, in network.mesh_ids order: the scene's
[enable_electrical_conductivity] meshes, the order of the FMU's Y_a_b>` ... `.ends NAME`, no
sources inside. Pins are named after the mesh ids (`pin_names`: other characters than letters,
digits and `_` become `_`; `e_` in front of a name that would not start with a letter or would be
an internal node n<k>, ground (0 or gnd) or temper, which crashes ngspice); the original ids are
listed in the header comments.
Full form: the contact resistors below, the pins as electrode nodes. "Floating" in a subcircuit
means no path of positive conductance to any pin (no voltage electrode is inside): those clusters
are left out, or with rshunt kept and tied to the first pin. Reduced form (reduced=True): the
k(k-1)/2 resistors R<a>_<b> = -1/Y_ab of the pins' conductance matrix (`port_resistors`), exact
for the DC network (the same terminal currents for any pin voltages), whatever the bed's size.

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

import math
import re
from dataclasses import dataclass, field

import numpy as np

from granucond_fmu.electrics.system import ElectricSystem, grounded_components
from granucond_fmu.errors import GranuCondError, SetupError
from granucond_fmu.network.build import ContactNetwork
from granucond_fmu.scene import Scene

R_MAX = 1e300  # Ohm: written for a positive conductance whose reciprocal overflows


@dataclass
class ContactMap:
    """Which part of the network a file holds: node_names, SPICE name per particle node ('' where
    left out, i.e. floating without rshunt); mesh_names, SPICE name per mesh ('' where left out);
    pair_written / wall_written: bool per contact, written as a resistor; R / RW: the resistances
    [Ohm] written (NaN where not written); the floating clusters and their nodes."""

    node_names: list
    mesh_names: list
    pair_written: np.ndarray
    wall_written: np.ndarray
    R: np.ndarray
    RW: np.ndarray
    floating_clusters: int
    floating_nodes: int


@dataclass
class Netlist(ContactMap):
    """A netlist and how to read SPICE results back onto the network (ContactMap), with
    vsources: {mesh index: source name} of the voltage electrodes; isources: {mesh index: name}
    of the current electrodes with I != 0."""

    text: str
    vsources: dict
    isources: dict
    kinds: list
    values: np.ndarray


def _source_network(source):
    """(source, network, title) of any supported source; a Scene becomes a built Simulation."""
    from granucond_fmu.simulation import Result, Simulation  # above spice in the layering

    if isinstance(source, Scene):
        source = Simulation(source)
    if isinstance(source, Simulation):
        if source.network is None:
            source.build()
        return source, source.network, source.scene.file
    if isinstance(source, (Result, ContactNetwork)):
        return source, getattr(source, "network", source), None
    if isinstance(source, ElectricSystem):
        return source, source.net, None
    raise TypeError(f"cannot export {type(source).__name__}: give a Simulation, Scene, Result, "
                    "ElectricSystem or ContactNetwork")


def _resolve(source, kinds, values):
    """(network, kinds, values, title) of any supported source."""
    from granucond_fmu.simulation import Result, Simulation  # above spice in the layering

    source, net, title = _source_network(source)
    if isinstance(source, Simulation):
        kinds = kinds or list(source.system.kinds)
        if values is None:
            values = source.electrode_values()
    elif isinstance(source, Result):
        if kinds is None:
            raise GranuCondError("netlist of a Result: pass kinds=[...] ('voltage' or 'current' per "
                                 "mesh of network.mesh_ids), or export the Simulation instead")
        if values is None:
            st = source.state
            values = np.where(np.array(kinds) == "voltage", st.mesh_voltage, st.mesh_current)
    elif isinstance(source, ElectricSystem):
        kinds = kinds or list(source.kinds)
        if values is None:
            raise GranuCondError("netlist of an ElectricSystem: pass values=[...] (V or A per mesh)")
    elif kinds is None or values is None:
        raise GranuCondError("netlist of a ContactNetwork: pass kinds=[...] and values=[...]")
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


def _contact_lines(net, components, mesh_nodes, *, rshunt, tie_to,
                   write=True) -> tuple[list, ContactMap]:
    """The resistor lines R<k> n<a> n<b> / RW<k> <mesh node> n<a> of `net` (module docstring)
    and the ContactMap of what they hold (write=False: the map only, no lines).

    components: grounded_components(net, anchors) with anchors the meshes a node must reach by a
    path of positive conductance to be kept (the voltage electrodes of a netlist; every pin of a
    subcircuit), computed once by the caller, which also reads them; mesh_nodes: SPICE
    name per mesh; nodes that reach no anchor are left out, or with `rshunt` [Ohm] kept and tied
    from the lowest-numbered node of each such cluster to the node `tie_to` by RS<c>."""
    if rshunt is not None and not (np.isfinite(rshunt) and rshunt > 0):
        raise GranuCondError(f"rshunt must be a positive finite resistance in Ohm, got {rshunt!r}")
    N, M = net.n_nodes, net.n_meshes
    label, grounded, n_floating_clusters = components
    keep = grounded | (rshunt is not None)
    node_names = [f"n{k}" if keep[k] else "" for k in range(N)]
    mesh_names = [mesh_nodes[m] if keep[N + m] else "" for m in range(M)]

    pw = (net.G > 0) & (net.ni != net.nj) & keep[net.ni] & keep[net.nj]
    ww = (net.wG > 0) & keep[net.wn] & keep[N + net.wm]
    R = np.full(len(net.G), np.nan)
    RW = np.full(len(net.wG), np.nan)
    R[pw] = _resistance(net.G[pw])
    RW[ww] = _resistance(net.wG[ww])
    cmap = ContactMap(node_names, mesh_names, pw, ww, R, RW, n_floating_clusters,
                      int((~grounded[:N]).sum()))
    if not write:
        return [], cmap
    idx = np.flatnonzero(pw)
    ni, nj, Rs = net.ni[idx], net.nj[idx], R[idx]
    lines = [f"R{k} n{a} n{b} {r!r}" for k, a, b, r in
             zip(idx.tolist(), ni.tolist(), nj.tolist(), Rs.tolist())]
    idx = np.flatnonzero(ww)
    wn, wm, Rs = net.wn[idx], net.wm[idx], RW[idx]
    lines.extend(f"RW{k} {mesh_nodes[m]} n{a} {r!r}" for k, m, a, r in
                 zip(idx.tolist(), wm.tolist(), wn.tolist(), Rs.tolist()))
    if rshunt is not None and n_floating_clusters:
        # one tie per floating cluster, at its lowest-numbered node (a particle or a mesh node)
        lab = label.copy()
        lab[grounded] = -1
        order = np.argsort(lab, kind="stable")
        first = order[np.r_[True, lab[order][1:] != lab[order][:-1]]]
        first = first[lab[first] >= 0]
        for c, k in enumerate(first.tolist()):
            name = f"n{k}" if k < N else mesh_nodes[k - N]
            lines.append(f"RS{c} {name} {tie_to} {_num(rshunt)}")
    return lines, cmap


def _left_out_line(net, c: ContactMap, rshunt, *, tied: str, floating: str) -> str:
    return (f"* left out: {int((net.G == 0).sum() + (net.wG == 0).sum())} contacts with G = 0 "
            f"(open); {c.floating_nodes} floating nodes in {c.floating_clusters} clusters "
            + (tied if rshunt is not None else floating))


def build_netlist(source, kinds=None, values=None, *, rshunt=None, title=None) -> Netlist:
    """The netlist of `source` (see the module docstring for its conventions) and its node map."""
    net, kinds, values, auto_title = _resolve(source, kinds, values)
    N, M = net.n_nodes, net.n_meshes
    is_v = np.array([k == "voltage" for k in kinds], bool)
    if not is_v.any():
        raise SetupError("no voltage electrode: the potentials have no reference (SPICE needs a DC "
                         "path to ground); give at least one mesh a voltage (e.g. the floor at 0 V)")
    components = grounded_components(net, is_v)
    grounded = components[1]
    for m in np.flatnonzero(~is_v):
        if values[m] != 0.0 and not grounded[N + m]:
            raise SetupError(f"current electrode {net.mesh_ids[m]!r} ({values[m]:g} A) has no "
                             "conducting path to a voltage electrode: the current cannot flow")
    body, c = _contact_lines(net, components, [f"e{m}" for m in range(M)], rshunt=rshunt,
                             tie_to="0")

    t = title or auto_title or "contact network"
    lines = [f"GranuCond contact network: {t}".replace("\n", " ")[:200]]
    lines += [
        "* exported by granucond_fmu.spice.netlist: DC operating point of the contact network",
        f"* {N} particle nodes n<k>, {M} electrode nodes e<m>, ground 0",
        (f"* {int(c.pair_written.sum())} particle-particle resistors R<k>, "
         f"{int(c.wall_written.sum())} particle-mesh resistors RW<k>, R = 1/G [Ohm] (repr, 17 digits)"),
        _left_out_line(net, c, rshunt, tied="tied to ground by rshunt",
                       floating="(no path to a voltage electrode)"),
        "* current into the bed from a voltage electrode = -i(V<m>); I<m> 0 e<m> pushes I into the bed",
    ]
    for m in range(M):
        what = (f"voltage {_num(values[m])} V" if is_v[m] else
                f"current {_num(values[m])} A" if values[m] != 0 else "zero current")
        state = "" if c.mesh_names[m] else " (floating: left out)"
        lines.append(f"* electrode e{m} = mesh {net.mesh_ids[m]!r}: {what}{state}")
    vsrc, isrc = {}, {}
    for m in range(M):
        if is_v[m]:
            vsrc[m] = f"v{m}"
            lines.append(f"V{m} e{m} 0 DC {_num(values[m])}")
        elif values[m] != 0.0:
            isrc[m] = f"i{m}"
            lines.append(f"I{m} 0 e{m} DC {_num(values[m])}")
    lines += body
    lines += [".op", ".end", ""]
    return Netlist(**vars(c), text="\n".join(lines), vsources=vsrc, isources=isrc, kinds=kinds,
                   values=values)


def netlist_text(source, kinds=None, values=None, *, rshunt=None, title=None) -> str:
    """The SPICE netlist of `source` as a string (conventions: module docstring)."""
    return build_netlist(source, kinds, values, rshunt=rshunt, title=title).text


def _write(text: str, file, what: str) -> None:
    """`text` to `file`, a path or an open text file."""
    if hasattr(file, "write"):
        file.write(text)
        return
    try:
        with open(file, "w") as fh:
            fh.write(text)
    except OSError as e:
        raise GranuCondError(f"cannot write the {what} to {file}: {e.strerror or e}") from None


def write_netlist(source, file, kinds=None, values=None, *, rshunt=None, title=None) -> Netlist:
    """Write the netlist of `source` to `file` (a path or an open text file); returns the Netlist."""
    nl = build_netlist(source, kinds, values, rshunt=rshunt, title=title)
    _write(nl.text, file, "netlist")
    return nl


# --------------------------------------------------------------------------------------------------
# the bed as a subcircuit
# --------------------------------------------------------------------------------------------------
SPICE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
# names ngspice does not take as a name of their own, any case (ngspice-39, measured): `gnd` is
# the global ground node 0 wherever a node or a subcircuit name stands (`X1 0 top gnd` fails with
# 'Too few parameters for subcircuit type "0"'); `temper`, its temperature variable, crashes it
# (a segmentation fault) as a subcircuit name or a pin
NGSPICE_RESERVED = {"gnd": "ngspice reads gnd as the ground node 0, so `X1 ... gnd` would name "
                           "no subcircuit",
                    "temper": "ngspice crashes (a segmentation fault, ngspice-39) on a subcircuit "
                              "named temper, its temperature variable"}
# pin names that would not be a pin of their own: the subcircuit's internal nodes n<k>, ground
# (0, gnd) and the names ngspice cannot take (NGSPICE_RESERVED)
_RESERVED_PIN = re.compile(r"(n\d+|0|" + "|".join(NGSPICE_RESERVED) + r")\Z", re.IGNORECASE)


@dataclass
class Subckt(ContactMap):
    """A subcircuit of the bed and how to connect it.

    pins: mesh ids (network.mesh_ids: the scene's electrode meshes in scene order), one pin each;
    pin_nodes: the SPICE pin name of each, in the `.subckt` line's order (also mesh_names);
    open_pins: the mesh ids with no conducting path to another pin (no current through them,
    whatever the circuit). Full form: the ContactMap of the contacts written (node names n<k>
    local to the subcircuit). Reduced form (no contact written): Y (k, k) [S] the port
    conductance matrix the resistors realise (symmetrised; I = Y V, as the FMU's Y_a_b), pin_R
    {(a, b): R [Ohm]} of the resistors written (a < b, pin indices), clipped: off-diagonals of Y
    positive by rounding, written as no resistor."""

    text: str
    name: str
    pins: list
    pin_nodes: list
    reduced: bool
    open_pins: list
    Y: np.ndarray | None = None
    pin_R: dict = field(default_factory=dict)
    clipped: int = 0


def check_spice_name(value: str, what: str = "subcircuit name") -> str:
    """`value` if it is a subcircuit name every SPICE dialect reads alike (a letter, then
    letters, digits and underscores: not empty, no blank, not starting with a digit) and ngspice
    takes as a name (not gnd or temper in any case: NGSPICE_RESERVED), else a GranuCondError
    naming it and why.

    A name is refused, not renamed as a pin is: the user writes it in the instance line of their
    own deck (`X1 <nodes> NAME`), so a subcircuit written under another name would not be the one
    their line calls, and `gnd` there is ground whatever the file holds. Pins are named by the
    export (from mesh ids) and listed in its header, so renaming them costs the user nothing."""
    if not isinstance(value, str) or not SPICE_NAME.match(value):
        raise GranuCondError(f"{what} {value!r} is not a SPICE identifier: use a letter followed "
                             "by letters, digits and underscores (e.g. BED)")
    why = NGSPICE_RESERVED.get(value.lower())
    if why is not None:
        raise GranuCondError(f"{what} {value!r} cannot name a subcircuit: {why}; choose another "
                             "name (e.g. BED)")
    return value


def pin_names(mesh_ids) -> list:
    """A SPICE pin name per mesh id: the id with every character other than a letter, digit or
    underscore replaced by `_`, prefixed `e_` when it does not start with a letter or would be
    an internal node (n<k>), ground (0, gnd) or a name ngspice cannot take (temper); made unique
    case-insensitively (SPICE folds case) by a suffix _<index>."""
    out, used = [], set()
    for m, mid in enumerate(mesh_ids):
        p = re.sub(r"[^A-Za-z0-9_]", "_", str(mid))
        if not p[:1].isalpha() or not p.isascii() or _RESERVED_PIN.match(p):
            p = "e_" + p
        while p.lower() in used:  # e.g. "Floor" after "floor"; "a_1" given, then "a" twice
            p = f"{p}_{m}"
        used.add(p.lower())
        out.append(p)
    return out


def port_resistors(Y, *, rtol: float = 1e-9):
    """The resistors {(a, b): R [Ohm]} (a < b) of the k-by-k conductance matrix Y [S] of a
    passive resistive network, R_ab = -1/Y_ab, and how many off-diagonals were clipped.

    Y must be a Laplacian to `rtol` (relative to the larger diagonal of the rows involved):
    finite, symmetric, Y_ab <= 0 off the diagonal and zero row sums; the resistors realise its
    symmetric part, whose diagonal is then -sum of the off-diagonals (the row sums' rounding).
    Y_ab = 0 (no path of the pair that avoids the other pins) gives no resistor; a positive
    off-diagonal within rtol is rounding and is clipped to no resistor; beyond rtol, or any other
    violation, a SetupError naming the entry. A resistance that overflows is written as R_MAX."""
    Y = np.asarray(Y, float)
    k = len(Y)
    if Y.shape != (k, k) or not np.isfinite(Y).all():
        raise SetupError(f"port conductance matrix must be a finite square matrix, got {Y.tolist()}")
    d = np.diag(Y)
    scale = np.maximum.outer(np.abs(d), np.abs(d))
    what = "is not the conductance matrix of a passive resistive network"
    for a in range(k):
        rs = abs(math.fsum(Y[a].tolist()))
        if d[a] < 0 or rs > rtol * abs(d[a]):
            raise SetupError(f"Y[{a}] = {Y[a].tolist()} {what}: diagonal {d[a]!r} S, row sum "
                             f"{rs!r} S (tolerance {rtol:g} of the diagonal)")
    Ys = 0.5 * (Y + Y.T)
    res, clipped = {}, 0
    for a in range(k):
        for b in range(a + 1, k):
            if abs(Y[a, b] - Y[b, a]) > rtol * scale[a, b]:
                raise SetupError(f"Y[{a},{b}] = {Y[a, b]!r} S, Y[{b},{a}] = {Y[b, a]!r} S: Y {what} "
                                 f"(not symmetric to {rtol:g})")
            y = Ys[a, b]
            if y > 0:
                if y > rtol * scale[a, b]:
                    raise SetupError(f"Y[{a},{b}] = {y!r} S > 0: Y {what} (a positive "
                                     f"off-diagonal beyond rounding, {rtol:g} of the diagonal)")
                clipped += 1
            elif y < 0:
                res[(a, b)] = float(_resistance(np.array([-y]))[0])
    return res, clipped


def _all_pin_conductances(source, net):
    """(Y (k, k) [S] of the pins: every electrode a voltage port, the rtol of its solver, the
    solver's name). From Simulation.port_conductances() (the FMU's Y_a_b) when every electrode
    of the scene is a voltage electrode (likewise an ElectricSystem's own port relation); else
    from the k unit solves of the network with every mesh a voltage electrode (the same solver
    settings)."""
    from granucond_fmu.electrics.ports import port_relation
    from granucond_fmu.simulation import Simulation

    kw = {}
    if isinstance(source, Simulation):
        c = source.scene.conductivity
        kw = {"solver": c.solver, "tol": c.hypre_convergence_tolerance,
              "maxiter": c.hypre_max_iterations}
    elif isinstance(source, ElectricSystem):
        kw = {"solver": source.solver_name, "tol": source.tol, "maxiter": source.maxiter}
    system = getattr(source, "system", source)
    if isinstance(system, ElectricSystem) and system.is_voltage.all():
        Y = (source.port_conductances() if isinstance(source, Simulation) else
             port_relation(system).conductance_matrix())
    else:
        system = ElectricSystem(net, ["voltage"] * net.n_meshes, **kw)
        Y = port_relation(system).conductance_matrix()
    # a direct solve's Y is good to rounding; an iterative one's to about its tolerance
    method = system.method
    if method == "direct":
        return Y, 1e-9, "direct"
    return Y, max(1e-9, 1e4 * system.tol), f"{method}, tolerance {system.tol:g}"


def build_subckt(source, name, *, reduced=False, rshunt=None) -> Subckt:
    """The bed of `source` as `.subckt NAME <pins> ... .ends`: one pin per electrode mesh in the
    scene's mesh order, no sources (module docstring for the element conventions).

    Full form: every contact a resistor between local nodes n<k> and the pins; nodes with no
    path of positive conductance to any pin (floating clusters) are left out, or with `rshunt`
    [Ohm] kept and tied to the first pin (no current flows through the tie: the cluster holds no
    source; the subcircuit then references no node outside its pins). Reduced form: the k(k-1)/2
    resistors R_ab = -1/Y_ab of the pins' conductance matrix Y (`port_resistors`), exact for the
    DC network, O(k^2) lines whatever the bed. A pin with no path to another pin (open_pins)
    carries no current in either form: nothing inside joins it, so the circuit outside must give
    its node a DC path (a source, or leave the pin on ground)."""
    check_spice_name(name)
    if reduced and rshunt is not None:
        raise GranuCondError(f"rshunt = {rshunt!r}: the reduced subcircuit has no internal node "
                             "to tie (floating clusters carry no current and do not enter Y); "
                             "rshunt is for the full subcircuit")
    source, net, title = _source_network(source)
    N, M = net.n_nodes, net.n_meshes
    if M == 0:
        raise SetupError("the network has no electrode mesh: a subcircuit needs one pin per "
                         "electrode (list the meshes in [enable_electrical_conductivity] meshes)")
    pins = list(net.mesh_ids)
    pnodes = pin_names(pins)
    components = grounded_components(net, np.ones(M, bool))
    # the reduced form writes no contact: their map only (the counts in its header)
    body, c = _contact_lines(net, components, pnodes, rshunt=rshunt, tie_to=pnodes[0],
                             write=not reduced)
    # pins that share their component with no other pin: an open terminal in either form
    ml = components[0][N:]
    open_pins = [pins[m] for m in range(M) if (ml == ml[m]).sum() == 1]
    Y, pin_R, clipped = None, {}, 0
    if reduced:
        Y, rtol, method = _all_pin_conductances(source, net)
        pin_R, clipped = port_resistors(Y, rtol=rtol)
        Y = 0.5 * (Y + Y.T)
    t = (title or "contact network").replace("\n", " ")[:200]
    hint = " ".join(f"<{p}>" for p in pnodes)
    lines = [
        f"* GranuCond bed subcircuit {name}: {t}",
        ("* exported by granucond_fmu.spice.netlist: the contact network between its electrodes, "
         "no sources inside"),
        "* use it:  .include <this file>",
        f"*          X1 {hint} {name}",
        f"* e.g. {M} pins, the first on ground and 1 V on the others:  .include bed.lib / X1 0 "
        + " ".join(["top"] * (M - 1)) + f" {name} / V1 top 0 1 / .op  ->  bed current -i(V1) [A]",
        "* pins, in the scene's mesh order:",
    ]
    for m, (mid, p) in enumerate(zip(pins, pnodes)):
        note = " (open: no conducting path to another pin)" if mid in open_pins else ""
        lines.append(f"*   {m}: {p} = mesh {mid!r}{note}")
    if reduced:
        lines += [
            (f"* reduced form: the {M}x{M} port conductance matrix Y [S] (I = Y V, the FMU's "
             f"Y_a_b) as {len(pin_R)} resistors R<a>_<b> = -1/Y_ab [Ohm] between the pins, exact "
             "for the DC network"),
            (f"* of the full network of {N} particle nodes and "
             f"{int(c.pair_written.sum() + c.wall_written.sum())} contact resistors; "
             f"{clipped} off-diagonals positive by rounding written as no resistor"),
            f"* Y from {M} unit solves ({method}); checked a Laplacian to {rtol:g} of its diagonal",
            f".subckt {name} {' '.join(pnodes)}",
        ]
        lines += [f"R{a}_{b} {pnodes[a]} {pnodes[b]} {r!r}" for (a, b), r in pin_R.items()]
        cmap = ContactMap([""] * N, pnodes, np.zeros(len(net.G), bool),
                          np.zeros(len(net.wG), bool), np.full(len(net.G), np.nan),
                          np.full(len(net.wG), np.nan), c.floating_clusters, c.floating_nodes)
    else:
        lines += [
            f"* {N} particle nodes n<k> (local to the subcircuit), the pins as the electrode nodes",
            (f"* {int(c.pair_written.sum())} particle-particle resistors R<k>, "
             f"{int(c.wall_written.sum())} particle-mesh resistors RW<k>, R = 1/G [Ohm] "
             "(repr, 17 digits)"),
            _left_out_line(net, c, rshunt, tied=f"tied to pin {pnodes[0]} by rshunt",
                           floating="(no path to any pin)"),
            f".subckt {name} {' '.join(pnodes)}",
        ]
        lines += body
        cmap = c
    lines += [f".ends {name}", ""]
    return Subckt(**vars(cmap), text="\n".join(lines), name=name, pins=pins, pin_nodes=pnodes,
                  reduced=reduced, open_pins=open_pins, Y=Y, pin_R=pin_R, clipped=clipped)


def subckt_text(source, name, *, reduced=False, rshunt=None) -> str:
    """The subcircuit of `source` (build_subckt) as a string."""
    return build_subckt(source, name, reduced=reduced, rshunt=rshunt).text


def write_subckt(source, file, name, *, reduced=False, rshunt=None) -> Subckt:
    """Write the subcircuit of `source` (build_subckt) to `file` (a path or an open text file)."""
    sc = build_subckt(source, name, reduced=reduced, rshunt=rshunt)
    _write(sc.text, file, "subcircuit")
    return sc
