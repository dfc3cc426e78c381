"""The bed as a SPICE subcircuit (spice.netlist.build_subckt), full and reduced to the pins'
conductance matrix: ngspice between sources against `granucond solve` and port_conductances(),
the reduced form against the full one, floating clusters and open pins, pin names, the Laplacian
checks of the reduced form, and `granucond netlist --subckt`."""

import json
from fractions import Fraction

import numpy as np
import pytest

from granucond_fmu import cli, gallery
from granucond_fmu.errors import GranuCondError, SetupError
from granucond_fmu.geometry.primitives import plate
from granucond_fmu.network.build import ContactNetwork
from granucond_fmu.scene import Mesh, load_scene
from granucond_fmu.simulation import Simulation
from granucond_fmu.spice import netlist, ngspice as spice

# Y = port_conductances(): each entry a mesh's Kirchhoff sum in a unit solve (1 V span) refined to
# 64 EPS of the span per potential, so |dY_am| <= 64 EPS sum_a G_wall, and sum_a G_wall <= 3 max|Y|
# on these beds (measured 1.0 .. 3.0): 4.3e-14 max|Y| per entry at worst, 1.3e-13 for a row sum

needs_ngspice = pytest.mark.skipif(not spice.available(),
                                   reason="ngspice not installed (apt-get install -y ngspice "
                                          "libngspice0)")


def wrapped(sc, volts, *, include=None):
    """A closed circuit: V<m> p<m> 0 DC volts[m] on every pin of the subcircuit `sc` (a Subckt, or
    its name when `include` gives the file that holds it), X1 between them."""
    body = f".include {include}\n" if include else sc.text
    name = sc if include else sc.name
    src = "".join(f"V{m} p{m} 0 DC {float(v)!r}\n" for m, v in enumerate(volts))
    pins = " ".join(f"p{m}" for m in range(len(volts)))
    return f"wrapper\n{body}{src}X1 {pins} {name}\n.op\n.end\n"


def pin_currents(sc, volts, **kw):
    """Currents [A] from each source into the bed's pins, by ngspice (-i(V<m>))."""
    out = spice.run(wrapped(sc, volts, **kw))
    return np.array([-out.currents[f"v{m}"] for m in range(len(volts))])


def spice_Y(sc, **kw):
    """The pins' conductance matrix [S] in ngspice: drive each pin in turn at 1 V, the others 0."""
    k = len(sc.pins)
    return np.column_stack([pin_currents(sc, np.eye(k)[j], **kw) for j in range(k)])


def bed_with_side_electrode(n=300, contrast=1.0, seed=3):
    """A perturbed FCC bed between floor (0 V) and lid (1 V), a third voltage electrode pressed
    into one side (0.5 V): three pins, every off-diagonal of Y nonzero."""
    scene = gallery.fcc_bed(n, seed=seed, jitter=3e-6, contrast=contrast)
    x, r = scene.particles.x, scene.particles.radius
    xs = float(np.max(x[:, 0] + r)) - 1e-6
    c = x.mean(axis=0)
    h = 0.5 * float(np.ptp(x[:, 2]))
    side = Mesh("side", plate((xs, c[1], c[2]), h, h, "x", n=1), "copper", voltage=0.5)
    mats = ([gallery.copper(), gallery.copper("b", rho=gallery.RHO_CU / contrast)]
            if contrast != 1.0 else None)
    return gallery.make_scene(x, r, meshes=list(scene.meshes) + [side], materials=mats,
                              material=scene.particles.material)


def test_reduced_port_matrix_is_a_laplacian_and_its_resistors_realise_it():
    """No ngspice: Y of a 3-electrode bed has Y_ab < 0, zero row sums, and the resistors written
    give back Y (diagonal = -sum of the off-diagonals) to rounding; k(k-1)/2 lines."""
    sim = Simulation(bed_with_side_electrode(200))
    sc = netlist.build_subckt(sim, "BED", reduced=True)
    Y = sim.port_conductances()
    assert Y.shape == (3, 3) and (Y[~np.eye(3, dtype=bool)] < 0).all()
    # a row sum: 1.3e-13 max|Y| at worst (above; the diagonal's max is max|Y|), measured 7e-15
    assert np.abs(Y.sum(axis=1)).max() < 1e-12 * Y.diagonal().max()
    assert set(sc.pin_R) == {(0, 1), (0, 2), (1, 2)}
    Yr = np.zeros((3, 3))
    for (a, b), R in sc.pin_R.items():
        Yr[a, b] = Yr[b, a] = -1.0 / R
    np.fill_diagonal(Yr, -Yr.sum(axis=1))
    # off the diagonal -1/(-1/Y_ab), 2 roundings; on it Y's row sum (1.3e-13 max|Y| at worst, which
    # the former 1e-13 did not cover; measured 7.5e-15)
    assert np.abs(Yr - Y).max() < 1e-12 * np.abs(Y).max()
    lines = [ln for ln in sc.text.splitlines() if ln[:1] == "R"]
    assert len(lines) == 3 and lines[0].split()[:3] == ["R0_1", "floor", "lid"]
    assert sc.text.splitlines()[-1] == ".ends BED"


