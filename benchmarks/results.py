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
with its guarantee's verdict, and under each task's table its held-out plot.

The plot (``docs/results/heldout_<ID>.png``, drawn from ``compare.json`` every time; a goal
variant's agents are drawn in their task's) puts each held-out episode at the value of the
context feature that matters most for the task (its declaration's ``key_feature``,
:class:`vsenvs.contexts.Derived`), against its time to tolerance (the failures on a strip of
their own above, one row per policy) or, for a tracking task, its error at the end (open
marker: off target at the end). The features: PBVS, the hand-eye rotation angle ``|log R|``
(deg), the part of the uncertain pose the time grows with; the cable robot, motor B's pulley
radius (mm), whose cable the P0 -> PT move winds most, so at bounded motor speed it sets how
fast a policy that is not told the radius can go (the spread of the three radii shows no
trend); the IBVS tasks, the intrinsics error (%), the one model error their laws see (depth
noise is zero-mean).

A relative link in a source section is rewritten relative to the document its block is in, so
the same image resolves from README.md and from the site's page of ``summary.md``. ``--check``
finds a missing plot, not a changed one: a PNG's bytes depend on the Matplotlib that drew it.
"""

from __future__ import annotations

import json
import math
import posixpath
import re
import shutil
import sys
from pathlib import Path
from typing import Any

from benchmarks import command_parser
from benchmarks._files import save_figure, write_text
from vsenvs.catalog import DECLARATIONS, resolve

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
#: A Markdown link's or image's target, and the targets that are not relative paths.
_LINK = re.compile(r"(\]\()([^)\s]+)(\))")
_ABSOLUTE = re.compile(r"[a-zA-Z][a-zA-Z0-9+.-]*:|[#/]")
#: The comparison's condition the summary and the plots are about.
HELD_OUT = "held-out plants"
_MARKERS = "osD^vPX*"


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


def rebase(text: str, source: str, at: str) -> str:
    """``text`` of the file ``source`` with its relative link targets made relative to the
    folder ``at`` (both relative to the root; ``""`` is the root itself)."""

    def move(match: re.Match) -> str:
        target = match[2]
        if _ABSOLUTE.match(target):
            return match[0]
        moved = posixpath.relpath(posixpath.join(posixpath.dirname(source), target), at or ".")
        return match[1] + moved + match[3]

    return _LINK.sub(move, text)


def render(document: str, root: Path = ROOT, at: str = "") -> str:
    """``document`` (in the folder ``at`` of ``root``) with every generated block's body
    replaced by its source section, the section's relative links rebased onto ``at``."""

    def fill(match: re.Match) -> str:
        source = root / match["source"]
        try:
            body = section(source.read_text(), match["title"])
        except (OSError, ValueError) as error:
            where = f"generated block {match['source']} {match['title']!r}"
            raise ValueError(f"{where}: {error}") from error
        return match["open"] + rebase(body, match["source"], at) + match["close"]

    return BLOCK.sub(fill, document)


def rendered(path: Path, root: Path = ROOT) -> str:
    """The document at ``path`` (under ``root``) with its generated blocks rendered."""
    return render(path.read_text(), root, path.parent.relative_to(root).as_posix())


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


def plot_path(task_id: str, results: Path = RESULTS) -> Path:
    """Where the held-out plot of ``task_id`` goes."""
    return results / f"heldout_{task_id.partition('/')[2]}.png"


def heldout_points(
    compare: dict[str, Any],
) -> dict[str, dict[str, list[tuple[float, float | None, bool]]]]:
    """Task ID -> policy -> ``(x, y, success)`` of each held-out episode: ``x`` the task's key
    feature of the episode's context, ``y`` its time to tolerance (``None``: failed) or, for a
    tracking task, its error at the end. Tasks without a key feature are left out; an episode
    without the context the feature needs is a ``ValueError`` naming it."""
    points: dict[str, dict[str, list[tuple[float, float | None, bool]]]] = {}
    for e in compare["episodes"]:
        if e["condition"] != HELD_OUT:
            continue
        task = DECLARATIONS[e["env_id"]].task
        if task.key_feature is None:
            continue
        where = f"held-out episode of {e['env_id']}, {e['policy']!r}, seed {e['seed']}"
        if not e.get("context"):
            raise ValueError(f"{where} has no context (a compare.json older than its plots)")
        try:
            x = resolve(task.key_feature)(e["context"])
        except ValueError as error:
            raise ValueError(f"{where}: {error}") from error
        if task.kind == "tracking":
            y = e["final_error"]
        else:
            y = e["time_to_tolerance"] if e["success"] else None
        variant = e["env_id"].partition("/")[2]
        policy = e["policy"] if e["env_id"] == task.id else f"{e['policy']} ({variant})"
        points.setdefault(task.id, {}).setdefault(policy, []).append((x, y, bool(e["success"])))
    return points


def _two_and_five(value: float, _: int) -> str:
    """A log axis's minor tick label: only at 2 and 5 times a power of ten."""
    mantissa = value / 10 ** math.floor(math.log10(value))
    return f"{value:g}" if round(mantissa) in (2, 5) else ""


