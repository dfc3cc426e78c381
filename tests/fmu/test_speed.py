"""The FMU's per-step fast paths give the answers of the slow paths they replace (issue 13 item 6).

* the Joule heat of an unchanged network as a quadratic form in the electrode values
  (electrics/joule_form.py) against the superposed state's particle heat, for two and three
  electrodes (one a current electrode), and dropped with its port relation when the network is
  rebuilt;
* the heat sub-steps in one kernel (thermal/fixed_graph.py, HeatTransfer.advance) against the
  step-by-step path, the stability bound kept per contact graph and computed anew for a new one,
  energy conserved;
* Simulation.set_port_electrodes + advance against set_electrodes + the reference advance over
  many steps of changing inputs on the 500-sphere bed;
* the FMU with its fast paths against the same FMU with them off (slave.fast_paths = False), and
  hostile calls still refused on the fast paths.

Speed itself is measured by benchmarks/fmu_step.py, not asserted here.
"""

from __future__ import annotations

import gc
import math
import sys

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.electrics import heating
from granucond_fmu.electrics.ports import port_relation
from granucond_fmu.electrics.system import ElectricSystem
from granucond_fmu.network.build import build_network
from granucond_fmu.scene import load_scene
from granucond_fmu.simulation import Simulation
from granucond_fmu.thermal.fixed_graph import advance_explicit, advance_explicit_reference

from tests.support import testing


def _sim(path) -> Simulation:
    sim = Simulation(load_scene(path), want_ports=True)
    sim.initialize()
    return sim


def _superposed_heat(pr, u, n):
    """The slow path's particle heat [W]: the superposed state's contact currents."""
    net = pr.system.net
    st = pr.state(u)
    return heating.particle_heat(n, net.pi, net.pj, heating.contact_heat(net.G, st.current,
                                                                         net.beta),
                                 net.wp, heating.contact_heat(net.wG, st.wall_current, net.wbeta))


def _scale(form, u):
    return sum(abs(u[a] * u[b]) * np.abs(Q).max() for (a, b), Q in zip(form.pairs, form.Q))


def test_joule_form_is_the_superposed_heat_on_the_500_sphere_bed(heat_scene):
    sim = _sim(heat_scene)
    n = len(sim.scene.particles.radius)
    form = sim.ports.joule_form(n)
    assert form.pairs == [(0, 0), (0, 1), (1, 1)]  # k(k+1)/2 basis vectors for k = 2
    assert sim.ports.joule_form(n) is form  # made once per port relation
    for u in ([0.0, 0.01], [0.0, -0.37], [0.004, 0.01], [1.0, 1.01]):
        slow = _superposed_heat(sim.ports, u, n)
        fast = form.sources(u)
        # bound: the module docstring of joule_form (the same products summed in another order:
        # per sphere <= 12 contacts of k basis currents, c eps of the absolute terms, <= 2k
        # _scale by AM-GM on |Q_ab|); 1e-12 = 4500 eps, measured 2.6 eps
        assert np.abs(fast - slow).max() <= 1e-12 * _scale(form, u), u
        # k(k+1)/2 = 3 products per sphere, each |w_p Q_p| <= _scale: 3 eps worst case, x150
        assert np.abs(form.sources_reference(u) - fast).max() <= 1e-13 * _scale(form, u)
    # the scale of the figure: floor 0 V, lid 10 mV, the bed's total Joule heat = V I
    sim.set_electrodes([0.0, 0.01])
    q = form.sources([0.0, 0.01])
    # u_floor = 0: q = u^2 Q_11, positive terms, no cancellation; the sums over 500 spheres
    # and 2430 contacts round to <= n eps relative worst case (5.4e-13), below 1e-12
    assert q.sum() == pytest.approx(sim.result.heating_power, rel=1e-12)
    assert form.total([0.0, 0.01]) == pytest.approx(q.sum(), rel=1e-12)
    # P = V I holds to the direct solve's refinement (64 eps of the span in the potentials, the
    # power stationary in them) and the sums' n eps: ~1e-13; 1e-9 catches a wrong factor
    assert q.sum() == pytest.approx(0.01 * sim.result.state.mesh_current[1], rel=1e-9)