@needs_ngspice
@pytest.mark.parametrize("reduced", [False, True])
def test_two_electrode_subckt_between_sources_is_the_solved_bed_resistance(reduced):
    scene = gallery.fcc_bed(300, jitter=2e-6, seed=2)
    sim = Simulation(scene)
    res = sim.solve()
    sc = netlist.build_subckt(sim, "BED", reduced=reduced)
    assert sc.pins == ["floor", "lid"] and sc.pin_nodes == ["floor", "lid"]
    assert ".subckt BED floor lid" in sc.text and "V" not in {ln[:1] for ln in
                                                               sc.text.splitlines()}
    I = pin_currents(sc, [0.0, 1.0])  # X1 0-side pin on ground, 1 V on the lid
    R_spice = 1.0 / I[1]
    # ngspice's plate currents: Kirchhoff sums of one LU solve, its potentials a few EPS of 1 V
    # against plate-contact drops ~1/20 V: ~20 x a few EPS/2 (measured 6e-15 full, 0 reduced)
    assert I[0] == pytest.approx(-I[1], rel=1e-13)
    # and GranuCond's R (Tellegen's sum: second order in its refinement floor)
    assert R_spice == pytest.approx(res.electric_resistance, rel=1e-12)
    assert res.electric_resistance > 0 and np.isfinite(res.electric_resistance)


@needs_ngspice
@pytest.mark.parametrize("contrast", [1.0, 1e12])
def test_three_electrodes_port_matrix_in_ngspice_full_and_reduced(contrast):
    """Y from ngspice (each pin driven in turn) equals Simulation.port_conductances() (the FMU's
    Y_a_b) for the full and the reduced subcircuit. At 1e12 contrast ngspice's solve of the full
    bed keeps only ~-log10(eps C) digits of the small conductances (validation/README.md:
    ngspice error ~ eps C of the span): the reduced form keeps GranuCond's digits."""
    sim = Simulation(bed_with_side_electrode(300, contrast=contrast))
    Y = sim.port_conductances()
    full = netlist.build_subckt(sim, "BED")
    red = netlist.build_subckt(sim, "BED", reduced=True)
    assert full.pins == red.pins == ["floor", "lid", "side"] == full.pin_nodes
    assert ".subckt BED floor lid side" in full.text and "*   2: side = mesh 'side'" in red.text
    Yf, Yr = spice_Y(full), spice_Y(red)
    scale = np.abs(Y).max()
    # the reduced form's own rounding (as in the first test) and ngspice's solve of 3 resistors
    # between sources (a few roundings); measured 34 EPS and 91 EPS of scale
    assert np.abs(Yr - Y).max() <= 1e-12 * scale
    # measured: 1e-16 at contrast 1, 1e-4 at 1e12 (ngspice's loss, not GranuCond's)
    assert np.abs(Yf - Y).max() <= (1e-12 if contrast == 1.0 else 1e-3) * scale
    # terminal currents of the two forms at the scene's own electrode values (0 V, 1 V, 0.5 V)
    v = [0.0, 1.0, 0.5]
    If, Ir = pin_currents(full, v), pin_currents(red, v)
    st = sim.solve().state
    # Y v and a fresh solve's Kirchhoff sums: 2 x 1.3e-13 max|Y| |v| at worst (measured 106 EPS)
    assert np.abs(Ir - st.mesh_current).max() <= 1e-12 * np.abs(st.mesh_current).max()
    if contrast == 1.0:
        # ngspice's LU of the full bed: a few EPS of 1 V on drops of ~1/20 V (measured 58 EPS)
        assert np.abs(Ir - If).max() <= 1e-12 * np.abs(If).max()


