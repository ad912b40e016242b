"""The robustness wrappers (vsenvs/wrappers.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from vsenvs.wrappers import ActionLatency


def test_latency_wrapper_applies_each_action_one_step_late():
    env = ActionLatency(gym.make("vsenvs/IBVS3D-v1", robot="ideal"), steps=1)
    env.reset(seed=0)
    applied = []
    inner = env.env.unwrapped
    original = inner.plant.act
    inner.plant.act = lambda a, duration: applied.append(np.array(a)) or original(a, duration)
    first, second = np.full(6, 0.5, np.float32), np.full(6, -0.25, np.float32)
    env.step(first)
    env.step(second)
    np.testing.assert_allclose(applied[0], 0.0)
    np.testing.assert_allclose(applied[1], first * inner.action_scale, rtol=1e-6)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(6, np.nan, np.float32))
    with pytest.raises(ValueError, match="at least one step"):
        ActionLatency(env.env, steps=0)
