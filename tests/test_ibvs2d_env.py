"""IBVS2DArm-v0: the composition of the PBVS rig's parts with a classical 2-D IBVS task."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from env_contract import SECTIONS, PublicReads, assert_documented_defaults
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import vsenvs
from controllers import IBVS2DClassic
from vsenvs.camera import transform_points
from vsenvs.envs.ibvs2d_arm import IBVS2DArmEnv
from vsenvs.envs.pbvs_arm import PBVSArmEnv

ENV_ID = "vsenvs/IBVS2DArm-v0"


def _episode(env, policy, seed: int) -> tuple[dict, int]:
    observation, info = env.reset(seed=seed)
    steps, done = 0, False
    while not done and steps < 500:
        action, _ = policy.predict(observation)
        observation, _, terminated, truncated, info = env.step(action)
        steps, done = steps + 1, terminated or truncated
    return info, steps


def test_registered_with_its_contract():
    assert ENV_ID in vsenvs.ENV_IDS
    env = gym.make(ENV_ID)
    observation, info = env.reset(seed=0)
    n = env.unwrapped.n_points
    assert n == 54
    assert {k: v.shape for k, v in observation.items()} == {
        "features": (2 * n,),
        "target": (2 * n,),
        "depths": (n,),
    }
    assert env.observation_space.contains(observation)
    assert info["pixel_error"] > 0.5 and not info["is_success"]


@pytest.mark.parametrize("sensor", ["keypoints", "image"])
def test_checkers_pass(sensor):
    env = gym.make(ENV_ID, sensor=sensor)
    gym_check_env(env.unwrapped)
    sb3_check_env(env.unwrapped, warn=True)


def test_docstring_sections_and_defaults():
    for section in SECTIONS:
        assert f"## {section}" in IBVS2DArmEnv.__doc__
    assert_documented_defaults(IBVS2DArmEnv, {})


def test_the_target_is_what_the_sensor_reports_at_the_goal():
    for error in (0.0, 0.03):
        env = gym.make(ENV_ID, noise_px=0.0, intrinsics_error=error).unwrapped
        env.reset(seed=0)
        features = env._features(env._pixels(env.T_cstar_o), env.T_cstar_o)
        np.testing.assert_allclose(features[: 2 * env.n_points], env.target, atol=1e-15)
        np.testing.assert_allclose(features[2 * env.n_points :], 0.5, atol=1e-9)  # Z* = 0.5 m


@pytest.mark.parametrize("seed", range(8))
def test_classic_ibvs_with_current_depths_converges_to_half_a_pixel(seed):
    env = gym.make(ENV_ID)
    policy = IBVS2DClassic.from_env(env)  # the default depth choice: "current"
    info, steps = _episode(env, policy, seed)
    assert info["is_success"] and info["pixel_error"] < 0.5, (seed, info["pixel_error"])
    assert steps < 150


@pytest.mark.parametrize("depth", ["desired", "mean"])
def test_other_depth_choices_converge(depth):
    env = gym.make(ENV_ID)
    info, _ = _episode(env, IBVS2DClassic.from_env(env, gain=1.0, depth=depth), 3)
    assert info["is_success"]


def test_from_env_reads_only_public_attributes():
    env = gym.make(ENV_ID)
    proxy = PublicReads(env)
    IBVS2DClassic.from_env(proxy, depth="mean")
    assert proxy.read <= {"action_scale", "n_points", "target_depths"}


def test_the_camera_is_servoed_and_the_hand_eye_is_known():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    base = env.unwrapped
    assert base.plant.site == "camera"
    np.testing.assert_allclose(base.hand_eye, gym.make("vsenvs/PBVSArm-v0").unwrapped.hand_eye)
    assert not isinstance(base, PBVSArmEnv)  # a composition of the same parts, not a subclass


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"hand_eye": "random"}, ValueError),
        ({"success_tolerance": 0.0}, ValueError),
        ({"terminate_on_success": "False"}, TypeError),
        ({"sensor": "lidar"}, ValueError),
        ({"max_lost_frames": 2.5}, TypeError),
        ({"render_size": (0, 0)}, ValueError),
        ({"image_size": (640.5, 480)}, ValueError),
    ],
)
def test_bad_kwargs_raise_naming_them(kwargs, error):
    (name,) = kwargs
    with pytest.raises(error, match=name):
        gym.make(ENV_ID, **kwargs)


def test_corners_behind_the_camera_give_a_bounded_reward_and_finite_info():
    """control_period=1.5 with random actions turns the board behind the camera by step 3:
    the reward and ``error_true`` were NaN; now they are at ``pixel_error_bound``."""
    env = gym.make(ENV_ID, control_period=1.5, disable_env_checker=True)
    bound = env.unwrapped.pixel_error_bound
    observation, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    rewards = []
    for _ in range(4):
        action = rng.uniform(-1.0, 1.0, 6).astype(np.float32)
        observation, reward, terminated, _, info = env.step(action)
        rewards.append(reward)
        assert env.observation_space.contains(observation)
        assert np.all(np.isfinite(info["error_true"])) and np.all(abs(info["error_true"]) <= bound)
    corners = transform_points(
        env.unwrapped.true_object_pose(), env.unwrapped.board.object_points()
    )
    assert np.any(corners[:, 2] <= 0.0)  # the case: some corner is behind the camera
    assert rewards[-1] == -bound and terminated  # lost for more than max_lost_frames = 3
    assert np.all(np.isfinite(rewards)) and min(rewards) >= -bound
