"""A property-based fuzz of the readers (hypothesis): valid inputs with ONE field, key or byte
range perturbed, run through `granucond solve` / `run` in-process, each answer held to the hostile
input contract:

- exit 0 with finite numbers in what the command printed and wrote (an open bed's
  electric_resistance may be +inf: R = 1/G with G = 0 is what the outputs document), or
- exit 2 with exactly one line on stderr starting `granucond: error:`, no traceback, no warning;
  the files an earlier run left in the output folder are kept byte for byte;
- within a time bound: 20 times the honest input's own run, measured in this session (so on this
  machine at its present load). The perturbed input runs the same scene or less of it (a refusal
  stops before the DEM or the solve), so a legitimate answer takes about the honest time; 20x
  leaves a factor for the machine's load changing while the fuzz runs, and anything beyond it is a
  hang in the making (as the restart with a NaN time that ran past 120 s against 8 s).

The valid inputs (each a file the perturbation edits):

    static_scene   the small static copper bed (fmu_src/testing.py static_scene_toml), `solve`
    particle_csv   that bed's particle CSV (500 spheres), `solve`
    moving_scene   64 copper spheres poured into a box die for 2 ms (tests/support.py scene_text),
                   `run`
    dump, dump_gz  the LAMMPS dump tests/data/lammps/bed.dump (36 atoms between two plates),
                   plain and gzipped, `solve`
    restart        the restart file of the moving scene's 2 ms run, continued to 4 ms with
                   `run --restart` into that run's folder

and the perturbations: a value replaced by NaN, inf, -inf, 0, its negative, 1e300, 1e-300, a
string, a list or a table (a TOML value or array element, a CSV cell, a dump token, a restart
header field or array entry), the file truncated at a byte, or a run of bytes flipped (in text a
byte's high bit set, which is never a digit: a value changed into another valid value is the
value perturbations' job; in the zip and gzip files any XOR mask).

The slow fuzz (`-m slow`) runs FUZZ_EXAMPLES cases (default 300; the environment's
GRANUCOND_FUZZ_EXAMPLES), derandomized: the same cases each run, so CI reproduces them;
GRANUCOND_FUZZ_RANDOM=1 draws new ones. The examples in tests/behaviour/fuzz_db (hypothesis's
database, in the repository) are replayed first. It is read-only (hypothesis deletes a replayed
example that passes: a fixed case would leave it); a case found while exploring is saved in
hypothesis's local database (.hypothesis/) and replayed from there, and once understood goes into
FOUND below, which runs in the default suite, and into fuzz_db with
`python -m tests.behaviour.test_fuzz`. Another slow case runs a sample of 8 in a fresh process
each (a crash there is an exit code, not the end of pytest). The count of cases run and their
outcomes is printed at the end (`-s` shows it). One fast smoke case runs 4 examples in the
default suite.
"""

from __future__ import annotations

import contextlib
import csv
import gzip
import io
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from hypothesis import HealthCheck, given, note, settings  # noqa: E402
from hypothesis.control import currently_in_test_context  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.database import (DirectoryBasedExampleDatabase,  # noqa: E402
                                 MultiplexedDatabase, ReadOnlyDatabase, choices_to_bytes)
from hypothesis.internal.reflection import function_digest  # noqa: E402

from granucond_fmu.cli import main  # noqa: E402
from granucond_fmu.io import state_file  # noqa: E402
from tests import support  # noqa: E402

HERE = Path(__file__).resolve().parent
DATA = HERE.parent / "data" / "lammps"
FUZZ_EXAMPLES = int(os.environ.get("GRANUCOND_FUZZ_EXAMPLES", "300"))
RANDOM = os.environ.get("GRANUCOND_FUZZ_RANDOM") == "1"
# hypothesis deletes a replayed example that passes, so the repository's database is read-only
# (a fixed case stays in it); exploring, a case found is saved in hypothesis's local database as
# well (.hypothesis/, replayed on the next run), to be added to FOUND
REPO_DB = DirectoryBasedExampleDatabase(str(HERE / "fuzz_db"))
DB = ReadOnlyDatabase(REPO_DB)
if RANDOM:
    DB = MultiplexedDatabase(DB, DirectoryBasedExampleDatabase(".hypothesis/examples"))
