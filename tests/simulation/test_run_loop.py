"""The run loop (simulation/run_loop.py) with a recording observer and a stand-in Simulation whose
clock moves in chunks: rows on k * output_interval and a row at the end, frames on the VTK grid,
checkpoints at the restart interval and at the end, the end-time rule, a signal's stop, a failure
written then raised, the continuation of a schedule; and Simulation.snapshot() of a real bed."""

from __future__ import annotations

import json
import math
import os
import signal

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.errors import GranuCondError, SimulationError
from granucond_fmu.simulation import Simulation
from granucond_fmu.simulation import run_loop
from granucond_fmu.simulation.run_loop import grid_time


class Scene:
    def __init__(self, simulation):
        self.simulation = simulation


class FakeSim:
    """What the loop uses of a Simulation. advance() moves the clock in chunks of `chunk` [s]
    (on_step and stop asked after each, as the DEM's chunks of steps); fail_at [s]: advance
    raises SimulationError once the clock reaches it. get_state is JSON of the time and the
    extra values, snapshot a marker of the time."""

    def __init__(self, duration=0.0105, output=0.002, vtk=0.004, restart=None, chunk=0.0007,
                 fail_at=None):
        s = {"duration": duration, "output_interval": output, "vtk_interval": vtk}
        if restart is not None:
            s["restart_interval"] = restart
        self.scene = Scene(s if duration else None)
        self.end_time = duration
        self.chunk, self.fail_at = chunk, fail_at
        self.time, self.solves, self.result = 0.0, 0, None
        self.initialized = 0

    def initialize(self):
        self.initialized += 1

    def probe_values(self):
        return {"time": self.time, "solves": self.solves}

    def snapshot(self):
        return ("snapshot", self.time)

    def get_state(self, extra=None):
        return json.dumps({"time": self.time, "extra": extra}).encode()

    def set_state(self, blob, source="state"):
        d = json.loads(blob)
        self.time = d["time"]
        return d["extra"]

    def advance(self, t_end, *, on_step=None, stop=None):
        eps = 1e-12 * max(1.0, abs(t_end))
        while self.time < t_end - eps:
            self.time = min(self.time + self.chunk, t_end)
            self.solves += 1
            if self.fail_at is not None and self.time >= self.fail_at:
                raise SimulationError(f"thermal runaway at t = {self.time!r} s")
            if on_step is not None:
                on_step(self)
            if stop is not None and self.time < t_end - eps and stop():
                return False
        return True


class Recorder:
    """An observer that records every call: (event, t, payload)."""

    def __init__(self, fail_on=None):
        self.events, self.files, self.fail_on = [], ["recorded"], fail_on

    def on_start(self, t, rows, frames, continued):
        self.events.append(("start", t, (rows, frames, continued)))

    def on_row(self, t, row):
        if self.fail_on == "row" and len(self.times("row")) == 2:
            raise GranuCondError("probes.csv: cannot write the probes row")
        self.events.append(("row", t, row))

    def on_frame(self, t, snapshot):
        self.events.append(("frame", t, snapshot))

    def on_checkpoint(self, t, blob):
        self.events.append(("checkpoint", t, json.loads(blob)))

    def close(self):
        self.events.append(("close", None, None))

    def times(self, kind):
        return [t for k, t, _ in self.events if k == kind]

    def payloads(self, kind):
        return [p for k, _, p in self.events if k == kind]


def run(sim, tmp_path, rec=None, **kw):
    rec = rec or Recorder()
    kw.setdefault("log", lambda s: None)
    summary = run_loop.run(sim, tmp_path, [rec], **kw)
    return rec, summary


def test_rows_and_frames_lie_on_their_grids_with_a_row_and_a_frame_at_the_end(tmp_path):
    """duration 10.5 ms, rows every 2 ms, frames every 4 ms: rows at k * 2 ms (grid_time, exact)
    and at 10.5 ms, frames at 0, 4, 8 and 10.5 ms, one checkpoint (no restart interval) at the
    end; each frame gets the snapshot of its moment, each row the probes of its moment."""
    rec, summary = run(FakeSim(), tmp_path)
    assert rec.events[0] == ("start", 0.0, (0, 0, False))
    assert rec.events[-1] == ("close", None, None)
    assert rec.times("row") == [grid_time(k, 0.002) for k in range(6)] + [0.0105]
    assert rec.times("frame") == [0.0, 0.004, 0.008, 0.0105]
    assert rec.payloads("frame") == [("snapshot", t) for t in rec.times("frame")]
    assert [r["time"] for r in rec.payloads("row")] == rec.times("row")
    assert rec.times("checkpoint") == [0.0105]
    # the end's row and frame are off the grids: the schedule counts the grid's only
    sched = rec.payloads("checkpoint")[0]["extra"]["run"]
    assert (sched["next_out"], sched["rows"], sched["next_vtk"], sched["frames"]) == (6, 6, 3, 3)
    assert sched["out"] == str(tmp_path.resolve())
    assert (summary.rows, summary.frames, summary.time) == (7, 4, 0.0105)
    assert summary.files == ["recorded"] and not summary.interrupted and summary.signal is None
    assert summary.rows_data == rec.payloads("row")
    assert summary.first == {"time": 0.0, "solves": 0} and summary.last["time"] == 0.0105


