"""IBVS2DArm-v1: the composition of the PBVS rig's parts with a classical 2-D IBVS task."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from env_contract import SECTIONS, PublicReads, assert_documented_defaults
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import vsenvs
from controllers import IBVS2DClassic
from controllers.geometry import exp_so3, pose
from vsenvs.camera import transform_points
from vsenvs.envs.ibvs2d_arm import IBVS2DArmEnv
from vsenvs.envs.pbvs_arm import PBVSArmEnv

ENV_ID = "vsenvs/IBVS2DArm-v1"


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
    np.testing.assert_allclose(base.hand_eye, gym.make("vsenvs/PBVSArm-v1").unwrapped.hand_eye)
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


#: Board poses in the camera (rotation vector, rad; translation, m), centred on the optical
#: axis: tilted through the camera plane (the corner rows at y = 0, 0.04, 0.08 m behind it,
#: those at 0.12-0.20 m in front: the plane at y = 0.097 m, away from every row, so no corner
#: is on it to rounding), a micron behind it, and 0.3 m behind it.
BOARD_BEHIND = {
    "through": ((1.2, 0.0, 0.0), (-0.16, -0.1, -0.09)),
    "just behind": ((0.0, 0.0, 0.0), (-0.16, -0.1, -1e-6)),
    "behind": ((0.0, 0.0, 0.0), (-0.16, -0.1, -0.3)),
}


@pytest.mark.parametrize("case", sorted(BOARD_BEHIND))
def test_corners_behind_the_camera_give_a_bounded_reward_and_finite_info(case):
    """A corner at or behind the camera plane has no pixel: the reward and ``error_true``
    were NaN; now every such corner is at ``pixel_error_bound``, the board is not detected,
    and the episode ends after ``max_lost_frames`` = 3 lost frames. The board is put there
    directly (the camera stays still under zero actions)."""
    env = gym.make(ENV_ID, disable_env_checker=True)
    base = env.unwrapped
    bound = base.pixel_error_bound
    env.reset(seed=0)
    rotation, translation = BOARD_BEHIND[case]
    T_c_o = pose(exp_so3(np.array(rotation)), np.array(translation))
    base.set_target_pose(base.sim.camera_pose("camera") @ T_c_o)
    for step in range(1, base.max_lost_frames + 2):
        observation, reward, terminated, _, info = env.step(np.zeros(6, np.float32))
        corners = transform_points(base.true_object_pose(), base.board.object_points())
        behind = corners[:, 2] <= 0.0
        assert behind.any() and (case != "through" or not behind.all())  # the case
        error = info["error_true"].reshape(-1, 2)
        assert np.all(np.isfinite(error)) and np.all(np.abs(error) <= bound)
        np.testing.assert_array_equal(np.abs(error[behind]), bound)
        assert reward == -bound == -info["pixel_error"] and not info["is_success"]
        assert env.observation_space.contains(observation) and not info["target_visible"]
        assert terminated == (step > base.max_lost_frames), step
