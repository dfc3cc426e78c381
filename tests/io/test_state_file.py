"""The state file's header bounds (io/state_file.py): its size and nesting depth are checked on its
bytes before json parses it (a deep header raised RecursionError from json's recursive parser, a
traceback), brackets inside strings do not count, and a refusal is one line naming the file, the
field and its value. The value checks of a Reader name the entry and its first bad value."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from granucond_fmu.io import state_file
from granucond_fmu.io.state_file import (MAX_HEADER_BYTES, MAX_HEADER_DEPTH, Reader, StateError,
                                         header_depth)


def npz(header: bytes, **arrays) -> bytes:
    """An .npz holding the raw header bytes (not necessarily valid JSON) and arrays."""
    buf = io.BytesIO()
    np.savez(buf, __header__=np.frombuffer(header, np.uint8), **arrays)
    return buf.getvalue()


def nested(depth: int) -> bytes:
    """A header of the right format and version with a value nested `depth` levels deep (the
    header object itself is one more)."""
    head = json.dumps({"format": state_file.FORMAT, "version": state_file.VERSION})
    return (head[:-1] + ', "deep": ' + "[" * depth + "]" * depth + "}").encode()


def test_a_header_nested_100000_deep_is_one_refusal_not_a_recursion_error():
    with pytest.raises(StateError) as e:
        state_file.loads(npz(nested(100_000)), "deep.granucond")
    assert str(e.value) == (f"deep.granucond: __header__ nesting depth = 100001: deeper than "
                            f"the {MAX_HEADER_DEPTH} levels a state's header may have")


def test_the_depth_bound_is_inclusive():
    # MAX_HEADER_DEPTH levels parse (then the missing scene is another file's question); one
    # more is refused before parsing
    header, _ = state_file.loads(npz(nested(MAX_HEADER_DEPTH - 1)), "ok")
    assert header["version"] == state_file.VERSION
    with pytest.raises(StateError, match="nesting depth = 65"):
        state_file.loads(npz(nested(MAX_HEADER_DEPTH)), "too deep")


def test_brackets_inside_strings_do_not_count():
    assert header_depth(b'{"a": [1, [2]]}') == 3
    assert header_depth(b'{"s": "[[[[{{{{"}') == 1
    # an escaped quote does not end the string; an escaped backslash before a quote does
    assert header_depth(rb'{"s": "\"[[[[", "t": "\\", "u": [[]]}') == 3
    assert header_depth(b"") == 0
    deep_in_a_string = json.dumps({"format": state_file.FORMAT, "version": state_file.VERSION,
                                   "note": "[" * 100_000}).encode()
    header, _ = state_file.loads(npz(deep_in_a_string), "s")
    assert header["note"] == "[" * 100_000


def test_a_header_beyond_the_size_bound_is_refused_before_parsing():
    big = b"[" * (MAX_HEADER_BYTES + 1)  # would also be too deep: the size is checked first
    with pytest.raises(StateError) as e:
        state_file.loads(npz(big), "big.granucond")
    assert str(e.value) == (f"big.granucond: __header__ size = {MAX_HEADER_BYTES + 1}: more than "
                            f"the {MAX_HEADER_BYTES} bytes a state's header may have")


def test_a_real_header_is_far_within_the_bounds():
    blob = state_file.dumps({"scene": "x", "sim": {"a": {"b": [[1.0, 2.0]]}}, "extra": {}},
                            {"x": np.zeros((4, 3))})
    header, arrays = state_file.loads(blob, "real")
    assert header["sim"] == {"a": {"b": [[1.0, 2.0]]}} and arrays["x"].shape == (4, 3)


def test_reader_value_checks_name_the_entry_and_its_first_bad_value():
    rd = Reader({}, "f.granucond", "heat/")
    T = np.array([[300.0, 301.0], [-50.0, np.nan]])
    with pytest.raises(StateError) as e:
        rd.finite("T", T, lo=0.0, lo_open=True, what="a temperature [K]")
    assert str(e.value) == "f.granucond: heat/T[1, 0] = -50.0: not a temperature [K] > 0.0"
    with pytest.raises(StateError, match=r"heat/x\[2\] = inf: not a finite number$"):
        rd.finite("x", np.array([0.0, 1.0, np.inf]))
    assert rd.finite("x", np.array([0.0, 1.0])).tolist() == [0.0, 1.0]
    with pytest.raises(StateError) as e:
        rd.number("sim.time", float("nan"), lo=0.0, why="not a time [s] >= 0")
    assert str(e.value) == "f.granucond: sim.time = nan: not a time [s] >= 0"
    for bad in (-1, True, "1", None, float("inf")):
        with pytest.raises(StateError, match="sim.n = "):
            rd.number("sim.n", bad, lo=0)
    assert rd.number("sim.n", 3, lo=0) == 3


def test_a_huge_value_is_shown_shortened():
    with pytest.raises(StateError) as e:
        Reader({}, "f").number("sim.dem.steps", 10 ** 400, lo=0, why="not a count")
    assert str(e.value) == ("f: sim.dem.steps = 1000000000000000000000000000000000000000... "
                            "(401 characters): not a count")
