"""The FMU's documentation/ folder (FMI 2.0: documentation/index.html is its entry point, and
documentation/licenses/license.txt that of the licences), generated from build.py's variable
table so that it cannot drift from modelDescription.xml.

    files = documentation_files(table, licences)   # {member name in the FMU: bytes}
"""

from __future__ import annotations

import html
from pathlib import Path

PLATFORM = ("Linux x86-64 only (binaries/linux64: GranuCond's patched pythonfmu export library, "
            "fmu_src/wrapper); the FMU runs in the CPython of its host process, with numpy, "
            "scipy, numba, pyamg and psutil installed (resources/requirements.txt)")


def _cell(v) -> str:
    return html.escape("" if v is None else str(v))


def _number(v) -> str:
    return "" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v))


def index_html(table: dict, licences: list[str]) -> str:
    """documentation/index.html: the model, its platform, its default experiment, every variable
    (name, causality, variability, type, unit, start, min, max, description) and the licences."""
    exp = table.get("default_experiment") or {}
    rows = []
    for v in table["variables"]:
        rows.append("<tr>" + "".join(f"<td>{x}</td>" for x in (
            f"<code>{_cell(v['name'])}</code>", _cell(v["causality"]), _cell(v["variability"]),
            _cell(v["type"]), _cell(v.get("unit", "")), _cell(_number(v.get("start"))),
            _cell(_number(v.get("min"))), _cell(_number(v.get("max"))),
            _cell(v.get("description")))) + "</tr>")
    scene = table.get("bundled_scene")
    where = (f"built for the scene bundled in <code>resources/{_cell(scene)}</code> (with the "
             "files it names; parameter <code>scene_file</code> empty means it)" if scene else
             "built for GranuCond's built-in default scene (parameter <code>scene_file</code> "
             "empty means it)")
    lic = "".join(f'<li><a href="licenses/{_cell(n)}">{_cell(n)}</a></li>' for n in licences)
    experiment = ", ".join(f"{k} = {v:g} s" for k, v in exp.items()) or "none"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{_cell(table['model_name'])}</title>
<style>table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:2px 6px;
vertical-align:top}}</style></head>
<body>
<h1>{_cell(table['model_name'])}: a granular bed as an FMI 2.0 co-simulation FMU</h1>
<p>DC current and Joule heating through the contact network of a granular bed (GranuCond):
electrode voltages or currents in; the other of each pair, the port conductances, resistance,
conductance, power, temperatures and mesh forces out. Units SI. This FMU is {where};
electrodes: {_cell(', '.join(f'{m} ({k})' for m, k in zip(table['electrodes'], table['kinds'])))}.
</p>
<p>Platform: {_cell(PLATFORM)}.</p>
<p>Default experiment: {_cell(experiment)}.</p>
<p>Errors: every refused call (a bad value, a step out of order, a failed initialization) is
logged through the FMI logger with status error and returns fmi2Error; the instance stays
usable. An input outside its [min, max] is refused. Every output is finite and within its
[min, max]; where a quantity does not exist, the description says which value stands for it.</p>
<h2>Variables</h2>
<table><tr><th>name</th><th>causality</th><th>variability</th><th>type</th><th>unit</th>
<th>start</th><th>min</th><th>max</th><th>description</th></tr>
{chr(10).join(rows)}
</table>
<h2>Licences</h2>
<ul>{lic}</ul>
</body></html>
"""


def licence_overview(texts: dict[str, str], missing: list[str]) -> str:
    """documentation/licenses/license.txt: which licence covers which part of the FMU."""
    lines = ["Licences of the parts of this FMU", "",
             "- resources/granucond_fmu, resources/granucond_bed_slave.py: GranuCond (MIT, "
             "pyproject.toml)" + ("; text: GranuCond-LICENSE.txt" if "GranuCond-LICENSE.txt"
                                  in texts else ""),
             "- resources/pythonfmu and binaries/linux64 (pythonfmu 0.7.0 and its export library, "
             "patched by GranuCond): MIT, text: pythonfmu-LICENSE.txt", ""]
    lines += [f"({m}: no licence text at build time; the build copies the repository's LICENSE "
              "file when there is one)" for m in missing]
    return "\n".join(lines) + "\n"


def documentation_files(table: dict, licence_files: dict[str, Path]) -> dict[str, bytes]:
    """{FMU member: bytes} of documentation/: index.html and licenses/ (license.txt and the
    texts of licence_files, {name in the FMU: source file}; a source that is absent is named as
    missing in license.txt)."""
    texts = {n: p.read_text(encoding="utf-8") for n, p in licence_files.items() if p.is_file()}
    missing = [n for n, p in licence_files.items() if not p.is_file()]
    out = {f"documentation/licenses/{n}": t.encode() for n, t in texts.items()}
    out["documentation/licenses/license.txt"] = licence_overview(texts, missing).encode()
    names = ["license.txt", *texts]
    out["documentation/index.html"] = index_html(table, names).encode()
    return out
