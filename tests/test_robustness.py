"""Bad input of issue 12: hangs refused at construction, nonsense kwargs named, reset options,
async vector envs after the parent rendered, observations inside their space, human
rendering with and without a display."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator

import vsenvs
from vsenvs.envs.base import project

BOARD_IDS = ["vsenvs/PBVSArm-v1", "vsenvs/IBVS2DArm-v1"]


@pytest.mark.parametrize("env_id", vsenvs.ENV_IDS)
def test_a_control_period_that_would_hang_a_step_is_refused(env_id):
    """``control_period=1e6`` ran ~5e8 physics ticks in one step; at most 10 s is accepted."""
    with pytest.raises(ValueError, match="control_period"):
        gym.make(env_id, control_period=1e6)
    env = gym.make(env_id, control_period=10.0)  # the bound itself works
    env.close()


NONSENSE = [
    ("vsenvs/CableRobot-v1", {"terminate_on_success": 1}, TypeError, "terminate_on_success"),
    ("vsenvs/IBVS3D-v1", {"terminate_on_success": "False"}, TypeError, "terminate_on_success"),
    ("vsenvs/PBVSArm-v1", {"terminate_on_success": np.float64(1)}, TypeError, "terminate_on"),
    ("vsenvs/CableRobot-v1", {"success_tolerance": math.inf}, ValueError, "success_tolerance"),
    ("vsenvs/IBVS3D-v1", {"success_tolerance": math.inf}, ValueError, "success_tolerance"),
    ("vsenvs/IBVS2DArm-v1", {"success_tolerance": math.nan}, ValueError, "success_tolerance"),
    ("vsenvs/CableRobot-v1", {"success_tolerance": 0.0}, ValueError, "success_tolerance"),
    ("vsenvs/IBVS3D-v1", {"success_tolerance": -0.1}, ValueError, "success_tolerance"),
    ("vsenvs/CableRobot-v1", {"region_penalty": math.inf}, ValueError, "region_penalty"),
    ("vsenvs/CableRobot-v1", {"max_lost_frames": 2.5}, TypeError, "max_lost_frames"),
    ("vsenvs/IBVS3D-v1", {"max_lost_frames": -1}, ValueError, "max_lost_frames"),
    ("vsenvs/CableRobot-v1", {"region_margin": math.nan}, ValueError, "region_margin"),
    ("vsenvs/CableRobot-v1", {"region_margin": -0.01}, ValueError, "region_margin"),
    ("vsenvs/CableRobot-v1", {"slack_tolerance": math.nan}, ValueError, "slack_tolerance"),
    ("vsenvs/CableRobot-v1", {"slack_tolerance": -1e-4}, ValueError, "slack_tolerance"),
    ("vsenvs/PBVSArm-v1", {"render_size": (20000, 20000)}, ValueError, "render_size"),
    ("vsenvs/IBVS3D-v1", {"render_size": (0, 0)}, ValueError, "render_size"),
    ("vsenvs/CableRobot-v1", {"control_period": "abc"}, TypeError, "control_period"),
    ("vsenvs/IBVS3D-v1", {"initial_translation": (math.nan, 0, 0)}, ValueError, "initial_transl"),
    ("vsenvs/PBVSArm-v1", {"start_translation": math.nan}, ValueError, "start_translation"),
    ("vsenvs/CableRobot-v1", {"latency": 1e300}, ValueError, "latency"),  # was OverflowError
    ("vsenvs/IBVS3D-v1", {"control_period": 1e-300}, ValueError, "control_period"),
    ("vsenvs/PBVSArm-v1", {"fovy_deg": 2.5}, ValueError, "fovy_deg"),  # RuntimeError at reset
    # A camera 3-7 m from the flange: named at reset before, now outside hand_eye's +-0.5 m.
    (
        "vsenvs/IBVS2DArm-v1",
        {"hand_eye": (3.0, 7.0, 3.0, 0.09, 0.27, 0.09)},
        ValueError,
        "hand_eye",
    ),
]


#: Cases the fuzz suite (tests/test_fuzz.py) found: numpy's, Gymnasium's or no message before.
FUZZ_FOUND = [
    ("vsenvs/IBVS3D-v1", {"intrinsics_error": ((0.1, 0.1), (0.1,))}, ValueError, "intrinsics"),
    ("vsenvs/PBVSArm-v1", {"intrinsics_error": [[0.1], 0.1]}, ValueError, "intrinsics_error"),
    ("vsenvs/PBVSArm-v1", {"image_size": (1280, 1024.5)}, ValueError, "image_size"),
    # MuJoCo's "inertia must satisfy A + B >= C" for the marker object, 3.5e9 m across:
    (
        "vsenvs/IBVS3D-v1",
        {"target_features": [[0, 0, 1], [0, 0, 18], [0, 3.5e9, 1]]},
        ValueError,
        "target_features",
    ),
]


@pytest.mark.parametrize("env_id, kwargs, error, name", NONSENSE + FUZZ_FOUND)
def test_nonsense_kwargs_are_refused_at_construction_by_name(env_id, kwargs, error, name):
    with pytest.raises(error, match=name):
        gym.make(env_id, **kwargs)


@pytest.fixture(scope="module")
def cable_env():
    env = gym.make("vsenvs/CableRobot-v1")
    yield env
    env.close()


def test_reset_options_none_and_empty_work_and_unknown_keys_are_named(cable_env):
    first, _ = cable_env.reset(seed=4)
    for options in (None, {}):
        again, _ = cable_env.reset(seed=4, options=options)
        np.testing.assert_array_equal(again, first)
    with pytest.raises(ValueError, match="'p_start'"):
        cable_env.reset(seed=4, options={"p_start": (0.0, 0.0, 0.5)})
    with pytest.raises(TypeError, match="reset options"):
        cable_env.reset(seed=4, options=["p_start"])


@pytest.mark.parametrize(
    "action", [np.full(3, 0.5 + 0.5j), np.full(3, "0.5"), np.ones(3, bool), [0.1, None, 0.2]]
)
def test_actions_that_are_not_real_numbers_are_refused(cable_env, action):
    """Complex parts were dropped with a warning, and strings such as "0.5" parsed."""
    cable_env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be a real numeric array"):
        cable_env.step(action)


def test_project_leaves_inside_values_bit_identical_and_clips_the_rest():
    box = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    space = gym.spaces.Dict({"a": box, "b": gym.spaces.Box(0.0, 2.0, (2,), np.float32)})
    inside = np.array([0.1, -0.7, 1.0], np.float32)
    np.testing.assert_array_equal(project(box, inside), inside)
    out = project(space, {"a": np.array([40.0, -3.0, 0.5]), "b": np.array([-1.0, 1.5])})
    np.testing.assert_array_equal(out["a"], np.array([1.0, -1.0, 0.5], np.float32))
    np.testing.assert_array_equal(out["b"], np.array([0.0, 1.5], np.float32))
    assert space.contains(out)


def test_ibvs_features_of_a_far_target_stay_in_their_box():
    """A target 40 m away gave features of 37.8 outside the declared Box(+-10); the farthest
    start allowed (10 m, the bound of initial_translation) still puts them beyond it."""
    env = gym.make("vsenvs/IBVS3D-v1", robot="ideal", initial_translation=(0.0, 0.0, 10.0))
    observation, _ = env.reset(seed=0)
    assert env.observation_space.contains(observation)
    assert np.abs(observation["features"]).max() == pytest.approx(10.0)
    env.close()


@pytest.fixture
def headless(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


@pytest.mark.parametrize("env_id", vsenvs.ENV_IDS)
def test_human_rendering_headless_is_a_clear_error_at_construction(env_id, headless):
    """Not Gymnasium's HumanRendering wrapper failing later for want of pygame."""
    with pytest.raises(ValueError, match=r"needs a display.*'rgb_array', 'depth_array'"):
        gym.make(env_id, render_mode="human")
    assert "human" in load_env_creator(gym.spec(env_id).entry_point).metadata["render_modes"]
    env = gym.make(env_id)  # what Gymnasium's checker makes: the modes that work here
    assert env.metadata["render_modes"] == ["rgb_array", "depth_array"]