BOUND_FACTOR = 20  # the time bound over the honest run's time (module docstring)
# [s] the honest time the bound is taken over at least: below it a run's time is the scheduler's
# noise on a machine shared by several jobs (a process waits for a core for several time slices
# of tens of ms each), not the input's cost
MIN_HONEST = 0.25
HANG = 300.0  # [s] a case still running then is stopped by an alarm (a hang, not a slow run)

INPUTS = ("static_scene", "particle_csv", "moving_scene", "dump", "dump_gz", "restart")
VALUES = ("nan", "inf", "-inf", "zero", "negative", "huge", "tiny", "string", "list", "table")
BYTES = ("truncate", "flip")
MUTATIONS = VALUES + BYTES


def say(text: str) -> None:
    """A hypothesis note (printed with a failing example), outside a @given test nothing."""
    if currently_in_test_context():
        note(text)


# --- the valid inputs -------------------------------------------------------------------------
def plates_dump_scene(folder: Path, dump_name: str) -> str:
    """The scene of the dump's slab (tests/scene/test_particles_lammps.py: the gallery's periodic
    BCC slab between two ASCII STL plates at 0 V and 1 V) reading folder/dump_name."""
    from granucond_fmu.gallery import periodic_bcc_slab, plates_scene_toml
    from granucond_fmu.geometry.stl import write_stl

    scene, _ = periodic_bcc_slab(3, 2, 3)
    for m in scene.meshes:
        write_stl(folder / f"{m.id}.stl", m.triangles, binary=False)
    text = plates_scene_toml(particles=dump_name, lid_voltage=1.0, electrical_only=True)
    return text.replace('file = "floor.stl"', f'file = "{folder / "floor.stl"}"').replace(
        'file = "lid.stl"', f'file = "{folder / "lid.stl"}"')


class Honest:
    """One valid input: the files of its folder, the command, the target file the perturbation
    edits, its output folder after an honest run, and that run's time [s]."""

    def __init__(self, kind, folder: Path, argv, target: str):
        self.kind, self.folder, self.argv, self.target = kind, folder, argv, target
        self.out = folder / "out"
        self.pristine = None  # a fixed output folder's files, restored before each run
        self.seconds = math.inf

    def output_folder(self, case_dir: Path) -> Path:
        """The output folder of a run on the files in case_dir, holding the honest run's files:
        a copy in case_dir, or (a continuation) the fixed folder restored from its copy."""
        if self.pristine is None:
            if case_dir != self.folder:
                shutil.copytree(self.out, case_dir / "out")
            return case_dir / "out"
        shutil.rmtree(self.out)
        shutil.copytree(self.pristine, self.out)
        return self.out

    def argv_for(self, case_dir: Path, out: Path) -> list:
        """The command run on the case's copy of the files in case_dir, writing into out."""
        return [a.replace("{dir}", str(case_dir)).replace("{out}", str(out)) for a in self.argv]


