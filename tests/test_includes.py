"""README tables copied from result files: in step with them, rewritten when stale, clear errors."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from objnav.experiments.includes import IncludeError, main, sync

README = Path(__file__).resolve().parents[1] / "README.md"

RESULT = """# A table

| Row | Success ↑ |
|---|---|
| A | 0.500 |

| Row | Frames |
|---|---:|
| A | 120 |
"""


def test_the_readme_tables_are_those_of_the_committed_results() -> None:
    stale = sync(README, write=False)
    assert [f"README.md:{b.line} {b.path}" for b in stale] == [], "run `make readme` after regenerating a table"


def test_a_stale_block_is_rewritten_from_its_file_and_the_rest_is_kept(tmp_path: Path) -> None:
    (tmp_path / "res").mkdir()
    (tmp_path / "res" / "t.md").write_text(RESULT)
    doc = tmp_path / "doc.md"
    doc.write_text('Intro.\n\n<!-- include res/t.md "Row | Frames" -->\n| Row | Frames |\n|---|---:|\n| A | 99 |\n'
                   '<!-- /include -->\n\n<!-- include res/t.md "Row | Success" -->\n<!-- /include -->\nEnd.\n')
    assert main(["--check", str(doc)]) == 1
    assert [b.line for b in sync(doc)] == [3, 9]
    assert doc.read_text() == ('Intro.\n\n<!-- include res/t.md "Row | Frames" -->\n\n| Row | Frames |\n|---|---:|\n'
                               '| A | 120 |\n\n<!-- /include -->\n\n<!-- include res/t.md "Row | Success" -->\n\n'
                               '| Row | Success ↑ |\n|---|---|\n| A | 0.500 |\n\n<!-- /include -->\nEnd.\n')
    assert sync(doc) == [] and main(["--check", str(doc)]) == 0  # in step now


def test_a_missing_file_or_an_ambiguous_header_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "t.md").write_text(RESULT)
    doc = tmp_path / "doc.md"
    doc.write_text('<!-- include gone.md "Row" -->\n<!-- /include -->\n')
    with pytest.raises(IncludeError, match=r"doc.md:1: includes gone.md, which is not there"):
        sync(doc)
    doc.write_text('<!-- include t.md "Row" -->\n<!-- /include -->\n')
    assert main([str(doc)]) == 2
    err = capsys.readouterr().err
    assert "t.md: 2 tables have a header starting 'Row'" in err and "Row | Frames" in err
    assert doc.read_text() == '<!-- include t.md "Row" -->\n<!-- /include -->\n'  # nothing written


def test_the_readme_contents_list_every_section_in_order() -> None:
    """The **Contents** list names each ## and ### heading (outside code) with GitHub's anchor."""
    text = README.read_text()
    headings, fenced = [], False
    for line in text.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and line.startswith(("## ", "### ")):
            title = line.lstrip("#").strip()
            anchor = re.sub(r"[^\w\- ]", "", title.lower()).replace(" ", "-")
            headings.append(("  " if line.startswith("### ") else "") + f"- [{title}](#{anchor})")
    start = text.index("**Contents**\n\n") + len("**Contents**\n\n")
    listed = text[start:text.index("\n\n", start)].splitlines()
    assert listed == headings, "update the README's Contents list to its headings"
