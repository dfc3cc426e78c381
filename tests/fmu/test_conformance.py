"""Conformance by the community's tools: the FMI cross-check layout (fmu_src/cross_check.py,
validated by fmpy's cross-check validator) and the FMI Compliance Checker
(validation/fmu_conformance.py), which these tests run only where it is installed: set
GRANUCOND_FMUCHK to fmuCheck.linux64 of github.com/modelica-tools/FMUComplianceChecker."""

from __future__ import annotations

import math

import pytest

from tests.support import testing

fmpy = pytest.importorskip("fmpy")

from validation import fmu_conformance as conf  # noqa: E402

def cross_check():
    """fmu_src/cross_check.py (the package's module, as validation/fmu_conformance imports it)."""
    from fmu_src import cross_check as mod

    return mod


def checker():
    """The checker, or the test is skipped with the message that says where to get it."""
    path = conf.find_checker()
    if path is None:
        pytest.skip("set GRANUCOND_FMUCHK to fmuCheck.linux64 of "
                    "github.com/modelica-tools/FMUComplianceChecker")
    return path


def outputs(folder, model):
    names, rows = cross_check().read_csv(folder / f"{model}_ref.csv")
    return {n: [r[k] for r in rows] for k, n in enumerate(names)}


def assert_layout(folder, model, fmu):
    """The folder is a model folder of the rules that both validators pass, and its reference
    obeys the bed's physics."""
    from fmpy.cross_check.validate_vendor_repo import validate_test_fmu, validate_repo

    assert folder.parts[-6:] == ("2.0", "cs", "linux64", "GranuCond", folder.parts[-2], model)
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        [f"{model}.fmu", f"{model}_in.csv", f"{model}_ref.csv", f"{model}_ref.opt", "ReadMe.md"])
    assert validate_test_fmu(str(folder)) == []
    assert cross_check().validate(folder) == []
    # the repository-wide validator (what the cross-check CI runs) finds this one FMU
    n_fmus, n_results, problems = validate_repo(str(folder.parents[6]))
    assert (n_fmus, n_results, problems) == (1, 0, [])
    md = fmpy.read_model_description(str(fmu))
    ins, _ = cross_check().read_csv(folder / f"{model}_in.csv")
    assert sorted(ins[1:]) == sorted(v.name for v in md.modelVariables if v.causality == "input")
    out = outputs(folder, model)
    assert 1 < len(out) <= 11 and list(out)[0] == "time"
    assert all(math.isfinite(x) for col in out.values() for x in col)
    # Kirchhoff: what enters at the lid leaves at the floor; Tellegen: P = V_lid I_lid for the
    # two-terminal bed (floor at 0 V). Bound: the network solver's relative tolerance, 1e-7
    v_lid = next(float(v.start) for v in md.modelVariables if v.name == "lid.voltage")
    for i_f, i_l, p in zip(out["floor.current"], out["lid.current"], out["joule_power"]):
        # bound: the solver tolerance above (the reference CSV rounds far finer)
        assert abs(i_f + i_l) <= 1e-7 * abs(i_l)
        assert abs(p - v_lid * i_l) <= 1e-7 * abs(p)
    return out


def test_cross_check_layout_of_a_scene_fmu_passes_fmpy_validation(static_bed_fmu, heat_scene,
                                                                  tmp_path):
    """write_layout on the static bed's --scene FMU: the model folder named after the scene, its
    reference (100 steps of 1 ms: a static scene has no duration) a conducting bed throughout."""
    from granucond_fmu.scene import load_scene

    folder = cross_check().write_layout(static_bed_fmu, tmp_path, scene=load_scene(heat_scene),
                                        log=lambda *_: None)
    model = heat_scene.stem
    out = assert_layout(folder, model, static_bed_fmu)
    # the clock after 100 steps: <= n eps/4 relative, within isclose's 1e-9
    assert out["time"][0] == 0.0 and math.isclose(out["time"][-1], 0.1)
    assert len(out["time"]) == 101
    assert "electric_resistance" in out and min(out["lid.current"]) > 0.0
    from fmpy.util import read_ref_opt_file

    opt = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    assert opt == dict(StartTime=0.0, StopTime=0.1, StepSize=1e-3, RelTol=1e-7)


def test_the_cross_check_validation_finds_planted_problems(static_bed_fmu, heat_scene, tmp_path):
    """Each broken rule is reported (so that an empty list means something)."""
    from granucond_fmu.scene import load_scene

    folder = cross_check().write_layout(static_bed_fmu, tmp_path, scene=load_scene(heat_scene),
                                        log=lambda *_: None)
    model = heat_scene.stem
    ref = folder / f"{model}_ref.csv"
    text = ref.read_text()
    ref.write_text(text.replace('"lid.current"', '"lid.curent"', 1))
    assert any("lid.curent" in p for p in cross_check().validate(folder))
    ref.write_text(text.rsplit("\n", 2)[0] + "\n")  # the last row (StopTime) cut
    assert any("StartTime..StopTime" in p for p in cross_check().validate(folder))
    ref.write_text(text)
    (folder / f"{model}_in.csv").write_text('"time","lid.voltage"\n0.0,0.01\n0.1,0.01\n')
    assert any("inputs" in p for p in cross_check().validate(folder))
    (folder / f"{model}_in.csv").unlink()
    assert any("missing" in p for p in cross_check().validate(folder))