def exact_Y(net):
    """The pins' conductance matrix of a small network in exact rational arithmetic: the
    Laplacian's Schur complement onto the meshes (Kron reduction), each G read exactly."""
    N, M = net.n_nodes, net.n_meshes
    L = [[Fraction(0)] * (N + M) for _ in range(N + M)]
    edges = list(zip(net.ni.tolist(), net.nj.tolist(), net.G.tolist()))
    edges += list(zip(net.wn.tolist(), (N + net.wm).tolist(), net.wG.tolist()))
    for a, b, g in edges:
        if a != b and g > 0:
            g = Fraction(g)
            L[a][a] += g
            L[b][b] += g
            L[a][b] -= g
            L[b][a] -= g
    for p in range(N):
        if L[p][p] == 0:
            continue
        for i in range(N + M):
            if i != p and L[i][p] != 0:
                f = L[i][p] / L[p][p]
                L[i] = [x - f * y for x, y in zip(L[i], L[p])]
    return np.array([[float(L[N + a][N + b]) for b in range(M)] for a in range(M)])


def contrast_network():
    """By hand: three pins, a path of 1e6 S contacts and a path of 1e-6 S ones (1e12 contrast),
    a cross-link, and a floating two-node cluster (nodes 6, 7) that touches no pin."""
    ni = [0, 1, 2, 3, 4, 1, 6]
    nj = [1, 2, 3, 4, 5, 4, 7]
    G = [1e6, 1e6, 1e-6, 1e-6, 1e6, 3e-3, 2.0]
    wn = [0, 2, 5, 3]
    wm = [0, 1, 2, 2]
    wG = [1e6, 1e6, 1e-6, 5.0]
    return ContactNetwork.from_edges(8, ["a", "b", "c"], ni, nj, G, wn, wm, wG)


@needs_ngspice
def test_contrast_network_against_exact_arithmetic_and_floating_cluster_left_out_or_tied():
    """1e12 contrast by hand: the reduced subcircuit in ngspice gives the exact (rational) pin
    currents to 1e-12; the full one too where ngspice keeps the digits, and within its first-order
    bound where a stiff contact's current is a difference of nearly equal potentials (measured
    4.6e-9 with pin c driven). The floating cluster is left out, or tied to the first pin by
    rshunt without changing a current."""
    net = contrast_network()
    full = netlist.build_subckt(net, "NET")
    tied = netlist.build_subckt(net, "NET", rshunt=1e3)
    red = netlist.build_subckt(net, "NET", reduced=True)
    assert full.floating_clusters == 1 and full.floating_nodes == 2
    assert full.node_names[6] == full.node_names[7] == ""
    assert "n6" not in full.text and "RS0 n6 a 1000.0" in tied.text  # tied to the first pin
    assert tied.node_names[6] == "n6" and full.open_pins == []
    Ye = exact_Y(net)
    # the strong series path (1e6 S contacts, Y ~ 2.5e5 S) in a handful of roundings: 1e-15 =
    # 9 EPS/2 of max|Y| (measured 2.1 EPS/2)
    assert np.abs(red.Y - Ye).max() <= 1e-15 * np.abs(Ye).max()
    # -1e-6 S-ish beside 2.5e5 S, to its own digits (measured 1e-15): a reduction that mixed the
    # strong path in would keep only eps x 1e12 = 2e-4 of it
    assert red.Y[0, 2] == pytest.approx(Ye[0, 2], rel=1e-12)
    rng = np.random.default_rng(5)
    for v in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], rng.uniform(-2, 2, 3)):
        Ie = Ye @ np.asarray(v)
        If, It, Ir = (pin_currents(s, v) for s in (full, tied, red))
        # ngspice's 3-resistor solve between sources, sums of (V_a - V_b) / R: measured <= 114
        # EPS/2 of max|Ie| (v up to 2 V); 1e-12 = 4500 EPS/2
        assert np.abs(Ir - Ie).max() <= 1e-12 * np.abs(Ie).max()
        # the full form: first order in ngspice's potentials where a 1e6 S contact's current is a
        # difference of nearly equal potentials; measured 4.6e-9 with pin c driven: 20x that
        assert np.abs(If - Ie).max() <= 1e-7 * np.abs(Ie).max()
        assert np.array_equal(It, If)  # the tie carries nothing: the same solve, bit for bit
        # Kirchhoff over the pins: three currents' rounding (measured 5 EPS of max|Ie|)
        assert abs(Ir.sum()) <= 1e-12 * np.abs(Ie).max()


