"""Restart files and saved states: a data-only, versioned format (io/state_file.py) refused with
one line when it is not a state of this scene; a run continued after an interruption at any
moment (SIGINT, SIGTERM, in-process or from outside) ends as the uninterrupted run, bit for bit
(probes.csv bytes, VTK series, positions, temperatures); the DEM's clock on its own step grid for
any advance size; atomic restart writes; `granucond run` of a static bed."""

from __future__ import annotations

import errno
import math
import io
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.cli import main as cli_main
from granucond_fmu.errors import GranuCondError
from granucond_fmu.io import files as io_files
from granucond_fmu.io import state_file
from granucond_fmu.io.vtk import PVDSeries
from granucond_fmu.scene import parse_scene
from granucond_fmu.simulation import Simulation
from granucond_fmu.simulation.run_folder import run_folder as run_in
from granucond_fmu.simulation.run_loop import resume

from tests import support
from tests.support import SERVO


def scene_text(duration=0.006, output_interval=0.002, vtk_interval=0.004, extra=""):
    """The Simulation tests' bed (tests.support.scene_text: 64 copper spheres poured into a box
    die, electric heating, heat transfer every 10 DEM steps) under the servo lid."""
    return support.scene_text(duration, lid_motion=SERVO, extra=extra,
                              output_interval=output_interval, vtk_interval=vtk_interval)


def write_scene(folder, **kw) -> Path:
    p = Path(folder) / "scene.toml"
    p.write_text(scene_text(**kw))
    return p


class Kill:
    """A progress object that sends `sig` to this process at its k-th update (an in-process
    Ctrl-C or SIGTERM at a chosen moment of the run); records the DEM steps and builds then."""

    def __init__(self, k, sig=signal.SIGINT):
        self.k, self.sig, self.calls, self.at = k, sig, 0, None

    def update(self, t, **kw):
        self.calls += 1
        if self.calls == self.k:
            os.kill(os.getpid(), self.sig)

    def close(self, *a, **kw):
        pass


def run_folder(scene_path, out, *, progress=None, restart=None, duration=None):
    """Run (or continue) scene_path into out in-process, as `granucond run` does; returns the
    Simulation and the RunSummary."""
    sc = parse_scene(Path(scene_path).read_text())
    if duration is not None:
        sc.simulation["duration"] = duration
    sim = Simulation(sc)
    extra = resume(sim, restart) if restart is not None else None
    summary = run_in(sim, out, progress=progress, log=lambda s: None, resume=extra)
    return sim, summary


