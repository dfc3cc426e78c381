"""ngspice runners: shared library (PySpice) and `ngspice -b` + binary rawfile, against the
analytic chain, each other and GranuCond; the quirks (library path, Note: lines, strictness)."""

import math
import os
import subprocess

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.spice import netlist, ngspice as spice
from granucond_fmu.simulation import Simulation
from tests.support import REFINE_FLOOR, roundings

needs_ngspice = pytest.mark.skipif(not spice.available(),
                                   reason="ngspice not installed (apt-get install -y ngspice "
                                          "libngspice0)")
RUNNERS = ["shared", "batch"]


def chain_netlist(n=10, **kw):
    scene, R = gallery.chain(n=n, **kw)
    sim = Simulation(scene)
    res = sim.solve()
    nl = netlist.build_netlist(sim)
    R_series = math.fsum((1 / sim.network.G).tolist() + (1 / sim.network.wG).tolist())
    return sim, res, nl, R, R_series


@needs_ngspice
@pytest.mark.parametrize("runner", RUNNERS)
def test_chain_resistance_from_ngspice_matches_series_sum_and_granucond(runner):
    sim, res, nl, R, R_series = chain_netlist(25)
    out = spice.run(nl.text, runner)
    assert out.runner == runner
    I_ng = -out.currents[nl.vsources[1]]  # into the bed from the lid
    I_floor = -out.currents[nl.vsources[0]]
    # ngspice's current is a drop of 1/26 V between potentials of <= 1 V that its LU of the 27-node
    # chain leaves within n EPS/2 of 1 V at worst: 26 x 27 EPS/2 = 7.8e-14 (measured 1.9e-14)
    assert 1.0 / I_ng == pytest.approx(R_series, rel=1e-13)
    # GranuCond's: Tellegen's sum, second order in its potentials' error (measured 0)
    assert 1.0 / res.state.mesh_current[1] == pytest.approx(R_series, rel=1e-13)
    assert R_series == pytest.approx(R, rel=1e-11)  # geometric formula (cancellation ~eps r/delta)
    assert I_floor == pytest.approx(-I_ng, rel=1e-13)  # as ngspice's I_ng above (measured 2.4e-14)
    phi = out.potential(nl.node_names)
    # GranuCond's potentials are refined to REFINE_FLOOR of the 1 V span, ngspice's LU leaves n
    # EPS/2 (n = 27) at worst; measured 4.2e-15 V
    assert np.max(np.abs(phi - res.state.potential)) <= REFINE_FLOOR + roundings(27)


@needs_ngspice
@pytest.mark.parametrize("runner", RUNNERS)
def test_current_source_pushes_current_into_the_bed(runner):
    I = 2.5e-3
    sim, res, nl, R, R_series = chain_netlist(7, lid_current=I)
    out = spice.run(nl.text, runner)
    v_lid = out.voltages["e1"]
    assert v_lid > 0  # current enters at the lid and leaves through the grounded floor
    # a potential itself, no drop taken: ngspice's LU of 9 nodes, ~9 EPS/2 (measured 1 ulp);
    # GranuCond's REFINE_FLOOR of the span (1.4e-14)
    assert v_lid == pytest.approx(I * R_series, rel=1e-13)
    assert v_lid == pytest.approx(res.state.mesh_voltage[1], rel=1e-13)
    assert -out.currents["v0"] == pytest.approx(-I, rel=1e-13)  # the floor takes I out


@needs_ngspice
def test_shared_and_batch_agree_to_the_last_bits_on_a_bed():
    scene = gallery.fcc_bed(300, jitter=2e-6, seed=2)
    nl = netlist.build_netlist(Simulation(scene))
    a = spice.run_shared(nl.text)
    b = spice.run_batch(nl.text)
    assert a.voltages.keys() == b.voltages.keys()
    d = max(abs(a.voltages[k] - b.voltages[k]) for k in a.voltages)
    assert d <= 1e-15  # the same Sparse 1.3 solve; the rawfile holds float64