def test_joule_form_with_a_current_electrode_three_electrodes():
    scene, R = gallery.zero_current_bridge()
    kinds = ["voltage" if m.kind == "voltage" else "current" for m in scene.electrodes()]
    net = build_network(scene)
    if net.beta is None:  # the bridge has no heating asked for: beta = 1 on every contact
        net.beta, net.wbeta = np.ones(len(net.G)), np.ones(len(net.wG))
    pr = port_relation(ElectricSystem(net, kinds, solver="direct"))
    n = len(scene.particles.radius)
    form = pr.joule_form(n)
    assert len(form.pairs) == 6
    for u in ([0.0, 3e-3, 2.0], [0.5, -1e-3, 0.0], [1.0, 0.0, 1.0]):
        slow = _superposed_heat(pr, u, n)
        # bound: as on the 500-sphere bed (joule_form's docstring), k = 3
        assert np.abs(form.sources(u) - slow).max() <= 1e-12 * _scale(form, u), u
    # floor 0 V, bridge 0 A, lid 2 V: four wall contacts of G = 1/R_wall in series carry
    # I = 2 V / R, each gives all its heat I^2 R_wall... to its sphere: sum = 2 V I
    q = form.sources([0.0, 0.0, 2.0])
    # a direct solve of a few spheres: P = V I to ~10 eps; 1e-10 catches a contact's heat
    # given to both spheres (a factor 2) or lost
    assert q.sum() == pytest.approx(2.0 * 2.0 / R, rel=1e-10)


def test_joule_form_is_dropped_with_the_port_relation(heat_scene):
    sim = _sim(heat_scene)
    n = len(sim.scene.particles.radius)
    u = [0.0, 0.01]
    before = sim.set_port_electrodes(u)
    q0 = sim.heat.source.copy()
    form0 = sim.ports.joule_form(n)
    # a rebuilt network: twice the resistivity, then solve_system off and on (a new system and
    # port relation, as a resistivity change or a contact change rebuilds them)
    mat = sim.scene.main_material()
    rho = next(m.specificElectricalResistance for m in sim.scene.materials if m.name == mat)
    sim.scene.override_material(mat, specificElectricalResistance=2.0 * rho)
    sim.set_solve_system(False)
    sim.set_solve_system(True)
    after = sim.set_port_electrodes(u)
    assert sim.ports.joule_form(n) is not form0
    slow = _superposed_heat(sim.ports, u, n)
    # u_floor = 0: one positive quadratic term, so |slow| is the form's scale: bound as in the
    # first test
    assert np.abs(sim.heat.source - slow).max() <= 1e-12 * np.abs(slow).max()
    # the bulk resistance doubled but the contact model's is not all bulk: the heat falls, and
    # the current with it, by the same factor (P = V I)
    ratio = sim.heat.source.sum() / q0.sum()
    assert ratio < 0.9
    # P = V I on each network to the direct solves' ~1e-13 (first test); 1e-9 still tells a
    # heat that followed the old form (ratio 1) from the new one
    assert ratio == pytest.approx(after.currents[1] / before.currents[1], rel=1e-9)


