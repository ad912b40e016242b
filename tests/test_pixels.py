"""Pixel observations (``obs_type``): the sensor camera's image, through the measurement channel."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecTransposeImage

import vsenvs  # noqa: F401  (registers the IDs)
from vsenvs import sb3zip
from vsenvs.catalog import DECLARATIONS

#: Every camera task (each ID but the goal variants, which observe the state only).
CAMERA_IDS = tuple(d.id for d in DECLARATIONS.values() if d.kind != "goal")
PBVS = "vsenvs/PBVSArm-v1"


def _sensor_frame(env: gym.Env) -> np.ndarray:
    """The sensor camera rendered now, at the env's ``pixel_size`` (an independent render)."""
    base = env.unwrapped
    width, height = base.pixel_size
    return base.sim.render(base.camera_sensor.name, width, height)


@pytest.mark.parametrize("env_id", CAMERA_IDS)
def test_every_camera_task_observes_its_sensor_camera_as_uint8_pixels(env_id):
    env = gym.make(env_id, obs_type="pixels")
    space = env.observation_space
    assert space == gym.spaces.Box(0, 255, (84, 84, 3), np.uint8)
    observation, _ = env.reset(seed=0)
    assert observation.dtype == np.uint8 and observation in space
    np.testing.assert_array_equal(observation, _sensor_frame(env))  # no latency: this frame
    assert observation.std() > 0  # an image, not a constant frame
    observation, *_ = env.step(np.zeros(env.action_space.shape, np.float32))
    assert observation in space
    env.close()


def test_the_dm_env_adapter_gives_the_image_as_a_uint8_array():
    from vsenvs.dm_env import DmEnvAdapter

    adapter = DmEnvAdapter(gym.make(PBVS, obs_type="pixels"), seed=0)
    spec = adapter.observation_spec()
    assert spec.shape == (84, 84, 3) and spec.dtype == np.uint8
    assert spec.minimum.min() == 0 and spec.maximum.max() == 255
    observation = adapter.step(np.zeros(6)).observation  # the first step resets
    spec.validate(observation)
    adapter.close()


def test_pixel_size_is_width_by_height_and_state_pixels_keeps_the_state():
    env = gym.make(PBVS, obs_type="pixels", pixel_size=(64, 48))
    assert env.observation_space.shape == (48, 64, 3)
    both = gym.make(PBVS, obs_type="state_pixels")
    state = gym.make(PBVS)
    observation, _ = both.reset(seed=3)
    expected, _ = state.reset(seed=3)
    assert set(observation) == {"state", "pixels"} and observation in both.observation_space
    np.testing.assert_array_equal(observation["state"], expected)
    ibvs = gym.make("vsenvs/IBVS3D-v1", robot="ideal", obs_type="state_pixels")
    assert set(ibvs.observation_space) == {"features", "target", "velocity_limits", "pixels"}
    contextual = gym.make(PBVS, obs_type="state_pixels", context_visible=True)
    k = len(contextual.unwrapped.context_space.features)  # appended to the Box state
    assert contextual.observation_space["state"].shape == (6 + k,)
    for made in (env, both, state, ibvs, contextual):
        made.close()


@pytest.mark.parametrize("env_id", [PBVS, "vsenvs/IBVS3D-v1", "vsenvs/CableRobot-v1"])
def test_both_checkers_pass_on_pixel_observations(env_id):
    env = gym.make(env_id, obs_type="pixels")
    gym_check_env(env.unwrapped)
    sb3_check_env(env.unwrapped, warn=True)
    env.close()


def test_a_seeded_reset_repeats_the_pixel_episode():
    def episode() -> list[np.ndarray]:
        env = gym.make(PBVS, obs_type="pixels", dropout=0.3, max_lost_frames=100)
        observation, _ = env.reset(seed=11)
        frames = [observation]
        rng = np.random.default_rng(0)
        for _ in range(5):
            action = 0.3 * rng.uniform(-1, 1, 6).astype(np.float32)
            frames.append(env.step(action)[0])
        env.close()
        return frames

    for a, b in zip(episode(), episode(), strict=True):
        np.testing.assert_array_equal(a, b)


