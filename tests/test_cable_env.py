"""``vsenvs/CableRobot-v1``: plant vs kinematics, sensors, API conformance, closed loops."""

import pickle
import re

import gymnasium as gym
import numpy as np
import pytest
from env_contract import SECTIONS, PublicReads, assert_documented_defaults
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import vsenvs  # noqa: F401  (registers the IDs)
from benchmarks.cable import ideal_loop
from controllers import CableMFPT
from vsenvs.envs import cable_robot
from vsenvs.envs.cable_robot import PT, CableRobotEnv
from vsenvs.robots.cable import PAPER_MOTORS, check_motor_frame, position, region_violation

ENV_ID = "vsenvs/CableRobot-v1"
CENTRE = np.append(PAPER_MOTORS[:, :2].mean(axis=0), 0.35)  # m, far from every edge


def run(env: gym.Env, controller: CableMFPT, seed: int = 0) -> tuple[np.ndarray, dict]:
    """One episode; returns the true ball centres (reset included) and the last info."""
    obs, info = env.reset(seed=seed)
    path = [info["position"]]
    terminated = truncated = False
    while not (terminated or truncated):
        action, _ = controller.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        path.append(info["position"])
    return np.array(path), info


def first_within(path: np.ndarray, axis: int, tol: float = 0.01) -> int:
    return int(np.argmax(np.abs(path[:, axis] - PT[axis]) < tol))


# -- the plant ---------------------------------------------------------------------------------
def test_settled_ball_is_the_trilateration_of_the_commanded_lengths() -> None:
    """Five small random moves from points well inside the region, then one period with the
    motors still: the ball hangs where the commanded lengths put it. The case (the commanded
    lengths' point 2 cm inside the region) is checked on those lengths, which are exact."""
    rng = np.random.default_rng(0)
    for offset in ([0.0, 0.0, 0.0], [0.05, -0.03, 0.05], [-0.04, 0.04, -0.05]):
        env = gym.make(ENV_ID, p_start=CENTRE + offset, position_noise=0.0)
        env.reset(seed=0)
        for _ in range(5):
            env.step(rng.uniform(-0.3, 0.3, 3).astype(np.float32))
        *_, info = env.step(np.zeros(3, dtype=np.float32))  # motors still: the ball settles
        expected = position(info["cable_lengths"], PAPER_MOTORS)
        assert region_violation(expected, PAPER_MOTORS, margin=0.02) is None  # the case
        assert not info["left_region"] and not np.any(info["slack"])
        assert np.linalg.norm(info["position"] - expected) < 1e-3


def test_motor_angles_unwind_cables_at_the_pulley_radii() -> None:
    radii = np.array([0.008, 0.010, 0.012])
    env = gym.make(ENV_ID, pulley_radii=radii)
    _, info0 = env.reset(seed=0)
    action = np.array([0.5, -0.25, 0.1], dtype=np.float32)
    *_, info = env.step(action)
    dtheta = action * env.unwrapped.action_scale * env.unwrapped.control_period
    np.testing.assert_allclose(info["motor_angles"], dtheta, rtol=1e-6)
    np.testing.assert_allclose(info["cable_lengths"] - info0["cable_lengths"], radii * dtheta)


def test_a_slack_cable_is_detected_and_ends_the_episode() -> None:
    env = gym.make(ENV_ID)
    _, info = env.reset(seed=0)
    assert not np.any(info["slack"]) and not info["left_region"]
    terminated, steps = False, 0
    while not terminated:
        *_, terminated, _, info = env.step(np.array([0.0, 0.0, 1.0], dtype=np.float32))
        steps += 1
    assert steps < 60
    assert info["slack"][2] and not info["slack"][:2].any()
    assert info["left_region"] and "slack" in info["region_violation"]