def test_heat_kernel_is_the_step_by_step_path_and_conserves_energy(heat_scene):
    sim = _sim(heat_scene)
    h = sim.heat
    sim.set_electrodes([0.0, 0.05])  # strong heating: the temperatures move by kelvins
    dt = 0.5 * h.stable_step()
    T1, T2 = h.T.copy(), h.T.copy()
    work = np.empty_like(T1)
    b1, t1 = advance_explicit(T1, h.C, h.pi, h.pj, h.H, h.wp, h.wH, h.wT, h.source, dt, 2000,
                              work, 0.0, 0.0)
    b2, _ = advance_explicit_reference(T2, h.C, h.pi, h.pj, h.H, h.wp, h.wH, h.wT, h.source, dt,
                                        2000, 0.0, 0.0)
    rise = np.abs(T2 - h.T).max()
    assert rise > 1.0
    eps = np.finfo(float).eps
    # numpy's add.at sums each sphere's fluxes in another order: the paths differ by c eps of a
    # step's increment and then by the rounding of T + increment (eps/2 |T|). The step at half
    # the limit is a convex combination (non-expansive in max norm), so the differences add over
    # n = 2000 steps: n eps |T| worst case, sqrt(n) eps |T| = 45 eps |T| for random-sign
    # rounding (Higham & Mary); 1e-13 = 450 eps |T| is 10x that (measured 0.9 eps)
    assert np.abs(T1 - T2).max() <= 1e-13 * np.abs(T2).max()
    # the bath heat: a running sum of 2000 steps (n eps worst case, 4.4e-13) of fluxes whose T
    # differ by the bound above
    assert b1 == pytest.approx(b2, rel=1e-12)
    # t = dt + dt + ...: the k-th addition rounds by <= eps/2 k dt, so |t - n dt| <= eps/4 n^2 dt:
    # relative n eps / 4 = 1.1e-13; twice that (measured 103 eps = 2.3e-14)
    assert t1 == pytest.approx(2000 * dt, rel=2000 * eps / 2)
    # energy: heat in = stored + to the baths, to rounding. Each step rounds every T (eps/2 |T|,
    # stored as C T) and the running bath sum (eps/2 |b|): over n steps the balance holds to
    # n eps/2 (C |T| + |b|); twice that (C T is 67x the heat in here: 5.7e-13 of it)
    stored = float(h.C @ (T1 - h.T))
    heat_in = 2000 * dt * h.source.sum()
    assert abs(heat_in - stored - b1) <= 2000 * eps * (float(h.C @ np.abs(T1)) + abs(b1))


def test_heat_advance_kernel_against_reference_with_sub_steps(heat_scene):
    a, b = _sim(heat_scene), _sim(heat_scene)
    b.heat.kernel = False
    for s in (a, b):
        s.set_electrodes([0.0, 0.05])
    dur = 7.3 * a.heat.stable_step()  # 9 sub-steps per advance
    for _ in range(50):
        assert a.heat.advance(dur) == b.heat.advance(dur) == 9
    assert (b.heat.T - 293.15).max() > 1.0
    # the kernel does the step path's arithmetic in its order: the same numbers to the bit
    assert np.array_equal(a.heat.T, b.heat.T)
    assert a.heat.heat_to_baths == b.heat.heat_to_baths != 0.0
    assert a.heat.time == b.heat.time


def _explicit_limit(h) -> float:
    """min_i C_i / (sum of the conductances at i) [s] of HeatTransfer h's graph now, summed as
    stable_step sums them (pairs i, pairs j, walls): the same number to the bit."""
    s = np.zeros(len(h.T))
    np.add.at(s, h.pi, h.H)
    np.add.at(s, h.pj, h.H)
    np.add.at(s, h.wp, h.wH)
    with np.errstate(divide="ignore"):
        return float(np.where(s > 0, h.C / s, np.inf).min())


def test_stable_step_is_kept_per_contact_graph(heat_scene):
    sim = _sim(heat_scene)
    h = sim.heat
    lim = h.stable_step()
    assert lim == _explicit_limit(h)
    # a new graph (the contacts set again, conductances doubled): computed anew
    h.H = 2.0 * h.H
    # rel=0: the same sums in the same order (_explicit_limit's docstring)
    assert h.stable_step() == pytest.approx(_explicit_limit(h), rel=0) and h.stable_step() < lim
    # the explicit step's limit still guards step()
    with pytest.raises(Exception, match="stability"):
        h.step(1.01 * h.stable_step())