def vtk_listing(out: Path) -> dict:
    """{file: bytes} of the .pvd series and every .vtp of an output folder."""
    files = sorted(out.glob("*.pvd")) + sorted((out / "vtk").glob("*.vtp"))
    return {str(p.relative_to(out)): p.read_bytes() for p in files}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run of the small scene: folder, Simulation."""
    d = tmp_path_factory.mktemp("ref")
    path = write_scene(d)
    sim, summary = run_folder(path, d / "out")
    assert not summary.interrupted
    return path, d / "out", sim


# --- bit for bit after an interruption at any moment -------------------------------------------
@pytest.mark.parametrize("k,sig", [(1, signal.SIGINT), (2, signal.SIGTERM), (4, signal.SIGINT),
                                   (6, signal.SIGTERM), (7, signal.SIGINT)])
def test_interrupted_and_continued_run_is_the_uninterrupted_run(reference, tmp_path, k, sig):
    """Interrupted at the k-th progress update (after a chunk of DEM steps, between output rows,
    with and without a neighbour-list rebuild in that chunk), then continued into the same folder:
    probes.csv, the .pvd series and every .vtp are the uninterrupted run's, byte for byte, and so
    are the final positions and temperatures. Before: the interruption row stayed in probes.csv,
    later rows left the grid, and positions differed by up to 0.39 mm."""
    path, ref_out, ref = reference
    out = tmp_path / "out"
    kill = Kill(k, sig)
    sim, summary = run_folder(path, out, progress=kill)
    assert summary.interrupted and summary.signal == sig
    assert sim.time < ref.time
    lines = (out / "probes.csv").read_text().splitlines()
    # the row of the interruption was written (off the output grid)
    assert float(lines[-1].split(",")[0]) == sim.time
    sim2, summary2 = run_folder(path, out, restart=out / "restart.granucond")
    assert not summary2.interrupted
    assert (out / "probes.csv").read_bytes() == (ref_out / "probes.csv").read_bytes()
    assert vtk_listing(out) == vtk_listing(ref_out)
    assert sim2.dem.steps == ref.dem.steps
    assert np.array_equal(sim2.dem.positions(), ref.dem.positions())
    assert np.array_equal(sim2.temperatures(), ref.temperatures())
    assert sim2.solves == ref.solves


def test_interruption_without_a_neighbour_list_rebuild(reference, tmp_path):
    """Some interruption point falls in a chunk where the neighbour list was not rebuilt (the
    old tests only continued while it was), and continuing from it is bit for bit."""
    path, ref_out, ref = reference
    sc = parse_scene(path.read_text())
    sim = Simulation(sc)
    sim.initialize()
    quiet = []  # (update index, builds unchanged since the previous update)
    last = [sim.dem.n_builds]

    def on_step(s):
        quiet.append(s.dem.n_builds == last[0])
        last[0] = s.dem.n_builds

    sim.advance(ref.time, on_step=on_step)
    k = next(i for i, q in enumerate(quiet) if q) + 1
    out = tmp_path / "out"
    run_folder(path, out, progress=Kill(k))
    sim2, _ = run_folder(path, out, restart=out / "restart.granucond")
    assert (out / "probes.csv").read_bytes() == (ref_out / "probes.csv").read_bytes()
    assert np.array_equal(sim2.dem.positions(), ref.dem.positions())


def test_readme_example_raise_duration_and_continue(reference, tmp_path):
    """`granucond run scene.toml --out out` and, after raising duration, `granucond run
    scene.toml --restart out/restart.granucond`: the folder ends as the longer run's, with a row
    at the end time. Before: AttributeError '_signature_solved'."""
    path, ref_out, ref = reference
    p = write_scene(tmp_path, duration=0.004)
    out = tmp_path / "out"
    assert cli_main(["run", str(p), "--out", str(out), "--quiet", "--no-plot"]) == 0
    rows = (out / "probes.csv").read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == 0.004  # a row at the end time
    p.write_text(scene_text(duration=0.006))
    # without --out: into the restart file's folder
    assert cli_main(["run", str(p), "--restart", str(out / "restart.granucond"), "--quiet",
                     "--no-plot"]) == 0
    assert (out / "probes.csv").read_bytes() == (ref_out / "probes.csv").read_bytes()
    assert vtk_listing(out) == vtk_listing(ref_out)


def test_an_end_off_the_output_grid_gets_a_row_that_a_longer_run_drops(reference, tmp_path):
    """duration 0.005 s with rows every 0.002 s: a row and a frame at 0.005 s; continued to
    0.006 s they go, and the rows on the grid are the longer run's."""
    path, ref_out, ref = reference
    p = write_scene(tmp_path, duration=0.005)
    out = tmp_path / "out"
    sim, _ = run_folder(p, out)
    rows = (out / "probes.csv").read_text().splitlines()
    assert [float(r.split(",")[0]) for r in rows[1:]] == [0.0, 0.002, 0.004, 0.005]
    assert [e[0] for e in PVDSeries(out / "particles.pvd").read()] == [0.0, 0.004, 0.005]
    assert sim.dem.steps == int(0.005 / sim.dem.dt + 1e-6)
    run_folder(p, out, restart=out / "restart.granucond", duration=0.006)
    rows = (out / "probes.csv").read_text().splitlines()
    ref_rows = (ref_out / "probes.csv").read_text().splitlines()
    assert [float(r.split(",")[0]) for r in rows[1:]] == [0.0, 0.002, 0.004, 0.006]
    assert rows[:4] == ref_rows[:4]
    assert [e[0] for e in PVDSeries(out / "particles.pvd").read()] == [0.0, 0.004, 0.006]
    assert sorted(p.name for p in (out / "vtk").glob("particles_*")) == [
        "particles_00000.vtp", "particles_00001.vtp", "particles_00002.vtp"]


