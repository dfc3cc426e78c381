"""The scene's timed changes: [[modify]] entries (the seed's modify_command: an electrode value, a
mesh motion, solve_system) and mesh motions whose `start` lies ahead, in time order."""

from __future__ import annotations

from granucond_fmu.io.state_file import from_plain, plain

DUE = 1e-15  # [s]: a change at t is due at a time >= t - DUE (a grid time's rounding)


class Timeline:
    """What changes when: `modifications` (the scene's, sorted by time) from index `next` on, and
    `pending` motions (start time [s], mesh id, motion table) not started yet."""

    def __init__(self, modifications: list):
        self.modifications = modifications
        self.next = 0
        self.pending: list = []

    def add_motion(self, start: float, mesh_id: str, motion: dict) -> None:
        self.pending.append((start, mesh_id, motion))

    def next_event(self, t_end: float) -> float:
        """The time [s] of the next change, or t_end when none comes before it."""
        times = [t_end]
        if self.next < len(self.modifications):
            times.append(self.modifications[self.next]["time"])
        if self.pending:
            times.append(self.pending[0][0])
        return min(times)

    def due(self, t: float):
        """Yield the changes due at time t [s], each once, in order: ("electrode", (mesh id,
        value)), ("motion", (mesh id, motion table)) or ("solve_system", on)."""
        mods = self.modifications
        while self.next < len(mods) and mods[self.next]["time"] <= t + DUE:
            m = mods[self.next]
            self.next += 1
            for key in ("voltage", "current"):
                if m.get(key) is not None:
                    yield "electrode", (m["mesh"], m[key])
            if m.get("motion") is not None:
                yield "motion", (m["mesh"], m["motion"])
            if m.get("solve_system") is not None:
                yield "solve_system", m["solve_system"]
        while self.pending and self.pending[0][0] <= t + DUE:
            _, mid, motion = self.pending.pop(0)
            yield "motion", (mid, motion)

    # --- saved state ---------------------------------------------------------------------------
    def export_state(self) -> tuple[dict, dict]:
        return {"mod_next": int(self.next),
                "pending_motions": plain([list(m) for m in self.pending])}, {}

    def import_state(self, d: dict, reader) -> None:
        nxt = reader.value(d, "mod_next", int, "sim")
        if not 0 <= nxt <= len(self.modifications):
            reader.fail(f"modification index {nxt} out of range")
        self.next = nxt
        self.pending = [(float(t), str(m), dict(mo)) for t, m, mo in
                        from_plain(reader.value(d, "pending_motions", list, "sim"))]
