"""The 3-D IBVS environments (issue 5 acceptance 2-6): API checkers, the Figs. 8-9 campaign on
the ideal device, the iiwa with both sensors, tracking, bad input."""

from __future__ import annotations

import pickle
import re

import gymnasium as gym
import numpy as np
import pytest
from env_contract import SECTIONS, PublicReads, assert_documented_defaults
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

import vsenvs
from benchmarks.ibvs import GRASP_START, IIWA_STARTS
from controllers import IBVSClassic, IBVSLyapunovGain
from vsenvs.envs import ibvs3d, ibvs3d_tracking
from vsenvs.envs.ibvs3d import IBVS3DEnv
from vsenvs.envs.ibvs3d_tracking import IBVS3DTrackingEnv
from vsenvs.envs.target_motion import human_like_motion

IDS = ["vsenvs/IBVS3D-v1", "vsenvs/IBVS3DTracking-v1"]
THETAS = (180, 179, 170, 160, 150, 140, 120)
CAMPAIGN = {"robot": "ideal", "check_visibility": False, "initial_translation": (0.3, 0, 0)}


def rollout(env, policy, max_steps=10_000):
    """Play one episode from the current state; returns the list of step infos."""
    obs, info = env.reset()
    infos, done, state = [info], False, None
    while not done and len(infos) <= max_steps:
        action, state = policy.predict(obs, state)
        obs, _, terminated, truncated, info = env.step(action)
        infos.append(info)
        done = terminated or truncated
    return infos


def run(env_id="vsenvs/IBVS3D-v1", seed=0, policy=None, **kwargs):
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    policy = policy or IBVSLyapunovGain.from_env(env)
    infos = rollout(env, policy)
    env.close()
    return infos


def first_success_time(infos, period=0.05):
    return next((k * period for k, i in enumerate(infos) if i["is_success"]), np.inf)


# -- 2. checkers, determinism, vector envs, pickling ---------------------------------------------
def test_registered():
    assert set(IDS) <= set(vsenvs.ENV_IDS)


@pytest.mark.filterwarnings("error")  # any checker warning fails the test
@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize(("robot", "sensor"), [("ideal", "points"), ("iiwa7", "rgbd")])
def test_gymnasium_and_sb3_checkers_without_warnings(env_id, robot, sensor):
    kwargs = {"robot": robot, "sensor": sensor, "render_mode": "rgb_array", "render_size": (64, 48)}
    env = gym.make(env_id, **kwargs)
    gym_check_env(env.unwrapped, skip_render_check=False)
    sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_render_modes_and_close_twice():
    for mode in ("rgb_array", "depth_array"):
        env = gym.make("vsenvs/IBVS3D-v1", robot="ideal", render_mode=mode, render_size=(64, 48))
        env.reset(seed=0)
        frame = env.render()
        assert frame.shape[:2] == (48, 64)
        env.close()
        env.close()


@pytest.mark.parametrize("robot", ["ideal", "iiwa7"])
def test_seeded_rollouts_are_identical_and_seeds_differ(robot):
    def trace(seed):
        env = gym.make("vsenvs/IBVS3D-v1", robot=robot)
        obs, _ = env.reset(seed=seed)
        out = [obs["features"]]
        rng = np.random.default_rng(0)
        for _ in range(5):
            obs, *_ = env.step(rng.uniform(-0.3, 0.3, 6).astype(np.float32))
            out.append(obs["features"])
        return np.array(out)

    assert np.array_equal(trace(1), trace(1))
    assert not np.allclose(trace(1), trace(2))


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("robot", ["ideal", "iiwa7"])
def test_the_error_is_that_of_the_current_true_features(env_id, robot):
    """The true features computed once per step (for the sensor and the error) are those of
    the poses after the step: the camera moved and, in tracking, the object too."""
    env = gym.make(env_id, robot=robot, depth_noise=0.0)
    base = env.unwrapped
    obs, info = env.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(15):
        s = base.true_features()
        np.testing.assert_array_equal(info["error_true"], (s - base.target_features).ravel())
        np.testing.assert_array_equal(obs["features"], s.ravel().astype(np.float32))
        obs, _, terminated, _, info = env.step(rng.uniform(-0.3, 0.3, 6).astype(np.float32))
        if terminated:
            break


