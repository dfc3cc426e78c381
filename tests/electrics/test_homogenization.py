"""Effective conductivity of a periodic cell (electrics/homogenization.py) and the periodic contacts
it needs (geometry/periodic.py): closed forms of cubic lattices, effective-medium theory of a
bond-diluted lattice and its percolation threshold, the tensor's transformation under a symmetry of
the box, a periodic slab between plates against its closed form, and the CLI."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from granucond_fmu.electrics.homogenization import (
    branch_vectors,
    effective_conductivity,
    unwrap_components,
    unwrap_components_reference,
)
from granucond_fmu.gallery import (
    LATTICES,
    copper,
    make_scene,
    periodic_bcc_slab,
    periodic_lattice,
)
from granucond_fmu.geometry.contacts import pair_contacts
from granucond_fmu.network.build import build_network
from granucond_fmu.simulation import Simulation
from tests.support import EPS, REFINE_FLOOR, roundings

# The closed forms against a network built from positions: a contact's a^2 = r^2 - d^2/4 cancels by
# r^2/a^2 = 250 (delta = 2 um), so the branch vectors' rounding (3 EPS/2 at |x| + |shift| <= 2 L,
# L <= 6 d the cell) reaches a^2, and G ~ a or a^2/d, at ~2e-12 relative in the worst case
# (measured 4e-14 .. 9e-14); 1e-11 is that with a factor 5. A missing face, a wrong coordination or
# a slip in the law is 1e-2 or more.
GEOMETRY_RTOL = 1e-11


def _pairs_reference(x, r, lo, hi, per):
    """Brute force over all pairs and the 125 images of shifts -2..2 periods: (i, j) -> (d, shift)
    of the touching pairs (i < j)."""
    side = np.where(per, hi - lo, 0.0)
    out = {}
    iu, ju = np.triu_indices(len(x), 1)
    for c in itertools.product((-2, -1, 0, 1, 2), repeat=3):
        s = np.asarray(c) * side
        if not np.any(s) and c != (0, 0, 0):
            continue  # a shift along a closed axis: the same image as c = 0
        d = np.linalg.norm(x[ju] + s - x[iu], axis=1)
        for k in np.flatnonzero(d < r[iu] + r[ju]):
            out[(int(iu[k]), int(ju[k]))] = (float(d[k]), s)
    return out


def test_periodic_pairs_match_brute_force_over_images():
    rng = np.random.default_rng(5)
    lo, hi = np.array([0.0, -1e-3, 0.0]), np.array([4e-3, 3e-3, 5e-3])
    per = np.array([True, True, False])
    x = lo + rng.random((120, 3)) * (hi - lo)
    x[:7, 0] += 4e-3  # outside the box: wrapped for the search, shifts in the scene's coordinates
    r = rng.uniform(0.3e-3, 0.45e-3, len(x))
    p = pair_contacts(x, r, (lo, hi, per))
    ref = _pairs_reference(x, r, lo, hi, per)
    got = {(int(i), int(j)): (float(d), s) for i, j, d, s in zip(p.i, p.j, p.d, p.shift)}
    assert set(got) == set(ref) and len(got) == len(p.i) > 50
    assert any(np.any(s) for _, s in got.values())
    # a distance |x_j + s - x_i| in two orders (the kernel's after wrapping x into the box): ~10
    # roundings at |x| + |s| <= 1.6e-2 m, 1.8e-17 m, against d >= 7.6e-5 m: 2.3e-13 (measured 0);
    # shifts are whole periods, k (hi - lo) in both: one rounding at 8e-3 m at most
    for k, (d, s) in got.items():
        assert d == pytest.approx(ref[k][0], rel=1e-12)  # 2.3e-13 derived above
        np.testing.assert_allclose(s, ref[k][1], rtol=0, atol=roundings(2, 8e-3))  # whole periods


def test_unwrap_kernel_matches_python_reference():
    scene, _ = periodic_lattice("sc", 5)
    lo, hi, _ = scene.periodic_cell()
    net = build_network(scene)
    rng = np.random.default_rng(2)
    seen = set()
    for p in (0.2, 0.35, 0.7):
        on = rng.random(len(net.G)) < p
        args = (net.n_nodes, net.ni[on], net.nj[on], branch_vectors(net)[on], hi - lo)
        root, wraps, u = unwrap_components(*args)
        root_r, wraps_r, u_r = unwrap_components_reference(*args)
        np.testing.assert_array_equal(root, root_r)
        np.testing.assert_array_equal(wraps, wraps_r)
        # u: sums of branch vectors along a tree of <= 125 nodes, one rounding each at |u| <= 5e-3 m
        # (3e-17 m per step, 7e-17 m at the end of the longest path with random signs)
        np.testing.assert_allclose(u, u_r, atol=1e-15)
        seen |= set(wraps.tolist())
    assert seen == {True, False}  # both wrapping and finite clusters were classified


@pytest.mark.parametrize("kind", sorted(LATTICES))
@pytest.mark.parametrize("law", [{}, {"central": True}, {"alpha": math.pi / 2},
                                 {"model": "holm"}])
def test_cubic_lattices_give_the_closed_form(kind, law):
    scene, s0 = periodic_lattice(kind, 4, **law)
    e = Simulation(scene).effective_conductivity()
    n = len(scene.particles.radius)
    assert e.n_contacts == n * LATTICES[kind][2] // 2  # every contact across the faces found
    np.testing.assert_allclose(np.diag(e.sigma), s0, rtol=GEOMETRY_RTOL)
    off = e.sigma - np.diag(np.diag(e.sigma))
    # the terms G b_x b_y cancel in +- pairs: what remains is their G's rounding, at most
    # GEOMETRY_RTOL of sum G |b_x b_y| / V <= (s_xx + s_yy) / 2 = s0, and the sum's n EPS/2
    # (n <= 1536: 1.7e-13); measured 8e-15. A wrong image shift is 1e-2 or more
    assert np.abs(off).max() <= (GEOMETRY_RTOL + roundings(e.n_contacts)) * s0
    np.testing.assert_array_equal(e.sigma, e.sigma.T)
    # the flux and the energy forms: two sums of n terms (n EPS <= 3.4e-13 relative) that differ
    # by w . residual, w = 0 exactly by symmetry; the residual of the factorisation's refinement:
    # its stop, 64 EPS of |E| L (measured 2e-15 and 3e-17)
    assert e.wrapping_components == 1 and e.flux_mismatch < 1e-12 and e.residual < REFINE_FLOOR


def test_bond_diluted_simple_cubic_follows_emt_and_vanishes_below_threshold():
    scene, s0 = periodic_lattice("sc", 12)
    lo, hi, _ = scene.periodic_cell()
    net = build_network(scene)
    G0 = net.G.copy()

    def mean_sigma(p, seeds=(0, 1, 2)):
        vals = []
        for seed in seeds:
            net.G = G0 * (np.random.default_rng(seed).random(len(G0)) < p)
            e = effective_conductivity(net, lo, hi)
            # PSD: a Gram matrix, to the rounding of its sums of n = 5184 terms, n EPS s0 at worst
            assert np.all(np.linalg.eigvalsh(e.sigma) >= -len(G0) * EPS * s0)
            vals.append(np.trace(e.sigma) / 3 / s0)
        return float(np.mean(vals)), e

    for p in (0.5, 0.6, 0.8):
        emt = (p - 2 / 6) / (1 - 2 / 6)
        got, _ = mean_sigma(p)
        # EMT's own error on the simple-cubic bond lattice, ~0.01 for p >= 0.5 (Kirkpatrick 1973,
        # Rev. Mod. Phys. 45, 574: the simulations against EMT), plus the mean of 3 samples of
        # 5184 bonds (one sample's spread 0.003..0.008, measured); measured |got - emt| <= 0.008.
        # A face's contacts missing (1/12 of the bonds per axis) lowers sigma by > 0.05
        assert got == pytest.approx(emt, abs=0.02), p
    below, e = mean_sigma(0.15)  # bond percolation threshold of SC: 0.2488
    assert below == 0.0 and e.wrapping_components == 0 and e.wrapping_nodes == 0
    near, _ = mean_sigma(0.3)
    # above p_c, below EMT's threshold 1/3 (EMT says 0): the critical law c (p - p_c)^2 (3-D
    # conductivity exponent 2.0) is 2.6e-3 c, c of order 1..10 on 12^3 cells; 0.05 is EMT at
    # p = 0.37, a fifth of sigma(0.5); measured 0.020
    assert 0.0 < near < 0.05


def test_tensor_transforms_with_a_symmetry_of_the_box():
    """A jittered SC cell (anisotropic, off-diagonal terms) mapped by a signed permutation Q of the
    axes into a permuted box: sigma' = Q sigma Q^T."""
    r, delta = 0.5e-3, 4e-6
    d = 2 * r - delta
    n = (4, 5, 6)
    ijk = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3)
    rng = np.random.default_rng(7)
    x = (ijk + 0.5) * d + rng.uniform(-1e-6, 1e-6, ijk.shape)
    L = np.asarray(n, float) * d
    e1 = Simulation(make_scene(x, r, meshes=[], box=([0] * 3, L, [True] * 3))).effective_conductivity()
    assert np.abs(e1.sigma[0, 1]) > 1e-6 * e1.sigma[0, 0]  # anisotropic: a real test
    Q = np.array([[0, 0, -1], [1, 0, 0], [0, -1, 0]], float)
    x2 = x @ Q.T
    L2 = np.abs(Q) @ L
    x2 = np.mod(x2, L2)
    e2 = Simulation(make_scene(x2, r, meshes=[], box=([0] * 3, L2, [True] * 3))).effective_conductivity()
    # Q permutes exactly; np.mod rounds once at L: each cell's own GEOMETRY_RTOL (delta = 4 um:
    # r^2/a^2 = 125) plus the factorisation's 64 EPS; measured 1.8e-15
    np.testing.assert_allclose(e2.sigma, Q @ e1.sigma @ Q.T, rtol=0,
                               atol=GEOMETRY_RTOL * e1.sigma.max())


