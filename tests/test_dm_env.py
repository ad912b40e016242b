"""vsenvs.dm_env: every ID passes dm_env's conformance mixin; discounts, seeds, specs."""

from __future__ import annotations

import unittest

import dm_env
import gymnasium as gym
import numpy as np
import pytest
from dm_control.suite.wrappers import action_noise, action_scale, pixels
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
    """Same seed, same actions: the TimeSteps carry Gymnasium's observations and rewards,
    across two episode ends (each episode ends within its 3-step time limit, so 8 actions
    always reach two, whether an episode terminates early or is truncated)."""
    adapter = load(env_id, seed=7, max_episode_steps=3)
    env = gym.make(env_id, max_episode_steps=3)
    rng = np.random.default_rng(0)
    gym_observation, _ = env.reset(seed=7)
    step = adapter.reset()
    ends = 0
    while ends < 2:
        action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        assert data_equivalence(step.observation, gym_observation, exact=True)
        if step.last():
            gym_observation, _ = env.reset()
            step = adapter.step(action)  # resets: the action is ignored
            assert step.first()
            continue
        gym_observation, reward, terminated, truncated, _ = env.step(action)
        step = adapter.step(action)
        assert step.reward == reward and step.last() == (terminated or truncated)
        ends += step.last()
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


def test_pixels_wrapper_renders_the_scene_camera_and_a_named_one():
    """dm_control's pixels.Wrapper over a loaded task: its frames are the scene camera's
    (dm_control's default camera_id=-1), at the size asked, and follow the state."""
    adapter = load("vsenvs/CableRobot-v1", seed=0)
    env = pixels.Wrapper(adapter, pixels_only=False, render_kwargs={"height": 48, "width": 64})
    assert env.observation_spec()["pixels"].shape == (48, 64, 3)
    first = env.reset().observation
    assert set(first) == {"pixels", "state"}  # the Box observation kept beside the frame
    scene = adapter.gym_env.unwrapped.sim.render("scene", 64, 48)
    np.testing.assert_array_equal(first["pixels"], scene)
    for _ in range(5):
        last = env.step(np.ones(3, dtype=np.float32)).observation
    assert not np.array_equal(last["pixels"], first["pixels"])  # the ball moved
    sim = adapter.gym_env.unwrapped.sim
    index = next(i for i in range(sim.model.ncam) if sim.model.camera(i).name != "scene")
    by_index = adapter.physics.render(32, 40, camera_id=index)
    by_name = adapter.physics.render(32, 40, camera_id=sim.model.camera(index).name)
    assert by_index.shape == (32, 40, 3)
    np.testing.assert_array_equal(by_index, by_name)
    with pytest.raises(ValueError, match="camera_id"):
        adapter.physics.render(camera_id=sim.model.ncam)
    with pytest.raises(ValueError, match="height"):
        adapter.physics.render(height=0)


def test_action_noise_wrapper_perturbs_actions_from_the_seeded_task_random():
    """dm_control's action_noise.Wrapper draws from ``task.random``: the same seed gives the
    same noisy episode, and the noise changes it from the noiseless one."""

    def rewards(scale: float) -> list[float]:
        env = action_noise.Wrapper(load("vsenvs/CableRobot-v1", seed=3), scale=scale)
        env.reset()
        return [env.step(np.zeros(3, dtype=np.float32)).reward for _ in range(5)]

    adapter = load("vsenvs/CableRobot-v1", seed=3)
    assert adapter.task.action_spec(adapter.physics) == adapter.action_spec()
    assert rewards(0.1) == rewards(0.1)
    assert rewards(0.1) != rewards(0.0)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="env_id"):
        load("vsenvs/Nope-v0")
    with pytest.raises(TypeError, match="Discrete"):
        space_spec(gym.spaces.Discrete(3), "action")
    with pytest.raises(ValueError, match="seed"):
        load("vsenvs/CableRobot-v1", seed=-1)