def test_async_vector_env_and_pickling():
    envs = gym.make_vec("vsenvs/IBVS3D-v1", num_envs=2, vectorization_mode="async", robot="ideal")
    obs, _ = envs.reset(seed=0)
    policy = IBVSLyapunovGain.from_env(envs)
    for _ in range(3):
        action, _ = policy.predict(obs)
        obs, *_ = envs.step(action)
    assert obs["features"].shape == (2, 18)
    envs.close()

    env = gym.make("vsenvs/IBVS3D-v1", robot="iiwa7").unwrapped
    env.reset(seed=3)
    clone = pickle.loads(pickle.dumps(env))
    action = np.array([0.2, -0.1, 0.1, 0.05, 0.1, -0.2], dtype=np.float32)
    a, b = env.step(action), clone.step(action)
    assert np.array_equal(a[0]["features"], b[0]["features"])


@pytest.mark.parametrize("law", [IBVSLyapunovGain, IBVSClassic])
def test_from_env_reads_only_public_attributes(law):
    spy = PublicReads(gym.make("vsenvs/IBVS3D-v1", robot="ideal", target_features="rectangle"))
    policy = law.from_env(spy)
    assert spy.read == {"action_scale", "control_period", "observation_space"}
    assert policy.n_points == 4 and policy.control_period == 0.05


def test_policies_through_wrappers_and_evaluate_policy():
    env = gym.make("vsenvs/IBVS3D-v1", robot="ideal")
    vec = DummyVecEnv([lambda: env])
    policy = IBVSLyapunovGain.from_env(vec)
    assert policy.control_period == 0.05 and np.allclose(policy.action_scale[3:], 0.75)
    successes = []

    def callback(local, _globals):
        if local["done"]:
            successes.append(local["info"]["is_success"])

    evaluate_policy(policy, vec, n_eval_episodes=3, callback=callback, warn=False)
    assert successes == [True, True, True]


def test_docstrings_match_the_signatures():
    headings = re.findall(r"^\s*## (.+)$", IBVS3DEnv.__doc__, re.MULTILINE)
    assert headings == list(SECTIONS)
    assert_documented_defaults(IBVS3DEnv, vars(ibvs3d))
    assert_documented_defaults(
        IBVS3DTrackingEnv, {**vars(ibvs3d), **vars(ibvs3d_tracking)}, inherited=IBVS3DEnv
    )


# -- 3. the Figs. 8-9 campaign on the ideal device -----------------------------------------------
@pytest.mark.parametrize("axis", ["ra", "rb", "rab"])
def test_campaign_on_the_ideal_device(axis):
    times = {}
    for theta in THETAS:
        infos = run(initial_axis=axis, initial_rotation_deg=theta, **CAMPAIGN)
        times[theta] = first_success_time(infos)
        for info in infos[1:]:
            v_max, w_max = info["velocity_limits"]
            assert not info["saturated"]
            assert np.linalg.norm(info["twist"][:3]) <= v_max * (1 + 1e-6)
            assert np.linalg.norm(info["twist"][3:]) <= w_max * (1 + 1e-6)
    assert all(t <= 30.0 for t in times.values()), times
    assert all(times[a] > times[b] for a, b in zip(THETAS, THETAS[1:], strict=False)), times


@pytest.mark.parametrize("axis", ["ra", "rb", "rab"])
def test_noise_free_campaign_decreases_strictly(axis):
    for theta in (179, 150, 120):
        infos = run(initial_axis=axis, initial_rotation_deg=theta, depth_noise=0.0, **CAMPAIGN)
        errors = [np.linalg.norm(i["error_true"]) for i in infos]
        assert infos[-1]["is_success"]
        assert np.all(np.diff(errors) < 0), (axis, theta)


def test_classical_law_saturated_keeps_the_limits():
    env = gym.make("vsenvs/IBVS3D-v1", initial_axis="ra", initial_rotation_deg=150, **CAMPAIGN)
    obs, _ = env.reset(seed=0)
    fast = IBVSClassic.from_env(env, gain=10.0)
    v_max, w_max = obs["velocity_limits"]
    nu, _ = fast.command(obs, None)  # the unsaturated law asks for more than the limits
    assert np.linalg.norm(nu[:3]) > v_max or np.linalg.norm(nu[3:]) > w_max
    infos = rollout(env, IBVSClassic.from_env(env, gain=10.0, saturate=True))
    assert not any(i["saturated"] for i in infos[1:]) and infos[-1]["is_success"]


# -- 4. the iiwa 7 --------------------------------------------------------------------------------


def _assert_iiwa_run(infos):
    assert infos[-1]["is_success"], infos[-1]["e_M_true"]
    for info in infos[1:]:
        assert info["joint_speed"] <= 1.0 + 1e-9
        assert info["joint_speed_scale"] == 1.0  # the Cartesian limits kept every joint below
        assert not info["saturated"] and not info["at_joint_limit"]