@needs_ngspice
def test_pin_without_contact_is_open_in_both_forms():
    """A pin no contact touches: no element inside, open_pins names it, no current through it in
    ngspice whatever its source, and the reduced form has no resistor at it."""
    net = ContactNetwork.from_edges(2, ["floor", "lid", "loose"], [0], [1], [4.0],
                                    [0, 1], [0, 1], [2.0, 2.0])
    for reduced in (False, True):
        sc = netlist.build_subckt(net, "B", reduced=reduced)
        assert sc.open_pins == ["loose"]
        assert "loose = mesh 'loose' (open" in sc.text
        I = pin_currents(sc, [0.0, 1.0, 0.3])
        assert I[2] == 0.0
        # 1 V over 1/2 + 1/4 + 1/2 Ohm in series: exact resistances, ngspice's LU of 4 nodes (a
        # few roundings); 1e-14 = 45 EPS/2
        assert I[1] == pytest.approx(0.8, rel=1e-14)
    assert set(netlist.build_subckt(net, "B", reduced=True).pin_R) == {(0, 1)}


@needs_ngspice
def test_pin_named_gnd_is_renamed_since_ngspice_makes_it_ground():
    """ngspice reads a node `gnd` as ground 0, even as a subcircuit pin: a mesh `gnd` would be
    shorted to ground inside the bed. pin_names makes it e_gnd."""
    net = ContactNetwork.from_edges(1, ["top", "gnd"], [], [], [], [0, 0], [0, 1], [1.0, 1.0])
    sc = netlist.build_subckt(net, "B")
    assert sc.pin_nodes == ["top", "e_gnd"]
    I = pin_currents(sc, [1.0, 0.5])
    assert I[0] == pytest.approx(0.25, rel=1e-14)  # 0.5 V over 2 Ohm: a few roundings
    naive = sc.text.replace("e_gnd", "gnd")
    out = spice.run(wrapped(sc, [1.0, 0.5]).replace(sc.text, naive))
    assert -out.currents["v0"] == pytest.approx(0.5, rel=1e-14)  # 1 V over 2 Ohm, as above


def test_pin_names_are_spice_identifiers_and_unique():
    got = netlist.pin_names(["floor", "lid-top", "3rd", "n12", "Floor", "0", "die wall", "gnd",
                             "_x"])
    assert got == ["floor", "lid_top", "e_3rd", "e_n12", "Floor_4", "e_0", "die_wall", "e_gnd",
                   "e__x"]
    assert all(netlist.SPICE_NAME.match(p) for p in got)
    assert netlist.pin_names(["a_2", "a", "a"]) == ["a_2", "a", "a_2_2"]
    assert len({p.lower() for p in got}) == len(got)


def test_subckt_name_is_validated_and_rshunt_refused_for_reduced():
    net = contrast_network()
    for bad in ("1BED", "BED-1", "", "B ED", "b\u00e9d"):
        with pytest.raises(GranuCondError, match="is not a SPICE identifier") as e:
            netlist.build_subckt(net, bad)
        assert repr(bad) in str(e.value)
    with pytest.raises(GranuCondError, match="rshunt"):
        netlist.build_subckt(net, "BED", reduced=True, rshunt=1e3)


def test_port_resistors_clips_rounding_and_refuses_what_is_not_a_laplacian():
    Y = np.array([[3.0, -1.0, -2.0], [-1.0, 1.0, 0.0], [-2.0, 0.0, 2.0]])
    res, clipped = netlist.port_resistors(Y)
    assert res == {(0, 1): 1.0, (0, 2): 0.5} and clipped == 0  # Y_12 = 0: no resistor
    e = 1e-13
    Yc = np.array([[3.0, -1.0 - e, -2.0], [-1.0 - e, 1.0, e], [-2.0, e, 2.0 - e]])
    res, clipped = netlist.port_resistors(Yc)
    assert set(res) == {(0, 1), (0, 2)} and clipped == 1
    Yp = np.array([[1.0, 0.1, -1.1], [0.1, 1.0, -1.1], [-1.1, -1.1, 2.2]])
    with pytest.raises(SetupError, match="positive off-diagonal"):
        netlist.port_resistors(Yp)
    with pytest.raises(SetupError, match="row sum"):
        netlist.port_resistors(np.array([[2.0, -1.0], [-1.0, 1.0]]))  # a conductance to ground
    with pytest.raises(SetupError, match="not symmetric"):
        netlist.port_resistors(np.array([[1.0, -1.0, 0.0], [-0.5, 1.0, -0.5],
                                         [-0.5, 0.0, 0.5]]))
    with pytest.raises(SetupError, match="finite"):
        netlist.port_resistors(np.array([[np.nan, 0.0], [0.0, 0.0]]))


