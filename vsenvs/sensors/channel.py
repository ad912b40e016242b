"""The path every measurement takes from a sensor to the observation: drop, delay, hold.

A sensor is a callable ``measure(rng) -> Measurement``: the simulator's state turned into a
value and a mask of what was seen (a whole frame, or each of n features). Its own noise model
belongs to it (pixel noise, depth noise, position noise: each in the space it is defined in).
What every sensor shares is applied here, once, for analytic and rendered sensors alike:

* **dropout** -- with probability ``dropout`` a frame is lost (nothing in it is seen);
* **latency** -- the observation is the measurement taken ``latency_steps`` control periods
  ago; the first ones repeat the first measurement of the episode;
* **hold** -- what was not seen keeps its last value (a task-given value before the first
  detection), and a frame whose mask fails the task's ``frame_ok`` counts as lost;
  ``lost_frames`` counts consecutive lost frames (the template ends the episode past
  ``max_lost_frames``).

A measurement may carry the camera ``image`` it was made from (the ``obs_type="pixels"``
observations of :class:`~vsenvs.envs.base.ServoEnv`): it travels with the measurement, so
latency delays it by the same periods; a dropped frame has no image, and the last image is
held (None before the first one). A frame whose target is not detected still has its image:
the camera took it, only the detector failed.

Randomness comes from two of the episode's named streams (:mod:`vsenvs.streams`) given at
:meth:`MeasurementChannel.reset`: the sensor's noise from ``noise``, the dropout draws from
``dropout``, so seeded episodes repeat and neither setting shifts the other's draws.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controllers import validate

__all__ = [
    "DROPOUT",
    "BatchChannel",
    "Measurement",
    "MeasurementChannel",
    "Reading",
    "Realism",
    "all_seen",
    "dropped",
    "hold",
]

#: ``dropout``: at most 99 % of the frames lost (1 would never measure: the task is blind).
DROPOUT = validate.Interval(0.0, 0.99)
#: How far (in control periods) ``latency / control_period`` may be from a whole number: float
#: rounding of ``k * control_period`` only (~1e-16 relative), not a latency of 1e-9 s.
LATENCY_ROUNDING = 1e-9


@dataclass(frozen=True)
class Measurement:
    """One frame of a sensor.

    Attributes:
        value: the measured quantity, ``(k, ...)`` for k features or any shape for one.
        seen: bool, shape ``()`` (the whole frame) or ``(k,)`` (each feature).
        image: the camera image taken with it, or None (no image observed, or a lost frame).
    """

    value: np.ndarray
    seen: np.ndarray | np.bool_
    image: np.ndarray | None = None

    @classmethod
    def lost(cls, like: np.ndarray, seen_shape: tuple[int, ...] = ()) -> Measurement:
        """A frame in which nothing was seen (value NaN, never used)."""
        return cls(np.full(np.shape(like), np.nan), np.zeros(seen_shape, dtype=bool))


@dataclass(frozen=True)
class Reading:
    """What the observation is made of: the held value and the delivered frame's mask."""

    value: np.ndarray
    seen: np.ndarray
    lost_frames: int
    seen_once: bool = True  #: some frame of the episode was a detection (else: ``initial``)
    image: np.ndarray | None = None  #: the held image (None: no image delivered yet)

    @property
    def target_visible(self) -> bool:
        """Everything in the delivered frame was seen."""
        return bool(self.seen.all())


@dataclass(frozen=True)
class Realism:
    """The sensor imperfections every environment offers as kwargs (validated here, once).

    Args:
        latency: measurement age (s), a whole number of control periods, >= 0.
        dropout: probability in [0, 0.99] that a frame is lost.
        control_period: the environment's period (s), to turn ``latency`` into steps.
    """

    latency: float = 0.0
    dropout: float = 0.0
    control_period: float = 1.0

    def __post_init__(self) -> None:
        validate.real("latency", self.latency, 0.0)
        DROPOUT.real("dropout", self.dropout)
        steps = self.latency / self.control_period
        whole = round(steps)
        if abs(steps - whole) > LATENCY_ROUNDING * max(1.0, steps) or (whole == 0 < self.latency):
            raise ValueError(
                f"latency must be a whole number of control periods ({self.control_period} s), "
                f"got {self.latency!r} s"
            )

    @property
    def latency_steps(self) -> int:
        """``latency`` in control periods."""
        return int(round(self.latency / self.control_period))


def all_seen(seen: np.ndarray) -> bool:
    """The default ``frame_ok``: everything in the frame was seen."""
    return bool(np.asarray(seen).all())


def dropped(rng: np.random.Generator, dropout: float) -> bool:
    """Whether a frame is lost: one draw of ``rng`` when ``dropout > 0``, none otherwise (so a
    setting without dropout leaves the stream untouched)."""
    return dropout > 0 and rng.random() < dropout


