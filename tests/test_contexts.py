"""Contexts on every task (vsenvs/contexts.py, docs/contexts.md): the contract grid over the
catalog's IDs, and the classical laws on drawn ``"test"`` plants."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import vsenvs  # noqa: F401  (registers the IDs)
from controllers import PBVSMFPT, CableMFPT, IBVSLyapunovGain
from controllers.geometry import inverse
from vsenvs.catalog import DECLARATIONS
from vsenvs.contexts import SHELL, ContextSpace, Feature
from vsenvs.envs.board import CAMERA
from vsenvs.envs.cable_robot import CableRobotEnv
from vsenvs.envs.ibvs2d_arm import IBVS2DArmEnv
from vsenvs.envs.ibvs3d import IBVS3DEnv
from vsenvs.envs.pbvs_arm import HAND_EYE_FEATURES, PBVSArmEnv, hand_eye_transform

IDS = list(DECLARATIONS)
GOAL_IDS = [i for i in IDS if DECLARATIONS[i].kind == "goal"]
#: The full-information baseline: told the true hand-eye pose (the sample), by design.
PRIVILEGED = ("controllers:PBVSGradient.from_env",)


def _context(env_id: str, seed: int, **kwargs) -> dict[str, float]:
    env = gym.make(env_id, **kwargs)
    _, info = env.reset(seed=seed)
    env.close()
    return info["context"]


def _other_settings(env_id: str) -> dict:
    """Sensor, noise and dropout settings unlike the registered defaults."""
    declaration = DECLARATIONS[env_id]
    speed = declaration.task.speed
    return {**declaration.noise_off, "dropout": 0.5, **(speed[-1][0] if speed else {})}


# -- the features themselves --------------------------------------------------------------------
def test_a_one_point_feature_is_fixed_and_a_default_is_clipped_into_its_range():
    space = ContextSpace(
        (Feature("a", "m", 0.2, 0.2, 0.2, "test"), Feature.around("b", "m", 5.0, 0.0, 1.0, "test"))
    )
    assert space.nominal() == {"a": 0.2, "b": 1.0}
    rng = np.random.default_rng(0)
    for distribution in ("train", "test", "extrapolate"):
        assert space.sample(distribution, rng)["a"] == 0.2
    np.testing.assert_array_equal(space.normalise({"a": 0.2, "b": 3.0}), [0.0, 1.0])


@pytest.mark.parametrize("env_id", IDS)
def test_every_task_has_features_with_units_sources_and_defaults_of_its_kwargs(env_id):
    env = gym.make(env_id).unwrapped
    space = env.context_space
    assert space.features and all(f.unit and f.source for f in space.features)
    _, info = env.reset(seed=0)
    assert info["context"] == pytest.approx(space.nominal(), abs=1e-12)  # kwargs inside ranges


# -- seeded draws --------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", IDS)
def test_seeded_draws_repeat_and_ignore_sensor_noise_and_dropout(env_id):
    for seed in (0, 1):
        drawn = _context(env_id, seed, context="train")
        assert drawn == _context(env_id, seed, context="train")
        assert drawn == _context(env_id, seed, context="train", **_other_settings(env_id))
    assert _context(env_id, 0, context="train") != _context(env_id, 1, context="train")


@pytest.mark.parametrize("env_id", IDS)
def test_train_test_and_extrapolate_lie_where_they_should(env_id):
    space = gym.make(env_id).unwrapped.context_space
    for seed in range(3):
        train, test = (_context(env_id, seed, context=d) for d in ("train", "test"))
        shell = _context(env_id, seed, context="extrapolate")
        for f in space.features:
            width = SHELL * (f.high - f.low)
            assert train[f.name] != test[f.name], f.name  # the same seed, another plant
            for value in (train[f.name], test[f.name]):
                assert f.low + width - 1e-12 <= value <= f.high - width + 1e-12, f.name
            near = min(shell[f.name] - f.low, f.high - shell[f.name])
            assert -1e-12 <= near <= width + 1e-12, f.name


# -- what the simulation uses --------------------------------------------------------------------
def _read_back(env) -> dict[str, float]:
    """The features read from the plant and sensor themselves (not from ``_context_in_use``)."""
    values = {}
    if isinstance(env, PBVSArmEnv):
        H = inverse(env.sim.site_pose("flange")) @ env.sim.camera_pose(CAMERA)
        values["H"] = H
    if isinstance(env, PBVSArmEnv | IBVS2DArmEnv):
        values["noise_px"] = env.board_camera.noise_px
        values["perceived"] = env.board_camera.perceived
    if isinstance(env, CableRobotEnv):
        values["radii"] = env.plant.radii.copy()
        values["position_noise"] = env.ball_camera.position_noise
    if isinstance(env, IBVS3DEnv):
        values["depth_noise"] = env.point_camera.depth_noise
        values["perceived"] = env.point_camera.perceived
    return values


def _expected(env, context: dict[str, float]) -> dict[str, float]:
    values = {}
    if isinstance(env, PBVSArmEnv):
        values["H"] = hand_eye_transform(*(context[name] for name in HAND_EYE_FEATURES))
    if isinstance(env, PBVSArmEnv | IBVS2DArmEnv | IBVS3DEnv):
        values["perceived"] = env.camera.perceived(context["intrinsics_error"])
    if isinstance(env, PBVSArmEnv | IBVS2DArmEnv):
        values["noise_px"] = context["noise_px"]
    if isinstance(env, CableRobotEnv):
        values["radii"] = np.array([context[f"pulley_radius_{m}"] for m in "ABC"])
        values["position_noise"] = context["position_noise"]
    if isinstance(env, IBVS3DEnv):
        values["depth_noise"] = context["depth_noise"]
    return values


@pytest.mark.parametrize("env_id", IDS)
def test_info_context_is_what_the_simulation_uses(env_id):
    env = gym.make(env_id, context="test")
    base = env.unwrapped
    for seed in (0, 1):
        _, info = env.reset(seed=seed)
        read, expected = _read_back(base), _expected(base, info["context"])
        assert read.keys() == expected.keys() and read
        for key, value in expected.items():
            if key == "perceived":
                assert read[key] == value
            else:
                np.testing.assert_allclose(read[key], value, rtol=0, atol=1e-12, err_msg=key)
        _, _, _, _, step_info = env.step(np.zeros(env.action_space.shape, np.float32))
        assert step_info["context"] == info["context"]


def test_a_context_wins_over_the_kwarg_of_the_same_parameter():
    env = gym.make("vsenvs/CableRobot-v1", pulley_radii=(0.008, 0.010, 0.012), context="test")
    _, info = env.reset(seed=0)
    assert not np.allclose(env.unwrapped.plant.radii, (0.008, 0.010, 0.012))
    drawn = [info["context"][f"pulley_radius_{m}"] for m in "ABC"]
    assert env.unwrapped.plant.radii.tolist() == drawn
    pbvs = gym.make(vsenvs_id("PBVSArm"), hand_eye="CAM-b", context={"hand_eye_beta": 0.3})
    _, info = pbvs.reset(seed=0)
    assert info["context"]["hand_eye_beta"] == pytest.approx(0.3, abs=1e-12)
    assert info["context"]["hand_eye_alpha"] == pytest.approx(0.18, abs=1e-12)  # CAM-b's default


def test_a_fixed_intrinsics_error_refreshes_the_derived_point_map():
    env = gym.make(vsenvs_id("IBVS3D"), context={"depth_noise": 0.0, "intrinsics_error": 0.02})
    env.reset(seed=0)
    base = env.unwrapped
    camera = base.camera
    seen = base.point_camera(np.random.default_rng(0)).value
    expected = base.true_features() @ camera.seen_as(camera.perceived(0.02)).T
    np.testing.assert_allclose(seen, expected, atol=1e-12)


def test_ibvs2d_reteaches_its_target_through_the_drawn_camera_model():
    env = gym.make(vsenvs_id("IBVS2DArm"), context="test")
    base = env.unwrapped
    targets = []
    for seed in (0, 1):
        observation, _ = env.reset(seed=seed)
        features = base._features(base._pixels(base.T_cstar_o), base.T_cstar_o)
        np.testing.assert_allclose(observation["target"], features[: 2 * base.n_points], atol=1e-6)
        targets.append(observation["target"])
    assert not np.array_equal(*targets)


def vsenvs_id(name: str) -> str:
    """The catalog's ID of the task ``name`` (whatever its version)."""
    return next(i for i in IDS if i.split("/")[1].rsplit("-", 1)[0] == name)


