"""Every tolerance in a test, or in a validation check, says where it comes from.

A bound that was a value measured once fails on the next numpy or scipy release for rounding
reasons alone (a wall force 4.1e-6 against a bound of 2.0e-6, a symmetry check 6.7e-15 against
6.3e-15). So each numeric tolerance (rel=, abs=, atol=, rtol=, tol=, `< 1e-k`, approx(.., 1e-k))
carries a comment on its line or in the comment block just above its statement: the rounding
analysis, the solver's stopping test or the physical bound it rests on. This test finds the
tolerances the way a reader would (a lexical scan, no import) and lists those without one."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("tests", "validation")

TOLERANCE = re.compile(
    r"(\b(rel|abs|atol|rtol|tol|tolerance|bound)\s*=\s*[0-9.]+(e-?[0-9]+)?)"
    r"|([<>]=?\s*[0-9.]*[0-9]e-?[0-9]+)"
    r"|(approx\([^)]*\b[0-9.]+e-[0-9]+)")
# a line that continues the statement above it: the comment may stand above the statement
CONTINUES = ("(", ",", "[", "\\", "{")


def uncommented(path: Path) -> list[tuple[int, str]]:
    """(line number, line) of each tolerance in the file with no comment on its line or in the
    comment block directly above its statement (blank lines and the statement's earlier lines
    may stand between)."""
    lines = path.read_text().splitlines()
    out = []
    for i, line in enumerate(lines):
        if line.lstrip().startswith("#") or not TOLERANCE.search(line):
            continue
        ok = "#" in line
        j = i - 1
        while not ok and j >= max(0, i - 6):
            s = lines[j].strip()
            if s.startswith("#"):
                ok = True
            elif not (s == "" or s.endswith(CONTINUES) or s.startswith(("assert", "np.testing"))):
                break
            j -= 1
        if not ok:
            out.append((i + 1, line.strip()))
    return out


def test_every_tolerance_says_where_it_comes_from():
    missing = [f"{p.relative_to(ROOT)}:{n}: {text}"
               for d in SCANNED for p in sorted((ROOT / d).rglob("*.py"))
               if p != Path(__file__).resolve()  # (its own examples below)
               for n, text in uncommented(p)]
    assert not missing, ("tolerances without a where-from comment (a rounding analysis, a "
                         "solver tolerance or a physical bound):\n" + "\n".join(missing))


def test_the_scan_finds_an_uncommented_tolerance(tmp_path):
    """The scan itself: a bare bound is found, a commented one (on its line or above its
    statement) is not."""
    p = tmp_path / "t.py"
    p.write_text("def f(a, b):\n"
                 "    assert abs(a - b) < 1e-12\n"
                 "    # rounding: one subtraction, eps |a|\n"
                 "    assert abs(a - b) <= 1e-15\n"
                 "    assert a == pytest.approx(b, rel=1e-9)  # the solver's rtol\n")
    assert [n for n, _ in uncommented(p)] == [2]
