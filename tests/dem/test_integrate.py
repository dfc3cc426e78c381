"""The fast DEM step against its slow numpy reference: 100 steps of the anchor bed (10,000 spheres,
periodic in x and y, without its floor: the bed falls and its contacts unload) on the
parallel build with 1 and 2 threads, and a 2,000-sphere cut of it on the serial build, with and
without rolling resistance, match contact_model.pair_forces_reference + integrate.verlet_reference
step by step to 1e-10 relative (centres to 1e-10 of the smallest radius)."""

import numba as nb
import numpy as np
import pytest

from granucond_fmu.bench.bed import DMIN, E, E_REST, MU, NU, RHO, SKIN, bed
from granucond_fmu.dem import DEM, DEMSettings
from granucond_fmu.dem.contact_model import pair_forces_reference
from granucond_fmu.dem.integrate import verlet_reference
from granucond_fmu.dem.timestep import rayleigh_time
from granucond_fmu.geometry.builds import PARALLEL_MIN
from granucond_fmu.scene import (ConductivitySettings, Material, MaterialInteraction, Particles,
                                 Scene)

STEPS = 100
# the kernels sum each sphere's pair forces in another order than the reference (a few eps/2 of
# the force sum per step), carried over 100 steps: ~1e-13 of the largest entry (3e-13 seen on
# the serial cut); 1e-10 leaves 300x for the contact network's growth of a perturbation over
# the 100 steps (5 Rayleigh times, about one contact time), and a wrong force law is off at O(1)
TOL = 1e-10


def bed_dem(cut=None, rolling=0.0):
    """The anchor bed without meshes (periodic in x and y), or its spheres with x below cut [m]
    (periodic in y only); rolling: coefficientRollingFriction."""
    x, r, v, w, lo, hi = bed(1)
    periodic = (True, True, False)
    if cut is not None:
        k = x[:, 0] < cut
        x, r, v, w = x[k], r[k], v[k], w[k]
        periodic = (False, True, False)
    mat = Material("bead", density=RHO, youngsModulus=E, poissonsRatio=NU)
    it = MaterialInteraction(("bead", "bead"), coefficientRestitution=E_REST,
                             coefficientFriction=MU, coefficientRollingFriction=rolling)
    scene = Scene([mat], [it], [], Particles(x, r, np.full(len(r), "bead", dtype=object)),
                  ConductivitySettings(meshes=[]))
    dt = float(rayleigh_time(0.5 * DMIN, RHO, E, NU)) / 20.0
    dem = DEM(scene, DEMSettings(timestep=dt, skin=SKIN, periodic=periodic, box_lo=tuple(lo),
                                 box_hi=tuple(hi), tsuji="polynomial", velocities=v))
    dem.w[np.argsort(dem.tag)] = w
    return dem


def run_both(dem, steps=STEPS):
    """Steps the DEM and the reference from the DEM's state now (a fixed list: asserts no
    rebuild); returns ((x, v, w, h, hr) fast, the same by the reference)."""
    law = dem.tables.law()
    hr0 = dem.hr if dem.tables.rolling else np.zeros_like(dem.h)
    hist = {"h": dem.h.copy(), "hr": hr0.copy()}

    def forces(x, v, w):
        f, t, hist["h"], hist["hr"] = pair_forces_reference(
            x, v, w, dem.r, dem.m, dem.mat, dem.pi, dem.pj, dem.pimg, dem.shifts, hist["h"],
            hist["hr"], law, dem.dt)
        return f, t

    ref = verlet_reference(dem.x, dem.v, dem.w, dem.f, dem.tq, dem.m, dem.I, dem.g, dem.dt,
                           steps, forces)
    builds = dem.n_builds
    dem.step(steps)
    assert dem.n_builds == builds  # the reference steps on the same list
    fast = (dem.x, dem.v, dem.w, dem.h, dem.hr if dem.tables.rolling else hr0)
    return fast, (ref[0], ref[1], ref[2], hist["h"], hist["hr"])


def assert_match(dem, fast, ref):
    xf, vf, wf, hf, hrf = fast
    xr, vr, wr, hr_, hrr = ref
    # the run moved the spheres and their contacts: the comparison is not of idle arrays
    assert np.abs(hr_).max() > 0 and np.abs(vr).max() > 0
    assert np.abs(xf - xr).max() <= TOL * dem.r.min()
    for a, b in ((vf, vr), (wf, wr), (hf, hr_), (hrf, hrr)):
        scale = np.abs(b).max()
        assert np.abs(a - b).max() <= TOL * max(scale, 1e-300)


@pytest.mark.parametrize("threads", [1, 2])
def test_parallel_build_matches_the_reference(threads):
    if threads > nb.config.NUMBA_NUM_THREADS:
        pytest.skip(f"numba has {nb.config.NUMBA_NUM_THREADS} thread(s) (NUMBA_NUM_THREADS)")
    before = nb.get_num_threads()
    nb.set_num_threads(threads)
    try:
        dem = bed_dem()
        assert dem.parallel and dem.fbuf.shape[0] == threads
        dem.step(20)  # histories built up
        fast, ref = run_both(dem)
    finally:
        nb.set_num_threads(before)
    # the falling bed: its contacts unload while |v| grows towards g t
    assert_match(dem, fast, ref)


@pytest.mark.parametrize("rolling", [0.0, 0.1])
def test_serial_build_matches_the_reference(rolling):
    dem = bed_dem(cut=0.2 * bed(1)[5][0], rolling=rolling)
    assert not dem.parallel and dem.n < PARALLEL_MIN and dem.n > 1000
    dem.step(20)
    fast, ref = run_both(dem)
    assert_match(dem, fast, ref)
    if rolling:
        assert np.abs(ref[4]).max() > 0  # rolling torques acted
