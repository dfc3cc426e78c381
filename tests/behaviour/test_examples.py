"""Smoke tests of examples/compaction and examples/percolation: their core functions on tiny
configurations (the example modules are imported by path)."""

from __future__ import annotations

import importlib.util
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from granucond_fmu.gallery import make_scene, plate_mesh
from granucond_fmu.scene import load_scene
from granucond_fmu.simulation import Simulation

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _load(name):
    path = EXAMPLES / name / "run_example.py"
    spec = importlib.util.spec_from_file_location(f"example_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def perc():
    return _load("percolation")


@pytest.fixture(scope="module")
def comp():
    return _load("compaction")


# --- percolation ----------------------------------------------------------------------------------

def test_percolation_phi_zero_is_all_insulating(perc):
    x, radius, u, geom = perc.packing(256, seed=3, polydisperse=0.0)
    G, n_cu, floating, carrying, z = perc.solve_bed(x, radius, np.zeros(len(x), bool), geom)
    assert n_cu == 0 and floating == 0 and carrying == 0 and z == 0.0
    assert G == 0.0


def test_percolation_phi_one_equals_single_material_bed(perc):
    x, radius, u, geom = perc.packing(256, seed=3, polydisperse=0.01)
    G1, n_cu, floating, carrying, z = perc.solve_bed(x, radius, np.ones(len(x), bool), geom)
    assert n_cu == len(x)
    c = geom["center"][:2]
    meshes = [plate_mesh("floor", geom["zlo"], geom["size"], center_xy=c, voltage=0.0),
              plate_mesh("lid", geom["zhi"], geom["size"], center_xy=c, voltage=perc.VOLTAGE)]
    ref = Simulation(make_scene(x, radius, meshes=meshes)).solve()  # copper only, group "all"
    G_ref = abs(ref.state.mesh_current[ref.state.mesh_ids.index("lid")]) / perc.VOLTAGE
    assert G_ref > 0
    # the same network, both solved directly (256 spheres: auto), refined to 64 eps of the span;
    # G from Tellegen's sum over ~800 contacts (pairwise, ~20 eps); 1e-9 catches a lost sphere
    assert G1 == pytest.approx(G_ref, rel=1e-9)
    assert floating == ref.state.floating_nodes
    assert 4.0 < z < 8.0  # the +-1 % radius spread leaves about 6 contacts per sphere


def test_percolation_sweep_monotone_and_spanning(perc):
    phis = (0.0, 0.1, 0.5, 0.8, 1.0)
    rows = perc.sweep(n=256, phis=phis, seeds=(1, 2), families={"FCC": 0.0})
    assert len(rows) == 2 * len(phis)
    for seed in (1, 2):
        g = [r["G_norm"] for r in rows if r["seed"] == seed]
        # nested copper sets: Rayleigh monotonicity, up to the solver tolerance
        assert all(b >= a * (1 - 1e-6) for a, b in zip(g, g[1:]))
        assert g[0] == 0.0 and g[-1] == pytest.approx(1.0, rel=1e-12)
        by_phi = {r["phi"]: r for r in rows if r["seed"] == seed}
        assert by_phi[0.0]["spans"] == 0 and by_phi[0.0]["carrying_fraction"] == 0.0
        assert by_phi[0.1]["spans"] == 0 and by_phi[0.1]["carrying_fraction"] == 0.0
        assert by_phi[0.8]["spans"] == 1 and 0.2 < by_phi[0.8]["G_norm"] < 1.0
        assert by_phi[1.0]["carrying_fraction"] > 0.95
    pc = perc.threshold(rows, "FCC")
    assert 0.1 < pc < 0.5


def test_percolation_threshold_interpolates(perc):
    rows = [dict(family="f", phi=p, spans=s) for p, s in
            [(0.1, 0), (0.1, 0), (0.2, 0), (0.2, 1), (0.3, 1), (0.3, 1)]]
    # span fraction 0, 0.5, 1: the threshold is where it first reaches 1/2 (a linear
    # interpolation: a few roundings, within approx's 1e-6)
    assert perc.threshold(rows, "f") == pytest.approx(0.2)
    rows = [dict(family="f", phi=p, spans=s) for p, s in [(0.1, 0), (0.3, 1)]]
    assert perc.threshold(rows, "f") == pytest.approx(0.2)
    assert math.isnan(perc.threshold([dict(family="f", phi=0.1, spans=0)], "f"))


# --- compaction -----------------------------------------------------------------------------------

def test_compaction_scene_holds(comp):
    scene = load_scene(comp.SCENE)
    h = comp.holds(scene)
    assert [p for _, _, p, _ in h] == [5e3, 1e4, 2e4, 4e4, 8e4]
    # differences of the scene's times: a rounding each, within approx's 1e-6
    assert all(t1 - t0 == pytest.approx(0.02) for t0, t1, _, _ in h)
    assert h[-1][1] == pytest.approx(scene.simulation["duration"])
    assert len(scene.particles.radius) == 600
    assert scene.conductivity.skin_distance == pytest.approx(1e-6)  # a value read: approx's 1e-6


@pytest.mark.slow
def test_compaction_resistance_falls_with_pressure(comp):
    scene = comp.small_scene(n_particles=200, hold=0.01, pressures=(2e4, 8e4))
    rec, settled = comp.run_compaction(scene, sample=5e-4)
    assert len(settled) == 2
    lo, hi = settled
    for s in settled:  # the servo has settled on its target
        # the servo's force oscillates about the target at the bed's contact stiffness while it
        # holds; 20 % tells a settled hold from one not reached (the other target is 4x off)
        assert s["force"] == pytest.approx(s["target_force"], rel=0.2)
        assert math.isfinite(s["resistance"]) and s["resistance"] > 0
    assert hi["resistance"] < 0.9 * lo["resistance"]
    assert hi["lid_z"] < lo["lid_z"]
    n = comp.fit_exponent(settled)
    assert -1.5 < n < -0.1


def test_cosim_bed_is_the_gallery_small_copper_bed():
    """examples/cosim/bed.toml, the file a user copies, is the gallery's small copper bed (the
    seed's 500 spheres, heat bath at the floor, 10 mV lid): the same tables and values once its
    relative paths are resolved, so the example cannot drift from what the FMU tests run."""
    import tomllib

    from granucond_fmu.gallery import small_copper_bed_toml

    def tables(text, base):
        doc = tomllib.loads(text)
        for t in doc.get("mesh", []) + [doc.get("particles", {})]:
            if "file" in t:
                t["file"] = str((base / t["file"]).resolve())
        return doc

    example = EXAMPLES / "cosim" / "bed.toml"
    ours = tables(example.read_text(encoding="utf-8"), example.parent)
    gallery_text = small_copper_bed_toml(EXAMPLES / "seed_voltage")
    assert ours == tables(gallery_text, EXAMPLES)
    scene = load_scene(example)  # and it loads as a scene
    assert len(scene.particles.radius) == 500 and [m.id for m in scene.meshes] == ["floor", "lid"]


# --- outputs: never over tracked files; legends ---------------------------------------------------

def _git(*args):
    import subprocess

    return subprocess.run(["git", *args], cwd=EXAMPLES.parent, capture_output=True, text=True)


def _cosim():
    import sys

    sys.path.insert(0, str(EXAMPLES / "cosim"))
    try:
        import run_cosim
    finally:
        sys.path.remove(str(EXAMPLES / "cosim"))
    return run_cosim


@pytest.mark.parametrize("name", ["compaction", "percolation", "cosim"])
def test_examples_write_to_an_ignored_folder_by_default(name, comp, perc):
    """Each example's default output folder is examples/<name>/out/, which git ignores: running an
    example never overwrites the tracked results beside it (they wrote there before)."""
    if _git("rev-parse", "--is-inside-work-tree").returncode != 0:
        pytest.skip("not a git checkout")
    mod = {"compaction": comp, "percolation": perc, "cosim": None}[name] or _cosim()
    assert mod.OUT == EXAMPLES / name / "out"
    probe = mod.OUT / "compaction.png"
    assert _git("check-ignore", "-q", str(probe)).returncode == 0, f"{probe} is not ignored"


def test_cosim_run_leaves_the_tree_clean_and_plots_have_legends(tmp_path, monkeypatch):
    """run_cosim.main with its default --out (shortened to 2 ms): the PNGs land in
    examples/cosim/out/, `git status --porcelain` of examples/ is what it was, and every panel
    of the figures has a legend naming all of its lines (the current/power panel: both axes)."""
    pytest.importorskip("pythonfmu")
    pytest.importorskip("fmpy")
    import matplotlib.pyplot as plt

    if _git("rev-parse", "--is-inside-work-tree").returncode != 0:
        pytest.skip("not a git checkout")
    run_cosim = _cosim()
    before = _git("status", "--porcelain", "--", "examples").stdout
    figs = []
    real = plt.Figure.savefig

    def spy(fig, *a, **k):
        figs.append(fig)
        return real(fig, *a, **k)

    monkeypatch.setattr(plt.Figure, "savefig", spy)
    run_cosim.main(["--t-end", "2e-3", "--h", "5e-4"])
    assert (run_cosim.OUT / "capacitor_discharge.png").is_file()
    assert (run_cosim.OUT / "pwm_source.png").is_file()
    assert _git("status", "--porcelain", "--", "examples").stdout == before
    assert len(figs) == 2
    for fig in figs:
        main_axes = [a for a in fig.axes if a.get_legend() is not None]
        assert len(main_axes) == 3  # voltage, current + power, temperature
        shown = {t.get_text() for a in main_axes for t in a.get_legend().get_texts()}
        drawn = {ln.get_label() for a in fig.axes for ln in a.get_lines()}
        assert drawn <= shown, drawn - shown


# --- effective conductivity of a periodic cell (examples/effective_conductivity, 250 spheres) ----

@pytest.fixture(scope="module")
def effc():
    return _load("effective_conductivity")


def test_effective_conductivity_sweep_is_monotone_and_vanishes_without_copper(effc):
    rows = effc.sweep(n=250, fractions=(0.0, 0.1, 0.5, 0.8, 1.0), seeds=(4,), iterations=400)
    s = [r["sigma_ratio"] for r in rows]
    assert s[0] == 0.0 and s[1] == 0.0  # f = 0.1: far below site percolation (~0.3)
    # nested copper sets: Rayleigh monotonicity (to rounding)
    assert all(b >= a * (1 - 1e-12) for a, b in itertools.pairwise(s))
    assert 0.05 < s[-1] < 1.0 and rows[-1]["wrapping"] > 0.95
    assert 5.0 < rows[-1]["z_copper"] < 8.5  # a random dense packing: ~6-7 contacts per sphere
    one = rows[-1]
    assert max(one["sxx"], one["syy"], one["szz"]) < 1.5 * min(one["sxx"], one["syy"], one["szz"])


def test_effective_conductivity_compaction_makes_z_the_better_conducting_axis(effc):
    rows = effc.compaction(n=250, seed=4, strains=(0.0, 0.02, 0.04), fractions=(1.0,),
                         iterations=400)
    a = [r["anisotropy"] for r in rows]
    # isotropic by construction at zero strain; a 250-sphere cell's fabric makes the three axes
    # differ by its finite size (~1/sqrt(contacts across a face), some 10 %): 0.3 is 3x that
    assert a[0] == pytest.approx(1.0, abs=0.3)
    assert a[1] > a[0] and a[2] > a[1] > 1.05
    assert rows[2]["szz"] > rows[0]["szz"]  # harder z contacts conduct more
    assert np.isfinite([r["sxx"] for r in rows]).all()


def test_effective_conductivity_cell_is_a_scene_the_cli_solves(effc, tmp_path, capsys):
    import json

    from granucond_fmu.cli import main

    scene = effc.write_cell(tmp_path / "cell", n=250, seed=4, f=1.0, iterations=400)
    assert main(["solve", str(scene), "--effective-conductivity", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    x, r, L, _ = effc.packing(250, 4, 400)
    want = effc.solve_cell(x, r, np.full(3, L), np.ones(250, bool))["sigma"]
    # the same cell and homogenisation (direct at 250 spheres, refined to rounding) through the
    # CLI; the JSON keeps 17 digits: tens of eps apart at most, 1e-12 = 4500 eps
    np.testing.assert_allclose(d["effective_conductivity"], want, rtol=1e-12, atol=0)
