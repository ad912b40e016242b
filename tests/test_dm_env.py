"""vsenvs.dm_env: every ID passes dm_env's conformance mixin; discounts, seeds, specs."""

from __future__ import annotations

import unittest

import dm_env
import gymnasium as gym
import numpy as np
import pytest
from dm_control.suite.wrappers import action_scale
from dm_env import specs, test_utils
from gymnasium.utils.env_checker import data_equivalence
from test_goal import near_goal

import vsenvs
from vsenvs.dm_env import load, space_spec

EPISODE_STEPS = 3  # short episodes: the mixin's action sequence crosses LAST -> FIRST twice


class _Conformance(test_utils.EnvironmentTestMixin):
    """dm_env's own contract tests (reset, step on a fresh env, FIRST after LAST, specs)."""

    env_id: str

    def make_object_under_test(self):
        return load(self.env_id, seed=0, max_episode_steps=EPISODE_STEPS)

    def make_action_sequence(self):
        for _ in range(3 * EPISODE_STEPS):
            yield self.make_action()


for _env_id in vsenvs.ENV_IDS:
    _name = "TestConformance" + _env_id.split("/")[1].replace("-", "")
    globals()[_name] = type(_name, (_Conformance, unittest.TestCase), {"env_id": _env_id})


def test_termination_has_discount_zero_and_truncation_discount_one():
    env = load("vsenvs/IBVS3D-v1", seed=1, **near_goal(0.0005))
    env.reset()
    step = env.step(np.zeros(6, dtype=np.float32))  # already within tolerance: success
    assert step.last() and step.discount == 0.0
    assert env.step(np.zeros(6, dtype=np.float32)).first()  # the next step resets

    env = load("vsenvs/IBVS3D-v1", seed=1, max_episode_steps=2, **near_goal(0.05))
    steps = [env.reset()] + [env.step(np.zeros(6, dtype=np.float32)) for _ in range(2)]
    assert [s.step_type for s in steps] == [
        dm_env.StepType.FIRST,
        dm_env.StepType.MID,
        dm_env.StepType.LAST,
    ]
    assert [s.discount for s in steps[1:]] == [1.0, 1.0]


@pytest.mark.parametrize("env_id", ["vsenvs/CableRobot-v1", "vsenvs/IBVS3DGoal-v1"])
def test_seeded_episodes_repeat_gymnasiums(env_id):
    """Same seed, same actions: the TimeSteps carry Gymnasium's observations and rewards."""
    adapter = load(env_id, seed=7, max_episode_steps=3)
    env = gym.make(env_id, max_episode_steps=3)
    actions = np.random.default_rng(0).uniform(-1, 1, (7, *env.action_space.shape))
    gym_observation, _ = env.reset(seed=7)
    step = adapter.reset()
    for action in actions:
        assert data_equivalence(step.observation, gym_observation, exact=True)
        if step.last():
            gym_observation, _ = env.reset()
            step = adapter.step(action)  # resets: the action is ignored
            assert step.first()
            continue
        gym_observation, reward, terminated, truncated, _ = env.step(action.astype(np.float32))
        step = adapter.step(action.astype(np.float32))
        assert step.reward == reward and step.last() == (terminated or truncated)
    assert step.last()  # the sequence crossed two time limits
    other = load(env_id, seed=8).reset().observation
    assert not data_equivalence(other, load(env_id, seed=7).reset().observation)


def test_specs_come_from_the_spaces():
    env = load("vsenvs/IBVS3D-v1")
    spec, spaces = env.observation_spec(), env.gym_env.observation_space.spaces
    assert list(spec) == list(spaces) == ["features", "target", "velocity_limits"]
    for key, space in spaces.items():
        assert isinstance(spec[key], specs.BoundedArray) and spec[key].name == key
        assert (spec[key].shape, spec[key].dtype) == (space.shape, np.float32)
        np.testing.assert_array_equal(
            [spec[key].minimum, spec[key].maximum], [space.low, space.high]
        )
    action = env.action_spec()
    assert (action.shape, action.dtype) == ((6,), np.float32)
    np.testing.assert_array_equal([action.minimum, action.maximum], [-np.ones(6), np.ones(6)])


def test_dm_control_wrappers_apply():
    """dm_control's action rescaling runs over a loaded task."""
    env = action_scale.Wrapper(load("vsenvs/CableRobot-v1", seed=0), minimum=-2.0, maximum=2.0)
    env.reset()
    step = env.step(np.full(3, 2.0, dtype=np.float32))
    assert step.mid() and np.isfinite(step.reward)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="env_id"):
        load("vsenvs/Nope-v0")
    with pytest.raises(TypeError, match="Discrete"):
        space_spec(gym.spaces.Discrete(3), "action")
    with pytest.raises(ValueError, match="seed"):
        load("vsenvs/CableRobot-v1", seed=-1)
