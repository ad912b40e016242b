"""Named random streams (vsenvs/streams.py): the start, the plant's context and the
disturbances a seed gives do not depend on the sensor, its noise, dropout or latency."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from vsenvs.catalog import DECLARATIONS
from vsenvs.streams import STREAM_NAMES, Streams

STEPS = 6
#: Settings that make every kind of draw happen within the few steps: random hand-eye poses
#: and cable plants (context), random cable points (start), frequent board displacements.
DRAWN = {
    "vsenvs/PBVSArm-v1": {"hand_eye": "random"},
    "vsenvs/PBVSArmTracking-v1": {"displacement_rate": 3.0},
    "vsenvs/CableRobot-v1": {"motors": "random", "pulley_radii": "random", "p_start": "random"},
}


def _true_path(env_id: str, seed: int, **kwargs) -> list[np.ndarray]:
    """``error_true`` at the reset and over zero-action steps: with the plant at rest, only
    the start and the target's disturbances move it."""
    env = gym.make(env_id, max_lost_frames=10**3, **kwargs)
    _, info = env.reset(seed=seed)
    path = [info["error_true"]]
    for _ in range(STEPS):
        _, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
        path.append(info["error_true"])
        if terminated or truncated:
            break
    env.close()
    return path


def _variants(env_id: str) -> dict[str, dict]:
    """The sensor-side settings a user may change, each against the noise-free default."""
    declaration = DECLARATIONS[env_id]
    (noise,) = [k for k in declaration.noise_off if k.endswith("noise") or k == "noise_px"]
    period = gym.make(env_id).unwrapped.control_period
    variants = {
        "noise": {noise: 0.002 if noise != "noise_px" else 1.0},
        "dropout": {"dropout": 0.4},
        "latency": {"latency": 2 * period},
    }
    for kwargs, _ in declaration.task.speed:
        if set(kwargs) <= {"sensor", "image_size", "robot"} and "sensor" in kwargs:
            variants[f"sensor {kwargs['sensor']}"] = {"sensor": kwargs["sensor"]}
    return variants


@pytest.mark.parametrize("env_id", list(DECLARATIONS))
def test_sensor_settings_change_neither_start_nor_disturbances(env_id):
    base = {**DECLARATIONS[env_id].noise_off, **DRAWN.get(env_id, {})}
    for seed in (3, 11):
        reference = _true_path(env_id, seed, **base)
        for name, change in _variants(env_id).items():
            path = _true_path(env_id, seed, **{**base, **change})
            assert len(path) == len(reference), name
            for a, b in zip(path, reference, strict=True):
                assert np.array_equal(a, b), f"{name} changed the true path of seed {seed}"


def test_different_seeds_draw_different_starts_and_the_same_seed_the_same():
    a, b = (
        _true_path("vsenvs/CableRobot-v1", 1, p_start="random"),
        _true_path("vsenvs/CableRobot-v1", 2, p_start="random"),
    )
    assert not np.array_equal(a[0], b[0])
    again = _true_path("vsenvs/CableRobot-v1", 1, p_start="random")
    assert all(np.array_equal(x, y) for x, y in zip(a, again, strict=True))


def test_streams_are_independent_and_reproducible():
    draws = [Streams.spawn(np.random.default_rng(5)) for _ in range(2)]
    first = {name: getattr(draws[0], name).random(4) for name in STREAM_NAMES}
    assert all(np.array_equal(first[n], getattr(draws[1], n).random(4)) for n in STREAM_NAMES)
    values = np.array(list(first.values()))
    assert len({tuple(v) for v in values}) == len(STREAM_NAMES)  # no two streams alike
