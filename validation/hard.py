"""Hard cases for numerical stability: each is solved to its stated accuracy or refused with a clear
message (issue 6, item 5).

    contrast 1e12        two-material bed: GranuCond (auto solver, default tolerance 1e-7 of the
                         span, and the direct solve) against the longdouble reference
    near-zero areas      contacts of G = 1e-30 S and 1e-300 S in series with 1e4 S ones, and G = 0
                         (open): GranuCond and ngspice (R up to 1e300 Ohm) against the exact series
    floating electrode   a voltage plate touching nothing (0 A), a zero-current plate touching
                         nothing (NaN V), a current plate touching nothing (refused)
    current only         no voltage electrode: refused by the solve and by the netlist export
    million particles    100^3 cubic lattice (full suite only): CG-AMG against the analytic
                         layer potentials
    servo overshoot      a DEM bed whose lid servo overshoots: every re-solve against a direct
                         solve of the same network

A hard case that cannot run (a module that does not import, ngspice missing) is a failure
(`attempt`), never a pass.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from granucond_fmu import gallery
from granucond_fmu.spice import netlist, ngspice as spice
from granucond_fmu.electrics.system import ElectricSystem
from granucond_fmu.errors import GranuCondError, SetupError
from granucond_fmu.network.build import ContactNetwork
from granucond_fmu.simulation import Simulation

from . import cases, compare, reference


@dataclass
class HardResult:
    name: str
    passed: bool
    outcome: str  # "solved" / "refused" / "could not run"
    detail: str
    seconds: float
    issues: list = None  # named sub-checks that failed (e.g. "lid current")


def _dv(st, ref):
    g = ref["grounded"]
    return float(np.max(np.abs(st.potential[g] - ref["phi"][g]))) / ref["span"]


def contrast_1e12(n=2000) -> HardResult:
    """Stated accuracy: GranuCond's hypre_convergence_tolerance (1e-7 of the span, the default)
    for `auto` and `direct`. CG-AMG is measured and reported too; it is flagged, not failed, when
    it misses the tolerance (its stopping test is an error estimate, weakest at this contrast)."""
    t = time.perf_counter()
    c = cases.settled(n, contrast=1e12)
    ref = reference.solve(c.net, c.kinds, c.values)
    out = []
    ok = True
    for solver, tol in (("auto", 1e-7), ("direct", 1e-7), ("cg_amg", 1e-7)):
        st = ElectricSystem(c.net, c.kinds, solver=solver, tol=tol).solve(c.values)
        dv = _dv(st, ref)
        good = dv <= tol
        if solver != "cg_amg":
            ok &= good
        out.append(f"{solver} ({st.method}) dV {dv:.1e} " + ("<=" if good else "EXCEEDS")
                   + f" tol {tol:g}")
    return HardResult(f"contrast 1e12, {c.size} particles", ok, "solved", "; ".join(out),
                      time.perf_counter() - t)


def near_zero_areas(runner="auto", with_spice=True) -> HardResult:
    """floor - 1e4 S - n0 - g_small - n1 - 1e4 S - n2 - 1e4 S - lid, plus a G = 0 branch n1-n3
    (n3 also touches the lid with G = 0): n3 floats; R = fsum(1/G).

    Stated accuracy: the potentials and contact currents to the cross-check thresholds, and the
    current through the small contact itself, G_small (phi_0 - phi_1), to 1e-14 relative in both
    tools. A mesh current summed as G_wall (V_m - phi) over the electrode's contacts has no correct
    digit here (the drop is below eps V; the longdouble reference has the same limit), so the lid
    current is reported against 1/R itself: GranuCond (I = P / dV for two voltage electrodes since
    electrics commit de91bc4) and ngspice's MNA branch current i(V) are both exact."""
    t = time.perf_counter()
    details, ok, issues = [], True, []
    for g_small in (1e-6, 1e-30, 1e-300):
        net = ContactNetwork.from_edges(4, ["floor", "lid"], ni=[0, 1, 1], nj=[1, 2, 3],
                                        G=[g_small, 1e4, 0.0], wn=[0, 2, 3], wm=[0, 1, 1],
                                        wG=[1e4, 1e4, 0.0])
        R = math.fsum([1e-4, 1.0 / g_small, 1e-4, 1e-4])
        case = compare.Case(f"G={g_small:g}", net, ["voltage", "voltage"], np.array([0.0, 1.0]))
        r = compare.run_case(case, runner, with_spice=with_spice)
        st = ElectricSystem(net, ["voltage", "voltage"]).solve([0.0, 1.0])
        e_gc = abs(-st.current[0] * R - 1.0)  # current n0 -> n1 is negative (lid at 1 V)
        em_gc = abs(st.mesh_current[1] * R - 1.0)  # the lid current against 1/R itself
        # the small contact carries the whole volt: its drop rounds by eps/2 of 1 V, G dV and
        # I R once each, R is fsum-exact: ~2 eps; 1e-14 = 45 eps. The lid current I = P / dV
        # adds the power's sum of 3 positive terms and the division: 1e-12 = 4500 eps (a
        # Kirchhoff sum at the lid keeps no digit here)
        ok &= r.passed and e_gc <= 1e-14 and st.floating_nodes == 1
        if not em_gc <= 1e-12:  # GranuCond states I = P / dV is exact here
            issues.append("lid current")
        d = (f"G={g_small:g} S: small-contact current |I R - 1| GranuCond {e_gc:.1e}; lid "
             f"current |I R - 1| GranuCond {em_gc:.1e}"
             + ("" if em_gc <= 1e-12 else " FAIL"))  # the lid's bound above
        if with_spice:
            nl = netlist.build_netlist(net, ["voltage", "voltage"], [0.0, 1.0])
            res = spice.run(nl.text, runner)
            I_ng = (res.voltages["n1"] - res.voltages["n0"]) / nl.R[0]
            e_ng = abs(I_ng * R - 1.0)
            em_ng = abs(-res.currents[nl.vsources[1]] * R - 1.0)  # MNA branch current
            # the same few roundings of the small contact's drop as GranuCond's (45 eps)
            ok &= e_ng <= 1e-14 and "n3" not in res.voltages
            d += f"; ngspice small-contact {e_ng:.1e}, lid i(V) {em_ng:.1e}"
        ok &= not r.failures
        details.append(d + ("" if not r.failures else " FAIL " + "; ".join(r.failures)))
    return HardResult("contacts with areas near zero (G 1e-6 .. 1e-300 S, G = 0)",
                      ok and not issues, "solved", " / ".join(details), time.perf_counter() - t,
                      issues=sorted(set(issues)))


