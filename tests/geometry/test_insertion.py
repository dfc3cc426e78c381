"""Insertion: reproducible, non-overlapping, inside the region, the count or volume fraction met,
the size distributions as asked."""

import numpy as np
import pytest

from granucond_fmu.geometry.insertion import BoxRegion, CylinderRegion, Insertion, SizeDistribution, insert
from granucond_fmu.errors import SceneError
from granucond_fmu.geometry.neighbors import sphere_pairs

from tests.support import roundings

U = SizeDistribution("uniform", 0.4e-3, 0.5e-3)


def test_random_box_fill_is_reproducible_and_non_overlapping():
    # (RSA jams near 0.38 of the volume the centres can reach, which walls shrink)
    ins = Insertion(BoxRegion((0, 0, 0), (8e-3, 8e-3, 8e-3)), volume_fraction=0.25, distribution=U,
                    seed=7)
    a, b = insert(ins), insert(ins)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.radius, b.radius)
    c = insert(Insertion(ins.region, volume_fraction=0.25, distribution=U, seed=8))
    assert not np.array_equal(a.x, c.x)
    assert len(sphere_pairs(a.x, a.radius)[0]) == 0
    # the region's faces exactly: the insertion tests these same sums
    assert ((a.x - a.radius[:, None] >= 0) & (a.x + a.radius[:, None] <= 8e-3)).all()
    phi = (4 / 3 * np.pi * a.radius ** 3).sum() / 8e-3 ** 3
    # radii are drawn until their volume reaches the target, so it overshoots by less than the
    # last sphere (r <= 0.5 mm); the insertion's cumulative sum and this one of the same n
    # volumes differ by their rounding
    vmax = 4 / 3 * np.pi * 0.5e-3 ** 3 / 8e-3 ** 3
    assert 0.25 - roundings(2 * len(a.radius) + 8, 0.25) <= phi <= 0.25 + vmax
    assert a.radius.min() >= 0.4e-3 and a.radius.max() <= 0.5e-3  # the uniform law's support


def test_cylinder_fill_and_lattice_count():
    cyl = CylinderRegion((0.0, 0.0), 4e-3, 0.0, 10e-3)
    p = insert(Insertion(cyl, count=150, distribution=U, seed=1, material="glass"))
    assert len(p.radius) == 150 and set(p.material) == {"glass"}
    # the insertion tests math.hypot(x, y) + r <= R: numpy's hypot may differ by an ulp, + r by one
    assert (np.hypot(p.x[:, 0], p.x[:, 1]) + p.radius <= 4e-3 + roundings(4, 4e-3)).all()
    assert len(sphere_pairs(p.x, p.radius)[0]) == 0
    q = insert(Insertion(cyl, count=100, method="lattice", gap=1e-5))
    assert len(q.radius) == 100 and len(sphere_pairs(q.x, q.radius)[0]) == 0
    assert q.x[:, 2].min() == pytest.approx(0.5e-3)  # filled from the bottom


@pytest.mark.parametrize("dist,mean,std", [
    (SizeDistribution("normal", mean=0.5e-3, std=0.02e-3), 0.5e-3, 0.02e-3),
    (SizeDistribution("lognormal", median=0.5e-3, sigma=0.05), 0.5e-3 * np.exp(0.05 ** 2 / 2),
     0.5e-3 * np.exp(0.05 ** 2 / 2) * np.sqrt(np.expm1(0.05 ** 2))),
    (SizeDistribution("discrete", values=(0.3e-3, 0.6e-3), weights=(1, 3)), 0.525e-3,
     0.3e-3 * np.sqrt(3) / 4),
])
def test_size_distributions(dist, mean, std):
    p = insert(Insertion(BoxRegion((0, 0, 0), (0.03, 0.03, 0.03)), count=4000, distribution=dist,
                         seed=3))
    # the sample mean of 4000 draws: 5 standard errors std / sqrt(4000), whatever stream numpy's
    # generator gives (2 % of the mean for the discrete law, whose std is 0.25 of it; that law
    # sampled with the wrong weights, 1:1, is off by 14 %)
    assert p.radius.mean() == pytest.approx(mean, abs=5 * std / np.sqrt(4000))


def test_jammed_fill_and_bad_settings_raise_scene_errors():
    with pytest.raises(SceneError) as ei:
        insert(Insertion(BoxRegion((0, 0, 0), (4e-3, 4e-3, 4e-3)), volume_fraction=0.5,
                         distribution=U, max_attempts=200))
    assert ei.value.key == "volume_fraction"
    with pytest.raises(SceneError) as ei:
        insert(Insertion(BoxRegion((0, 0, 0), (4e-3,) * 3), count=3,
                         distribution=SizeDistribution("gauss")))
    assert ei.value.key == "distribution.kind"
    with pytest.raises(SceneError):
        insert(Insertion(BoxRegion((0, 0, 0), (4e-3,) * 3), count=3, volume_fraction=0.1))
