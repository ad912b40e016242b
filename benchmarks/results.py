"""``python -m benchmarks results [--check]``: result tables from the benchmarks' own output.

A benchmark run writes its Markdown (``python -m benchmarks pbvs --out docs/results``); the
committed copies in ``docs/results/`` are the record. Where README.md or a page of ``docs/``
shows a result, it holds a generated block::

    <!-- generated: docs/results/pbvs.md "Table 1" -->
    ...
    <!-- end generated -->

whose body is the section of that file under the first heading that starts with the quoted
title (up to the next heading of the same or a higher level). This command rewrites every
block from its source; ``--check`` only reports the stale ones (exit 1), as the tests do, so
no number in a generated block is typed by hand.
"""

from __future__ import annotations

import re
from pathlib import Path

from benchmarks import command_parser
from benchmarks._files import write_text

ROOT = Path(__file__).resolve().parent.parent
#: The documents that may hold generated blocks.
DOCUMENTS = ("README.md", "docs/*.md")
BLOCK = re.compile(
    r'(?P<open><!-- generated: (?P<source>\S+) "(?P<title>[^"]+)" -->\n)'
    r"(?P<body>.*?)"
    r"(?P<close><!-- end generated -->)",
    re.DOTALL,
)
_HEADING = re.compile(r"^(#+) (.*)$")


def section(text: str, title: str) -> str:
    """The lines under the first heading of ``text`` starting with ``title``, up to the next
    heading of its level or above, stripped of blank lines at both ends."""
    lines, level, out = text.splitlines(), None, []
    for line in lines:
        heading = _HEADING.match(line)
        if level is None:
            if heading and heading.group(2).startswith(title):
                level = len(heading.group(1))
            continue
        if heading and len(heading.group(1)) <= level:
            break
        out.append(line)
    if level is None:
        raise ValueError(f"no heading starting with {title!r}")
    return "\n".join(out).strip("\n") + "\n"


def render(document: str, root: Path = ROOT) -> str:
    """``document`` with every generated block's body replaced by its source section."""

    def fill(match: re.Match) -> str:
        source = root / match["source"]
        try:
            body = section(source.read_text(), match["title"])
        except (OSError, ValueError) as error:
            where = f"generated block {match['source']} {match['title']!r}"
            raise ValueError(f"{where}: {error}") from error
        return match["open"] + body + match["close"]

    return BLOCK.sub(fill, document)


def documents(root: Path = ROOT) -> list[Path]:
    """Every document that may hold a generated block."""
    return sorted(p for pattern in DOCUMENTS for p in root.glob(pattern))


def main(argv: list[str]) -> int:
    parser = command_parser("results", __doc__)
    parser.add_argument("--check", action="store_true", help="only report stale blocks")
    args = parser.parse_args(argv)
    stale = []
    for path in documents():
        text = path.read_text()
        fresh = render(text)
        if fresh != text:
            stale.append(path.relative_to(ROOT))
            if not args.check:
                write_text(path, fresh)
    verb = "stale" if args.check else "rewrote"
    for path in stale:
        print(f"{verb}: {path}")
    return 1 if args.check and stale else 0