def _moving(env: gym.Env, steps: int):
    """``steps`` steps of a constant action that moves the camera: (observation, info, frame
    rendered at the pose after the step) each."""
    action = np.array([0.15, 0.1, 0.0, 0.0, 0.0, 0.1], np.float32)
    for _ in range(steps):
        observation, _, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)
        yield observation, info, _sensor_frame(env)


def test_one_period_of_latency_observes_the_previous_steps_frame():
    env = gym.make(PBVS, obs_type="pixels", latency=0.15)
    observation, _ = env.reset(seed=2)
    previous = _sensor_frame(env)
    np.testing.assert_array_equal(observation, previous)  # the first frame, repeated
    moved = 0
    for observation, _, frame in _moving(env, 6):
        np.testing.assert_array_equal(observation, previous)
        moved += not np.array_equal(frame, previous)
        previous = frame
    assert moved >= 5  # the camera moved: the delayed frame is not the current one
    env.close()


def test_a_dropped_frame_holds_the_last_image_and_a_delivered_one_is_current():
    """A twin without dropout (same seed and actions, so the same poses) sees the board at
    every step, so each lost frame of the env is a dropped one."""
    env = gym.make(PBVS, obs_type="state_pixels", dropout=0.5, max_lost_frames=100)
    twin = gym.make(PBVS, obs_type="state_pixels", max_lost_frames=100)
    observation, _ = env.reset(seed=5)
    twin.reset(seed=5)
    held = 0
    for (now, info, frame), (_, seen, _) in zip(_moving(env, 10), _moving(twin, 10), strict=True):
        assert seen["target_visible"]
        if info["target_visible"]:  # delivered
            np.testing.assert_array_equal(now["pixels"], frame)
        else:  # dropped: the image and the state of the last delivered frame
            np.testing.assert_array_equal(now["pixels"], observation["pixels"])
            np.testing.assert_array_equal(now["state"], observation["state"])
            held += not np.array_equal(frame, observation["pixels"])
        observation = now
    assert held > 0  # some dropped frame was held while the camera moved
    env.close()
    twin.close()


def test_state_observations_render_nothing(monkeypatch):
    env = gym.make(PBVS)

    def refuse(*args, **kwargs):
        raise AssertionError("a state observation rendered a frame")

    monkeypatch.setattr(env.unwrapped.sim, "render", refuse)
    env.reset(seed=0)
    env.step(np.zeros(6, np.float32))
    env.close()


@pytest.mark.parametrize(
    ("kwargs", "error", "names"),
    [
        ({"obs_type": "rgb"}, ValueError, "obs_type"),
        ({"obs_type": "pixels", "pixel_size": (0, 84)}, ValueError, "pixel_size"),
        ({"obs_type": "pixels", "pixel_size": (3, 84)}, ValueError, "pixel_size"),
        ({"obs_type": "pixels", "pixel_size": (84.5, 84)}, ValueError, "pixel_size"),
        ({"obs_type": "pixels", "pixel_size": (84,)}, ValueError, "pixel_size"),
        ({"obs_type": "pixels", "context_visible": True}, ValueError, "context_visible"),
    ],
)
def test_bad_pixel_kwargs_are_refused_naming_them(kwargs, error, names):
    with pytest.raises(error, match=names):
        gym.make(PBVS, **kwargs)


@pytest.mark.parametrize("env_id", ["vsenvs/PBVSArmGoal-v1", "vsenvs/IBVS3DGoal-v1"])
def test_goal_variants_refuse_pixels(env_id):
    with pytest.raises(ValueError, match="obs_type"):
        gym.make(env_id, obs_type="pixels")


