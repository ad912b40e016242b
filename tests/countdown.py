"""Tiny environments whose episodes are known in advance, for the SB3 vector adapter's tests
(tests/test_sb3_vec.py): :class:`Countdown`, one Gymnasium env, and :class:`BatchedCountdown`,
the same task natively batched as a ``gymnasium.vector.VectorEnv`` (no sub-environments).

Importing this module registers ``countdown/Countdown-v1`` with both, the batched one as its
``vector_entry_point``, as rl_zoo3's ``--gym-packages countdown`` imports it.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

#: Reward of the step that ends an episode by termination, on top of the action's.
TERMINAL = 10.0
ID = "countdown/Countdown-v1"
#: Time limit of the registered ID (episodes of :data:`LENGTH` steps end by termination).
MAX_EPISODE_STEPS = 6
LENGTH = 4


def observation_space(dict_obs: bool) -> spaces.Space:
    """``[t, x]``: steps taken and the start plus the actions' sum (a Dict of them or a Box)."""
    if dict_obs:
        t = spaces.Box(0.0, np.inf, (1,), np.float32)
        return spaces.Dict({"t": t, "x": spaces.Box(-np.inf, np.inf, (1,), np.float32)})
    return spaces.Box(-np.inf, np.inf, (2,), np.float32)


ACTION_SPACE = spaces.Box(-1.0, 1.0, (1,), np.float32)


class Countdown(gym.Env):
    """Episodes of ``length`` steps, then terminated with reward ``TERMINAL``; every step's
    reward is its action; the observation is ``[t, x]`` (:func:`observation_space`), ``x``
    starting uniform in [-1, 1] at reset; its ``rgb_array`` frames show ``t``."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"]}

    def __init__(
        self, length: int = LENGTH, dict_obs: bool = False, render_mode: str | None = None
    ) -> None:
        self.length = length
        self.render_mode = render_mode
        self.dict_obs = dict_obs
        self.observation_space = observation_space(dict_obs)
        self.action_space = ACTION_SPACE
        self.t, self.x = 0, 0.0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.t, self.x = 0, float(self.np_random.uniform(-1.0, 1.0))
        return self._observation(), {"start": self.x}

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        self.t += 1
        self.x += float(action[0])
        terminated = self.t >= self.length
        reward = float(action[0]) + (TERMINAL if terminated else 0.0)
        return (
            self._observation(),
            reward,
            terminated,
            False,
            {"t": self.t, "is_success": terminated},
        )

    def render(self) -> np.ndarray:
        """A 2 x 2 frame whose pixels are the step count."""
        return np.full((2, 2, 3), self.t, dtype=np.uint8)

    def _observation(self) -> Any:
        if self.dict_obs:
            return {"t": np.float32([self.t]), "x": np.float32([self.x])}
        return np.float32([self.t, self.x])


class BatchedCountdown(VectorEnv):
    """:class:`Countdown` batched with NumPy (its time limit built in), resetting in the step
    that ends an episode (``SAME_STEP``); it has no sub-environments, hence no ``get_attr``."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int,
        length: int = LENGTH,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        autoreset_mode: AutoresetMode = AutoresetMode.SAME_STEP,
    ) -> None:
        if AutoresetMode(autoreset_mode) is not AutoresetMode.SAME_STEP:  # the vsenvs convention
            raise ValueError(f"BatchedCountdown resets in SAME_STEP only, got {autoreset_mode}")
        self.num_envs, self.length, self.max_episode_steps = num_envs, length, max_episode_steps
        self.single_observation_space = observation_space(False)
        self.single_action_space = ACTION_SPACE
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, num_envs
        )
        self.action_space = gym.vector.utils.batch_space(ACTION_SPACE, num_envs)
        self.render_mode = None
        self.t = np.zeros(num_envs, dtype=int)
        self.x = np.zeros(num_envs)
        self._rng = np.random.default_rng()

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.t[:] = 0
        self.x = self._rng.uniform(-1.0, 1.0, self.num_envs)
        return self._observations(), {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        self.t += 1
        self.x += actions[:, 0]
        terminated = self.t >= self.length
        truncated = self.t >= self.max_episode_steps
        rewards = actions[:, 0] + TERMINAL * terminated
        done = terminated | truncated
        # SAME_STEP: a finished episode's last info is in final_info, its reset's at the top
        info: dict[str, Any] = {"is_success": terminated, "_is_success": ~done}
        if done.any():
            info["final_obs"] = np.array([None] * self.num_envs, dtype=object)
            for i in np.flatnonzero(done):
                info["final_obs"][i] = self._observations()[i]
            info["_final_obs"] = done
            info["final_info"] = {"is_success": terminated, "_is_success": done}
            info["_final_info"] = done
            self.t[done] = 0
            self.x[done] = self._rng.uniform(-1.0, 1.0, int(done.sum()))
        return self._observations(), rewards, terminated, truncated, info

    def _observations(self) -> np.ndarray:
        return np.stack([self.t, self.x], axis=1).astype(np.float32)


gym.register(
    ID,
    entry_point="countdown:Countdown",
    vector_entry_point="countdown:BatchedCountdown",
    max_episode_steps=MAX_EPISODE_STEPS,
)
