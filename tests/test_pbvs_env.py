"""PBVSArm-v1 / PBVSArmTracking-v1 (issue 3, acceptance 3-7): API, closed loops, bad input."""

import logging
import pickle
import re
import warnings

import cv2
import gymnasium as gym
import numpy as np
import pytest
from env_contract import SECTIONS, PublicReads, assert_documented_defaults
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

import vsenvs
from controllers import PBVSMFPT, PBVSGradient, nonsingularity
from controllers.geometry import euler_xyz, inverse, log_so3, pose
from vsenvs.envs import pbvs_arm, pbvs_tracking
from vsenvs.envs.pbvs_arm import (
    RPY_BOUNDS,
    SCENARIOS,
    XYZ_BOUNDS,
    PBVSArmEnv,
    hand_eye_transform,
)
from vsenvs.envs.pbvs_tracking import PBVSArmTrackingEnv
from vsenvs.sensors import checkerboard

IDS = ["vsenvs/PBVSArm-v1", "vsenvs/PBVSArmTracking-v1"]
MFPT1 = (RPY_BOUNDS["RPY-a"], XYZ_BOUNDS["XYZ-a"])


def _scenario(name: str) -> dict:
    camera, rpy, xyz = SCENARIOS[name]
    return {"hand_eye": camera, "hand_eye_bounds": (RPY_BOUNDS[rpy], XYZ_BOUNDS[xyz])}


def _rollout(env, policy, seed, max_steps=1000):
    """Run ``policy`` from ``reset(seed)``; returns (success, steps, ||y_true|| list, last info)."""
    obs, info = env.reset(seed=seed)
    state, norms = None, [np.linalg.norm(info["error_true"])]
    for k in range(max_steps):
        action, state = policy.predict(obs, state, episode_start=np.array([k == 0]))
        obs, _, terminated, truncated, info = env.step(action)
        norms.append(np.linalg.norm(info["error_true"]))
        if terminated or truncated:
            break
    return info["is_success"], k + 1, norms, info


def test_registered_and_cam_a_matches_the_printed_matrix():
    assert set(IDS) <= set(vsenvs.ENV_IDS)
    printed = [[0.95987, -0.08662, 0.26673], [0.1134, 0.98977, -0.086627]]
    printed += [[-0.25650, 0.11339, 0.95987]]
    H = hand_eye_transform(0.03, 0.07, 0.03, 0.09, 0.27, 0.09)
    np.testing.assert_allclose(H[:3, :3], printed, atol=2e-5)


@pytest.mark.parametrize("env_id", IDS)
def test_checkers_pass_without_warnings(env_id):
    """Every warning of either checker is an error (the render check included: it makes the
    env in each render mode through ``env.spec``)."""
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
    env.close()
    env.close()


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [(IDS[0], {}), (IDS[1], {"target_speed": (0.01, 0.02), "displacement_rate": 2.0})],
)
def test_seeded_rollouts_repeat_and_seeds_differ(env_id, kwargs):
    """Same seed, same episode -- also on an env that has already run one (no state leaks
    from episode to episode: the hidden H, the target motion and its clock)."""
    env = gym.make(env_id, hand_eye="random", **kwargs)

    def trace(seed):
        obs, info = env.reset(seed=seed)
        out = [obs, env.unwrapped.hand_eye.ravel(), env.unwrapped.T_world_board.ravel()]
        for action in np.linspace(-0.2, 0.2, 24).reshape(4, 6):
            obs, reward, *_ = env.step(action.astype(np.float32))
            out += [obs, [reward], env.unwrapped.T_world_board.ravel()]
        return np.concatenate([np.ravel(x) for x in out])

    first = trace(3)
    np.testing.assert_array_equal(trace(3), first)
    assert not np.allclose(trace(4), first)
    env.close()


@pytest.mark.parametrize("cls", [PBVSArmEnv, PBVSArmTrackingEnv])
def test_docstring_has_the_gymnasium_sections_and_its_defaults_match_the_signature(cls):
    headings = re.findall(r"^\s*## (.+)$", cls.__doc__, re.MULTILINE)
    assert [h for h in headings if h in SECTIONS] == list(SECTIONS)  # PBVSArmEnv adds "Info"
    inherited = PBVSArmEnv if cls is PBVSArmTrackingEnv else None
    assert_documented_defaults(cls, {**vars(pbvs_arm), **vars(pbvs_tracking)}, inherited)


