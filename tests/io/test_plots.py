"""plots: fitted Hertz exponent on synthetic probes, PNGs written and valid, missing columns."""

import csv
import math

import numpy as np
import pytest

from granucond_fmu.io import plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _write_probes(path, columns):
    names = list(columns)
    n = len(columns[names[0]])
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for i in range(n):
            w.writerow([repr(float(columns[k][i])) for k in names])
    return path


def _compaction_probes(n=60, c=2.0e-2):
    t = np.linspace(0.0, 0.1, n)
    F = np.geomspace(0.5, 500.0, n)            # lid load [N], three decades
    R = c * F ** (-1.0 / 3.0)                  # Hertz: R ~ F^(-1/3) [Ohm]
    I = 1.0 / R                                # 1 V across the bed [A]
    return {
        "time": t, "lid.voltage": np.ones(n), "lid.current": I,
        "lid.fx": np.zeros(n), "lid.fy": np.zeros(n), "lid.fz": -F,  # the bed pushes back
        "lid.z": 0.02 - 1e-5 * t, "floor.voltage": np.zeros(n), "floor.current": -I,
        "electric_resistance": R, "joule_power": I ** 2 * R,
        "temperature_mean": 293.15 + 10 * t, "temperature_max": 293.15 + 30 * t,
        "solves": np.arange(n),
    }


def _is_png(path):
    data = path.read_bytes()
    return len(data) > 1000 and data[:8] == PNG_MAGIC and data[12:16] == b"IHDR"


def test_hertz_exponent_and_pngs(tmp_path):
    cols = _compaction_probes()
    f = _write_probes(tmp_path / "probes.csv", cols)
    panels = plots.plot_run(f, tmp_path / "run.png")
    assert panels == ["resistance", "currents", "temperature"]
    assert _is_png(tmp_path / "run.png")
    e = plots.plot_compaction(f, tmp_path / "compaction.png")
    # a pure power law read back exactly (repr): the slope's error is the rounding of ~60 logs
    # (|log| <= 6.2, eps/2 each) through a least-squares line over a log F spread of 6.9, a few
    # eps (measured <= 1 eps); 1e-12 = 4500 eps, a fit that kept the first touch is off by 1e-2
    assert abs(e - (-1.0 / 3.0)) < 1e-12
    assert _is_png(tmp_path / "compaction.png")
    # pressure instead of force: same exponent, axis in Pa
    e2 = plots.plot_compaction(f, tmp_path / "pressure.png", area=4e-4)
    assert abs(e2 + 1.0 / 3.0) < 1e-12 and _is_png(tmp_path / "pressure.png")  # as above


def test_fit_numbers():
    F = np.geomspace(1.0, 1000.0, 30)  # (no point falls on the split below: 10^(3k/29))
    R = 3.0e-3 * F ** -0.5  # not Hertzian: the least-squares exponent must say so
    e, c, split = plots.hertz_fit(F, R)
    assert e == pytest.approx(-0.5, abs=1e-12)  # a pure power law: exact to rounding
    # loads below 1 % of the largest (F < 10) are the first touch, not fitted: the upper half of
    # the fitted log range starts at sqrt(F_min F_max) of the loads kept
    kept = F[F >= 10.0]
    # exp of a mean of two logs against sqrt of a product: a few roundings at |log| <= 7,
    # ~10 eps; 1e-12 = 4500 eps (the same for the prefactor's geometric mean below)
    assert split == pytest.approx(math.sqrt(kept.min() * kept.max()), rel=1e-12)
    up = F >= split
    # the Hertz prefactor is the geometric mean of R F^(1/3) on the upper half
    assert c == pytest.approx(np.exp(np.mean(np.log(R[up] * F[up] ** (1 / 3)))), rel=1e-12)
    # no path yet (inf) and unloaded (F = 0) rows are left out, not fitted
    F2 = np.concatenate([[0.0, 0.1], F])
    R2 = np.concatenate([[1.0, np.inf], 5.0 * F ** (-1 / 3)])
    e, c, _ = plots.hertz_fit(F2, R2)
    # a pure power law again: rounding of the logs and the line, a few eps (measured 1 eps)
    assert e == pytest.approx(-1 / 3, abs=1e-12) and c == pytest.approx(5.0, rel=1e-12)
    assert math.isnan(plots.hertz_fit([2.0, 2.0], [1.0, 1.0])[0])  # one load: no slope


