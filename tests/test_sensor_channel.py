"""The sensor layer every environment shares: latency, dropout, intrinsics error, hold, info."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from vsenvs.camera import CameraModel
from vsenvs.catalog import DECLARATIONS
from vsenvs.envs.base import merge_info
from vsenvs.sensors.channel import Measurement, MeasurementChannel, Realism

#: Every ID with its sensor noise switched off (its declaration's ``noise_off``: on IBVS also
#: the ideal device, whose velocity limits do not depend on the pose, so that whole
#: observations can be compared).
NOISE_OFF = {d.id: dict(d.noise_off) for d in DECLARATIONS.values()}


def _measured(observation, info: dict):
    """What the sensor measured: the observation, plus a moving reference the controller knows
    in real time (the cable tracking task observes ``p - p_ref(t)``, ``p`` the measurement)."""
    if "reference" in info:  # float64, equal to rounding (compared within 1e-12 m)
        return info["error_measured"] + info["reference"]
    return observation


def _observations(env_id: str, steps: int, **kwargs) -> list:
    """The observations of ``steps`` small random actions (a few mm or mrad each: far from any
    limit that would end the episode)."""
    env = gym.make(env_id, **NOISE_OFF[env_id], **kwargs)
    rng = np.random.default_rng(1)
    observation, info = env.reset(seed=4)
    trace = [_measured(observation, info)]
    for _ in range(steps):
        action = 0.1 * rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        observation, _, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)
        trace.append(_measured(observation, info))
    env.close()
    return trace


def _same(a, b) -> bool:
    if isinstance(a, dict):
        return all(np.array_equal(a[k], b[k]) for k in a)
    if a.dtype == np.float64:
        return bool(np.allclose(a, b, rtol=0.0, atol=1e-12))
    return bool(np.array_equal(a, b))


@pytest.mark.parametrize("env_id", sorted(NOISE_OFF))
@pytest.mark.parametrize("k", [1, 3])
def test_latency_of_k_periods_shifts_the_observations_by_k_steps(env_id, k):
    period = gym.make(env_id).unwrapped.control_period
    plain = _observations(env_id, 8)
    late = _observations(env_id, 8, latency=k * period)
    assert not any(_same(plain[t], plain[t + 1]) for t in range(8))  # every step is seen
    for t in range(9):
        assert _same(late[t], plain[max(t - k, 0)]), (env_id, k, t)


def test_latency_must_be_whole_periods_and_non_negative():
    with pytest.raises(ValueError, match="latency"):
        gym.make("vsenvs/CableRobot-v1", latency=0.05)
    with pytest.raises(ValueError, match="latency"):
        gym.make("vsenvs/CableRobot-v1", latency=-0.1)
    with pytest.raises(TypeError, match="latency"):
        gym.make("vsenvs/CableRobot-v1", latency="0.1")


@pytest.mark.parametrize("env_id", ["vsenvs/PBVSArm-v1", "vsenvs/CableRobot-v1"])
def test_dropout_holds_the_last_measurement_and_ends_after_max_lost_frames(env_id):
    env = gym.make(env_id, dropout=0.6, max_lost_frames=2)
    for seed in range(6):
        observation, info = env.reset(seed=seed)
        run = info["lost_frames"]  # the first frame may be lost too
        for _ in range(300):  # no 3 lost in a row in 300 frames: probability below 1e-12
            previous = observation
            observation, _, terminated, truncated, info = env.step(np.zeros(env.action_space.shape))
            run = 0 if info["target_visible"] else run + 1
            assert info["lost_frames"] == run
            if run:
                np.testing.assert_array_equal(observation, previous)  # held
            if terminated or truncated:
                break
        assert terminated and run == 3  # the third consecutive lost frame past 2 ends it


@pytest.mark.parametrize("dropout", [0.0, 0.3])
def test_dropout_loses_frames_at_its_rate(dropout):
    env = gym.make("vsenvs/CableRobot-v1", dropout=dropout, max_lost_frames=10**6)
    env.reset(seed=0)
    n = 1000
    lost = [not env.step(np.zeros(3, np.float32))[4]["target_visible"] for _ in range(n)]
    assert abs(np.mean(lost) - dropout) <= 5 * np.sqrt(dropout * (1 - dropout) / n)  # 5 sigma


def test_dropout_on_ibvs_loses_the_whole_frame():
    env = gym.make("vsenvs/IBVS3D-v1", robot="ideal", dropout=0.5, max_lost_frames=10**6)
    env.reset(seed=0)
    seen = []
    for _ in range(200):
        _, _, _, _, info = env.step(np.zeros(6, np.float32))
        seen.append(info["visible"])
    seen = np.array(seen)
    assert np.all(seen.all(axis=1) | ~seen.any(axis=1))  # all points or none
    assert 0.25 < np.mean(~seen.any(axis=1)) < 0.75  # 7 sigma of 200 frames at 0.5


@pytest.mark.parametrize("value", [1.0, -0.1, np.nan])
def test_bad_dropout_raises_naming_it(value):
    with pytest.raises(ValueError, match="dropout"):
        gym.make("vsenvs/IBVS3D-v1", dropout=value)


def test_channel_first_latency_steps_repeat_the_first_measurement():
    values = iter(np.arange(10.0))

    def count(rng):
        return Measurement(np.array([next(values)]), np.True_)

    channel = MeasurementChannel(count, Realism(latency=0.2, control_period=0.1))
    rng = np.random.default_rng(0)
    readings = [channel.reset(np.zeros(1), rng, rng).value[0]]
    readings += [channel.read().value[0] for _ in range(5)]
    assert readings == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]


def test_intrinsics_error_maps_points_as_project_then_back_project():
    camera = CameraModel.from_fovy(640, 480, 42.5)
    perceived = camera.perceived((0.05, -0.03, 0.02, -0.04))
    points = np.random.default_rng(0).uniform([-0.2, -0.2, 0.3], [0.2, 0.2, 1.0], (20, 3))
    pixels, depth, _ = camera.project(points)
    np.testing.assert_allclose(
        points @ camera.seen_as(perceived).T, perceived.back_project(pixels, depth), atol=1e-12
    )
    assert np.array_equal(camera.seen_as(camera.perceived(0.0)), np.eye(3))


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        ("vsenvs/PBVSArm-v1", {"noise_px": 0.0}),
        ("vsenvs/IBVS3D-v1", {"depth_noise": 0.0, "robot": "ideal"}),
        ("vsenvs/IBVS2DArm-v1", {"noise_px": 0.0}),
    ],
)
def test_intrinsics_error_biases_the_measurement_and_bad_values_raise(env_id, kwargs):
    exact = gym.make(env_id, **kwargs)
    biased = gym.make(env_id, intrinsics_error=0.05, **kwargs)
    _, info = exact.reset(seed=2)
    _, biased_info = biased.reset(seed=2)
    np.testing.assert_array_equal(info["error_true"], biased_info["error_true"])
    gap = np.abs(np.asarray(info["error_measured"]) - biased_info["error_measured"]).max()
    assert gap > 1e-4
    for bad in (0.5, np.nan, (0.1, 0.1)):
        with pytest.raises(ValueError, match="intrinsics_error"):
            gym.make(env_id, intrinsics_error=bad, **kwargs)


def test_ibvs_command_above_the_velocity_limits_is_saturated():
    env = gym.make("vsenvs/IBVS3D-v1", robot="ideal")
    observation, _ = env.reset(seed=0)
    v_max, w_max = observation["velocity_limits"]
    scale = env.unwrapped.action_scale
    inside = np.array([0.5 * v_max, 0, 0, 0.5 * w_max, 0, 0]) / scale
    _, _, _, _, info = env.step(inside.astype(np.float32))
    assert not info["saturated"]
    _, _, _, _, info = env.step(np.ones(6, np.float32))  # |v| = sqrt(3) v^M
    assert info["saturated"]


def test_ibvs_on_the_iiwa_is_saturated_above_its_jacobian_limits():
    env = gym.make("vsenvs/IBVS3D-v1", robot="iiwa7")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.ones(6, np.float32))
    assert info["saturated"]
    assert np.linalg.norm(info["twist"][:3]) > info["velocity_limits"][0]


def test_cable_motor_at_top_speed_is_saturated():
    env = gym.make("vsenvs/CableRobot-v1")
    env.reset(seed=0)
    assert not env.step(np.array([0.2, -0.1, 0.0], np.float32))[4]["saturated"]
    assert env.step(np.array([1.0, 0.0, 0.0], np.float32))[4]["saturated"]


def test_pbvs_servo_slowing_the_joints_is_saturated():
    """One corner of the action box: at a third of the joint speed limits from the start,
    far beyond them 0.02 rad from the wrist singularity (joint 5 at 0 aligns joints 4 and 6),
    where the servo slows the joints and reports it. The arm is put there directly."""
    env = gym.make("vsenvs/PBVSArm-v1", max_lost_frames=10**6)
    arm = env.unwrapped.arm
    for wrist, saturated in ((None, False), (0.02, True)):
        env.reset(seed=0)
        if wrist is not None:
            q = arm.q
            q[4] = wrist
            arm.set_configuration(q)
        *_, info = env.step(np.ones(6, np.float32))
        assert info["saturated"] == saturated == (info["joint_speed_scale"] < 1), wrist
        assert not info["at_joint_limit"]


def test_a_key_reported_twice_is_an_error():
    info = {"saturated": False}
    with pytest.raises(RuntimeError, match="saturated"):
        merge_info(info, {"saturated": True, "twist": 0}, "plant")
    assert merge_info(info, {"twist": 0}, "plant") == {"saturated": False, "twist": 0}


def _imaged_sensor(frames: list[int]):
    """A sensor whose k-th measurement is the value k with an image filled with k."""

    def measure(rng: np.random.Generator) -> Measurement:
        frames.append(len(frames))
        k = frames[-1]
        return Measurement(np.array([float(k)]), np.True_, np.full((2, 2, 3), k, np.uint8))

    return measure


def test_the_image_travels_with_its_measurement_through_latency():
    channel = MeasurementChannel(_imaged_sensor([]), Realism(latency=2.0, control_period=1.0))
    rng = np.random.default_rng(0)
    first = channel.reset(np.zeros(1), rng, rng)
    assert first.image is not None and np.all(first.image == 0)
    for step in range(1, 6):
        reading = channel.read()
        delivered = max(step - 2, 0)
        assert reading.value[0] == delivered and np.all(reading.image == delivered)


def test_a_dropped_frame_has_no_image_and_the_last_one_is_held():
    channel = MeasurementChannel(_imaged_sensor([]), Realism(dropout=0.5))
    rng = np.random.default_rng(3)
    reading = channel.reset(np.zeros(1), rng, np.random.default_rng(4))
    last = None if reading.lost_frames else 0
    held = 0
    for step in range(1, 40):
        reading = channel.read()
        if reading.lost_frames:  # dropped: the image of the last delivered frame, or none yet
            assert (reading.image is None) if last is None else np.all(reading.image == last)
            held += last is not None
        else:
            assert np.all(reading.image == step)
            last = step
    assert held > 0


def test_a_channel_read_before_its_first_reset_is_an_error():
    """The episode's noise and dropout streams come with the reset: none exist before it."""
    channel = MeasurementChannel(
        lambda rng: Measurement(rng.normal(size=3), np.True_), Realism(control_period=0.1)
    )
    with pytest.raises(RuntimeError, match="before its first reset"):
        channel.read()
    rng = np.random.default_rng(0)
    assert channel.reset(np.zeros(3), rng, rng).seen_once