def test_async_vector_env_pickling_and_render_modes():
    envs = gym.make_vec("vsenvs/PBVSArm-v1", num_envs=2, vectorization_mode="async")
    obs, _ = envs.reset(seed=0)
    obs, rewards, *_ = envs.step(np.zeros((2, 6), np.float32))
    assert obs.shape == (2, 6) and rewards.shape == (2,)
    envs.close()
    env = gym.make("vsenvs/PBVSArm-v1", render_mode="rgb_array").unwrapped
    env.reset(seed=5)
    clone = pickle.loads(pickle.dumps(env))
    action = np.full(6, 0.1, np.float32)
    np.testing.assert_array_equal(env.step(action)[0], clone.step(action)[0])
    frame = clone.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 5
    assert env.metadata["render_fps"] == pytest.approx(1 / env.control_period)
    depth = gym.make("vsenvs/PBVSArm-v1", render_mode="depth_array").unwrapped
    depth.reset(seed=0)
    assert depth.render().shape == (480, 640) and np.all(depth.render() > 0)
    for e in (env, clone, depth):
        e.close()
        e.close()


def test_start_state_and_info():
    env = gym.make("vsenvs/PBVSArm-v1").unwrapped
    obs, info = env.reset(seed=1)
    assert info["translation_error"] == pytest.approx(0.2, abs=1e-6)
    assert info["rotation_error"] == pytest.approx(0.35, abs=1e-6)
    assert info["target_visible"] and not info["is_success"] and not info["action_clipped"]
    assert np.linalg.norm(obs - info["error_true"]) < 0.03  # PnP noise of 0.3 px keypoints
    # The camera is mounted at the hidden H on the flange; the observation never holds it.
    T = env.sim.site_pose("flange") @ env.hand_eye
    np.testing.assert_allclose(env.sim.camera_pose("camera"), T, atol=1e-12)
    _, _, _, _, info = env.step(np.array([2.0, 0, 0, 0, 0, 0], np.float32))
    assert info["action_clipped"]
    assert info["servo_tracking_error"][0] < 1e-4 and not info["saturated"]


def test_a_frame_computes_the_true_pose_once_and_it_is_fresh_outside_frames():
    env = gym.make("vsenvs/PBVSArm-v1")
    base = env.unwrapped
    env.reset(seed=0)
    computed, board_in_camera = [], base._board_in_camera
    base._board_in_camera = lambda: computed.append(1) or board_in_camera()
    _, _, _, _, info = env.step(np.full(6, 0.5, dtype=np.float32))
    assert len(computed) == 1  # the keypoint sensor and the true error share it
    np.testing.assert_array_equal(info["error_true"], base.true_error())
    before = base.true_object_pose()
    base.arm.set_configuration(base.arm.q + 0.01)  # moved outside a step: nothing is held
    after = base.true_object_pose()
    np.testing.assert_array_equal(
        after, inverse(base.sim.camera_pose("camera")) @ base.T_world_board
    )
    assert not np.allclose(after, before) and len(computed) == 4
    env.close()


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_mfpt_reaches_the_tolerance_in_every_table1_scenario(scenario):
    env = gym.make("vsenvs/PBVSArm-v1", **_scenario(scenario))
    policy = PBVSMFPT.from_env(env, eta=0.5)
    for seed in range(3):
        success, steps, norms, info = _rollout(env, policy, seed)
        assert success, (seed, steps, norms[-1])
        assert info["translation_error"] < 1e-3 and info["rotation_error"] < 1e-2
        # docs/paper000.md §1.8 idealised loop: at most 82 s; the servo and PnP noise add a little.
        assert steps * env.unwrapped.control_period < 100.0
    env.close()


@pytest.mark.parametrize("camera", ["CAM-a", "CAM-b"])
def test_gradient_law_reaches_the_tolerance(camera):
    env = gym.make("vsenvs/PBVSArm-v1", hand_eye=camera)
    env.reset(seed=0)
    policy = PBVSGradient.from_env(env, rho=0.4)
    for seed in range(3):
        success, steps, _, _ = _rollout(env, policy, seed)
        assert success and steps * 0.15 < 25.0


def test_evaluate_policy_with_a_success_rate_callback():
    env = Monitor(gym.make("vsenvs/PBVSArm-v1", **_scenario("MFPT-1")))
    successes = []

    def callback(local_vars, _globals):
        if local_vars["done"]:
            successes.append(local_vars["info"]["is_success"])

    for policy in (PBVSMFPT.from_env(env, eta=0.5), None):
        if policy is None:
            env.reset(seed=0)
            policy = PBVSGradient.from_env(env)
        successes.clear()
        evaluate_policy(policy, env, n_eval_episodes=3, callback=callback)
        assert successes == [True, True, True]