def test_the_fit_is_over_distinct_loads_without_the_first_touch():
    """A servo run's rows: the first touch (0.005 N, a contact forming: R ten times the pressed
    bed's), a ramp of 6 loads on R = 1e-4 F^-0.5, then 14 rows of the plateau at 3.1416 N within
    0.1 %. The fit sees 7 distinct loads (the plateau one point), not 21 rows; the slope is the
    ramp's -0.5 to rounding, where the raw rows gave a slope set by the first touch."""
    ramp = np.array([0.2, 0.5, 1.0, 1.8, 2.5, 3.0])
    plateau = 3.1416 * (1 + 1e-3 * np.sin(np.arange(14)))
    F = np.concatenate([[0.005], ramp, plateau])
    R = 1e-4 * F ** -0.5
    R[0] *= 10.0
    px, pr = plots.load_points(F, R)
    assert len(px) == 7 and px[0] == pytest.approx(0.2)
    # the same mean of 14 logs, exp'd: ~14 roundings of eps/2 |log| ~ 1.1, a few eps
    assert px[-1] == pytest.approx(np.exp(np.log(plateau).mean()), rel=1e-12)
    e, _, _ = plots.hertz_fit(F, R)
    # the plateau's geometric means keep the law (a mean of points on a line is on it): rounding
    # of the logs and means only, measured 4 eps; 1e-12 = 4500 eps
    assert e == pytest.approx(-0.5, abs=1e-12)
    raw = np.polyfit(np.log(F), np.log(R), 1)[0]
    assert abs(raw + 0.5) > 0.05  # what fitting every row gave: the first touch pulls it off


def test_missing_columns(tmp_path):
    cols = _compaction_probes(n=20)
    for k in ["temperature_mean", "temperature_max", "lid.current", "floor.current"]:
        del cols[k]
    cols["electric_resistance"][:3] = np.inf  # no conducting path at the start
    f = _write_probes(tmp_path / "probes.csv", cols)
    assert plots.plot_run(f, tmp_path / "run.png", title="partial") == ["resistance"]
    assert _is_png(tmp_path / "run.png")
    del cols["lid.fz"]
    f = _write_probes(tmp_path / "nolid.csv", cols)
    with pytest.raises(ValueError, match="lid.fz"):
        plots.plot_compaction(f, tmp_path / "c.png")
    out = plots.plot_all(f, tmp_path / "figs")
    assert out["compaction"] is None and _is_png(out["run"])
    out = plots.plot_all(_write_probes(tmp_path / "full.csv", _compaction_probes()),
                         tmp_path / "figs2")
    # the pure power law of the first test: its rounding bound
    assert abs(out["exponent"] + 1 / 3) < 1e-12 and _is_png(out["compaction"])


