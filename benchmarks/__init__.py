"""Scripts users run: ``python -m benchmarks <command>`` (docs/architecture.md)."""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable

__all__ = [
    "command_parser",
    "integer_at_least",
    "plain_text",
    "positive_number",
    "seed_set",
    "without",
]


def plain_text(doc: str) -> str:
    """``doc`` without its reST markup (``x``, :class:`x`, `x` -> x), for ``--help``."""
    return re.sub(r"(?::\w+:)?`+~?([^`]+?)`+", r"\1", doc)


def command_parser(command: str, doc: str) -> argparse.ArgumentParser:
    """The argument parser of ``python -m benchmarks <command>``, its module docstring as help."""
    return argparse.ArgumentParser(
        prog=f"python -m benchmarks {command}",
        description=plain_text(doc),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def integer_at_least(low: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer >= ``low``; anything else is an argparse error naming
    the option (``argument --steps: must be an integer >= 1, got -5``)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text}")
        return value

    return parse


def positive_number(text: str) -> float:
    """An argparse ``type``: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        value = 0.0
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text}")
    return value


def seed_set(text: str) -> tuple[int, ...]:
    """An argparse ``type``: ``0-9`` (inclusive) or ``0,3,5``, distinct seeds >= 0."""
    try:
        if re.fullmatch(r"\d+-\d+", text):
            first, last = map(int, text.split("-"))
            seeds = tuple(range(first, last + 1))
        else:
            seeds = tuple(int(s) for s in text.split(","))
    except ValueError:
        seeds = ()
    if not seeds or min(seeds) < 0 or len(set(seeds)) < len(seeds):
        raise argparse.ArgumentTypeError(
            f"expected FIRST-LAST or S1,S2,... (distinct, >= 0): {text!r}"
        )
    return seeds


def without(argv: list[str], valued: tuple[str, ...], flags: tuple[str, ...] = ()) -> list[str]:
    """``argv`` without the options ``valued`` (with their value, as ``--out DIR`` or
    ``--out=DIR``) and ``flags``: what a record keeps of its command, so that where a run wrote
    or ran is not part of it."""
    out, args = [], iter(argv)
    for arg in args:
        if arg in valued:
            next(args, None)
        elif arg not in flags and not arg.startswith(tuple(f"{v}=" for v in valued)):
            out.append(arg)
    return out