def test_periodic_slab_between_plates_has_the_closed_form_resistance():
    """A BCC slab periodic along x, y between two plates: R = 2/(n G_w) + (2 nz - 1)/(4 n G_c);
    without the box the contacts across the sides are missing and R is larger."""
    scene, R = periodic_bcc_slab(3, 2, 3)
    res = Simulation(scene).solve()
    # the contact radii's rounding (GEOMETRY_RTOL, the wall's a^2 = r^2 - (r - dw)^2 cancels by
    # r / (2 dw) = 250 too); a direct solve to 64 EPS of the span, second order in R; measured 4e-15
    assert res.electric_resistance == pytest.approx(R, rel=GEOMETRY_RTOL)
    open_scene, _ = periodic_bcc_slab(3, 2, 3, periodic=False)
    assert Simulation(open_scene).solve().electric_resistance > 1.2 * R


def _write_cell(folder, x, r, particles_keys):
    """A scene file of copper spheres (centres x [m], radii r [m], in folder/bed.csv) without
    electrodes, its [particles] table ending in `particles_keys` (TOML lines)."""
    np.savetxt(folder / "bed.csv", np.c_[x, r], delimiter=",", header="x,y,z,radius",
               comments="", fmt="%.17g")
    (folder / "scene.toml").write_text(f"""[[material]]
name = "copper"
specificElectricalResistance = {copper().specificElectricalResistance!r}

[[material_interaction]]
materials = ["copper", "copper"]
contactResistancePrefactor = 1.0

[particles]
file = "bed.csv"
material = "copper"
{particles_keys}
[enable_electrical_conductivity]
meshes = []
""")
    return folder / "scene.toml"


