"""The bed inside a power-electronics circuit: GranuCond.fmu co-simulated with ngspice
(granucond_fmu/spice/cosim.py) against ngspice's monolithic transient of the same circuit.

    python -m validation.ngspice_cosim [-o DIR]      # the study, its table and plots (~1 min)

Circuits (SI units; the bed between node `bt` and ground, its current measured by `vsense`):

* PULSE, the pulse of a resistance-sintering press: a 10 mF bank at 50 V, a switch closing at
  0.1 ms (ngspice `sw`, Ron 0.1 mOhm), a 10 uH inductor with 5 mOhm ESR, a 2.2 mF capacitor at the
  press terminals (it carries the explicit coupling: see cosim.py) and the bed (~19 mOhm: the
  500-sphere bed of fmu_src/testing.static_scene_toml with the FMU parameter
  main_material.specificElectricalResistance = 1.6e-5 Ohm m, a graphite-like powder).
  tau = sqrt(L C) = 316 us; damping ratio ~0.4: an under-damped pulse of ~1 ms.
* BUCK, a buck converter feeding the bed: 12 V, an ideal switch driven by a 20 kHz PULSE at duty
  0.15, a freewheeling diode, L = 10 uH (2 mOhm), C = 2.2 mF at the bed.

The static study: for h = tau/10 ... tau/1000 (each an integer fraction of tau/10, so that every
run lands on the comparison grid t = j tau/10), explicit and implicit coupling, the maximum error
of the bed current and voltage on that grid over the run, divided by their maximum, and the error
of the energy delivered at the end, against the monolithic ngspice run of the circuit with the bed
as a resistor (the reduced subcircuit: exact for a two-electrode DC network). The same ngspice
settings everywhere (reltol 1e-7, TMAX = tau/3000); the reference's own error is measured by
halving TMAX. The order: the least-squares slope of log(error) against log(h).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from granucond_fmu.spice.cosim import cosimulate
from granucond_fmu.spice.transient import run_transient

ROOT = Path(__file__).resolve().parents[1]
RHO_BED = 1.6e-5  # Ohm m: the particles' resistivity (FMU parameter), bed ~19 mOhm
OPTIONS = "reltol=1e-7 abstol=1e-9 vntol=1e-9 chgtol=1e-16"

PULSE = dict(C=10e-3, V0=50.0, L=10e-6, ESR=5e-3, Cs=2.2e-3, t_on=0.1e-3, Ron=1e-4, t_end=3e-3)
BUCK = dict(Vin=12.0, f=20e3, duty=0.15, L=10e-6, RL=2e-3, C=2.2e-3, t_end=3e-3)


def pulse_tau(p=PULSE) -> float:
    """sqrt(L C) [s] of the pulse circuit."""
    return math.sqrt(p["L"] * p["C"])


def pulse_circuit(p=PULSE) -> str:
    """The capacitor-discharge circuit (module docstring) without the bed; the bank starts at
    V0 (`.tran ... uic`)."""
    return (f"resistance-sintering pulse: {p['C']!r} F bank at {p['V0']!r} V\n"
            f"c1 c 0 {p['C']!r} ic={p['V0']!r}\n"
            f"s1 c s ctl 0 swm\n.model swm sw(vt=0.5 vh=0 ron={p['Ron']!r} roff=1e4)\n"
            f"vctl ctl 0 pulse(0 1 {p['t_on']!r} 1n 1n 1 2)\n"
            f"l1 s l {p['L']!r}\nresr l p {p['ESR']!r}\ncs p 0 {p['Cs']!r}\n"
            "vsense p bt 0\n")


def buck_circuit(p=BUCK) -> str:
    """The buck converter (module docstring) without the bed."""
    T = 1.0 / p["f"]
    return (f"buck converter {p['Vin']!r} V, {p['f']!r} Hz, duty {p['duty']!r}\n"
            f"vin in 0 {p['Vin']!r}\n"
            f"vg g 0 pulse(0 1 0 10n 10n {p['duty'] * T - 10e-9!r} {T!r})\n"
            "s1 in sw g 0 swm\n.model swm sw(vt=0.5 vh=0 ron=1e-3 roff=1e5)\n"
            "d1 0 sw dm\n.model dm d(is=1e-6 n=1.2 rs=2e-3)\n"
            f"l1 sw l {p['L']!r}\nrl l p {p['RL']!r}\ncs p 0 {p['C']!r}\n"
            "vsense p bt 0\n")


# --------------------------------------------------------------------------------------------------
# the bed: GranuCond.fmu through fmpy
# --------------------------------------------------------------------------------------------------
def _testing():
    sys.path.insert(0, str(ROOT / "fmu_src"))
    try:
        import testing
    finally:
        sys.path.remove(str(ROOT / "fmu_src"))
    return testing


class FMUBed:
    """GranuCond.fmu as the co-simulation's bed (the protocol of granucond_fmu.spice.cosim):
    every electrode a voltage electrode; answer(V) sets `<pin>.voltage` and reads `<pin>.current`,
    `Y_<a>_<b>` and `joule_power`; step(t, h) is doStep."""

    def __init__(self, fmu_path, scene_file, *, rho=RHO_BED, name="bed"):
        self.slave = _testing().Slave(fmu_path, name)
        self.pins = [v.name[:-8] for v in self.slave.md.modelVariables
                     if v.name.endswith(".voltage") and v.causality == "input"]
        self.slave.init(scene_file=str(scene_file),
                        **{"main_material.specificElectricalResistance": rho})
        s = self.slave
        self._vin = [s.vr(f"{p}.voltage") for p in self.pins]
        self._vout = ([s.vr(f"{p}.current") for p in self.pins]
                      + [s.vr(f"Y_{a}_{b}") for a in self.pins for b in self.pins]
                      + [s.vr("joule_power")])

    def answer(self, V):
        k = len(self.pins)
        f = self.slave.fmu
        f.setReal(self._vin, [float(v) for v in V])
        out = np.array(f.getReal(self._vout))
        return out[:k], out[k:k + k * k].reshape(k, k), float(out[-1])

    def step(self, t, h):
        self.slave.step(h)
        if self.slave.errors():
            raise RuntimeError("GranuCond.fmu: " + " | ".join(self.slave.errors()))

    def __getitem__(self, name):
        return self.slave[name]

    def close(self):
        self.slave.close()


def static_bed_fmu(folder, *, heat=False):
    """(fmu path, scene path) of the small static copper bed (500 spheres, floor and lid);
    heat=True: heat transfer from 293.15 K with no bath, so all Joule heat stays in the bed."""
    t = _testing()
    scene = t.static_scene_toml(Path(folder) / f"static_bed{'_heat' if heat else ''}.toml",
                                heat=heat, floor_temperature=None)
    return t.build_once(folder, str(scene)), scene


# --------------------------------------------------------------------------------------------------
# runs
# --------------------------------------------------------------------------------------------------
def monolithic(circuit: str, bed_text: str, t_end: float, tmax: float, grid) -> dict:
    """ngspice's own transient of circuit + bed_text (the bed's element lines), landing on
    `grid` [s]: t, V(bt) [V], I into the bed [A] and the energy delivered (trapezoidal) [J]."""
    text = (circuit + bed_text + f".options {OPTIONS}\n"
            f".tran {float(tmax)!r} {float(t_end)!r} 0 {float(tmax)!r} uic\n.end\n")
    r = run_transient(text, sources={}, vectors=["bt", "vsense#branch"],
                      breakpoints=[g for g in grid if 0 < g < t_end])
    V, I = r["bt"], r["vsense#branch"]
    E = np.concatenate([[0.0], np.cumsum(0.5 * (V[1:] * I[1:] + V[:-1] * I[:-1]) * np.diff(r.time))])
    return dict(t=r.time, V=V, I=I, E=E, seconds=r.seconds)


def cosim(circuit: str, bed, scheme: str, h: float, t_end: float, tmax: float):
    """One co-simulation (granucond_fmu.spice.cosim) with the study's ngspice settings."""
    return cosimulate(circuit, bed, {"floor": "0", "lid": "bt"}, h=h, t_end=t_end,
                      scheme=scheme, vectors=["vsense#branch"], max_step=tmax, options=OPTIONS,
                      uic=True)


