"""The native batched vector environments (vsenvs/envs/batched.py, docs/vector.md).

The reference is Gymnasium's own ``SyncVectorEnv`` over ``gym.make``'s single environments
with the same seeds and kwargs: a batch must give the same observations, rewards, flags and
``info`` (integers and booleans equal, floats within 1e-12: the batch's array kernels may
round differently from the single path's scalar ones; float32 observations within one float32
step, to which values that close may round), with latency, dropout, noise and
contexts on, under both autoreset modes, through resets, time limits and partial resets.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import vsenvs  # noqa: F401  (registers the IDs)
from controllers.geometry import exp_se3, inverse
from vsenvs.catalog import DECLARATIONS
from vsenvs.envs.target_motion import human_like_motion

ID, TRACKING = "vsenvs/IBVS3D-v1", "vsenvs/IBVS3DTracking-v1"
PBVS, PBVS_TRACKING = "vsenvs/PBVSArm-v1", "vsenvs/PBVSArmTracking-v1"
IBVS2D = "vsenvs/IBVS2DArm-v1"
ATOL = 1e-12
#: ... in pixels, for the tasks whose errors are (2-D IBVS): a pose's 1e-14 m times the focal
#: length over the depth (about 1800 px/m on the rig of paper 000).
ATOL_PX = 1e-10
#: What rl_zoo3 adds to every info once imported (it patches gymnasium's TimeLimit for the
#: whole process, so a single env made after it reports them; the batch mimics the unpatched).
PATCHED_KEYS = ("TimeLimit.truncated", "_TimeLimit.truncated")
#: Gymnasium's TimeLimit, which rl_zoo3's import replaces in gymnasium's namespace by a subclass
#: that also leaves ``truncated`` false when an episode terminates on its last step.
TIME_LIMIT = next(c for c in gym.wrappers.TimeLimit.__mro__ if c.__module__.startswith("gymnasium"))
#: Every realism kwarg on: the sensor's noise, the channel's latency and dropout (with lost
#: frames tolerated, so episodes go on through them), plant and sensor drawn from "test".
REALISM = {
    "robot": "ideal",
    "depth_noise": 0.02,
    "latency": 0.1,
    "dropout": 0.2,
    "max_lost_frames": 2,
    "context": "test",
}
CASES = {  # name: (ID, kwargs, largest action: beyond 1 some are clipped)
    "realism": (ID, REALISM, 1.3),
    "visible context, no visibility check": (
        ID,
        {**REALISM, "context_visible": True, "check_visibility": False, "min_visible_points": 4},
        1.3,
    ),
    "fixed plant, metric goal": (
        ID,
        {
            "robot": "ideal",
            "context": {"intrinsics_error": 0.02, "depth_noise": 0.01},
            "goal": "metric",
            "initial_rotation_deg": 10.0,
        },
        1.3,
    ),
    "tracking, realism": (TRACKING, {**REALISM, "motion_speed": 4.0}, 1.3),
    "iiwa 7, realism": (ID, {**REALISM, "robot": "iiwa7"}, 1.3),
    "iiwa 7, per-joint limits, slow joints": (
        ID,
        {"robot": "iiwa7", "velocity_limit_rule": "joint", "joint_speed_limit": 0.3},
        1.3,
    ),
    "iiwa 7 tracking, the printed limits": (
        TRACKING,
        {**REALISM, "robot": "iiwa7", "velocity_limit_rule": "paper", "motion_speed": 4.0},
        1.3,
    ),
    # The UR10e under actions beyond 0.35 of full scale reaches its wrist singularities, where
    # the servo's Newton solves amplify the 1e-14 between MuJoCo's kinematics and the chain's
    # (docs/vector.md, "Equivalence").
    "PBVS, realism": (
        PBVS,
        {"latency": 0.15, "dropout": 0.2, "max_lost_frames": 2, "noise_px": 0.6, "context": "test"},
        0.35,
    ),
    "PBVS, random mounting, visible context, metric goal": (
        PBVS,
        {"hand_eye": "random", "context_visible": True, "goal": "metric", "intrinsics_error": 0.02},
        0.35,
    ),
    "PBVS tracking, moving board, realism": (
        PBVS_TRACKING,
        {"target_speed": (0.02, 0.05), "displacement_rate": 0.5, "latency": 0.15, "dropout": 0.1},
        0.35,
    ),
    "PBVS tracking, displaced on success, random mounting": (  # about 20 displacements
        PBVS_TRACKING,
        {
            "tolerance": (0.05, 0.1),
            "hand_eye": "random",
            "start_translation": 0.03,
            "start_rotation": 0.05,
        },
        0.1,
    ),
    "2-D IBVS, realism, visible context": (
        IBVS2D,
        {
            "latency": 0.15,
            "dropout": 0.2,
            "max_lost_frames": 2,
            "context": "test",
            "context_visible": True,
        },
        0.35,
    ),
}


def assert_same(batched: Any, reference: Any, where: str = "", atol: float = ATOL) -> None:
    """``batched`` equals ``reference``: the same keys, shapes and dtypes; integers and
    booleans equal, floats within ``atol``."""
    if isinstance(reference, dict):
        reference = {k: v for k, v in reference.items() if k not in PATCHED_KEYS}
        assert set(batched) == set(reference), (where, sorted(set(batched) ^ set(reference)))
        for key in reference:
            assert_same(batched[key], reference[key], f"{where}/{key}", atol)
        return
    if isinstance(reference, tuple):  # what reset or step returns
        assert len(batched) == len(reference), where
        for k, (x, y) in enumerate(zip(batched, reference, strict=True)):
            assert_same(x, y, f"{where}[{k}]", atol)
        return
    a, b = np.asarray(batched), np.asarray(reference)
    assert a.shape == b.shape and a.dtype == b.dtype, (where, a.shape, b.shape, a.dtype, b.dtype)
    if b.dtype == object:  # final_obs: one observation (or None) per copy
        for x, y in zip(a, b, strict=True):
            assert (x is None) == (y is None), where
            if y is not None:
                assert_same(x, y, where, atol)
    elif b.dtype == np.float64:
        np.testing.assert_allclose(a, b, rtol=0, atol=atol, err_msg=where)
    elif b.dtype.kind == "f":  # values within ATOL may round to neighbouring float32s
        ulp = np.spacing(np.abs(b))
        assert np.all(np.abs(a - b) <= ulp + atol), (where, a, b)
    else:
        np.testing.assert_array_equal(a, b, err_msg=where)


def pair(
    num: int, mode: AutoresetMode, env_id: str = ID, **kwargs: Any
) -> tuple[gym.vector.VectorEnv, ...]:
    """The batched environment and ``SyncVectorEnv``'s reference, built alike."""
    batched = gym.make_vec(
        env_id, num, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kwargs
    )
    limit = kwargs.pop("max_episode_steps", gym.spec(env_id).max_episode_steps)

    def single() -> gym.Env:  # gym.make's env under Gymnasium's own TimeLimit (PATCHED_KEYS)
        return TIME_LIMIT(gym.make(env_id, max_episode_steps=None, **kwargs).env, limit)

    reference = gym.vector.SyncVectorEnv([single] * num, autoreset_mode=mode)
    return batched, reference


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize("case", CASES)
def test_a_seeded_batch_gives_the_episodes_of_single_environments(
    case: str, mode: AutoresetMode
) -> None:
    env_id, kwargs, largest = CASES[case]
    atol = ATOL_PX if env_id == IBVS2D else ATOL
    batched, reference = pair(4, mode, env_id, max_episode_steps=40, **kwargs)
    assert batched.metadata["autoreset_mode"] == mode
    assert_same(batched.reset(seed=11), reference.reset(seed=11), "reset", atol)
    rng, ends = np.random.default_rng(5), 0
    for t in range(130):  # past three time limits, with terminations between
        actions = rng.uniform(-largest, largest, (4, 6))  # beyond the bounds: clipped alike
        step, expected = batched.step(actions), reference.step(actions)
        assert_same(step, expected, f"step {t}", atol)
        assert batched.observation_space.contains(step[0])
        ends += int((step[2] | step[3]).sum())
    assert ends >= 12  # every copy's time limit at least three times
    batched.close()
    reference.close()