def test_continued_into_another_folder_starts_fresh_files(reference, tmp_path):
    path, ref_out, ref = reference
    out = tmp_path / "a"
    run_folder(path, out, progress=Kill(3))
    other = tmp_path / "b"
    sim, _ = run_folder(path, other, restart=out / "restart.granucond")
    rows = (other / "probes.csv").read_text().splitlines()
    ref_rows = (ref_out / "probes.csv").read_text().splitlines()
    # the header and the rows after the restart, as the uninterrupted run wrote them
    assert rows[0] == ref_rows[0] and rows[1:] == ref_rows[len(ref_rows) - len(rows) + 1:]
    assert np.array_equal(sim.dem.positions(), ref.dem.positions())
    # a folder moved after the interruption is still the run's own folder: continued in place
    import shutil

    moved = tmp_path / "moved"
    shutil.move(out, moved)
    run_folder(path, moved, restart=moved / "restart.granucond")
    assert (moved / "probes.csv").read_bytes() == (ref_out / "probes.csv").read_bytes()


def test_sigterm_from_outside_stops_cleanly_and_continues(tmp_path):
    """`granucond run` sent SIGTERM (SLURM, docker stop): exit 143, a message, the restart file;
    continued a little further it is the uninterrupted run to that time. Before: exit 143, no message, no
    restart file."""
    long = write_scene(tmp_path, duration=0.2)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "granucond_fmu.cli", "run", str(long), "--out",
                          str(out), "--no-plot", "--quiet"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    while time.time() < deadline and p.poll() is None:
        if (out / "probes.csv").exists() and len((out / "probes.csv").read_text().splitlines()) > 2:
            break
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    _, stderr = p.communicate(timeout=300)
    assert p.returncode == 143, stderr
    assert "Traceback" not in stderr and "interrupted at t =" in stderr and "(SIGTERM)" in stderr
    sim = Simulation(parse_scene(long.read_text()))
    extra = resume(sim, out / "restart.granucond")
    assert 0.002 <= sim.time < 0.2 and extra["run"]["rows"] >= 2
    # continued into the same folder to two output intervals past the interruption (where the
    # signal lands depends on the machine's speed): the uninterrupted run to that time
    end = round((math.floor(sim.time / 0.002 + 1e-9) + 2) * 0.002, 12)
    short = tmp_path / "short"
    short.mkdir()
    ref_path = write_scene(short, duration=end)
    ref, _ = run_folder(ref_path, short / "out")
    sim2, _ = run_folder(long, out, restart=out / "restart.granucond", duration=end)
    assert (out / "probes.csv").read_bytes() == (short / "out" / "probes.csv").read_bytes()
    assert np.array_equal(sim2.dem.positions(), ref.dem.positions())
    assert np.array_equal(sim2.temperatures(), ref.temperatures())


# --- the DEM's clock ------------------------------------------------------------------------------
def test_dem_clock_for_any_advance_size():
    """Advances of h = dt/7 and h = 30 dt over the same span take the DEM steps of one long
    advance and reach the same positions (the positions do not depend on when the electrics is
    re-solved). Before: n = round(h/dt) = 0 steps at small h while the clock ran on."""
    sc = parse_scene(scene_text(duration=0.004))
    one = Simulation(sc)
    one.initialize()
    dt = one.dem.dt
    span = 700 * dt + 0.3 * dt
    one.advance(span)
    assert one.dem.steps == 700 and one.time == span
    for h in (dt / 7, 30 * dt):
        s = Simulation(parse_scene(scene_text(duration=0.004)))
        s.initialize()
        k = 0
        while s.time < span - 1e-15:
            k += 1
            s.advance(min(k * h, span))
        assert s.dem.steps == one.dem.steps
        assert s.dem.time == s.dem.steps * dt
        assert np.array_equal(s.dem.positions(), one.dem.positions())
        assert np.array_equal(s.dem.mesh_position("lid"), one.dem.mesh_position("lid"))


# --- the format and its refusals -----------------------------------------------------------------
@pytest.fixture(scope="module")
def saved(reference):
    """(scene path, restart bytes) of the reference run."""
    path, out, _ = reference
    return path, (out / "restart.granucond").read_bytes()