def floating_electrode() -> HardResult:
    t = time.perf_counter()
    scene, R = gallery.chain(n=5)
    far = gallery.plate_mesh("far", 1.0, 1e-3, voltage=5.0)  # 1 m above: touches nothing
    probe = gallery.plate_mesh("probe", -1.0, 1e-3)  # zero current, touches nothing
    sc = gallery.make_scene(scene.particles.x, scene.particles.radius,
                            meshes=list(scene.meshes) + [far, probe])
    res = Simulation(sc).solve()
    st = res.state
    v_far, i_far = st.mesh("far")
    v_probe, i_probe = st.mesh("probe")
    # R is the chain's closed form of the intended overlaps: the centres' rounding moves each by
    # eps |z| / delta (<= 5.4e-13 at z <= 4.5 mm, delta = 2 um), G by half that: <= 2.7e-13
    ok = (i_far == 0.0 and v_far == 5.0 and math.isnan(v_probe) and i_probe == 0.0
          and abs(st.mesh("lid")[1] * R - 1.0) < 1e-12)  # 1e-12: 3.7x the bound above
    nl = netlist.build_netlist(Simulation(sc))
    ok &= nl.mesh_names[3] == "" and "V2 e2 0 DC 5.0" in nl.text
    detail = (f"voltage plate touching nothing: {v_far:g} V, {i_far:g} A; zero-current plate "
              f"touching nothing: {v_probe} V (left out of the netlist)")
    # a current plate touching nothing: refused
    cur = gallery.plate_mesh("far", 1.0, 1e-3, current=1e-3)
    sc2 = gallery.make_scene(scene.particles.x, scene.particles.radius,
                             meshes=list(scene.meshes) + [cur])
    msgs = []
    for what, f in (("solve", lambda: Simulation(sc2).solve()),
                    ("netlist", lambda: netlist.build_netlist(Simulation(sc2)))):
        try:
            f()
            ok = False
            msgs.append(f"{what}: NOT refused")
        except SetupError as e:
            ok &= "'far'" in str(e) and "no conducting path" in str(e)
            msgs.append(f"{what} refused: {e}")
    return HardResult("floating electrode", ok, "solved + refused", detail + "; " + "; ".join(msgs),
                      time.perf_counter() - t)


def current_only() -> HardResult:
    t = time.perf_counter()
    scene, _ = gallery.chain(n=4)
    for m in scene.meshes:
        m.voltage, m.current = None, 1e-3 if m.id == "lid" else -1e-3
    msgs, ok = [], True
    for what, f in (("solve", lambda: Simulation(scene).solve()),
                    ("netlist", lambda: netlist.build_netlist(Simulation(scene)))):
        try:
            f()
            ok = False
            msgs.append(f"{what}: NOT refused")
        except GranuCondError as e:
            ok &= "no voltage electrode" in str(e)
            msgs.append(f"{what} refused: {e}")
    return HardResult("only current electrodes", ok, "refused", "; ".join(msgs),
                      time.perf_counter() - t)


