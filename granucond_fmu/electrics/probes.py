"""The `calculate` probes of the seed, evaluated on an ElectricState.

    voltage               V_probe - V_ground [V] for each probe mesh
    electric_current      net current [A] from the mesh into the bed
    electric_resistance   (V_a - V_b) / I_a [Ohm], I_a the current from mesh a into the bed
"""

from __future__ import annotations

import math


def voltage(state, probe: str, ground: str) -> float:
    """Voltage [V] of mesh `probe` against mesh `ground`."""
    return state.mesh(probe)[0] - state.mesh(ground)[0]


def electric_current(state, mesh: str) -> float:
    """Net current [A] from `mesh` into the bed."""
    return state.mesh(mesh)[1]


def resistance(va: float, vb: float, ia: float) -> float:
    """(V_a - V_b)/I_a [Ohm] for mesh voltages va, vb [V] and the current ia [A] from mesh a into
    the bed; inf when no current flows across a voltage (no path), NaN when neither (or a NaN
    voltage: a floating mesh)."""
    if ia == 0.0:
        return math.inf if va != vb else math.nan
    return (va - vb) / ia


def electric_resistance(state, a: str, b: str) -> float:
    """Resistance [Ohm] of the bed between meshes a and b (`resistance` of their values)."""
    va, ia = state.mesh(a)
    vb, _ = state.mesh(b)
    return resistance(va, vb, ia)


def bed_resistance(state) -> float | None:
    """The resistance between the two electrodes of a two-electrode setup, else None."""
    if len(state.mesh_ids) != 2:
        return None
    a, b = state.mesh_ids
    return electric_resistance(state, a, b)


def evaluate(probes, state) -> dict:
    """Values of the scene's [[calculate]] probes: {id: value} ({id: {probe: value}} for voltage)."""
    out = {}
    for p in probes:
        if p.type == "voltage":
            out[p.id] = {m: voltage(state, m, p.ground) for m in p.probes}
        elif p.type == "electric_current":
            out[p.id] = electric_current(state, p.mesh)
        else:
            out[p.id] = electric_resistance(state, *p.meshes)
    return out