def test_rendered_sensor_episode_reaches_the_tolerance_and_loses_a_board_out_of_view():
    env = gym.make(
        "vsenvs/PBVSArm-v1",
        sensor="image",
        image_size=(640, 480),
        max_lost_frames=1,
        **_scenario("MFPT-1"),
    )
    success, steps, _, info = _rollout(env, PBVSMFPT.from_env(env, eta=0.5), seed=0, max_steps=200)
    assert success and info["target_visible"], (steps, info["translation_error"])
    # Half the board leaves the rendered frame: no chessboard is found, y is held, then the
    # episode ends.
    base = env.unwrapped
    y_last = info["error_measured"]
    base.set_target_pose(base.T_world_board @ pose(np.eye(3), [0.45, 0.0, 0.0]))
    results = [env.step(np.zeros(6, np.float32)) for _ in range(2)]
    assert [r[2] for r in results] == [False, True]
    assert not any(r[4]["target_visible"] for r in results)
    np.testing.assert_array_equal(results[-1][4]["error_measured"], y_last)
    env.close()


def test_tracking_error_returns_below_tolerance_after_each_displacement():
    """Displacements on success only (``displacement_rate=0``): after the start and after each
    of three displacements the true error is within the 1 mm / 1 mrad tolerance again before
    Remark 1's decay ``|y0| exp(-eta mu0^2 t)`` reaches half of it (``|y| <= 1e-3`` meets both:
    ``|t_E| = |R_E^T t_E|``), ``|y0|`` the error just after the start or the displacement."""
    env = gym.make("vsenvs/PBVSArmTracking-v1", displacement_rate=0.0, **_scenario("MFPT-1"))
    policy = PBVSMFPT.from_env(env, eta=0.5)
    base = env.unwrapped
    assert base.tolerance == (0.001, 0.001)
    rate = policy.eta * nonsingularity(*base.hand_eye_bounds)[1] ** 2  # Remark 1 (1/s)

    def steps_to_tolerance(y0: np.ndarray) -> float:
        return np.log(np.linalg.norm(y0) / 0.5e-3) / (rate * base.control_period)

    obs, info = env.reset(seed=2)
    state, since, bound, returns = None, 0, steps_to_tolerance(info["error_true"]), []
    while len(returns) < 4:  # the start's, then three displacements'
        action, state = policy.predict(obs, state)
        obs, _, terminated, _, info = env.step(action)
        assert not terminated
        since += 1
        if info["target_moved"]:  # on the success of the step before: the error jumps
            since, bound = 0, steps_to_tolerance(info["error_true"])
        elif info["is_success"]:
            returns.append(since)
        assert since <= bound, (returns, since, bound)


def test_tracking_a_moving_target_stays_in_the_prop3_ball():
    env = gym.make(
        "vsenvs/PBVSArmTracking-v1",
        target_speed=(0.005, 0.01),
        displacement_rate=0.0,
        displace_on_success=False,
        **_scenario("MFPT-1"),
    )
    policy = PBVSMFPT.from_env(env, eta=0.5)
    base = env.unwrapped
    mu0 = nonsingularity(*base.hand_eye_bounds)[1]  # Remark 5 for the controller's bounds
    rate = policy.eta * mu0**2  # Remark 1's guaranteed decay rate of |y| (1/s)
    radius = base.target_error_rate / rate  # Prop. 3's ball
    obs, info = env.reset(seed=1)
    y0 = np.linalg.norm(info["error_true"])
    state, settled = None, []
    for k in range(1, 501):
        action, state = policy.predict(obs, state)
        obs, _, terminated, _, info = env.step(action)
        assert not terminated
        t, norm = k * base.control_period, np.linalg.norm(info["error_true"])
        # Comparison lemma: |y(t)| <= |y0| exp(-rate t) + radius (1 - exp(-rate t)).
        assert norm <= y0 * np.exp(-rate * t) + radius, (t, norm)
        if y0 * np.exp(-rate * t) < 0.1 * radius:  # the transient bound has decayed
            settled.append(norm)
    assert len(settled) > 100 and max(settled) < radius
    assert np.ptp(settled) > 0  # the target really moves