def hold(held: np.ndarray, value: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """``value`` where ``seen``, ``held`` elsewhere: ``seen`` has the leading shape of
    ``value`` (a frame ``()``, per feature ``(k,)``, or either with a batch axis in front)."""
    mask = seen.reshape(seen.shape + (1,) * (np.ndim(held) - seen.ndim))
    return np.where(mask, value, held)


class MeasurementChannel:
    """A sensor followed by dropout, latency and hold (module docstring).

    Args:
        measure: the sensor, ``measure(rng) -> Measurement``.
        realism: dropout and latency.
        frame_ok: whether a frame's ``seen`` mask counts as a detection (default: all seen).
    """

    def __init__(
        self,
        measure: Callable[[np.random.Generator], Measurement],
        realism: Realism,
        frame_ok: Callable[[np.ndarray], bool] | None = None,
    ) -> None:
        self.measure, self.realism = measure, realism
        self.frame_ok = frame_ok or all_seen
        self._queue: deque[Measurement] = deque()
        self._noise: np.random.Generator | None = None  # the episode's, from each reset
        self._dropout: np.random.Generator | None = None
        self._held = np.zeros(0)
        self._image: np.ndarray | None = None
        self._lost = 0

    def reset(
        self, initial: np.ndarray, noise: np.random.Generator, dropout: np.random.Generator
    ) -> Reading:
        """Start an episode with its ``noise`` and ``dropout`` streams: ``initial`` is held
        until the first detection; returns the first frame's reading."""
        self._noise, self._dropout = noise, dropout
        self._held = np.array(initial, dtype=float)
        self._image = None
        self._lost, self._seen_once = 0, False
        first = self._deliver()
        self._queue = deque([first] * self.realism.latency_steps)
        return self._hold(first)

    def read(self) -> Reading:
        """Measure now; return the reading of the frame taken ``latency`` ago."""
        self._queue.append(self._deliver())
        return self._hold(self._queue.popleft())

    def _deliver(self) -> Measurement:
        if self._noise is None or self._dropout is None:
            raise RuntimeError("the measurement channel is read before its first reset")
        frame = self.measure(self._noise)
        if dropped(self._dropout, self.realism.dropout):
            return Measurement(frame.value, np.zeros_like(frame.seen, dtype=bool))  # no image
        return frame

    def _hold(self, frame: Measurement) -> Reading:
        seen = np.asarray(frame.seen, dtype=bool)
        self._held = hold(self._held, frame.value, seen)
        if frame.image is not None:
            self._image = frame.image
        ok = self.frame_ok(seen)
        self._lost = 0 if ok else self._lost + 1
        self._seen_once = self._seen_once or ok
        return Reading(self._held.copy(), seen.copy(), self._lost, self._seen_once, self._image)

    def state(self) -> tuple[np.ndarray, int, bool, list[Measurement]]:
        """``(held value, lost frames, seen once, queued frames oldest first)``: what a
        :class:`BatchChannel` continues from after this channel's reset."""
        return self._held.copy(), self._lost, self._seen_once, list(self._queue)


class BatchChannel:
    """The channel of N copies of one task on arrays with a leading batch axis.

    Each copy starts from its own :class:`MeasurementChannel`'s reset (:meth:`load`), so its
    first frame, streams and queue are the single environment's; a step then delivers the
    batch's frames (``value (N, ...)``, ``seen (N, ...)``) through the same :func:`dropped`
    draws of each copy's ``dropout`` stream, the same latency and the same :func:`hold`.
    ``frame_ok`` maps a batch of masks to ``(N,)`` bools; ``value_shape`` and ``seen_shape`` are
    one copy's. No images: the batched environments observe states only.
    """

    def __init__(
        self,
        num: int,
        realism: Realism,
        frame_ok: Callable[[np.ndarray], np.ndarray],
        value_shape: tuple[int, ...],
        seen_shape: tuple[int, ...],
    ) -> None:
        self.num, self.realism, self.frame_ok = num, realism, frame_ok
        self.dropout_rngs: list[np.random.Generator | None] = [None] * num
        self.lost = np.zeros(num, dtype=int)
        self.seen_once = np.zeros(num, dtype=bool)
        self.held = np.zeros((num, *value_shape))
        steps = realism.latency_steps
        self._values = np.zeros((num, steps, *value_shape))  # the latency ring's frames
        self._seen = np.zeros((num, steps, *seen_shape), dtype=bool)
        self._head = 0  # the ring's oldest slot (shared: a reset fills a copy's every slot)

    def load(self, i: int, channel: MeasurementChannel, dropout: np.random.Generator) -> None:
        """Continue copy ``i`` from ``channel`` just reset (its first reading delivered)."""
        held, lost, seen_once, queue = channel.state()
        self.held[i], self.lost[i], self.seen_once[i] = held, lost, seen_once
        for slot, frame in enumerate(queue):  # every queued frame is the first one
            self._values[i, slot] = frame.value
            self._seen[i, slot] = frame.seen
        self.dropout_rngs[i] = dropout

    def read(self, value: np.ndarray, seen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deliver the batch's frames now; ``(held values, delivered masks)`` of the frames
        taken ``latency`` ago, and the counters updated."""
        seen = np.array(seen, dtype=bool)
        if self.realism.dropout > 0:  # no draws without dropout, as dropped() makes none
            for i, rng in enumerate(self.dropout_rngs):
                if rng is not None and dropped(rng, self.realism.dropout):
                    seen[i] = False
        if self.realism.latency_steps:
            head = self._head
            value, self._values[:, head] = self._values[:, head].copy(), value
            seen, self._seen[:, head] = self._seen[:, head].copy(), seen
            self._head = (head + 1) % self.realism.latency_steps
        self.held = hold(self.held, value, seen)
        ok = self.frame_ok(seen)
        self.lost = np.where(ok, 0, self.lost + 1)
        self.seen_once |= ok
        return self.held.copy(), seen
