"""The contacts of a static scene are those of its arrays: the given pairs, or else the search."""

from __future__ import annotations

import numpy as np

from granucond_fmu.geometry.given_contacts import static_pair_contacts
from granucond_fmu.network.scene_contacts import scene_pair_contacts
from tests.support import dem_scene


def test_scene_pair_contacts_unpacks_particles_pairs_and_periodic_cell():
    n, r, a = 4, 0.5e-3, 0.95e-3  # a chain of touching spheres along x, periodic along x
    x = np.zeros((n, 3))
    x[:, 0] = a * np.arange(n) + 0.5 * a
    scene = dem_scene(x, r=r)
    scene.box = {"periodic": [True, False, False], "box_lo": [0.0, -0.01, -0.01],
                 "box_hi": [n * a, 0.01, 0.01]}
    cell = scene.periodic_cell()
    searched = scene_pair_contacts(scene)
    ref = static_pair_contacts(x, scene.particles.radius, None, cell)
    assert len(searched.i) == n  # the chain closes across the periodic face
    for got, want in ((searched.i, ref.i), (searched.j, ref.j), (searched.d, ref.d),
                      (searched.shift, ref.shift)):
        np.testing.assert_array_equal(got, want)
    pairs = (np.array([0, 1]), np.array([1, 2]))
    scene.particles.pairs = pairs
    given, ref = scene_pair_contacts(scene), static_pair_contacts(x, scene.particles.radius,
                                                                  pairs, cell)
    np.testing.assert_array_equal(given.i, [0, 1])
    np.testing.assert_array_equal(given.d, ref.d)
