"""Plots of a run's probes.csv (matplotlib, Agg backend: no display needed).

    plot_run(probes_csv, png)           bed resistance [Ohm] (log axis), electrode currents [A]
                                        and mean/max temperature [K] over time [s]
    plot_compaction(probes_csv, png)    resistance against lid force [N] (or pressure [Pa])
                                        on log-log axes with the Hertz scaling R ~ F^(-1/3);
                                        returns the least-squares exponent
    plot_all(probes_csv, outdir)        both, the second only when the lid was loaded (else a
                                        note saying why it was not drawn)
    exponent_text(e, sym)               "R ~ F^-0.607": the exponent as the plot and the run
                                        summary both print it

probes.csv columns: time, <mesh>.voltage, <mesh>.current, <mesh>.fx/.fy/.fz, <mesh>.z,
electric_resistance, joule_power, temperature_mean, temperature_max, solves. A panel whose
columns are missing is left out, and the figure says which columns it did not find.

Why R ~ F^(-1/3): in a Hertzian contact the contact radius grows as a ~ F^(1/3); with the
seed's default wire length l_c = r_c the contact resistance alpha*rho*l_c/A_c ~ 1/a, so each
contact, and a bed whose contact network does not change, scales as F^(-1/3).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: runs on CI and over ssh without a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["read_probes", "plot_run", "plot_compaction", "plot_all", "hertz_fit", "exponent_text",
           "compaction_skip_reason", "load_points"]

HERTZ_EXPONENT = -1.0 / 3.0


def read_probes(path) -> dict:
    """probes.csv as {column: float array}; empty cells become NaN, "inf" stays inf."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise ValueError(f"{path}: empty file")
    names = [h.strip() for h in rows[0]]
    data = np.full((len(rows) - 1, len(names)), np.nan)
    for r, row in enumerate(rows[1:]):
        for c, cell in enumerate(row[: len(names)]):
            cell = cell.strip()
            if cell:
                try:
                    data[r, c] = float(cell)
                except ValueError:
                    pass  # a non-numeric cell (e.g. a status word) is no data point
    return {n: data[:, c] for c, n in enumerate(names)}


def _finite_positive(*arrays):
    m = np.ones(len(arrays[0]), dtype=bool)
    for a in arrays:
        m &= np.isfinite(a) & (a > 0)
    return m


def _note(fig, missing):
    if missing:
        fig.text(0.01, 0.005, "not in probes.csv: " + ", ".join(missing), fontsize=8,
                 color="0.3", ha="left", va="bottom")


