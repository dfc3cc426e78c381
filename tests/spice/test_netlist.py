"""Netlist export: conventions (names, 17-digit resistances, floors, rshunt, source signs), errors,
and the `granucond netlist` command. ngspice runs are in test_spice.py."""

import re

import numpy as np
import pytest

from granucond_fmu import cli, gallery
from granucond_fmu.spice import netlist
from granucond_fmu.errors import GranuCondError, SetupError
from granucond_fmu.network.build import ContactNetwork
from granucond_fmu.simulation import Simulation

ELEMENT = re.compile(r"^([RVI][A-Z]*\d+) (\S+) (\S+) (?:DC )?(\S+)$")
NODE = re.compile(r"^(0|n\d+|e\d+)$")


def elements(text):
    out = []
    for ln in text.splitlines()[1:]:
        if not ln or ln.startswith("*") or ln.startswith("."):
            continue
        m = ELEMENT.match(ln)
        assert m, f"not a plain SPICE element line: {ln!r}"
        out.append(m.groups())
    return out


def test_chain_netlist_round_trips_every_conductance_exactly():
    scene, R = gallery.chain(n=9)
    sim = Simulation(scene)
    sim.build()
    nl = netlist.build_netlist(sim)
    lines = nl.text.splitlines()
    assert lines[0].startswith("GranuCond contact network")
    assert lines[-2:] == [".op", ".end"]
    els = elements(nl.text)
    res = {name: float(v) for name, a, b, v in els if name.startswith("R")}
    for name, a, b, _ in els:
        assert NODE.match(a) and NODE.match(b)
    net = sim.network
    assert len(res) == len(net.G) + len(net.wG)
    for k, g in enumerate(net.G):
        assert res[f"R{k}"] == 1.0 / g  # repr: exact round trip, 17 significant digits
        assert res[f"R{k}"] > 0.0
    for k, g in enumerate(net.wG):
        assert res[f"RW{k}"] == 1.0 / g
    # series sum of what was written is the analytic chain resistance
    assert sum(res.values()) == pytest.approx(R, rel=1e-12)


def test_sources_and_their_signs():
    scene, _ = gallery.chain(n=4, lid_current=2.5e-3)
    text = netlist.netlist_text(Simulation(scene))
    els = {e[0]: e for e in elements(text)}
    # floor: V0 from e0 (+) to ground; lid: I1 from ground (n+) into e1 (n-): I enters the bed
    assert els["V0"] == ("V0", "e0", "0", "0.0")
    assert els["I1"] == ("I1", "0", "e1", "0.0025")
    assert "I0" not in els and "V1" not in els


def test_zero_current_electrode_has_no_source():
    scene, _ = gallery.zero_current_bridge()
    nl = netlist.build_netlist(Simulation(scene))
    els = {e[0]: e for e in elements(nl.text)}
    assert set(k for k in els if k[0] in "VI") == {"V0", "V2"}
    assert sum(1 for e in els.values() if "e1" in e[1:3]) == 2  # the bridge's two contacts


def _floating_scene():
    scene, R = gallery.chain(n=5)
    x = scene.particles.x
    r = scene.particles.radius[0]
    off = np.array([[10 * r, 0, 3 * r], [10 * r + 1.99 * r, 0, 3 * r],
                    [10 * r + 3.98 * r, 0, 3 * r], [-10 * r, 0, 3 * r]])
    return gallery.make_scene(np.vstack([x, off]), r, meshes=scene.meshes)


def test_floating_clusters_left_out_or_tied_by_rshunt():
    sim = Simulation(_floating_scene())
    out = netlist.build_netlist(sim)
    assert out.floating_clusters == 2 and out.floating_nodes == 4
    assert out.node_names[5:] == ["", "", "", ""]
    for k in range(5, 9):
        assert re.search(rf"\bn{k}\b", out.text) is None
    tied = netlist.build_netlist(sim, rshunt=1e6)
    shunts = [e for e in elements(tied.text) if e[0].startswith("RS")]
    # one tie per cluster, at its lowest node, to ground, with the given resistance
    assert sorted(shunts) == [("RS0", "n5", "0", "1000000.0"), ("RS1", "n8", "0", "1000000.0")]
    assert all(tied.node_names)
    with pytest.raises(GranuCondError, match="rshunt"):
        netlist.build_netlist(sim, rshunt=0.0)


def test_vanishing_contacts_open_and_subnormal_floor():
    net = ContactNetwork.from_edges(3, ["floor", "lid"], ni=[0, 1], nj=[1, 2], G=[1e-320, 0.0],
                                    wn=[0, 1], wm=[0, 1], wG=[2.0, 3.0])
    nl = netlist.build_netlist(net, ["voltage", "voltage"], [0.0, 1.0])
    els = {e[0]: e for e in elements(nl.text)}
    assert float(els["R0"][3]) == netlist.R_MAX  # 1/1e-320 overflows: written as the floor
    assert "R1" not in els  # G = 0: open, left out
    assert nl.node_names[2] == ""  # joined only by G = 0: floating
    assert all(float(e[3]) > 0 for k, e in els.items() if k.startswith("R"))


def test_result_export_and_errors():
    scene, _ = gallery.chain(n=3, voltage=2.0)
    sim = Simulation(scene)
    res = sim.solve()
    with pytest.raises(GranuCondError, match="kinds"):
        netlist.netlist_text(res)
    text = netlist.netlist_text(res, kinds=["voltage", "voltage"])
    assert "V1 e1 0 DC 2.0" in text
    assert text == netlist.netlist_text(sim)
    for m in scene.meshes:
        m.voltage, m.current = None, 1e-3
    with pytest.raises(SetupError, match="no voltage electrode"):
        netlist.netlist_text(Simulation(scene))


def test_cli_netlist_writes_the_default_bed(tmp_path, capsys):
    out = tmp_path / "bed.cir"
    bed = gallery.write_static_bed(tmp_path / "bed")  # the CLI's default is the die now
    assert cli.main(["netlist", str(bed), "-o", str(out)]) == 0
    text = out.read_text()
    scene = gallery.static_bed()
    sim = Simulation(scene)
    sim.build()
    n_res = sum(1 for ln in text.splitlines() if ln.startswith("R"))
    assert n_res == int((sim.network.G > 0).sum() + (sim.network.wG > 0).sum())
    assert "V1 e1 0 DC 0.001" in text
    assert "resistors" in capsys.readouterr().err
    # stdout form
    assert cli.main(["netlist", str(bed)]) == 0
    assert capsys.readouterr().out == text


def test_cli_netlist_error_is_one_line(tmp_path, capsys):
    """A netlist that cannot be written is one error line (the static bed: no note on stderr)."""
    bed = str(gallery.write_static_bed(tmp_path / "bed"))
    assert cli.main(["netlist", bed, "-o", str(tmp_path / "no" / "such" / "dir" / "x.cir")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("granucond: error: cannot write the netlist") and "Traceback" not in err
    assert len(err.splitlines()) == 1
