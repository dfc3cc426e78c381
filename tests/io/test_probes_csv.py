"""probes.csv as a run-loop observer (io/probes_csv.py), given plain rows: the columns of the first
row, integers as integers and floats as their repr (read back to the last bit), the file cut to the
rows a continued run keeps, and a write that fails named in one line."""

from __future__ import annotations

import csv
import math

import pytest

from granucond_fmu.errors import GranuCondError
from granucond_fmu.io.probes_csv import ProbesCSV, format_value


def rows_of(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.reader(fh))


def write(out, rows, *, start=(0, 0, False)):
    w = ProbesCSV(out)
    w.on_start(0.0, *start)
    for r in rows:
        w.on_row(r["time"], r)
    w.close()
    return w


def test_rows_round_trip_to_the_last_bit(tmp_path):
    """The header is the first row's keys; a float reads back as the same float (repr), an int as
    an int; a key missing from a later row is written nan. The folder is created."""
    out = tmp_path / "a" / "b"
    third = 0.1 + 0.2  # 0.30000000000000004: repr keeps every digit
    w = write(out, [{"time": 0.0, "lid.current": third, "solves": 3},
                    {"time": 0.002, "solves": 4}])
    assert w.files == [out / "probes.csv"]
    rows = rows_of(out / "probes.csv")
    assert rows[0] == ["time", "lid.current", "solves"]
    assert float(rows[1][1]) == third and rows[1][2] == "3"
    assert rows[2][0] == "0.002" and math.isnan(float(rows[2][1])) and rows[2][2] == "4"
    assert format_value(float("inf")) == "inf" and format_value(True) == "1"


def test_a_continued_run_keeps_the_header_and_its_rows_and_appends(tmp_path):
    """Continued with 2 rows kept: the interruption's third row goes, the new rows follow with the
    first file's columns; continued with no file there, it starts one."""
    write(tmp_path, [{"time": t, "x": 1.0} for t in (0.0, 0.002, 0.0027)])
    write(tmp_path, [{"time": t, "x": 2.0} for t in (0.004, 0.006)], start=(2, 0, True))
    rows = rows_of(tmp_path / "probes.csv")
    assert [r[0] for r in rows] == ["time", "0.0", "0.002", "0.004", "0.006"]
    assert [r[1] for r in rows[1:]] == ["1.0", "1.0", "2.0", "2.0"]
    fresh = tmp_path / "fresh"
    write(fresh, [{"time": 0.004, "x": 2.0}], start=(2, 0, True))
    assert rows_of(fresh / "probes.csv") == [["time", "x"], ["0.004", "2.0"]]


def test_a_fresh_run_overwrites_the_file_of_a_run_before(tmp_path):
    write(tmp_path, [{"time": 0.0, "x": 1.0}, {"time": 0.002, "x": 1.0}])
    write(tmp_path, [{"time": 0.0, "y": 5}])
    assert rows_of(tmp_path / "probes.csv") == [["time", "y"], ["0.0", "5"]]


def test_a_row_that_cannot_be_written_is_one_line_naming_the_file_and_the_time(tmp_path):
    (tmp_path / "probes.csv").mkdir()  # open(..., "w") of a folder: IsADirectoryError
    w = ProbesCSV(tmp_path)
    w.on_start(0.0, 0, 0, False)
    with pytest.raises(GranuCondError) as e:
        w.on_row(0.004, {"time": 0.004})
    msg = str(e.value)
    assert msg.startswith(f"{tmp_path / 'probes.csv'}: cannot write the probes row at t = 0.004 s")
    assert "Is a directory" in msg and "\n" not in msg


def test_a_folder_that_cannot_be_created_is_named(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(GranuCondError, match="--out .*file/out: cannot create the output folder"):
        ProbesCSV(tmp_path / "file" / "out").on_start(0.0, 0, 0, False)