def test_a_partial_reset_is_the_single_environments() -> None:
    batched, reference = pair(3, AutoresetMode.NEXT_STEP, **REALISM)
    batched.reset(seed=2)
    reference.reset(seed=2)
    actions = np.full((3, 6), 0.2)
    batched.step(actions)
    reference.step(actions)
    mask = np.array([False, True, False])
    options = {"reset_mask": mask}
    assert_same(
        batched.reset(seed=[None, 9, None], options=dict(options)),
        reference.reset(seed=[None, 9, None], options=dict(options)),
    )
    assert_same(batched.step(actions), reference.step(actions))


def test_seeded_resets_repeat() -> None:
    env = gym.make_vec(ID, 3, vectorization_mode="vector_entry_point", **REALISM)
    first = env.reset(seed=4)[0]
    actions = np.tile(np.linspace(-0.5, 0.5, 6), (3, 1))
    after = env.step(actions)[0]
    again = env.reset(seed=4)[0]
    assert all(np.array_equal(first[k], again[k]) for k in first)
    assert all(np.array_equal(after[k], env.step(actions)[0][k]) for k in after)


def test_the_spaces_are_the_single_environments_batched() -> None:
    env = gym.make_vec(ID, 5, vectorization_mode="vector_entry_point", robot="ideal")
    single = gym.make(ID, robot="ideal")
    assert env.single_observation_space == single.observation_space
    assert env.single_action_space == single.action_space
    assert env.action_space.shape == (5, 6)
    assert env.observation_space["features"].shape == (5, 18)