def test_bad_actions_raise_and_a_lost_board_ends_the_episode():
    env = gym.make("vsenvs/PBVSArm-v1", max_lost_frames=2)
    env.reset(seed=0)
    for bad in (np.full(6, np.nan), np.array([np.inf, 0, 0, 0, 0, 0]), np.zeros(5)):
        with pytest.raises(ValueError):
            env.step(bad)
    base = env.unwrapped
    base.set_target_pose(base.T_world_board @ pose(np.eye(3), [2.0, 0.0, 0.0]))
    results = [env.step(np.zeros(6, np.float32)) for _ in range(3)]
    assert [r[2] for r in results] == [False, False, True]
    assert results[-1][4]["target_visible"] is False and results[0][4]["lost_frames"] == 1
    np.testing.assert_array_equal(results[0][0], results[-1][0])  # the last valid y is held


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"hand_eye": "CAM-z"}, "hand_eye"),
        ({"hand_eye": (0.03, 0.07, np.nan, 0.1, 0.2, 0.1)}, "hand_eye"),
        ({"hand_eye": (0.03, 0.07)}, "hand_eye"),
        ({"hand_eye": None}, "hand_eye"),
        ({"hand_eye": np.eye(4)}, "hand_eye"),
        ({"hand_eye_bounds": "RPY-b"}, "hand_eye_bounds"),
        ({"hand_eye_bounds": ((0.5, 0.1), (0.0, 0.1))}, "hand_eye_bounds"),
        ({"hand_eye_bounds": ((0.0, 2.0), (0.0, 0.1))}, "hand_eye_bounds"),
        ({"sensor": "lidar"}, "sensor"),
        ({"control_period": 0.0}, "control_period"),
        ({"error_coordinates": "quaternion"}, "error_coordinates"),
        ({"error_coordinates": 1}, "error_coordinates"),
    ],
)
def test_invalid_construction_raises(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        gym.make("vsenvs/PBVSArm-v1", **kwargs)


def test_from_env_reads_only_public_attributes():
    env = gym.make("vsenvs/PBVSArm-v1", **_scenario("MFPT-4"))
    env.reset(seed=0)
    spy = PublicReads(env)  # refuses private attributes, records the public ones read
    policy = PBVSMFPT.from_env(spy, eta=0.5)
    assert spy.read == {"action_scale", "control_period", "hand_eye_bounds", "error_coordinates"}
    np.testing.assert_allclose(policy.factors.t.min(0), XYZ_BOUNDS["XYZ-b"][0])
    np.testing.assert_allclose(policy.factors.t.max(0), XYZ_BOUNDS["XYZ-b"][1])
    spy.read.clear()
    gradient = PBVSGradient.from_env(spy)  # full information: the true H is declared
    assert spy.read == {"action_scale", "control_period", "hand_eye"}
    np.testing.assert_array_equal(gradient.hand_eye, env.unwrapped.hand_eye)


def test_from_env_warns_when_the_gain_is_too_high_for_the_period(caplog):
    env = gym.make("vsenvs/PBVSArm-v1", **_scenario("MFPT-1"))
    with caplog.at_level(logging.WARNING, logger="controllers.pbvs"):
        PBVSMFPT.from_env(env, eta=6.0)  # eta tau = 0.9: fine
        PBVSGradient.from_env(env, rho=0.4)
        assert not caplog.records
        PBVSMFPT.from_env(env, eta=20.0)  # eta tau = 3: Remark 4
        PBVSGradient.from_env(env, rho=10.0)
    assert ["Remark 4" in r.getMessage() for r in caplog.records] == [True, True]


def test_hand_eye_outside_the_bounds_warns():
    with pytest.warns(UserWarning, match="outside hand_eye_bounds"):
        gym.make("vsenvs/PBVSArm-v1", hand_eye="CAM-b", hand_eye_bounds=MFPT1)


def test_euler_coordinates_observe_the_paper_error_and_converge_with_mfpt():
    """``error_coordinates="euler"``: y = (t_E, XYZ-Euler(R_E)) (Eq. (15)); MFPT with the same
    polytope reaches the tolerance (docs/paper000.md §1.8's euler column); the default is log."""
    env = gym.make("vsenvs/PBVSArm-v1", error_coordinates="euler", **_scenario("MFPT-1"))
    obs, info = env.reset(seed=0)
    base = env.unwrapped
    E = base.T_cstar_o @ inverse(base.true_object_pose())
    np.testing.assert_allclose(info["error_true"], [*E[:3, 3], *euler_xyz(E[:3, :3])], atol=1e-12)
    assert info["rotation_error"] == pytest.approx(np.linalg.norm(log_so3(E[:3, :3])), abs=1e-12)
    policy = PBVSMFPT.from_env(env, eta=0.5)
    assert policy.error_coordinates == "euler" and policy.guaranteed_rate is None
    success, steps, _, _ = _rollout(env, policy, seed=0)
    assert success and steps * 0.15 < 25.0
    with pytest.raises(ValueError, match="error_coordinates"):
        PBVSMFPT.from_env(env, error_coordinates="log")
    log_env = gym.make("vsenvs/PBVSArm-v1", **_scenario("MFPT-1"))
    assert log_env.unwrapped.error_coordinates == "log"
    assert PBVSMFPT.from_env(log_env).error_coordinates == "log"


def test_gradient_calibration_error_is_drawn_from_the_seed():
    env = gym.make("vsenvs/PBVSArm-v1")
    obs, _ = env.reset(seed=0)
    H = env.unwrapped.hand_eye
    exact = PBVSGradient.from_env(env, rho=0.4, hand_eye_error=(0.0, 0.0), seed=9)
    today = PBVSGradient(H, rho=0.4, action_scale=env.unwrapped.action_scale)
    np.testing.assert_array_equal(exact.hand_eye, H)
    np.testing.assert_array_equal(exact.predict(obs)[0], today.predict(obs)[0])
    error = (np.radians(10.0), 0.005)
    a = PBVSGradient.from_env(env, hand_eye_error=error, seed=3).hand_eye
    b = PBVSGradient.from_env(env, hand_eye_error=error, seed=3).hand_eye
    c = PBVSGradient.from_env(env, hand_eye_error=error, seed=4).hand_eye
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    rng = np.random.default_rng(3)  # the axis, then the direction
    axis, direction = rng.normal(size=(2, 3))
    rotation = a[:3, :3] @ H[:3, :3].T
    np.testing.assert_allclose(
        log_so3(H[:3, :3].T @ a[:3, :3]), error[0] * axis / np.linalg.norm(axis), atol=1e-12
    )
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(
        a[:3, 3] - H[:3, 3], error[1] * direction / np.linalg.norm(direction), atol=1e-15
    )


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"hand_eye_error": (-0.1, 0.0)}, ValueError),
        ({"hand_eye_error": (4.0, 0.0)}, ValueError),
        ({"hand_eye_error": (0.1, -0.01)}, ValueError),
        ({"hand_eye_error": (0.1,)}, ValueError),
        ({"hand_eye_error": "0.1"}, TypeError),
        ({"seed": 1.5}, TypeError),
        ({"seed": -1}, ValueError),
    ],
)
def test_gradient_calibration_error_arguments_are_validated(kwargs, error):
    env = gym.make("vsenvs/PBVSArm-v1")
    with pytest.raises(error, match="hand_eye_error|seed"):
        PBVSGradient.from_env(env, **kwargs)


