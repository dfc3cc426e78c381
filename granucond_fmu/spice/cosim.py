"""Co-simulation of an ngspice circuit with the bed (GranuCond.fmu, or anything with its port
relation) as a k-terminal element, through ngspice's shared library (spice/transient.py).

    res = cosimulate(circuit, bed, {"floor": "0", "lid": "bt"}, h=1e-6, t_end=2e-3,
                     scheme="implicit", vectors=["bt", "vsense#branch"])

`circuit` is the user's netlist without the bed and without `.tran`/`.end`; the bed's pins
(electrode mesh ids) are tied to circuit nodes by `nodes` ("0" for ground). The bed protocol:
`bed.pins` (the electrode ids), `bed.answer(volts) -> (currents [A] into the bed per pin, Y [S]
k x k, joule power [W])` for the electrode potentials [V] (direct feedthrough: the FMU's outputs
right after its inputs are set), and `bed.step(t, h)` (the FMU's doStep with those inputs held).

Synchronisation (communication step h, t_k = k h): a breakpoint at every t_k makes ngspice land on
it; at the accepted point t_k (SendData) the master reads the pin potentials V_k, sets them as the
FMU's inputs, reads the FMU's currents I_k and port conductances Y_k, steps the FMU from t_k to
t_k + h, and changes what the EXTERNAL sources return for every time after t_k. ngspice never
steps over a breakpoint, so every request in (t_k, t_k+1] -- rejected trial points included --
gets the values of window k: the run is deterministic and each window sees one set of values.

Two couplings, the bed's element lines written by `bed_lines`:

* explicit: one current source per pin `I n_a 0 external` (the current into the bed at pin a)
  holding I_k over the window: a zero-order hold of the bed's answer, O(h). The pin node needs a
  capacitance C in the circuit (a current source in series with an inductor is ill-posed) and the
  explicit loop is stable only for h < 2 C / Y (C R of the terminal).
* implicit (Norton): the bed is I = Y_k V(t) + I0_k with I0_k = I_k - Y_k V_k, a behavioural
  source whose conductance ngspice differentiates (`B n_a 0 I = V(y_a_b) * V(n_b) + ...`, the
  Y entries given by external voltage sources) plus an external current source I0_k. For a
  static linear bed I0 = 0 and Y is constant: the circuit sees the bed exactly, at any h. For a
  changing bed only the change of Y within a window is lagged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granucond_fmu.errors import SetupError
from granucond_fmu.spice.transient import TransientResult, run_transient

SCHEMES = ("explicit", "implicit")


def _tag(pin: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in pin).lower()


def bed_lines(pins, nodes: dict, scheme: str) -> str:
    """The netlist lines of the bed for the coupling `scheme` (module docstring); pins tied to
    ground ("0") get no element."""
    if scheme not in SCHEMES:
        raise SetupError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    live = [p for p in pins if nodes[p] != "0"]
    out = []
    for a in live:
        na = nodes[a]
        if scheme == "explicit":
            out.append(f"ibed_{_tag(a)} {na} 0 external")
            continue
        terms = " + ".join(f"v(ybed_{_tag(a)}_{_tag(b)})*v({nodes[b]})" for b in live)
        out.append(f"bbed_{_tag(a)} {na} 0 i = {terms}")
        out.append(f"ibed_{_tag(a)} {na} 0 external")
        out += [f"vybed_{_tag(a)}_{_tag(b)} ybed_{_tag(a)}_{_tag(b)} 0 external" for b in live]
    return "\n".join(out) + "\n"


@dataclass
class CosimResult:
    """t [s]: communication points; V [V] (n, k) pin potentials, I [A] (n, k) the bed's currents
    into each pin, P [W] its Joule power, all as the FMU saw them at t_k; circuit: every accepted
    ngspice point (TransientResult) with the requested vectors."""

    t: np.ndarray
    V: np.ndarray
    I: np.ndarray
    P: np.ndarray
    circuit: TransientResult
    late_requests: int  # source requests past the window's end (0: the synchronisation held)
    E_circuit: np.ndarray  # [J] at t_k: integral of sum_a V_a I_a delivered by the circuit
    E_bed: np.ndarray  # [J] at t_k: sum of P_j h, the Joule heat of the FMU's held inputs


def cosimulate(circuit: str, bed, nodes: dict, *, h: float, t_end: float, scheme: str,
               vectors=(), tran_step: float | None = None, max_step: float | None = None,
               options: str = "", uic: bool = False) -> CosimResult:
    """Co-simulate `circuit` (netlist text without the bed, `.tran` and `.end`) with `bed` from
    0 to t_end [s], communication step h [s] (t_end/h rounded to an integer number of steps);
    tran_step / max_step [s]: ngspice's TSTEP and TMAX (default h and min(h, t_end/50));
    options: extra `.options` text (e.g. "reltol=1e-6"); uic: start from the circuit's initial
    conditions (`.tran ... uic`: capacitors' ic=, everything else 0) instead of an operating
    point (the pins start at 0 V). Returns a CosimResult."""
    if scheme not in SCHEMES:
        raise SetupError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
    if not (h > 0 and t_end > 0):
        raise SetupError(f"h and t_end must be > 0, got h={h!r}, t_end={t_end!r}")
    pins = list(bed.pins)
    missing = [p for p in pins if p not in nodes]
    if missing:
        raise SetupError(f"nodes has no circuit node for the bed's pins {missing} (pins: {pins})")
    n = round(t_end / h)
    t_end = float(n * h)
    h = float(h)
    grid = np.arange(n + 1) * h
    live = [k for k, p in enumerate(pins) if nodes[p] != "0"]
    names = [nodes[pins[k]].lower() for k in live]
    tags = [_tag(pins[k]) for k in live]

    held = {}
    windows = []  # per window k: (I0 [live], Y [live x live]): the bed is I = Y V + I0 in it

    def hold(V, I, Y):
        Yl = Y[np.ix_(live, live)]
        if scheme == "explicit":
            I0l, Yl = I[live].copy(), np.zeros_like(Yl)
        else:
            I0l = np.array([I[ka] - Y[ka] @ V for ka in live])  # per row: the held values' bits
            for a, row in zip(tags, Yl):
                for b, y in zip(tags, row):
                    held[f"vybed_{a}_{b}"] = y
        windows.append((I0l, Yl))
        for a, i0 in zip(tags, I0l):
            held[f"ibed_{a}"] = i0

    V0 = np.zeros(len(pins))
    I0, Y0, _ = bed.answer(V0)
    hold(V0, np.asarray(I0, float), np.asarray(Y0, float))
    windows.clear()  # the values before t_0 (ngspice's operating point) are not a window
    rec_t, rec_V, rec_I, rec_P = [], [], [], []
    state = {"k": 0, "late": 0}
    eps = 1e-9 * h

    def source(name):
        def value(t):
            if t > grid[min(state["k"], n)] + eps:
                state["late"] += 1
            return held[name]
        return value

    def on_accept(t, vals):
        k = state["k"]
        if k > n or abs(t - grid[k]) > eps:
            return
        V = np.zeros(len(pins))
        for kk, nm in zip(live, names):
            V[kk] = vals[nm]
        I, Y, P = bed.answer(V)
        I, Y = np.asarray(I, float), np.asarray(Y, float)
        rec_t.append(grid[k])
        rec_V.append(V)
        rec_I.append(I)
        rec_P.append(P)
        if k < n:
            bed.step(grid[k], h)
            hold(V, I, Y)
        state["k"] = k + 1

    if uic:
        # ngspice reports no point at t = 0 without an operating point: the bed's pins start at
        # 0 V (no ic= on them), so the first communication point is taken here
        on_accept(0.0, {nm: 0.0 for nm in names})
    srcs = {nm: source(nm) for nm in held}
    vec = list(dict.fromkeys(names + [v.lower() for v in vectors]))
    tstep = tran_step or h
    tmax = max_step or min(h, t_end / 50)
    text = (circuit.rstrip("\n") + "\n* the bed (granucond_fmu.spice.cosim, " + scheme + ")\n"
            + bed_lines(pins, nodes, scheme)
            + (f".options {options}\n" if options else "")
            + f".tran {float(tstep)!r} {t_end!r} 0 {float(tmax)!r}{' uic' if uic else ''}\n.end\n")
    res = run_transient(text, sources=srcs, vectors=vec, on_accept=on_accept,
                        breakpoints=grid[1:])
    if len(rec_t) != n + 1:
        raise SetupError(f"ngspice accepted {len(rec_t)} of the {n + 1} communication points "
                         "(a breakpoint was missed)")
    E_circuit = _delivered_energy(res, names, grid, windows)
    P = np.array(rec_P, float)
    E_bed = np.concatenate([[0.0], np.cumsum(P[:-1] * h)])
    return CosimResult(np.array(rec_t), np.array(rec_V), np.array(rec_I), P, res,
                       state["late"], E_circuit, E_bed)


def _delivered_energy(res: TransientResult, names, grid, windows) -> np.ndarray:
    """integral of sum_a V_a(t) I_a(t) dt [J] at each t_k, trapezoidal over ngspice's accepted
    points, the bed's current in window k being I0_k + Y_k V(t) (its right-hand value at t_k:
    an explicit source jumps there)."""
    t = res.time
    V = np.stack([res[nm] for nm in names], axis=1)
    w = np.clip(np.searchsorted(grid, t[1:], side="left") - 1, 0, len(windows) - 1)
    I0 = np.array([win[0] for win in windows])[w]
    Y = np.array([win[1] for win in windows])[w]
    p_end = np.einsum("ia,ia->i", V[1:], I0 + np.einsum("iab,ib->ia", Y, V[1:]))
    p_start = np.einsum("ia,ia->i", V[:-1], I0 + np.einsum("iab,ib->ia", Y, V[:-1]))
    dE = 0.5 * (p_start + p_end) * np.diff(t)
    E = np.concatenate([[0.0], np.cumsum(dE)])
    return np.interp(grid, t, E)
