"""The files a scene file names, and a self-contained copy of a scene (its files beside it).

    named_files(path)            # [NamedFile(table, index, key, value, file)]: each path named
    bundle_scene(path, folder)   # folder/<scene>.toml + folder/files/...: the copy, paths relative

Which keys hold paths is the schema's word (`Key.path` in scene.schema: mesh file, particles file
and contacts today), so a key added there with path=True is found and copied here too. A path is
relative to the scene file's folder (as the reader resolves it) unless absolute. The copy is for an
archive that must not depend on the machine it was built on (the FMU's resources/scene/): every
named file is copied once (a file named twice, by the same or another spelling, is one copy) under
files/, a second file of the same name getting a numbered one (bed.csv, bed_2.csv), and the
scene's TOML is written anew with those paths, relative to the copy. Comments and the layout of the
original TOML are not kept (the keys and values are: the copy reads as the same scene).
"""

from __future__ import annotations

import json
import math
import re
import shutil
import tomllib
from pathlib import Path
from typing import NamedTuple

from granucond_fmu.errors import SceneError, file_problem
from granucond_fmu.scene import schema

FILES = "files"  # the folder of the copied files, beside the copied TOML


class NamedFile(NamedTuple):
    """One path-valued key of a scene: table, its index among [[table]]s (None: a [table]), key,
    its value as written and the file it names (resolved)."""

    table: str
    index: int | None
    key: str
    value: str
    file: Path


def _read(path: Path) -> dict:
    problem = file_problem(path)
    if problem:  # before opening it: /dev/zero would never end
        raise SceneError(f"scene file {problem}: {path}", key="scene", value=str(path))
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError) as e:  # ValueError: TOML's, UTF-8's, an int's
        raise SceneError(f"scene file {str(path)!r} cannot be read: {e}", key="scene",
                         value=str(path)) from None


def _path_keys(doc: dict):
    """(table, index, key, the table dict) of every path-valued key set in the TOML document."""
    for name, (shape, keys) in schema.TABLES.items():
        tables = doc.get(name)
        if tables is None:
            continue
        entries = enumerate(tables) if shape == "array" else [(None, tables)]
        for index, t in entries:
            if not isinstance(t, dict):
                continue
            for key, spec in keys.items():
                if spec.path and isinstance(t.get(key), str):
                    yield name, index, key, t


def named_files(path, doc: dict | None = None) -> list[NamedFile]:
    """Every file the scene file at path names through a path-valued key of the schema, in the
    order of the schema's tables and keys; SceneError naming the key when a file is missing.
    doc: the file's TOML document, when read already."""
    path = Path(path)
    base = path.resolve().parent
    out = []
    for table, index, key, t in _path_keys(_read(path) if doc is None else doc):
        value = t[key]
        file = (base / value) if not Path(value).is_absolute() else Path(value)
        label = f"[[{table}]] #{index + 1}" if index is not None else f"[{table}]"
        problem = file_problem(file)
        if problem:
            raise SceneError(f"{label} {key}: file {problem}: {file}", key=key, value=value,
                             file=str(path), hint="the path is relative to the scene file"
                             if problem.startswith("not found") else None)
        out.append(NamedFile(table, index, key, value, file.resolve()))
    return out


def _free_name(name: str, taken: set) -> str:
    """name, or name_2, name_3, ... (before the suffixes) when it is taken."""
    if name not in taken:
        return name
    stem, dot, suffixes = name.partition(".")
    k = 2
    while f"{stem}_{k}{dot}{suffixes}" in taken:
        k += 1
    return f"{stem}_{k}{dot}{suffixes}"


def bundle_scene(path, folder) -> Path:
    """Copy the scene file at path and every file it names into folder (created): the TOML as
    folder/<its name> with each path-valued key rewritten to files/<copy>, the files under
    folder/files/. Returns the copied TOML's path. The copy reads as the same document (checked)."""
    path = Path(path)
    folder = Path(folder)
    doc = _read(path)
    copies: dict[Path, str] = {}
    (folder / FILES).mkdir(parents=True, exist_ok=True)
    named = named_files(path, doc)
    for (table, index, key, t), nf in zip(_path_keys(doc), named):
        if nf.file not in copies:
            name = _free_name(nf.file.name, set(copies.values()))
            shutil.copy2(nf.file, folder / FILES / name)
            copies[nf.file] = name
        t[key] = f"{FILES}/{copies[nf.file]}"
    text = (f"# {path.name} with the files it names copied beside it ({FILES}/); "
            "written by granucond_fmu.scene.files\n\n" + dumps_toml(doc))
    if tomllib.loads(text) != doc:  # the writer below covers the scene's value types
        raise SceneError(f"scene file {str(path)!r}: its copy does not read back as the same "
                         "document (a TOML value the writer cannot spell)", key="scene",
                         value=str(path))
    out = folder / path.name
    out.write_text(text, encoding="utf-8")
    return out


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else _string(k)


def _string(s: str) -> str:
    # a JSON string is a TOML basic string, but for DEL, which TOML wants escaped
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def toml_value(v) -> str:
    """A value as a scene file spells it in TOML: string, bool, integer, float, array (a list or
    tuple), inline table."""
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML spelling for {type(v).__name__} {v!r}")


def dumps_toml(doc: dict) -> str:
    """A TOML document of doc (tomllib's output for a scene: top-level tables and arrays of
    tables; values nested deeper are written as inline tables)."""
    def is_tables(v):
        return isinstance(v, dict) or (isinstance(v, list) and v
                                       and all(isinstance(t, dict) for t in v))

    # plain keys first: after a table header they would belong to that table
    lines = [f"{_key(k)} = {toml_value(v)}" for k, v in doc.items() if not is_tables(v)]
    for name, v in doc.items():
        if not is_tables(v):
            continue
        tables, header = ([v], f"[{_key(name)}]") if isinstance(v, dict) else (
            v, f"[[{_key(name)}]]")
        for t in tables:
            lines.append(header)
            lines += [f"{_key(k)} = {toml_value(x)}" for k, x in t.items()]
            lines.append("")
    return "\n".join(lines)
