"""Wrappers for robustness studies: conditions a policy was not designed or trained for."""

from __future__ import annotations

from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np


class ActionLatency(gym.Wrapper):
    """Apply each action ``steps`` control periods late (zero velocity until the first arrives).

    Every vsenvs action is a velocity held for one period, so the zero action holds the
    plant still; a real loop's transport delay (image transfer, PnP, the robot interface) is
    modelled as a whole number of periods.
    """

    def __init__(self, env: gym.Env, steps: int = 1) -> None:
        if steps < 1:
            raise ValueError(f"latency must be at least one step, got {steps}")
        if not isinstance(env.action_space, gym.spaces.Box):
            raise TypeError(f"ActionLatency needs a Box action space, got {env.action_space}")
        super().__init__(env)
        self._box: gym.spaces.Box = env.action_space
        self.steps = steps
        self._queue: deque[np.ndarray] = deque()

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        zero = np.zeros(self._box.shape, dtype=self._box.dtype)
        self._queue = deque([zero] * self.steps)
        return self.env.reset(**kwargs)

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action, dtype=self.action_space.dtype)
        if action.shape != self.action_space.shape or not np.all(np.isfinite(action)):
            # Checked now, not when the delayed action reaches the env.
            raise ValueError(f"action must be finite with shape {self.action_space.shape}")
        self._queue.append(action)
        observation, reward, terminated, truncated, info = self.env.step(self._queue.popleft())
        return observation, float(reward), terminated, truncated, info
