"""GranuCond.fmu's process lives to a clean exit: fresh processes of the DEFAULT scene's FMU (the
compaction die: a servo lid coming down on 2000 spheres, DEM with numba's parallel kernels on
OpenMP threads) run instantiate, initialize, steps, terminate, free and exit, in fmpy and in a
plain C host (fmu_src/c_host/host.c: no libpython linked, no Python variable in its environment),
two at a time; each must exit 0 with the outputs of the same steps run in this process.

The C host died at exit in 5 of 6 runs of the scene's 0.12 s (SIGSEGV in free, from Py_FinalizeEx
in pythonfmu's PyState thread, called by the library destructor from _dl_fini): by then _dl_fini
had already run the destructors of the ~150 libraries loaded after the FMU's (libllvmlite,
numba's runtime and OpenMP pool, libgomp, OpenBLAS), and the interpreter was finalized on top of
them. The FMU's loader now starts the interpreter itself and never finalizes it at exit
(fmu_src/wrapper/README.md, "The crash at exit"). The default suite runs 2 + 2 processes of a
0.03 s run; `-m slow` runs 30 + 30 of the scene's 0.12 s."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

pytest.importorskip("pythonfmu")
fmpy = pytest.importorskip("fmpy")

from tests.support import testing  # noqa: E402

H, V = 1e-3, 0.01  # step [s], lid voltage [V]
# the default suite's 0.03 s: spheres still falling onto the floor (the lid meets them at 0.079 s),
# so the outputs compared are the DEM's floor force and the lid current (0); the scene's 0.12 s:
# the lid presses the powder, current flows and heats it
QUICK, QUICK_OUT = 30, ("floor.fz", "lid.current")
FULL, FULL_OUT = 120, ("lid.current", "temperature_mean")
# each process is compared with the same calls made here (want): seen equal to the last digit;
# REL is the network solver's relative tolerance (the scene's hypre_convergence_tolerance, 1e-7),
# the bound the outputs are computed to
REL = 1e-7


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The default scene's FMU (built from this tree), a folder for the processes' work (the C
    host is compiled there) and the FMU extracted once for the C host."""
    d = tmp_path_factory.mktemp("fmu_exit")
    fmu = testing.build_once(d / "fmu")
    return {"dir": d, "fmu": fmu, "unzip": Path(fmpy.extract(str(fmu)))}


_WANT: dict = {}


def want(built, steps, outputs, how="loop"):
    """The outputs after `steps` steps of H at lid voltage V, the FMU run in this process (its
    interpreter: this one) by the calls of the host compared with it: how="loop" as the C host
    (setReal, initialize, doStep(t, H) with t += H), how="simulate_fmu" as the fmpy script (its
    own time grid and a setReal of the inputs at each step; the heat integrates the small
    differences that makes, 2.5e-7 of the temperature at 0.12 s)."""
    key = (steps, outputs, how)
    if key not in _WANT:
        if how == "simulate_fmu":
            r = fmpy.simulate_fmu(str(built["fmu"]), start_time=0.0, stop_time=steps * H,
                                  step_size=H, start_values={"lid.voltage": V},
                                  output=list(outputs))
            _WANT[key] = tuple(float(r[o][-1]) for o in outputs)
            return _WANT[key]
        bed = testing.Slave(built["fmu"], "exit_reference", logging=False)
        try:
            bed.init(**{"lid.voltage": V})
            for _ in range(steps):
                bed.step(H)
            _WANT[key] = tuple(bed[o] for o in outputs)
        finally:
            bed.close()
    return _WANT[key]


def check(results, ref, what):
    """Every process exited 0 and printed the reference's two outputs."""
    bad = [(k, rc, e[-600:]) for k, (rc, o, e) in enumerate(results) if rc != 0]
    assert not bad, f"{len(bad)} of {len(results)} {what} processes died: {bad[:3]}"
    for rc, o, e in results:
        got = [float(x) for x in o.split()[-2:]]
        assert got == pytest.approx(list(ref), rel=REL, abs=0.0), what  # REL: see its comment