# -- bad contexts --------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", IDS)
def test_bad_contexts_raise_naming_the_feature(env_id):
    space = gym.make(env_id).unwrapped.context_space
    feature = space.features[-1]
    with pytest.raises(ValueError, match="bogus"):
        gym.make(env_id, context={"bogus": 1.0})
    with pytest.raises(ValueError, match=feature.name):
        gym.make(env_id, context={feature.name: feature.high + 1.0})
    with pytest.raises(ValueError, match=feature.name):
        gym.make(env_id, context={feature.name: float("nan")})
    with pytest.raises(TypeError, match=feature.name):
        gym.make(env_id, context={feature.name: "0.1"})
    with pytest.raises(ValueError, match="context"):
        gym.make(env_id, context="sometimes")
    with pytest.raises(TypeError, match="context"):
        gym.make(env_id, context=3)
    with pytest.raises(TypeError, match="context_visible"):
        gym.make(env_id, context_visible="yes")


@pytest.mark.parametrize("env_id", GOAL_IDS)
def test_goal_variants_refuse_a_visible_context(env_id):
    with pytest.raises(ValueError, match="context_visible"):
        gym.make(env_id, context="test", context_visible=True)


# -- the checkers and the visible context ---------------------------------------------------------
@pytest.mark.parametrize(
    ("env_id", "visible"),
    [(i, False) for i in IDS] + [(i, True) for i in IDS if i not in GOAL_IDS],  # goal: refused
)
def test_both_checkers_pass(env_id, visible):
    env = gym.make(env_id, context="test", context_visible=visible).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the checkers' advice (e.g. on unbounded Boxes)
        gym_check_env(env)
        sb3_check_env(env, warn=False)
    observation, info = env.reset(seed=0)
    assert env.observation_space.contains(observation)
    if visible:
        k = len(info["context"])
        seen = observation["context"] if isinstance(observation, dict) else observation[-k:]
        np.testing.assert_array_equal(seen, env.context_space.normalise(info["context"]))