def test_only_ids_with_a_batch_kernel_declare_a_vector_entry_point() -> None:
    declared = {d.id for d in DECLARATIONS.values() if d.vector_entry_point}
    assert declared == {ID, TRACKING, PBVS, PBVS_TRACKING, IBVS2D}
    assert all(gym.spec(env_id).vector_entry_point is not None for env_id in declared)


@pytest.mark.parametrize(
    "env_id, kwargs, match",
    [
        (ID, {"sensor": "rgbd"}, "sensor='points'"),
        (ID, {"robot": "ideal", "sensor": "rgbd"}, "sensor='points'"),
        (ID, {"robot": "ideal", "render_mode": "rgb_array"}, "does not render"),
        (ID, {"robot": "ideal", "obs_type": "pixels"}, "obs_type 'state'"),
        (ID, {"robot": "ideal", "autoreset_mode": "Disabled"}, "autoreset_mode"),
        (ID, {"robot": "ideal", "latency": 0.01}, "whole number of control periods"),
        (PBVS, {"sensor": "image"}, "sensor='keypoints'"),
        (PBVS, {"error_coordinates": "euler"}, "error_coordinates='log'"),
        (PBVS, {"obs_type": "state_pixels"}, "obs_type 'state'"),
    ],
)
def test_what_is_not_batched_is_a_clear_error(env_id: str, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make_vec(env_id, 2, vectorization_mode="vector_entry_point", **kwargs)


def test_num_envs_is_a_positive_int() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec(ID, 0, vectorization_mode="vector_entry_point", robot="ideal")


@pytest.mark.parametrize(
    "actions, match",
    [
        (np.zeros((3, 6)), r"shape \(3, 6\)"),
        (np.zeros(6), "shape"),
        (np.array([[0.0] * 5 + [np.nan]] * 2), "NaN or inf"),
        (np.zeros((2, 6), dtype=bool), "real numeric"),
        (np.full((2, 6), "0.5"), "real numeric"),
    ],
)
def test_a_malformed_batch_of_actions_is_a_clear_error(actions: np.ndarray, match: str) -> None:
    env = gym.make_vec(ID, 2, vectorization_mode="vector_entry_point", robot="ideal")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions)