def make_inputs(root: Path, kinds=INPUTS, runner=None) -> dict:
    """{kind: Honest} for the inputs `kinds`, each in its own folder of root, each run honestly
    twice by runner (quiet_main when None; the first run warms numba's cache and the readers, the
    second is timed)."""
    runner = runner or quiet_main
    seed = root / "static"
    seed.mkdir()
    static = support.testing.static_scene_toml(seed / "scene.toml").read_text()
    csv_src = support.testing.SEED / "particles.csv"
    inputs = {}

    def add(kind, files: dict, argv, target):
        d = root / kind
        d.mkdir()
        for name, data in files.items():
            (d / name).write_bytes(data if isinstance(data, bytes) else data.encode())
        inputs[kind] = Honest(kind, d, argv, target)

    local = static.replace(f'file = "{csv_src}"', 'file = "particles.csv"')
    solve = ["solve", "{dir}/scene.toml", "--out", "{out}"]
    run = ["run", "{dir}/scene.toml", "--out", "{out}", "--quiet", "--no-plot"]
    add("static_scene", {"scene.toml": local, "particles.csv": csv_src.read_bytes()}, solve,
        "scene.toml")
    add("particle_csv", {"scene.toml": local, "particles.csv": csv_src.read_bytes()}, solve,
        "particles.csv")
    add("moving_scene", {"scene.toml": support.scene_text(duration=0.002)}, run, "scene.toml")
    dump = (DATA / "bed.dump").read_bytes()
    for kind, name, data in (("dump", "bed.dump", dump),
                             ("dump_gz", "bed.dump.gz", gzip.compress(dump, mtime=0))):
        add(kind, {name: data}, solve, name)
        (inputs[kind].folder / "scene.toml").write_text(plates_dump_scene(inputs[kind].folder,
                                                                          name))
    # the restart: the moving scene's 2 ms run, continued to 4 ms from its restart file
    add("restart", {"scene.toml": support.scene_text(duration=0.004)},
        run + ["--restart", "{dir}/restart.granucond"], "restart.granucond")
    # the first run's folder, where a continuation continues its files (the restart file records
    # it): each case restores it from a copy and continues into it
    first = inputs["restart"].folder / "first"
    if "restart" in kinds:
        assert quiet_main(["run", str(inputs["moving_scene"].folder / "scene.toml"), "--out",
                           str(first), "--quiet", "--no-plot"])[0] == 0
        shutil.copy(first / "restart.granucond", inputs["restart"].folder / "restart.granucond")
        shutil.copytree(first, inputs["restart"].folder / "pristine")
        inputs["restart"].out, inputs["restart"].pristine = first, first.parent / "pristine"
    inputs = {k: inputs[k] for k in kinds}
    for h in inputs.values():
        for k in range(2):
            out = h.output_folder(h.folder)
            t0 = time.perf_counter()
            rc, _, err = runner(h.argv_for(h.folder, out))
            h.seconds = time.perf_counter() - t0
            assert rc == 0, (h.kind, err)
    return inputs


def quiet_main(argv) -> tuple:
    """main(argv) with stdout and stderr captured and every warning recorded: (exit code, stdout,
    stderr, [warning messages])."""
    o, e = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stdout(o), \
            contextlib.redirect_stderr(e):
        warnings.simplefilter("always")
        rc = main(list(argv))
    return rc, o.getvalue(), e.getvalue() + "".join(
        f"{w.category.__name__}: {w.message}\n" for w in caught)


# --- the perturbations ------------------------------------------------------------------------
NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:inf|nan)")
TOML_KEY = re.compile(rb"^[ \t]*[A-Za-z_][\w.-]*[ \t]*=[ \t]*(.*?)[ \t]*$", re.M)


def text_fields(kind: str, data: bytes) -> list:
    """The (start, end) byte spans of the fields a value perturbation may replace: a TOML key's
    value and each number inside an array value; a CSV cell (the header's names included); a
    dump's tokens (header words left out)."""
    spans = []
    if kind.endswith("scene"):
        for m in TOML_KEY.finditer(data):
            a, b = m.span(1)
            spans.append((a, b))
            if data[a:a + 1] == b"[":
                spans += [(a + n.start(), a + n.end()) for n in NUMBER.finditer(data[a:b])]
    elif kind == "particle_csv":
        spans = [m.span() for m in re.finditer(rb"[^,\r\n]+", data)]
    else:  # a dump: every token that is not one of the ITEM lines' words
        for line in re.finditer(rb"[^\n]+", data):
            if not line.group().startswith(b"ITEM:"):
                spans += [(line.start() + t.start(), line.start() + t.end())
                          for t in re.finditer(rb"\S+", line.group())]
    return spans


