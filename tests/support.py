"""What several test modules share: the repository root, fmu_src/testing.py (imported once, here)
and the small scenes the DEM and Simulation tests build on (each described where it is defined).
The session fixtures of the small static bed and its FMU are in tests/conftest.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granucond_fmu.gallery import poured_box_toml, servo_motion_toml
from granucond_fmu.geometry.primitives import plate
from granucond_fmu.scene import (ConductivitySettings, Material, MaterialInteraction, Mesh,
                                 Particles, Scene)

ROOT = Path(__file__).resolve().parents[1]

# fmu_src/testing.py: the FMU's helpers (build_once, static_scene_toml, Slave, the C host), also
# used by the benchmark and the co-simulation example (`from tests.support import testing`)
from fmu_src import testing  # noqa: E402,F401


# --- the DEM unit scene: spheres of one soft material "m" (E = 1e8 Pa), no electrodes ---------
E, NU, RHO, R = 1e8, 0.3, 8900.0, 0.5e-3


def dem_scene(x, r=R, e=0.5, mu=0.5, mur=None, meshes=(), E_=E):
    x = np.atleast_2d(np.asarray(x, float))
    mat = Material("m", density=RHO, youngsModulus=E_, poissonsRatio=NU, thermalConductivity=400.0,
                   thermalCapacity=385.0)
    it = MaterialInteraction(("m", "m"), coefficientRestitution=e, coefficientFriction=mu,
                             coefficientRollingFriction=mur)
    r = np.broadcast_to(np.asarray(r, float), (len(x),)).copy()
    return Scene([mat], [it], list(meshes), Particles(x, r, np.full(len(x), "m", dtype=object)),
                 ConductivitySettings(meshes=[]))


def floor(size=0.02, n=4):
    return Mesh("floor", plate((0.0, 0.0, 0.0), size, size, n=n), "m")


# --- the Simulation's DEM bed: 64 copper spheres poured into a box die under a lid ----------
def scene_text(duration=0.01, lid_z=0.0037, lid_motion="", conductivity="", extra="",
               output_interval=0.002, vtk_interval=0.004):
    """The DEM bed of these tests (gallery.poured_box_toml): 64 copper ("cu", E softened to 1 MPa)
    spheres of 0.45 mm poured into a 4.2 mm box die (the floor, 0 V, a 293.15 K bath) under a lid
    at lid_z [m] and 10 mV, with electric heating and heat transfer every 10 DEM steps; probes
    every output_interval [s], VTK frames every vtk_interval [s]."""
    return poured_box_toml(
        n=64, radius_min=0.45e-3, radius_max=0.45e-3, insert_half_width=0.002, insert_height=0.004,
        die_half_width=0.0021, die_height=0.01, lid_z=lid_z, lid_size=0.0042, lid_voltage=0.01,
        lid_motion=lid_motion, duration=duration, seed=3, output_interval=output_interval,
        vtk_interval=vtk_interval, material="cu", thermal=True, beta=1.0, floor_temperature=293.15,
        heating=True, conductivity=conductivity, heat_interval=10, extra=extra)


SERVO = servo_motion_toml(target_force=0.5, max_velocity=0.05)  # the lid presses to 0.5 N


# --- tolerances from a rounding analysis ------------------------------------------------------
# float64 rounds each operation to (x op y)(1 + d), |d| <= EPS / 2 (Higham, Accuracy and Stability
# of Numerical Algorithms, sec. 2.2). Two evaluations of one short formula in different orders (the
# code's and the test's, numpy's pairwise sums, numba's reassociation) therefore differ by at most
# one rounding per operation of each, at the magnitude of the largest intermediate.
EPS = float(np.finfo(float).eps)  # 2^-52 [-]


def roundings(k: int, scale=1.0) -> float:
    """The bound on k roundings at the magnitude `scale` (a number or array: its largest |entry|):
    k EPS/2 max|scale|, in scale's unit."""
    return k * EPS / 2 * float(np.max(np.abs(scale)))

# a factorisation's solve is refined until its correction is below 64 eps of the span
# (electrics/system.py, _refine): the potentials' error against an exact reference, over the span
REFINE_FLOOR = 64 * EPS  # [-]


# --- saved states edited by hand (the hostile-state tests of the restart file and the FMU) ----
def redump(blob: bytes, header=None, arrays=None) -> bytes:
    """A state file's bytes with header(h) and arrays(a) applied to its header and arrays,
    written again (io.state_file: the format and version are added anew)."""
    from granucond_fmu.io import state_file

    h, a = state_file.loads(blob)
    if header:
        header(h)
    if arrays:
        arrays(a)
    for k in ("format", "version"):
        h.pop(k)
    return state_file.dumps(h, a)


def deep(blob: bytes) -> bytes:
    """A state file's bytes with a value nested 100 000 deep added to its header."""
    import io
    import json

    from granucond_fmu.io import state_file

    h, a = state_file.loads(blob)
    text = json.dumps(h)[:-1] + ', "deep": ' + "[" * 100_000 + "]" * 100_000 + "}"
    buf = io.BytesIO()
    np.savez(buf, __header__=np.frombuffer(text.encode(), np.uint8), **a)
    return buf.getvalue()
