"""The manual: README.md is a short front page, every page the nav of mkdocs.yml names exists,
every relative link of README.md and docs/ reaches a file, every figure block names a command that
exists and carries the date and the machine it was made on, and `mkdocs build --strict` (which
fails on any warning: a link to a missing page or anchor, a page left out of the nav) passes."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from granucond_fmu import cli
from granucond_fmu.bench import report

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README_MAX_LINES = 200  # the front page: what it is, the two commands, the fmpy snippet, links
INSTALL = 'python -m pip install -e ".[docs]"'


def nav_pages(text: str) -> list[str]:
    """The Markdown files that the nav of a mkdocs.yml text names (`- Title: page.md` lines)."""
    nav = text.split("\nnav:", 1)[1]
    nav = re.split(r"\n\S", nav, maxsplit=1)[0]  # the nav block ends at the next top-level key
    return re.findall(r"^\s*-\s*(?:[^:\n]+:\s*)?(\S+\.md)\s*$", nav, flags=re.M)


def relative_links(text: str) -> list[str]:
    """The link and image targets of a Markdown text that point into the repository: no URL, no
    bare in-page anchor, nothing inside fenced code blocks or inline code."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    text = re.sub(r"`[^`\n]*`", "", text)
    targets = re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", text)
    return [t for t in targets if not re.match(r"^[a-z][a-z0-9+.-]*:", t) and not t.startswith("#")]


def markdown_files() -> list[Path]:
    """README.md and every Markdown page of docs/ (symlinked folders of figures hold none)."""
    return [ROOT / "README.md"] + sorted(DOCS.rglob("*.md"))


def test_the_readme_is_a_front_page():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= README_MAX_LINES, f"README.md has {len(lines)} lines"


def test_every_page_of_the_nav_exists_and_every_page_is_in_it():
    pages = nav_pages((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    assert "index.md" in pages and "changelog.md" in pages and "scene-keys.md" in pages
    missing = [p for p in pages if not (DOCS / p).is_file()]
    assert not missing, f"mkdocs.yml names pages that do not exist: {missing}"
    unlisted = sorted(str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")
                      if str(p.relative_to(DOCS)) not in pages)
    assert not unlisted, f"pages of docs/ missing from the nav of mkdocs.yml: {unlisted}"


def test_every_relative_link_resolves():
    broken = []
    for md in markdown_files():
        for target in relative_links(md.read_text(encoding="utf-8")):
            path = target.split("#", 1)[0]
            if path and not (md.parent / path).exists():
                broken.append(f"{md.relative_to(ROOT)}: {target}")
    assert not broken, broken


def test_the_link_finder_sees_a_planted_broken_link(tmp_path):
    text = ("[page](no_such_page.md#a) ![fig](img/none.png) [web](https://example.org) [here](#x)"
            "\n```\n[code](skipped.md)\n```\n`[inline](skipped.md)`")
    assert relative_links(text) == ["no_such_page.md#a", "img/none.png"]
    assert nav_pages("site_name: x\nnav:\n  - Home: index.md\n  - a.md\ntheme:\n  name: m\n") == [
        "index.md", "a.md"]


def bench_subcommands() -> set[str]:
    """The WHAT of `granucond bench WHAT`, as the parser has them."""
    import argparse

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    bench = sub.choices["bench"]
    what = next(a for a in bench._actions if isinstance(a, argparse._SubParsersAction))
    return set(what.choices)


def command_exists(command: str) -> bool:
    """`granucond bench X ...` with X a bench subcommand, `python benchmarks/NAME.py ...` with
    that file in the repository, or `python -m validation.NAME ...` with validation/NAME.py."""
    words = command.split()
    if words[:2] == ["granucond", "bench"] and len(words) > 2:
        return words[2] in bench_subcommands()
    if words[:1] == ["python"] and len(words) > 1 and words[1].startswith("benchmarks/"):
        return (ROOT / words[1]).is_file()
    if words[:2] == ["python", "-m"] and len(words) > 2 and words[2].startswith("validation."):
        name = words[2].split(".", 1)[1]
        return name.isidentifier() and (ROOT / "validation" / f"{name}.py").is_file()
    return False


def test_every_figure_block_names_its_command_and_carries_date_and_machine():
    found, bad = 0, []
    for md in markdown_files():
        text = md.read_text(encoding="utf-8")
        where = md.relative_to(ROOT)
        opened = len(re.findall(r"<!-- figures: ", text))
        if opened != len(report.blocks(text)):
            bad.append(f"{where}: a figure marker not of the form "
                       f"{report.begin_marker('NAME', 'COMMAND')!r}")
        for name, command, body in report.blocks(text):
            found += 1
            if report.end_marker(name) not in text:
                bad.append(f"{where}: block {name} has no {report.end_marker(name)!r}")
            if name not in report.BLOCKS or not command.startswith(report.BLOCKS[name]):
                bad.append(f"{where}: block {name}: {command!r} is not the command that writes it")
            if not command_exists(command):
                bad.append(f"{where}: block {name}: {command!r} names no bench subcommand, "
                           "benchmarks/ file or validation/ module")
            first = body.split("\n", 1)[0]
            if not report.DATE_RE.match(first) or f"command: `{command}`." not in first:
                bad.append(f"{where}: block {name}: its first line is not the date, machine and "
                           f"command line of a generated block: {first[:80]!r}")
    assert found, "no figure block found in README.md and docs/"
    assert not bad, "\n".join(bad)


def test_the_block_checker_knows_the_commands():
    assert {"electrics", "dem"} <= bench_subcommands()
    assert command_exists("granucond bench dem --bodies 300")
    assert command_exists("python benchmarks/fmu_step.py --markdown docs/benchmarks.md")
    assert not command_exists("granucond bench nothing")
    assert not command_exists("python benchmarks/no_such_script.py")
    assert command_exists("python -m validation.crosscheck --markdown docs/validation.md")
    assert not command_exists("python -m validation.no_such_module")
    assert not command_exists("granucond run")


def test_mkdocs_builds_warning_free(tmp_path):
    pytest.importorskip("mkdocs", reason=f"mkdocs not installed: {INSTALL}")
    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(site)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (site / "index.html").is_file() and (site / "scene-keys" / "index.html").is_file()
    shutil.rmtree(site)
