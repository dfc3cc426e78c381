"""The saved state of a Simulation (restart files, the FMU's serialized state): data only.

Format "granucond-state", version 3 (README, "Restart / state file format"): a NumPy .npz archive
(a zip of .npy files, `np.savez`, uncompressed) holding

    __header__      uint8 array: UTF-8 JSON object (NaN and +-Infinity written as Python's json does)
    <name>          numeric arrays (bool, int, uint, float), e.g. "dem/x", "heat/T", "net/G"

The header holds {"format": "granucond-state", "version": 3, "scene": <sha256 of the scene>,
"sim": {plain values of the Simulation}, "extra": {what the caller adds: the run schedule, the
FMU's variables}}. Reading never unpickles (`allow_pickle=False`: an object array is refused) and
never executes anything; every entry is checked (zip CRC, the header's format, version and keys,
the arrays' dtypes and shapes) and a file that fails is refused with one line naming the file and
what is wrong (`StateError`).

`scene_hash` is the sha256 of a canonical JSON of the checked scene as it starts (particles,
meshes, materials, settings; arrays by dtype, shape and the sha256 of their bytes), leaving out
what a continued run may change: [simulation] duration and the output settings (output_interval,
vtk, vtk_interval, restart_interval), and file names and lines. A setting at its declared default
is left out too, so that a key added in a later version (at its default in every older scene)
keeps the hash of the files saved before it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import re
import zipfile

import numpy as np

from granucond_fmu.errors import GranuCondError

FORMAT = "granucond-state"
VERSION = 3  # 3: settings at their defaults left out of the scene hash (2 hashed every field)
HEADER = "__header__"
# [simulation] keys a continued run may change (a longer run, other output intervals)
FREE_SIMULATION_KEYS = ("duration", "output_interval", "vtk", "vtk_interval", "restart_interval")
_NUMERIC = "biuf"  # dtype kinds an entry may have
# bounds on the header, checked on its bytes before json parses it (a header nested deep enough
# makes json's recursive parser raise RecursionError; a huge one costs the memory of its objects).
# A real header is a few kB (particle data lives in the arrays) and nests 6 levels deep.
MAX_HEADER_BYTES = 16 * 2 ** 20
MAX_HEADER_DEPTH = 64
_JSON_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"')  # a JSON string literal, escapes included


class StateError(GranuCondError, ValueError):
    """A saved state that cannot be restored: names the file and what is wrong."""


def refuse(source: str, field: str, value, why: str) -> StateError:
    """The StateError of a field whose value a state cannot hold: "<source>: <field> =
    <value>: <why>" (field: the header path, "sim.dem.steps", or the entry and index,
    "heat/T[3]")."""
    if isinstance(value, (np.generic, np.ndarray)):
        value = value.tolist()
    shown = repr(value)
    if len(shown) > 80:  # a 400-digit integer, a long string: the line stays one readable line
        shown = f"{shown[:40]}... ({len(shown)} characters)"
    return StateError(f"{source}: {field} = {shown}: {why}")


def header_depth(raw: bytes) -> int:
    """The deepest nesting of arrays and objects in the JSON text `raw`, counted without parsing
    it: brackets inside string literals are left out (a string's escapes included), every other
    [ and { opens a level, ] and } close one."""
    bare = np.frombuffer(_JSON_STRING.sub(b'""', raw), np.uint8)
    step = (np.isin(bare, (ord("["), ord("{"))).astype(np.int64)
            - np.isin(bare, (ord("]"), ord("}"))))
    return int(np.cumsum(step).max()) if len(step) else 0


def dumps(header: dict, arrays: dict) -> bytes:
    """The .npz bytes of header (JSON-able plain values; format and version are added) and
    arrays {name: numeric ndarray}."""
    head = {"format": FORMAT, "version": VERSION, **header}
    text = json.dumps(head, sort_keys=True, separators=(",", ":"))
    buf = io.BytesIO()
    for k, a in arrays.items():
        if k == HEADER or np.asarray(a).dtype.kind not in _NUMERIC:
            raise ValueError(f"state array {k!r}: dtype {np.asarray(a).dtype} is not numeric")
    np.savez(buf, **{HEADER: np.frombuffer(text.encode("utf-8"), np.uint8)}, **arrays)
    return buf.getvalue()


def loads(blob: bytes, source: str = "state") -> tuple[dict, dict]:
    """(header, arrays) of bytes written by `dumps`; StateError naming `source` (the file) when
    the bytes are empty, not a GranuCond state, corrupt or truncated, of another version, or
    hold a non-numeric array (a pickle is never loaded)."""
    blob = bytes(blob or b"")
    if not blob:
        raise StateError(f"{source}: empty (0 bytes): not a GranuCond state file")
    if blob[:2] == b"\x80\x04" or blob[:1] == b"\x80":
        raise StateError(f"{source}: a Python pickle, which GranuCond never loads (state files "
                         f"are {FORMAT} .npz archives since version {VERSION}: write it again)")
    if not zipfile.is_zipfile(io.BytesIO(blob)):
        raise StateError(f"{source}: not a {FORMAT} file (no .npz/zip archive: truncated or "
                         "another file)")
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            names = list(z.files)
            if HEADER not in names:
                raise StateError(f"{source}: no {HEADER} entry: not a {FORMAT} file")
            arrays = {k: z[k] for k in names}  # reading an entry checks its CRC
    except StateError:
        raise
    except Exception as e:  # noqa: BLE001  (zip CRC, npy header, truncation: all one answer)
        if isinstance(e, ValueError) and "pickle" in str(e).lower():
            raise StateError(f"{source}: holds an object (pickled) array, which GranuCond never "
                             "loads") from None
        raise StateError(f"{source}: corrupt or truncated ({type(e).__name__}: {e})") from None
    raw = arrays.pop(HEADER)
    try:
        if raw.dtype != np.uint8 or raw.ndim != 1:
            raise ValueError("not a byte array")
        if raw.size > MAX_HEADER_BYTES:
            raise refuse(source, f"{HEADER} size", raw.size, f"more than the "
                         f"{MAX_HEADER_BYTES} bytes a state's header may have")
        depth = header_depth(raw.tobytes())
        if depth > MAX_HEADER_DEPTH:
            raise refuse(source, f"{HEADER} nesting depth", depth, f"deeper than the "
                         f"{MAX_HEADER_DEPTH} levels a state's header may have")
        header = json.loads(raw.tobytes().decode("utf-8"))
        if not isinstance(header, dict):
            raise ValueError("not a JSON object")
    except StateError:
        raise
    except (ValueError, UnicodeDecodeError, RecursionError) as e:
        # (RecursionError: not reached below MAX_HEADER_DEPTH; caught so that none escapes)
        raise StateError(f"{source}: unreadable header ({e})") from None
    if header.get("format") != FORMAT:
        raise StateError(f"{source}: format {header.get('format')!r}, not {FORMAT!r}")
    if header.get("version") != VERSION:
        raise StateError(f"{source}: {FORMAT} version {header.get('version')!r}; this GranuCond "
                         f"reads version {VERSION} only (version 2 files hashed their scene "
                         "differently: run again, or continue with the GranuCond that wrote it)")
    for k, a in arrays.items():
        if a.dtype.kind not in _NUMERIC:
            raise StateError(f"{source}: entry {k!r} has dtype {a.dtype}, not a numeric array")
    return header, arrays


class Reader:
    """Checked access to the arrays and plain values of a loaded state (one source file): every
    failure is a StateError naming the file, the entry and what is wrong. prefix: the part of
    the archive read ("dem/": its entries are named without it)."""

    def __init__(self, arrays: dict, source: str, prefix: str = ""):
        self.arrays = arrays
        self.source = source
        self.prefix = prefix

    def sub(self, prefix: str) -> "Reader":
        """The Reader of the entries under prefix (e.g. "dem/")."""
        return Reader(self.arrays, self.source, self.prefix + prefix)

    def fail(self, what: str):
        raise StateError(f"{self.source}: {what}")

    def has(self, name: str) -> bool:
        return self.prefix + name in self.arrays

    def array(self, name: str, kind: str, shape: tuple | None = None, ndim: int | None = None,
              dtype=None):
        """A copy of the entry `name`, of dtype kind `kind` ("f", "i", "u", "b" or several),
        with the given shape (None entries: any length) or ndim; cast to dtype when given."""
        full = self.prefix + name
        if full not in self.arrays:
            self.fail(f"missing entry {full!r}")
        a = self.arrays[full]
        if a.dtype.kind not in kind:
            self.fail(f"entry {full!r} has dtype {a.dtype}, expected kind {kind!r}")
        if shape is not None:
            if a.ndim != len(shape) or any(s is not None and s != m for s, m in zip(shape, a.shape)):
                want = tuple("n" if s is None else s for s in shape)
                self.fail(f"entry {full!r} has shape {a.shape}, expected {want}")
        elif ndim is not None and a.ndim != ndim:
            self.fail(f"entry {full!r} has {a.ndim} dimensions, expected {ndim}")
        a = a.astype(a.dtype.newbyteorder("=") if dtype is None else dtype, copy=False)
        return np.ascontiguousarray(a).copy()

    def index(self, name: str, hi: int, *, lo: int = 0, dtype=None, length=None):
        """An integer index array (1-d, `length` entries when given) with every entry in
        [lo, hi): indices reach compiled kernels, which do not check bounds."""
        a = self.array(name, "iu", shape=(length,), dtype=dtype)
        if a.size and (int(a.min()) < lo or int(a.max()) >= hi):
            self.fail(f"entry {self.prefix + name!r} holds indices outside [{lo}, {hi})")
        return a

    def value(self, d: dict, key: str, types, where: str = "header"):
        """d[key] checked to be an instance of types (StateError naming the file otherwise)."""
        return value(d, key, types, self.source, where)

    def check(self, field: str, x, ok: bool, why: str):
        """x, or the StateError "<file>: <field> = <x>: <why>" when not ok."""
        if not ok:
            raise refuse(self.source, field, x, why)
        return x

    def number(self, field: str, x, *, lo: float = -math.inf, hi: float = math.inf,
               lo_open: bool = False, why: str | None = None):
        """x checked to be a finite number within [lo, hi] ((lo, hi] with lo_open): field names
        it in the refusal (a header path, "sim.dem.steps")."""
        try:  # (an integer beyond float range, 10**400, overflows math.isfinite)
            ok = (x is not None and not isinstance(x, bool) and isinstance(x, (int, float))
                  and math.isfinite(x) and (x > lo if lo_open else x >= lo) and x <= hi)
        except OverflowError:
            ok = False
        if why is None:
            why = "not a finite number"
            if math.isfinite(hi):
                why += f" in {'(' if lo_open else '['}{lo!r}, {hi!r}]"
            elif math.isfinite(lo):
                why += f" {'>' if lo_open else '>='} {lo!r}"
        return self.check(field, x, ok, why)

    def entries(self, name: str, a, ok, why: str):
        """a (the array read from entry `name`), or the StateError naming its first entry where
        the boolean array ok (a's shape) is False: "<file>: <entry>[i, j] = <value>: <why>"."""
        ok = np.asarray(ok, bool)
        if ok.size and not ok.all():
            at = np.unravel_index(int(np.argmin(ok.ravel())), ok.shape)  # the first False
            raise refuse(self.source, f"{self.prefix + name}[{', '.join(map(str, at))}]",
                         np.asarray(a)[at], why)
        return a

    def finite(self, name: str, a, *, lo: float | None = None, lo_open: bool = False,
               what: str = "a finite number"):
        """a (the array read from entry `name`) checked to hold finite numbers only, each >= lo
        (> lo with lo_open) when lo is given; the refusal names the first entry that is not."""
        ok = np.isfinite(a)
        why = f"not {what}"
        if lo is not None:
            with np.errstate(invalid="ignore"):
                ok &= (a > lo) if lo_open else (a >= lo)
            why = f"not {what} {'>' if lo_open else '>='} {lo!r}"
        return self.entries(name, a, ok, why)


def value(d: dict, key: str, types, source: str, where: str = "header"):
    """d[key] checked to be an instance of types (StateError naming the file otherwise)."""
    if not isinstance(d, dict) or key not in d:
        raise StateError(f"{source}: {where} has no {key!r}")
    v = d[key]
    if types is float and isinstance(v, int) and not isinstance(v, bool):
        v = float(v)
    if not isinstance(v, types) or (types is int and isinstance(v, bool)):
        raise StateError(f"{source}: {where} {key!r} = {v!r} is not of the expected type")
    return v


def plain(v):
    """v as JSON-able plain values (numpy scalars and arrays of the header to Python types;
    a tuple becomes {"tuple": [...]}, bytes {"bytes": hex}, so that `from_plain` restores them)."""
    if isinstance(v, (bool, str)) or v is None:
        return v
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, tuple):
        return {"tuple": [plain(x) for x in v]}
    if isinstance(v, (bytes, bytearray)):
        return {"bytes": bytes(v).hex()}
    if isinstance(v, list):
        return [plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return [plain(x) for x in v.tolist()]
    if isinstance(v, dict):
        return {str(k): plain(x) for k, x in v.items()}
    raise TypeError(f"{type(v).__name__} is not a plain value of a state file")


def from_plain(v):
    """The inverse of `plain` (lists stay lists, tuples and bytes come back)."""
    if isinstance(v, list):
        return [from_plain(x) for x in v]
    if isinstance(v, dict):
        if set(v) == {"tuple"} and isinstance(v["tuple"], list):
            return tuple(from_plain(x) for x in v["tuple"])
        if set(v) == {"bytes"} and isinstance(v["bytes"], str):
            return bytes.fromhex(v["bytes"])
        return {k: from_plain(x) for k, x in v.items()}
    return v


# --- the scene's hash --------------------------------------------------------------------------
_SKIP_FIELDS = {"file", "line", "source_text"}


_PLAIN = (bool, int, float, str, type(None))


def _at_default(f, value) -> bool:
    """The dataclass field `f` holds its declared default (a plain value, the same type)."""
    if f.default is dataclasses.MISSING or not isinstance(value, _PLAIN):
        return False
    return type(value) is type(f.default) and (value == f.default or value is f.default)


def _canonical(v):
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        # a field at its default is left out: a key added in a later version (at its default in
        # every older scene) keeps the hash of the files saved before it
        return {f.name: _canonical(getattr(v, f.name)) for f in dataclasses.fields(v)
                if f.name not in _SKIP_FIELDS and not _at_default(f, getattr(v, f.name))}
    if isinstance(v, np.ndarray):
        if v.dtype.kind == "O":
            return [_canonical(x) for x in v.tolist()]
        a = np.ascontiguousarray(v)
        return {"dtype": a.dtype.str, "shape": list(a.shape),
                "sha256": hashlib.sha256(a.tobytes()).hexdigest()}
    if isinstance(v, dict):
        return {str(k): _canonical(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_canonical(x) for x in v]
    if isinstance(v, (np.integer, np.floating, np.bool_)):
        return v.item()
    if isinstance(v, float):
        return repr(v)  # NaN/inf and -0.0 alike
    return v


def scene_hash(scene) -> str:
    """sha256 (hex) of the canonical JSON of `scene` as it is now (call it before anything moves):
    everything a continued run depends on, without the keys of FREE_SIMULATION_KEYS and file
    names (see the module docstring)."""
    d = _canonical(scene)
    if isinstance(d.get("simulation"), dict):
        for k in FREE_SIMULATION_KEYS:
            d["simulation"].pop(k, None)
    text = json.dumps(d, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
