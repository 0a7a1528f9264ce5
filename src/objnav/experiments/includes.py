"""Tables copied from result files into a document (the README), kept in step with them.

A block in a Markdown file

    <!-- include results/paper/table2.md "Split | Success ↑" -->
    ...
    <!-- /include -->

holds the one table of ``results/paper/table2.md`` whose header row starts with
``Split | Success ↑`` (cells joined by `` | ``, without the outer bars). ``sync`` rewrites
every block from its file; ``--check`` only says which blocks are stale, so a test keeps the
README's tables those of the committed results, not numbers typed by hand. Paths are
relative to the document's folder.

    python -m objnav.experiments.includes README.md          # rewrite stale blocks
    python -m objnav.experiments.includes --check README.md  # exit 1 if any is stale
"""

from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from objnav.errors import UserError
from objnav.fileio import atomic_write_text

BLOCK = re.compile(r'<!-- include (?P<path>\S+) "(?P<header>[^"]+)" -->\n(?P<body>.*?)<!-- /include -->', re.S)


class IncludeError(UserError, ValueError):
    """A block naming a file or a table that is not there."""


@dataclass(frozen=True)
class Block:
    path: str  # the result file, relative to the document
    header: str  # the start of the wanted table's header row
    line: int  # where the block starts in the document (1-based)
    current: str  # what the document holds now
    wanted: str  # the table as the result file has it, a blank line either side


def _header(line: str) -> str:
    return " | ".join(cell.strip() for cell in line.strip().strip("|").split("|"))


def find_table(text: str, header: str, source: str) -> str:
    """The one Markdown table of ``text`` whose header row starts with ``header``."""
    tables, run = [], []
    for line in text.splitlines() + [""]:
        if line.startswith("|"):
            run.append(line)
        elif run:
            tables.append(run)
            run = []
    hits = [t for t in tables if _header(t[0]).startswith(header)]
    if len(hits) != 1:
        heads = "; ".join(_header(t[0]) for t in tables) or "none"
        raise IncludeError(f"{source}: {len(hits)} tables have a header starting {header!r} (want one); "
                           f"its tables' headers: {heads}", file=source)
    return "\n".join(hits[0]) + "\n"


def _block(doc: Path, text: str, m: re.Match[str]) -> Block:
    line = text.count("\n", 0, m.start()) + 1
    source = doc.parent / m.group("path")
    if not source.is_file():
        raise IncludeError(f"{doc}:{line}: includes {m.group('path')}, which is not there", file=doc)
    # Blank lines around the table: a table right after an HTML comment line is not one to
    # every Markdown renderer.
    wanted = "\n" + find_table(source.read_text(), m.group("header"), str(source)) + "\n"
    return Block(m.group("path"), m.group("header"), line, m.group("body"), wanted)


def _render(b: Block) -> str:
    return f'<!-- include {b.path} "{b.header}" -->\n{b.wanted}<!-- /include -->'


def blocks(doc: Path) -> list[Block]:
    """Every include block of ``doc`` with what it holds and what its file says it should."""
    text = doc.read_text()
    return [_block(doc, text, m) for m in BLOCK.finditer(text)]


def sync(doc: Path, write: bool = True) -> list[Block]:
    """The stale blocks of ``doc``; with ``write`` they are rewritten (atomically)."""
    found = blocks(doc)
    stale = [b for b in found if b.current != b.wanted]
    if write and stale:
        rendered = iter(_render(b) for b in found)
        atomic_write_text(doc, BLOCK.sub(lambda m: next(rendered), doc.read_text()))
    return stale


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m objnav.experiments.includes", description=__doc__.split("\n")[0])
    parser.add_argument("doc", type=Path, help="Markdown file with include blocks (e.g. README.md)")
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if a block is stale")
    args = parser.parse_args(argv)
    try:
        stale = sync(args.doc, write=not args.check)
    except (IncludeError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for b in stale:
        print(f"{args.doc}:{b.line}: {b.path} \"{b.header}\" {'is stale' if args.check else 'rewritten'}")
    return 1 if stale and args.check else 0


if __name__ == "__main__":
    raise SystemExit(main())
