"""The energy ledger of a run: electric energy in = Joule heat = stored + baths + owed.

`EnergyLedger` integrates, on the Simulation's (the host's) clock, the power in effect between the
moments it changes (set_electrodes, re-solves, solve_system switched), and keeps the Joule heat that
the particles of a DEM with heat transfer are owed.

Owed heat. The heat sources are piecewise constant on the Simulation's clock, but a DEM's heat steps
run on its own grid (K = interval * dt). The sources in effect since the end of the last heat step
are therefore owed, a vector [J] per particle (`owe`, called before the sources change), and paid
by the next heat step, which runs with the one-step source (owed + q (t_b - t_owed)) / K
(`pay_owed`). At every heat-step boundary the heat put in is the integral of the sources to
rounding; between them only the current partial step's heat is owed (`owed_heat`).
"""

from __future__ import annotations

import numpy as np


class EnergyLedger:
    """Electric energy [J] fed in and Joule heat [J] released up to `clock` [s], the thermal
    energy [J] at the start, and the owed heat of a DEM with heat transfer (None without)."""

    def __init__(self):
        self.electric = 0.0
        self.joule_heat = 0.0
        self.clock = 0.0
        self.thermal_start = None
        self.owed = None  # (N,) [J] per particle, or None: no DEM heat transfer
        self.owed_clock = 0.0  # [s] on the Simulation's clock: owed covers up to here

    # --- the power in effect -------------------------------------------------------------------
    def account(self, clock: float, power, thermal_energy) -> None:
        """Integrate the power in effect up to `clock` [s] (called before it changes): power() ->
        (sum V I [W], Joule heat sources [W]); thermal_energy() -> J, read once for the start."""
        if self.thermal_start is None:
            self.thermal_start = thermal_energy()
        dt = clock - self.clock
        if dt > 0.0:
            P, Q = power()
            self.electric += P * dt
            self.joule_heat += Q * dt
        self.clock = clock

    def balance(self, clock: float, power: tuple, heat, owed: float) -> dict:
        """The ledger [J] at `clock` [s] with the power (P, Q) [W] in effect since the last
        account: electric, joule_heat, stored (sum C T now minus at the start, of `heat`, the heat
        transfer or None), baths (heat into the heat-bath meshes) and owed."""
        P, Q = power
        dt = max(clock - self.clock, 0.0)
        e0 = self.thermal_start
        return {"electric": self.electric + P * dt, "joule_heat": self.joule_heat + Q * dt,
                "stored": (heat.thermal_energy() - e0) if (heat is not None and e0 is not None)
                else 0.0,
                "baths": float(heat.heat_to_baths) if heat is not None else 0.0,
                "owed": owed}

    # --- the owed heat of a DEM with heat transfer ---------------------------------------------
    def start_owed(self, dem) -> None:
        """Nothing owed, from the DEM's time on (a DEM with heat transfer; else no owed heat)."""
        self.owed = np.zeros(len(dem.heat.source)) if dem.heat is not None else None
        self.owed_clock = float(dem.time)

    def owe(self, t: float, source: np.ndarray) -> None:
        """Add the heat sources in effect [W], integrated from owed_clock to t [s], to the owed
        heat (called before the sources change)."""
        if self.owed is None:
            return
        d = t - self.owed_clock
        if d != 0.0:
            self.owed += source * d
            self.owed_clock = t

    def owed_heat(self, now: float, source) -> float:
        """The Joule heat [J] the particles are owed at `now` [s] (0 without DEM heat transfer)."""
        if self.owed is None:
            return 0.0
        return float(self.owed.sum() + source.sum() * (now - self.owed_clock))

    def step_with_heat(self, dem, n: int) -> None:
        """n DEM steps with heat transfer, the first heat step among them paying the owed heat
        when a window boundary fell inside it; the owed clock then follows the heat steps (each
        of the sources in effect, nothing owed)."""
        k = dem.heat.settings.interval
        m = k - dem.steps % k  # steps to the end of the current heat step
        owing = self._owing(dem)
        if m <= n and owing:
            self._pay_owed(dem, m)
            n -= m
            owing = False
            if n == 0:
                return
        dem.step(n)
        if not owing:
            self.owed_clock = (dem.steps - dem.steps % k) * dem.dt

    def _owing(self, dem) -> bool:
        """True when the next heat step must pay owed heat: the owed clock is not at the start of
        the heat step that the DEM's steps are in, or heat is owed."""
        k = dem.heat.settings.interval
        return self.owed_clock != (dem.steps - dem.steps % k) * dem.dt or bool(self.owed.any())

    def _pay_owed(self, dem, m: int) -> None:
        """m DEM steps, the last of which ends a heat step: that heat step runs with the source
        (owed + q (t_b - owed_clock)) / K, t_b its end, K its length and q the sources in effect;
        then nothing is owed at t_b."""
        heat = dem.heat
        q = heat.source.copy()
        t_b = (dem.steps + m) * dem.dt  # the DEM's grid time after the m steps (dem.time)
        K = heat.settings.interval * dem.dt
        heat.source[:] = (self.owed + q * (t_b - self.owed_clock)) / K
        try:
            dem.step(m)
        finally:
            heat.source[:] = q
        self.owed[:] = 0.0
        self.owed_clock = float(dem.time)

    # --- saved state ---------------------------------------------------------------------------
    def export_state(self) -> tuple[dict, dict]:
        """(plain values under "energy", arrays) of the ledger."""
        plain = {"energy": {"electric": float(self.electric), "joule_heat": float(self.joule_heat),
                            "clock": float(self.clock), "thermal_start": self.thermal_start,
                            "owed_clock": float(self.owed_clock)}}
        return plain, ({"energy/owed": self.owed} if self.owed is not None else {})

    def import_state(self, d: dict, reader, dem, n: int) -> None:
        """Restore `export_state` from the header `d` (a state without "energy", of an older
        GranuCond: the ledger starts at zero); dem: the restored DEM (None for a static bed)."""
        if "energy" in d:
            e = reader.value(d, "energy", dict, "sim")
            self.electric = reader.value(e, "electric", float, "energy")
            self.joule_heat = reader.value(e, "joule_heat", float, "energy")
            self.clock = reader.value(e, "clock", float, "energy")
            ts = e.get("thermal_start")
            if ts is not None and not isinstance(ts, (int, float)):
                reader.fail("energy thermal_start is not a number")
            self.thermal_start = None if ts is None else float(ts)
        if dem is None or dem.heat is None:
            return
        # the owed heat (absent in an older state: nothing owed from the DEM's last heat step on,
        # as that GranuCond's heat steps assumed)
        k = dem.heat.settings.interval
        self.owed = (reader.array("energy/owed", "f", shape=(n,), dtype=float).copy()
                     if reader.has("energy/owed") else np.zeros(n))
        e = d.get("energy")
        oc = e.get("owed_clock") if isinstance(e, dict) else None
        if oc is not None and not isinstance(oc, (int, float)):
            reader.fail("energy owed_clock is not a number")
        self.owed_clock = float(oc) if oc is not None else (dem.steps - dem.steps % k) * dem.dt