def heldout_plot(
    task_id: str, policies: dict[str, list[tuple[float, float | None, bool]]], path: Path
) -> None:
    """Draw one task's :func:`heldout_points` into the PNG ``path`` (module docstring)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    task = DECLARATIONS[task_id]
    feature = resolve(task.key_feature)
    tracking = task.kind == "tracking"
    strip = not tracking and any(y is None for pts in policies.values() for _, y, _ in pts)
    if strip:
        fig, (failed, ax) = plt.subplots(
            2, 1, sharex=True, figsize=(8.0, 4.4), height_ratios=(1, 6)
        )
        failed.set(yticks=[], ylim=(len(policies) - 0.5, -0.5))
        failed.set_ylabel("failed", rotation=0, ha="right", va="center")
    else:
        fig, ax = plt.subplots(figsize=(8.0, 4.0))
    open_markers = False
    for i, (policy, points) in enumerate(policies.items()):
        style = {"marker": _MARKERS[i % len(_MARKERS)], "s": 28, "color": f"C{i}"}
        wins = sum(success for *_, success in points)
        good = [(x, y) for x, y, success in points if success and y is not None]
        bad = [(x, y) for x, y, success in points if not (success and y is not None)]
        label = f"{policy} ({wins}/{len(points)})"
        ax.scatter([x for x, _ in good], [y for _, y in good], label=label, **style)
        if bad and tracking:  # off target at the end: open markers at their error
            open_markers = True
            xs, ys = [x for x, _ in bad], [y for _, y in bad]
            ax.scatter(xs, ys, facecolors="none", edgecolors=style.pop("color"), **style)
        elif bad:
            failed.scatter([x for x, _ in bad], [i] * len(bad), **style)
    values = [y for pts in policies.values() for _, y, _ in pts if y is not None and y > 0]
    if values and max(values) > 3.0 * min(values):  # times and errors that span decades
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))  # 20, not 2 x 10^1
        ax.yaxis.set_minor_formatter(FuncFormatter(_two_and_five))
    counts = sorted({len(points) for points in policies.values()})
    k = str(counts[0]) if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    (failed if strip else ax).set_title(f"{task_id}: held-out plants, K = {k} per policy")
    ax.set_xlabel(f"{feature.label} ({feature.unit})")
    ax.set_ylabel("error at the end (m)" if tracking else "time to tolerance (s)")
    ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        title="open: off target at the end" if open_markers else None,
        title_fontsize=8,
    )
    ax.grid(True, which="major", alpha=0.3)
    save_figure(fig, path, dpi=100)


def summary(compare: dict[str, Any], robust: dict[str, Any]) -> str:
    """The per-task summary of a comparison and a worst-case search (module docstring)."""
    plotted = heldout_points(compare)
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
        "`benchmarks robust` found in the context box (times to tolerance, or on a task that "
        "holds its target the time from which it stayed on target, in both; the worst plant "
        "with the fast sensor the agents train on and the PBVS tracking task's board kept still).",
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
        task = DECLARATIONS[env_id].task
        if env_id in plotted:
            feature = resolve(task.key_feature)
            alt = f"{env_id}: {measure} against the {feature.label} on the held-out plants"
            lines += ["", f"![{alt}]({plot_path(env_id).name})"]
        elif task.id in plotted:
            lines += ["", f"Its held-out episodes are drawn in the plot of {task.id}."]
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


def refresh(check: bool, results: Path | None = None, root: Path | None = None) -> list[Path]:
    """Rewrite (``check``: only find) the stale files: the held-out plots and ``summary.md``
    of ``results`` and the generated blocks of the documents under ``root``. A ``ValueError``
    says why a plot cannot be drawn."""
    results, root = results or RESULTS, root or ROOT
    stale = []
    if (results / "compare.json").exists():
        compare = json.loads((results / "compare.json").read_text())
        points = heldout_points(compare)
        if not points:
            where = results / "compare.json"
            print(f"results: no {HELD_OUT!r} episodes in {where}: no plots", file=sys.stderr)
        for task_id, policies in points.items():
            path = plot_path(task_id, results)
            old = path.read_bytes() if path.exists() else None
            if not check:
                heldout_plot(task_id, policies, path)
            if old is None or old != path.read_bytes():
                stale.append(path)
        fresh = rendered_summary(results)
        path = results / "summary.md"
        if not path.exists() or path.read_text() != fresh:
            stale.append(path)
            if not check:
                write_text(path, fresh)
    for path in documents(root):
        fresh = rendered(path, root)
        if fresh != path.read_text():
            stale.append(path)
            if not check:
                write_text(path, fresh)
    return [path.relative_to(root) for path in stale]


def main(argv: list[str]) -> int:
    parser = command_parser("results", __doc__)
    parser.add_argument(
        "--check", action="store_true", help="only report stale blocks and missing plots"
    )
    parser.add_argument("--from", dest="run", type=Path, help="take this run folder's results")
    args = parser.parse_args(argv)
    if args.run is not None and args.check:
        parser.error("--from writes: it cannot go with --check")
    if args.run is not None:
        if not (args.run / "compare.json").is_file():
            parser.error(f"--from: no compare.json in {args.run}")
        take_run(args.run)
    try:
        stale = refresh(args.check)
    except ValueError as error:
        print(f"results: {error}", file=sys.stderr)
        return 2
    verb = "stale" if args.check else "rewrote"
    for path in stale:
        print(f"{verb}: {path}")
    return 1 if args.check and stale else 0
