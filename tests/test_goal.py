"""Goal variants (vsenvs/goal.py): check_env, compute_reward / terminated / truncated, dynamics."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

import vsenvs
from controllers.geometry import exp_so3, pbvs_error, pose
from vsenvs.goal import batched_pbvs_error

GOAL_ENVS = {
    "vsenvs/IBVS3DGoal-v1": {"robot": "ideal"},
    "vsenvs/PBVSArmGoal-v1": {},
}


@pytest.mark.parametrize("env_id", GOAL_ENVS)
def test_goal_variant_passes_check_env_and_rewards_with_compute_reward(env_id):
    env = gym.make(env_id, **GOAL_ENVS[env_id])
    check_env(env.unwrapped, warn=False)
    assert env_id in vsenvs.ENV_IDS
    observation, _ = env.reset(seed=3)
    assert env.observation_space.contains(observation)
    unwrapped = env.unwrapped
    achieved, desired, rewards, infos = [], [], [], []
    for _ in range(4):
        observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
        achieved.append(observation["achieved_goal"])
        desired.append(observation["desired_goal"])
        rewards.append(reward)
        infos.append(info)
        assert not (terminated or truncated)
    batch = unwrapped.compute_reward(np.array(achieved), np.array(desired), np.array(infos))
    np.testing.assert_array_equal(batch, rewards)
    # The reward is the negative measured error of the task; relabelling a goal changes it.
    measured = np.linalg.norm(infos[-1]["error_measured"])
    scale = np.sqrt(unwrapped.n_points) if env_id.startswith("vsenvs/IBVS") else 1.0
    np.testing.assert_allclose(-rewards[-1], measured / scale, rtol=1e-5)
    assert unwrapped.compute_reward(achieved[-1], achieved[-1], {}) == pytest.approx(0, abs=1e-12)


def test_goal_variant_has_the_task_dynamics():
    """Same seed, same actions: the goal variant's info equals the task's."""
    task = gym.make("vsenvs/IBVS3D-v1", robot="ideal")
    goal = gym.make("vsenvs/IBVS3DGoal-v1", robot="ideal")
    observation, _ = task.reset(seed=5)
    goal_observation, _ = goal.reset(seed=5)
    np.testing.assert_array_equal(goal_observation["achieved_goal"], observation["features"])
    np.testing.assert_array_equal(goal_observation["desired_goal"], observation["target"])
    action = 0.3 * np.ones(6, dtype=np.float32)
    _, _, _, _, info = task.step(action)
    _, _, _, _, goal_info = goal.step(action)
    np.testing.assert_array_equal(goal_info["error_true"], info["error_true"])
    assert goal_info["is_success"] == info["is_success"]


def test_batched_pbvs_error_matches_pbvs_error():
    rng = np.random.default_rng(0)
    a, d = 0.4 * rng.normal(size=(2, 5, 6))
    expected = [
        pbvs_error(pose(exp_so3(x[3:]), x[:3]), pose(exp_so3(y[3:]), y[:3]))
        for x, y in zip(a, d, strict=True)
    ]
    np.testing.assert_allclose(batched_pbvs_error(a, d), expected, atol=1e-12)
    np.testing.assert_allclose(batched_pbvs_error(a[0], d[0]), expected[0], atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        batched_pbvs_error(a[:, :3], d[:, :3])


def near_goal(translation: float) -> dict:
    """IBVS3D kwargs: noise-free, starting ``translation`` m from the goal (2 mm tolerance)."""
    return {
        "robot": "ideal",
        "depth_noise": 0.0,
        "initial_rotation_deg": 0.01,
        "initial_translation": np.array([translation, 0.0, 0.0]),
    }


@pytest.mark.parametrize("translation", [0.0005, 0.05])
def test_compute_terminated_agrees_with_the_step(translation):
    """Measured without error, the goals' termination is the step's (success at 0.5 mm)."""
    env = gym.make("vsenvs/IBVS3DGoal-v1", **near_goal(translation))
    env.reset(seed=1)
    observation, _, terminated, truncated, info = env.step(np.zeros(6, dtype=np.float32))
    assert terminated == info["is_success"] == (translation < 0.002)
    goals = observation["achieved_goal"], observation["desired_goal"]
    assert env.unwrapped.compute_terminated(*goals, info) == terminated
    assert env.unwrapped.compute_truncated(*goals, info) == truncated


def test_compute_terminated_is_the_success_tolerance_over_a_batch():
    ibvs = gym.make("vsenvs/IBVS3DGoal-v1", **near_goal(0.05)).unwrapped
    desired = np.zeros((3, 18))
    achieved = desired.copy()
    achieved[:, 0] = np.sqrt(6) * ibvs.success_tolerance * np.array([0.9, 1.1, 0.0])
    np.testing.assert_array_equal(ibvs.compute_terminated(achieved, desired, None), [1, 0, 1])
    np.testing.assert_array_equal(ibvs.compute_truncated(achieved, desired, None), [0, 0, 0])
    kwargs = {**near_goal(0.05), "terminate_on_success": False}
    tracking = gym.make("vsenvs/IBVS3DGoal-v1", **kwargs).unwrapped
    assert not tracking.compute_terminated(achieved, desired, None).any()

    pbvs = gym.make("vsenvs/PBVSArmGoal-v1").unwrapped
    t_tol, r_tol = pbvs.tolerance
    desired = np.zeros((2, 2, 6))
    desired[0, :, 2] = 0.5  # the board 0.5 m ahead; row 1 at the camera, so y_t = 0 there
    achieved = desired.copy()
    achieved[0, :, 0] += np.array([0.9, 1.1]) * t_tol  # y_t only
    achieved[1, :, 4] += np.array([0.9, 1.1]) * r_tol  # y_r only
    reached = pbvs.compute_terminated(achieved, desired, None)
    np.testing.assert_array_equal(reached, [[True, False], [True, False]])
    assert pbvs.compute_truncated(achieved, desired, None).shape == (2, 2)
    with pytest.raises(ValueError, match="shape"):
        pbvs.compute_terminated(achieved[0], desired, None)
