"""Solver `petsc` (PETSc CG + hypre BoomerAMG through petsc4py): serial against the direct solve and
cg_amg on the validation cases (a 1e12 contrast, floating clusters, a current electrode, a
zero-current probe), the seed's keys passed through, an unconverged solve refused naming them,
`mpirun -np 2 granucond solve` against the serial answers, and the default path loading no MPI.

Without the `mpi` extra the PETSc tests skip with the install command as the reason."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the top-level validation/ package

from granucond_fmu import gallery
from granucond_fmu.cli import main
from granucond_fmu.electrics.system import ElectricSystem
from granucond_fmu.errors import SolverError
from granucond_fmu.simulation import Simulation
from granucond_fmu.solvers import petsc
from granucond_fmu.solvers.petsc_mpi import openmpi_launcher
from validation import cases

needs_petsc = pytest.mark.skipif(not petsc.installed(),
                                 reason=f"needs petsc4py (the `mpi` extra): {petsc.INSTALL}")


# Open MPI's mpirun, never the first `mpirun` on PATH (with the lammps extra: MPICH's hydra)
MPIRUN = openmpi_launcher()
needs_mpirun = pytest.mark.skipif(not (petsc.installed() and MPIRUN),
                                  reason="needs Open MPI's mpirun (apt-get install -y openmpi-bin) "
                                         f"and petsc4py: {petsc.INSTALL}")
# the stop: petsc (as cg_amg) stops at max|z| <= TOL/3 of the span, and z underestimates the
# error 2.5-2.8x (docs/solvers.md): each potential within TOL of the span
TOL = 1e-9


def _case_builders():
    return {
        "contrast 1e12": lambda: cases.settled(400, contrast=1e12),
        "floating clusters": cases.floating,
        "lid current": lambda: cases.settled(400, lid_current=1e-3),
        "zero-current probe": lambda: cases.bed_with_zero_current_probe(300),
        "grid 6 decades": lambda: cases.grid2d(40, 40, decades=6),
    }


@needs_petsc
@pytest.mark.parametrize("which", list(_case_builders()))
def test_serial_petsc_equals_direct_and_cg_amg_within_the_tolerance(which):
    case = _case_builders()[which]()
    st = {}
    for name in ("direct", "cg_amg", "petsc"):
        system = ElectricSystem(case.net, case.kinds, solver=name, tol=TOL)
        st[name] = system.solve(case.values)
    p, d, a = st["petsc"], st["direct"], st["cg_amg"]
    assert p.method == "petsc" and p.converged
    floating = np.isnan(d.potential)
    assert np.array_equal(np.isnan(p.potential), floating)  # floating clusters stay NaN
    g = ~floating
    # the stated tolerance: hypre_convergence_tolerance of the span, on every potential
    assert np.max(np.abs(p.potential[g] - d.potential[g])) <= TOL * d.span
    assert np.max(np.abs(p.potential[g] - a.potential[g])) <= 2 * TOL * d.span
    assert np.allclose(p.mesh_voltage, d.mesh_voltage, rtol=0, atol=TOL * d.span, equal_nan=True)
    i_ref = np.max(np.abs(d.mesh_current))
    assert np.max(np.abs(p.mesh_current - d.mesh_current)) <= 10 * TOL * i_ref
    # the certification every solver gets: edge-sum residual, current and power balance
    assert p.residual <= TOL and p.error_estimate <= TOL
    assert p.current_balance <= 10 * TOL and p.power_balance <= 10 * TOL


@needs_petsc
def test_the_seeds_tolerance_reaches_petsc_and_decides_its_accuracy():
    case = cases.settled(400, contrast=1e6)
    ref = ElectricSystem(case.net, case.kinds, solver="direct").solve(case.values)
    g = np.isfinite(ref.potential)
    its = {}
    for tol in (1e-4, 1e-10):
        st = ElectricSystem(case.net, case.kinds, solver="petsc", tol=tol).solve(case.values)
        err = np.max(np.abs(st.potential[g] - ref.potential[g])) / ref.span
        assert err <= tol
        its[tol] = st.iterations
    assert its[1e-10] > its[1e-4] + 3


@needs_petsc
def test_unconverged_petsc_solve_is_refused_naming_the_keys():
    scene = gallery.fcc_bed(400, seed=3, contrast=1e12)
    scene.conductivity.solver = "petsc"
    scene.conductivity.hypre_max_iterations = 2
    scene.conductivity.hypre_convergence_tolerance = 1e-12
    with pytest.raises(SolverError, match=r"petsc did not reach hypre_convergence_tolerance = "
                                          r"1e-12 in hypre_max_iterations = 2") as e:
        Simulation(scene).solve()
    assert e.value.result is not None and e.value.result.method == "petsc"


def write_bed(folder, *, contrast=1e12, lid_current=None, n=400, tol=TOL) -> Path:
    """An FCC bed of about n spheres (gallery.fcc_bed; 500 for n = 400) of copper and a material of
    rho_Cu / contrast (30 %) between plates, plus a floating pair of spheres beside it, as
    scene.toml + particles.csv in `folder`; the lid at 1 V, or fed lid_current [A];
    hypre_convergence_tolerance = tol (benchmarks/petsc_ranks.py writes larger ones)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    sc = gallery.fcc_bed(n, seed=3, contrast=contrast)
    x, r = sc.particles.x, sc.particles.radius
    mats = np.asarray(sc.particles.material, dtype=object)
    r0 = float(r.max())
    side, yc, zc = x[:, 0].max() + 6 * r0, x[:, 1].mean(), x[:, 2].mean()
    x = np.vstack([x, [[side, yc, zc], [side + 1.99 * r0, yc, zc]]])
    r, mats = np.r_[r, r0, r0], np.r_[mats, ["copper", "copper"]]
    rows = "".join(f"{float(p[0])!r},{float(p[1])!r},{float(p[2])!r},{float(q)!r},{m}\n"
                   for p, q, m in zip(x, r, mats))
    (folder / "particles.csv").write_text("x,y,z,radius,material\n" + rows)
    text = "".join(f'[[material]]\nname = "{n}"\nspecificElectricalResistance = {rho!r}\n\n'
                   for n, rho in (("copper", 1.7e-8), ("b", 1.7e-8 / contrast)))
    text += "".join(f'[[material_interaction]]\nmaterials = ["{a}", "{b}"]\n'
                    "contactResistancePrefactor = 1.0\nelectricHeatingPrefactor = 1.0\n\n"
                    for a, b in (("copper", "copper"), ("copper", "b"), ("b", "b")))
    lid_bc = f"current = {lid_current!r}" if lid_current is not None else "voltage = 1.0"
    for mid, bc in (("floor", "voltage = 0.0"), ("lid", lid_bc)):
        t = sc.mesh_by_id(mid).triangles.reshape(-1, 3)
        c, s = (t.min(0) + t.max(0)) / 2, t.max(0) - t.min(0)
        text += (f'[[mesh]]\nid = "{mid}"\ntype = "plate"\n'
                 f"center = [{float(c[0])!r}, {float(c[1])!r}, {float(c[2])!r}]\n"
                 f'size = [{float(s[0])!r}, {float(s[1])!r}]\nmaterial = "copper"\n{bc}\n\n')
    text += ('[particles]\nfile = "particles.csv"\nmaterial = "copper"\n\n'
             '[enable_electrical_conductivity]\nid = "conductivity"\nmeshes = ["floor", "lid"]\n'
             f"hypre_convergence_tolerance = {tol!r}\n")
    (folder / "scene.toml").write_text(text)
    return folder / "scene.toml"