@pytest.mark.slow
def test_cross_check_layout_of_the_default_scene_passes_fmpy_validation(tmp_path):
    """`build(cross_check=DIR)` of the default scene (~1 min: the fmpy reference runs the 0.12 s
    compaction): the folder GranuCond, the run the scene's duration in its output intervals."""
    fmu = testing.build_once(tmp_path)  # default scene, no cross-check: then the layout alone
    folder = cross_check().write_layout(fmu, tmp_path / "xc", model="GranuCond",
                                        scene=_default_scene(), log=lambda *_: None)
    out = assert_layout(folder, "GranuCond", fmu)
    assert math.isclose(out["time"][-1], 0.12) and len(out["time"]) == 61  # the clock, as above
    # the lid closes the bed: open at the start, conducting at the end
    assert out["lid.current"][0] == 0.0 and out["lid.current"][-1] > 0.0


def _default_scene():
    from granucond_fmu.gallery import default_scene

    return default_scene()


def test_parse_log_reads_the_checker_summary():
    text = ("[INFO][FMUCHK] Simulation finished successfully at time 0.12\n"
            "[WARNING][FMUCHK] Variable x: something\n"
            "FMU check summary:\nFMU reported:\n\t2 warning(s) and error(s)\n"
            "Checker reported:\n\t1 Warning(s)\n\t0 Error(s)\n")
    got = conf.parse_log(text)
    assert (got["finished"], got["fmu_messages"], got["warnings"], got["errors"]) == (
        True, 2, 1, 0)
    assert got["notes"] == ["[WARNING][FMUCHK] Variable x: something"]
    assert got["summary"][0] == "FMU check summary:"
    fatal = conf.parse_log("FMU check summary:\nFMU reported:\n\t0 warning(s) and error(s)\n"
                           "Checker reported:\n\t0 Warning(s)\n\t0 Error(s)\n"
                           "\t1 Fatal error(s) occurred during processing\n")
    assert (fatal["finished"], fatal["errors"]) == (False, 1)
    assert conf.parse_log("Segmentation fault")["errors"] is None


def test_checker_reports_no_error_on_a_scene_fmu(static_bed_fmu, heat_scene, tmp_path):
    """The static bed's --scene FMU at 1 ms and 10 ms steps: 0 checker errors and warnings, no
    FMU message above info, a clean exit, and the checker's outputs those of fmpy (same FMU,
    same communication points: equal to rounding; bound REL_TOL, the solver's tolerance)."""
    from granucond_fmu.scene import load_scene

    rows = conf.check_fmu(checker(), static_bed_fmu, "scene", tmp_path,
                          scene=load_scene(heat_scene), log=lambda *_: None)
    assert [r.step for r, _ in rows][:2] == [1e-3, 1e-2]
    for run, diff in rows:
        assert run.finished and run.errors == 0 and run.warnings == 0, run.summary
        assert run.fmu_messages == 0 and run.returncode == 0, (run.returncode, run.notes)
        assert set(diff) >= {"floor.current", "lid.current", "electric_resistance"}
        assert all(v <= conf.REL_TOL for v in diff.values()), diff


@pytest.mark.slow
def test_checker_reports_no_error_on_the_default_fmu(tmp_path):
    """The default FMU (the compaction die, 0.12 s) at 1 ms and 10 ms steps: 0 checker errors,
    the simulation finished, outputs equal to fmpy's (~2 min)."""
    fmu = testing.build_once(tmp_path)
    rows = conf.check_fmu(checker(), fmu, "default", tmp_path, scene=_default_scene(),
                          log=lambda *_: None)
    for run, diff in rows:
        assert run.finished and run.errors == 0 and run.warnings == 0, run.summary
        assert all(v <= conf.REL_TOL for v in diff.values()), diff


@pytest.mark.slow
def test_checker_exits_cleanly_on_the_default_fmu(tmp_path):
    """The checker process on the default FMU ends with status 0 (not killed at exit by the
    FMU's interpreter finalizer: issue 22, item 2), in 4 fresh processes."""
    fmu = testing.build_once(tmp_path)
    c = conf.crash_count(checker(), fmu, 4, tmp_path, log=lambda *_: None)
    assert (c["crashed"], c["finished"]) == (0, 4), c