def replacement(kind: str, mutation: str, old: bytes) -> bytes:
    """The text of a value perturbation of the field `old` in a file of `kind`."""
    toml = kind.endswith("scene")
    floaty = bool(re.fullmatch(rb"[-+]?\d*\.\d*(?:[eE][-+]?\d+)?|[-+]?\d+[eE][-+]?\d+", old))
    if mutation == "negative":
        if NUMBER.fullmatch(old):
            return old[1:] if old[:1] == b"-" else b"-" + old
        return b"-1"
    fixed = {"nan": b"nan", "inf": b"inf", "-inf": b"-inf", "huge": b"1e300", "tiny": b"1e-300",
             "zero": b"0.0" if floaty or not toml else b"0",
             "string": b'"x"' if toml else b"x",
             "list": b"[1.0, 2.0]" if toml else b"[1,2]",
             "table": b"{ a = 1 }" if toml else b"{a=1}"}
    return fixed[mutation]


def perturb_text(kind: str, data: bytes, mutation: str, where: int, param: int) -> bytes:
    """data with one perturbation: a field (chosen by `where`, modulo their number) replaced, or
    the bytes truncated at `where` (modulo the length) or a run of 1 + param % 4 bytes from
    `where` with their high bit set."""
    if mutation == "truncate":
        return data[:where % len(data)]
    if mutation == "flip":
        k, n = where % len(data), 1 + param % 4
        return data[:k] + bytes(b | 0x80 for b in data[k:k + n]) + data[k + n:]
    spans = text_fields(kind, data)
    a, b = spans[where % len(spans)]
    return data[:a] + replacement(kind, mutation, data[a:b]) + data[b:]


def perturb_bytes(data: bytes, mutation: str, where: int, param: int) -> bytes:
    """A binary file (zip, gzip) truncated at `where`, or a run of 1 + param % 4 bytes XORed with
    a mask in 1..255."""
    if mutation == "truncate":
        return data[:where % len(data)]
    k, n, mask = where % len(data), 1 + param % 4, 1 + param % 255
    return data[:k] + bytes(b ^ mask for b in data[k:k + n]) + data[k + n:]


def header_leaves(v, path=()) -> list:
    """The paths of the plain values (numbers, strings, booleans, nulls) of a JSON header."""
    if isinstance(v, dict):
        return [p for k in sorted(v) for p in header_leaves(v[k], path + (k,))]
    if isinstance(v, list):
        return [p for i, x in enumerate(v) for p in header_leaves(x, path + (i,))]
    return [path]


def perturbed_leaf(mutation: str, old):
    """A header field's perturbed value (JSON: NaN and the infinities as Python's json writes
    them)."""
    number = isinstance(old, (int, float)) and not isinstance(old, bool)
    return {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "huge": 1e300, "tiny": 1e-300,
            "zero": 0 if isinstance(old, int) else 0.0,
            "negative": -old if number else -1, "string": "x", "list": [1.0, 2.0],
            "table": {"a": 1}}[mutation]


def perturbed_array(mutation: str, a: np.ndarray, where: int) -> np.ndarray:
    """The array entry a with one element (chosen by `where`) perturbed; NaN and the infinities
    make an integer array a float one; wrong types: a string array, an extra axis (a list of
    arrays), an object array (a table: numpy pickles it)."""
    if mutation == "string":
        return np.full(a.shape, "x")
    if mutation == "list":
        return a[None]
    if mutation == "table":
        return np.array([{"a": 1}], dtype=object)
    if a.size == 0:
        return a
    flat = a.ravel().copy()
    k = where % flat.size
    if mutation in ("zero", "negative") and flat.dtype.kind in "iub":
        flat[k] = 0 if mutation == "zero" or flat.dtype.kind == "b" else -flat[k]
        return flat.reshape(a.shape)
    if mutation == "huge" and flat.dtype.kind in "iu":
        flat[k] = np.iinfo(flat.dtype).max
        return flat.reshape(a.shape)
    flat = flat.astype(float)
    flat[k] = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "huge": 1e300, "tiny": 1e-300,
               "zero": 0.0, "negative": -flat[k]}[mutation]
    return flat.reshape(a.shape)


