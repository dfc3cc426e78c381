"""The contacts another engine gave: their geometry from the positions, bit for bit the search's."""

from __future__ import annotations

import numpy as np

from granucond_fmu.geometry.contacts import pair_contacts
from granucond_fmu.geometry.given_contacts import given_pair_contacts, static_pair_contacts


def chain_in_a_periodic_box():
    """Four spheres of 1 mm on the x axis, 1.9 mm apart, in a box 7.6 mm long periodic along x:
    each touches its two neighbours, the last touching the first across the periodic face."""
    n, r, a = 4, 1e-3, 1.9e-3
    x = np.zeros((n, 3))
    x[:, 0] = a * np.arange(n) + 0.5 * a
    box = (np.array([0.0, -0.01, -0.01]), np.array([n * a, 0.01, 0.01]),
           np.array([True, False, False]))
    return x, np.full(n, r), box


def test_given_pairs_have_the_searched_distances_and_shifts_to_the_last_bit():
    x, r, box = chain_in_a_periodic_box()
    searched = pair_contacts(x, r, box)
    assert len(searched.i) == 4  # 3 pairs inside the box, 1 across the periodic face
    given = given_pair_contacts(x, r, searched.i, searched.j, box)
    np.testing.assert_array_equal(given.d, searched.d)
    np.testing.assert_array_equal(given.shift, searched.shift)


def test_static_pair_contacts_is_the_search_without_pairs_and_the_given_pairs_with_them():
    x, r, box = chain_in_a_periodic_box()
    searched = pair_contacts(x, r, box)
    none = static_pair_contacts(x, r, None, box)
    np.testing.assert_array_equal(none.i, searched.i)
    np.testing.assert_array_equal(none.d, searched.d)
    # a neighbour pair (0, 2) that does not touch is dropped, as a pair/local file's extras are
    i, j = np.array([0, 0, 1]), np.array([1, 2, 2])
    given = static_pair_contacts(x, r, (i, j), box)
    np.testing.assert_array_equal(given.i, [0, 1])
    np.testing.assert_array_equal(given.j, [1, 2])
    ref = given_pair_contacts(x, r, i, j, box)
    np.testing.assert_array_equal(given.d, ref.d)