@pytest.mark.parametrize("sensor", ["points", "rgbd"])
@pytest.mark.parametrize("start", IIWA_STARTS)
def test_iiwa_converges_under_the_joint_speed_limit(start, sensor):
    """Five starts (theta0 <= 120 deg) with each sensor; every marker seen with ``rgbd``."""
    start = dict(start)
    infos = run(robot="iiwa7", sensor=sensor, seed=start.pop("seed", 0), **start)
    assert all(i["target_visible"] for i in infos)
    _assert_iiwa_run(infos)


def test_iiwa_limits_come_from_the_jacobian():
    env = gym.make("vsenvs/IBVS3D-v1", robot="iiwa7")
    obs, _ = env.reset(seed=0)
    v_max, w_max = obs["velocity_limits"]
    assert 0 < v_max < 0.1 and 0 < w_max < 0.75
    assert np.isclose(w_max / v_max, 7.5, rtol=1e-5)
    svd = gym.make("vsenvs/IBVS3D-v1", robot="iiwa7", velocity_limit_rule="svd")
    obs_svd, _ = svd.reset(seed=0)
    assert not np.allclose(obs_svd["velocity_limits"], obs["velocity_limits"])


@pytest.mark.parametrize("start", [{"seed": s} for s in range(4)] + list(IIWA_STARTS[3:]))
def test_joint_rule_never_needs_servo_scaling(start):
    """Random and large-rotation starts: the servo never slows a joint under ``"joint"``."""
    start = dict(start)
    infos = run(robot="iiwa7", velocity_limit_rule="joint", seed=start.pop("seed", 0), **start)
    _assert_iiwa_run(infos)


def test_joint_rule_at_the_grasp_start_is_fast_and_within_the_joint_limit():
    """§V-C start: no servo scaling, settling no slower than ``"nominal"``, at most half
    ``"svd"``'s time; ``"paper"`` warns at construction."""
    times = {}
    for rule in ("nominal", "joint", "svd"):
        infos = run(robot="iiwa7", velocity_limit_rule=rule, **GRASP_START)
        _assert_iiwa_run(infos)
        times[rule] = first_success_time(infos)
    assert times["joint"] <= times["nominal"] and times["joint"] <= times["svd"] / 2, times
    with pytest.warns(UserWarning, match="joint-speed limit"):
        gym.make("vsenvs/IBVS3D-v1", robot="iiwa7", velocity_limit_rule="paper")


def test_paper_landing_from_env():
    env = gym.make("vsenvs/IBVS3D-v1", robot="ideal", max_linear_speed=0.2)
    law = IBVSLyapunovGain.from_env(env, landing="paper", max_acceleration=5.0)
    assert law.e_H == pytest.approx(3 * 0.2**2 / 10) and law.mu == pytest.approx(0.25 / 6**0.5)
    default = IBVSLyapunovGain.from_env(env)
    assert (default.e_H, default.mu) == (0.005, 0.25 / 6**0.5)
    with pytest.raises(ValueError, match="landing"):
        IBVSLyapunovGain.from_env(env, max_acceleration=5.0)
    with pytest.raises(ValueError, match="e_H"):
        IBVSLyapunovGain.from_env(env, landing="paper", e_H=0.004)


# -- 5. tracking ---------------------------------------------------------------------------------
def test_human_like_motion_is_the_sum_of_its_cosine_segments():
    """Against the script summed segment by segment, with scipy's rotation-vector map."""
    from scipy.spatial.transform import Rotation

    from vsenvs.envs.target_motion import _SCRIPT

    centre, (a_t, a_r), speed = np.array([0.01, -0.02, 0.4]), (0.08, 0.3), 1.5
    for t in np.linspace(0.0, 45.0 / speed, 301):
        translation, rotation = np.zeros(3), np.zeros(3)
        for start, duration, dp, dr in _SCRIPT:
            x = min(max((t * speed - start) / duration, 0.0), 1.0)
            phase = 0.5 * (1.0 - np.cos(np.pi * x))
            translation += phase * a_t * np.array(dp)
            rotation += phase * a_r * np.array(dr)
        R = Rotation.from_rotvec(rotation).as_matrix()
        M = human_like_motion(t, centre, (a_t, a_r), speed)
        np.testing.assert_allclose(M[:3, :3], R, atol=1e-14)
        np.testing.assert_allclose(M[:3, 3], centre - R @ centre + translation, atol=1e-14)
        np.testing.assert_array_equal(M[3], [0, 0, 0, 1])


