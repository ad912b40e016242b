"""SB3 PPO's training rate on an environment, and on a trivial one with the same spaces (the
learner's own cost): part of ``python -m benchmarks speed``. The same for vector environments
(a native batch, docs/vector.md, through :class:`vsenvs.sb3_vec.SB3VecEnv`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space


class TrivialEnv(gym.Env):
    """An env with the spaces of another and no work: PPO's cost alone on those spaces."""

    def __init__(self, like: gym.Env, episode_steps: int) -> None:
        self.observation_space, self.action_space = like.observation_space, like.action_space
        self._obs = self.observation_space.sample()
        self._episode_steps, self._t = episode_steps, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._t = 0
        return self._obs, {}

    def step(self, action):
        self._t += 1
        return self._obs, 0.0, False, self._t >= self._episode_steps, {}


class TrivialVectorEnv(VectorEnv):
    """A vector env with the spaces and size of another and no work (``SAME_STEP``)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, like: VectorEnv, episode_steps: int) -> None:
        self.num_envs = like.num_envs
        self.single_observation_space = like.single_observation_space
        self.single_action_space = like.single_action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._obs = self.observation_space.sample()
        self._episode_steps, self._t = episode_steps, 0

    def reset(self, *, seed: Any = None, options: dict | None = None) -> tuple[Any, dict]:
        self._t = 0
        return self._obs, {}

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        self._t += 1
        done = np.full(self.num_envs, self._t >= self._episode_steps)
        info: dict[str, Any] = {}
        if done.all():  # every copy's episode ends at once: its last observation, then a reset
            self._t = 0
            final = np.empty(self.num_envs, dtype=object)
            for i in range(self.num_envs):
                obs = self._obs
                final[i] = {k: v[i] for k, v in obs.items()} if isinstance(obs, dict) else obs[i]
            info = {"final_obs": final, "_final_obs": done, "final_info": {}, "_final_info": done}
        zeros = np.zeros(self.num_envs)
        return self._obs, zeros, np.zeros(self.num_envs, bool), done, info


class _Clock(gym.Wrapper):
    """Wall time spent inside the wrapped env's ``step`` and ``reset``, and its episodes."""

    def __init__(self, env: gym.Env, totals: dict[str, float]) -> None:
        super().__init__(env)
        self._totals = totals

    def step(self, action):
        t0 = time.perf_counter()
        try:
            return self.env.step(action)
        finally:
            self._totals["env_seconds"] += time.perf_counter() - t0

    def reset(self, **kwargs):
        t0 = time.perf_counter()
        try:
            return self.env.reset(**kwargs)
        finally:
            self._totals["env_seconds"] += time.perf_counter() - t0
            self._totals["resets"] += 1


def ppo_rate(make_env, steps: int, n_envs: int = 2) -> dict[str, float]:
    """SB3 PPO (MLP, ``n_envs`` envs in a DummyVecEnv, 512 steps per rollout) training for
    ``steps`` steps: ``steps``, ``seconds``, the ``env_seconds`` inside the envs' steps and
    resets, and their ``resets``."""
    from stable_baselines3.common.env_util import make_vec_env

    clock = {"env_seconds": 0.0, "resets": 0}
    venv = make_vec_env(lambda: _Clock(make_env(), clock), n_envs=n_envs, seed=0)
    return _learn(venv, steps, clock)


def ppo_vector_rate(make_venv: Callable[[], VectorEnv], steps: int) -> dict[str, float]:
    """:func:`ppo_rate` on a vector environment (its copies are PPO's ``n_envs``) through
    :class:`~vsenvs.sb3_vec.SB3VecEnv`; ``env_seconds`` is the time inside its steps."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    from vsenvs.sb3_vec import SB3VecEnv

    clock = {"env_seconds": 0.0, "resets": 0}

    class Clocked(VecEnvWrapper):
        def reset(self) -> Any:
            return self.venv.reset()

        def step_wait(self) -> Any:
            t0 = time.perf_counter()
            try:
                return self.venv.step_wait()
            finally:
                clock["env_seconds"] += time.perf_counter() - t0

    return _learn(Clocked(SB3VecEnv(make_venv())), steps, clock)


def _learn(venv: Any, steps: int, clock: dict[str, float]) -> dict[str, float]:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    torch.set_num_threads(1)
    policy = (
        "MultiInputPolicy" if isinstance(venv.observation_space, gym.spaces.Dict) else "MlpPolicy"
    )
    n_steps = max(512 // venv.num_envs, 16)
    model = PPO(policy, venv, n_steps=n_steps, batch_size=128, n_epochs=4, seed=0, device="cpu")
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3 log folder in the temp dir
    clock.update(env_seconds=0.0, resets=0)  # the model's first reset is not training
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    venv.close()
    return {"steps": steps, "seconds": wall, **clock}
