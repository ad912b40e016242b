"""Named random streams: one independent generator per consumer of randomness in an episode.

Each reset draws fresh entropy from the environment's ``np_random`` (seeded by
``reset(seed=...)``) and spawns one child :class:`numpy.random.SeedSequence` per consumer,
keyed by its fixed index in :data:`STREAM_NAMES`. A consumer never sees another's draws, so
switching a sensor, its noise, dropout or latency changes neither the plant's context, the
start nor the disturbances a seed gives, and comparisons across those settings are paired.
Names are only ever appended, so adding a consumer changes no existing stream.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["STREAM_NAMES", "Streams"]

#: The consumers, in the order of their spawn keys (append only).
STREAM_NAMES = ("start", "context", "noise", "dropout", "disturbance")


@dataclass(frozen=True)
class Streams:
    """The generators of one episode.

    Attributes:
        start: the initial state (start pose, start and target points).
        context: the plant's hidden parameters drawn per episode (hand-eye pose, motors,
            pulley radii).
        noise: the sensor's own measurement noise.
        dropout: the measurement channel's lost frames.
        disturbance: whatever moves the target during the episode.
    """

    start: np.random.Generator
    context: np.random.Generator
    noise: np.random.Generator
    dropout: np.random.Generator
    disturbance: np.random.Generator

    @classmethod
    def spawn(cls, rng: np.random.Generator) -> Streams:
        """Independent streams from 128 bits of ``rng`` (the environment's ``np_random``)."""
        root = np.random.SeedSequence(rng.integers(0, 2**32, size=4, dtype=np.uint64).tolist())
        children = root.spawn(len(STREAM_NAMES))
        return cls(*(np.random.Generator(np.random.PCG64(child)) for child in children))
