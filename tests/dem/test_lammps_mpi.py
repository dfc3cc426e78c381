"""LAMMPS over MPI (dem/lammps_mpi.py): `mpiexec -np 2` of a Handle driven from rank 0 gives the
same gathered positions as one process; a failure on rank 0 ends every rank, non-zero, without a
hang; `granucond run` under mpiexec refuses the built-in engine with one line, and with
engine = "lammps" gives the bed resistance of the one-process run.

Without the lammps extra every test skips with the install command as the reason."""

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granucond_fmu.dem import lammps_runtime
from granucond_fmu.errors import MPI_CONFLICT

ROOT = Path(__file__).resolve().parents[2]


def _reason() -> str | None:
    """lammps_runtime.available() asked in a child process: loading LAMMPS here would put mpi4py
    (MPICH) into the test process, which test_fmu.py's check that the FMU keeps MPI out of its
    host, and solver petsc's Open MPI, would then meet (every LAMMPS test here runs in a child)."""
    code = "from granucond_fmu.dem import lammps_runtime as l; print(repr(l.available()))"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)), check=False)
    lines = p.stdout.strip().splitlines()
    if p.returncode != 0 or not lines:
        return f"LAMMPS does not load ({(p.stderr.strip().splitlines() or ['?'])[-1]}): " \
               f"{lammps_runtime.INSTALL}"
    return None if lines[-1] == "None" else lines[-1].strip("'\"")


REASON = _reason()
MPIEXEC = lammps_runtime.mpiexec()
needs_lammps = pytest.mark.skipif(REASON is not None, reason=str(REASON))
needs_mpiexec = pytest.mark.skipif(REASON is not None or MPIEXEC is None,
                                   reason=f"needs LAMMPS and MPICH's mpiexec: "
                                          f"{lammps_runtime.INSTALL}")
TIMEOUT = 120  # s: a hung rank fails the test instead of stalling the suite

# 243 spheres of d = 1 mm on a simple cubic lattice 1.1 mm apart (3 layers of 9 x 9, z = 1.1-3.3 mm)
# in a 9.9 x 9.9 mm box periodic in
# x and y, thrown down onto a floor at z = 0 at 0.2-0.4 m/s with a per-atom sideways velocity: the
# layers collide with the floor and with each other, across the ranks' boundary; the
# contact law of the anchor (Hertz/material E = 1e8 Pa, Tsuji e = 0.5, Mindlin mu = 0.5)
SETUP = [
    "units si", "atom_style sphere", "atom_modify map array", "boundary p p f", "newton off",
    "comm_modify vel yes", "region box block 0 0.0099 0 0.0099 0 0.006", "create_box 1 box",
    # one by one, in this order: the atom ids are then those of every decomposition (create_atoms
    # on a lattice numbers the atoms rank by rank)
    *((f"create_atoms 1 single {1.1e-3 * (i + 0.5)!r} {1.1e-3 * (j + 0.5)!r} "
       f"{1.1e-3 * (k + 1)!r} units box") for k in range(3) for j in range(9) for i in range(9)),
    "set type 1 diameter 0.001", "set type 1 density 8900",
    "variable vx atom 0.05*sin(12.9898*id)", "variable vy atom 0.05*cos(78.233*id)",
    "variable vz atom -0.3+0.1*sin(4.1414*id)", "velocity all set v_vx v_vy v_vz",
    "pair_style granular",
    "pair_coeff * * hertz/material 1e8 0.5 0.3 tangential mindlin NULL 1.0 0.5 damping tsuji",
    "fix grav all gravity 9.81 vector 0 0 -1", "fix integ all nve/sphere",
    ("fix floor all wall/gran granular hertz/material 1e8 0.5 0.3 tangential mindlin NULL 1.0 "
     "0.5 damping tsuji zplane 0.0 NULL"),
    "neighbor 1e-4 bin", "neigh_modify delay 0 every 1 check yes", "timestep 1e-6",
    "compute ke all ke",
]
STEPS = 4000  # 4 ms: every sphere of the bottom layer has hit the floor, the layers each other
POS_TOL = 1e-9  # [m] = 1e-6 of a diameter: only the order of the force sums differs between ranks


