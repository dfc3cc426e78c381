"""`granucond run` end to end: probes.csv, the VTK series and the restart file read back and
continued, and Ctrl-C from outside stopping cleanly after writing what was computed (moved from
tests/simulation/test_simulation.py with the run loop's move to simulation/run_loop.py)."""

import csv

import numpy as np
import pytest

from granucond_fmu.cli import main as cli_main
from granucond_fmu.io.vtk import read_vtp
from granucond_fmu.scene import parse_scene
from granucond_fmu.simulation import Simulation
from granucond_fmu.simulation.run_loop import resume

from tests.support import SERVO, scene_text


def scene(duration=0.01, lid_z=0.0037, lid_motion="", conductivity="", extra=""):
    return parse_scene(scene_text(duration, lid_z, lid_motion, conductivity, extra))


def test_end_to_end_run_writes_probes_vtk_restart_and_continues(tmp_path):
    text = scene_text(duration=0.006, lid_motion=SERVO)
    path = tmp_path / "scene.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert cli_main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader(open(out / "probes.csv")))
    cols = rows[0].keys()
    for c in ("time", "floor.voltage", "floor.current", "lid.voltage", "lid.current", "lid.fx",
              "lid.fy", "lid.fz", "lid.z", "electric_resistance", "joule_power",
              "temperature_mean", "temperature_max", "solves"):
        assert c in cols, c
    times = [float(r["time"]) for r in rows]
    # the clock after n DEM steps rounds by <= n eps/4 relative (a running sum); approx's 1e-6
    # is far above it and far below a row a step off
    assert times[0] == 0.0 and times[-1] == pytest.approx(0.006) and len(rows) == 4
    last = rows[-1]
    # the lid current balances the floor current; R = dV / I
    I = float(last["lid.current"])
    # Tellegen's two-electrode current is +-I by construction and R a rounding of dV / I;
    # probes.csv writes repr (exact): 1e-9 catches a current of another row
    assert I > 0 and float(last["floor.current"]) == pytest.approx(-I, rel=1e-9)
    assert float(last["electric_resistance"]) == pytest.approx(0.01 / I, rel=1e-9)
    assert (out / "particles.pvd").is_file() and (out / "run.png").is_file()
    frame = sorted((out / "vtk").glob("particles_*.vtp"))[-1]
    d = read_vtp(frame)
    assert d["points"].shape == (64, 3)
    assert {"conductivity_potential", "temperature", "velocity", "radius",
            "electricHeating"} <= set(d["point_data"])
    pot = d["point_data"]["conductivity_potential"]
    assert np.nanmax(pot) <= 0.01 + 1e-12 and np.nanmin(pot) >= -1e-12
    wc = read_vtp(sorted((out / "vtk").glob("wall_contacts_*.vtp"))[-1])
    assert "electricConductance" in wc["cell_data"]
    # continue from the restart file to a longer end: the first rows are kept
    path.write_text(text.replace("duration = 0.006", "duration = 0.01"))
    assert cli_main(["run", str(path), "--out", str(out), "--quiet", "--restart",
                     str(out / "restart.granucond")]) == 0
    rows2 = list(csv.DictReader(open(out / "probes.csv")))
    assert float(rows2[-1]["time"]) == pytest.approx(0.01)  # the clock's rounding, as above
    assert rows2[: len(rows)] == rows


def test_ctrl_c_stops_cleanly_after_writing_what_was_computed(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    text = scene_text(duration=10.0, lid_motion=SERVO)
    path = tmp_path / "scene.toml"
    path.write_text(text)
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "granucond_fmu.cli", "run", str(path), "--out",
                          str(out), "--no-plot"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    # wait until the run has written its first rows (header + 3), then interrupt it; the wait
    # allows a cold numba cache compiling under a loaded machine (60 s quiet, minutes loaded)
    deadline = time.time() + 900
    written = 0
    while time.time() < deadline and p.poll() is None:
        if (out / "probes.csv").exists():
            written = len((out / "probes.csv").read_text().splitlines())
            if written > 3:
                break
        time.sleep(0.2)
    assert written > 3, f"the run wrote {written} probes.csv lines before the deadline"
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted at t =" in stderr
    rows = list(csv.DictReader(open(out / "probes.csv")))
    assert len(rows) >= 4 and float(rows[-1]["time"]) < 10.0
    # the restart file holds the state at the interruption: it continues from there
    sim = Simulation(scene(duration=10.0, lid_motion=SERVO))
    resume(sim, out / "restart.granucond")
    assert sim.time == pytest.approx(float(rows[-1]["time"]), abs=sim.dem.dt)
    assert "interrupted" in stdout
