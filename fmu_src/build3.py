"""Build GranuCond3.fmu: the granular bed as an FMI 3.0 co-simulation unit (pythonfmu3).

    granucond fmu build --fmi 3 [--scene FILE] [-o PATH]

The same scene staging as the FMI 2.0 FMU (build.stage: the bundled scene, the package, the
shared BedCore, the variable table), with the table's FMI 3.0 grouping (variables3.fmi3_variables:
the electrodes' ports and Y as arrays) in table["fmi3"]; pythonfmu3 builds the archive from
granucond_bed_slave3.py, and `_finish_archive3` completes its modelDescription.xml
(modeldescription.complete_xml3: min/max, units), adds documentation/ (documentation3.py) and
drops what the FMU does not run on (the platforms other than x86_64-linux). The model is GranuCond3 (binaries/x86_64-linux/GranuCond3.so),
another model identifier than the FMI 2.0 FMU's, so that both can be loaded in one process and
sit in one folder. Its binary is pythonfmu3 0.3.4's export library compiled from fmu_src/wrapper3/
with one patch (the PyState released once at exit: wrapper3/README.md) where this machine has a
C++ compiler and the Python headers, else pythonfmu3's stock one (fmu_src/granucond_bed_slave3.py
says what the binary means for error statuses).
"""

from __future__ import annotations

import os
import sys
import tempfile
import zipfile
from pathlib import Path

from fmu_src import build, documentation3, modeldescription, variables3

MODEL_NAME = "GranuCond3"
SLAVE = build.HERE / "granucond_bed_slave3.py"
PLATFORMS = ("x86_64-linux",)  # binaries/ kept: the one the FMU's package runs on
WRAPPER3 = build.HERE / "wrapper3"  # pythonfmu3 0.3.4's C++ export library, patched


def export_library3() -> tuple[Path | None, str]:
    """The patched pythonfmu3 export library (fmu_src/wrapper3/) compiled for this machine
    (Linux x86-64, this interpreter's Python headers), cached as build.export_library's;
    (path, "") or (None, why not)."""
    return build.compiled_wrapper(WRAPPER3, "wrapper3", "libpythonfmu3-export.so", [])


def with_fmi3(table: dict) -> dict:
    """The variable table with its FMI 3.0 variables (table["fmi3"]) and model name."""
    return dict(table, model_name=MODEL_NAME, fmi3=variables3.fmi3_variables(table))


def _finish_archive3(fmu: Path, table: dict, binary: Path | None) -> None:
    """Rewrite pythonfmu3's archive once: modelDescription.xml completed
    (modeldescription.complete_xml3), binaries/ only for PLATFORMS, the x86_64-linux binary
    replaced by `binary` (the patched library; None: the stock one stays), documentation/ added
    (documentation3: index.html of the variables, the licence texts)."""
    added = documentation3.documentation_files3(table, {
        "GranuCond-LICENSE.txt": build.granucond_licence(),
        "pythonfmu3-LICENSE.txt": documentation3.pythonfmu3_licence()})
    new = fmu.with_name(fmu.name + ".tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(new, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            parts = item.filename.split("/")
            if item.filename in added or (parts[0] == "binaries" and len(parts) > 2
                                          and parts[1] not in PLATFORMS):
                continue
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = modeldescription.complete_xml3(data, table)
            elif item.filename == f"binaries/x86_64-linux/{MODEL_NAME}.so" and binary is not None:
                data = binary.read_bytes()  # the patched library in place of the stock one
            zout.writestr(item, data)
        for name, data in added.items():
            zout.writestr(name, data)
    os.replace(new, fmu)


def build3(output=None, scene_path=None) -> Path:
    """GranuCond3.fmu for the scene at scene_path (None: the built-in default scene), as
    build.build does the FMI 2.0 FMU; returns its path."""
    try:
        from pythonfmu3 import FmuBuilder
    except ModuleNotFoundError as e:
        from granucond_fmu.errors import GranuCondError

        raise GranuCondError("--fmi 3 needs pythonfmu3 (pip install 'granucond_fmu[fmi3]' or "
                             "pip install pythonfmu3)") from e
    with tempfile.TemporaryDirectory(prefix="granucond_fmu3_build_") as tmp:
        _, table, project, output = build.stage(tmp, scene_path, output, MODEL_NAME, SLAVE,
                                                with_fmi3)
        built = FmuBuilder.build_FMU(
            Path(tmp) / "src" / SLAVE.name, dest=output.parent, project_files=project,
            canGetAndSetFMUState=True, canSerializeFMUState=True,
            canHandleVariableCommunicationStepSize=True, needsExecutionTool=True)
        sys.modules.pop(SLAVE.stem, None)  # (as build.build: a later build imports it anew)
    built = Path(built)
    if built != output:
        os.replace(built, output)
    binary, why = export_library3()
    if binary is None:
        print(f"granucond: note: GranuCond3.fmu keeps pythonfmu3's stock binary, which may abort "
              f"its host at exit: {why}", file=sys.stderr)
    _finish_archive3(output, table, binary)
    return output