def test_set_port_electrodes_and_kernel_follow_the_slow_path_over_many_steps(heat_scene):
    fast, slow = _sim(heat_scene), _sim(heat_scene)
    slow.heat.kernel = False
    t = 0.0
    volts = [0.01, 0.03, -0.02, 0.0, 0.025]
    for k in range(200):
        u = [0.0, volts[k % len(volts)]]
        po = fast.set_port_electrodes(u)
        slow.set_electrodes(u)
        # H u (k = 2 products) against the slow path's current; both are the direct basis
        # solves' Tellegen sums over 2430 contacts (pairwise, ~20 eps): 1e-12 = 4500 eps
        assert po.currents[1] == pytest.approx(slow.result.state.mesh_current[1], rel=1e-12)
        t += 1e-3
        fast.advance(t)
        slow.advance(t)
    rise = (slow.heat.T - 293.15).max()
    assert rise > 1e-3  # the bed heats by more than a rounding: the bound below means something
    # the heat steps are the same arithmetic (kernel = step path to the bit, test above); the
    # sources differ by the form's rounding, <= 1e-12 of their scale (first test), and T - 293.15
    # is linear and monotone in the sources: 1e-10 of the rise leaves 100x for how far the
    # spheres' sources spread below their scale (measured: equal to the bit)
    assert np.abs(fast.heat.T - slow.heat.T).max() <= 1e-10 * rise
    # mean and max move by at most the largest difference of T, plus the mean's pairwise sum of
    # 500 values (~9 roundings of eps/2 |T| each way)
    stats_tol = 1e-10 * rise + 16 * np.finfo(float).eps * slow.heat.T.max()
    # bound: stats_tol
    assert fast.temperature_stats() == pytest.approx(slow.temperature_stats(), rel=0,
                                                     abs=stats_tol)
    assert fast.temperature_stats() == (float(fast.heat.T.mean()), float(fast.heat.T.max()))
    # the per-contact state follows when read: the probes of the slow path
    pf, ps = fast.probe_values(), slow.probe_values()
    for key in ("lid.current", "joule_power", "electric_resistance"):
        # as the currents in the loop: both are the direct solves' sums, ~20 eps apart
        assert pf[key] == pytest.approx(ps[key], rel=1e-12), key
    assert fast.solves == slow.solves == 2  # the two basis solves, none since
    # the energy ledger: the electric energy fed in, the Joule heat, the stored heat and the heat
    # into the floor bath as on the slow path, and balanced (beta = 1: electric = stored + baths)
    ef, es = fast.energy_balance(), slow.energy_balance()
    # stored = C (T - T0) after ~5000 heat sub-steps, each rounding T by eps/2 |T|: <= 2.5e3 eps
    # C T = 1.5e-10 J, 3.7e-11 of the 3.9 J fed in (C T = 263 J); 1e-9 is 27x that
    for key in ("electric", "joule_heat", "stored", "baths"):
        assert ef[key] == pytest.approx(es[key], rel=1e-9), key  # bound: the comment above
    # the same rounding of stored against the ledger's sum of V I dt (measured 4e-14)
    assert ef["electric"] == pytest.approx(ef["stored"] + ef["baths"], rel=1e-9)


def test_set_port_electrodes_refuses_what_set_electrodes_refuses(heat_scene):
    sim = _sim(heat_scene)
    with pytest.raises(Exception, match="not finite"):
        sim.set_port_electrodes([0.0, math.nan])
    with pytest.raises(Exception, match="electrode values"):
        sim.set_port_electrodes([0.0, 0.01, 0.02])


