"""The CI subset of the validation suite: every cross-check family against ngspice and the
longdouble reference, at the thresholds of validation/compare.py, plus the hard cases. The full
suite is marked slow (python -m pytest -m slow tests/behaviour/test_validation_fast.py)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the top-level validation/ package

from granucond_fmu.spice import ngspice as spice  # noqa: E402
from validation import cases, compare, hard, reference  # noqa: E402

from tests.support import REFINE_FLOOR, roundings  # noqa: E402

pytestmark = pytest.mark.skipif(not spice.available(),
                                reason="ngspice not installed (apt-get install -y ngspice "
                                       "libngspice0)")

FAST = cases.fast_cases()


@pytest.mark.parametrize("case", FAST, ids=[c.name for c in FAST])
def test_fast_case_meets_its_thresholds(case):
    r = compare.run_case(case, "shared")
    assert r.passed, r.failures
    # GranuCond (refined direct) is at rounding level against the reference on every case: the
    # refinement's floor, 64 eps of the span (electrics/system.py, _refine)
    assert r.gc["dV"] <= REFINE_FLOOR
    if r.analytic_error is not None:
        # chains of <= 13 contacts of one order: the series sum and Tellegen's sum round by n eps
        # each, ~30 eps (measured <= 0.7 eps); 1e-12 = 4500 eps. The random chain's 2000 terms
        # over 6-12 decades are held to compare's thr_R by r.passed
        assert r.analytic_error <= 1e-12 or case.name.startswith("random chain")


def test_ngspice_is_the_weak_side_at_1e12_contrast():
    """At 1e12 contrast ngspice's assembled diagonal keeps ~4 digits of the small conductances:
    its potential error is ~eps kappa of the span, GranuCond's refined solve stays at rounding."""
    r = compare.run_case(cases.settled(400, contrast=1e12), "shared")
    assert r.passed
    eps_kappa = np.finfo(float).eps * r.kappa
    assert 1e-3 * eps_kappa < r.ng["dV"] <= compare.C_SAFE * eps_kappa
    # with the bracket above, ng dV >= 1e-3 eps kappa and kappa ~ the 1e12 contrast: 1e-6 of it
    # is ~1000 eps, above GranuCond's floor of 64 eps
    assert r.gc["dV"] <= REFINE_FLOOR < 1e-6 * r.ng["dV"]


def test_batch_runner_gives_the_same_answer_as_the_shared_library():
    c = cases.settled(300, contrast=1e6)
    a = compare.run_case(c, "shared")
    b = compare.run_case(c, "batch")
    assert a.passed and b.passed and b.runner == "batch"
    assert a.ng["dV"] == b.ng["dV"]


def test_reference_agrees_with_exact_series_on_a_12_decade_chain():
    c = cases.random_chain(500, decades=12, seed=3)
    ref = reference.solve(c.net, c.kinds, c.values)
    # the current through the contact with the largest drop (the smallest G) has all its digits;
    # one through a 1e15 S contact is a tiny drop beside 1 V, in the reference as in any tool
    k = int(np.argmin(c.net.G))
    I = -float(ref["cur_ld"][k])
    # the reference solves in long double (eps 1.1e-19) and rounds to float64 at the end: I and
    # the product I R round once each (EPS/2), the long-double error is 1e3x below: 4 roundings
    assert abs(I * c.analytic["R"] - 1.0) <= roundings(4)
    # potentials: every node against the exact partial series sums
    G = np.concatenate([[c.net.wG[0]], c.net.G])
    partial = np.cumsum(1.0 / G.astype(np.longdouble))
    v_exact = partial / np.longdouble(c.analytic["R"])  # floor 0 V, lid 1 V
    # long double against long double partial sums of 500 terms: at most 500 roundings of eps_ld
    # (1.1e-19) each, 5.4e-17 of the 1 V span; 1e-15 V leaves 18x
    assert np.max(np.abs(ref["phi_ld"][:500] - v_exact)) < 1e-15


def test_hard_near_zero_areas():
    """Potentials, contact currents, the current of the tiny contact itself and the lid current
    are exact with a 1e-6, 1e-30 and 1e-300 S contact in series with 1e4 S ones. The lid current
    was 990x off with I = P / dV (electrics de91bc4): the rounding of the big contacts' drops,
    1e4 S x (1e-16 V)^2 = 1e-28 W, swamped the true 1e-30 W; Tellegen's sum with rounding-level
    contacts contracted (80b9dab) is exact."""
    h = hard.near_zero_areas()
    assert not h.issues, h.detail
    assert h.passed, h.detail


@pytest.mark.parametrize("name", ["floating_electrode", "current_only", "servo_overshoot"])
def test_hard_case(name):
    """Each hard case meets its stated accuracy (or refuses with its message); one that cannot
    run fails with the reason (hard.attempt)."""
    h = hard.attempt(getattr(hard, name))
    assert h.passed, h.detail


def test_hard_contrast_1e12_direct_within_tolerance():
    h = hard.contrast_1e12(400)
    assert h.passed, h.detail


@pytest.mark.slow
@pytest.mark.parametrize("k", range(len(cases.full_builders())))
def test_full_case(k):
    c = cases.full_builders()[k]()
    r = compare.run_case(c, "shared")
    if c.known:  # strict xfail: flips to a failure once GranuCond is fixed, to be unmarked then
        if r.passed:
            pytest.fail(f"{c.name} passes now: remove its known-failure mark ({c.known})")
        pytest.xfail(c.known)
    assert r.passed, (c.name, r.failures)


# the 12-decade 1e4 chain against the exact series sums uses no ngspice: it is in
# tests/solvers/test_registry.py (default backend and SuperLU), not skipped here without ngspice


@pytest.mark.slow
def test_million_particle_network():
    h = hard.million()
    assert h.passed, h.detail


def test_what_cannot_import_the_dem_is_failed_not_skipped(monkeypatch, tmp_path, capsys):
    """Without an importable DEM the servo hard case and the report's DEM section are FAILED
    (they used to be skipped, and a skipped hard case counted as passed)."""
    from validation import report

    # the module the Simulation imports for a moving bed; its import now raises ImportError
    monkeypatch.setitem(sys.modules, "granucond_fmu.dem.engine", None)
    h = hard.attempt(hard.servo_overshoot)
    assert not h.passed and h.outcome == "could not run"
    assert h.detail.startswith("could not run: ModuleNotFoundError") and "dem" in h.detail
    assert "| could not run | NO |" in hard.table([h])
    text = report.dem_section(str(tmp_path))
    assert "FAILED" in text and "ModuleNotFoundError" in text
    assert "DEM section FAILED" in capsys.readouterr().out
