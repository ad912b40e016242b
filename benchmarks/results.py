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

``--from RUN`` first takes a run folder's ``compare.json`` and ``robust.json`` (what
``python -m benchmarks compare`` and ``robust`` write) into ``docs/results/`` (the episodes'
error traces dropped), with their Markdown. ``docs/results/summary.md`` is rendered from those
two JSON files every time: per task, each policy's success on the held-out plants with its
95 % interval, its median / p90 time, its nominal result, and the worst plant found for it
with its guarantee's verdict.
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from typing import Any

from benchmarks import command_parser
from benchmarks._files import write_text
from vsenvs.catalog import DECLARATIONS

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "docs" / "results"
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


def _cell(episodes: list[dict[str, Any]], tracking: bool) -> tuple[str, str]:
    """``k/n (low-high %)``, and the ``median / p90`` of the time to tolerance over the
    successes (s), or for a tracking task of the error at the end over all episodes."""
    import numpy as np

    from benchmarks._evaluation import wilson_interval

    k, n = sum(e["success"] for e in episodes), len(episodes)
    low, high = wilson_interval(k, n)
    if tracking:
        values = [e["final_error"] for e in episodes]
    else:
        values = [e["time_to_tolerance"] for e in episodes if e["success"]]
    spread = f"{np.median(values):.3g} / {np.percentile(values, 90):.3g}" if values else "—"
    return f"{k}/{n} ({low:.0%}–{high:.0%})", spread


def _worst(search: dict[str, Any] | None) -> str:
    if search is None:
        return "— | —"
    worst = search["worst"]
    time = worst["time_to_tolerance"]
    found = f"{time:.2f}" if time is not None else f"FAIL ({worst['outcome']})"
    envelope = worst.get("envelope")
    verdict = "—" if envelope is None else ("inside" if envelope["inside"] else "**outside**")
    theorem = "" if envelope is None else f" ({envelope['theorem']})"
    return f"{found} in {search['episodes']} episodes | {verdict}{theorem}"


def summary(compare: dict[str, Any], robust: dict[str, Any]) -> str:
    """The per-task summary of a comparison and a worst-case search (module docstring)."""
    searches = {(s["env_id"], s["policy"]): s for s in robust.get("searches", [])}
    rows: dict[str, dict[str, dict[str, list]]] = {}
    for e in compare["episodes"]:
        rows.setdefault(e["env_id"], {}).setdefault(e["policy"], {}).setdefault(
            e["condition"], []
        ).append(e)
    plants = compare["protocol"].get("held_out", ())
    lines = [
        "## Held-out plants",
        "",
        f'Each policy on {len(plants)} plants drawn from each task\'s `"test"` contexts '
        "(one episode each, seeds 0 to K-1), beside its nominal episodes and the worst plant "
        "`benchmarks robust` found in the context box (classical laws).",
    ]
    for env_id, policies in rows.items():
        tracking = DECLARATIONS[env_id].task.kind == "tracking"
        measure = "error at the end (m)" if tracking else "time to tolerance (s)"
        lines += [
            "",
            f"### {env_id}",
            "",
            f"| policy | held-out plants (95 % CI) | held-out {measure}, median / p90 "
            "| nominal | worst plant found (s) | guarantee on it |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for policy, conditions in policies.items():
            if "held-out plants" not in conditions:
                continue
            held_out, timing = _cell(conditions["held-out plants"], tracking)
            nominal, nominal_time = _cell(conditions["nominal"], tracking)
            worst = _worst(searches.get((env_id, policy)))
            lines.append(
                f"| {policy} | {held_out} | {timing} | {nominal}, {nominal_time} | {worst} |"
            )
    return "\n".join(lines) + "\n"


def take_run(run: Path, results: Path = RESULTS) -> None:
    """Copy a run folder's comparison and worst-case search into ``results``."""
    compare = json.loads((run / "compare.json").read_text())
    for episode in compare["episodes"]:
        episode.pop("trace", None)  # the plots' data: megabytes the summary does not read
    write_text(results / "compare.json", json.dumps(compare, indent=0) + "\n")
    shutil.copyfile(run / "compare.md", results / "compare.md")
    if (run / "robust.json").exists():
        shutil.copyfile(run / "robust.json", results / "robust.json")
        shutil.copyfile(run / "robust.md", results / "robust.md")


def rendered_summary(results: Path = RESULTS) -> str:
    """``summary.md`` as the committed JSON files give it."""
    compare = json.loads((results / "compare.json").read_text())
    robust_path = results / "robust.json"
    robust = json.loads(robust_path.read_text()) if robust_path.exists() else {}
    return summary(compare, robust)


def main(argv: list[str]) -> int:
    parser = command_parser("results", __doc__)
    parser.add_argument("--check", action="store_true", help="only report stale blocks")
    parser.add_argument("--from", dest="run", type=Path, help="take this run folder's results")
    args = parser.parse_args(argv)
    if args.run is not None and args.check:
        parser.error("--from writes: it cannot go with --check")
    if args.run is not None:
        if not (args.run / "compare.json").is_file():
            parser.error(f"--from: no compare.json in {args.run}")
        take_run(args.run)
    stale = []
    if (RESULTS / "compare.json").exists():
        fresh = rendered_summary()
        path = RESULTS / "summary.md"
        if not path.exists() or path.read_text() != fresh:
            stale.append(path.relative_to(ROOT))
            if not args.check:
                write_text(path, fresh)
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