def test_rendered_sensor_episodes_repeat():
    """The image search starts near the previous frame's corners: that state is reset with
    the episode (same seed, same episode after another one)."""
    env = gym.make("vsenvs/PBVSArm-v1", sensor="image", image_size=(640, 480))

    def trace(seed):
        out = [env.reset(seed=seed)[0]]
        for action in np.linspace(-0.2, 0.2, 18).reshape(3, 6):
            out.append(env.step(action.astype(np.float32))[0])
        return np.concatenate(out)

    first = trace(3)
    assert not np.allclose(trace(4), first)
    np.testing.assert_array_equal(trace(3), first)
    env.close()


def _record_frames_and_searches(monkeypatch, base) -> tuple[list, list]:
    """Every frame the sensor renders, and the shape of every image the board is searched in."""
    frames, shapes = [], []
    render, find = base.sim.render, cv2.findChessboardCorners

    def rendering(*args):
        frames.append(render(*args))
        return frames[-1]

    def searching(image, *args, **kwargs):
        shapes.append(image.shape)
        return find(image, *args, **kwargs)

    monkeypatch.setattr(base.sim, "render", rendering)
    monkeypatch.setattr(cv2, "findChessboardCorners", searching)
    return frames, shapes


def test_rendered_tracking_detects_what_the_whole_image_search_does(monkeypatch):
    """At the default 1280x1024, on every frame of random-action episodes at the action bound,
    a board pushed partly out of view until the episode ends and the next episode, the
    tracked search (around the previous corners, the whole image where it misses) finds the
    board exactly where the whole-image search of the same frame does, at the same corners
    (0.01 px; the refinement stops at 1e-3 px); each episode's first frame is searched whole."""
    env = gym.make("vsenvs/PBVSArm-v1", sensor="image")
    base = env.unwrapped
    assert (base.camera.width, base.camera.height) == (1280, 1024)
    frames, shapes = _record_frames_and_searches(monkeypatch, base)
    rng = np.random.default_rng(5)
    env.reset(seed=5)
    found, lost, starts, gaps, pushed = 0, 0, 1, [], False
    for k in range(30):
        tracked = base.board_camera._last
        whole = checkerboard.detect_corners(frames[-1], base.board)
        assert (tracked is None) == (whole is None)
        if whole is None:
            lost += 1
        else:
            found += 1
            gaps.append(np.abs(tracked - whole).max())
        if k == 14:  # 0.25 m aside: the board's far side leaves the image
            base.set_target_pose(base.T_world_board @ pose(np.eye(3), [0.25, 0.0, 0.0]))
            pushed = True
        action = np.zeros(6) if pushed else rng.uniform(-1, 1, 6)
        _, _, terminated, truncated, _ = env.step(action.astype(np.float32))
        if terminated or truncated:
            shapes.clear()
            env.reset()
            starts, pushed = starts + 1, False
            assert shapes == [(1024, 1280)]  # a new episode: the whole image, first
    assert found >= 15 and lost >= 4 and starts >= 2 and max(gaps) < 0.01
    env.close()


