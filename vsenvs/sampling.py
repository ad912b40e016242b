"""Rejection sampling, one rule for every draw of the suite: a bounded number of tries, then a
``ValueError`` that says what could not be drawn and which kwargs to change."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

__all__ = ["draw_until"]

T = TypeVar("T")


def draw_until(draw: Callable[[], T], accept: Callable[[T], bool], tries: int, what: str) -> T:
    """The first of ``tries`` values of ``draw()`` that ``accept`` takes.

    Raises ``ValueError(f"no {what} in {tries} draws")`` when none is accepted, so a setting
    that allows no valid draw fails loudly instead of hanging or keeping a stale value.
    """
    for _ in range(tries):
        value = draw()
        if accept(value):
            return value
    raise ValueError(f"no {what} in {tries} draws")