def plot_run(probes_csv_path, png_path, title=None) -> list:
    """Stacked panels over time [s]: bed resistance [Ohm] on a log axis (a compaction moves it
    by factors: on a linear axis the end of a run is a flat line), electrode currents [A]
    (every <mesh>.current column), mean and max temperature [K]. Returns the names of the
    panels drawn."""
    p = read_probes(probes_csv_path)
    if "time" not in p:
        raise ValueError(f"{probes_csv_path}: no 'time' column")
    t = p["time"]
    missing, panels = [], []
    if "electric_resistance" in p:
        panels.append("resistance")
    else:
        missing.append("electric_resistance")
    currents = [c for c in p if c.endswith(".current")]
    if currents:
        panels.append("currents")
    else:
        missing.append("<mesh>.current")
    temps = [c for c in ("temperature_mean", "temperature_max") if c in p]
    if temps:
        panels.append("temperature")
    missing += [c for c in ("temperature_mean", "temperature_max") if c not in p]

    n = max(len(panels), 1)
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(7.0, 2.4 * n + 0.8), squeeze=False)
    axes = axes[:, 0]
    for ax, panel in zip(axes, panels):
        if panel == "resistance":
            r = p["electric_resistance"].copy()
            ok = _finite_positive(r)
            r[~ok] = np.nan  # inf (no path yet) and NaN (floating mesh) leave gaps
            ax.plot(t, r, color="C0", label="bed")
            if ok.any():
                ax.set_yscale("log")
            else:
                ax.text(0.5, 0.5, "no finite resistance (no conducting path)",
                        transform=ax.transAxes, ha="center", va="center")
            ax.set_ylabel("resistance [Ohm]")
        elif panel == "currents":
            for i, c in enumerate(currents):
                ax.plot(t, p[c], color=f"C{i}", label=c.rsplit(".", 1)[0])
            ax.axhline(0.0, color="0.7", lw=0.8)
            ax.set_ylabel("current [A]")
        else:
            styles = {"temperature_mean": ("C3", "-", "mean"),
                      "temperature_max": ("C1", "--", "max")}
            for c in temps:
                col, ls, lab = styles[c]
                ax.plot(t, p[c], color=col, ls=ls, label=lab)
            ax.set_ylabel("temperature [K]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    if not panels:
        axes[0].text(0.5, 0.5, "nothing to plot", transform=axes[0].transAxes,
                     ha="center", va="center")
    axes[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    _note(fig, missing)
    fig.tight_layout(rect=(0, 0.03 if missing else 0, 1, 1))
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return panels


LOAD_FLOOR = 0.01  # loads below this fraction of the largest: the first touch, left out of fits
LOAD_MERGE = 0.01  # loads within this relative distance are one point (a servo's plateau)


def load_points(x, r, floor=LOAD_FLOOR, merge=LOAD_MERGE):
    """The distinct loaded points of a compaction, (x, R) arrays sorted by x: the rows with x
    (force [N] or pressure [Pa]) and R [Ohm] finite and > 0 and x >= floor * max x, with loads
    within `merge` (relative) of a group's smallest merged into one point (geometric means). A
    run's rows repeat the servo's plateau many times and start at the first touch (a contact
    forming, R orders of magnitude above the pressed bed): a fit over the raw rows counts the
    plateau once per row and leans on the first touch; over these points it does neither."""
    x = np.asarray(x, dtype=float)
    r = np.asarray(r, dtype=float)
    ok = _finite_positive(x, r)
    x, r = x[ok], r[ok]
    if not x.size:
        return x, r
    keep = x >= floor * x.max()
    x, r = x[keep], r[keep]
    order = np.argsort(x, kind="stable")
    x, r = np.log(x[order]), np.log(r[order])
    groups, start = [], 0
    for i in range(1, len(x) + 1):
        if i == len(x) or x[i] > x[start] + math.log1p(merge):
            groups.append((x[start:i].mean(), r[start:i].mean()))
            start = i
    g = np.exp(np.array(groups))
    return g[:, 0], g[:, 1]


def hertz_fit(x, r):
    """Fits of R(x) for x the force [N] or pressure [Pa], over the distinct loaded points of
    `load_points` (x, R finite and > 0, the first touch left out, a plateau one point).

    Returns (exponent, c_hertz, x_split): exponent = slope of the least-squares line through
    (log x, log R) over those points (NaN with fewer than two); c_hertz = prefactor of
    R = c x^(-1/3) fitted in log space (geometric mean of R x^(1/3)) on the upper half of
    the log x range, x >= x_split = sqrt(x_min x_max): the low-load end is where contacts are
    still being formed and the bed is not yet a fixed Hertzian network.
    """
    px, pr = load_points(x, r)
    lx, lr = np.log(px), np.log(pr)
    if lx.size == 0:
        return math.nan, math.nan, math.nan
    exponent = math.nan
    if np.ptp(lx) > 0:
        exponent = float(np.polyfit(lx, lr, 1)[0])
    lsplit = 0.5 * (lx.min() + lx.max())
    upper = lx >= lsplit
    c = float(np.exp(np.mean(lr[upper] - HERTZ_EXPONENT * lx[upper])))
    return exponent, c, float(np.exp(lsplit))


def exponent_text(exponent, sym="F") -> str:
    """The least-squares exponent as the compaction plot and the run summary print it (three
    decimals, so both show the same number): "R ~ F^-0.607"."""
    return f"R ~ {sym}^{exponent:.3f}"


def compaction_skip_reason(probes, mesh="lid"):
    """Why no compaction curve can be drawn from probes ({column: array}), or None when it can:
    at least two distinct loads |<mesh>.fz| > 0 with a finite positive resistance."""
    fcol = f"{mesh}.fz"
    x = np.abs(probes[fcol])
    r = probes["electric_resistance"]
    loaded = np.isfinite(x) & (x > 0)
    if not loaded.any():
        return (f"the load on {mesh} never rose above 0 N ({fcol} is 0 or empty in every row: "
                f"nothing pressed on {mesh}, e.g. a frozen or static bed)")
    ok = loaded & np.isfinite(r) & (r > 0)
    if len(load_points(x, r)[0]) < 2:
        return (f"fewer than two distinct loads on {mesh} with a finite bed resistance "
                f"({int(ok.sum())} loaded rows conduct; loads within {LOAD_MERGE:.0%} are one, "
                f"below {LOAD_FLOOR:.0%} of the largest left out): no curve to fit")
    return None


def plot_compaction(probes_csv_path, png_path, mesh="lid", area=None) -> float:
    """Resistance [Ohm] against the load on `mesh` on log-log axes, over the rows where the mesh
    is loaded (|fz| > 0) and the bed conducts (R finite), with the least-squares exponent of
    those rows (the number the run summary prints) and the Hertz line R = c F^(-1/3) fitted on
    the upper half of their log-load range and drawn only there, as its label says. The load is
    |<mesh>.fz| [N] (the lid presses along z); with area [m^2] it is shown as the pressure
    |fz|/area [Pa]. Returns the fitted exponent (NaN if fewer than two distinct loads have a
    finite resistance: the figure then says why in place of a curve)."""
    p = read_probes(probes_csv_path)
    fcol = f"{mesh}.fz"
    for col in (fcol, "electric_resistance"):
        if col not in p:
            raise ValueError(f"{probes_csv_path}: no {col!r} column for plot_compaction")
    x = np.abs(p[fcol])
    if area is not None:
        if not area > 0:
            raise ValueError(f"area must be positive [m^2], got {area}")
        x = x / float(area)
        xlabel, sym, unit = f"pressure on {mesh} [Pa]", "p", "Pa"
    else:
        xlabel, sym, unit = f"force on {mesh} [N]", "F", "N"
    r = p["electric_resistance"]
    ok = _finite_positive(x, r)
    skip = compaction_skip_reason(p, mesh)
    exponent, c, xsplit = hertz_fit(x, r) if skip is None else (math.nan, math.nan, math.nan)

    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    if skip is None:
        ax.loglog(x[ok], r[ok], ".-", color="C0", ms=4, lw=0.8,
                  label=f"simulation ({int(ok.sum())} rows with {sym} > 0 and R finite)")
        xs = np.geomspace(xsplit, x[ok].max(), 50)
        ax.loglog(xs, c * xs ** HERTZ_EXPONENT, "--", color="C3", lw=1.6,
                  label=f"Hertz R = {c:.3g} {sym}$^{{-1/3}}$, fitted and drawn on "
                        f"{sym} $\\geq$ {xsplit:.3g} {unit} (upper half of the loaded range)")
        px, pr = load_points(x, r)
        ax.loglog(px, pr, "o", mfc="none", color="C1", ms=6,
                  label=f"the {len(px)} distinct loads fitted ({sym} $\\geq$ "
                        f"{LOAD_FLOOR:.0%} of the largest, within {LOAD_MERGE:.0%} merged)")
        k = np.polyfit(np.log(px), np.log(pr), 1)[1]
        xl = np.geomspace(px.min(), px.max(), 50)
        ax.loglog(xl, np.exp(k) * xl ** exponent, ":", color="0.3", lw=1.0,
                  label=f"least squares over the {len(px)} distinct loads: "
                        + exponent_text(exponent, sym).replace("^", "$^{") + "}$")
        ax.set_xlabel(xlabel)
        ax.set_ylabel("bed resistance [Ohm]")
        ax.grid(True, which="both", alpha=0.3)
        # below the axes: inside, it hid the loaded end of the curve
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), fontsize=7.5, frameon=False)
    else:
        ax.set_axis_off()
        ax.text(0.5, 0.5, "No compaction curve:\n" + _wrap(skip, 60), transform=ax.transAxes,
                ha="center", va="center", fontsize=11)
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return exponent