def test_advance_idle_moves_only_the_clock_and_only_where_nothing_can_happen(heat_scene,
                                                                           plain_bed_toml):
    plain = plain_bed_toml
    a, b = _sim(plain), _sim(plain)
    for t in (1e-3, 1e-3 + 1e-16, 0.5e-3, 7.25):  # a step, a step within the tolerance, back
        assert a.advance_idle(t)
        assert b.advance(t)
        assert a.time == b.time
    pa, pb = a.probe_values(), b.probe_values()
    assert all(pa[k] == pb[k] or (math.isnan(pa[k]) and math.isnan(pb[k])) for k in pb)
    # heat transfer: the heat must step (advance), nothing done here
    h = _sim(heat_scene)
    assert not h.advance_idle(1e-3) and h.time == 0.0
    # a timed change ahead: advance must apply it
    scene = load_scene(plain)
    scene.modifications.append({"time": 5e-3, "mesh": "lid", "voltage": 0.02})
    m = Simulation(scene, want_ports=True)
    m.initialize()
    assert not m.advance_idle(1e-3) and m.time == 0.0
    m.advance(6e-3)
    assert m.values[1] == 0.02
    assert m.advance_idle(7e-3) and m.time == 7e-3  # nothing pending any more


@pytest.mark.parametrize("kinds", [[True], [True, True], [True, False], [False, True, True],
                                   [True, False, True, False, True, False, True, True, False]])
def test_unrolled_port_values_are_the_loop_to_the_bit(kinds):
    from granucond_fmu.electrics.ports import unrolled_port_values, outputs_loop

    rng = np.random.default_rng(len(kinds))
    k = len(kinds)
    rows = rng.normal(size=(k, k)).tolist()
    u = rng.normal(size=k).tolist()
    fast = unrolled_port_values(rows, kinds)
    if k > 8:
        assert fast is None  # the loop serves
        return
    y, v, i, power = outputs_loop(rows, kinds, u)
    assert power == sum(a * b for a, b in zip(v, i)) and len(y) == k
    assert fast(*u) == (y, v, i, power)


# --- the FMU: fast paths against the same FMU with them off ----------------------------------

def _slave_object(name):
    mod = sys.modules["granucond_bed_slave"]
    return next(o for o in gc.get_objects()
                if isinstance(o, mod.GranuCondBedFMU) and o.instance_name == name)


@pytest.mark.parametrize("heat", [True, False])
def test_fmu_fast_paths_give_the_reference_outputs(fmu_path, heat_scene, plain_bed_toml, heat):
    scene = heat_scene if heat else plain_bed_toml
    fast = testing.Slave(fmu_path, f"fast{heat}")
    ref = testing.Slave(fmu_path, f"ref{heat}")
    try:
        for s in (fast, ref):
            s.init(scene_file=str(scene))
        obj = _slave_object(f"ref{heat}")
        obj.fast_paths = False
        if heat:
            obj.sim.heat.kernel = False
        names = ["lid.current", "joule_power", "electric_resistance", "temperature_mean",
                 "temperature_max", "Y_lid_lid"]
        for k in range(120):
            v = [0.01, 0.02, 0.015][k % 3]
            for s in (fast, ref):
                if k % 4:  # some steps keep the last input
                    s.set(**{"lid.voltage": v})
                s.step(1e-3)
            a, b = fast.reals(names), ref.reals(names)
            for key in names:
                if math.isnan(b[key]):
                    assert math.isnan(a[key]), key
                else:
                    # the slow-path bounds above: currents and power ~20 eps apart, temperatures
                    # within 1e-10 of the rise (so of T); abs only for outputs that are 0
                    assert a[key] == pytest.approx(b[key], rel=1e-10, abs=1e-300), (k, key)
        if heat:
            assert fast["temperature_max"] > 293.15 + 1e-4
        assert fast["solves"] == ref["solves"] == 2
        assert not fast.errors() and not ref.errors()
    finally:
        fast.close()
        ref.close()