def test_an_end_within_eps_of_a_grid_point_ends_on_it(tmp_path):
    """duration 1e-2 s with rows every 2 ms (5 * 0.002 = 0.010000000000000002 in floating point):
    the run ends on grid_time(5, 0.002) = 0.01 exactly, with no second row there."""
    rec, summary = run(FakeSim(duration=0.01), tmp_path)
    assert rec.times("row") == [0.0, 0.002, 0.004, 0.006, 0.008, 0.01]
    assert rec.times("frame") == [0.0, 0.004, 0.008, 0.01]
    assert rec.times("checkpoint") == [0.01] and summary.time == 0.01


def test_checkpoints_at_the_restart_interval_and_at_the_end(tmp_path):
    """restart_interval 3 ms: checkpoints at 3, 6, 9 ms (the schedule's next one counted in) and at
    the end; none at t = 0."""
    rec, _ = run(FakeSim(restart=0.003), tmp_path)
    assert rec.times("checkpoint") == [0.003, 0.006, 0.009, 0.0105]
    assert [c["extra"]["run"]["next_restart"] for c in rec.payloads("checkpoint")] == [2, 3, 4, 4]
    assert [c["time"] for c in rec.payloads("checkpoint")] == rec.times("checkpoint")


def test_a_static_bed_gets_one_row_one_frame_and_the_checkpoint(tmp_path):
    rec, summary = run(FakeSim(duration=0.0), tmp_path)
    assert [k for k, _, _ in rec.events] == ["start", "row", "frame", "checkpoint", "close"]
    assert summary.rows == summary.frames == 1 and summary.time == 0.0


class Kill:
    """A progress object sending `sig` to this process at its k-th update."""

    def __init__(self, k, sig):
        self.k, self.sig, self.calls = k, sig, 0

    def update(self, t, **kw):
        self.calls += 1
        if self.calls == self.k:
            os.kill(os.getpid(), self.sig)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_at_the_next_chunk_with_the_row_frame_and_checkpoint_of_that_moment(
        tmp_path, sig):
    """The signal caught after the 4th chunk (2.7 ms: the 3rd ended on the 2 ms row): the loop
    stops there (no further advance), gives the row, the frame and the checkpoint of that moment,
    logs one line with the stop note and says which signal it was; the handlers it installed are
    removed."""
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    logged = []
    sim = FakeSim()
    rec, summary = run(sim, tmp_path, progress=Kill(4, sig), log=logged.append,
                       stop_note="what comes next")
    assert sim.time == 0.002 + 0.0007
    assert rec.times("row") == [0.0, 0.002, sim.time]
    assert rec.times("frame") == [0.0, sim.time] and rec.times("checkpoint") == [sim.time]
    assert summary.interrupted and summary.signal == sig and summary.time == sim.time
    assert logged == [f"granucond: interrupted at t = {sim.time:.6g} s "
                      f"({signal.Signals(sig).name}): what comes next"]
    assert {s: signal.getsignal(s) for s in before} == before


def test_a_failure_writes_the_moment_it_stopped_then_raises(tmp_path):
    """A SimulationError in advance at 5.4 ms (the 2nd chunk after the 4 ms row): the row, the
    frame and the checkpoint of that moment are given, the observers closed, then the error is
    raised."""
    rec = Recorder()
    with pytest.raises(SimulationError, match="thermal runaway"):
        run(FakeSim(fail_at=0.005), tmp_path, rec)
    t = rec.times("checkpoint")
    assert t == [0.004 + 0.0007 + 0.0007]
    assert rec.times("row")[-1] == t[0] and rec.times("frame")[-1] == t[0]
    assert rec.events[-1] == ("close", None, None)


def test_an_observer_error_closes_every_observer_and_propagates(tmp_path):
    a, b = Recorder(fail_on="row"), Recorder()
    with pytest.raises(GranuCondError, match="probes row"):
        run_loop.run(FakeSim(), tmp_path, [a, b], log=lambda s: None)
    assert a.events[-1] == b.events[-1] == ("close", None, None)


def _interrupted(tmp_path, k=4):
    """An interrupted run's checkpoint and the FakeSim restored from it (via resume())."""
    rec, _ = run(FakeSim(), tmp_path, progress=Kill(k, signal.SIGINT))
    path = tmp_path / "restart.json"
    path.write_bytes(json.dumps({"time": rec.times("checkpoint")[-1],
                                 "extra": rec.payloads("checkpoint")[-1]["extra"]}).encode())
    sim = FakeSim()
    return sim, run_loop.resume(sim, path)