def test_stepper_motors_quantise_the_commanded_angle_exactly() -> None:
    """200 steps/rev: every angle is a whole step, within half a step of the summed commands
    (no accumulation), and the cables follow the stepped angle."""
    radii = np.array([0.008, 0.010, 0.012])
    env = gym.make(ENV_ID, pulley_radii=radii, motor_steps_per_rev=200, p_start=CENTRE)
    _, info0 = env.reset(seed=0)
    step, per_action = 2 * np.pi / 200, env.unwrapped.action_scale * env.unwrapped.control_period
    rng, commanded = np.random.default_rng(1), np.zeros(3)
    for _ in range(30):
        action = rng.uniform(-0.02, 0.02, 3).astype(np.float32)  # 0.2 rad: a few steps, not whole
        *_, info = env.step(action)
        commanded += action * per_action
        angles = info["motor_angles"]
        np.testing.assert_allclose(angles / step, np.round(angles / step), rtol=0, atol=1e-9)
        np.testing.assert_allclose(info["commanded_motor_angles"], commanded, rtol=0, atol=1e-12)
        assert np.all(np.abs(angles - commanded) <= step / 2 + 1e-12)
        expected = info0["cable_lengths"] + radii * angles
        np.testing.assert_allclose(info["cable_lengths"], expected, rtol=0, atol=1e-12)
    assert np.any(np.abs(angles - commanded) > 1e-3)  # the steps are really there
    ideal = gym.make(ENV_ID, p_start=CENTRE)
    ideal.reset(seed=0)
    *_, info = ideal.step(np.array([0.013, 0.0, 0.0], dtype=np.float32))
    assert info["motor_angles"][0] / step % 1 > 0.01  # ideal motors: any angle


def test_leaving_the_region_names_the_edge_and_the_slack_cable() -> None:
    """r gamma = 8 from (0.5, 0.4, 0.3) to (0.3, 0.25, 0.55): the commanded lengths cross edge
    CA, where cable B would have to push."""
    env = gym.make(ENV_ID, p_start=np.array([0.5, 0.4, 0.3]), p_ref=np.array([0.3, 0.25, 0.55]))
    _, info = env.reset(seed=0)
    assert (info["violation_edge"], info["violation_cable"], info["region_violation"]) == (
        "",
        "",
        "",
    )
    _, info = run(env, CableMFPT.from_env(env, gamma=800.0))
    assert info["left_region"] and "slack" in info["region_violation"]
    assert (info["violation_edge"], info["violation_cable"]) == ("CA", "B")


# -- sensors -----------------------------------------------------------------------------------
def test_rgbd_detector_finds_the_ball_over_the_workspace() -> None:
    env = gym.make(ENV_ID, sensor="rgbd", p_start="random", p_ref="random")
    errors = []
    for seed in range(8):
        _, info = env.reset(seed=seed)
        assert info["target_visible"]
        errors.append(np.linalg.norm(info["error_measured"] - info["error_true"]))
    assert max(errors) < 5e-3, errors


def test_rgbd_reports_not_found_out_of_view_and_terminates() -> None:
    away = ((1.737, 0.286, 0.225), (2.5, 0.286, 0.225))  # looking away from the rig
    env = gym.make(ENV_ID, sensor="rgbd", camera_pose=away, max_lost_frames=2)
    obs, info = env.reset(seed=0)
    assert not info["target_visible"]
    np.testing.assert_array_equal(obs, np.zeros(3))  # no measurement yet: no motion
    *_, terminated, _, info = env.step(np.zeros(3, dtype=np.float32))
    assert not terminated and not info["target_visible"]
    *_, terminated, _, info = env.step(np.zeros(3, dtype=np.float32))
    assert terminated and not info["is_success"]


def test_position_sensor_noise_is_the_kwarg() -> None:
    env = gym.make(ENV_ID, position_noise=0.002)
    env.reset(seed=0)
    diffs = []
    for _ in range(200):
        *_, info = env.step(np.zeros(3, dtype=np.float32))
        diffs.append(info["error_measured"] - info["error_true"])
    assert np.std(diffs) == pytest.approx(0.002, rel=0.15)


# -- API conformance ---------------------------------------------------------------------------
@pytest.mark.filterwarnings("error")  # any checker warning fails the test
@pytest.mark.parametrize("sensor", ["position", "rgbd"])
def test_checkers_without_warnings(sensor) -> None:
    env = gym.make(ENV_ID, sensor=sensor, render_mode="rgb_array", render_size=(64, 48))
    gym_check_env(env.unwrapped, skip_render_check=False)
    sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_render_modes() -> None:
    rgb = gym.make(ENV_ID, render_mode="rgb_array", render_size=(320, 240))
    rgb.reset(seed=0)
    frame = rgb.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8 and frame.std() > 0
    depth = gym.make(ENV_ID, render_mode="depth_array", render_size=(320, 240))
    depth.reset(seed=0)
    assert depth.render().shape == (240, 320)


def test_determinism_and_seeds() -> None:
    kwargs = {"p_start": "random", "p_ref": "random", "motors": "random", "pulley_radii": "random"}
    env = gym.make(ENV_ID, **kwargs)
    actions = np.random.default_rng(0).uniform(-0.2, 0.2, (5, 3)).astype(np.float32)

    def episode(seed: int) -> np.ndarray:
        obs, info = env.reset(seed=seed)
        check_motor_frame(info["motors"])
        out = [obs, info["motors"].ravel(), info["pulley_radii"]]
        out += [env.step(a)[0] for a in actions]
        return np.concatenate(out)

    np.testing.assert_array_equal(episode(3), episode(3))
    assert not np.allclose(episode(3), episode(4))