class _FakeViewer:
    def __init__(self) -> None:
        self.syncs, self.closed = 0, False

    def sync(self) -> None:
        self.syncs += 1

    def close(self) -> None:
        self.closed = True


def test_human_rendering_with_a_display_syncs_a_passive_viewer(monkeypatch):
    import mujoco.viewer

    viewers: list[_FakeViewer] = []

    def launch_passive(model, data):
        assert model is env.unwrapped.sim.model and data is env.unwrapped.sim.data
        viewers.append(_FakeViewer())
        return viewers[-1]

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch_passive)
    env = gym.make("vsenvs/CableRobot-v1", render_mode="human")
    assert "human" in env.metadata["render_modes"]
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    assert env.render() is None
    assert len(viewers) == 1 and viewers[0].syncs == 3  # reset, step, render
    env.close()
    assert viewers[0].closed


def _run(script: str, timeout: float) -> subprocess.CompletedProcess:
    """``script`` in a fresh interpreter; a deadlock fails the test after ``timeout`` s."""
    try:
        return subprocess.run(
            [sys.executable, "-c", textwrap.dedent(script)],
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"deadlock: the script did not finish within {timeout} s")


@pytest.mark.slow
def test_async_vector_env_after_the_parent_rendered_needs_forkserver_and_says_so():
    """Forked workers of a process with an EGL context blocked forever in ``reset``; vsenvs
    no longer switches the user's start method, so a forked worker refuses to render with
    the fix in its message, and the named fix (a forkserver context) works."""
    script = """
        import gymnasium as gym, numpy as np, vsenvs
        env = gym.make("vsenvs/IBVS3D-v1", robot="ideal", sensor="rgbd", render_mode="rgb_array")
        env.reset(seed=0)
        assert env.render().std() > 0
        envs = gym.make_vec(
            "vsenvs/IBVS3D-v1", 2, vectorization_mode="async", robot="ideal", sensor="rgbd",
            VECTOR_KWARGS
        )
        observation, _ = envs.reset(seed=0)
        envs.step(np.zeros((2, 6), np.float32))
        envs.close()
        print("features", observation["features"].shape)
        """
    forked = _run(script.replace("VECTOR_KWARGS", "vector_kwargs={'context': 'fork'}"), 150)
    assert forked.returncode != 0 and "forkserver" in forked.stderr
    served = _run(script.replace("VECTOR_KWARGS", "vector_kwargs={'context': 'forkserver'}"), 150)
    assert served.returncode == 0, served.stderr[-2000:]
    assert "features (2, 18)" in served.stdout


#: Starts the kwargs make impossible, found by the fuzz suite: a RuntimeError before.
IMPOSSIBLE_STARTS = [
    # seed 48: the first whose start draw fails with the v1 streams (1734595 did with v0's)
    ("vsenvs/PBVSArmTracking-v1", {"board_square": 0.08}, 48, "board_square"),
]


@pytest.mark.parametrize("env_id, kwargs, seed, name", IMPOSSIBLE_STARTS)
def test_a_start_the_kwargs_make_impossible_is_named_at_reset(env_id, kwargs, seed, name):
    env = gym.make(env_id, **kwargs)
    with pytest.raises(ValueError, match=name):
        env.reset(seed=seed)


def test_a_servo_call_of_a_picosecond_moves_the_arm_by_next_to_nothing():
    """With servo ticks, ``ceil(duration / servo_dt - 1e-9)`` was 0 ticks: a
    ZeroDivisionError."""
    env = gym.make("vsenvs/PBVSArm-v1").unwrapped
    env.reset(seed=0)
    before = env.arm.site_pose("flange")
    env.arm.servo(np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0]), 1e-12, "flange")
    np.testing.assert_allclose(env.arm.site_pose("flange"), before, atol=1e-9)