def test_a_board_jumping_out_of_the_search_region_is_found_in_the_whole_image(monkeypatch):
    """The search region around the last corners misses a board set 0.3 m aside, still in
    view (fovy 90 deg: the region is narrower than the image); the whole-image search finds
    it, at the corners it finds alone."""
    env = gym.make("vsenvs/PBVSArm-v1", sensor="image", fovy_deg=90.0)
    base = env.unwrapped
    env.reset(seed=0)
    frames, shapes = _record_frames_and_searches(monkeypatch, base)
    near = base.board_camera._last
    x0, y0, x1, y1 = checkerboard._search_region(near, base.board, (1024, 1280))
    assert (x1 - x0) * (y1 - y0) < 0.8 * 1280 * 1024
    T_world_camera = base.sim.camera_pose(base.board_camera.name)

    def corners_after(aside):  # the true corners of the board moved ``aside`` (m, board x, y)
        T_world_board = base.T_world_board @ pose(np.eye(3), [*aside, 0.0])
        T_c_o = inverse(T_world_camera) @ T_world_board
        return checkerboard.keypoint_corners(T_c_o, base.camera, base.board), T_world_board

    for aside in ([0.3, 0.0], [-0.3, 0.0], [0.0, 0.3], [0.0, -0.3]):
        pixels, T_world_board = corners_after(aside)
        if pixels is not None and np.any((pixels < (x0, y0)) | (pixels >= (x1, y1))):
            break
    else:
        raise AssertionError("no 0.3 m jump leaves the search region in view")
    base.set_target_pose(T_world_board)
    info = env.step(np.zeros(6, np.float32))[4]
    u, v = base.board_camera._last.T
    assert np.any((u < x0) | (u >= x1) | (v < y0) | (v >= y1)) and info["target_visible"]
    assert shapes == [(y1 - y0, x1 - x0), (1024, 1280)]
    whole = checkerboard.detect_corners(frames[-1], base.board)
    assert np.abs(base.board_camera._last - whole).max() < 0.01
    np.testing.assert_allclose(info["error_measured"], info["error_true"], atol=2e-3)
    env.close()


def test_a_displacement_with_the_camera_turned_from_the_board_is_skipped_not_an_error():
    """With the board out of view (a policy can turn the camera away), no displacement brings it
    back into full view: the step goes on without one (``target_moved`` False) where it was a
    ValueError that ended the run."""
    env = gym.make("vsenvs/PBVSArmTracking-v1")
    base = env.unwrapped
    env.reset(seed=0)
    T_c_world = inverse(base.sim.camera_pose("camera"))
    away = base.T_world_board @ pose(np.eye(3), [0.6, 0.0, 0.0])  # 0.6 m along the board
    base.set_target_pose(away)
    base.disturbance._anchor = away
    assert not base.fully_visible(T_c_world @ away)  # the case
    for _ in range(base.max_lost_frames):
        base.succeeded = True  # a displacement is drawn on success (displace_on_success)
        _, _, terminated, _, info = env.step(np.zeros(6, np.float32))
        assert not info["target_moved"] and not terminated