def fmpy_script(fmu, steps, outputs) -> str:
    """A user's fmpy script: simulate_fmu of the FMU's build scene, lid.voltage V, steps of H;
    prints the two outputs at the end; nothing done at exit."""
    return (f"import fmpy\n"
            f"r = fmpy.simulate_fmu({str(fmu)!r}, start_time=0.0, stop_time={steps * H!r}, "
            f"step_size={H!r}, start_values={{'lid.voltage': {V!r}}}, output={list(outputs)!r})\n"
            f"print(*[repr(float(r[o][-1])) for o in {list(outputs)!r}])\n")


def fmpy_processes(built, steps, outputs, n, env=None):
    script = fmpy_script(built["fmu"], steps, outputs)
    return testing.run_pairs([[sys.executable, "-c", script]] * n, built["dir"], env=env)


def c_host_processes(built, steps, outputs, n, env=None):
    host = testing.c_host(built["dir"])
    if host is None:
        pytest.skip("no C compiler for fmu_src/c_host/host.c")
    cmd, env = testing.c_host_command(host, built["unzip"], "", n=steps, h=H, lid_voltage=V,
                                      env=env, outputs=outputs)
    return testing.run_pairs([cmd] * n, built["dir"], env=env)


def test_fmpy_processes_exit_cleanly(built):
    check(fmpy_processes(built, QUICK, QUICK_OUT, 2), want(built, QUICK, QUICK_OUT, "simulate_fmu"),
          "fmpy")


def test_c_host_processes_exit_cleanly(built):
    check(c_host_processes(built, QUICK, QUICK_OUT, 2), want(built, QUICK, QUICK_OUT), "C host")


def test_c_host_runs_in_an_empty_environment(built):
    """`env -i PATH=... HOME=...`: no PYTHONHOME, PYTHONPATH or LD_PRELOAD, and no OpenBLAS
    setting either, which changes the numbers (testing.NUMERIC_ENV): the C host gives the
    outputs of an fmpy process in the same environment."""
    env = testing.empty_env()
    (c,) = c_host_processes(built, QUICK, QUICK_OUT, 1, env=env)
    ((rc, o, e),) = fmpy_processes(built, QUICK, QUICK_OUT, 1, env=env)
    assert rc == 0, e[-2000:]
    check([c], [float(x) for x in o.split()[-2:]], "C host (empty environment)")


@pytest.mark.slow
def test_30_fmpy_processes_exit_cleanly(built):
    ref = want(built, FULL, FULL_OUT, "simulate_fmu")
    assert ref[1] > 293.15  # by 0.12 s the lid presses the powder: current heats it
    check(fmpy_processes(built, FULL, FULL_OUT, 30), ref, "fmpy")


@pytest.mark.slow
def test_30_c_host_processes_exit_cleanly(built):
    check(c_host_processes(built, FULL, FULL_OUT, 30), want(built, FULL, FULL_OUT), "C host")


def test_cholmod_factor_is_never_freed_through_none():
    """A DirectSolver caught in a reference cycle (as the FMU's Simulation was) is freed by the
    garbage collector; scikit-sparse's Factor must then be freed by reference count from
    DirectSolver.__del__, not through its tp_clear, which sets its Common to None first: its
    dealloc then wrote CHOLMOD_INVALID (-4) into libpython's static data at id(None) + 24 + 1972
    (the Factor's vtable pointer and `status` in SuiteSparse 5's cholmod_common) and leaked it."""
    import ctypes
    import gc

    import numpy as np
    import scipy.sparse as sp

    from granucond_fmu.solvers import direct

    if direct.BACKEND != "cholmod":
        pytest.skip("scikit-sparse is not installed")
    word = ctypes.c_int.from_address(id(None) + 24 + 1972)
    before = word.value
    n = 50
    A = sp.diags([np.full(n - 1, -1.0), np.full(n, 2.5), np.full(n - 1, -1.0)], [-1, 0, 1])

    class Holder:
        pass

    for _ in range(200):
        h = Holder()
        h.solver, h.me = direct.DirectSolver(A.tocsr()), h
        del h
    gc.collect()
    assert word.value == before != -4