def test_a_run_continued_in_its_folder_goes_on_with_the_grids_of_the_uninterrupted_run(tmp_path):
    """Interrupted at 2.7 ms and continued in the same folder: the observers are told to keep the
    2 grid rows and 1 grid frame written (the interruption's are off the grid) and get the
    remaining grid rows and frames: together those of the uninterrupted run."""
    sim, extra = _interrupted(tmp_path)
    assert extra["source"] == str(tmp_path / "restart.json")
    rec, summary = run(sim, tmp_path, resume=extra)
    assert rec.payloads("start") == [(2, 1, True)]
    assert rec.times("row") == [0.004, 0.006, 0.008, 0.01, 0.0105]
    assert rec.times("frame") == [0.004, 0.008, 0.0105]
    whole, _ = run(FakeSim(), tmp_path / "whole")
    assert [0.0, 0.002] + rec.times("row") == whole.times("row")
    assert summary.rows == 5


def test_a_run_continued_into_another_folder_starts_fresh_numbered_on_the_grid(tmp_path):
    """Continued into another folder: fresh files (no rows kept), the frames numbered from the
    grid's next frame (1 after 0 ms)."""
    sim, extra = _interrupted(tmp_path)
    other = tmp_path / "other"
    rec, _ = run(sim, other, resume=extra)
    assert rec.payloads("start") == [(0, 1, False)]
    assert rec.payloads("checkpoint")[-1]["extra"]["run"]["out"] == str(other.resolve())


def test_a_longer_duration_on_resume_regrids_nothing_and_a_new_interval_regrids(tmp_path):
    """The intervals unchanged keep the indices; a new output interval (1 ms) starts its grid
    after the restart time (2.7 ms: the next row at 3 ms)."""
    sim, extra = _interrupted(tmp_path)
    sim.scene.simulation["output_interval"] = 0.001
    rec, _ = run(sim, tmp_path, resume=extra)
    assert rec.times("row")[:3] == [0.003, 0.004, 0.005]


def test_resume_refuses_a_missing_file_and_a_state_without_a_schedule(tmp_path):
    with pytest.raises(GranuCondError, match="restart file not found"):
        run_loop.resume(FakeSim(), tmp_path / "none")
    p = tmp_path / "fmu.state"
    p.write_bytes(json.dumps({"time": 0.0, "extra": {"fmu": {}}}).encode())
    with pytest.raises(GranuCondError, match="without a run schedule"):
        run_loop.resume(FakeSim(), p)


def test_a_malformed_schedule_is_refused_naming_the_file():
    with pytest.raises(GranuCondError, match="x.granucond: the run schedule"):
        run_loop.Schedule.from_plain({"dt_out": 0.002}, "x.granucond")


def test_grid_time_reads_as_the_user_writes_it():
    """3 * 0.1 = 0.30000000000000004 in floating point; the grid point is 0.3 (15 digits)."""
    assert 3 * 0.1 != 0.3 and grid_time(3, 0.1) == 0.3
    assert grid_time(5, 0.002) == 0.01 and grid_time(0, 0.002) == 0.0


# --- Simulation.snapshot(): the arrays of a real bed ----------------------------------------------
def test_snapshot_of_a_static_bed_before_and_after_its_solve():
    """A chain of 4 spheres between two plates (gallery.chain, with heating): before the solve the
    scene's positions, zero velocities, NaN potentials, zero heat, no contact networks; after it
    the solve's potentials and heat, and the contact lines between the sphere centres (wall lines
    to the wall contact points) with the network's conductances and the signed currents."""
    sc, _ = gallery.chain(n=4, enable_electric_heating=True, voltage=0.01)
    sim = Simulation(sc)
    s = sim.snapshot()
    n = len(sc.particles.radius)
    assert np.array_equal(s.positions, sc.particles.x) and s.n == n
    assert np.array_equal(s.velocities, np.zeros((n, 3))) and np.isnan(s.potential).all()
    assert np.array_equal(s.heat, np.zeros(n)) and s.temperature is None
    assert s.particle_contacts is None and s.wall_contacts is None
    assert s.potential_name == f"{sc.conductivity.id}_potential"
    assert [m.shape[1:] for m in s.meshes] == [(3, 3)] * len(sc.meshes)
    res = sim.solve()
    s = sim.snapshot()
    net = res.network
    assert s.potential is res.particle_potential and s.heat is res.particle_heat
    pc, wc = s.particle_contacts, s.wall_contacts
    assert np.array_equal(pc.a, s.positions[net.pi]) and np.array_equal(pc.b, s.positions[net.pj])
    assert np.array_equal(pc.ids, np.stack([net.pi, net.pj], axis=1)) and pc.ids.dtype == np.int64
    assert pc.conductance is net.G and pc.current is res.state.current
    assert np.array_equal(wc.a, s.positions[net.wp]) and wc.b is net.wpos
    assert np.array_equal(wc.ids[:, 1], net.wm) and wc.current is res.state.wall_current
    # the chain carries one current through every contact (Kirchhoff; the 4-sphere chain is
    # solved directly, so to rounding: 1e-12 relative)
    assert np.allclose(np.abs(pc.current), abs(res.state.mesh_current[0]), rtol=1e-12, atol=0)
    assert math.isfinite(res.electric_resistance)
