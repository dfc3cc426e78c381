"""The reference of the scene file's keys, generated from the key tables (scene.schema), so that it
cannot drift from what the reader accepts: every table with every key's kind, default, meaning
with its unit, and choices, as markdown.

    python -m granucond_fmu.scene.reference [-o docs/scene-keys.md]

docs/scene-keys.md is this output (tests/scene/test_reference.py holds the two equal).
"""

from __future__ import annotations

import argparse
import sys

from granucond_fmu.scene import schema
from granucond_fmu.scene.files import toml_value

# what a value of each kind of Key must be (schema._coerce checks it)
KINDS = {
    "float": "a finite number",
    "positive": "a number > 0",
    "nonnegative": "a number >= 0",
    "int": "an integer",
    "posint": "an integer >= 1",
    "bool": "yes / no or true / false",
    "str": "a string",
    "strlist": "a list of names (one name: a string)",
    "strpair": "a list of two names",
    "vec3": "a list of 3 numbers",
    "vec2": "a list of 2 numbers",
    "numlist": "a list of numbers",
    "numpairs": "a list of at least two [x, y] pairs",
    "spheres": "a list of [x, y, z, r] rows",
    "bool3": "a list of 3 booleans, one per axis x, y, z",
    "auto_positive": "\"auto\" or a number > 0",
    "table": "a table of keys",
    "value": "a string or a list of names",
}

# the subtables a key of a table holds, listed after their parent
SUBTABLES = {"mesh": ("mesh.motion", schema.MOTION, "How a `[[mesh]]` moves; also the keys of "
                      "the `motion` of a `[[modify]]`")}


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def key_rows(keys: dict[str, schema.Key]) -> list[str]:
    """The markdown table of one table's keys: key, kind, default, meaning [unit], choices."""
    rows = ["| key | kind | default | meaning [unit] | choices |", "|---|---|---|---|---|"]
    for name, k in keys.items():
        kind = f"{k.kind} (<= {k.limit:g})" if k.limit is not None else k.kind
        default = ("required" if k.required else "not set" if k.default is None
                   else f"`{toml_value(k.default)}`")
        choices = ", ".join(f"`{c}`" for c in k.choices)
        rows.append(f"| `{name}` | {kind} | {default} | {_cell(k.doc)} | {choices} |")
    return rows


def markdown() -> str:
    """The scene-key reference: every table of schema.TABLES (and the [mesh.motion] subtable) with
    its keys, then the kinds."""
    out = ["# Scene file keys", "",
           "Generated from `granucond_fmu/scene/schema.py` by "
           "`python -m granucond_fmu.scene.reference -o docs/scene-keys.md`; do not edit by hand. "
           "Units are SI. A key that is not set takes its default; \"not set\" means the key is "
           "optional and absent unless given (its meaning says what holds then). Key names "
           "follow the seed (Aspherix) verbatim.", ""]
    for table, (shape, keys) in schema.TABLES.items():
        header = f"[[{table}]]" if shape == "array" else f"[{table}]"
        what = (f"An array of tables: one `{header}` per entry." if shape == "array"
                else f"One table, `{header}`.")
        out += [f"## `{header}`", "", what, ""] + key_rows(keys) + [""]
        if table in SUBTABLES:
            sub, sub_keys, doc = SUBTABLES[table]
            out += [f"### `[{sub}]`", "", f"{doc}.", ""] + key_rows(sub_keys) + [""]
    out += ["## Kinds", "", "| kind | value |", "|---|---|"]
    out += [f"| {kind} | {_cell(text)} |" for kind, text in KINDS.items()]
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m granucond_fmu.scene.reference",
                                 description="Write the scene-key reference (markdown).")
    ap.add_argument("-o", "--output", help="file to write (default: standard output)")
    args = ap.parse_args(argv)
    text = markdown()
    if args.output:
        with open(args.output, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