def drive(out: str, fail: str = "") -> int:
    """Rank 0's program (also the one-process reference): the small granular run through a
    Handle, its gathered positions and radii and KE saved to `out` (.npz). fail = "python":
    raise after the first chunk; "lammps": send LAMMPS a wrong command there."""
    h = lammps_runtime.Handle(log=out + ".log")
    h.commands(SETUP)
    h.command(f"run {STEPS // 2}")
    if fail == "python":
        raise RuntimeError("rank 0 fails on purpose")
    if fail == "lammps":
        h.command("fix nonsense all no_such_fix_style")
    h.command(f"run {STEPS // 2}")
    np.savez(out, x=h.gather("x", 3), r=h.gather("radius", 1), v=h.gather("v", 3),
             ke=h.compute_global("ke"), natoms=h.natoms())
    h.close()
    return 0


def child_main(out, fail, distributed):
    """What each child process of CHILD runs: drive() on one rank, or under
    lammps_mpi.run_distributed on several; exits with its status."""
    from granucond_fmu.dem import lammps_mpi

    def fn():
        return drive(out, fail)

    sys.exit(lammps_mpi.run_distributed(fn) if distributed else fn())


CHILD = ("import sys; sys.path.insert(0, {root!r}); import tests.dem.test_lammps_mpi as t; "
         "t.child_main({out!r}, {fail!r}, {dist!r})")


def run_child(out, ranks: int, fail: str = "") -> subprocess.CompletedProcess:
    code = CHILD.format(root=str(ROOT), out=str(out), fail=fail, dist=ranks > 1)
    cmd = [sys.executable, "-c", code]
    if ranks > 1:
        cmd = [MPIEXEC, "-np", str(ranks)] + cmd
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return run_bounded(cmd, env)


def run_bounded(cmd, env, timeout=TIMEOUT) -> subprocess.CompletedProcess:
    """cmd in its own process group, killed whole after `timeout` s (then pytest.fail): killing
    mpiexec alone would leave its ranks holding the pipes, and the test waiting on them."""
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         start_new_session=True)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        pytest.fail(f"{' '.join(cmd[:4])} ... hung for {timeout} s (killed): {err[-2000:]}")
    return subprocess.CompletedProcess(cmd, p.returncode, out, err)


@needs_mpiexec
def test_two_ranks_gather_the_positions_of_one_rank(tmp_path):
    one, two = tmp_path / "one.npz", tmp_path / "two.npz"
    r1 = run_child(one, 1)
    assert r1.returncode == 0, r1.stderr
    r2 = run_child(two, 2)
    assert r2.returncode == 0, r2.stderr
    # LAMMPS split the box over two ranks (its log, written by rank 0)
    log = Path(str(two) + ".log").read_text()
    assert re.search(r"(2 by 1|1 by 2) by 1 MPI processor grid", log)
    assert "on 2 procs for 2000 steps" in log
    assert "on 1 procs for 2000 steps" in Path(str(one) + ".log").read_text()
    a, b = np.load(one), np.load(two)
    assert int(a["natoms"]) == int(b["natoms"]) == 243
    # the bed fell (mean height from 2.2 mm) and none went through the floor (overlap < 5 % of r)
    assert a["x"][:, 2].mean() < 2.2e-3 - 5e-4 and a["x"][:, 2].min() > 0.95 * 5e-4
    assert np.array_equal(a["r"], b["r"]) and np.all(a["r"] == 5e-4)
    d = a["x"] - b["x"]
    d[:, :2] -= 0.0099 * np.round(d[:, :2] / 0.0099)  # a sphere on the periodic seam may wrap
    assert np.max(np.abs(d)) <= POS_TOL
    # Only the order of the force sums can differ between the ranks (here they did not: positions
    # and velocities came out equal). A rounding-level difference grows through the 4 ms of
    # collisions chaotically, which no rounding analysis bounds, so the bounds sit far below what
    # a decomposition error gives (a sphere lost or doubled at the seam, a ghost's force missing:
    # O(r) in a position, O(0.3 m/s) in a velocity) and far above rounding: 1e-6 of a diameter
    # (POS_TOL) and of the largest speed. KE is a sum of 243 positive terms reduced over the
    # ranks, 244 eps/2 = 2.7e-14 of it when the states agree (8e-16 seen); 1e-8 is tighter than
    # the velocities' bound implies (2e-6): it holds while the states agree, as they do here.
    assert np.max(np.abs(a["v"] - b["v"])) <= 1e-6 * np.max(np.abs(a["v"]))
    assert abs(float(a["ke"]) - float(b["ke"])) <= 1e-8 * float(a["ke"])