def test_resistance_axis_scale(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    scales = []
    real_savefig = plt.Figure.savefig

    def spy(fig, *a, **k):  # record the resistance axis' scale as the figure is saved
        scales.append(fig.axes[0].get_yscale())
        return real_savefig(fig, *a, **k)

    monkeypatch.setattr(plt.Figure, "savefig", spy)
    cols = _compaction_probes(n=30)
    for name, r in [("a", np.linspace(1.0, 9.0, 30)),     # less than a decade: log too
                    ("b", np.geomspace(1e-3, 1.0, 30)),   # three decades: log
                    ("c", np.r_[np.inf, np.linspace(1.0, 9.0, 29)])]:  # inf is no data
        cols["electric_resistance"] = r
        plots.plot_run(_write_probes(tmp_path / f"{name}.csv", cols), tmp_path / f"{name}.png")
    # the resistance is always on a log axis (it was linear below a decade of span: the default
    # scene's 0.51 mOhm -> 84 uOhm compaction then ends in a flat line)
    assert scales == ["log", "log", "log"]


def _saved_figures(monkeypatch):
    """A list that receives every figure as it is saved (its artists, before plt.close)."""
    import matplotlib.pyplot as plt

    figs = []
    real_savefig = plt.Figure.savefig

    def spy(fig, *a, **k):
        figs.append(fig)
        return real_savefig(fig, *a, **k)

    monkeypatch.setattr(plt.Figure, "savefig", spy)
    return figs


def test_hertz_line_only_over_its_fit_range_and_exponent_as_summary(tmp_path, monkeypatch):
    """compaction.png draws the Hertz line only where it was fitted (the upper half of the loaded
    range, x >= x_split), says so in its label, and prints the exponent with exponent_text, the
    text of the run summary (the CLI prints plot_all's exponent through it)."""
    figs = _saved_figures(monkeypatch)
    cols = _compaction_probes()
    cols["electric_resistance"] = 3e-3 * np.abs(cols["lid.fz"]) ** -0.6  # not Hertzian
    cols["lid.fz"][:5] = 0.0  # not yet loaded: no data
    f = _write_probes(tmp_path / "probes.csv", cols)
    out = plots.plot_all(f, tmp_path / "figs")
    e = out["exponent"]
    # a pure power law (the unloaded rows left out): rounding only, measured 1.5 eps
    assert e == pytest.approx(-0.6, abs=1e-12) and out["compaction_note"] is None
    ax = figs[-1].axes[0]
    _, _, xsplit = plots.hertz_fit(np.abs(cols["lid.fz"]), cols["electric_resistance"])
    hertz = [ln for ln in ax.get_lines() if ln.get_label().startswith("Hertz")]
    assert len(hertz) == 1
    # geomspace keeps its start exactly and the CSV round trips (repr): the same x_split up to
    # the order of the reads' sums, a few eps; 1e-12 = 4500 eps
    assert min(hertz[0].get_xdata()) == pytest.approx(xsplit, rel=1e-12)
    assert "fitted and drawn on" in hertz[0].get_label()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    text = plots.exponent_text(e)
    assert text == "R ~ F^-0.600"
    assert any(text.replace("^", "$^{") + "}$" in lab for lab in labels), labels


def test_frozen_bed_compaction_is_skipped_with_the_reason(tmp_path, monkeypatch):
    """A frozen (or static) bed never loads its lid: plot_all draws no compaction.png and says
    why; plot_compaction called on it draws the reason, not an empty frame."""
    figs = _saved_figures(monkeypatch)
    cols = _compaction_probes(n=20)
    cols["lid.fz"] = np.full(20, np.nan)  # no DEM: the mesh forces are not computed
    f = _write_probes(tmp_path / "frozen.csv", cols)
    out = plots.plot_all(f, tmp_path / "figs")
    assert out["compaction"] is None and out["exponent"] is None
    assert "never rose above 0 N" in out["compaction_note"]
    assert not (tmp_path / "figs" / "compaction.png").exists()
    assert math.isnan(plots.plot_compaction(f, tmp_path / "c.png"))
    assert _is_png(tmp_path / "c.png")
    texts = " ".join(t.get_text() for t in figs[-1].axes[0].texts)
    assert "never rose above 0 N" in texts
    cols["lid.fz"] = np.zeros(20)  # a lid that never pressed: the same
    out = plots.plot_all(_write_probes(tmp_path / "zero.csv", cols), tmp_path / "figs2")
    assert out["compaction"] is None and "never rose" in out["compaction_note"]
