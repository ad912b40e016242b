"""The one argument validator of vsenvs: every environment and controller checks its kwargs here.

Each function takes the argument's ``name`` and ``value``, returns the value in its canonical
type, and otherwise raises ``TypeError`` (wrong kind: a string for a number, ``"False"`` for a
boolean) or ``ValueError`` (right kind, outside what is accepted), with a message that names
the argument and says what it accepts. Pure Python and numpy, no side effects, so the
controllers and the environments share it.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "Interval",
    "boolean",
    "bounds",
    "choice",
    "entries",
    "full_rank",
    "integer",
    "real",
    "vector",
]


class Interval(NamedTuple):
    """The physical range of a kwarg, ``[low, high]`` (``(`` / ``)`` where open; ``None``: no
    bound), one value that the validation, the docstring tables and the tests all read."""

    low: float | None
    high: float | None
    low_open: bool = False
    high_open: bool = False

    def __str__(self) -> str:
        """``"[0, 10]"``, ``"(0, 0.05]"``: the form the Arguments tables state."""
        low, high = (
            ("-inf" if self.low is None else f"{self.low:g}"),
            ("inf" if self.high is None else f"{self.high:g}"),
        )
        return f"{'(' if self.low_open else '['}{low}, {high}{')' if self.high_open else ']'}"

    def contains(self, x: float) -> bool:
        """Whether the number ``x`` lies in this interval (NaN never does)."""
        return bool(_inside(x, *self))

    def real(self, name: str, value: Any) -> float:
        """:func:`real` in this interval."""
        return real(
            name, value, self.low, self.high, low_open=self.low_open, high_open=self.high_open
        )

    def integer(self, name: str, value: Any) -> int:
        """:func:`integer` in this (closed) interval."""
        return integer(name, value, self.low, self.high)

    def vector(self, name: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
        """:func:`vector` with every entry in this interval."""
        return vector(
            name,
            value,
            shape,
            self.low,
            self.high,
            low_open=self.low_open,
            high_open=self.high_open,
        )


def real(
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """A finite real number in ``[low, high]`` (``(low`` / ``high)`` where open), as ``float``."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise TypeError(
            f"{name} must be a real number{_range(low, high, low_open, high_open)}, got {value!r}"
        )
    x = float(value)
    if not np.isfinite(x) or not _inside(x, low, high, low_open, high_open):
        raise ValueError(
            f"{name} must be a finite number{_range(low, high, low_open, high_open)}, got {value!r}"
        )
    return x


