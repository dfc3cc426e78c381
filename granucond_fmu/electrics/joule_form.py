"""The Joule heat of an unchanged network as a quadratic form in the electrode values [W].

Every contact current is linear in the electrode values u (V of voltage, A of current
electrodes): I_c(u) = sum_a u_a I_c^a, I^a the currents of the port relation's basis state a
(ports.py). The heat of a contact, P_c = beta_c I_c^2 / G_c (heating.py), and the heat source of
each particle, q_i = sum_c w_ic P_c (half of a pair contact's heat to each of its spheres, all of
a wall contact's to its sphere), are therefore a quadratic form

    q(u) = sum_{a <= b} u_a u_b Q_ab,    Q_aa = w (beta/G) I^a I^a,    Q_ab = 2 w (beta/G) I^a I^b

with k(k+1)/2 basis heat vectors Q_ab (N,) [W per unit value squared], computed once per port
relation. A change of electrode values then costs k(k+1)/2 N multiply-adds instead of the
per-contact superposition (potentials, currents, checks, contact heat). The form agrees with the
superposed state's particle heat to rounding: 1e-12 relative to sum_ab |u_a u_b| |Q_ab| (tested
on the 500-sphere bed; the difference is the order of the sums, and where the u_a I^a nearly
cancel, as for two voltage electrodes both far from 0 V, both paths lose the same digits).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granucond_fmu.electrics import heating


@dataclass
class JouleForm:
    """q(u) = sum_{a <= b} u_a u_b Q[p] with pairs[p] = (a, b) (see the module docstring)."""

    pairs: list  # [(a, b)] with a <= b, k(k+1)/2 of them
    Q: np.ndarray  # (k(k+1)/2, N) [W / unit value^2]
    totals: list = None  # sum over the particles of each Q[p] [W / unit value^2]

    def __post_init__(self):
        if self.totals is None:
            self.totals = [float(x) for x in self.Q.sum(axis=1)]

    def total(self, u) -> float:
        """The bed's Joule heat [W] for electrode values u: sum_i q_i(u), without the vector."""
        return sum(u[a] * u[b] * t for (a, b), t in zip(self.pairs, self.totals))

    def sources(self, u, out=None) -> np.ndarray:
        """Heat source per particle [W] for electrode values u (a sequence of k floats), written
        into out (N,) when given."""
        w = np.array([u[a] * u[b] for a, b in self.pairs])
        return np.dot(w, self.Q, out=out)

    def sources_reference(self, u) -> np.ndarray:
        """The same sum, term by term (for tests)."""
        q = np.zeros(self.Q.shape[1])
        for (a, b), Qp in zip(self.pairs, self.Q):
            q += float(u[a]) * float(u[b]) * Qp
        return q


def joule_form(net, basis_currents, n_particles: int) -> JouleForm:
    """The form of network `net` (ContactNetwork with heating prefactors beta, wbeta) from the
    contact currents of its k basis states: basis_currents[a] = (pair currents (n_pairs,) [A],
    wall currents (n_walls,) [A]) for a unit value of electrode a, or None for an electrode
    whose unit value carries no current (a floating current electrode: only u_a = 0 is
    admissible)."""
    k = len(basis_currents)
    # beta / G per contact, 0 where G = 0 (heating.contact_heat)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(net.G > 0, np.asarray(net.beta, float) / net.G, 0.0)
        wc = np.where(net.wG > 0, np.asarray(net.wbeta, float) / net.wG, 0.0)
    zero = (np.zeros(len(net.G)), np.zeros(len(net.wG)))
    cur = [b if b is not None else zero for b in basis_currents]
    pairs, rows = [], []
    for a in range(k):
        for b in range(a, k):
            f = 1.0 if a == b else 2.0
            pair_heat = f * c * cur[a][0] * cur[b][0]
            wall_heat = f * wc * cur[a][1] * cur[b][1]
            pairs.append((a, b))
            rows.append(heating.particle_heat(n_particles, net.pi, net.pj, pair_heat, net.wp,
                                              wall_heat))
    Q = np.array(rows) if rows else np.zeros((0, n_particles))
    return JouleForm(pairs, np.ascontiguousarray(Q))
