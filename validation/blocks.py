"""The `--markdown FILE` of the validation commands: figure blocks (granucond_fmu.bench.report)
written by `python -m validation.NAME ...`, their bodies cut from the markdown the command prints.

A block's first line says when, on which machine and with which command line it was made
(report.Run); the rest is the command's own tables, with its `### ` headings as bold lines and its
image links left out (the images live beside the command's output, not beside the page).
"""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path

from granucond_fmu.bench import report

HELP = ("write this command's figure blocks into FILE (a Markdown page holding their markers, e.g. "
        "docs/validation.md); repeatable")


def add_markdown_option(parser) -> None:
    """The repeatable `--markdown FILE` option."""
    parser.add_argument("--markdown", metavar="FILE", action="append", default=None, help=HELP)


def command(module: str, argv=None) -> str:
    """The command as run: `python -m validation.MODULE ARGS...`."""
    args = sys.argv[1:] if argv is None else list(argv)
    return shlex.join(["python", "-m", f"validation.{module}", *args])


def start(module: str, argv, paths, names) -> report.Run:
    """The Run of `python -m validation.MODULE argv`, after refusing (BlockError) any block of
    `names` that could not be written into one of `paths`: before a run of minutes, not after."""
    for name in names:
        report.check_writable(paths, name)
    return report.Run(command(module, argv))


def sections(md: str) -> dict:
    """The `### ` sections of a markdown text: {heading: body}; the text before the first one
    under the heading ''. Image lines are left out; the heading leads its body as a bold line."""
    out, head, lines = {}, "", []
    for line in md.splitlines() + ["### "]:
        if line.startswith("### "):
            body = "\n".join(lines).strip("\n")
            out[head] = (f"**{head}**\n\n" if head else "") + body + "\n"
            head, lines = line[4:].strip(), []
        elif not re.match(r"^!\[[^\]]*\]\([^)]*\)\s*$", line):
            lines.append(line)
    out.pop("", None) if not out.get("", "").strip() else None
    return out


def section(md: str, prefix: str) -> str:
    """The body of the one `### ` section of `md` whose heading starts with `prefix`."""
    found = [body for head, body in sections(md).items() if head.startswith(prefix)]
    if len(found) != 1:
        raise ValueError(f"the markdown has {len(found)} sections headed {prefix!r}")
    return found[0]


def without_title(md: str) -> str:
    """`md` without its leading `## ` title line and the blank lines after it."""
    return re.sub(r"\A## [^\n]*\n+", "", md.lstrip("\n"))


def write(paths, run: report.Run, bodies: dict, log=print) -> None:
    """Write every block {name: body} into each file of `paths` (None: none); a file that does
    not exist yet is created holding these blocks alone, one after the other."""
    for path in paths or ():
        p = Path(path)
        if not p.exists():
            p.write_text("\n".join(report.render(n, run, b) for n, b in bodies.items()),
                         encoding="utf-8")
            log(f"figures written into {path} (blocks {', '.join(bodies)})")
            continue
        for name, body in bodies.items():
            report.write_all([path], name, run, body, log=log)


def refuse(error) -> int:
    """Report a block that cannot be written in one line; the exit status of bad input."""
    print(f"granucond: error: {error}", file=sys.stderr)
    return 2
