"""The electrode port relation of an unchanged network, from k basis solves (docs/architecture.md).

The potentials are linear in the electrode values u (V for voltage electrodes, A for current ones):
x = X u with X (n_unknowns, k) the responses to unit values. The electrodes then obey the hybrid
relation y = H u, y holding the current [A] of each voltage electrode and the voltage [V] of each
current electrode. A co-simulation step with an unchanged network costs H @ u, O(k^2), not a sparse
solve; potentials, contact currents and heat follow by superposition when they are asked for.

The port conductance matrix Y (k, k) [S] gives I = Y V for all electrodes as if each were
voltage-driven: symmetric (reciprocity), rows summing to zero on a connected bed; it is what an FMI
host needs to couple the bed implicitly (dI/dV).

One definition of the electrode currents: H takes each basis state's own `mesh_current`
(Tellegen's sum for two voltage electrodes, a Kirchhoff sum otherwise), the one a full state
reports, so y = H u, Y and `Simulation.probe_values()` of the superposed or directly solved state
agree to rounding of the superposition: 1e-13 relative, tested at 1e12 conductance contrast
(tests/behaviour/test_dynamics_trust.py), where a Kirchhoff sum at the mesh was 2.2e-5 off.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from granucond_fmu.electrics.system import ElectricState, ElectricSystem
from granucond_fmu.solvers.interface import SolveInfo


@dataclass
class PortRelation:
    """H, the basis X and the port conductance matrix Y of one ElectricSystem."""

    system: ElectricSystem
    X: np.ndarray  # (n_unknowns, k) [V per unit value]
    H: np.ndarray  # (k, k) hybrid matrix: y = H u
    basis_states: list  # ElectricState per unit electrode value
    # H and the electrode kinds as Python lists: an FMU step evaluates y = H u for a handful of
    # electrodes, where numpy's per-call cost (~1 us a call) would be most of the step
    _rows: list = field(init=False, repr=False)
    _kinds: list = field(init=False, repr=False)
    _fast: object = field(init=False, repr=False)
    # the Joule heat's quadratic form (joule_form.py), made when first asked for: it lives and dies
    # with this port relation, so a rebuilt network or system (a new PortRelation) has its own
    _joule: object = field(init=False, repr=False, default=None)

    def __post_init__(self):
        self._rows = self.H.tolist()
        self._kinds = [bool(x) for x in self.system.is_voltage]
        self._fast = unrolled_port_values(self._rows, self._kinds)

    def joule_form(self, n_particles: int):
        """The particle heat sources [W] as a quadratic form in the electrode values
        (joule_form.JouleForm: q(u) = sum_{a<=b} u_a u_b Q_ab), from the basis states' contact
        currents; made once per port relation (n_particles: the scene's sphere count)."""
        if self._joule is None or self._joule.Q.shape[1] != n_particles:
            from granucond_fmu.electrics.joule_form import joule_form

            basis = iter(self.basis_states)
            currents = []
            for m in range(len(self._kinds)):
                if self._kinds[m] or self.system.mesh_grounded[m]:  # port_relation's basis order
                    st = next(basis)
                    currents.append((st.current, st.wall_current))
                else:
                    currents.append(None)  # a floating electrode: no basis state, no current
            self._joule = joule_form(self.system.net, currents, n_particles)
        return self._joule

    # --- saved state (simulation/saved_state.py composes the parts) ---------------------------
    def export_state(self) -> tuple[list, dict]:
        """(plain values: one entry per basis state, arrays: X, H and each basis state's arrays
        under "<j>/")."""
        arrays = {"X": self.X, "H": self.H}
        plain = []
        for j, st in enumerate(self.basis_states):
            meta, a = st.export_state()
            plain.append(meta)
            arrays.update({f"{j}/{name}": v for name, v in a.items()})
        return plain, arrays

    @staticmethod
    def import_state(plain: list, reader, system: ElectricSystem) -> "PortRelation":
        """The PortRelation of `export_state` on `system` (shapes checked against its network);
        reader: a state_file.Reader over its entries, `plain` with its values restored."""
        net = system.net
        k = net.n_meshes
        X = reader.array("X", "f", shape=(system.n_unknowns, k), dtype=float)
        H = reader.array("H", "f", shape=(k, k), dtype=float)
        states = [ElectricState.import_state(s, reader.sub(f"{j}/"), net, f"ports/{j}")
                  for j, s in enumerate(plain)]
        return PortRelation(system, X, H, states)

    @property
    def is_voltage(self) -> np.ndarray:
        return self.system.is_voltage

    def port_values(self, u):
        """(y, mesh voltages [V], mesh currents [A], power sum V_m I_m [W]) for electrode values u
        (a sequence of k floats: V of voltage, A of current electrodes), as Python lists, in
        O(k^2): y = H u holds the current of each voltage electrode and the voltage of each
        current one. The power is what the electrodes feed into the bed (= sum R I^2, Tellegen).
        Plain Python floats: for a handful of electrodes numpy's per-call cost (~1 us) would be
        most of an FMU step; up to 8 electrodes the products are unrolled
        (unrolled_port_values)."""
        if self._fast is not None:
            return self._fast(*u)
        return outputs_loop(self._rows, self._kinds, u)

    def outputs(self, u) -> np.ndarray:
        """y = H u: currents [A] of voltage electrodes, voltages [V] of current electrodes."""
        return np.array(self.port_values(u)[0])

    def mesh_values(self, u):
        """(mesh voltages [V], mesh currents [A]) arrays for electrode values u, in O(k^2)."""
        _, v, i, _ = self.port_values(np.asarray(u, float).tolist())
        return np.array(v), np.array(i)

    def conductance_matrix(self) -> np.ndarray:
        """Y (k, k) [S] with I = Y V for all electrodes (partial inversion of H); NaN rows and
        columns for current electrodes that are cut off from every voltage electrode."""
        a = np.flatnonzero(self.is_voltage)
        b = np.flatnonzero(~self.is_voltage)
        k = len(self.is_voltage)
        Y = np.full((k, k), np.nan)
        H = self.H
        Haa, Hab, Hba, Hbb = H[np.ix_(a, a)], H[np.ix_(a, b)], H[np.ix_(b, a)], H[np.ix_(b, b)]
        if len(b) == 0:
            Y[np.ix_(a, a)] = Haa
            return Y
        grounded = self.system.mesh_grounded[b]
        bg = b[grounded]
        if len(bg):
            g = np.flatnonzero(grounded)
            Hbb_g = Hbb[np.ix_(g, g)]
            inv = np.linalg.inv(Hbb_g)
            Hab_g, Hba_g = Hab[:, g], Hba[g, :]
            Y[np.ix_(a, a)] = Haa - Hab_g @ inv @ Hba_g
            Y[np.ix_(a, bg)] = Hab_g @ inv
            Y[np.ix_(bg, a)] = -inv @ Hba_g
            Y[np.ix_(bg, bg)] = inv
        else:
            Y[np.ix_(a, a)] = Haa
        return Y

    def state(self, u) -> ElectricState:
        """The full ElectricState for electrode values u by superposition of the basis (no
        solve); its checks are evaluated anew for the combination."""
        s = self.system
        u = s.check_values(u)
        x = self.X @ u
        first = self.basis_states[0]
        info = SolveInfo("superposition", iterations=0, converged=all(
            st.converged for st in self.basis_states))
        return s.state_from(x, u, info, s.span(u) if np.any(u) else first.span)


def unrolled_port_values(rows, kinds, k_max: int = 8):
    """port_values for this H as one Python function of the k values with the products
    unrolled (the loop's arithmetic in the loop's order: y_m = 0.0 + H_m0 u_0 + H_m1 u_1 + ...,
    power = 0.0 + V_0 I_0 + ...), ~4x faster than the loop for two electrodes; None beyond
    k_max electrodes. The H entries are the function's defaults (floats, no source text)."""
    k = len(rows)
    if not 1 <= k <= k_max:
        return None
    h = [f"h{m}_{n}" for m in range(k) for n in range(k)]
    args = ", ".join(f"u{n}" for n in range(k))
    lines = [f"def port_values({args}, *, {', '.join(f'{x}=_h[{j}]' for j, x in enumerate(h))}):"]
    for m in range(k):
        lines.append(f"    y{m} = 0.0" + "".join(f" + h{m}_{n} * u{n}" for n in range(k)))
    v = [f"u{m}" if kinds[m] else f"y{m}" for m in range(k)]
    i = [f"y{m}" if kinds[m] else f"u{m}" for m in range(k)]
    ys = ", ".join(f"y{m}" for m in range(k))
    lines.append(f"    return [{ys}], [{', '.join(v)}], [{', '.join(i)}], 0.0"
                 + "".join(f" + {a} * {b}" for a, b in zip(v, i)))
    scope = {"_h": [float(x) for row in rows for x in row]}
    exec("\n".join(lines), scope)  # noqa: S102 (generated from k alone; H enters as numbers)
    return scope["port_values"]


def port_relation(system: ElectricSystem) -> PortRelation:
    """Solve the k unit problems of `system` and assemble H (k basis solves, then O(k^2) a step).
    A current electrode that is cut off from the voltage electrodes gets a zero column (its unit
    current cannot flow; only u = 0 is admissible there)."""
    k = system.net.n_meshes
    N = system.net.n_nodes
    X = np.zeros((system.n_unknowns, k))
    H = np.zeros((k, k))
    states = []
    for m in range(k):
        if not system.is_voltage[m] and not system.mesh_grounded[m]:
            H[m, m] = np.nan  # its voltage is undetermined (floating electrode)
            continue
        u = np.zeros(k)
        u[m] = 1.0
        st = system.solve(u, x0=np.zeros(system.n_unknowns))
        X[:, m] = system.solution
        states.append(st)
        for n in range(k):
            if system.is_voltage[n]:
                # the state's own electrode current (Tellegen's sum for two voltage electrodes,
                # exact where a Kirchhoff sum at the mesh has lost its digits: 2e-5 off at 1e12
                # contrast), so that y = H u is what the full state reports (one definition)
                H[n, m] = st.mesh_current[n]
            else:
                uidx = system.uidx[N + n]
                H[n, m] = st.mesh_voltage[n] if uidx >= 0 else np.nan
    return PortRelation(system, X, H, states)


def outputs_loop(rows, kinds, u):
    """(y, v, i, power) of the port relation y = H u in plain floats: rows of H, kinds (True for
    a voltage port), u the port values (V or A); v [V] and i [A] per port, power sum v i [W]. The
    loop behind PortRelation.port_values above 8 electrodes, and the reference of its unrolled
    form."""
    y, v, i = [], [], []
    power = 0.0
    for row, is_v, um in zip(rows, kinds, u):
        ym = 0.0
        for h, un in zip(row, u):
            ym += h * un
        y.append(ym)
        vm, im = (um, ym) if is_v else (ym, um)
        v.append(vm)
        i.append(im)
        power += vm * im
    return y, v, i, power