def perturb_state(data: bytes, mutation: str, where: int, param: int) -> bytes:
    """A restart file with one perturbation: a header field or one element of an array entry
    (param even: the header; odd: an entry; `where` picks which) rewritten as np.savez writes
    the file, or the zip's bytes truncated or flipped."""
    if mutation in BYTES:
        return perturb_bytes(data, mutation, where, param)
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(arrays[state_file.HEADER].tobytes().decode())
    if param % 2 == 0:
        leaves = header_leaves(header)
        path = leaves[where % len(leaves)]
        node = header
        for p in path[:-1]:
            node = node[p]
        node[path[-1]] = perturbed_leaf(mutation, node[path[-1]])
        arrays[state_file.HEADER] = np.frombuffer(json.dumps(header).encode(), np.uint8)
        say(f"header field {'.'.join(map(str, path))}")
    else:
        names = sorted(k for k in arrays if k != state_file.HEADER)
        name = names[where % len(names)]
        arrays[name] = perturbed_array(mutation, arrays[name], param // 2)
        say(f"array entry {name}")
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def perturbed(kind: str, data: bytes, mutation: str, where: int, param: int) -> bytes:
    """The valid file `data` of input `kind` with one perturbation."""
    if kind == "restart":
        return perturb_state(data, mutation, where, param)
    if kind == "dump_gz":
        if mutation in BYTES:
            return perturb_bytes(data, mutation, where, param)
        return gzip.compress(perturb_text("dump", gzip.decompress(data), mutation, where, param),
                             mtime=0)
    return perturb_text(kind, data, mutation, where, param)


CASES = st.tuples(st.sampled_from(INPUTS), st.sampled_from(MUTATIONS),
                  st.integers(0, 2 ** 20), st.integers(0, 2 ** 10))


# --- the contract -----------------------------------------------------------------------------
NOT_FINITE = re.compile(r"(?<![\w.])[-+]?(?:nan|inf|infinity)(?![\w.])", re.I)


def non_finite_in_text(text: str, equal: bool) -> list:
    """The lines of printed text holding NaN or an infinity that documented() does not allow
    (equal: the electrodes are at one voltage)."""
    bad = []
    for ln in text.splitlines():
        for m in NOT_FINITE.finditer(ln):
            if not documented(ln if "resistance" in ln else "", float(m.group()), equal):
                bad.append(ln)
    return bad


def documented(name: str, x: float, equal: bool = False) -> bool:
    """A non-finite number the outputs document: an electric resistance of +inf when no current
    flows across a voltage (an open bed) and NaN when the electrodes are at one voltage (`equal`:
    0/0, electrics/probes.resistance); NaN as a floating particle's potential (docs/model.md: a
    cluster without a path to a voltage electrode has none)."""
    if "resistance" in name:
        return x == math.inf or (math.isnan(x) and equal)
    return name.endswith("_potential") and math.isnan(x)


def equal_voltages(values) -> bool:
    """The electrode voltages `values` (texts or numbers) are one value."""
    values = [float(v) for v in values]
    return len(values) > 0 and all(v == values[0] for v in values)


def non_finite_in_file(path: Path) -> list:
    """The cells of a written CSV or JSON file that are NaN or infinite and not documented so
    ((file, column, value))."""
    bad = []
    if path.suffix == ".json":
        d = json.loads(path.read_text())
        equal = isinstance(d, dict) and equal_voltages(
            m["voltage"] for m in (d.get("meshes") or {}).values())

        def walk(v, key=""):
            if isinstance(v, dict):
                for k, x in v.items():
                    walk(x, k)
            elif isinstance(v, list):
                for x in v:
                    walk(x, key)
            elif isinstance(v, float) and not math.isfinite(v) and not documented(key, v, equal):
                bad.append((path.name, key, v))

        walk(d)
        return bad
    with path.open(newline="") as f:
        rows = csv.reader(f)
        names = next(rows, [])
        volts = [k for k, n in enumerate(names) if n.endswith(".voltage")]
        for row in rows:
            equal = len(row) == len(names) and equal_voltages(row[k] for k in volts)
            for name, cell in zip(names, row):
                try:
                    x = float(cell)
                except ValueError:
                    continue
                if not math.isfinite(x) and not documented(name, x, equal):
                    bad.append((path.name, name, cell))
    return bad


def floating_rows_match(out: Path) -> bool:
    """A solve's particles.csv has as many rows of NaN potential as summary.json counts
    floating particles (the NaN of documented() are those particles and no others)."""
    if not (out / "summary.json").exists():
        return True
    floating = json.loads((out / "summary.json").read_text())["floating_particles"]
    with (out / "particles.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    cols = [c for c in (rows[0] if rows else {}) if c.endswith("_potential")]
    return all(sum(math.isnan(float(r[c])) for r in rows) == floating for c in cols)


def listing(folder: Path) -> dict:
    """{relative path: bytes} of every file under folder."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@contextlib.contextmanager
def alarm(seconds: float):
    """Stop the block with TimeoutError after `seconds` (a hang fails the case, not the run)."""
    def stop(signum, frame):
        raise TimeoutError(f"the case ran past {seconds:.0f} s")

    old = signal.signal(signal.SIGALRM, stop)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def recorded_folder(blob: bytes):
    """The output folder a restart file records (extra.run.out), None when it cannot be read."""
    try:
        with np.load(io.BytesIO(blob), allow_pickle=False) as z:
            header = json.loads(z[state_file.HEADER].tobytes().decode())
        return header["extra"]["run"]["out"]
    except Exception:  # noqa: BLE001  (a corrupt file: the run refused it, or nothing to compare)
        return None


def attempt(honest: Honest, data: bytes, runner) -> tuple:
    """Run the honest input's command on a copy of its files with the target replaced by data,
    in a fresh folder whose output folder holds the honest run's files; asserts the contract
    but the time bound and returns (exit code, seconds)."""
    with tempfile.TemporaryDirectory(prefix="fuzz-") as tmp:
        d = Path(tmp)
        for p in honest.folder.iterdir():
            if p.is_file():
                shutil.copy(p, d / p.name)
        (d / honest.target).write_bytes(data)
        out = honest.output_folder(d)
        before = listing(out)
        t0 = time.perf_counter()
        with alarm(HANG):
            rc, printed, err = runner(honest.argv_for(d, out))
        seconds = time.perf_counter() - t0
        say(f"exit {rc} in {seconds:.2f} s; stderr: {err!r}")
        assert "Traceback" not in err and "Warning" not in err, err
        assert rc in (0, 2), (rc, err)
        if rc == 2:
            lines = err.splitlines()
            assert len(lines) == 1 and lines[0].startswith("granucond: error: "), err
            assert listing(out) == before, "the earlier output folder changed"
        else:
            summary = out / "summary.json"
            equal = summary.exists() and equal_voltages(
                m["voltage"] for m in json.loads(summary.read_text())["meshes"].values())
            assert not non_finite_in_text(printed, equal), non_finite_in_text(printed, equal)
            for p in sorted(out.iterdir()):
                if p.suffix in (".csv", ".json"):
                    assert not non_finite_in_file(p), non_finite_in_file(p)
            assert floating_rows_match(out), "NaN potentials that are not floating particles"
            if "--restart" in honest.argv and recorded_folder(data) == str(out.resolve()):
                # continued in its own folder: the rows before the restart's time stay as written
                # (another folder, as a perturbed extra.run.out names, gets its files anew)
                assert (out / "probes.csv").read_bytes().startswith(before["probes.csv"])
    return rc, seconds


def run_case(honest: Honest, mutation: str, where: int, param: int, stats: Counter,
             runner=None) -> str:
    """Perturb the honest input once, run its command (runner(argv) -> (exit code, stdout,
    stderr): quiet_main when None) and assert the contract; returns "exit 0" or "exit 2".

    The time bound is BOUND_FACTOR times the honest run's time, that time taken as at least
    MIN_HONEST. A case over the bound runs again and the bound applies to the second run: what a
    process pays once (a module imported, a numba kernel the honest input never called loaded
    from the cache, 2.2 s for the periodic wrap of a dump atom) is not the input's cost, and a
    hang repeats."""
    data = perturbed(honest.kind, (honest.folder / honest.target).read_bytes(), mutation, where,
                     param)
    bound = BOUND_FACTOR * max(honest.seconds, MIN_HONEST)
    rc, seconds = attempt(honest, data, runner or quiet_main)
    if seconds > bound:
        rc, seconds = attempt(honest, data, runner or quiet_main)
    assert seconds <= bound, f"{seconds:.1f} s > {bound:.1f} s ({BOUND_FACTOR}x honest)"
    stats[(honest.kind, f"exit {rc}")] += 1
    return f"exit {rc}"


def in_a_process(argv) -> tuple:
    """`python -m granucond_fmu.cli argv` in a fresh process of this tree: (exit code, stdout,
    stderr); a crash is a negative exit code here, not the end of pytest."""
    env = {k: v for k, v in os.environ.items() if k != "GRANUCOND_DEBUG"}
    env["PYTHONPATH"] = str(support.ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.run([sys.executable, "-m", "granucond_fmu.cli", *argv], capture_output=True,
                       text=True, env=env, timeout=HANG)
    return p.returncode, p.stdout, p.stderr


@pytest.fixture(scope="module")
def honest(tmp_path_factory):
    return make_inputs(tmp_path_factory.mktemp("fuzz"))


@pytest.fixture(scope="module")
def honest_fast(tmp_path_factory):
    """The two quickest inputs (the static bed's scene, the dump), for the smoke case."""
    return make_inputs(tmp_path_factory.mktemp("fuzz"), ("static_scene", "dump"))


@pytest.fixture(scope="module")
def honest_process(tmp_path_factory):
    """Three inputs timed as a user runs them, each command in a fresh process."""
    return make_inputs(tmp_path_factory.mktemp("fuzz"), ("particle_csv", "dump_gz", "restart"),
                       runner=in_a_process)


@pytest.fixture(scope="module")
def stats():
    """The count of cases run by input and outcome, printed at the end of the module."""
    c = Counter()
    t0 = time.perf_counter()
    yield c
    total = sum(c.values())
    print(f"\nfuzz: {total} cases in {time.perf_counter() - t0:.0f} s: "
          + ", ".join(f"{k} {o}: {n}" for (k, o), n in sorted(c.items())))


def fuzz_settings(examples: int) -> settings:
    """Derandomized (the same cases each run, CI included) unless GRANUCOND_FUZZ_RANDOM=1; the
    repository's database replayed and added to either way; no deadline (the contract's own
    bound applies); the fixtures are module-scoped, built once."""
    parent = settings.get_profile("ci") if not RANDOM else None
    return settings(parent, database=DB, max_examples=examples, deadline=None,
                    print_blob=True, suppress_health_check=[HealthCheck.too_slow])


@pytest.mark.slow
@fuzz_settings(FUZZ_EXAMPLES)
@given(case=CASES)
def test_fuzz_contract(honest, stats, case):
    run_case(honest[case[0]], *case[1:], stats)


@pytest.mark.slow
@fuzz_settings(8)
@given(case=st.tuples(st.sampled_from(("particle_csv", "dump_gz", "restart")),
                      st.sampled_from(MUTATIONS), st.integers(0, 2 ** 20),
                      st.integers(0, 2 ** 10)))
def test_fuzz_contract_in_a_process(honest_process, stats, case):
    run_case(honest_process[case[0]], *case[1:], stats, runner=in_a_process)


@fuzz_settings(4)
@given(case=st.tuples(st.sampled_from(("static_scene", "dump")), st.sampled_from(MUTATIONS),
                      st.integers(0, 2 ** 20), st.integers(0, 2 ** 10)))
def test_fuzz_smoke(honest_fast, stats, case):
    run_case(honest_fast[case[0]], *case[1:], stats)


# --- the cases the fuzz found, kept as regression tests -----------------------------------------
# (case, words the error line must hold; None: exit 0). Each failed the fuzz when found (all
# but the last broke the contract; the last, the fuzz's own check);
# `python -m tests.behaviour.test_fuzz` stores them in fuzz_db as well, where the slow fuzz
# replays them before it draws new ones.
FOUND = [
    # a dump atom's y of 1e300 in the 2.3 mm periodic box: wrapped by whole periods to
    # 1.487e284, then refused naming that value, after the dump's note on stderr (two lines)
    (("dump", "huge", 35, 0), ["bed.dump:14: ", "atom 5: position", "1e+300", "|x| <= 1e+06 m"]),
    (("dump_gz", "huge", 35, 0), ["bed.dump.gz:14: ", "atom 5: position", "1e+300"]),
    # a restart file's output folder (extra.run.out) NaN: a TypeError traceback from pathlib
    (("restart", "nan", 146, 0), ["restart.granucond: extra.run.out = nan: not the path of an "
                                  "output folder"]),
    # a sphere's position 1e300 m in a restart file: accepted (exit 0, numpy's "invalid value
    # encountered in cast" twice on stderr); a force of 1e300 N: "the DEM blew up ... use
    # timestep = auto" and the output folder changed
    (("restart", "huge", 232, 1), ["dem/x[", "beyond the limit |x| <= 1e+06 m of a position"]),
    (("restart", "huge", 104, 1), ["dem/f[", "beyond the limit |x| <= 1e+20"]),
    # an electrode value of 1e300 V in a restart file: accepted, numpy's overflow warnings on
    # stderr (P = G dV^2)
    (("restart", "huge", 17928, 0), ["sim.values[0] = 1e+300", "within |x| <= 1e+20"]),
    # the lid at 0 V like the floor: exit 0 with electric resistance NaN (0 V / 0 A), as
    # electrics/probes.resistance documents; the one non-finite output the fuzz allows per row
    (("static_scene", "zero", 128, 0), None),
]


@pytest.mark.parametrize("case, words", FOUND, ids=["-".join(map(str, c[0])) for c in FOUND])
def test_found_cases_keep_the_contract(honest_found, stats, case, words):
    kind, mutation, where, param = case
    h = honest_found[kind]
    seen = []
    rc = run_case(h, mutation, where, param, stats, runner=lambda argv: seen.append(
        quiet_main(argv)) or seen[-1])
    assert rc == ("exit 0" if words is None else "exit 2")
    for w in words or ():
        assert w in seen[-1][2], (w, seen[-1][2])


@pytest.fixture(scope="module")
def honest_found(tmp_path_factory):
    return make_inputs(tmp_path_factory.mktemp("fuzz"), sorted({c[0][0] for c in FOUND}))


def remember_found() -> int:
    """Store FOUND in the repository's database under the slow fuzz's key (the choices
    hypothesis makes for CASES: an index into INPUTS and MUTATIONS, two integers); returns how
    many were new."""
    key = function_digest(test_fuzz_contract.hypothesis.inner_test)
    known = set(REPO_DB.fetch(key))
    new = 0
    for (kind, mutation, where, param), _ in FOUND:
        blob = choices_to_bytes([INPUTS.index(kind), MUTATIONS.index(mutation), where, param])
        if blob not in known:
            REPO_DB.save(key, blob)
            new += 1
    return new


if __name__ == "__main__":
    print(f"{remember_found()} cases stored in {HERE / 'fuzz_db'}")
