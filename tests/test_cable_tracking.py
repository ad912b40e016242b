"""``vsenvs/CableRobotTracking-v1``: the cable regulation task plus a moving reference."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import controllers
from vsenvs.envs.cable_tracking import PATH_CENTRE
from vsenvs.robots.cable import edge_distances

ID = "vsenvs/CableRobotTracking-v1"


def test_the_reference_runs_around_its_circle_inside_the_region():
    env = gym.make(ID, position_noise=0.0, path_radius=0.05, path_period=10.0)
    _, info = env.reset(seed=0)
    references = [info["reference"]]
    for _ in range(100):  # one lap
        _, _, terminated, truncated, info = env.step(np.zeros(3))
        references.append(info["reference"])
        assert not (terminated or truncated)
    references = np.array(references)
    np.testing.assert_allclose(np.linalg.norm(references - PATH_CENTRE, axis=1), 0.05, atol=1e-12)
    np.testing.assert_allclose(references[:, 2], PATH_CENTRE[2], atol=1e-15)
    np.testing.assert_allclose(references[-1], references[0], atol=1e-12)  # closed
    steps = np.linalg.norm(np.diff(references, axis=0), axis=1)
    np.testing.assert_allclose(steps, 2 * 0.05 * np.sin(np.pi / 100), rtol=1e-9)  # uniform
    motors = env.unwrapped.plant.motors
    assert all(np.all(edge_distances(p, motors) > 0.03) for p in references)


def test_the_ball_starts_on_the_path_and_success_never_ends_the_episode():
    env = gym.make(ID, position_noise=0.0, success_tolerance=0.05)
    _, info = env.reset(seed=1)
    assert np.linalg.norm(info["error_true"]) < 1e-3  # settled 0.2 s on the path's first point
    for _ in range(5):
        _, _, terminated, _, info = env.step(np.zeros(3))
        assert info["is_success"] and not terminated


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"path_radius": 0.3}, "path_radius"),
        ({"path_radius": -0.01}, "path_radius"),
        ({"path_period": 0.0}, "path_period"),
        ({"terminate_on_success": True}, "terminate_on_success"),
        ({"p_ref": (0.5, 0.3)}, "p_ref"),
    ],
)
def test_bad_paths_are_errors_naming_the_kwarg(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make(ID, **kwargs).reset(seed=0)


def _settled_error(env: gym.Env, policy, seed: int) -> float:
    """Mean ``|e_true|`` after the first 30 s (the transient)."""
    observation, _ = env.reset(seed=seed)
    errors = []
    for _ in range(900):
        action = np.zeros(3) if policy is None else policy.predict(observation)[0]
        observation, _, terminated, truncated, info = env.step(action)
        errors.append(np.linalg.norm(info["error_true"]))
        assert not terminated
    return float(np.mean(errors[300:]))


@pytest.mark.slow
def test_cable_mfpt_tracks_better_than_standing_still_and_a_higher_gain_tracks_closer():
    env = gym.make(ID)
    still = _settled_error(env, None, 0)
    mfpt = _settled_error(env, controllers.CableMFPT.from_env(env), 0)
    faster = _settled_error(env, controllers.CableMFPT.from_env(env, gamma=800.0), 0)
    assert faster < 0.7 * mfpt < 0.7 * 0.8 * still  # measured: 19, 39 and 64 mm