def test_async_vector_env_and_from_env() -> None:
    envs = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="async")
    try:
        controller = CableMFPT.from_env(envs, gamma=200.0)
        assert controller.control_period == 0.1
        obs, _ = envs.reset(seed=[0, 1])
        for _ in range(3):
            action, _ = controller.predict(obs)
            obs, reward, *_ = envs.step(action)
        assert obs.shape == (2, 3) and reward.shape == (2,)
    finally:
        envs.close()


def test_from_env_reads_only_public_attributes() -> None:
    spy = PublicReads(gym.make(ENV_ID, pulley_radii=np.array([0.008, 0.010, 0.012])))
    controller = CableMFPT.from_env(spy, gamma=150.0)
    assert spy.read == {"action_scale", "control_period"}
    assert controller.gamma == 150.0 and controller.control_period == 0.1
    np.testing.assert_array_equal(controller.action_scale, spy.env.action_scale)


def test_pickling_preserves_the_episode() -> None:
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    env.step(np.array([0.1, 0.2, -0.1], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    action = np.array([-0.3, 0.1, 0.2], dtype=np.float32)
    np.testing.assert_array_equal(env.step(action)[0], clone.step(action)[0])


def test_docstring_sections_and_arguments_match_the_signature() -> None:
    headings = re.findall(r"^\s*## (.+)$", CableRobotEnv.__doc__, re.MULTILINE)
    assert headings == list(SECTIONS)
    assert_documented_defaults(CableRobotEnv, vars(cable_robot))


# -- bad input ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "action", [np.zeros(2), np.array([0.0, np.nan, 0.0]), np.array([np.inf, 0.0, 0.0])]
)
def test_bad_actions_raise(action) -> None:
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(action)


def test_out_of_range_actions_are_clipped_and_flagged() -> None:
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    *_, info = env.step(np.array([2.0, 0.0, 0.0], dtype=np.float32))
    assert info["action_clipped"] and info["saturated"]


@pytest.mark.parametrize("name", ["p_ref", "p_start"])
@pytest.mark.parametrize("point", [(0.9, 0.3, 0.2), (0.4, 0.3, 0.7), (0.3, 0.05, 0.2)])
def test_a_fixed_point_outside_the_valid_region_raises_at_construction(name, point) -> None:
    """With fixed motors the region is known at construction (it was checked only at reset)."""
    with pytest.raises(ValueError, match=f"{name} .* outside the valid region"):
        gym.make(ENV_ID, **{name: np.array(point)})


def test_with_random_motors_a_fixed_point_is_checked_at_reset() -> None:
    env = gym.make(ENV_ID, motors="random", p_ref=np.array([0.4, 0.3, 0.9]))
    with pytest.raises(ValueError, match="p_ref .* outside the valid region"):
        env.reset(seed=0)


def test_motors_that_leave_the_default_start_outside_are_named() -> None:
    with pytest.raises(ValueError, match="p_start .* outside the valid region of the motors"):
        gym.make(ENV_ID, motors=2.0 * PAPER_MOTORS)


@pytest.mark.parametrize(
    "pose",
    [
        ((0.5, 0.3, 1.5), (0.5, 0.3, 1.5)),  # looks at itself (was a NaN camera frame)
        ((0.5, 0.3, 1.5), (0.5, 0.3, 0.2)),  # straight down
        ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),  # the fuzz's case: a numpy message about a 4x4 pose
        ((1e300, 0.0, 0.0), (0.45, 0.30, 0.30)),  # overflows the view direction
    ],
)
def test_a_camera_pose_without_a_view_direction_is_named(pose) -> None:
    with pytest.raises(ValueError, match="camera_pose"):
        gym.make(ENV_ID, camera_pose=pose)


def test_an_action_scale_that_overflows_the_cables_is_named() -> None:
    """1e300 rad/s made NaN cable lengths and an unnamed error inside the plant."""
    with pytest.raises(ValueError, match="action_scale"):
        gym.make(ENV_ID, action_scale=1e300)


