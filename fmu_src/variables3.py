"""The FMI 3.0 variables of GranuCond's FMU: build.py's scalar variable table grouped into arrays.

The FMI 3.0 slave (granucond_bed_slave3.py) computes on the same scalar values as the FMI 2.0
one (granucond_bed_core.py); each FMI 3.0 variable here is a list of those scalars (`slots`, the
scalar value references in the table's order) with one type, causality and unit:

- the inputs and outputs of the electrodes as arrays by drive kind: `voltage_electrodes.voltage`
  (input, V) and `voltage_electrodes.current` (output, A) over the voltage electrodes, and
  `current_electrodes.current` (input, A) and `current_electrodes.voltage` (output, V) over the
  current electrodes, each in the scene's order of the electrodes and present when there is such
  an electrode; their size is the structural parameter `voltage_electrodes.n` or
  `current_electrodes.n` (fixed at build: the FMU serves one scene's electrodes);
- the port conductance matrix `Y` (output, S) as one n_electrodes x n_electrodes array, row-major
  (Y[a, b] = dI(a)/dV(b), the FMI 2.0 FMU's Y_a_b), sized by the structural parameter
  `n_electrodes`;
- every other variable a scalar of the FMI 2.0 name (Real as Float64, Integer as Int32);
- and the independent variable `time` (s), which FMI 3.0 requires (no slot: the slave's time).
"""

from __future__ import annotations

FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "String": "String"}
STRUCTURAL = "UInt64"  # the type of the structural parameters (array sizes)


def _kind_arrays(table: dict, by_name: dict) -> list:
    """The electrode arrays and their size parameters, by drive kind (module docstring)."""
    out = []
    for kind, other in (("voltage", "current"), ("current", "voltage")):
        ids = [m for m, k in zip(table["electrodes"], table["kinds"]) if k == kind]
        if not ids:
            continue
        size = f"{kind}_electrodes.n"
        listed = ", ".join(ids)
        out.append(dict(name=size, type=STRUCTURAL, causality="structuralParameter",
                        variability="fixed", initial="exact", start=len(ids), slots=[],
                        description=f"Number of {kind} electrodes ({listed}): the size of "
                        f"{kind}_electrodes.{kind} and {kind}_electrodes.{other}, fixed by the "
                        "build scene"))
        for q, causality in ((kind, "input"), (other, "output")):
            first = by_name[f"{ids[0]}.{q}"]
            what = ("Voltages" if q == "voltage" else "Currents into the bed") + \
                f" of the {kind} electrodes {listed}, in this order"
            out.append(dict({k: first[k] for k in ("unit", "min", "max", "variability")
                             if k in first},
                            name=f"{kind}_electrodes.{q}", type="Float64", causality=causality,
                            description=what + (" (held over a step)" if causality == "input"
                                                else ""),
                            dims=[size], slots=[f"{m}.{q}" for m in ids],
                            **({"initial": "calculated"} if causality == "output" else {})))
    return out


def fmi3_variables(table: dict) -> list:
    """The FMI 3.0 variables of a build.py variable table, in value-reference order: dicts with
    name, type (Float64, Int32, UInt64, String), causality, variability, description, unit, min,
    max, initial, start (scalars as in the table), dims (the names of the structural parameters
    of an array, outermost first) and slots (the scalar variables' names it holds)."""
    by_name = {v["name"]: v for v in table["variables"]}
    ids = table["electrodes"]
    port = {f"{m}.{q}" for m in ids for q in ("voltage", "current")}
    ys = [f"Y_{a}_{b}" for a in ids for b in ids]
    out, arrays_done = [dict(name="time", type="Float64", causality="independent",
                             variability="continuous", unit="s", slots=[],
                             description="Simulation time")], False
    for v in table["variables"]:
        name = v["name"]
        if name in port or name in ys:
            if not arrays_done:  # the arrays where the first electrode variable was
                y0 = by_name[ys[0]]
                out += _kind_arrays(table, by_name)
                out.append(dict(name="n_electrodes", type=STRUCTURAL,
                                causality="structuralParameter", variability="fixed",
                                initial="exact", start=len(ids), slots=[],
                                description="Number of electrodes (" + ", ".join(ids) + "): "
                                "the size of both dimensions of Y, fixed by the build scene"))
                out.append(dict({k: y0[k] for k in ("unit", "min", "max", "variability")},
                                name="Y", type="Float64", causality="output",
                                initial="calculated", dims=["n_electrodes", "n_electrodes"],
                                slots=ys, description="Port conductance matrix Y[a, b] = "
                                "dI(a)/dV(b) of the electrodes " + ", ".join(ids) + " (rows a, "
                                "columns b, row-major; I = Y V as if all were voltage-driven), "
                                "for implicit coupling"))
                arrays_done = True
            continue
        out.append(dict(v, type=FMI3_TYPES[v["type"]], slots=[name]))
    return out
