"""Smoke test of examples/effective_conductivity on a small cell: the percolation sweep and the
compaction series on 250 spheres (the example module imported by path)."""

from __future__ import annotations

import importlib.util
import itertools
from pathlib import Path

import numpy as np
import pytest

PATH = Path(__file__).resolve().parents[1] / "examples" / "effective_conductivity" / "run_example.py"


@pytest.fixture(scope="module")
def ex():
    spec = importlib.util.spec_from_file_location("example_effective_conductivity", PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_percolation_sweep_is_monotone_and_vanishes_without_copper(ex):
    rows = ex.sweep(n=250, fractions=(0.0, 0.1, 0.5, 0.8, 1.0), seeds=(4,), iterations=400)
    s = [r["sigma_ratio"] for r in rows]
    assert s[0] == 0.0 and s[1] == 0.0  # f = 0.1: far below site percolation (~0.3)
    # nested copper sets: Rayleigh monotonicity (to rounding)
    assert all(b >= a * (1 - 1e-12) for a, b in itertools.pairwise(s))
    assert 0.05 < s[-1] < 1.0 and rows[-1]["wrapping"] > 0.95
    assert 5.0 < rows[-1]["z_copper"] < 8.5  # a random dense packing: ~6-7 contacts per sphere
    one = rows[-1]
    assert max(one["sxx"], one["syy"], one["szz"]) < 1.5 * min(one["sxx"], one["syy"], one["szz"])


def test_uniaxial_compaction_makes_z_the_better_conducting_axis(ex):
    rows = ex.compaction(n=250, seed=4, strains=(0.0, 0.02, 0.04), fractions=(1.0,),
                         iterations=400)
    a = [r["anisotropy"] for r in rows]
    assert a[0] == pytest.approx(1.0, abs=0.3)
    assert a[1] > a[0] and a[2] > a[1] > 1.05
    assert rows[2]["szz"] > rows[0]["szz"]  # harder z contacts conduct more
    assert np.isfinite([r["sxx"] for r in rows]).all()


def test_written_cell_is_a_scene_the_cli_solves(ex, tmp_path, capsys):
    import json

    from granucond_fmu.cli import main

    scene = ex.write_cell(tmp_path / "cell", n=250, seed=4, f=1.0, iterations=400)
    assert main(["solve", str(scene), "--effective-conductivity", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    x, r, L, _ = ex.packing(250, 4, 400)
    want = ex.solve_cell(x, r, np.full(3, L), np.ones(250, bool))["sigma"]
    np.testing.assert_allclose(d["effective_conductivity"], want, rtol=1e-12, atol=0)
