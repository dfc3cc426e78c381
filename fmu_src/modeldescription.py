"""Complete pythonfmu's modelDescription.xml with what pythonfmu 0.7 cannot write.

pythonfmu writes names, causality, variability, initial, start values and descriptions. This adds,
from the variable table of build.py: the unit, min and max of every Real (and min/max of every
Integer), the <UnitDefinitions> those units refer to (SI base-unit exponents), and the
<InitialUnknowns> of <ModelStructure> (every output is calculated at initialization) and the
<DefaultExperiment> of the scene (table["default_experiment"]: startTime, stopTime = duration,
stepSize = output_interval), each in the FMI 2.0 schema's order, so that
`fmpy.validation.validate_fmu` reports no problem.
"""

from __future__ import annotations

from xml.etree import ElementTree as ET

# SI base-unit exponents of the units GranuCond uses
UNITS = {
    "V": dict(kg=1, m=2, s=-3, A=-1),
    "A": dict(A=1),
    "Ohm": dict(kg=1, m=2, s=-3, A=-2),
    "Ohm.m": dict(kg=1, m=3, s=-3, A=-2),
    "S": dict(kg=-1, m=-2, s=3, A=2),
    "W": dict(kg=1, m=2, s=-3),
    "K": dict(K=1),
    "N": dict(kg=1, m=1, s=-2),
    "m": dict(m=1),
    "s": dict(s=1),
    "1": dict(),
}

# order of the elements of fmiModelDescription in the FMI 2.0 schema
ORDER = ["CoSimulation", "ModelExchange", "UnitDefinitions", "TypeDefinitions", "LogCategories",
         "DefaultExperiment", "VendorAnnotations", "ModelVariables", "ModelStructure"]


def _fmt(x) -> str:
    return f"{float(x):.16g}"


def _insert_in_order(root, element) -> None:
    """Insert element among root's children where the FMI 2.0 schema puts it (ORDER)."""
    rank = ORDER.index(element.tag)
    children = list(root)
    pos = next((i for i, c in enumerate(children) if ORDER.index(c.tag) > rank), len(children))
    root.insert(pos, element)


def _default_experiment(root, experiment: dict | None) -> None:
    """Replace pythonfmu's DefaultExperiment (if any) by experiment's ({attribute: seconds})."""
    old = root.find("DefaultExperiment")
    if old is not None:
        root.remove(old)
    if experiment:
        _insert_in_order(root, ET.Element("DefaultExperiment",
                                          {k: _fmt(v) for k, v in experiment.items()}))


def _annotate(var, typ, spec: dict, used: set, *, real: str, integer: str) -> None:
    """The description of the variable element `var` and the unit, min and max of its type
    element `typ` (FMI 2.0: the child, FMI 3.0: the element itself) from the variable table
    `spec` by name; the units it uses are added to `used`. real / integer: the tags of the
    version's float and integer types."""
    v = spec.get(var.get("name"))
    if v is None:
        raise ValueError(f"variable {var.get('name')!r} of the slave is not in the table")
    if v.get("description"):
        var.set("description", v["description"])
    if typ.tag == real and v.get("unit"):
        typ.set("unit", v["unit"])
        used.add(v["unit"])
    if typ.tag in (real, integer):
        for key in ("min", "max"):
            if key in v:
                typ.set(key, _fmt(v[key]) if typ.tag == real else str(int(v[key])))


def _set_unit_definitions(root, used: set, *, keep_empty: bool) -> None:
    """<UnitDefinitions> of the units in `used` (UNITS: their SI base-unit exponents) in place of
    pythonfmu's; keep_empty: written even when no variable has a unit (FMI 2.0 as built so far),
    else left out."""
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    units = ET.Element("UnitDefinitions")
    for u in sorted(used):
        ue = ET.SubElement(units, "Unit", name=u)
        ET.SubElement(ue, "BaseUnit", {k: str(e) for k, e in UNITS[u].items()})
    if used or keep_empty:
        _insert_in_order(root, units)


def _indented(root) -> bytes:
    """The XML document of root, pythonfmu's pretty-printing dropped and indented anew."""
    for el in root.iter():
        if el.text is not None and not el.text.strip():
            el.text = None
        if el.tail is not None and not el.tail.strip():
            el.tail = None
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def complete_xml(xml: bytes, table: dict) -> bytes:
    """The completed modelDescription (bytes) for a build.py variable table."""
    root = ET.fromstring(xml)
    spec = {v["name"]: v for v in table["variables"]}
    used = set()
    mv = root.find("ModelVariables")
    outputs = []
    for index, sv in enumerate(mv.findall("ScalarVariable"), start=1):
        _annotate(sv, sv[0], spec, used, real="Real", integer="Integer")
        if sv.get("causality") == "output":
            outputs.append(index)
    _set_unit_definitions(root, used, keep_empty=True)
    _default_experiment(root, table.get("default_experiment"))
    ms = root.find("ModelStructure")
    for tag in ("InitialUnknowns",):
        old = ms.find(tag)
        if old is not None:
            ms.remove(old)
    if outputs:
        iu = ET.SubElement(ms, "InitialUnknowns")
        for i in outputs:
            ET.SubElement(iu, "Unknown", index=str(i))
    return _indented(root)


def complete_xml3(xml: bytes, table: dict) -> bytes:
    """pythonfmu3's modelDescription.xml (FMI 3.0) completed for a build3 variable table
    (table["fmi3"]): the description, min and max of every Float64 and Int32 (of an array: of
    each element), the units and the <UnitDefinitions> they refer to, the scene's
    <DefaultExperiment>."""
    root = ET.fromstring(xml)
    spec = {v["name"]: v for v in table["fmi3"]}
    used = set()
    for var in root.find("ModelVariables"):
        _annotate(var, var, spec, used, real="Float64", integer="Int32")
    _set_unit_definitions(root, used, keep_empty=False)
    _default_experiment(root, table.get("default_experiment"))
    return _indented(root)
