"""Every vsenvs task as a DeepMind ``dm_env.Environment``, for dm_control and Acme users.

:func:`load` is this package's ``dm_control.suite.load``: it makes the registered Gymnasium
environment (``gym.make``, so the registration's ``TimeLimit`` applies) and adapts it with
:class:`DmEnvAdapter`. The specs come from the Gymnasium spaces (a ``Box`` becomes a
``BoundedArray``, a ``Dict`` a dict of them). ``TimeStep`` discounts follow dm_env: 1.0 on
every transition and on truncation (the time limit: the episode is cut, the state still has
value), 0.0 on termination (success, a lost target, a joint limit).

Seeds: the first ``reset`` resets the Gymnasium environment with ``seed``, later ones continue
its generator, so an adapter loaded with a seed repeats the episodes of
``env.reset(seed=seed)``, ``env.reset()``, ... of Gymnasium bit for bit.

dm_control's suite wrappers reach into a task's ``physics`` and ``task``: the adapter offers
both as far as they use them. ``physics.render(height, width, camera_id)`` renders the MuJoCo
scene (``camera_id=-1``, dm_control's default, is the scene camera of ``render()``), so
``pixels.Wrapper`` works; ``task.random`` (a ``RandomState`` seeded from ``seed``) and
``task.action_spec(physics)`` serve ``action_noise.Wrapper``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import dm_env
import gymnasium as gym
import numpy as np
from dm_env import specs

import vsenvs
from controllers import validate
from vsenvs.envs.base import SCENE_CAMERA

if TYPE_CHECKING:
    from vsenvs.envs.base import ServoEnv

__all__ = ["DmEnvAdapter", "Physics", "Task", "load", "space_spec"]


def load(env_id: str, seed: int | None = None, **kwargs: Any) -> DmEnvAdapter:
    """The registered ``env_id`` as a ``dm_env.Environment``.

    ``kwargs`` go to ``gym.make`` (the environment's kwargs, ``max_episode_steps``,
    ``render_mode``); ``seed`` seeds the first episode (None: fresh entropy).
    """
    env_id = validate.choice("env_id", env_id, vsenvs.ENV_IDS)
    return DmEnvAdapter(gym.make(env_id, **kwargs), seed=seed)


def space_spec(space: gym.Space, name: str) -> specs.Array | dict[str, Any]:
    """The dm_env spec of a Gymnasium ``Box`` (``BoundedArray``) or ``Dict`` (dict of specs)."""
    if isinstance(space, gym.spaces.Box):
        return specs.BoundedArray(space.shape, space.dtype, space.low, space.high, name=name)
    if isinstance(space, gym.spaces.Dict):
        return {key: space_spec(sub, key) for key, sub in space.spaces.items()}
    raise TypeError(f"{name}: no dm_env spec for a {type(space).__name__} space (Box or Dict)")


class Physics:
    """The part of dm_control's ``Physics`` that its suite wrappers use: rendering.

    Reads the simulation of the adapted environment (``env.unwrapped.sim``) at each call, so
    it always shows the current state.
    """

    def __init__(self, env: gym.Env) -> None:
        self._env = env

    def render(
        self, height: int = 240, width: int = 320, camera_id: int | str = -1, depth: bool = False
    ) -> np.ndarray:
        """``(height, width, 3)`` uint8 RGB (or ``(height, width)`` depth in m) of a camera.

        ``camera_id``: a camera's index or name in the MuJoCo model; -1 (dm_control's default,
        its free camera) is the environment's scene camera, the view of ``render()``.
        """
        sim = cast("ServoEnv", self._env.unwrapped).sim
        if isinstance(camera_id, str):
            name = camera_id
        else:
            index = validate.integer("camera_id", camera_id, -1, sim.model.ncam - 1)
            name = SCENE_CAMERA if index == -1 else sim.model.camera(index).name
        if not name:
            raise ValueError(f"camera_id {camera_id!r}: the camera has no name to render it by")
        height = validate.integer("height", height, 1)
        width = validate.integer("width", width, 1)
        return sim.render(name, width, height, depth=bool(depth))


class Task:
    """The part of dm_control's ``Task`` that its suite wrappers use: ``random`` (a
    ``np.random.RandomState``, e.g. for ``action_noise.Wrapper``) and ``action_spec``."""

    def __init__(self, action_spec: specs.Array | dict[str, Any], seed: int | None) -> None:
        self._action_spec = action_spec
        self.random = np.random.RandomState(seed)

    def action_spec(self, physics: Physics) -> specs.Array | dict[str, Any]:
        """The environment's action spec (the same for every ``physics``)."""
        return self._action_spec


class DmEnvAdapter(dm_env.Environment):
    """A Gymnasium environment behind the ``dm_env.Environment`` interface.

    ``step`` on a fresh adapter, or after a ``LAST`` step, resets (the dm_env contract).
    """

    def __init__(self, env: gym.Env, seed: int | None = None) -> None:
        self._env = env
        self._seed = None if seed is None else validate.integer("seed", seed, 0)
        self._observation_spec = space_spec(env.observation_space, "observation")
        self._action_spec = space_spec(env.action_space, "action")
        self._needs_reset = True
        self.physics = Physics(env)
        self.task = Task(self._action_spec, self._seed)

    @property
    def gym_env(self) -> gym.Env:
        """The adapted Gymnasium environment (for ``render()`` and its attributes)."""
        return self._env

    def reset(self) -> dm_env.TimeStep:
        """A ``FIRST`` step: the Gymnasium reset (seeded on the first call, see the module)."""
        observation, _ = self._env.reset(seed=self._seed)
        self._seed = None
        self._needs_reset = False
        return dm_env.restart(observation)

    def step(self, action: Any) -> dm_env.TimeStep:
        """One Gymnasium step; ``LAST`` with discount 0 on termination, 1 on truncation."""
        if self._needs_reset:
            return self.reset()
        observation, reward, terminated, truncated, _ = self._env.step(action)
        reward = float(reward)
        self._needs_reset = terminated or truncated
        if terminated:
            return dm_env.termination(reward, observation)
        if truncated:
            return dm_env.truncation(reward, observation)
        return dm_env.transition(reward, observation)

    def observation_spec(self) -> specs.Array | dict[str, Any]:
        return self._observation_spec

    def action_spec(self) -> specs.Array | dict[str, Any]:
        return self._action_spec

    def close(self) -> None:
        self._env.close()