def _potentials(out) -> np.ndarray:
    return np.genfromtxt(Path(out) / "particles.csv", delimiter=",", names=True)[
        "conductivity_potential"]


def _serial(scene, solver, out, capsys) -> tuple[dict, np.ndarray]:
    capsys.readouterr()
    assert main(["solve", str(scene), "--solver", solver, "--json", "--out", str(out)]) == 0
    return json.loads(capsys.readouterr().out), _potentials(out)


def mpirun_solve(scene, out, ranks=2) -> subprocess.CompletedProcess:
    """Open MPI's `mpirun -np ranks granucond solve scene --solver petsc --json --out out` (as root
    too: Open MPI refuses root without the two variables, a cluster user needs neither)."""
    # MPI4PY_MPIABI=mpich, as a process that loaded LAMMPS (the lammps extra, MPICH) leaves it to
    # its children: solver petsc must still take Open MPI's build of mpi4py
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
               OMPI_MCA_rmaps_base_oversubscribe="1", MPI4PY_MPIABI="mpich")
    cmd = [MPIRUN, "--oversubscribe", "-np", str(ranks), sys.executable, "-m", "granucond_fmu.cli",
           "solve", str(scene), "--solver", "petsc", "--json", "--out", str(out)]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300,
                          check=False)


def _json_of(stdout: str) -> dict:
    # under mpirun rank 0's stdout is a pseudo-terminal: keep the line that holds the object
    line = next(s for s in stdout.splitlines() if s.lstrip().startswith("{"))
    return json.loads(line[line.index("{"): line.rindex("}") + 1])


@needs_mpirun
@pytest.mark.parametrize("lid_current", [None, pytest.param(2e3, marks=pytest.mark.slow)],
                         ids=["contrast 1e12, 1 V", "contrast 1e12, lid current"])
