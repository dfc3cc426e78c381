"""One MPI per process, everywhere: Open MPI's launcher is found although MPICH's hydra `mpirun`
(the lammps extra's) comes first on PATH; `granucond bench electrics --ranks 2` runs petsc on two
Open MPI ranks from such a PATH and an inherited MPI4PY_MPIABI=mpich; solver petsc is refused in one
line in a process that holds LAMMPS (MPICH) or mpi4py on MPICH, through the Python API.

LAMMPS and PETSc are loaded only in child processes, never in the pytest process (see
tests/dem/test_lammps_engine.py). Without the extras the tests skip with the install command."""

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from granucond_fmu.errors import MPI_CONFLICT
from granucond_fmu.solvers import petsc, petsc_mpi

ROOT = Path(__file__).resolve().parents[2]
OPENMPI = petsc_mpi.openmpi_launcher()

HYDRA_VERSION = "HYDRA build details:\n    Version:                                 5.0.2\n"


def _fake_launcher(folder: Path, name: str, says: str) -> Path:
    """An executable `name` in `folder` whose --version prints `says` (a stand-in launcher)."""
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(f"#!/bin/sh\ncat <<'EOF'\n{says}EOF\n")
    p.chmod(p.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return p


def test_openmpi_launcher_passes_over_mpichs_mpirun_first_on_path(tmp_path):
    if OPENMPI is None:
        pytest.skip(f"needs Open MPI's mpirun: {petsc_mpi.OPENMPI_INSTALL}")
    hydra = tmp_path / "hydra"
    for name in ("mpirun", "mpiexec"):
        _fake_launcher(hydra, name, HYDRA_VERSION)
    assert not petsc_mpi.is_openmpi_launcher(str(hydra / "mpirun"))
    path = os.pathsep.join([str(hydra), os.environ.get("PATH", "")])
    found = petsc_mpi.openmpi_launcher(path)
    assert found is not None and not found.startswith(str(hydra))
    assert petsc_mpi.is_openmpi_launcher(found)
    # an `mpirun.openmpi` that says it is Open MPI's is taken before anything else on the path
    ompi = _fake_launcher(tmp_path / "ompi", "mpirun.openmpi", "mpirun (Open MPI) 4.1.4\n")
    path = os.pathsep.join([str(hydra), str(tmp_path / "ompi"), os.environ.get("PATH", "")])
    assert petsc_mpi.openmpi_launcher(path) == str(ompi)
    # one that is MPICH's under that name is passed over
    _fake_launcher(tmp_path / "ompi", "mpirun.openmpi", HYDRA_VERSION)
    found = petsc_mpi.openmpi_launcher(path)
    assert found != str(ompi) and petsc_mpi.is_openmpi_launcher(found)


@pytest.mark.skipif(not (petsc.installed() and OPENMPI),
                    reason=f"needs petsc4py and Open MPI's mpirun: {petsc.INSTALL}")
def test_bench_electrics_runs_petsc_on_two_open_mpi_ranks_with_mpich_first(tmp_path,
                                                                         monkeypatch):
    from granucond_fmu.bench import electrics

    hydra = tmp_path / "hydra"
    for name in ("mpirun", "mpiexec"):
        _fake_launcher(hydra, name, HYDRA_VERSION)
    # as after the lammps extra: MPICH's launcher first on PATH, and MPI4PY_MPIABI=mpich as a
    # process that loaded LAMMPS leaves it to its children
    monkeypatch.setenv("PATH", os.pathsep.join([str(hydra), os.environ.get("PATH", "")]))
    monkeypatch.setenv("MPI4PY_MPIABI", "mpich")
    lines = []
    tol = 1e-7  # the solver's stopping tolerance, a setting; row["error"] is certified to it
    out = electrics.run(2000, "petsc", tol=tol, ranks=(2,), warm_up=False,
                        log=lambda *a: lines.append(" ".join(map(str, a))))
    row = out["solvers"]["petsc_2_ranks"]
    assert "setup_seconds" in row, "\n".join(lines)
    # two ranks of one MPI_COMM_WORLD (not two worlds of one), each with its own peak
    assert row["ranks"] == 2 and len(row["rank_peaks_gb"]) == 2
    assert row["converged"]
    # against the direct solve of the same bed, on a 1 V span
    assert out["reference"].startswith("direct") and row["error"] <= tol


def _child(code: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("MPI4PY_MPIABI", None)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          timeout=300, check=False)


# a small bed solved with solver petsc through Simulation (the Python API; the FMU's path) after
# `{before}`; prints the refusal and whether petsc4py got loaded
_AFTER = """
import sys
{before}
from granucond_fmu import gallery
from granucond_fmu.errors import SetupError
from granucond_fmu.simulation import Simulation

scene = gallery.fcc_bed(200, seed=3)
scene.conductivity.solver = "petsc"
try:
    Simulation(scene).solve()
    print("SOLVED")
except SetupError as e:
    print("REFUSED " + str(e))
print("PETSC_LOADED", "petsc4py.PETSc" in sys.modules)
"""


def _outcome(p: subprocess.CompletedProcess) -> list[str]:
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-4000:]
    skip = [ln for ln in p.stdout.splitlines() if ln.startswith("SKIP ")]
    if skip:
        pytest.skip(skip[0][5:])
    return [ln for ln in p.stdout.splitlines() if ln.startswith(("REFUSED", "SOLVED", "PETSC_"))]


def test_solver_petsc_after_lammps_is_refused_in_one_line():
    before = ("from granucond_fmu.dem import lammps_runtime\n"
              "why = lammps_runtime.available()\n"
              "if why is not None:\n    print('SKIP ' + why)\n    sys.exit(0)\n")
    got = _outcome(_child(_AFTER.format(before=before)))
    assert got == ["REFUSED solver 'petsc' after engine 'lammps' in one process: "
                   + MPI_CONFLICT, "PETSC_LOADED False"]


def test_solver_petsc_beside_mpi4py_on_mpich_is_refused_in_one_line():
    # mpi4py on MPICH as lammps_runtime.load gets it (MPICH's libmpi opened first), without LAMMPS
    before = ("import ctypes, os\n"
              "from granucond_fmu.dem import lammps_runtime\n"
              "libs = [p for p in lammps_runtime.libmpi_candidates() if p.is_file()]\n"
              "if not libs:\n    print('SKIP no MPICH libmpi.so.12: ' + lammps_runtime.INSTALL)\n"
              "    sys.exit(0)\n"
              "import importlib.util\n"
              "if importlib.util.find_spec('mpi4py') is None:\n"
              "    print('SKIP no mpi4py: ' + lammps_runtime.INSTALL)\n    sys.exit(0)\n"
              "ctypes.CDLL(str(libs[0]), mode=ctypes.RTLD_GLOBAL)\n"
              "os.environ['MPI4PY_MPIABI'] = 'mpich'\n"
              "from mpi4py import MPI\n"
              "assert 'MPICH' in MPI.Get_library_version()\n")
    got = _outcome(_child(_AFTER.format(before=before)))
    assert len(got) == 2 and got[1] == "PETSC_LOADED False"
    assert got[0].startswith("REFUSED solver 'petsc' in a process whose MPI is mpi4py on MPICH")
    assert "use solver 'cg_amg' or 'direct' here" in got[0]
