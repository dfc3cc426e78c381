"""dem/verlet_contacts.py: the touching pairs from a Verlet list of candidates equal the full
contact search (geometry.contacts.pair_contacts) of the same positions to the last bit, chunk after
chunk of a moving bed, in an open and in a periodic box; the list is reused between builds and
rebuilt by the skin/2 rule."""

import numpy as np
import pytest

from granucond_fmu.dem import verlet_contacts as vc_mod
from granucond_fmu.dem.verlet_contacts import VerletContacts, largest_move_reference
from granucond_fmu.geometry.contacts import pair_contacts

from tests.support import roundings

R = 0.5e-3  # [m]


def gas(n, side, seed):
    """n spheres of radii 0.8-1.2 R at random in a cube of `side` [m], with random velocities
    [m/s] of 1 m/s scale (head-on approaches: pairs close their gap at up to twice one's move)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, side, (n, 3))
    r = rng.uniform(0.8 * R, 1.2 * R, n)
    v = rng.normal(0.0, 1.0, (n, 3))
    return x, r, v


def full_search(x, r, box):
    c = pair_contacts(x, r, box)
    o = np.lexsort((c.j, c.i))
    return c.i[o], c.j[o], c.d[o], None if c.shift is None else c.shift[o]


@pytest.mark.parametrize("periodic", [False, True])
def test_cached_pairs_equal_the_full_search_at_every_chunk_of_a_moving_gas(periodic):
    side = 12 * R
    x, r, v = gas(700, side, seed=5)
    box = ((np.zeros(3), np.full(3, side), np.array([True, True, False])) if periodic
           else None)
    skin = 0.2 * R
    vc = VerletContacts(r, skin, box)
    dt = 0.06 * skin  # [s] a chunk moves a sphere ~0.1 skin (1 m/s scale): several per build
    touching, shifted = 0, 0
    for chunk in range(120):
        got = vc.contacts(x)
        i, j, d, sh = full_search(x, r, box)
        assert np.array_equal(got.i, i) and np.array_equal(got.j, j), chunk
        assert np.array_equal(got.d, d), chunk  # the same rounding: equal to the last bit
        if periodic:
            assert np.array_equal(got.shift, sh), chunk
            shifted += int(np.abs(sh).sum(axis=1).astype(bool).sum())
        else:
            assert got.shift is None
        touching += len(i)
        x = x + v * dt
        if periodic:  # wrapped into the box on the periodic axes, as LAMMPS keeps its atoms
            per = box[2]
            x[:, per] = np.mod(x[:, per], side)
    # the test saw contacts (through the images too) and both reuse and rebuilds of the list
    assert touching > 120 * 100 and (not periodic or shifted > 100)
    assert 10 < vc.builds < 60


def test_the_list_is_rebuilt_when_a_sphere_moved_half_the_skin_and_not_before():
    x, r, _ = gas(200, 10 * R, seed=2)
    skin = 0.2 * R
    vc = VerletContacts(r, skin, None)
    vc.contacts(x)
    y = x.copy()
    y[7, 0] += 0.499 * skin
    vc.contacts(y)
    assert vc.builds == 1
    y[7, 0] = x[7, 0] + 0.501 * skin
    vc.contacts(y)
    assert vc.builds == 2 and np.array_equal(vc.xref, y)


def test_largest_move_kernel_against_the_numpy_reference():
    rng = np.random.default_rng(4)
    lo, hi = np.zeros(3), np.array([1e-2, 2e-2, 3e-2])
    box = (lo, hi, np.array([True, False, True]))
    x = rng.uniform(lo, hi, (500, 3))
    y = x + rng.normal(0.0, 1e-4, x.shape)
    y[:, [0, 2]] = np.mod(y[:, [0, 2]], hi[[0, 2]])  # wrapped across the periodic faces
    side = np.where(box[2], hi - lo, 0.0)
    m = np.sqrt(vc_mod.largest_move2(y, x, side, box[2]))
    # a move of ~1e-4 m taken from coordinates up to 3e-2 m, the wrap subtracted or not in each:
    # 4 roundings at 3e-2 relative to m, and the squares, the sum and the sqrt
    rel = roundings(4, 3e-2) / m + roundings(8)
    assert m == pytest.approx(largest_move_reference(y, x, box), rel=rel)
    assert m < 1e-3  # the wrap was taken off (a box side is 1e-2 m)
