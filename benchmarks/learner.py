"""SB3 PPO's training rate on an environment, and on a trivial one with the same spaces (the
learner's own cost): part of ``python -m benchmarks speed``."""

from __future__ import annotations

import time

import gymnasium as gym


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


def ppo_rate(make_env, steps: int) -> dict[str, float]:
    """SB3 PPO (MLP, 2 envs, n_steps 256) training for ``steps`` steps: ``steps``, ``seconds``,
    the ``env_seconds`` inside the envs' steps and resets, and their ``resets``."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger

    torch.set_num_threads(1)
    clock = {"env_seconds": 0.0, "resets": 0}
    venv = make_vec_env(lambda: _Clock(make_env(), clock), n_envs=2, seed=0)
    policy = (
        "MultiInputPolicy" if isinstance(venv.observation_space, gym.spaces.Dict) else "MlpPolicy"
    )
    model = PPO(policy, venv, n_steps=256, batch_size=128, n_epochs=4, seed=0, device="cpu")
    model.set_logger(Logger(folder=None, output_formats=[]))  # no SB3 log folder in the temp dir
    clock.update(env_seconds=0.0, resets=0)  # the model's first reset is not training
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    venv.close()
    return {"steps": steps, "seconds": wall, **clock}