@pytest.mark.parametrize("robot", ["ideal", "iiwa7"])
def test_tracking_error_bounded_and_recovers(robot):
    infos = run("vsenvs/IBVS3DTracking-v1", robot=robot)
    assert len(infos) == 961  # success never ends the episode
    e_M = np.array([i["e_M_true"] for i in infos])
    t = np.arange(len(e_M)) * 0.05
    centre = np.zeros(3)
    moving = np.array(
        [
            not np.allclose(human_like_motion(a, centre), human_like_motion(a + 0.05, centre))
            for a in t
        ]
    )
    assert moving.any() and np.max(e_M) < 0.1  # bounded by the motion amplitude
    # every motion stops, then the error returns below 2 mm before the next one starts
    ends = np.flatnonzero(moving[:-1] & ~moving[1:])
    starts = np.flatnonzero(~moving[:-1] & moving[1:])
    for end in ends:
        following = starts[starts > end]
        stop = following[0] if len(following) else len(e_M) - 1
        assert np.min(e_M[end : stop + 1]) < 0.002, t[end]
    assert np.max(e_M[moving]) > 0.003  # the motion is a real disturbance


# -- 6. bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "action", [np.full(6, np.nan), np.array([0, 0, np.inf, 0, 0, 0]), np.zeros(5)]
)
def test_bad_actions_raise(action):
    env = gym.make("vsenvs/IBVS3D-v1", robot="ideal")
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(action)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"robot": "ur5"},
        {"sensor": "lidar"},
        {"target_features": np.zeros((2, 3))},
        {"target_features": "triangle"},
        {"initial_axis": "rz"},
        {"initial_axis": (0, 0, 0)},
        {"initial_rotation_deg": 270},
        {"depth_noise": -0.1},
        {"min_visible_points": 2},
        {"max_linear_speed": 0.0},
    ],
)
def test_bad_kwargs_raise(kwargs):
    with pytest.raises(ValueError):
        gym.make("vsenvs/IBVS3D-v1", **{"robot": "ideal", **kwargs})


@pytest.mark.parametrize("name", ["max_linear_speed", "max_angular_speed"])
def test_speeds_above_their_bound_are_named(name):
    """1e300 m/s or rad/s gave Gymnasium's float32 Box error instead of naming the kwarg."""
    with pytest.raises(ValueError, match=name):
        gym.make("vsenvs/IBVS3D-v1", robot="ideal", **{name: 1e300})
    gym.make("vsenvs/IBVS3D-v1", robot="ideal", **{name: 10.0}).close()  # the bound itself


def test_a_start_no_draw_can_reach_is_named_at_reset():
    """Was a RuntimeError: no iiwa start 10 m behind the goal along the optical axis."""
    env = gym.make("vsenvs/IBVS3DTracking-v1", initial_translation=(0.0, 0.0, 10.0))
    with pytest.raises(ValueError, match="initial_translation"):
        env.reset(seed=0)


@pytest.mark.parametrize(("min_visible", "ends"), [(None, True), (4, False)])
def test_points_out_of_view_are_flagged_and_too_few_end_the_episode(min_visible, ends):
    """p0 = (0.2, 0, 0) m pushes two of the six points past the image's right edge."""
    env = gym.make(
        "vsenvs/IBVS3D-v1",
        robot="ideal",
        initial_rotation_deg=0.0,
        initial_axis="ra",
        initial_translation=(0.2, 0.0, 0.0),
        min_visible_points=min_visible,
    )
    obs, info = env.reset(seed=0)
    s = env.unwrapped.true_features()
    K = env.unwrapped.camera
    u = K.fx * s[:, 0] / s[:, 2] + K.cx  # pinhole, Eq. (2); v stays inside for this start
    np.testing.assert_array_equal(info["visible"], u < K.width - 0.5)  # pixel-centre edge
    assert info["visible"].sum() == 4 and not info["target_visible"]
    _, _, terminated, _, info = env.step(np.zeros(6, dtype=np.float32))
    assert terminated == ends and not info["is_success"]


@pytest.mark.parametrize("sensor", ["points", "rgbd"])
def test_points_out_of_view_end_the_episode(sensor):
    env = gym.make(
        "vsenvs/IBVS3D-v1",
        robot="ideal",
        sensor=sensor,
        initial_rotation_deg=180,
        initial_axis="ra",
        initial_translation=(0.0, 0.0, 0.0),
    )
    obs, info = env.reset(seed=0)
    assert not info["target_visible"] and not np.any(info["visible"])
    assert np.all(np.isfinite(obs["features"]))
    _, _, terminated, truncated, info = env.step(np.zeros(6, dtype=np.float32))
    assert terminated and not truncated
    assert not info["target_visible"] and not info["is_success"]
