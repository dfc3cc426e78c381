"""ngspice transients with EXTERNAL sources (spice/transient.py) and the co-simulation of
GranuCond.fmu inside an ngspice circuit (spice/cosim.py, validation/ngspice_cosim.py), against
ngspice's monolithic transient and the analytic RC answer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granucond_fmu.spice import ngspice

if not ngspice.shared_available():
    pytest.skip(f"the ngspice shared library is missing; {ngspice.INSTALL_HINT}",
                allow_module_level=True)

from granucond_fmu.spice.transient import run_transient
from validation import ngspice_cosim as nc

RC = ("rc\nix 0 a external\nr1 a 0 2\nc1 a 0 1u\n.options reltol=1e-7\n"
      ".tran 1e-8 1e-5 0 1e-8\n.end\n")


def test_external_source_reaches_the_circuit_and_breakpoints_land_exactly():
    """A 3 A external current source switched on at 2 us into 2 Ohm || 1 uF: V = 6 (1 -
    exp(-(t - 2 us)/2 us)) V at the breakpoints, which are accepted time points bit for bit;
    every source request after a breakpoint comes after its accepted point."""
    bps = np.arange(1, 11) * 1e-6
    seen, order = [], []

    def on_accept(t, v):
        seen.append(t)

    def src(t):
        order.append((t, len(seen)))
        return 3.0 if t > 2e-6 else 0.0  # the source: 3 A from 2 us on

    r = run_transient(RC, sources={"ix": src}, vectors=["a"], on_accept=on_accept,
                      breakpoints=bps)
    assert set(bps) <= set(r.time.tolist())
    k = np.searchsorted(r.time, bps)
    tt = bps - 2e-6
    want = np.where(tt > 0, 6.0 * (1 - np.exp(-np.maximum(tt, 0) / 2e-6)), 0.0)
    # ngspice's integration at TMAX = tau/200 and reltol 1e-7: the trapezoid's (h/tau)^2/12 =
    # 2e-6 per tau, restarted at first order after each breakpoint (on a cut step); measured 7e-7
    # of 6 V, 1e-5 is 14x. A source value a step late is (h/tau) = 5e-3
    assert np.max(np.abs(r["a"][k] - want)) < 1e-5 * 6.0
    # a request for a time past breakpoint b_j only after b_j was accepted
    acc = np.array(seen)
    for t, n_acc in order:
        passed = bps[bps < t - 1e-15]
        if len(passed):
            assert n_acc and acc[n_acc - 1] >= passed[-1] - 1e-18
    # the hook is removed: an operating point runs as before
    assert ngspice.run_shared("t\nv1 a 0 1\nr1 a 0 2\n.op\n.end\n").currents["v1"] == -0.5


def test_exception_in_a_source_is_raised_after_the_run():
    def bad(t):
        raise ValueError(f"no value at {t:g}")

    with pytest.raises(ValueError, match="no value"):
        run_transient(RC, sources={"ix": bad}, vectors=["a"])


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("ngcosim")
    return nc.static_bed_fmu(d), nc.static_bed_fmu(d, heat=True)


def test_static_bed_cosim_against_the_monolithic_transient(fmus):
    """The capacitor-bank pulse into the 500-sphere bed (~19 mOhm): explicit coupling is first
    order (the error falls 10x for a 10x smaller step: fitted order 0.85..1.15, current within
    1.5 % of its peak at tau/100); the implicit (Norton, Y) coupling is the monolithic circuit to
    ngspice's tolerance (1e-5 at most) at tau/10 and tau/100, and to 1e-10 the monolithic run with
    the same breakpoints; no source request past a window."""
    (fmu, scene), _ = fmus
    bed = nc.FMUBed(fmu, scene)
    try:
        out = nc.static_study(bed, ms=(1, 10), log=lambda *a: None)
    finally:
        bed.close()
    # rho 1.6e-5 Ohm m: the study's bed (a check of the scene, not of a computation: 5 %)
    assert abs(out["R_bed"] - 0.0193) < 0.001
    # the trapezoid at TMAX = tau/3000 over ~10 tau: (1/3000)^2/12 x 10 = 9e-8 (measured 3.2e-8);
    # 1e-6 keeps the reference 10x below the implicit checks' 1e-5
    assert max(out["ref_error"]) < 1e-6
    rows = {(r["scheme"], r["m"]): r for r in out["rows"]}
    assert all(r["late"] == 0 for r in out["rows"])
    assert 0.85 < out["orders"]["explicit"][0] < 1.15
    # first order, C h / tau with C ~ 1 (the input held over a window of a pulse whose rate is
    # ~ I_max / tau): measured C = 0.89, 0.089 at tau/10 (> 0.02: the coupling error is really
    # there) and 8.3e-3 at tau/100 (< 1.5e-2: C up to 1.5)
    assert rows[("explicit", 1)]["dI"] > 0.02
    assert rows[("explicit", 10)]["dI"] < 1.5e-2
    for m in (1, 10):
        r = rows[("implicit", m)]
        # the Norton coupling of a linear bed is the monolithic circuit: what remains is ngspice's,
        # its reference (< 1e-6) and the restart at first order at every breakpoint (measured
        # 7.8e-8 at tau/100, 4e-13 at tau/10); 1e-5 is 100x ngspice's reltol
        assert max(r["dI"], r["dV"], r["dE"]) < 1e-5, r
        # against ngspice's monolithic run with the same breakpoints: the same circuit
        assert r["dI_same"] < 1e-10, r


def test_energy_delivered_is_the_joule_heat_in_the_particles(fmus):
    """Heat transfer without a bath: the FMU's temperature rise times sum(m c) equals its
    sum of joule_power x h to 1e-12, and the energy the circuit delivered at the terminals
    (integral of V I) equals it to the coupling's error: below 1e-4 at tau/10 and 10x smaller
    at tau/100 (first order), about 10 J raising the bed by ~11 K."""
    _, (fmu, scene) = fmus
    tau = nc.pulse_tau()
    rows = nc.energy_balance(fmu, scene, hs=[tau / 10, tau / 100], log=lambda *a: None)
    for r in rows:
        # the same P h summed by the FMU's outputs and by its heat steps over <= 950 windows: n EPS
        # = 2e-13 at worst (measured 3e-15)
        assert r["d_bed"] < 1e-12
        assert 9.0 < r["E_heat"] < 11.0  # the docstring's ~10 J
    # first order in h (measured 2.6e-5 at tau/10, 2.5e-6 at tau/100: the ratio 10 of the steps)
    assert rows[0]["d_circuit"] < 1e-4
    assert rows[1]["d_circuit"] < rows[0]["d_circuit"] / 5
    # the same pulse: the two h differ by the coupling's first-order error (2.6e-5 at tau/10;
    # measured 1.8e-5)
    assert math.isclose(rows[0]["E_heat"], rows[1]["E_heat"], rel_tol=1e-4)


def test_example_writes_both_circuits(tmp_path):
    """examples/ngspice_cosim/run_ngspice_cosim.py, shortened to 1 ms at tau/10: both PNGs are
    written, the pulse delivers energy that GranuCond turns into Joule heat (to the coupling's
    O(h) error mid-pulse: 3e-3 at tau/10, below 1e-2; P_k h of the held input against the
    integral of V(t) I(t)) and the buck converter's bed current settles near Vout/R (positive,
    below 12 V / R)."""
    import importlib.util
    from pathlib import Path

    path = (Path(__file__).resolve().parents[2] / "examples" / "ngspice_cosim"
            / "run_ngspice_cosim.py")
    spec = importlib.util.spec_from_file_location("run_ngspice_cosim", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    res = mod.main(["--out", str(tmp_path), "--t-end", "1e-3", "--steps-per-tau", "10"])
    assert (tmp_path / "pulse.png").is_file() and (tmp_path / "buck.png").is_file()
    r, T = res["pulse"]
    assert r.E_circuit[-1] > 1.0
    assert abs(r.E_circuit[-1] - r.E_bed[-1]) < 1e-2 * r.E_bed[-1]  # the docstring's 3e-3, 3x
    assert T[-1] > T[0] + 0.5
    b, _ = res["buck"]
    I_end = b.circuit["vsense#branch"][-1]
    assert 10.0 < I_end < 12.0 / 0.0194


@pytest.mark.slow
def test_full_static_study_orders(fmus):
    """The report's sweep tau/10 ... tau/1000: explicit current and energy first order (0.9..1.1
    fitted over five steps), implicit at rounding level against the monolithic run with the same
    breakpoints at every step."""
    (fmu, scene), _ = fmus
    bed = nc.FMUBed(fmu, scene, name="bedfull")
    try:
        out = nc.static_study(bed, log=lambda *a: None)
    finally:
        bed.close()
    oI, oE = out["orders"]["explicit"]
    assert 0.9 < oI < 1.1 and 0.9 < oE < 1.1
    for r in out["rows"]:
        if r["scheme"] == "implicit":
            # dI_same: rounding of the same circuit (measured 5e-13); dI: the breakpoint restarts,
            # linear in their number, 7.8e-8 at tau/100 (above): ~8e-7 at tau/1000
            assert r["dI_same"] < 1e-10 and r["dI"] < 2e-6, r


@pytest.mark.slow
def test_compacting_bed_energy_balance(tmp_path):
    """The compacting die (DEM, side walls, lid at 5 cm/s): R falls monotonically by over half
    during the pulse; the heat in the particles (sum(m c) dT_mean + the owed heat of the partial
    DEM step, from the FMU's serialized ledger) is the integral of its Joule sources to 1e-13 at
    every h (it was 1.4-1.6e-3 short below the DEM step, before the owed heat); the sum of its own
    joule_power x h meets it but for the grid re-solves that fall inside a window (they heat from
    their grid time, which the host, holding the window's outputs, does not see); the circuit's
    energy meets it within the coupling's error."""
    fmu, scene = nc.dynamic_bed_fmu(tmp_path)
    tau = nc.pulse_tau()
    rows = nc.energy_balance(fmu, scene, hs=[tau / 10, tau / 100, tau / 300], t_end=1.2e-3,
                             log=lambda *a: None)
    R = rows[-1]["R"][np.isfinite(rows[-1]["R"])]
    # (between re-solves R moves by rounding only: the superposition of new inputs)
    assert np.all(np.diff(R) <= 1e-12 * R[0]) and R[-1] < 0.5 * R[0]
    assert rows[0]["h"] > rows[0]["dem_dt"] > rows[1]["h"]
    for r in rows:
        # the heat against the integral of its Joule sources on one clock: the same terms, sums
        # over ~1e3 heat steps with random-sign rounding, sqrt(n) EPS = 7e-15 (the docstring's)
        assert r["d_ledger"] < 1e-13
        assert r["E_owed"] > 0.0  # the runs end inside a DEM step: the owed term is exercised
    # sum P h against the heat: a set of new inputs heats from the window's start, as the host
    # holds it; only a grid re-solve (every CHUNK DEM steps) inside a window heats from its grid
    # time, a power change of at most P_max (powers >= 0; 2 P_max for the inputs' move within
    # the window) for at most h: d_bed <= n_grid 2 P_max h / E_heat
    from granucond_fmu.simulation import CHUNK

    for r in rows:
        n_grid = int(1.2e-3 / (CHUNK * r["dem_dt"]))
        assert 0 < r["d_bed"] <= n_grid * 2 * r["P_max"] * r["h"] / r["E_heat"], r["d_bed"]
    # the coupling's first-order error with R falling by half during the pulse (docstring)
    assert rows[0]["d_circuit"] < 3e-2 and rows[2]["d_circuit"] < 1e-3


@pytest.mark.parametrize("kw, says", [(dict(scheme="implict"), "scheme must be one of"),
                                      (dict(nodes={"lid": "bt"}), "floor"),
                                      (dict(h=0.0), "h and t_end must be > 0")])
def test_bad_arguments_are_refused_before_the_bed_is_asked(kw, says):
    from granucond_fmu.errors import SetupError
    from granucond_fmu.spice.cosim import cosimulate

    class Bed:
        pins = ["floor", "lid"]

        def answer(self, V):
            raise AssertionError("the bed was asked")

    args = dict(nodes={"floor": "0", "lid": "bt"}, h=1e-6, t_end=1e-5, scheme="implicit")
    args.update(kw)
    with pytest.raises(SetupError, match=says):
        cosimulate("c\nr1 bt 0 1\n", Bed(), args.pop("nodes"), **args)


class _ResistorBed:
    """A three-electrode resistive bed (conductances between the pins [S]) with the FMU's
    protocol: I = Y V, Y the Laplacian."""

    pins = ["a", "b", "c"]

    def __init__(self, g_ab, g_ac, g_bc):
        self.g = dict(ab=g_ab, ac=g_ac, bc=g_bc)
        g = self.g
        self.Y = np.array([[g["ab"] + g["ac"], -g["ab"], -g["ac"]],
                           [-g["ab"], g["ab"] + g["bc"], -g["bc"]],
                           [-g["ac"], -g["bc"], g["ac"] + g["bc"]]])

    def answer(self, V):
        I = self.Y @ V
        return I, self.Y, float(V @ I)

    def step(self, t, h):
        pass


@pytest.mark.parametrize("scheme, tol", [("implicit", 1e-10), ("explicit", 0.1)])
def test_three_pin_bed_against_its_resistors(scheme, tol):
    """Pins a and b driven through RC sections, c on ground: the co-simulated pin potentials
    against the monolithic run of the same three resistors with the same breakpoints -- the
    implicit (matrix Norton) form to 1e-10, the explicit one within its O(h) 10 %."""
    from granucond_fmu.spice.cosim import cosimulate

    bed = _ResistorBed(2.0, 1.0, 0.5)
    circuit = ("three pins\nv1 s1 0 pulse(0 1 0 1u 1u 1 2)\nr1 s1 na 1\nca na 0 1u\n"
               "v2 s2 0 pulse(0 -2 2u 1u 1u 1 2)\nr2 s2 nb 2\ncb nb 0 2u\n")
    h, t_end = 2e-7, 1e-5
    r = cosimulate(circuit, bed, {"a": "na", "b": "nb", "c": "0"}, h=h, t_end=t_end,
                   scheme=scheme, options="reltol=1e-8", max_step=h)
    mono = circuit + "".join(f"rg{k} {x} {y} {1 / bed.g[k]!r}\n" for k, x, y in
                             (("ab", "na", "nb"), ("ac", "na", "0"), ("bc", "nb", "0")))
    mono += f".options reltol=1e-8\n.tran {h!r} {t_end!r} 0 {h!r}\n.end\n"
    grid = np.arange(1, 51) * h
    ref = run_transient(mono, sources={}, vectors=["na", "nb"], breakpoints=grid)
    for node in ("na", "nb"):
        a = r.circuit[node][np.searchsorted(r.circuit.time, grid)]
        b = ref[node][np.searchsorted(ref.time, grid)]
        err = np.max(np.abs(a - b)) / np.max(np.abs(b))
        # measured: implicit 1.3e-14 / 3.0e-14, explicit 4.3e-2 / 2.9e-2
        assert err < tol, (node, err)
        if scheme == "explicit":
            assert err > 1e-3  # the zero-order hold's error is there (h Y/C = 0.6 at pin a)
    assert r.late_requests == 0