@pytest.mark.parametrize("obs_type", ["pixels", "state_pixels"])
def test_the_space_an_sb3_zip_records_is_sb3s_transposed_one(obs_type):
    """:func:`vsenvs.sb3zip.sb3_observation_space` agrees with SB3's own wrapping."""
    env = gym.make(PBVS, obs_type=obs_type, pixel_size=(64, 48))
    wrapped = VecTransposeImage(DummyVecEnv([lambda: env]))
    assert sb3zip.sb3_observation_space(env.observation_space) == wrapped.observation_space
    state = gym.make(PBVS).observation_space
    assert sb3zip.sb3_observation_space(state) is state
    wrapped.close()


@pytest.mark.parametrize("obs_type", ["state", "pixels", "state_pixels"])
def test_a_zips_recorded_observation_gives_back_the_kwargs_of_its_env(obs_type):
    """What ``compare --agent`` makes the env with: the obs_type and pixel_size of the env
    whose space (as SB3 records it) the zip holds; none for a state agent."""
    kwargs = {} if obs_type == "state" else {"obs_type": obs_type, "pixel_size": (64, 48)}
    env = gym.make(PBVS, **kwargs)
    recorded = sb3zip.space_of(sb3zip.sb3_observation_space(env.observation_space))
    action = sb3zip.space_of(env.action_space)
    agent = sb3zip.AgentZip("agent.zip", {}, {}, "ppo", recorded, action)
    assert sb3zip.observation_kwargs(agent) == kwargs
    env.close()


@pytest.mark.slow
def test_a_cnn_ppo_agent_saves_loads_safely_and_runs_in_compare(tmp_path, capsys):
    """SB3 PPO's CnnPolicy trains on pixels; its zip loads through the project's loader (nothing
    unpickled) and ``compare --agent`` runs it on envs made with its observation."""
    import torch
    from stable_baselines3 import PPO

    from benchmarks import compare
    from vsenvs import agents

    torch.set_num_threads(1)
    env = gym.make(PBVS, obs_type="pixels")
    model = PPO("CnnPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    path = tmp_path / "cnn.zip"
    model.save(path)
    env.close()
    agent = sb3zip.validate(path)
    assert agent.algo == "ppo"
    assert agent.observation_space == sb3zip.Space("Box", (3, 84, 84), "uint8")
    assert sb3zip.observation_kwargs(agent) == {"obs_type": "pixels", "pixel_size": (84, 84)}
    pixels = gym.make(PBVS, obs_type="pixels")
    loaded = agents.load_zip(path.read_bytes(), "ppo", pixels, name="cnn.zip")
    assert type(loaded.policy).__name__ == "ActorCriticCnnPolicy"
    observation, _ = pixels.reset(seed=0)
    action, _ = loaded.predict(observation, deterministic=True)
    np.testing.assert_allclose(action, model.predict(observation, deterministic=True)[0])
    with pytest.raises(sb3zip.AgentFileError, match=r"Box\(\(3, 84, 84\), uint8\).*Box\(\(6,\)"):
        agents.load_zip(path.read_bytes(), "ppo", gym.make(PBVS), name="cnn.zip")
    out = tmp_path / "out"
    argv = ["--agent", f"cnn={path}", "--env", PBVS, "--quick", "--episodes", "1"]
    assert compare.main([*argv, "--workers", "1", "--out", str(out)]) == 0
    table = (out / "compare.md").read_text()
    assert "| PBVSArm-v1 | cnn | nominal |" in table
    assert "| PBVSArm-v1 | cnn | latency 1 step |" in table
    capsys.readouterr()


def test_pixels_of_a_task_without_a_camera_sensor_are_refused_naming_obs_type():
    from vsenvs.envs.cable_robot import CableRobotEnv

    blind = type("Blind", (CableRobotEnv,), {"camera_sensor": property(lambda self: None)})
    with pytest.raises(ValueError, match="obs_type='pixels': Blind has no camera"):
        blind(obs_type="pixels")
