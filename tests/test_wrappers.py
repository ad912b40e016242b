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


def test_latency_wrapper_needs_a_box_action_space():
    """The held zero action is a Box's: another action space is refused at construction."""
    env = gym.make("CartPole-v1")  # Discrete(2) actions
    with pytest.raises(TypeError, match="Box action space"):
        ActionLatency(env)


def test_project_refuses_a_space_that_is_not_a_box_or_a_dict_of_boxes():
    from vsenvs.envs.base import project

    box = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    clipped = project(gym.spaces.Dict({"a": box}), {"a": np.array([2.0, -0.5])})
    np.testing.assert_array_equal(clipped["a"], np.array([1.0, -0.5], np.float32))
    with pytest.raises(TypeError, match="Box or a Dict of Boxes"):
        project(gym.spaces.Discrete(3), 1)
