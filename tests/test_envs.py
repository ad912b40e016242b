"""The contract every registered ID meets (docs/architecture.md), as one grid over
``vsenvs.ENV_IDS``."""

from __future__ import annotations

import inspect
import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator

import vsenvs

COMMON_INFO = ("is_success", "error_true", "error_measured", "target_visible", "action_clipped")


def rollout(env: gym.Env, seed: int, steps: int = 5) -> list:
    observation, info = env.reset(seed=seed)
    trace = [observation, info["is_success"]]
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        observation, reward, terminated, truncated, info = env.step(
            rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        )
        trace += [observation, reward, terminated, truncated]
        if terminated or truncated:
            break
    return trace


def same(a: list, b: list) -> bool:
    return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))


def _equal(x, y) -> bool:
    if isinstance(x, dict):
        return x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)
    return bool(np.array_equal(x, y))


def test_registry_lists_every_id_under_the_namespace():
    assert vsenvs.ENV_IDS and all(re.fullmatch(r"vsenvs/\w+-v\d+", i) for i in vsenvs.ENV_IDS)
    for env_id in vsenvs.ENV_IDS:
        assert gym.spec(env_id).max_episode_steps > 0


@pytest.mark.parametrize("env_id", vsenvs.ENV_IDS)
def test_contract(env_id):
    env = gym.make(env_id)
    base = env.unwrapped
    assert isinstance(env.action_space, gym.spaces.Box)
    assert env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    assert base.action_scale.shape == env.action_space.shape and base.control_period > 0
    assert env.metadata["render_modes"] == ["rgb_array", "depth_array"]
    _, info = env.reset(seed=3)
    assert all(key in info for key in COMMON_INFO)
    assert same(rollout(env, 7), rollout(env, 7))
    assert not same(rollout(env, 7), rollout(env, 8))
    _, _, _, _, info = env.step(np.full(env.action_space.shape, 2.0, np.float32))
    assert info["action_clipped"]
    with pytest.raises(ValueError):
        env.step(np.full(env.action_space.shape, np.nan, np.float32))
    with pytest.raises(ValueError):
        env.step(np.zeros(env.action_space.shape[0] + 1, np.float32))
    env.close()
    env.close()


_INTERNAL_NAMES = ("plant", "sim", "frame_ok", "action_scale", "servo_site", "no_such_kwarg")


def _user_kwarg(env_id: str, name: str) -> bool:
    """``name`` is a kwarg a user may pass to some class of the env (the cable robot's
    ``action_scale``), not only a positional-only argument of the rig or the template."""
    cls = load_env_creator(gym.spec(env_id).entry_point)
    for klass in cls.__mro__:
        parameter = inspect.signature(klass.__init__).parameters.get(name)
        if parameter is not None and parameter.kind != parameter.POSITIONAL_ONLY:
            return True
    return False


@pytest.mark.parametrize(
    ("env_id", "name"),
    [
        (env_id, name)
        for env_id in vsenvs.ENV_IDS
        for name in _INTERNAL_NAMES
        if not _user_kwarg(env_id, name)
    ],
)
def test_an_unknown_kwarg_is_a_type_error_naming_it(env_id, name):
    """Even a kwarg named like an argument the task passes to the template (``plant``,
    ``sim``, ``frame_ok``, the arm rig's ``servo_site`` and ``action_scale``) is unknown to the
    user-facing constructor."""
    with pytest.raises(TypeError, match=f"unknown kwargs \\['{name}'\\]"):
        gym.make(env_id, **{name: 1})