def _write_bcc_cell(folder):
    """The BCC cell of 3^3 cubic cells as a scene file without electrodes; returns (path, sigma)."""
    scene, s0 = periodic_lattice("bcc", 3)
    L = scene.box["box_hi"][0]
    box = (f"periodic = [true, true, true]\nbox_lo = [0.0, 0.0, 0.0]\n"
           f"box_hi = [{L!r}, {L!r}, {L!r}]\n")
    return _write_cell(folder, scene.particles.x, scene.particles.radius, box), s0


def test_cli_effective_conductivity_json_and_meshes_refused_otherwise(tmp_path, capsys):
    from granucond_fmu.cli import main

    _, s0 = _write_bcc_cell(tmp_path)
    scene, _ = periodic_lattice("bcc", 3)
    r = scene.particles.radius
    L = scene.box["box_hi"][0]
    assert main(["solve", str(tmp_path / "scene.toml"), "--effective-conductivity", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    s = np.asarray(d["effective_conductivity"])
    # JSON writes repr (exact): the lattice's closed form as above; eigh adds ~3 EPS/2 of sigma
    np.testing.assert_allclose(np.diag(s), s0, rtol=GEOMETRY_RTOL)
    np.testing.assert_allclose(d["eigenvalues"], s0, rtol=GEOMETRY_RTOL)
    assert d["bulk_material"] == "copper"
    assert d["bulk_conductivity"] == pytest.approx(1 / 1.7e-8, rel=roundings(2))  # 1 / rho
    phi = len(r) * 4 / 3 * math.pi * r[0] ** 3 / L ** 3
    # the sum of 54 sphere volumes and the formula's 6 operations, in either order
    assert d["volume_fraction"] == pytest.approx(phi, rel=roundings(2 * (len(r) + 6)))
    # 2 contacts / N: one division of integers
    assert d["coordination"] == pytest.approx(8.0, rel=roundings(2))
    assert d["contacts"] == 4 * len(r)
    assert d["eigenvalue_ratio"][0] == pytest.approx(s0 * 1.7e-8, rel=GEOMETRY_RTOL)
    # without the flag a scene without electrodes is one error line naming the key
    assert main(["solve", str(tmp_path / "scene.toml")]) == 2
    err = capsys.readouterr().err
    assert "meshes" in err and "at least two" in err and "--effective-conductivity" in err


def test_dem_packing_in_a_periodic_box_gives_the_same_tensor():
    """The DEM's contacts carry their image shifts: an FCC cell moved by the DEM (periodic
    [simulation] box, no gravity: every sphere in equilibrium) keeps the closed form."""
    from granucond_fmu.scene.schema import SIMULATION

    scene, s0 = periodic_lattice("fcc", 3)
    sim = {k: v.default for k, v in SIMULATION.items()}
    sim.update(duration=1e-5, gravity=[0.0, 0.0, 0.0], periodic=[True] * 3, box_lo=[0.0] * 3,
               box_hi=scene.box["box_hi"], vtk=False)
    scene.box, scene.simulation = None, sim
    scene.conductivity.solve_system = False  # no electrodes: nothing to solve while it moves
    s = Simulation(scene.validate())
    s.initialize()
    s.advance(2e-7)
    assert s.dem is not None and s.dem.steps > 0
    e = s.effective_conductivity()
    assert e.n_contacts == 6 * len(scene.particles.radius)
    # balanced to rounding (12 EPS of a ~3 N Hertz force on 4.7e-6 kg), a sphere moves ~1e-22 m in
    # 2e-7 s: the closed form's GEOMETRY_RTOL holds (measured 3.4e-14)
    np.testing.assert_allclose(np.diag(e.sigma), s0, rtol=GEOMETRY_RTOL)


def test_contact_points_across_a_periodic_face_lie_between_the_touching_images():
    scene, _ = periodic_lattice("sc", 4)
    net = build_network(scene)
    x, r = net.x, net.r
    wrapped = np.any(net.pshift != 0, axis=1)
    assert wrapped.sum() == 3 * 16  # one face of the 4x4x4 cell per axis
    to_i = np.linalg.norm(net.pos - x[net.pi], axis=1)
    to_j = np.linalg.norm(net.pos - (x[net.pj] + net.pshift), axis=1)
    delta = r[net.pi] + r[net.pj] - net.pd
    # the contact point x_i + (r_i - delta/2) n and its distances: ~8 roundings at the magnitude of
    # the positions and their images (<= 2 L) either side, against r - delta/2 (measured 2e-19 m)
    tol = roundings(16, 2 * np.abs(x).max())
    np.testing.assert_allclose(to_i, r[net.pi] - delta / 2, rtol=0, atol=tol)  # tol: above
    np.testing.assert_allclose(to_j, r[net.pj] - delta / 2, rtol=0, atol=tol)  # tol: above


def test_iterative_solvers_agree_with_the_factorisation():
    scene, _ = periodic_lattice("sc", 8)
    lo, hi, _ = scene.periodic_cell()
    net = build_network(scene)
    net.G = net.G * (np.random.default_rng(3).random(len(net.G)) < 0.6)
    ref = effective_conductivity(net, lo, hi, solver="direct")
    assert abs(ref.sigma[0, 1]) > 1e-4 * ref.sigma[0, 0]  # diluted: off-diagonal terms
    for name in ("cg_amg", "cg_jacobi"):
        e = effective_conductivity(net, lo, hi, solver=name, tol=1e-9)  # tol: a setting
        assert e.method == name and e.iterations > 3
        # the energy form is stationary: second order in w's error, (1e-9 L/d)^2 ~ 1e-16, plus the
        # sums' rounding, n EPS = 2e-13 (921 contacts); measured 1.1e-15
        np.testing.assert_allclose(e.sigma, ref.sigma, rtol=0, atol=1e-12 * ref.sigma.max())
        # the flux form: first order, tol L / d = 8e-9 for an error at the stop, which a Jacobi z
        # underestimates (by up to ||A^-1 D||): 1e-7 allows 12x; measured 1.4e-10
        assert e.flux_mismatch < 1e-7


def test_a_body_split_across_the_cell_is_refused():
    from granucond_fmu.errors import SetupError

    scene, _ = periodic_lattice("sc", 4)
    body = np.arange(len(scene.particles.radius))
    x = scene.particles.x
    L = scene.box["box_hi"][0]
    lo_face = np.flatnonzero(x[:, 0] < 0.2 * L)
    hi_face = np.flatnonzero(x[:, 0] > 0.8 * L)
    body[hi_face[0]] = body[lo_face[0]]  # one body of two spheres on opposite faces
    scene.particles.body = body
    with pytest.raises(SetupError, match="half the periodic cell"):
        Simulation(scene.validate()).effective_conductivity()


@pytest.mark.parametrize("particles_keys,flag,words", [
    ("periodic = [true, true, true]\n", True, ["box_lo", "box_hi", "periodic"]),
    ("periodic = [true, true, true]\nbox_lo = [0.0, 0.0, 0.0]\nbox_hi = [0.0015, 0.01, 0.01]\n",
     True, ["box_hi", "at least twice", "axis x"]),
    ("", True, ["effective conductivity needs a periodic cell", "periodic"]),
    ("periodic = [true, true, false]\nbox_lo = [0.0, 0.0, 0.0]\nbox_hi = [0.01, 0.01, 0.01]\n",
     True, ["periodic cell", "[true, true, false]"]),
])
def test_bad_periodic_cells_are_one_error_line(tmp_path, capsys, particles_keys, flag, words):
    from granucond_fmu.cli import main

    _write_cell(tmp_path, [[0.001, 0.001, 0.001], [0.0029, 0.001, 0.001]], [5e-4, 5e-4],
                particles_keys)
    args = ["solve", str(tmp_path / "scene.toml")] + (["--effective-conductivity"] if flag else [])
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("granucond: error:")
    for w in words:
        assert w in err[0], (w, err[0])


@pytest.mark.parametrize("command", [["run", "--quiet", "--no-plot"], ["netlist"],
                                     ["fmu", "build", "--scene"]])
def test_a_cell_without_electrodes_serves_no_other_command(tmp_path, capsys, command):
    from granucond_fmu.cli import main

    path, _ = _write_bcc_cell(tmp_path)
    args = command + [str(path)]
    if command[0] == "fmu":
        args += ["-o", str(tmp_path / "x.fmu")]
    elif command[0] == "run":
        args += ["--out", str(tmp_path / "out")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "meshes" in err[0] and "--effective-conductivity" in err[0]
    assert not (tmp_path / "x.fmu").exists()


def test_an_unconverged_solve_is_an_error_naming_the_keys():
    from granucond_fmu.errors import SolverError

    scene, _ = periodic_lattice("sc", 6)
    lo, hi, _ = scene.periodic_cell()
    net = build_network(scene)
    net.G = net.G * (np.random.default_rng(1).random(len(net.G)) < 0.7)
    with pytest.raises(SolverError, match="hypre_convergence_tolerance.*hypre_max_iterations"):
        effective_conductivity(net, lo, hi, solver="cg_jacobi", tol=1e-12, maxiter=2)  # settings


def test_random_packing_lies_below_the_voigt_bound():
    """On a jammed random cell sigma_eff lies below the Voigt bound (1/V) sum G b b^T (the
    dissipation of the trial field w = 0, which the solution minimises) in the Loewner order, and
    strictly: the fluctuations of a random packing lower it (by 1.6 % here, 7 contacts a sphere)."""
    from granucond_fmu.geometry.packings import jammed_periodic

    x, r, L = jammed_periodic(200, 0.5e-3, 0.65, 0.05, seed=3, iterations=300)
    scene = make_scene(x, r, meshes=[], box=([0.0] * 3, [L] * 3, [True] * 3))
    e = Simulation(scene).effective_conductivity()
    net = build_network(scene)
    b = branch_vectors(net)
    voigt = (b.T * net.G) @ b / L ** 3
    gap = np.linalg.eigvalsh(voigt - e.sigma)
    # the Loewner order to the rounding of the two sums of n terms (n EPS |voigt| at worst, 1.5e-13)
    assert gap.min() > -len(net.G) * EPS * np.abs(voigt).max()
    # strictly: measured 1.6 % below; w = 0 (no fluctuation solve) would give 0 %
    assert np.trace(e.sigma) < (1 - 1e-3) * np.trace(voigt)
    assert np.all(e.eigenvalues > 0) and e.wrapping_components == 1


def test_a_csv_packing_outside_its_periodic_box_is_moved_in_by_whole_periods(tmp_path, notes):
    """Spheres written a period or two outside the box (an unwrapped export) are the same packing:
    moved in along the periodic axes (the electrode plates, which meet no images, would miss them),
    inside ones untouched, and sigma_eff unchanged."""
    from granucond_fmu.geometry.periodic import wrap_into_box
    from granucond_fmu.scene.toml import load_scene

    scene, s0 = periodic_lattice("bcc", 3)
    x, r = scene.particles.x.copy(), scene.particles.radius
    L = scene.box["box_hi"][0]
    lo, hi = np.zeros(3), np.full(3, L)
    out = x.copy()
    out[::2, 0] += L
    out[1::4, 1] -= 2 * L
    xw, moved = wrap_into_box(out, lo, hi, [True, True, False])
    assert moved == len(np.flatnonzero((np.arange(len(x)) % 2 == 0) | (np.arange(len(x)) % 4 == 1)))
    # x + L (or - 2 L), then back: two roundings at |x| <= 3 L, 3 EPS L; 1e-15 L = 4.5 EPS L
    np.testing.assert_allclose(xw, x, rtol=0, atol=1e-15 * L)
    assert np.array_equal(wrap_into_box(x, lo, hi, [True] * 3)[0], x)  # inside: bit for bit
    box = (f"periodic = [true, true, true]\nbox_lo = [0.0, 0.0, 0.0]\n"
           f"box_hi = [{L!r}, {L!r}, {L!r}]\n")
    loaded = load_scene(_write_cell(tmp_path, out, r, box))
    assert "spheres moved into the periodic box" in notes.read()
    assert (loaded.particles.x >= 0).all() and (loaded.particles.x < L).all()
    np.testing.assert_allclose(loaded.particles.x, x, rtol=0, atol=1e-15 * L)  # as above
    sigma = Simulation(loaded).effective_conductivity().sigma
    np.testing.assert_allclose(np.diag(sigma), s0, rtol=GEOMETRY_RTOL)
