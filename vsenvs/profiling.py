"""Wall time of the named parts of a step, for ``python -m benchmarks speed``.

The parts a step is made of (the kinematic update, the servo, rendering, detection, PnP)
declare themselves with :func:`part`; :func:`profile` collects their time while it is open.
Outside a profile a part costs one truth test, so the environments carry the hook always
and nothing is replaced at run time.
"""

from __future__ import annotations

import functools
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import ParamSpec, TypeVar

__all__ = ["Profile", "part", "profile"]

P = ParamSpec("P")
R = TypeVar("R")


@dataclass(eq=False)  # each open profile is its own: removed by identity
class Profile:
    """Accumulated seconds and call counts per part label."""

    total: dict[str, float] = field(default_factory=lambda: defaultdict(float))
    calls: dict[str, int] = field(default_factory=lambda: defaultdict(int))

    def clear(self) -> None:
        """Forget what was collected (e.g. a reset's work before the steps are timed)."""
        self.total.clear()
        self.calls.clear()


_open: list[Profile] = []


def part(label: str) -> Callable[[Callable[P, R]], Callable[P, R]]:
    """Mark a function (or method) as the part ``label`` of a step."""

    def mark(function: Callable[P, R]) -> Callable[P, R]:
        @functools.wraps(function)
        def timed(*args: P.args, **kwargs: P.kwargs) -> R:
            if not _open:
                return function(*args, **kwargs)
            t0 = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - t0
                for collected in _open:
                    collected.total[label] += elapsed
                    collected.calls[label] += 1

        return timed

    return mark


@contextmanager
def profile(into: Profile | None = None) -> Iterator[Profile]:
    """Collect the parts' time while the block runs (profiles may nest), into ``into`` if
    given: blocks apart add up in one profile (e.g. the steps, without the resets between)."""
    collected = Profile() if into is None else into
    _open.append(collected)
    try:
        yield collected
    finally:
        _open.remove(collected)
