"""Smoke test of examples/sintering_pulse on a tiny bed (the example module imported by path)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

PATH = Path(__file__).resolve().parents[2] / "examples" / "sintering_pulse" / "run_example.py"


@pytest.fixture(scope="module")
def ex():
    spec = importlib.util.spec_from_file_location("example_sintering_pulse", PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_pulse_with_rho_T_heats_more_and_closes_its_energy(ex, tmp_path):
    kw = {"n": 60, "current": 2000.0, "t_on": 0.01, "t_end": 0.02, "sample": 2e-3, "tol": 1e-2}
    runs = {"rho(T)": ex.run(ex.ALPHA_CU, **kw), "constant rho": ex.run(0.0, **kw)}
    hot, const = runs["rho(T)"], runs["constant rho"]
    # at T0 rho(T) = rho0 (1 + alpha 0): the same network and direct solve, a rounding or two
    # (measured equal); 1e-12 = 4500 eps catches rho(T) applied before the first heat step
    assert hot["resistance"][0] == pytest.approx(const["resistance"][0], rel=1e-12)
    on = hot["current"] > 0
    assert on.sum() == 5 and (hot["current"][~on] == 0).all()
    assert np.all(np.diff(hot["resistance"][on]) > 0)  # rises with T
    assert np.ptp(const["resistance"][on]) == 0.0
    assert hot["T_max"].max() > const["T_max"].max() + 1.0
    assert hot["electric"][-1] > const["electric"][-1]
    for r in runs.values():
        # each of the ~10 heat steps rounds every T (eps/2 |T|, stored as C T = 17 J) and the
        # bath sum: n eps/2 (C T + |baths|) ~ 30 eps of the 3.6 J fed in; 1e-10 catches a heat
        # step or a re-solve's energy left out (> 1e-3)
        assert r["stored"][-1] + r["baths"][-1] == pytest.approx(r["electric"][-1], rel=1e-10)
    csv, png = ex.write(tmp_path, runs)
    assert csv.read_text().count("\n") == len(hot["time"]) + 1 and png.stat().st_size > 10_000