def test_reduced_form_from_an_iterative_solve_is_as_good_as_its_tolerance():
    """A scene solved by CG-AMG (as `auto` chooses beyond the direct limit): Y to about the
    tolerance of the direct one, the Laplacian checks pass at 1e4 x the tolerance, the header
    says which solver; a current electrode in the scene does not change the pins' Y."""
    Ys = {}
    for solver in ("direct", "cg_amg"):
        scene = bed_with_side_electrode(300)
        scene.conductivity.solver = solver
        scene.mesh_by_id("side").voltage, scene.mesh_by_id("side").current = None, 1e-3
        sc = netlist.build_subckt(Simulation(scene), "BED", reduced=True)
        assert (f"unit solves ({solver}" in sc.text) and len(sc.pin_R) == 3
        Ys[solver] = sc.Y
    ref = Simulation(bed_with_side_electrode(300)).port_conductances()  # all voltage electrodes
    # two factorisations' Y, 4.3e-14 max|Y| an entry each at worst (above); measured 0.7 EPS
    assert np.abs(Ys["direct"] - ref).max() <= 1e-13 * np.abs(ref).max()
    err = np.abs(Ys["cg_amg"] - ref).max() / np.abs(ref).max()
    # first order in the potentials' error, 2.5 tol (AMG's z to the error, tests/solvers/test_amg)
    # x sum G_wall <= 3 max|Y|: 7.5e-7 for tol = 1e-7; measured 4e-15 (the refinement overshoots)
    assert 0 < err < 1e-5


def test_reduced_file_size_does_not_grow_with_the_bed():
    sizes = {}
    for n in (200, 2000):
        sim = Simulation(bed_with_side_electrode(n))
        full = netlist.build_subckt(sim, "BED")
        red = netlist.build_subckt(sim, "BED", reduced=True)
        assert sum(ln[:1] == "R" for ln in red.text.splitlines()) == 3
        sizes[n] = (len(full.text), len(red.text))
    assert sizes[2000][0] > 8 * sizes[200][0]  # full: a line per contact
    assert abs(sizes[2000][1] - sizes[200][1]) <= 10  # reduced: the counts' digits in a comment


def pillar_scene(folder, half_width=2e-3):
    """gallery.write_static_bed's scene file with only the spheres of a central pillar
    (|x|, |y| < half_width about the bed's centre; 288 of 2048 at 2 mm): the same floor and lid,
    a bed that ngspice solves in ~0.02 s (the whole 2048-sphere bed takes ~13 s)."""
    path = gallery.write_static_bed(folder)
    csv = path.parent / "particles.csv"
    a = np.loadtxt(csv, delimiter=",", skiprows=1)
    keep = np.all(np.abs(a[:, :2] - a[:, :2].mean(axis=0)) < half_width, axis=1)
    np.savetxt(csv, a[keep], delimiter=",", header="x,y,z,radius", comments="", fmt="%.17g")
    return path


def cli_subckt_resistance(scene_path, out, flags, capsys):
    """`granucond netlist SCENE --subckt BED -o out [flags]`, then `.include out`, `X1 0 top BED`,
    `V1 top 0 DC 1` in ngspice: the bed resistance 1/I [Ohm]."""
    assert cli.main(["netlist", str(scene_path), "--subckt", "BED", "-o", str(out), *flags]) == 0
    err = capsys.readouterr().err
    assert f"{out}: .subckt BED floor lid ({'reduced' if flags else 'full'})" in err
    text = out.read_text()
    assert "X1 <floor> <lid> BED" in text and ".include" in text
    circuit = f"bed\n.include {out}\nX1 0 top BED\nV1 top 0 DC 1\n.op\n.end\n"
    I = -spice.run(circuit).currents["v1"]
    # the floor on a 0 V source instead of on ground: another matrix, another rounding
    assert pin_currents("BED", [0.0, 1.0], include=out)[1] == pytest.approx(I, rel=1e-13)
    return 1.0 / I