def test_step_before_reset_and_bad_reset_arguments_are_errors() -> None:
    env = gym.make_vec(ID, 2, vectorization_mode="vector_entry_point", robot="ideal")
    with pytest.raises(RuntimeError, match="before the first reset"):
        env.step(np.zeros((2, 6)))
    with pytest.raises(ValueError, match="first reset"):
        env.reset(options={"reset_mask": np.array([True, False])})
    with pytest.raises(ValueError, match="2 copies"):
        env.reset(seed=[1, 2, 3])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.array([1, 0])})
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"mode": 1})


def test_the_batched_script_is_the_per_time_script() -> None:
    times, centre = np.linspace(0.0, 45.0, 91), np.array([0.01, -0.02, 0.4])
    batch = human_like_motion(times, centre, (0.1, 0.35), 1.5)
    for t, M in zip(times, batch, strict=True):
        np.testing.assert_allclose(M, human_like_motion(t, centre, (0.1, 0.35), 1.5), atol=1e-15)


def test_batched_geometry_is_the_per_pose_geometry() -> None:
    """The batch kernels' SE(3) helpers row by row (from rest to large angles)."""
    rng = np.random.default_rng(0)
    twists = rng.normal(size=(40, 6)) * np.repeat([0.0, 1e-7, 0.1, 3.0], 10)[:, None]
    poses = exp_se3(twists)
    for twist, T in zip(twists, poses, strict=True):
        np.testing.assert_allclose(T, exp_se3(twist), rtol=0, atol=1e-14)
    np.testing.assert_allclose(inverse(poses), [inverse(T) for T in poses], rtol=0, atol=0)
    with pytest.raises(ValueError, match=r"\(N, 6\)"):
        exp_se3(np.zeros((2, 5)))


@pytest.mark.parametrize("near_goal", [False, True])
def test_sb3_trains_on_the_batch_as_on_single_environments(near_goal: bool) -> None:
    """The path of ``benchmarks train`` on a vector entry point (benchmarks/_zoo.py): the batch
    in SAME_STEP through SB3VecEnv with the yml's reward terms on each copy, against SB3's
    DummyVecEnv over the wrapped single environments (observations, rewards, dones and the
    terminal observations and truncation flags SB3 bootstraps from)."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from vsenvs.agents import FailurePenalty, SuccessBonus
    from vsenvs.sb3_vec import SB3VecEnv

    kwargs = {**REALISM, "dropout": 0.3, "max_lost_frames": 0}
    if near_goal:  # a start 0.5 mm from the goal: success (and the bonus) at each first step
        kwargs.update(initial_rotation_deg=0.0, initial_axis=(0, 0, 1))
        kwargs.update(initial_translation=(0.0, 0.0, 5e-4), dropout=0.0)

    def wrap(env: gym.Env) -> gym.Env:
        return SuccessBonus(FailurePenalty(env, penalty=5.0), bonus=1.0)

    batched = SB3VecEnv(
        gym.make_vec(
            ID,
            4,
            vectorization_mode="vector_entry_point",
            autoreset_mode=AutoresetMode.SAME_STEP,
            max_episode_steps=25,
            **kwargs,
        ),
        wrap,
    )
    reference = DummyVecEnv(
        [lambda: wrap(gym.make(ID, max_episode_steps=25, **kwargs)) for _ in range(4)]
    )
    batched.seed(3)
    reference.seed(3)
    assert_same(batched.reset(), reference.reset())
    rng, paid, truncations = np.random.default_rng(2), 0, 0
    for t in range(60):
        actions = rng.uniform(-1, 1, (4, 6)) * (0.0 if near_goal else 0.2)
        (obs, reward, done, infos), expected = batched.step(actions), reference.step(actions)
        assert_same((obs, reward, done), expected[:3], f"step {t}")
        for info, want in zip(infos, expected[3], strict=True):
            assert info.get("TimeLimit.truncated") == want.get("TimeLimit.truncated")
            if "terminal_observation" in want:
                assert_same(info["terminal_observation"], want["terminal_observation"])
            truncations += bool(want.get("TimeLimit.truncated"))
        paid += int((expected[1] > 0).sum() if near_goal else (expected[1] < -4).sum())
    assert paid > 0  # the bonus at success, or the penalty at a failure (lost frames)