# -- the classical laws are told the set, never the sample -----------------------------------------
@pytest.mark.parametrize("env_id", [i for i in IDS if DECLARATIONS[i].policies])
def test_from_env_builds_the_same_controller_whatever_the_sample(env_id):
    env = gym.make(env_id, context="test")
    probe, _ = env.reset(seed=5)
    for name, spec in DECLARATIONS[env_id].policies.items():
        if spec.target in PRIVILEGED:
            continue
        actions = []
        for seed in (0, 1):
            env.reset(seed=seed)
            actions.append(spec.build(env).predict(probe, deterministic=True)[0])
        np.testing.assert_array_equal(actions[0], actions[1], err_msg=name)


# -- the property of issue 20: the paper's laws converge on drawn plants -------------------------
def _episode(env, policy, seed: int) -> tuple[dict, int]:
    observation, info = env.reset(seed=seed)
    state = None
    for step in range(1, env.spec.max_episode_steps + 1):
        action, state = policy.predict(observation, state, deterministic=True)
        observation, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return info, step
    return info, step


def test_cable_mfpt_converges_on_twenty_test_plants():
    env = gym.make(vsenvs_id("CableRobot"), context="test")
    policy = CableMFPT.from_env(env)
    for seed in range(20):
        info, steps = _episode(env, policy, seed)
        assert info["is_success"] and not info["left_region"], (seed, info["context"], steps)


def test_pbvs_mfpt_converges_on_twenty_test_plants():
    """Every ``"test"`` plant of PBVSArm (hand-eye pose, intrinsics error, noise): with the goal
    taught through the same perception (the default), the loop reaches the 1 mm tolerance
    however the camera model is miscalibrated."""
    env = gym.make(vsenvs_id("PBVSArm"), sensor="keypoints", context="test")
    policy = PBVSMFPT.from_env(env, eta=6.0)
    for seed in range(20):
        info, steps = _episode(env, policy, seed)
        assert info["is_success"], (seed, info["context"], steps, info["translation_error"])


def test_with_the_metric_goal_a_miscalibrated_camera_settles_at_the_pnp_bias():
    """``goal="metric"``: the measured error at the true goal is the PnP bias of a 3 %
    intrinsics error (about 20 mm), so MFPT stops there, outside the tolerance."""
    env = gym.make(vsenvs_id("PBVSArm"), context={"intrinsics_error": 0.03}, goal="metric")
    info, _ = _episode(env, PBVSMFPT.from_env(env, eta=6.0), 0)
    assert not info["is_success"] and 0.005 < info["translation_error"] < 0.05


def test_the_taught_goal_is_the_metric_goal_with_a_calibrated_camera():
    """Teach by showing changes nothing without a camera-model error, and takes the goal off
    the true one with it; an unknown goal is named."""
    env = gym.make(vsenvs_id("PBVSArm")).unwrapped
    env.reset(seed=0)
    np.testing.assert_allclose(env.goal_pose, env.T_cstar_o, atol=1e-9)
    env = gym.make(vsenvs_id("PBVSArm"), context={"intrinsics_error": 0.03}).unwrapped
    env.reset(seed=0)
    assert np.linalg.norm(env.goal_pose[:3, 3] - env.T_cstar_o[:3, 3]) > 0.005
    with pytest.raises(ValueError, match="goal"):
        gym.make(vsenvs_id("PBVSArm"), goal="learned")


def test_prop3_converges_on_twenty_test_plants_with_the_taught_target():
    """Every ``"test"`` plant of IBVS3D (depth noise, intrinsics error) on the ideal device:
    the observed target is taught through the same back-projection, so Prop. 3's law reaches
    the 2 mm tolerance on the true error; with ``goal="metric"`` a 3 % error leaves it 7 mm
    off (the measured error settles where ``K'^-1 K s = s*``)."""
    env = gym.make(vsenvs_id("IBVS3D"), robot="ideal", context="test")
    policy = IBVSLyapunovGain.from_env(env)
    for seed in range(20):
        info, steps = _episode(env, policy, seed)
        assert info["is_success"], (seed, info["context"], steps, info["e_M_true"])
    plant = {"intrinsics_error": 0.03, "depth_noise": 0.0}
    env = gym.make(vsenvs_id("IBVS3D"), robot="ideal", context=plant, goal="metric")
    info, _ = _episode(env, IBVSLyapunovGain.from_env(env), 0)
    assert not info["is_success"] and info["e_M_true"] > 0.005
    taught = gym.make(vsenvs_id("IBVS3D"), robot="ideal").unwrapped
    np.testing.assert_allclose(taught.goal_features, taught.target_features, atol=1e-12)