def integer(name: str, value: Any, low: float | None = None, high: float | None = None) -> int:
    """An integer in ``[low, high]`` (a float such as ``2.5`` or a bool is refused)."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer{_range(low, high)}, got {value!r}")
    n = int(value)
    if not _inside(n, low, high):
        raise ValueError(f"{name} must be an integer{_range(low, high)}, got {value!r}")
    return n


def boolean(name: str, value: Any) -> bool:
    """``True`` or ``False`` (numpy booleans too); strings and numbers are refused."""
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def choice(name: str, value: Any, options: Sequence[str]) -> str:
    """One of the strings ``options``."""
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name} must be one of {list(options)}, got {value!r}")
    return value


def vector(
    name: str,
    value: Any,
    shape: tuple[int | None, ...],
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> np.ndarray:
    """A finite float array of ``shape`` (``None`` matches any length) with entries in range."""
    want = (
        "("
        + ", ".join("n" if n is None else str(n) for n in shape)
        + ("," if len(shape) == 1 else "")
        + ")"
    )
    if isinstance(value, str | bytes):
        raise TypeError(f"{name} must be a numeric array of shape {want}, got {value!r}")
    try:
        raw = np.asarray(value)
    except ValueError:  # a ragged nesting of sequences
        raise ValueError(f"{name} must have shape {want}, got {value!r}") from None
    if raw.dtype.kind not in "iuf" and not (raw.dtype == object and _all_numbers(raw)):
        raise TypeError(f"{name} must be a numeric array of shape {want}, got {value!r}")
    array = raw.astype(float)
    fits = array.ndim == len(shape) and all(
        n is None or n == m for n, m in zip(shape, array.shape, strict=False)
    )
    if not fits:
        raise ValueError(f"{name} must have shape {want}, got shape {array.shape}")
    inside = np.all(np.isfinite(array)) and all(
        _inside(float(x), low, high, low_open, high_open) for x in array.ravel()
    )
    if not inside:
        rule = _range(low, high, low_open, high_open)
        raise ValueError(f"{name} must hold finite numbers{rule}, got {value!r}")
    return array


def bounds(name: str, value: Any, limit: float, unit: str, why: str = "") -> np.ndarray:
    """Interval bounds as a ``(3, 2)`` array of ``[lo, hi]`` rows, one per axis.

    ``value`` is a pair ``(lo, hi)`` (the same for all three axes) or a ``(3, 2)`` array of
    real numbers with ``lo <= hi`` and every bound strictly inside ``(-limit, limit)``
    (``unit`` and ``why``, the reason for the limit, go into the message). Strings and
    booleans are a ``TypeError``.
    """
    if isinstance(value, str | bytes):
        raise TypeError(
            f"{name} must be a pair (lo, hi) or a (3, 2) array of real numbers, got {value!r}"
        )
    try:
        raw = np.asarray(value)
    except ValueError:  # a ragged nesting of sequences
        raise ValueError(
            f"{name} must be a pair (lo, hi) or a (3, 2) array, got {value!r}"
        ) from None
    if raw.dtype.kind not in "iuf" and not (raw.dtype == object and _all_numbers(raw)):
        raise TypeError(
            f"{name} must be a pair (lo, hi) or a (3, 2) array of real numbers, got {value!r}"
        )
    b = raw.astype(float)
    if b.shape == (2,):
        b = np.tile(b, (3, 1))
    if b.shape != (3, 2):
        raise ValueError(f"{name} must be a pair (lo, hi) or a (3, 2) array, got shape {raw.shape}")
    if not np.all(np.isfinite(b)):
        raise ValueError(f"{name} contains NaN or inf: {b.tolist()}")
    if np.any(b[:, 0] > b[:, 1]):
        raise ValueError(f"{name} has lo > hi: {b.tolist()}")
    if np.any(np.abs(b) >= limit):
        raise ValueError(
            f"{name} must lie strictly inside (-{limit:g}, {limit:g}) {unit}{why}; got {b.tolist()}"
        )
    return b


def full_rank(name: str, matrix: np.ndarray, why: str) -> np.ndarray:
    """``matrix`` (``(m, k)``, ``m >= k``) if its ``k`` columns are independent, else a
    ``ValueError`` naming the input ``name`` it was built from, with ``why`` (what makes the
    rank drop). The rank is numpy's (singular values above ``max(m, k) eps`` times the
    largest), so a matrix singular up to rounding is refused too."""
    rank = int(np.linalg.matrix_rank(matrix))
    if rank < matrix.shape[1]:
        k = matrix.shape[1]
        raise ValueError(f"{name}: the interaction matrix has rank {rank} < {k}: {why}")
    return matrix


def entries(name: str, value: Any, intervals: Sequence[Interval | None]) -> np.ndarray:
    """A finite vector of ``len(intervals)`` entries, entry ``i`` in ``intervals[i]`` (None:
    any)."""
    array = vector(name, value, (len(intervals),))
    for i, (x, bound) in enumerate(zip(array, intervals, strict=True)):
        if bound is not None and not _inside(float(x), *bound):
            raise ValueError(f"{name}[{i}] must lie in {bound}, got {value!r}")
    return array


def _all_numbers(raw: np.ndarray) -> bool:
    """Every entry of an object array is a real number (not a string, bool or None)."""
    return all(
        isinstance(x, numbers.Real) and not isinstance(x, bool | np.bool_) for x in raw.ravel()
    )


def _inside(
    x: float, low: float | None, high: float | None, low_open: bool = False, high_open: bool = False
) -> bool:
    above = low is None or (x > low if low_open else x >= low)
    below = high is None or (x < high if high_open else x <= high)
    return above and below


def _range(
    low: float | None, high: float | None, low_open: bool = False, high_open: bool = False
) -> str:
    if low is None and high is None:
        return ""
    if high is None:
        return f" {'>' if low_open else '>='} {low}"
    if low is None:
        return f" {'<' if high_open else '<='} {high}"
    return f" in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