@needs_mpiexec
@pytest.mark.parametrize("fail", ["python", "lammps"])
def test_a_failure_on_rank_0_ends_every_rank_without_a_hang(tmp_path, fail):
    out = tmp_path / "f.npz"
    run = run_child(out, 2, fail)  # a hang fails after TIMEOUT
    assert run.returncode != 0
    expect = ("rank 0 fails on purpose" if fail == "python"
              else "LAMMPS refused 'fix nonsense all no_such_fix_style'")
    assert expect in run.stderr
    assert not out.exists()  # nothing after the failure ran
    # the follower was released by rank 0's exit message, not killed by mpiexec (which ends the
    # others when one rank exits non-zero; after a zero exit it would wait for them for ever)
    assert "BAD TERMINATION" not in run.stdout + run.stderr
    # both ranks got past the first chunk and were released together
    assert "on 2 procs for 2000 steps" in Path(str(out) + ".log").read_text()


@needs_mpiexec
def test_run_under_mpiexec_refuses_the_built_in_engine_in_one_line(tmp_path):
    scene = tmp_path / "die.toml"  # the default die, whose [simulation] names no engine
    scene.write_text((ROOT / "granucond_fmu" / "data" / "default_scene.toml").read_text())
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    run = run_bounded([MPIEXEC, "-np", "2", sys.executable, "-m", "granucond_fmu.cli", "run",
                       str(scene), "--out", str(tmp_path / "out")], env)
    assert run.returncode == 2  # both ranks exit with the CLI's code for a refused scene
    lines = [s for s in run.stderr.splitlines() if s.strip()]
    expect = ("granucond: error: granucond run under mpiexec with 2 ranks: [simulation] engine = "
              "'granucond' runs in one process (numba threads); set engine = \"lammps\" in "
              f"{scene} to run LAMMPS on the ranks, or run without mpiexec")
    assert lines == [expect]
    assert not (tmp_path / "out").exists()


def die_text(duration: float) -> str:
    """The 64-sphere box die of tests/simulation/test_simulation.py (copper softened to E = 1 MPa, poured
    under a lid pressed by a servo to 0.5 N, 10 mV, heating and heat transfer) with engine
    lammps."""
    from granucond_fmu.gallery import poured_box_toml, servo_motion_toml

    text = poured_box_toml(
        n=64, radius_min=0.45e-3, radius_max=0.45e-3, insert_half_width=0.002, insert_height=0.004,
        die_half_width=0.0021, die_height=0.01, lid_z=0.0037, lid_size=0.0042, lid_voltage=0.01,
        lid_motion=servo_motion_toml(target_force=0.5, max_velocity=0.05), duration=duration,
        seed=3, output_interval=0.002, vtk_interval=0.004, material="cu", thermal=True, beta=1.0,
        floor_temperature=293.15, heating=True, heat_interval=10)
    assert "[simulation]\n" in text
    return text.replace("[simulation]\n", '[simulation]\nengine = "lammps"\n')