def million(n_side=100) -> HardResult:
    """n_side^3 simple-cubic lattice between plates, CG-AMG at tolerance 1e-9: every layer's
    potential against the analytic series value."""
    t = time.perf_counter()
    r, delta = 0.5e-3, 2e-6
    scene, R = gallery.cubic_lattice(n_side, n_side, n_side, r=r, delta=delta)
    scene.conductivity.solver = "cg_amg"
    scene.conductivity.hypre_convergence_tolerance = 1e-9
    res = Simulation(scene).solve()
    st = res.state
    gw = gallery.contact_conductance_wall(r, delta / 2)
    gp = gallery.contact_conductance_pair(r, delta)
    s = 2 * r - delta
    layer = np.rint((scene.particles.x[:, 2] - s / 2) / s).astype(int)
    Rcol = 2 / gw + (n_side - 1) / gp
    v_an = (1 / gw + layer / gp) / Rcol  # floor 0 V, lid 1 V
    dv = float(np.max(np.abs(res.particle_potential - v_an)))
    dR = abs(res.electric_resistance - R) / R
    ok = dv <= 1e-8 and dR <= 1e-7  # tolerance 1e-9 of the span, x10 for the geometric formula
    return HardResult(f"million-particle network ({n_side ** 3} spheres)", ok, "solved",
                      f"cg_amg {st.iterations} it, max |V - V_analytic| {dv:.1e} V of 1 V, "
                      f"R error {dR:.1e}, solve {st.solve_seconds:.1f} s, setup "
                      f"{st.setup_seconds:.1f} s", time.perf_counter() - t)


def servo_overshoot(n=300) -> HardResult:
    """A lid servo with 20x the gain at 0.3 m/s overshoots its 0.5 N target and rings: contacts
    open and close, the network changes from solve to solve. Stated accuracy: every re-solve of
    the run (cg_amg at the default tolerance 1e-7) within 1e-6 of the span of a direct solve of the
    same network, with its current balance below 1e-9."""
    t = time.perf_counter()
    sim = Simulation(cases.dem_scene(n, duration=0.03, force=0.5, vmax=0.3, gain=20.0,
                               extra='solver = "cg_amg"'))
    worst, worst_bal, fmax, checked = 0.0, 0.0, 0.0, 0
    for k in range(1, 31):
        sim.advance(0.001 * k)
        fmax = max(fmax, abs(sim.dem.mesh_force("lid")[2]))
        res = sim.result
        if res is None or not np.isfinite(res.state.potential).any():
            continue
        ref = ElectricSystem(res.network, ["voltage", "voltage"], solver="direct").solve(
            sim.values)
        g = np.isfinite(ref.potential)
        worst = max(worst, float(np.max(np.abs(res.state.potential[g] - ref.potential[g]))))
        worst_bal = max(worst_bal, res.state.current_balance)
        checked += 1
    overshoot = fmax / 0.5 - 1.0
    # cg_amg stops when its error estimate (the preconditioned correction) is below 1e-7 of the
    # 1 V span; the true error is at most that over 1 - rho for the AMG cycle's contraction
    # factor rho (M^-1 A >= 1 - rho): 1e-6 allows rho up to 0.9. Two voltage electrodes: the
    # currents are Tellegen's (I, -I), balanced to rounding, 1e-9 a loose bound of it
    ok = checked > 10 and worst <= 1e-6 and worst_bal <= 1e-9 and overshoot > 0.1
    return HardResult("bed where a servo overshoots", ok, "solved",
                      f"{n} spheres, lid force peaks {overshoot:.0%} above its 0.5 N target; "
                      f"{checked} re-solves checked ({sim.solves} in all): max dV {worst:.1e} of "
                      f"the span against direct, current balance <= {worst_bal:.1e}",
                      time.perf_counter() - t)


# what a hard case raises when something it needs is not there: a module that does not import, a
# tool that is not installed (ngspice, its shared library, an executable)
CANNOT_RUN = (ImportError, OSError, spice.SpiceNotInstalled)


def attempt(case, *args) -> HardResult:
    """case(*args), or, when it cannot run (CANNOT_RUN), a failed HardResult named after the case
    that says why: a case that did not run has not passed."""
    t = time.perf_counter()
    try:
        return case(*args)
    except CANNOT_RUN as e:
        return HardResult(case.__name__, False, "could not run",
                          f"could not run: {type(e).__name__}: {e}", time.perf_counter() - t)


def run(full=False, runner="auto", log=print):
    out = [attempt(contrast_1e12, 2000 if full else 400), attempt(near_zero_areas, runner),
           attempt(floating_electrode), attempt(current_only)]
    if full:
        out.append(attempt(million))
    out.append(attempt(servo_overshoot))
    for h in out:
        log(f"  hard: {h.name:<44} {h.outcome:<16} {'ok' if h.passed else 'FAIL'}  {h.detail}")
    return out


def table(results) -> str:
    lines = ["| hard case | outcome | pass | detail | time [s] |", "|---|---|---|---|---|"]
    for h in results:
        lines.append(f"| {h.name} | {h.outcome} | {'yes' if h.passed else 'NO'} | "
                     f"{h.detail.replace('|', '/')} | {h.seconds:.2f} |")
    return "\n".join(lines)
