"""The `--markdown FILE` of the validation commands (validation/blocks.py): their tables become
figure blocks with the date, the machine and the command line; a page that cannot take the blocks
is refused before the run, the page unchanged."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the top-level validation/ package

from granucond_fmu.bench import report  # noqa: E402
from validation import blocks, scaling  # noqa: E402

MD = ("## 5. Title\n\nintro\n\n### a) first\n\n| x |\n|---|\n| 1 |\n\n![plot](a.png)\n\n"
      "### b) second\n\ntext b\n")


def test_sections_keep_the_tables_and_drop_the_images():
    s = blocks.sections(MD)
    assert list(s) == ["", "a) first", "b) second"]
    assert s["a) first"] == "**a) first**\n\n| x |\n|---|\n| 1 |\n"
    assert blocks.section(MD, "b)") == "**b) second**\n\ntext b\n"
    assert blocks.without_title("## T\n\nbody\n") == "body\n"


def test_blocks_are_written_into_a_new_file_and_replaced_in_a_page(tmp_path):
    run = report.Run(blocks.command("crosscheck", ["--markdown", "page.md"]))
    new = tmp_path / "new.md"
    blocks.write([new], run, {"crosscheck": "| a |\n", "hard-cases": "| b |\n"}, log=lambda m: 0)
    got = report.blocks(new.read_text())
    assert [(n, c) for n, c, _ in got] == [
        ("crosscheck", "python -m validation.crosscheck --markdown page.md"),
        ("hard-cases", "python -m validation.crosscheck --markdown page.md")]
    page = tmp_path / "page.md"
    page.write_text("prose\n" + report.begin_marker("scaling", "x") + "\nold\n"
                    + report.end_marker("scaling") + "\nmore prose\n")
    blocks.write([page], run, {"scaling": "| new |\n"}, log=lambda m: 0)
    text = page.read_text()
    assert text.startswith("prose\n<!-- figures: scaling ") and text.endswith("\nmore prose\n")
    assert "old" not in text and "| new |" in text and report.DATE_RE.search(text)


def test_a_page_without_the_markers_is_refused_before_the_run(tmp_path, capsys):
    page = tmp_path / "page.md"
    page.write_text("no markers\n")
    assert scaling.main(["--markdown", str(page)]) == 2  # returns at once: nothing is computed
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("granucond: error: ") and "scaling" in err[0]
    assert page.read_text() == "no markers\n"