@pytest.mark.parametrize(
    ("entry", "value", "name"),
    [
        ((2, 2), 0.7, "equal heights"),
        ((1, 0), 0.8, "x_A = x_B"),
        ((2, 1), -0.1, "y_B < y_C"),
        ((2, 1), 0.8, "y_C < y_A"),
        ((2, 0), 1.5, "x_C < x_A"),
    ],
)
def test_broken_motor_frame_raises_naming_the_assumption(entry, value, name) -> None:
    motors = PAPER_MOTORS.copy()
    motors[entry] = value
    with pytest.raises(ValueError, match=name):
        gym.make(ENV_ID, motors=motors)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"sensor": "lidar"},
        {"motors": "paper"},
        {"pulley_radii": np.array([0.01, 0.0, 0.01])},
        {"p_start": np.array([0.5, np.nan, 0.3])},
        {"p_ref": np.zeros(2)},
        {"position_noise": -1e-3},
        {"motor_steps_per_rev": 0},
    ],
)
def test_bad_kwargs_raise(kwargs) -> None:
    with pytest.raises(ValueError):
        gym.make(ENV_ID, **kwargs)
    with pytest.raises(TypeError, match="motor_steps_per_rev"):
        gym.make(ENV_ID, motor_steps_per_rev=200.0)


def test_random_frames_and_points_keep_the_assumptions() -> None:
    """``"random"`` draws keep docs/paper001.md §2.3's frame and start/target ``region_margin``
    inside."""
    kwargs = {"p_start": "random", "p_ref": "random", "motors": "random", "pulley_radii": "random"}
    env = gym.make(ENV_ID, **kwargs).unwrapped
    for seed in range(10):
        _, info = env.reset(seed=seed)
        motors = check_motor_frame(info["motors"])
        for p in (info["position"], env.p_ref):
            assert region_violation(p, motors, margin=env.region_margin) is None
            assert 0.10 <= p[2] <= motors[0, 2] - 0.10 + 1e-3
        assert np.all((info["pulley_radii"] >= 0.008) & (info["pulley_radii"] <= 0.012))


# -- closed loops (docs/paper001.md §2.6)
# ------------------------------------------------------------------
def test_p0_to_pt_position_sensor_with_the_paper_elbow() -> None:
    """r gamma = 2 with 1 mm noise: docs/paper001.md §2.6 measures 496-511 steps in the idealised
    loop."""
    env = gym.make(ENV_ID)
    path, info = run(env, CableMFPT.from_env(env, gamma=200.0))
    assert info["is_success"] and np.linalg.norm(info["error_true"]) < 0.01
    assert len(path) - 1 < 600
    y, x, z = (first_within(path, axis) for axis in (1, 0, 2))
    assert y < x < z  # y first, then x, then z descends: the "elbow" of Fig. 5


def test_p0_to_pt_rgbd_sensor() -> None:
    """r gamma = 4 through the rendered sensor (the idealised loop: 214 steps)."""
    env = gym.make(ENV_ID, sensor="rgbd")
    path, info = run(env, CableMFPT.from_env(env, gamma=400.0))
    assert info["is_success"] and len(path) - 1 < 300
    y, x, z = (first_within(path, axis) for axis in (1, 0, 2))
    assert y < x < z


def test_p0_to_pt_with_unequal_radii() -> None:
    """docs/paper001.md §2.6: radii (8, 10, 12) mm at r gamma ~ 2, 325 steps idealised (without
    noise)."""
    env = gym.make(ENV_ID, pulley_radii=np.array([0.008, 0.010, 0.012]), position_noise=0.0)
    path, info = run(env, CableMFPT.from_env(env, gamma=200.0))
    assert info["is_success"] and abs(len(path) - 1 - 325) < 15
    assert np.all(np.diff(np.linalg.norm(path - PT, axis=1)) <= 2e-4)


def test_random_start_target_pairs_and_radii() -> None:
    """Random pairs and radii: the env succeeds exactly where the idealised loop does.

    The law does not keep the projection inside the triangle: for some pairs near an edge the
    idealised loop itself leaves it (about 5 % of pairs at the 3 cm margin); there the env must
    end the episode with ``left_region``.
    """
    kwargs = {"p_start": "random", "p_ref": "random", "pulley_radii": "random"}
    env = gym.make(ENV_ID, max_episode_steps=3000, **kwargs)
    controller = CableMFPT.from_env(env, gamma=200.0)
    successes = 0
    for seed in range(7):
        _, info = env.reset(seed=seed)
        start, target, radii = info["position"], env.unwrapped.p_ref, info["pulley_radii"]
        _, last = run(env, controller, seed=seed)
        expected = ideal_loop(200.0, radii, start, target, max_steps=3000)[1]
        assert last["is_success"] == expected, (seed, last["region_violation"])
        assert last["left_region"] != expected
        successes += expected
    assert successes >= 5
