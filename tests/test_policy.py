"""The ``Policy`` base (docs/architecture.md): batching, dict observations, normalisation,
memory."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from controllers import Policy, env_attribute


class Counter(Policy):
    """Action = (step count, first obs entry, 10): a stateful law whose memory is visible."""

    def __init__(self, action_scale=1.0, observation_shape=(2,)):
        super().__init__(action_scale, observation_shape)

    def initial_memory(self):
        return 0

    def command(self, observation, memory):
        first = observation["a"][0] if isinstance(observation, dict) else observation[0]
        return np.array([memory, first, 10.0]) * 0.01, memory + 1


def test_single_and_batched_observations():
    policy = Counter()
    action, state = policy.predict(np.array([1.0, 2.0]))
    assert action.shape == (3,) and action.dtype == np.float32 and state == (1,)
    actions, state = policy.predict(np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]))
    assert actions.shape == (3, 3) and state == (1, 1, 1)
    assert np.allclose(actions[:, 1], [0.01, 0.03, 0.05])


def test_memory_is_carried_and_reset_per_env_on_episode_start():
    policy = Counter()
    obs = np.zeros((3, 2))
    _, state = policy.predict(obs)
    _, state = policy.predict(obs, state)
    assert state == (2, 2, 2)
    actions, state = policy.predict(obs, state, episode_start=np.array([False, True, False]))
    assert np.allclose(actions[:, 0], [0.02, 0.0, 0.02]) and state == (3, 1, 3)
    _, state = policy.predict(obs, state=None)  # no state: every env starts fresh
    assert state == (1, 1, 1)
    _, state = policy.predict(obs, state, episode_start=True)  # one flag for every env
    assert state == (1, 1, 1)
    with pytest.raises(ValueError, match="episode_start has 2 entries for 3 envs"):
        policy.predict(obs, state, episode_start=np.array([True, False]))


def test_dict_observations():
    policy = Counter(observation_shape={"a": (2,), "b": (3,)})
    action, _ = policy.predict({"a": np.array([7.0, 0.0]), "b": np.zeros(3)})
    assert action.shape == (3,) and np.isclose(action[1], 0.07)
    actions, _ = policy.predict({"a": np.ones((4, 2)), "b": np.zeros((4, 3))})
    assert actions.shape == (4, 3)
    with pytest.raises(ValueError, match="batch size"):
        policy.predict({"a": np.ones((4, 2)), "b": np.zeros((2, 3))})
    with pytest.raises(ValueError, match="dict"):
        policy.predict(np.zeros(2))


@pytest.mark.parametrize(
    ("observation", "message"),
    [
        (np.zeros(3), "shape"),
        (np.zeros((2, 3)), "shape"),
        (np.zeros((2, 2, 2)), "shape"),
        (np.array([np.nan, 0.0]), "NaN"),
        (np.array([[0.0, 0.0], [np.inf, 0.0]]), "NaN or inf"),
    ],
)
def test_bad_observations_raise(observation, message):
    with pytest.raises(ValueError, match=message):
        Counter().predict(observation)


def test_normalisation_and_saturation_keep_direction():
    policy = Counter(action_scale=np.array([0.1, 0.2, 0.4]))
    assert np.allclose(policy.normalise(np.array([0.05, -0.1, 0.2])), [0.5, -0.5, 0.5])
    physical = np.array([0.3, -0.2, 0.1])  # 3x, -1x, 0.25x the scale
    action = policy.normalise(physical)
    assert np.isclose(np.max(np.abs(action)), 1.0)
    assert np.allclose(action * 3.0, physical / policy.action_scale)
    assert np.allclose(policy.normalise(np.zeros(3)), 0.0)


@pytest.mark.parametrize("scale", [0.0, -1.0, np.nan, [1.0, np.inf, 1.0]])
def test_bad_action_scale_raises(scale):
    with pytest.raises(ValueError, match="action_scale"):
        Counter(action_scale=scale)


class _Env(gym.Env):
    observation_space = gym.spaces.Box(-1.0, 1.0, (2,))
    action_space = gym.spaces.Box(-1.0, 1.0, (3,))
    action_scale = np.array([1.0, 2.0, 3.0])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), 0.0, True, False, {}


def test_env_attribute_through_wrappers_and_vec_envs():
    wrapped = gym.wrappers.TimeLimit(_Env(), max_episode_steps=5)
    assert np.array_equal(env_attribute(wrapped, "action_scale"), [1.0, 2.0, 3.0])
    vec = DummyVecEnv([_Env, _Env])
    assert np.array_equal(env_attribute(vec, "action_scale"), [1.0, 2.0, 3.0])


def test_single_observation_fast_path_equals_the_batched_path():
    """The single-observation path gives, bit for bit, row 0 of the batched path, with the same
    memory, for a Box and a Dict observation."""
    policy = Counter(action_scale=np.array([0.3, 0.02, 0.05]))
    obs = np.array([1.7, -2.0])
    single, state = policy.predict(obs, (4,), episode_start=np.array([False]))
    batched, batch_state = policy.predict(obs[None], (4,), episode_start=np.array([False]))
    assert single.dtype == batched.dtype == np.float32
    assert np.array_equal(single, batched[0]) and state == batch_state == (5,)
    _, state = policy.predict(obs, state, episode_start=np.array([True]))
    assert state == (1,)
    dict_policy = Counter(observation_shape={"a": (2,)})
    single, _ = dict_policy.predict({"a": obs})
    batched, _ = dict_policy.predict({"a": obs[None]})
    assert np.array_equal(single, batched[0])


# -- observations numpy cannot hold or float64 cannot compute (issue 12) ------------------------


def test_ragged_or_non_numeric_observations_are_named():
    """A ragged observation used to raise numpy's "inhomogeneous shape" message, a string one
    "ufunc 'isfinite' not supported"."""
    with pytest.raises(ValueError, match="observation"):
        Counter().predict([[1.0, 2.0], [3.0]])
    dict_policy = Counter(observation_shape={"a": (2,), "b": (2,)})
    with pytest.raises(ValueError, match="b must be an array"):
        dict_policy.predict({"a": [1.0, 2.0], "b": [[1.0], 2]})
    with pytest.raises(TypeError, match="observation"):
        Counter().predict(np.array(["1", "2"]))


class _Linear(Policy):
    """``gain * y``: homogeneous of degree 1 (``homogeneous = True`` set per test)."""

    def __init__(self, gain, homogeneous):
        super().__init__(1.0, (3,))
        self.gain, self.homogeneous = gain, homogeneous

    def command(self, observation, memory):
        return self.gain * np.asarray(observation, dtype=float), memory


Y = np.array([0.3, -1.2, 0.5])


@pytest.mark.parametrize("exponent", [0, 100, 600, 1020])
def test_a_homogeneous_law_is_rescaled_instead_of_overflowing(exponent):
    """``gain * y`` overflows for ``|y| ~ 1e300``; the action of ``2^k y`` is that of ``y``,
    bit for bit, saturated or not (a tiny gain keeps ``2^1020 y`` unsaturated)."""
    policy = _Linear(np.array([1e10, 3e10, -2e10]), homogeneous=True)
    assert np.array_equal(policy.predict(np.ldexp(Y, exponent))[0], policy.predict(Y)[0])
    tiny = _Linear(2.0**-1021, homogeneous=True)
    action = tiny.predict(np.ldexp(Y, exponent))[0]
    assert np.array_equal(action, np.ldexp(Y, exponent - 1021).astype(np.float32))
    with pytest.raises(ValueError, match="observation is too large"):
        _Linear(np.array([1e10, 3e10, -2e10]), homogeneous=False).predict(np.ldexp(Y, 1020))


class _Direction(Policy):
    """``y / |y|``: not homogeneous; ``|y|`` overflows (to a silent zero action) beyond 1e154."""

    def command(self, observation, memory):
        y = np.asarray(observation["y"], dtype=float)
        return y / np.linalg.norm(y), memory


def test_an_overflow_inside_a_law_is_a_value_error_naming_the_observation():
    policy = _Direction(1.0, {"y": (3,)})
    assert np.allclose(policy.predict({"y": Y * 1e150})[0], Y / np.linalg.norm(Y))
    with pytest.raises(ValueError, match=r"observation \(y\) is too large"):
        policy.predict({"y": Y * 1e200})
