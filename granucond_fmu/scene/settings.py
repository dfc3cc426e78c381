"""Typed settings built from the scene's key tables (scene.schema), so that a setting's name and
default are written once, in its `Key`.

    scene_key(table, name)     a dataclass field that is the scene key `name` of `table`: its
                               default is the Key's (the field is named as the key)
    table_values(cls, values)  {field: value} of cls's scene-key fields from a checked table
    settings_of(table)         a class decorator: a dataclass with one field per key of `table`
    key_fields(cls)            (field, Key) of each scene-key field of a settings dataclass

A consumer that holds only some keys of a table (dem.engine.DEMSettings of [simulation],
dem.walls.MeshMotion of [mesh.motion]) declares them with `scene_key` next to its own plain fields;
one that holds a whole table (model.ConductivitySettings) is `settings_of` that table.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

from granucond_fmu.scene.schema import Key

SCENE_KEY = "scene_key"  # the metadata entry of a field that is a scene key: its Key

# the Python type of a value of each Key kind (what check_table returns), for the annotations of
# settings_of's fields
KIND_TYPES = {"float": "float", "positive": "float", "nonnegative": "float", "int": "int",
              "posint": "int", "bool": "bool", "str": "str", "strlist": "list[str]",
              "strpair": "list[str]", "vec3": "list[float]", "vec2": "list[float]",
              "numlist": "list[float]", "numpairs": "list[list[float]]", "bool3": "list[bool]",
              "auto_positive": "float", "table": "dict", "spheres": "list[list[float]]",
              "value": "Any"}


def scene_key(table: dict[str, Key], name: str, *, convert: Callable | None = None,
              default: Any = dataclasses.MISSING) -> Any:
    """A dataclass field for the key `name` of `table` (the field must be named `name`): its
    default is the Key's, passed through `convert` (e.g. tuple, for a list default of a frozen
    value). `default` only for a key the table requires (it has none to give): what the
    dataclass takes when built outside a scene (MeshMotion() is "fixed")."""
    key = table[name]
    if not key.required:
        if default is not dataclasses.MISSING:
            raise ValueError(f"{name}: the default is the schema's {key.default!r}; give none")
        default = key.default if convert is None or key.default is None else convert(key.default)
    meta = {SCENE_KEY: key, "table": table, "convert": convert}
    return dataclasses.field(default=default, metadata=meta)


def key_fields(cls) -> list[tuple[dataclasses.Field, Key]]:
    """(field, its Key) of every field of the settings dataclass cls that is a scene key."""
    return [(f, f.metadata[SCENE_KEY]) for f in dataclasses.fields(cls)
            if SCENE_KEY in f.metadata]


def table_values(cls, values: dict, table: dict[str, Key] | None = None) -> dict:
    """{field name: value} of the scene-key fields of cls from `values`, a table as check_table
    returns it (every key present, defaults filled in), each passed through its `convert` (a None
    value stays None). `table`: only the fields that are keys of that table (a dataclass that
    gathers keys of several tables, thermal.conduction.HeatSettings); None: every one."""
    out = {}
    for f, _ in key_fields(cls):
        if table is not None and f.metadata["table"] is not table:
            continue
        v = values[f.name]
        convert = f.metadata["convert"]
        out[f.name] = convert(v) if convert is not None and v is not None else v
    return out


def settings_of(table: dict[str, Key]):
    """Class decorator: the class becomes a dataclass with one field per key of `table`, named as
    the key, typed by its kind (Optional when its default is None) and with the Key's default;
    the required keys come first (they have no default), then the others in the table's order."""
    def build(cls):
        order = [n for n, k in table.items() if k.required] + \
                [n for n, k in table.items() if not k.required]
        annotations = {}
        for n in order:
            k = table[n]
            t = KIND_TYPES[k.kind]
            annotations[n] = t if k.default is not None or k.required else f"{t} | None"
            setattr(cls, n, scene_key(table, n))
        cls.__annotations__ = {**annotations, **cls.__dict__.get("__annotations__", {})}
        return dataclasses.dataclass(cls)

    return build