def on_grid(t, x, grid):
    """x at the times of grid (every run lands on them: exact matches, within 1e-9 of a step)."""
    idx = np.searchsorted(t, grid - 1e-12 * max(grid[-1], 1e-30))
    idx = np.clip(idx, 0, len(t) - 1)
    if np.max(np.abs(t[idx] - grid)) > 1e-9 * (grid[1] - grid[0]):
        raise AssertionError("a run did not land on the comparison grid")
    return x[idx]


def fitted_order(h, err) -> float:
    """Least-squares slope of log(err) against log(h)."""
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


def static_study(bed, circuit=None, *, tau=None, t_end=None, ms=(1, 3, 10, 30, 100),
                 tmax=None, log=print) -> dict:
    """The static-bed study of the module docstring on `bed` (an FMUBed of a static scene):
    h = tau / (10 m) for m in ms. Returns dict(rows [scheme, h, dI, dV, dE, seconds],
    ref (the monolithic waveforms), ref_error (dI, dV, dE of the reference against TMAX/2),
    runs {(scheme, m): CosimResult}, R_bed, orders {scheme: (order of dI, of dE)})."""
    circuit = circuit or pulse_circuit()
    tau = tau or pulse_tau()
    t_end = t_end or PULSE["t_end"]
    tmax = tmax or tau / 3000
    _, Y, _ = bed.answer(np.zeros(2))
    R = float(-1.0 / Y[0, 1])
    grid = np.arange(0.0, t_end * (1 + 1e-12), tau / 10)
    cmp = grid[1:]  # with uic ngspice reports no point at t = 0 (everything is 0 there)
    bed_text = f"rbed bt 0 {R!r}\n"  # the reduced subcircuit of a two-electrode bed
    ref = monolithic(circuit, bed_text, grid[-1], tmax, grid)
    half = monolithic(circuit, bed_text, grid[-1], tmax / 2, grid)

    def errors(t, I, V, E):
        Ir, Vr = on_grid(ref["t"], ref["I"], cmp), on_grid(ref["t"], ref["V"], cmp)
        dI = np.max(np.abs(on_grid(t, I, cmp) - Ir)) / np.max(np.abs(Ir))
        dV = np.max(np.abs(on_grid(t, V, cmp) - Vr)) / np.max(np.abs(Vr))
        dE = abs(E - ref["E"][-1]) / ref["E"][-1]
        return float(dI), float(dV), float(dE)

    ref_error = errors(half["t"], half["I"], half["V"], half["E"][-1])
    log(f"  monolithic reference: {len(ref['t'])} points, {ref['seconds']:.2f} s; against TMAX/2: "
        f"dI {ref_error[0]:.1e} dV {ref_error[1]:.1e} dE {ref_error[2]:.1e}")
    rows, runs = [], {}
    for scheme in ("explicit", "implicit"):
        for m in ms:
            h = tau / (10 * m)
            r = cosim(circuit, bed, scheme, h, grid[-1], min(tmax, h))
            c = r.circuit
            dI, dV, dE = errors(c.time, c["vsense#branch"], c["bt"], r.E_circuit[-1])
            rows.append(dict(scheme=scheme, m=m, h=h, dI=dI, dV=dV, dE=dE, s=c.seconds,
                             late=r.late_requests, E_bed=r.E_bed[-1], E=r.E_circuit[-1]))
            runs[(scheme, m)] = r
            log(f"  {scheme:<8} h = tau/{10 * m:<5} dI {dI:.2e} dV {dV:.2e} dE {dE:.2e}  "
                f"{c.seconds:.2f} s, {len(c.time)} points, late requests {r.late_requests}")
    orders = {}
    for scheme in ("explicit", "implicit"):
        rr = [r for r in rows if r["scheme"] == scheme]
        orders[scheme] = (fitted_order([r["h"] for r in rr], [r["dI"] for r in rr]),
                          fitted_order([r["h"] for r in rr], [r["dE"] for r in rr]))
    return dict(rows=rows, ref=ref, ref_error=ref_error, runs=runs, R_bed=R, orders=orders,
                grid=grid, tau=tau)