@needs_ngspice
def test_cli_netlist_subckt_included_in_a_wrapper_gives_the_solved_resistance(tmp_path, capsys):
    scene_path = pillar_scene(tmp_path / "bed")
    R = Simulation(load_scene(scene_path)).solve().electric_resistance
    assert cli.main(["solve", str(scene_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["electric_resistance"] == R  # granucond solve's
    for flags, lib in (([], "bed.lib"), (["--reduced"], "bed_r.lib")):
        # ngspice's LU of the bed (its currents to ~60 EPS/2, measured on the 300-sphere bed
        # above) and the netlist's 1/G (a rounding each): 1e-12 = 4500 EPS/2
        assert cli_subckt_resistance(scene_path, tmp_path / lib, flags, capsys) == pytest.approx(
            R, rel=1e-12)
    assert cli.main(["netlist", str(scene_path), "--reduced"]) == 2
    assert "--subckt NAME" in capsys.readouterr().err
    assert cli.main(["netlist", str(scene_path), "--subckt", "9x"]) == 2
    assert "'9x' is not a SPICE identifier" in capsys.readouterr().err


@pytest.mark.slow
@needs_ngspice
def test_cli_subckt_of_the_whole_static_bed(tmp_path, capsys):
    """The 2048-sphere static bed (ngspice ~13 s for the full form, ~0.01 s for the reduced)."""
    scene_path = gallery.write_static_bed(tmp_path / "bed")
    R = Simulation(load_scene(scene_path)).solve().electric_resistance
    for flags, lib in (([], "bed.lib"), (["--reduced"], "bed_r.lib")):
        assert cli_subckt_resistance(scene_path, tmp_path / lib, flags, capsys) == pytest.approx(
            R, rel=1e-12)  # as in the test above


# --- subcircuit names ngspice cannot take -------------------------------------------------------

@needs_ngspice
@pytest.mark.parametrize("name", ["gnd", "GND", "Gnd", "temper", "TEMPER"])
def test_subckt_named_gnd_or_temper_is_refused_naming_it(name):
    """`gnd` is ground to ngspice wherever a name stands: `X1 0 top gnd` names no subcircuit
    (ngspice: 'Too few parameters for subcircuit type "0"'); `temper` crashes ngspice-39. The
    name is the user's (their instance line calls it), so it is refused, not renamed; the same
    bed under a legal name, instanced in a deck, gives the bed's resistance in ngspice."""
    scene = gallery.fcc_bed(108, jitter=2e-6, seed=2)
    sim = Simulation(scene)
    R = sim.solve().electric_resistance
    with pytest.raises(GranuCondError, match=rf"subcircuit name '{name}' cannot name a "
                                             "subcircuit: ngspice"):
        netlist.build_subckt(sim, name)
    sc = netlist.build_subckt(sim, "BED")
    I = pin_currents(sc, [0.0, 1.0])
    # one solve of the same conductances in ngspice's LU: rounding only (the two-electrode test)
    assert 1.0 / I[1] == pytest.approx(R, rel=1e-12)
    if name.lower() == "gnd":
        # what the refusal spares: the subcircuit written under that name fails in ngspice
        deck = wrapped(sc, [0.0, 1.0]).replace(" BED", f" {name}")
        with pytest.raises(spice.SpiceError, match=r"(?i)(too few parameters|unknown subckt)"):
            spice.run_batch(deck)


@needs_ngspice
def test_pin_named_temper_is_renamed_since_it_crashes_ngspice():
    """A mesh id `temper` (any case) gets the pin e_temper, which ngspice runs: 1 V over the two
    1 Ohm contacts in series gives 0.5 A (exact in binary)."""
    net = ContactNetwork.from_edges(1, ["Temper", "lid"], [], [], [], [0, 0], [0, 1], [1.0, 1.0])
    sc = netlist.build_subckt(net, "B")
    assert sc.pin_nodes == ["e_Temper", "lid"]
    I = pin_currents(sc, [1.0, 0.0])
    assert I[0] == 0.5
    assert netlist.pin_names(["temper", "TEMPER", "temperature"]) == ["e_temper", "e_TEMPER_1",
                                                                      "temperature"]


def test_cli_netlist_refuses_a_subckt_named_gnd_in_one_line(tmp_path, capsys):
    assert cli.main(["netlist", "--subckt", "gnd", "-o", str(tmp_path / "bed.lib")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("granucond: error: --subckt 'gnd' cannot name")
    assert not (tmp_path / "bed.lib").exists()
