"""Closed loops of the PBVS controllers on the kinematic harness (docs/paper000.md §1.8, §1.9 test
10)."""

import gymnasium as gym
import numpy as np
import pytest
from pbvs_harness import (
    CAMERAS,
    RPY,
    SCENARIOS,
    XYZ,
    KinematicPBVS,
    hand_eye,
    random_error,
    run_loop,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from controllers import PBVS_ACTION_SCALE, PBVSMFPT, PBVSGradient
from controllers.geometry import adjoint, inverse

TAU = 0.15


def predicting(policy):
    """``y -> physical twist`` through ``predict`` (normalised action times action_scale),
    carrying the policy's per-env memory from step to step."""
    state = None

    def control(y):
        nonlocal state
        action, state = policy.predict(y, state)
        return action * policy.action_scale

    return control


def mfpt(name: str, **kwargs) -> tuple[PBVSMFPT, np.ndarray]:
    camera, rpy, xyz = SCENARIOS[name]
    return PBVSMFPT(RPY[rpy], XYZ[xyz], **kwargs), hand_eye(camera)


@pytest.mark.parametrize(
    ("name", "limit"),
    [
        ("MFPT-1", 20),
        ("MFPT-2", 35),
        ("MFPT-3", 90),
        ("MFPT-4", 35),
        ("MFPT-5", 35),
        ("MFPT-6", 90),
    ],
)
def test_mfpt_converges_monotonically_in_every_scenario(name, limit):
    policy, H = mfpt(name, eta=0.5)
    rng = np.random.default_rng(7)
    errors = [random_error(rng, 0.2, 0.35) for _ in range(2)] + [random_error(rng, 0.3, 0.5)]
    for E0 in errors:
        time, norms = run_loop(KinematicPBVS(H, E0, TAU), predicting(policy), max_time=limit)
        assert time is not None, f"{name} did not converge in {limit} s"
        assert np.all(np.diff(norms) <= 1e-12), f"{name}: |y_k| increased"


@pytest.mark.parametrize("camera", list(CAMERAS))
def test_gradient_law_converges(camera):
    H = hand_eye(camera)
    policy = PBVSGradient(H, rho=0.4)
    E0 = random_error(np.random.default_rng(8), 0.2, 0.35)
    time, norms = run_loop(KinematicPBVS(H, E0, TAU), predicting(policy), max_time=20)
    assert time is not None and time < 16
    assert np.all(np.diff(norms) <= 1e-12)
    # full information: the camera body twist is exactly -rho y
    y = np.random.default_rng(9).normal(size=6) * 0.1
    assert np.allclose(adjoint(inverse(H)) @ policy.command(y, None)[0], -0.4 * y)


def test_inverse_error_diverges():
    policy, H = mfpt("MFPT-1", action_scale=1e3)  # unsaturated, as in docs/paper000.md §1.4 item 3
    E0 = random_error(np.random.default_rng(10), 0.2, 0.35)
    harness = KinematicPBVS(H, E0, TAU, error="inverse")
    time, norms = run_loop(harness, predicting(policy), max_time=150 * TAU)
    assert time is None and norms[-1] > 100 * norms[0]


def test_too_high_gain_does_not_converge():
    policy, H = mfpt("MFPT-1", eta=25.0, action_scale=1e3)  # unsaturated, Remark 4
    E0 = random_error(np.random.default_rng(11), 0.2, 0.35)
    time, norms = run_loop(KinematicPBVS(H, E0, TAU), predicting(policy), max_time=150)
    assert time is None
    assert np.any(np.diff(norms) > 0)


def test_qp_backend_gives_the_same_actions():
    exact, H = mfpt("MFPT-2")
    piqp = PBVSMFPT(RPY["RPY-b"], XYZ["XYZ-a"], solver="piqp")
    harness = KinematicPBVS(H, random_error(np.random.default_rng(12), 0.2, 0.35), TAU)
    for _ in range(5):
        y = harness.observation()
        v = exact.command(y, None)[0]
        assert np.allclose(piqp.command(y, None)[0], v, atol=1e-6)
        harness.step(v)


def test_batched_predict_and_episode_start():
    policy, _ = mfpt("MFPT-1")
    ys = np.random.default_rng(13).normal(size=(4, 6)) * 0.2
    actions, state = policy.predict(ys)
    assert actions.shape == (4, 6) and actions.dtype == np.float32 and state is None  # static
    for y, a in zip(ys, actions, strict=True):
        assert np.allclose(policy.predict(y)[0], a)
    assert np.allclose(policy.predict(ys, state, episode_start=np.ones(4, bool))[0], actions)


def test_saturation_keeps_the_direction():
    policy, _ = mfpt("MFPT-1", eta=50.0)
    y = np.array([0.3, -0.2, 0.1, 0.4, 0.1, -0.3])
    raw = policy.command(y, None)[0] / PBVS_ACTION_SCALE
    action = policy.predict(y)[0]
    assert np.max(np.abs(raw)) > 1 and np.isclose(np.max(np.abs(action)), 1.0)
    assert np.allclose(action * np.max(np.abs(raw)), raw, atol=1e-6)


@pytest.mark.parametrize("observation", [np.zeros(5), np.zeros((2, 7)), [np.nan] * 6, [np.inf] * 6])
def test_bad_observations_raise(observation):
    policy, _ = mfpt("MFPT-1")
    with pytest.raises(ValueError, match="observation"):
        policy.predict(np.asarray(observation))


def test_constructor_rejects_bad_arguments():
    with pytest.raises(ValueError, match="v0"):
        PBVSMFPT((0.017, 70 * np.pi / 180), (0.001, 0.1))
    with pytest.raises(ValueError, match="eta"):
        PBVSMFPT(RPY["RPY-a"], XYZ["XYZ-a"], eta=0.0)
    with pytest.raises(ValueError, match="solver"):
        PBVSMFPT(RPY["RPY-a"], XYZ["XYZ-a"], solver="nonexistent")
    with pytest.raises(ValueError, match="lo > hi"):
        PBVSMFPT((0.5, 0.1), XYZ["XYZ-a"])
    with pytest.raises(ValueError, match="action_scale"):
        PBVSMFPT(RPY["RPY-a"], XYZ["XYZ-a"], action_scale=-1.0)
    with pytest.raises(ValueError, match="rigid"):
        PBVSGradient(np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match=r"hand_eye must have shape \(4, 4\)"):
        PBVSGradient(np.eye(3))
    with pytest.raises(ValueError, match="rho"):
        PBVSGradient(np.eye(4), rho=-1.0)


class HarnessEnv(gym.Env):
    """A tiny Gymnasium wrapper of the kinematic harness (MFPT-1 set-up), for SB3 tools."""

    def __init__(self, camera: str = "CAM-a") -> None:
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (6,), np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
        self.action_scale = PBVS_ACTION_SCALE
        self.control_period = TAU
        self.hand_eye = hand_eye(camera)
        self.hand_eye_bounds = (RPY["RPY-a"], XYZ["XYZ-a"])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.harness = KinematicPBVS(self.hand_eye, random_error(self.np_random, 0.2, 0.35), TAU)
        return self.harness.observation(), {"is_success": self.harness.converged()}

    def step(self, action):
        self.harness.step(np.clip(action, -1.0, 1.0) * self.action_scale)
        y = self.harness.observation()
        success = self.harness.converged()
        return y, -float(np.linalg.norm(y)), success, False, {"is_success": success}


@pytest.mark.parametrize("controller", [PBVSMFPT, PBVSGradient])
def test_evaluate_policy_on_a_gymnasium_wrapper(controller):
    env = Monitor(gym.wrappers.TimeLimit(HarnessEnv(), max_episode_steps=200))
    policy = controller.from_env(env)
    assert np.array_equal(policy.action_scale, PBVS_ACTION_SCALE)
    lengths = evaluate_policy(policy, env, n_eval_episodes=3, return_episode_rewards=True)[1]
    assert max(lengths) < 200  # every episode reached the tolerance before the time limit
    limit = {"max_episode_steps": 200}
    vec = make_vec_env(HarnessEnv, 2, 0, wrapper_class=gym.wrappers.TimeLimit, wrapper_kwargs=limit)
    _, lengths = evaluate_policy(
        controller.from_env(vec), vec, n_eval_episodes=4, return_episode_rewards=True
    )
    assert max(lengths) < 200


def test_from_env_needs_bounds_somewhere():
    env = HarnessEnv()
    del env.hand_eye_bounds
    with pytest.raises(ValueError, match="hand_eye_bounds"):
        PBVSMFPT.from_env(env)
    policy = PBVSMFPT.from_env(env, rpy_bounds=RPY["RPY-b"], xyz_bounds=XYZ["XYZ-a"], eta=2.0)
    assert policy.eta == 2.0


def test_the_controllers_default_action_scale_is_the_rigs():
    from vsenvs.envs.board import ACTION_SCALE

    assert np.array_equal(PBVS_ACTION_SCALE, ACTION_SCALE)
