"""Contexts: the uncertain parameters of a plant as named features, and named draws of them.

A paper's controller is built for an *uncertainty set*, not one plant: paper 000's MFPT for
every hand-eye pose inside interval bounds, paper 001's for motors and pulley radii inside
intervals. A :class:`ContextSpace` names the features of that set (name, unit, default, range,
source), and ``gym.make(id, context=...)`` fixes them (a dict) or draws them at every reset
from a named distribution (as CARL's contexts and RRLS's uncertainty sets do):

* ``"nominal"``: every feature at its default (the environment's kwargs);
* ``"train"`` and ``"test"``: uniform over the *inner* box (each range without its outer
  :data:`SHELL` at either end), each from its own child of the episode's ``context`` stream,
  so the same seed draws different plants for training and for testing (the two sets share
  no plant, with probability one), and neither depends on sensor, noise or dropout settings;
* ``"extrapolate"``: each feature uniform over the outer shell of its range (either end):
  plants outside the box any training set covered.

Features are floats; :meth:`ContextSpace.normalise` maps them to [-1, 1] for
``context_visible=True``. A feature whose range is one point (``low == high``, e.g. a
hand-eye interval the user closed) is fixed by every distribution and normalises to 0.
docs/contexts.md lists the features of every task.

A :class:`Derived` feature is one number of a context dict in the unit a reader thinks in
(the hand-eye rotation angle in degrees, a pulley radius in mm, the intrinsics error in %):
what the README's held-out plots put on their x axis (a declaration's ``key_feature``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.geometry import log_so3, ypr_rotation

__all__ = [
    "DISTRIBUTIONS",
    "HAND_EYE_ANGLE",
    "INTRINSICS_ERROR_PERCENT",
    "PULLEY_RADIUS_B_MM",
    "SHELL",
    "ContextSpace",
    "Derived",
    "Feature",
]

#: The named distributions, in the order of their spawn keys.
DISTRIBUTIONS = ("nominal", "train", "test", "extrapolate")
#: Fraction of each range, at either end, that only ``"extrapolate"`` draws.
SHELL = 0.1


@dataclass(frozen=True)
class Feature:
    """One uncertain parameter: ``default`` in ``[low, high]`` (``unit``), from ``source``
    (a paper section or a docs/ page)."""

    name: str
    unit: str
    default: float
    low: float
    high: float
    source: str

    def __post_init__(self) -> None:
        if not (np.isfinite([self.low, self.high, self.default]).all() and self.low <= self.high):
            raise ValueError(f"feature {self.name}: need finite low <= high, got {self}")
        if not self.low <= self.default <= self.high:
            raise ValueError(f"feature {self.name}: default {self.default} outside its range")

    @classmethod
    def around(
        cls, name: str, unit: str, value: float, low: float, high: float, source: str
    ) -> Feature:
        """The feature whose default is ``value`` (an environment's kwarg) clipped into
        ``[low, high]``: a kwarg outside the range stays what the kwarg gives with
        ``context=None``, but no context draws or defaults to it."""
        return cls(name, unit, float(np.clip(value, low, high)), float(low), float(high), source)


@dataclass(frozen=True)
class ContextSpace:
    """The features of a task's uncertainty set."""

    features: tuple[Feature, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.features)

    def nominal(self) -> dict[str, float]:
        """Every feature at its default."""
        return {f.name: f.default for f in self.features}

    def check(self, values: Mapping[str, Any]) -> dict[str, float]:
        """A full context from ``values`` (features not given at their default); a
        ``ValueError`` names an unknown feature or one outside its range."""
        if not isinstance(values, Mapping):
            raise TypeError(f"context must be a dict or one of {DISTRIBUTIONS}, got {values!r}")
        unknown = sorted(set(values) - set(self.names))
        if unknown:
            raise ValueError(f"unknown context features {unknown}; the features are {self.names}")
        context = self.nominal()
        for f in self.features:
            if f.name not in values:
                continue
            value = values[f.name]
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise TypeError(f"context feature {f.name} must be a number, got {value!r}")
            if not (np.isfinite(value) and f.low <= value <= f.high):
                raise ValueError(
                    f"context feature {f.name} = {value!r} {f.unit} is outside its range "
                    f"[{f.low}, {f.high}] ({f.source})"
                )
            context[f.name] = float(value)
        return context

    def sample(self, distribution: str, rng: np.random.Generator) -> dict[str, float]:
        """A context of the named ``distribution`` (module docstring), drawn from a child of
        ``rng`` keyed by the distribution, so ``"train"`` and ``"test"`` never share draws."""
        if distribution not in DISTRIBUTIONS:
            raise ValueError(
                f"context must be a dict or one of {DISTRIBUTIONS}, got {distribution!r}"
            )
        if distribution == "nominal":
            return self.nominal()
        key = DISTRIBUTIONS.index(distribution)
        child = np.random.SeedSequence(int(rng.integers(0, 2**63)), spawn_key=(key,))
        draw = np.random.Generator(np.random.PCG64(child))
        low, high = (np.array([getattr(f, end) for f in self.features]) for end in ("low", "high"))
        shell = SHELL * (high - low)
        if distribution == "extrapolate":
            offset = draw.uniform(0.0, shell)
            values = np.where(draw.random(len(low)) < 0.5, low + offset, high - offset)
        else:
            values = draw.uniform(low + shell, high - shell)
        return dict(zip(self.names, values.tolist(), strict=True))

    def normalise(self, context: Mapping[str, float]) -> np.ndarray:
        """The features in [-1, 1] (float32), in the order of :attr:`features` (a one-point
        range gives 0; a value outside its range, which only a kwarg can give, is clipped)."""
        values = [
            2.0 * (context[f.name] - f.low) / (f.high - f.low) - 1.0 if f.high > f.low else 0.0
            for f in self.features
        ]
        return np.clip(np.array(values, dtype=np.float32), -1.0, 1.0)


@dataclass(frozen=True)
class Derived:
    """A number ``of(*values)`` of the context features ``needs``, in ``unit``."""

    label: str
    unit: str
    needs: tuple[str, ...]
    of: Callable[..., float]

    def __call__(self, context: Mapping[str, float]) -> float:
        """Its value on ``context``; a ``ValueError`` names the features ``context`` lacks."""
        missing = [name for name in self.needs if name not in context]
        if missing:
            raise ValueError(f"{self.label} needs the context features {missing}")
        return float(self.of(*(context[name] for name in self.needs)))


def _hand_eye_angle(alpha: float, beta: float, gamma: float) -> float:
    """The angle (deg) of the hand-eye rotation ``R_x(gamma) R_y(beta) R_z(alpha)``
    (docs/paper000.md §1.2): ``|log R|``, not the norm of the three Euler angles."""
    return float(np.degrees(np.linalg.norm(log_so3(ypr_rotation(alpha, beta, gamma)))))


#: The PBVS plant's hand-eye rotation angle (deg).
HAND_EYE_ANGLE = Derived(
    "hand-eye rotation angle",
    "deg",
    ("hand_eye_alpha", "hand_eye_beta", "hand_eye_gamma"),
    _hand_eye_angle,
)
#: The cable robot's pulley radius of motor B (mm).
PULLEY_RADIUS_B_MM = Derived("pulley radius B", "mm", ("pulley_radius_B",), lambda r: 1e3 * r)
#: The perceived intrinsics' relative error (%).
INTRINSICS_ERROR_PERCENT = Derived(
    "intrinsics error", "%", ("intrinsics_error",), lambda error: 100.0 * error
)