def _refused(tmp_path, scene_path, blob, capsys, what):
    f = tmp_path / "bad.granucond"
    f.write_bytes(blob)
    code = cli_main(["run", str(scene_path), "--restart", str(f), "--out", str(tmp_path / "o"),
                     "--quiet"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert str(f) in err and what in err, err
    return err


def _redump(blob, edit_header=None, edit_arrays=None):
    header, arrays = state_file.loads(blob)
    if edit_header:
        edit_header(header)
    if edit_arrays:
        edit_arrays(arrays)
    for k in ("format", "version"):
        header.pop(k, None)
    return state_file.dumps(header, arrays)


def test_restart_file_is_data_only_npz_with_a_json_header(saved):
    _, blob = saved
    header, arrays = state_file.loads(blob)
    assert header["format"] == "granucond-state" and header["version"] == state_file.VERSION
    assert len(header["scene"]) == 64 and "run" in header["extra"]
    with np.load(io.BytesIO(blob), allow_pickle=False) as z:  # plain numpy reads it
        assert "dem/x" in z.files and z["dem/x"].dtype == np.float64
    assert all(a.dtype.kind in "biuf" for a in arrays.values())


def test_bad_restart_files_are_refused_in_one_line(saved, tmp_path, capsys):
    """Another scene, another version, truncated, empty, flipped bytes, a pickle, missing keys,
    wrong shapes and dtypes, indices out of range: exit 2, one line naming the file and what is
    wrong. Before: all were unpickled (tracebacks, a crafted file ran code)."""
    path, blob = saved
    other = tmp_path / "other.toml"
    other.write_text(scene_text().replace("seed = 3", "seed = 4"))
    f = tmp_path / "good.granucond"
    f.write_bytes(blob)
    assert cli_main(["run", str(other), "--restart", str(f), "--quiet"]) == 2
    assert "another scene" in capsys.readouterr().err
    _refused(tmp_path, path, b"", capsys, "empty")
    _refused(tmp_path, path, blob[: len(blob) // 2], capsys, "truncated")
    flipped = bytearray(blob)
    at = blob.index(b"dem/x.npy") + 400  # inside the stored positions
    flipped[at] ^= 0xFF
    _refused(tmp_path, path, bytes(flipped), capsys, "corrupt")
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    _refused(tmp_path, path, pickle.dumps(Evil()), capsys, "pickle")
    _refused(tmp_path, path, pickle.dumps([1, 2, 3]), capsys, "pickle")
    assert not marker.exists()
    # an object array inside an otherwise valid archive
    buf = io.BytesIO()
    header, arrays = state_file.loads(blob)
    np.savez(buf, __header__=np.frombuffer(b"{}", np.uint8), evil=np.array([Evil()], object))
    _refused(tmp_path, path, buf.getvalue(), capsys, "pickle")
    assert not marker.exists()
    buf = io.BytesIO()
    head = b'{"format":"granucond-state","version":1,"scene":"x","sim":{}}'
    np.savez(buf, __header__=np.frombuffer(head, np.uint8))
    _refused(tmp_path, path, buf.getvalue(), capsys, "version 1")
    _refused(tmp_path, path, _redump(blob, edit_arrays=lambda a: a.pop("dem/v")), capsys,
             "missing entry 'dem/v'")
    _refused(tmp_path, path, _redump(blob, edit_arrays=lambda a: a.update(
        {"dem/x": a["dem/x"][:-1]})), capsys, "shape")
    _refused(tmp_path, path, _redump(blob, edit_arrays=lambda a: a.update(
        {"heat/T": a["heat/T"].astype(np.int64)})), capsys, "dtype")
    _refused(tmp_path, path, _redump(blob, edit_arrays=lambda a: a.update(
        {"dem/pi": a["dem/pi"] + 10 ** 6})), capsys, "outside")
    _refused(tmp_path, path, _redump(blob, edit_arrays=lambda a: a.update(
        {"net/ni": a["net/ni"] - 10 ** 6})), capsys, "outside")
    _refused(tmp_path, path, _redump(blob, lambda h: h["sim"].pop("dem")), capsys, "holds no DEM at t =")
    _refused(tmp_path, path, _redump(blob, lambda h: h["extra"].pop("run")), capsys,
             "run schedule")
    _refused(tmp_path, path, _redump(blob, lambda h: h["sim"].update(solves="many")), capsys,
             "solves")
    # numbers of the right type but not finite: the clock would never reach an end time, a
    # NaN electrode value would reach every later solve (checked by value, not only by type)
    _refused(tmp_path, path, _redump(blob, lambda h: h["sim"].update(time=math.nan)), capsys,
             "sim.time = nan: the Simulation's time [s] is not a finite number >= 0")
    _refused(tmp_path, path, _redump(blob, lambda h: h["sim"]["values"].__setitem__(1, math.inf)),
             capsys, "sim.values[1] = inf: the value of electrode 'lid' is not a finite number")


def test_a_refused_state_leaves_the_simulation_as_it_was(saved):
    path, blob = saved
    sim = Simulation(parse_scene(path.read_text()))
    sim.advance(0.001)
    x, t = sim.dem.positions(), sim.time
    bad = _redump(blob, edit_arrays=lambda a: a.update({"net/wm": a["net/wm"] + 99}))
    with pytest.raises(state_file.StateError, match="outside"):
        sim.set_state(bad, source="x.granucond")
    assert sim.time == t and np.array_equal(sim.dem.positions(), x) and not sim.resumed


def test_no_pickle_in_the_package_or_the_fmu():
    root = Path(__file__).resolve().parents[2]
    for where in ("granucond_fmu", "fmu_src"):
        for p in (root / where).rglob("*.py"):
            text = p.read_text(encoding="utf-8")
            assert "import pickle" not in text and "pickle.load" not in text, p


# --- atomic writes ---------------------------------------------------------------------------------
def test_full_disk_keeps_the_last_good_restart_file(tmp_path, monkeypatch, capsys):
    """A restart write that fails (ENOSPC) leaves the last good restart file, removes the
    temporary file and stops with one line, exit 2; the probes rows already written stay.
    Before: a 0-byte restart.tmp and a traceback."""
    path = write_scene(tmp_path, extra="")
    text = path.read_text().replace("[simulation]\n", "[simulation]\nrestart_interval = 0.002\n", 1)
    path.write_text(text)
    out = tmp_path / "out"
    real = os.fsync
    calls = []

    def fsync(fd):
        calls.append(fd)
        if len(calls) >= 3:  # the restart files' fsyncs: the third (at 0.006 s) fails
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd)

    monkeypatch.setattr(io_files.os, "fsync", fsync)
    code = cli_main(["run", str(path), "--out", str(out), "--quiet", "--no-plot"])
    err = capsys.readouterr().err
    assert code == 2 and "No space left on device" in err and "last good restart" in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in out.iterdir() if "tmp" in p.name) == []
    sim = Simulation(parse_scene(text))
    extra = resume(sim, out / "restart.granucond")  # the last good one
    assert sim.time == pytest.approx(0.004, abs=sim.dem.dt)
    rows = (out / "probes.csv").read_text().splitlines()
    assert len(rows) - 1 >= extra["run"]["rows"] == 3


# --- a static scene ------------------------------------------------------------------------------
def test_run_of_a_static_scene(tmp_path, capsys):
    """`granucond run` of a scene without [simulation] runs it as the static bed it is: one row,
    one frame, a restart file and a summary. Before: ValueError: total_time must be a positive
    number."""
    scene = gallery.write_static_bed(tmp_path / "bed")
    out = tmp_path / "out"
    assert cli_main(["run", str(scene), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "static bed (no DEM steps)" in printed
    rows = (out / "probes.csv").read_text().splitlines()
    assert len(rows) == 2 and float(rows[1].split(",")[0]) == 0.0
    assert len(PVDSeries(out / "particles.pvd").read()) == 1
    # and it continues (nothing left to do) without a second row
    assert cli_main(["run", str(scene), "--restart", str(out / "restart.granucond"),
                     "--quiet"]) == 0
    assert (out / "probes.csv").read_text().splitlines() == rows


# --- the FMU's serialized state -------------------------------------------------------------------
def test_fmu_refuses_bad_states_without_dying(static_bed_toml, static_bed_fmu, tmp_path):
    pytest.importorskip("fmpy")
    from fmpy.fmi1 import FMICallException

    from tests.support import testing

    scene = static_bed_toml
    bed = testing.Slave(static_bed_fmu)
    try:
        bed.init(scene_file=str(scene))
        bed.step(1e-3)
        blob = bed.fmu.serializeFMUstate(bed.fmu.getFMUstate())
        assert bytes(blob)[:2] == b"PK"  # an .npz, not a pickle
        header, _ = state_file.loads(bytes(blob))
        assert "fmu" in header["extra"]
        before = bed.reals()

        class Evil:
            def __reduce__(self):
                return (os.system, (f"touch {tmp_path / 'pwned'}",))

        for bad in (bytes(blob)[:100], pickle.dumps(Evil()), b"\x00" * 64,
                    _redump(bytes(blob), lambda h: h.update(scene="0" * 64))):
            n = len(bed.errors())
            st = bed.fmu.deSerializeFMUstate(bad)
            try:
                bed.fmu.setFMUstate(st)
                status = 0
            except FMICallException as e:
                status = e.status
            bed.fmu.freeFMUstate(st)
            assert status in (0, 3)  # logged, or fmi2Error: never fatal
            assert len(bed.errors()) == n + 1 and "refused" in bed.errors()[-1]
        assert not (tmp_path / "pwned").exists()
        assert bed.reals() == before or all(
            a == b or (a != a and b != b) for a, b in zip(bed.reals().values(), before.values()))
        bed.step(1e-3)  # still alive and stepping
    finally:
        bed.close()


def test_state_of_a_moving_scene_solved_before_its_dem(saved):
    """`solve()` of a moving scene at t = 0 leaves the DEM to `advance`: its state restores and
    continues as the original does (a state without a DEM is refused only at t > 0)."""
    path, _ = saved
    a = Simulation(parse_scene(path.read_text()))
    a.solve()
    b = Simulation(parse_scene(path.read_text()))
    b.set_state(a.get_state())
    a.advance(0.001)
    b.advance(0.001)
    assert np.array_equal(a.dem.positions(), b.dem.positions()) and a.solves == b.solves
    assert np.array_equal(a.temperatures(), b.temperatures())


def test_probe_times_are_the_grid_without_rounding_noise(tmp_path):
    """probes.csv's `time` column holds the output grid k * output_interval as a user reads it
    (0.0015, not the product's 0.0014999999999999998): at most 15 significant digits, within one
    unit in the 15th digit of k * dt, and a row at the end time."""
    import csv

    dt_out = 0.0003
    scene = write_scene(tmp_path, duration=0.006, output_interval=dt_out, vtk_interval=0.003)
    run_folder(scene, tmp_path / "out")
    with open(tmp_path / "out" / "probes.csv", newline="") as fh:
        times = [row["time"] for row in csv.DictReader(fh)]
    assert len(times) == 21
    for k, text in enumerate(times):
        t = float(text)
        assert text == repr(float(f"{k * dt_out:.15g}")), (k, text)
        # 15 significant digits round by <= 5e-16 relative, k dt_out once by EPS/2 (1.1e-16)
        assert abs(t - k * dt_out) <= 1e-15 * max(t, dt_out)
    assert float(times[-1]) == 0.006


def test_scene_hash_leaves_out_settings_at_their_default():
    """A key added later at its default keeps the hash of files saved before it; any other value
    of it changes the hash."""
    import dataclasses

    from granucond_fmu.io.state_file import scene_hash

    @dataclasses.dataclass
    class Old:
        a: float = 1.0

    @dataclasses.dataclass
    class New:
        a: float = 1.0
        added: float | None = None
        tol: float = 1e-3

    # scene_hash takes any dataclass: these stand for a scene section before and after a key
    assert scene_hash(Old(a=2.0)) == scene_hash(New(a=2.0))
    assert scene_hash(Old(a=2.0)) != scene_hash(New(a=2.0, added=0.5))
    assert scene_hash(Old(a=2.0)) != scene_hash(New(a=2.0, tol=2e-3))
    # 1 (int) is not the float default 1.0 of `a`: kept, so the hash sees the type change too
    assert scene_hash(New(a=1)) != scene_hash(New())
