"""GranuCond.fmu's process lives to a clean exit: fresh processes run instantiate, initialize,
steps, terminate, free and exit, in fmpy and in a plain C host (fmu_src/c_host/host.c), two at a
time; each must exit 0 with the right outputs.

About 1 fmpy process in 10 used to abort after its results, at exit ("corrupted double-linked
list", exit 134): pythonfmu's binary released its global PyState twice at exit (its static
destructor, then finalizePythonInterpreter() from _dl_fini), writing into the freed control block
(fmu_src/wrapper/README.md), in about 1 process in 10. The default suite
runs 5 + 5 processes; `-m slow` runs 30 + 30."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

pytest.importorskip("pythonfmu")
fmpy = pytest.importorskip("fmpy")

from tests.support import testing  # noqa: E402

STEPS, H, V = 10, 1e-3, 0.01


@pytest.fixture(scope="module")
def built(tmp_path_factory, heat_scene, fmu_path):
    """The session's FMU and its scene, a folder of this module's own for the processes' work
    (the C host is compiled there) and the FMU extracted once for the C host."""
    d = tmp_path_factory.mktemp("fmu_exit")
    return {"dir": d, "scene": heat_scene, "fmu": fmu_path,
            "unzip": Path(fmpy.extract(str(fmu_path)))}


@pytest.fixture(scope="module")
def want(built):
    """lid.current [A] for the lid at V, from Simulation directly (static bed: no step changes
    it)."""
    from granucond_fmu.scene import load_scene
    from granucond_fmu.simulation import Simulation

    sim = Simulation(load_scene(built["scene"]), want_ports=True)
    sim.initialize()
    sim.set_electrode("lid", V)
    return sim.probe_values()["lid.current"]


def check(results, want, what):
    """Every process exited 0, printed the Simulation's lid current and the same heated bed
    temperature as the others."""
    bad = [(k, rc, e[-600:]) for k, (rc, o, e) in enumerate(results) if rc != 0]
    assert not bad, f"{len(bad)} of {len(results)} {what} processes died: {bad[:3]}"
    rows = [[float(x) for x in o.split()[-2:]] for rc, o, e in results]
    for i, T in rows:
        assert i == pytest.approx(want, rel=1e-9)
        assert T == rows[0][1] and T > 293.15  # deterministic, and the bed heats


def fmpy_processes(built, want, n):
    script = testing.fmpy_script(built["fmu"], built["scene"], steps=STEPS, h=H, lid_voltage=V)
    check(testing.run_pairs([[sys.executable, "-c", script]] * n, built["dir"]), want, "fmpy")


def c_host_processes(built, want, n):
    host = testing.c_host(built["dir"])
    if host is None:
        pytest.skip("no C compiler for fmu_src/c_host/host.c")
    cmd, env = testing.c_host_command(host, built["unzip"], built["scene"], n=STEPS, h=H,
                                      lid_voltage=V)
    check(testing.run_pairs([cmd] * n, built["dir"], env=env), want, "C host")


def test_fmpy_processes_exit_cleanly(built, want):
    fmpy_processes(built, want, 5)


def test_c_host_processes_exit_cleanly(built, want):
    c_host_processes(built, want, 5)


@pytest.mark.slow
def test_30_fmpy_processes_exit_cleanly(built, want):
    fmpy_processes(built, want, 30)


@pytest.mark.slow
def test_30_c_host_processes_exit_cleanly(built, want):
    c_host_processes(built, want, 30)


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