def test_fmu_fast_paths_still_refuse_hostile_calls(fmu_path, plain_bed_toml):
    from fmpy.fmi1 import FMICallException

    scene = plain_bed_toml
    s = testing.Slave(fmu_path, "hostile")
    try:
        s.init(scene_file=str(scene))
        s.step(1e-3)
        good = s["lid.current"]
        for bad in (math.nan, math.inf):
            with pytest.raises(FMICallException, match="status 3"):
                s.fmu.setReal([s.vr("lid.voltage")], [bad])
            assert s["lid.current"] == good  # ignored
        with pytest.raises(FMICallException, match="status 3"):
            s.fmu.setReal([s.vr("lid.current")], [1.0])  # an output
        pair = [s.vr("floor.voltage"), s.vr("lid.voltage")]
        with pytest.raises(FMICallException, match="status 3"):
            s.fmu.setReal(pair, [0.0, math.nan])  # two at once, one of them bad
        # lid refused, the same u: H u against the full state's Tellegen sum (pairwise over
        # the contacts, ~20 eps worst case; 1e-13 = 450 eps); a value taken from the NaN is NaN
        assert s["lid.current"] == pytest.approx(good, rel=1e-13)
        s.fmu.setReal(pair, [0.0, 0.02])  # two good ones: the fast path of several values
        # H u is linear and 0.02 = 2 * 0.01 exactly; good came from the full state, ~20 eps
        # from H u (the Tellegen sums over the contacts): 1e-12 = 4500 eps
        assert s["lid.current"] == pytest.approx(2 * good, rel=1e-12)
        s.fmu.setReal(pair, [0.0, 0.01])
        for t, h in ((s.time, math.nan), (s.time, 0.0), (s.time, -1e-3), (s.time + 1e-3, 1e-3),
                     (math.nan, 1e-3), (s.time, math.inf)):
            with pytest.raises(FMICallException, match="status 3"):
                s.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        s.step(1e-3)  # a refused step changed nothing: the next correct one proceeds
        # H u against the full state: the same ~20 eps as above
        assert s["lid.current"] == pytest.approx(good, rel=1e-13)
        assert len(s.errors()) == 10
    finally:
        s.close()


def test_fast_path_follows_a_temperature_dependent_resistivity(heat_scene):
    """rho(T) (network/resistivity.py) re-solves the heating bed on new network, system and port
    relation objects: the quadratic form of the old ones is not reused, and the fast path
    (set_port_electrodes, the heat kernel) follows the slow path. rho(T) ends each heat segment
    where the resistivity change reaches its tolerance, so whether a re-solve falls at the end of
    a segment or after the next is decided at rounding level: the two paths may differ by a
    re-solve, and agree to the coupling's tolerance, not to rounding."""
    tol = 1e-3  # the coupling's resistivity_tolerance, a setting; the bounds below are in it
    sims = []
    for _ in range(2):
        scene = load_scene(heat_scene)
        for m in scene.materials:
            m.temperatureCoefficientOfResistivity = 0.004
        scene.conductivity.resistivity_tolerance = tol
        sim = Simulation(scene, want_ports=True)
        sim.initialize()
        sims.append(sim)
    fast, slow = sims
    slow.heat.kernel = False
    n = len(fast.heat.T)
    forms = set()
    t = 0.0
    for k in range(12):
        u = [0.0, 0.05 if k % 2 else 0.04]
        fast.set_port_electrodes(u)
        # the sources are those of the network now, whichever re-solve made it
        slow_q = _superposed_heat(fast.ports, u, n)
        # u_floor = 0: bound of the first test (joule_form's docstring), scale slow_q.max()
        assert np.abs(fast.heat.source - slow_q).max() <= 1e-12 * slow_q.max()
        forms.add(id(fast.ports.joule_form(n)))
        slow.set_electrodes(u)
        t += 5e-3
        fast.advance(t)
        slow.advance(t)
    assert min(fast.solves, slow.solves) > 20  # re-solved on the way (2 basis solves each)
    assert abs(fast.solves - slow.solves) <= 4
    assert len(forms) >= 3  # a new form for each port relation met at a step start
    rise = (slow.heat.T - 293.15).max()
    assert rise > 0.1
    assert np.abs(fast.heat.T - slow.heat.T).max() <= tol * rise
    pf, ps = fast.probe_values(), slow.probe_values()
    assert pf["lid.current"] == pytest.approx(ps["lid.current"], rel=tol)