@needs_ngspice
def test_note_lines_are_not_fatal_and_are_kept():
    """Stock PySpice 1.5 flags every stderr line not starting with 'Warning:' as an error (then
    exec_command raises NgSpiceCommandError), e.g. the 'Note:' lines of gmin stepping; the
    runner's callback keeps them as messages."""
    from PySpice.Spice.NgSpice.Shared import NgSpiceShared, ffi

    ng = spice.shared_instance()[0]
    line = ffi.new("char[]", b"stderr Note: Starting dynamic gmin stepping")
    ng.clear_output()
    NgSpiceShared._send_char(line, 0, ng._self_c)  # PySpice's own filter
    assert ng._error_in_stderr is True
    ng.clear_output()
    ng.notes.clear()
    type(ng)._send_char(line, 0, ng._self_c)  # ours
    assert not ng._error_in_stderr
    assert ng.notes == ["Note: Starting dynamic gmin stepping"]
    out = spice.run_shared("t\nV1 a 0 DC 1\nR1 a 0 2\n.op\n.end\n")
    assert out.currents["v1"] == -0.5


@needs_ngspice
@pytest.mark.parametrize("runner", RUNNERS)
def test_singular_circuit_is_refused_not_returned_with_gmin(runner):
    # a resistor floating between b and c: ngspice falls back to gmin/source stepping and a
    # transient op, returns v(a) = 0.999999999999 V and exits 0; the runners refuse
    text = "t\nV1 a 0 DC 1\nR1 a 0 1\nR2 b c 1\n.op\n.end\n"
    with pytest.raises(spice.SpiceError, match="singular matrix"):
        spice.run(text, runner)
    loose = spice.run(text, runner, strict=False) if runner == "batch" else spice.run_shared(
        text, strict=False)
    assert loose.voltages["a"] != 1.0  # what strict=False would have let through


@needs_ngspice
@pytest.mark.parametrize("runner", RUNNERS)
def test_bad_netlist_and_zero_resistance_are_spice_errors(runner):
    with pytest.raises(spice.SpiceError):
        spice.run("t\nV1 a 0 DC 1\nR1 a 0 abc\n.op\n.end\n", runner)
    # R = 0: ngspice silently makes it 1 mOhm; refused
    with pytest.raises(spice.SpiceError, match="1 mOhm"):
        spice.run("t\nV1 a 0 DC 1\nR1 a b 0\nR2 b 0 1\n.op\n.end\n", runner)


@needs_ngspice
def test_rawfile_reader_binary_and_ascii(tmp_path):
    cir = tmp_path / "t.cir"
    cir.write_text("t\nV1 a 0 DC 1\nR1 a b 3\nR2 b 0 1e-300\n.op\n.end\n")
    for ascii_ in ("0", "1"):
        raw = tmp_path / f"t{ascii_}.raw"
        subprocess.run(["ngspice", "-b", "-r", str(raw), str(cir)], capture_output=True,
                       env=dict(os.environ, SPICE_ASCIIRAWFILE=ascii_), check=True)
        (pl,) = spice.read_rawfile(raw)
        assert pl["plotname"] == "Operating Point"
        assert [n.lower() for n in pl["names"]] == ["v(a)", "v(b)", "i(v1)"]
        a, b, i = pl["data"][0]
        assert a == 1.0 and i == -1.0 / 3.0
        assert b == pytest.approx(1e-300 / 3.0, rel=1e-15)  # a 6-digit print would say 0


def test_missing_ngspice_says_how_to_install(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("NGSPICE", raising=False)
    with pytest.raises(spice.SpiceNotInstalled, match="apt-get install -y ngspice libngspice0"):
        spice.run_batch("t\n.end\n")
    monkeypatch.setenv("NGSPICE_LIBRARY_PATH", str(tmp_path / "libngspice.so.0"))
    with pytest.raises(spice.SpiceNotInstalled, match="apt-get install"):
        spice.shared_library_path()


@needs_ngspice
def test_library_path_is_the_versioned_debian_library(monkeypatch):
    monkeypatch.delenv("NGSPICE_LIBRARY_PATH", raising=False)
    p = spice.shared_library_path()
    assert os.path.exists(p) and "libngspice.so" in p