def _wrap(text, width):
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def plot_all(probes_csv_path, outdir, mesh="lid", area=None) -> dict:
    """run.png, and compaction.png when <mesh>.fz and electric_resistance exist and the mesh was
    loaded while the bed conducted (compaction_skip_reason), in outdir. Returns {"run": path,
    "compaction": path or None, "exponent": float or None, "compaction_note": None or why
    compaction.png was not drawn, "fit_points": the distinct loads the exponent was fitted on}."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    out = {"run": outdir / "run.png", "compaction": None, "exponent": None,
           "compaction_note": None, "fit_points": 0}
    plot_run(probes_csv_path, out["run"])
    with open(probes_csv_path, newline="", encoding="utf-8") as fh:
        header = [h.strip() for h in next(csv.reader(fh), [])]
    if f"{mesh}.fz" in header and "electric_resistance" in header:
        skip = compaction_skip_reason(read_probes(probes_csv_path), mesh)
        if skip is not None:
            out["compaction_note"] = f"compaction.png not drawn: {skip}"
        else:
            out["compaction"] = outdir / "compaction.png"
            out["exponent"] = plot_compaction(probes_csv_path, out["compaction"], mesh, area)
            p = read_probes(probes_csv_path)
            out["fit_points"] = len(load_points(np.abs(p[f"{mesh}.fz"]),
                                                p["electric_resistance"])[0])
    return out