def _probes(out: Path) -> dict:
    rows = np.genfromtxt(out / "probes.csv", delimiter=",", names=True)
    return {k: rows[k] for k in rows.dtype.names}


R_TOL = 1e-6  # relative, on R_bed: the two runs differ only in the order of LAMMPS's sums


@needs_mpiexec
def test_granucond_run_on_two_ranks_gives_the_bed_resistance_of_one(tmp_path):
    scene = tmp_path / "die.toml"
    scene.write_text(die_text(0.006))
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    cli = [sys.executable, "-m", "granucond_fmu.cli", "run", str(scene), "--quiet", "--no-plot"]
    one = run_bounded(cli + ["--out", str(tmp_path / "one")], env)
    assert one.returncode == 0, one.stderr
    two = run_bounded([MPIEXEC, "-np", "2", *cli, "--out", str(tmp_path / "two")], env)
    assert two.returncode == 0, two.stderr
    assert "granucond run: LAMMPS on 2 ranks (MPICH)" in two.stderr
    a, b = _probes(tmp_path / "one"), _probes(tmp_path / "two")
    assert np.array_equal(a["time"], b["time"]) and len(a["time"]) == 4  # 0, 2, 4, 6 ms
    Ra, Rb = a["electric_resistance"], b["electric_resistance"]
    ok = np.isfinite(Ra)
    assert ok[-1] and np.array_equal(ok, np.isfinite(Rb))  # the lid touches the bed by the end
    assert np.max(np.abs(Rb[ok] / Ra[ok] - 1.0)) <= R_TOL
    # the servo pressed the lid down and the bed carries its force, alike on both
    assert b["lidz"][-1] < 0.0037 and b["lidfz"][-1] > 0.02
    assert abs(b["lidfz"][-1] - a["lidfz"][-1]) <= 1e-6 * abs(a["lidfz"][-1])
    # only rank 0 wrote: one probes.csv, no second copy of any output
    assert sorted(p.name for p in (tmp_path / "two").iterdir()) == sorted(
        p.name for p in (tmp_path / "one").iterdir())


def test_engine_lammps_with_solver_petsc_is_refused_in_one_line(tmp_path, capsys):
    from granucond_fmu.cli import main

    scene = tmp_path / "die.toml"
    text = die_text(0.002).replace("[enable_electrical_conductivity]\n",
                                   '[enable_electrical_conductivity]\nsolver = "petsc"\n')
    assert 'solver = "petsc"' in text
    scene.write_text(text)
    assert main(["run", str(scene), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    expect = (f"granucond: error: {scene}: solver = 'petsc' with engine = 'lammps': "
              f"{MPI_CONFLICT}")
    assert err == [expect]
    assert not (tmp_path / "out").exists()  # refused before anything ran


@needs_mpiexec
def test_solve_under_mpichs_mpiexec_is_refused_naming_open_mpis_launcher(tmp_path):
    from granucond_fmu.solvers import petsc

    if not petsc.installed():
        pytest.skip(f"needs petsc4py (the `mpi` extra): {petsc.INSTALL}")
    from tests.solvers.test_petsc import write_bed

    scene = write_bed(tmp_path / "bed", contrast=1e3)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    run = run_bounded([MPIEXEC, "-np", "2", sys.executable, "-m", "granucond_fmu.cli", "solve",
                       str(scene), "--solver", "petsc", "--out", str(tmp_path / "out")], env)
    # PETSc (Open MPI) sees one rank under MPICH's launcher: not two serial copies of the solve
    assert run.returncode == 2
    lines = [s for s in run.stderr.splitlines() if s.strip()]
    assert len(lines) == 1 and "PETSc's MPI sees 1" in lines[0] and "mpirun.openmpi" in lines[0]
    assert not (tmp_path / "out").exists()
