"""The FMI 3.0 FMU's documentation/ folder (GranuCond3.fmu): index.html, its entry point, with
the variables of the table's FMI 3.0 grouping (table["fmi3"], variables3.py), and licenses/
(license.txt, the overview, with GranuCond's and pythonfmu3's licence texts).

    files = documentation_files3(table, licences)   # {member name in the FMU: bytes}
"""

from __future__ import annotations

import html
import importlib.metadata
from pathlib import Path

from fmu_src import documentation


def pythonfmu3_licence() -> Path:
    """pythonfmu3's LICENSE from its installed distribution's metadata; a path that does not
    exist when it has none (license.txt then names it missing)."""
    try:
        dist = importlib.metadata.distribution("pythonfmu3")
    except importlib.metadata.PackageNotFoundError:
        return Path("pythonfmu3-LICENSE-not-installed")
    for f in dist.files or ():
        if f.name == "LICENSE" and any(part.endswith(".dist-info") for part in f.parts):
            return Path(dist.locate_file(f))
    return Path("pythonfmu3-LICENSE-not-found")


def _text(v) -> str:
    return html.escape("" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v)))


def index_html3(table: dict, licences: list[str]) -> str:
    """documentation/index.html of GranuCond3.fmu: the model, its platform and behaviour, every
    FMI 3.0 variable (name, causality, variability, type, dimensions, unit, start, min, max,
    description) and the licences."""
    rows = []
    for v in table["fmi3"]:
        dims = " x ".join(v.get("dims", ())) or "scalar"
        rows.append("<tr>" + "".join(f"<td>{x}</td>" for x in (
            f"<code>{_text(v['name'])}</code>", _text(v["causality"]), _text(v["variability"]),
            _text(v["type"]), _text(dims), _text(v.get("unit", "")), _text(v.get("start")),
            _text(v.get("min")), _text(v.get("max")), _text(v.get("description")))) + "</tr>")
    scene = table.get("bundled_scene")
    where = (f"the scene bundled in resources/{scene}" if scene else
             "GranuCond's built-in default scene")
    lic = "".join(f'<li><a href="licenses/{_text(n)}">{_text(n)}</a></li>' for n in licences)
    exp = ", ".join(f"{k} = {v:g} s" for k, v in (table.get("default_experiment") or {}).items())
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{_text(table['model_name'])}</title>
<style>table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:2px 6px;
vertical-align:top}}</style></head>
<body>
<h1>{_text(table['model_name'])}: a granular bed as an FMI 3.0 co-simulation FMU</h1>
<p>DC current and Joule heating through the contact network of a granular bed (GranuCond), the
same outputs as GranuCond.fmu (FMI 2.0) of the same scene, with the electrode ports and the port
conductance matrix Y as arrays. Built for {_text(where)} (parameter <code>scene_file</code>
empty means it); electrodes: {_text(', '.join(f'{m} ({k})' for m, k in zip(
        table['electrodes'], table['kinds'])))}. Units SI.</p>
<p>Platform: Linux x86-64 only (binaries/x86_64-linux: pythonfmu3's export library); the FMU
runs in the CPython of its host process, with numpy, scipy, numba, pyamg and psutil installed
(resources/requirements.txt).</p>
<p>Default experiment: {_text(exp or 'none')}. Time starts at 0 s.</p>
<p>Errors: every refused call is logged through the FMI logger with status error; fmi3DoStep
returns fmi3Error for a refused or failed step (and after a failed initialization), the other
calls return fmi3OK (a refused input keeps its value). Every output is finite and within its
[min, max].</p>
<h2>Variables</h2>
<table><tr><th>name</th><th>causality</th><th>variability</th><th>type</th><th>dimensions</th>
<th>unit</th><th>start</th><th>min</th><th>max</th><th>description</th></tr>
{chr(10).join(rows)}
</table>
<h2>Licences</h2>
<ul>{lic}</ul>
</body></html>
"""


def licence_overview3(texts: dict, missing: list[str]) -> str:
    """documentation/licenses/license.txt of GranuCond3.fmu: which licence covers which part."""
    lines = ["Licences of the parts of this FMU", "",
             "- resources/granucond_fmu, resources/granucond_bed_*.py: GranuCond (MIT, "
             "pyproject.toml)" + ("; text: GranuCond-LICENSE.txt" if "GranuCond-LICENSE.txt"
                                  in texts else ""),
             "- resources/pythonfmu3, sources/ and binaries/x86_64-linux (pythonfmu3 and its "
             "export library): MIT" + ("; text: pythonfmu3-LICENSE.txt"
                                       if "pythonfmu3-LICENSE.txt" in texts else ""), ""]
    lines += [f"({m}: no licence text at build time)" for m in missing]
    return "\n".join(lines) + "\n"


def documentation_files3(table: dict, licence_files: dict[str, Path]) -> dict[str, bytes]:
    """{FMU member: bytes} of GranuCond3.fmu's documentation/: index.html and licenses/
    (license.txt and the texts of licence_files, {name in the FMU: source file})."""
    out = {k: v for k, v in documentation.documentation_files(table, licence_files).items()
           if k not in ("documentation/index.html", "documentation/licenses/license.txt")}
    texts = {n for n, p in licence_files.items() if p.is_file()}
    missing = [n for n, p in licence_files.items() if not p.is_file()]
    out["documentation/licenses/license.txt"] = licence_overview3(
        dict.fromkeys(texts), missing).encode()
    out["documentation/index.html"] = index_html3(table, ["license.txt", *sorted(texts)]).encode()
    return out