def test_mpirun_two_ranks_equals_the_serial_answer(tmp_path, capsys, lid_current):
    scene = write_bed(tmp_path / "bed", lid_current=lid_current)
    ref, phi_ref = _serial(scene, "direct", tmp_path / "direct", capsys)
    _, phi_amg = _serial(scene, "cg_amg", tmp_path / "amg", capsys)
    one, phi_one = _serial(scene, "petsc", tmp_path / "one", capsys)
    run = mpirun_solve(scene, tmp_path / "two")
    assert run.returncode == 0, run.stderr
    n = ref["solver"]["unknowns"]
    # the rows were split over the two ranks (PETSc's split: the first rank one row more if odd)
    assert f"petsc: {n} unknowns over 2 ranks, rows per rank {(n + 1) // 2} {n // 2}" in run.stderr
    two, phi_two = _json_of(run.stdout), _potentials(tmp_path / "two")
    assert two["solver"]["method"] == "petsc" and two["floating_particles"] == 2
    span = 1.0 if lid_current is None else float(np.nanmax(phi_ref) - np.nanmin(phi_ref))
    g = np.isfinite(phi_ref)
    assert np.array_equal(np.isfinite(phi_two), g)
    for phi in (phi_ref, phi_amg, phi_one):
        assert np.max(np.abs(phi_two[g] - phi[g])) <= 2 * TOL * span
    assert np.max(np.abs(phi_two[g] - phi_ref[g])) <= TOL * span
    R = ref["electric_resistance"]
    assert abs(two["electric_resistance"] - R) <= 10 * TOL * abs(R)
    for d in (one, two):
        s = d["solver"]
        assert s["residual"] <= TOL and s["current_balance"] <= 10 * TOL
        assert s["power_balance"] <= 10 * TOL
    if lid_current is not None:  # the prescribed current is met, on two ranks as on one
        # a current electrode reports its prescribed value; the Kirchhoff sum of its contacts
        # would carry the solve's TOL (1e-9): 1e-12 tells them apart, rounding of a sum of a few
        # hundred contact currents (~100 EPS) aside
        assert abs(two["meshes"]["lid"]["current"] - lid_current) <= 1e-12 * lid_current


@needs_mpirun
@pytest.mark.slow
def test_mpirun_needs_the_petsc_solver_and_stops_every_rank(tmp_path):
    scene = write_bed(tmp_path / "bed")
    text = scene.read_text().replace("[enable_electrical_conductivity]",
                                     '[enable_electrical_conductivity]\nsolver = "cg_amg"')
    scene.write_text(text)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    run = subprocess.run([MPIRUN, "--oversubscribe", "-np", "2", sys.executable, "-m",
                          "granucond_fmu.cli", "solve", str(scene)], capture_output=True,
                         text=True, env=env, timeout=120, check=False)
    assert run.returncode != 0
    assert "solver = 'cg_amg' runs on one process; give --solver petsc" in run.stderr


def test_default_path_loads_neither_mpi4py_nor_petsc4py(tmp_path):
    scene = write_bed(tmp_path / "bed", contrast=1e3)
    code = ("import sys, json; from granucond_fmu.cli import main; "
            f"rc = main(['solve', {str(scene)!r}, '--json'{{}}]); "
            "print(json.dumps([rc, 'mpi4py' in sys.modules, 'petsc4py' in sys.modules]))")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMI"))}

    def run(extra=""):
        out = subprocess.run([sys.executable, "-c", code.format(extra)], capture_output=True,
                             text=True, env=env, timeout=120, check=False)
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout.strip().splitlines()[-1])

    rc, mpi, petsc4py_loaded = run()
    assert rc == 0 and not mpi and not petsc4py_loaded
    if petsc.installed():  # asked for, petsc loads petsc4py; serially still no mpi4py
        rc, mpi, petsc4py_loaded = run(", '--solver', 'petsc'")
        assert rc == 0 and petsc4py_loaded and not mpi


def test_petsc_without_petsc4py_names_the_install_command(monkeypatch):
    import scipy.sparse as sp

    from granucond_fmu.errors import SetupError
    from granucond_fmu.solvers import registry

    monkeypatch.setitem(sys.modules, "petsc4py", None)  # as on a machine without the extra
    with pytest.raises(SetupError, match=r"solver = 'petsc' needs petsc4py.*apt-get install -y "
                                         r"libpetsc-real3.18-dev.*bash \.ci/build-petsc4py.*"
                                         r"\[mpi\].*petsc4py 3\.18\.5"):
        registry.make("petsc", sp.identity(3, format="csr"))
