"""The FMU's step policy: advance a Simulation across a communication step and give the outputs
that changed, by the cheapest path that gives the same numbers as the full state.

* An unchanged static network without heat transfer and nothing timed ahead: only the clock
  moves (Simulation.advance_idle), and new electrode values cost the port relation's y = H u.
* A static bed with heat transfer: new values give the heat sources by the port relation's
  quadratic form (PortRelation.joule_form), the per-contact state made only when read.
* Otherwise (a DEM, a probes row wanted every step): the full state and a probes row, with the
  port conductances of each new network.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class StepOutputs(NamedTuple):
    """What a `step` or `outputs` call changed (None: unchanged since the last call)."""

    ports: object  # PortOutputs: electrode outputs, power, resistance (the fast path), or None
    temperatures: tuple | None  # (mean, max) [K]
    row: dict | None  # every probes.csv column (Simulation.probe_values)
    Y: np.ndarray | None  # (k, k) port conductances [S] of a new network


class StepPolicy:
    """The step policy's state: the port basis whose conductances the last outputs carried (so
    that a new one is reported)."""

    def __init__(self):
        self.reported_ports = None


UNCHANGED = StepOutputs(None, None, None, None)  # nothing changed (an idle step, inputs held)


# --- the questions of the step policy, and its idle step (Simulation methods) ------------------
def heat_sources_suffice(sim) -> bool:
    """True when a change of electrode values needs, besides the port outputs, only new Joule
    heat sources: a solved static bed with heat transfer whose port basis is built."""
    return (sim.ports is not None and sim.solve_enabled and sim.dem is None
            and sim.heat is not None)


def ports_suffice(sim) -> bool:
    """True when a change of electrode values changes nothing but what `port_outputs` gives:
    a solved static bed without heat transfer whose port basis is built."""
    return (sim.ports is not None and sim.solve_enabled and sim.dem is None
            and sim.heat is None)


def set_port_electrodes(sim, values):
    """`set_electrodes(values)`, then `port_outputs(values)`; where heat_sources_suffice(),
    at the cost of the port relation (heat sources from PortRelation.joule_form)."""
    u = sim.electrics.check_values(values).tolist()
    if not sim.heat_sources_suffice():
        sim.set_electrodes(u)
        return sim.port_outputs(u)
    return sim.electrics.set_port_values(u, sim.heat.source)


def advance_idle(sim, t_end: float) -> bool:
    """`advance(t_end)` at the cost of a few comparisons where nothing can happen before
    t_end (ports_suffice() and no timed change pending): then only the clock moves and True
    is returned; otherwise nothing is done and False is returned."""
    el = sim.electrics
    # ports_suffice() spelled out: this runs every FMU step, one method call is 5 % of it
    tl = sim.timeline  # a change ahead: a pending motion or a [[modify]] still to come
    if (el.ports is None or not el.solve_enabled or sim.dem is not None or sim.heat is not None
            or tl.pending or tl.next < len(tl.modifications) or not sim.scene.is_static):
        return False
    a = t_end if t_end >= 0.0 else -t_end  # advance's tolerance, 1e-12 max(1, |t_end|)
    if sim.time < t_end - 1e-12 * (a if a > 1.0 else 1.0):  # noqa: FURB136 (no call)
        sim.time = t_end
    return True


def _cheap_inputs(sim, inputs, full: bool, fast: bool) -> tuple[bool, object]:
    """(True, the PortOutputs of `inputs`, None without inputs) where the port relation answers
    them: nothing but the port outputs follows the inputs (ports_suffice), or with fast those
    and the heat sources (heat_sources_suffice: set from the relation's quadratic form); else
    (False, None), the full state's business. Never with full (a probes row wanted)."""
    if full:
        return False, None
    if sim.ports_suffice():
        return True, (None if inputs is None else sim.port_outputs(inputs))
    if fast and sim.heat_sources_suffice():
        return True, (None if inputs is None
                      else sim.electrics.set_port_values(list(inputs), sim.heat.source))
    return False, None


def step(sim, t_end: float, inputs=None, full: bool = False, fast: bool = True) -> StepOutputs:
    """Advance to t_end [s] with the electrode values `inputs` (electrode order, finite: the
    caller checks them when they are set; None: unchanged) held, and return what changed.
    The cheapest sufficient path is taken: on an unchanged static network the port
    relation answers (O(k^2)); with static heat transfer its quadratic form gives the heat
    sources; otherwise the full state. full: the caller wants the full state (a probes row)
    every step; fast=False: neither the idle step nor the heat sources' form (the reference
    path of the benchmarks and tests; the outputs agree)."""
    if fast and not full and sim.advance_idle(t_end):  # every FMU step of an unchanged bed
        if inputs is None:
            return UNCHANGED
        # tuple.__new__: the NamedTuple without its Python-level __new__
        return tuple.__new__(StepOutputs, (sim.port_outputs(inputs), None, None, None))
    cheap, ports = _cheap_inputs(sim, inputs, full, fast)
    if not cheap:  # the DEM, a probes row: the full state of the inputs
        sim.electrics.set_values(np.asarray(sim.values if inputs is None else inputs, float))
    sim.advance(t_end)
    if sim.dem is not None or full or (inputs is not None and ports is None):
        return outputs(sim, None, True)
    temps = sim.temperature_stats() if sim.heat is not None else None
    return StepOutputs(ports, temps, None, None)


def outputs(sim, inputs=None, full: bool = False, fast: bool = True) -> StepOutputs:
    """The outputs at the current time for the electrode values `inputs` (None: the current
    ones), by the cheapest sufficient path (see `step`); full: every column, with the port
    conductances when the network is new (or always with a DEM)."""
    if inputs is not None:
        cheap, ports = _cheap_inputs(sim, inputs, full, fast)
        if cheap:
            return StepOutputs(ports, None, None, None)
        sim.electrics.set_values(np.asarray(inputs, float))
    row = sim.probe_values()
    Y = None
    if sim.dem is not None or (sim.ports is not None
                               and sim.ports is not sim.stepping.reported_ports):
        k = len(sim.values)
        Y = sim.port_conductances() if sim.solve_enabled else np.full((k, k), math.nan)
        sim.stepping.reported_ports = sim.ports
    return StepOutputs(None, None, row, Y)

