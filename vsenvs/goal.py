"""Goal-conditioned variants of the PBVS and 3-D IBVS tasks, for SB3's ``HerReplayBuffer``.

HER (hindsight experience replay) relabels stored transitions with goals reached later, so it
needs the goal apart from the rest of the observation and the reward as a function of the
goals: a ``Dict`` observation ``observation`` / ``achieved_goal`` / ``desired_goal`` and a
vectorised ``compute_reward(achieved_goal, desired_goal, info)`` that equals the step reward,
with ``compute_terminated`` / ``compute_truncated`` beside it (Gymnasium-Robotics' ``GoalEnv``
interface). :class:`GoalConditioned` adds them to a task; the variants register as
``vsenvs/PBVSArmGoal-v1`` and ``vsenvs/IBVS3DGoal-v1``.

The goals are what the sensor measures (the policy sees nothing privileged), so the reward is
the negative *measured* error; success, termination and everything in ``info`` are the base
task's (true error).

Contexts (docs/contexts.md) work as on the task (``context=``, ``info["context"]``), but a
goal variant refuses ``context_visible=True`` (a ``ValueError``): the goal spaces are built
from the task's observation space, so appending the context there would make it part of the
goals HER relabels. It also refuses ``obs_type`` other than ``"state"``: its goals are the
measured state, and an image is no goal HER can relabel by a distance.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, cast

import gymnasium as gym
import numpy as np

from controllers.geometry import exp_so3, log_so3
from vsenvs.envs.base import ServoEnv, project
from vsenvs.envs.ibvs3d import IBVS3DEnv
from vsenvs.envs.pbvs_arm import PBVSArmEnv
from vsenvs.sensors.channel import Reading

__all__ = ["GoalConditioned", "IBVS3DGoalEnv", "PBVSArmGoalEnv", "batched_pbvs_error"]


class GoalConditioned(ServoEnv):
    """Mixin over a :class:`~vsenvs.envs.base.ServoEnv` task: goal observation and reward.

    A subclass (``class X(GoalConditioned, Task)``) implements :meth:`goal_spaces`,
    :meth:`goal_observation` (from the task's own observation), :meth:`goal_distance` and
    :meth:`goal_reached` (the task's success test on goals); the step reward is
    ``compute_reward`` of the observed goals, termination is the task's.
    ``context_visible=True`` is refused (module docstring).
    """

    context_observable = False
    #: The task's (both goal tasks end on success unless told not to).
    terminate_on_success: bool

    def __init__(self, **kwargs: Any) -> None:
        if kwargs.get("obs_type", "state") != "state":
            raise ValueError(
                f"obs_type={kwargs['obs_type']!r}: a goal variant observes the state only "
                "(its goals are the measured state); use the task's ID for pixels"
            )
        # The task's __init__, next in the MRO, takes the kwargs (not ServoEnv's positionals).
        super().__init__(**kwargs)  # type: ignore[call-arg]
        #: The task's own observation space (its observations are projected onto it first).
        self.task_observation_space = self.observation_space
        observation, goal = self.goal_spaces()
        self.observation_space = gym.spaces.Dict(
            {"observation": observation, "achieved_goal": goal, "desired_goal": goal}
        )
        self._goals: tuple[np.ndarray, np.ndarray] | None = None

    @abstractmethod
    def goal_spaces(self) -> tuple[gym.spaces.Box, gym.spaces.Box]:
        """``(observation space, goal space)``."""

    @abstractmethod
    def goal_observation(self, task_observation: Any, reading: Reading) -> dict[str, np.ndarray]:
        """The three float32 arrays of the goal observation from the task's observation (in
        its space) and the sensor's reading it was made from."""

    @abstractmethod
    def goal_distance(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """Task error between goals ``(..., k)`` (float64), shape ``(...)``."""

    @abstractmethod
    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """The task's success tolerance met between goals ``(..., k)``, bool of shape ``(...)``."""

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
    ) -> np.ndarray:
        """``-goal_distance(achieved_goal, desired_goal)``, over any leading batch axes.

        ``info`` (a dict, or an array of dicts for a batch) is not used: the reward depends on
        the goals only, so relabelled goals get the reward they would have earned.
        """
        del info
        return -self.goal_distance(*_goal_pair(achieved_goal, desired_goal))

    def compute_terminated(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
    ) -> np.ndarray:
        """Whether reaching ``desired_goal`` ends the episode, over any leading batch axes.

        True where :meth:`goal_reached` and the task ends on success (``terminate_on_success``):
        the step's success termination evaluated on the goals, equal to it when the goals are
        measured without error. The task's other endings (target lost, joint limit) depend on
        the state, not on the goals, and stay out. ``info`` is not used.
        """
        del info
        reached = self.goal_reached(*_goal_pair(achieved_goal, desired_goal))
        return np.logical_and(reached, self.terminate_on_success)

    def compute_truncated(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
    ) -> np.ndarray:
        """All False, shape of the batch: truncation is the registered time limit's, never the
        goals'. ``info`` is not used."""
        del info
        achieved, _ = _goal_pair(achieved_goal, desired_goal)
        return np.zeros(achieved.shape[:-1], dtype=bool)

    # -- ServoEnv hooks ------------------------------------------------------------------------
    def _observe(self, reading: Reading) -> tuple[Any, dict[str, Any]]:
        # The task's _observe, next in the MRO, is the one called (ServoEnv's is abstract).
        task_observation, info = super()._observe(reading)  # type: ignore[safe-super]
        task_observation = project(self.task_observation_space, task_observation)
        observation = self.goal_observation(task_observation, reading)
        self._goals = (observation["achieved_goal"], observation["desired_goal"])
        return observation, info

    def _reward_and_termination(self, info: dict[str, Any]) -> tuple[float, bool]:
        _, terminated = super()._reward_and_termination(info)  # type: ignore[safe-super]
        if self._goals is None:
            raise RuntimeError(f"{type(self).__name__}: a reward before the first observation")
        return float(self.compute_reward(*self._goals, info)), terminated


class IBVS3DGoalEnv(GoalConditioned, IBVS3DEnv):
    """## Description

    :class:`~vsenvs.envs.ibvs3d.IBVS3DEnv` (paper 002) with a goal observation for HER. The goal
    is the feature vector: ``achieved_goal`` the measured ``s``, ``desired_goal`` ``s*``.

    ## Observation Space

    ``Dict``, float32: ``observation`` (3n + 2,) the measured ``s`` (m) and ``(v^M, w^M)``
    (m/s, rad/s); ``achieved_goal`` (3n,) the measured ``s`` (m); ``desired_goal`` (3n,) ``s*``
    (m).

    ## Rewards

    ``-|s - s*| / sqrt(n)`` of the goals, the *measured* ``e_M`` (m): ``compute_reward``.
    (:class:`IBVS3DEnv` rewards the true ``e_M``; success is on the true error in both.)

    ## Starting State, Episode End, Arguments

    As :class:`~vsenvs.envs.ibvs3d.IBVS3DEnv`.

    ## Version History

    * v1: each reset's seed spawns one random stream per consumer (start, context, noise,
      dropout, disturbance: docs/architecture.md), so seeded episodes differ from v0's;
      dynamics, rewards, spaces and kwargs are unchanged.
    * v0: initial version.
    """

    def goal_spaces(self) -> tuple[gym.spaces.Box, gym.spaces.Box]:
        task = cast(gym.spaces.Dict, self.observation_space)  # IBVS3DEnv's, a Dict of Boxes
        features = cast(gym.spaces.Box, task["features"])
        limits = cast(gym.spaces.Box, task["velocity_limits"])
        observation = gym.spaces.Box(
            np.concatenate([features.low, limits.low]),
            np.concatenate([features.high, limits.high]),
            dtype=np.float32,
        )
        return observation, features

    def goal_observation(
        self, task_observation: dict[str, np.ndarray], reading: Reading
    ) -> dict[str, np.ndarray]:
        del reading
        features = task_observation["features"]
        return {
            "observation": np.concatenate([features, task_observation["velocity_limits"]]),
            "achieved_goal": features.copy(),
            "desired_goal": task_observation["target"].copy(),
        }

    def goal_distance(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """``e_M = |s - s*| / sqrt(n)`` (m), 002 Eq. (80)."""
        return np.linalg.norm(achieved - desired, axis=-1) / np.sqrt(self.n_points)

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """``e_M < success_tolerance`` (m), the task's success test."""
        return self.goal_distance(achieved, desired) < self.success_tolerance


class PBVSArmGoalEnv(GoalConditioned, PBVSArmEnv):
    """## Description

    :class:`~vsenvs.envs.pbvs_arm.PBVSArmEnv` (paper 000) with a goal observation for HER. The
    goal is the board pose in the camera as ``(t, log R)``: ``achieved_goal`` the sensor's
    estimate ``T^c_o`` (the sensor's raw measurement), ``desired_goal`` the recorded
    ``T^{c*}_o``; the task's ``y`` is ``pbvs_error(T^c_o, T^{c*}_o)`` (docs/paper000.md §1.4)
    in either ``error_coordinates``.

    ## Observation Space

    ``Dict``, float32, each ``(6,)`` ``(t (m), theta u (rad))``: ``observation`` and
    ``achieved_goal`` the estimated ``T^c_o`` (the last detection while the board is not
    seen), ``desired_goal`` ``T^{c*}_o``.

    ## Rewards

    ``-|y|`` of ``y = pbvs_error`` between the goals (:func:`batched_pbvs_error`), the
    *measured* error (mixed units, as :class:`PBVSArmEnv`'s reward of the true error).

    ## Starting State, Episode End, Arguments

    As :class:`~vsenvs.envs.pbvs_arm.PBVSArmEnv`.

    ## Version History

    * v1: each reset's seed spawns one random stream per consumer (start, context, noise,
      dropout, disturbance: docs/architecture.md), so seeded episodes differ from v0's;
      dynamics, rewards, spaces and kwargs are unchanged.
    * v0: initial version.
    """

    def goal_spaces(self) -> tuple[gym.spaces.Box, gym.spaces.Box]:
        task = cast(gym.spaces.Box, self.observation_space)  # PBVSArmEnv's Box
        return task, task

    def goal_observation(self, task_observation: np.ndarray, reading: Reading) -> dict[str, Any]:
        del task_observation
        T_c_o = reading.value if reading.seen_once else self.goal_pose
        high = cast(gym.spaces.Box, self.task_observation_space).high
        achieved = np.clip(_pose_vector(T_c_o), -high, high).astype(np.float32)
        return {
            "observation": achieved,
            "achieved_goal": achieved.copy(),
            "desired_goal": _pose_vector(self.goal_pose).astype(np.float32),
        }

    def goal_distance(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """``|y|`` of ``y = pbvs_error(achieved, desired)`` (mixed units, docs/paper000.md §1.4)."""
        return np.linalg.norm(batched_pbvs_error(achieved, desired), axis=-1)

    def goal_reached(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """``|y_t| < tolerance[0]`` (m), ``|y_r| < tolerance[1]`` (rad): docs/paper000.md §1.4."""
        y = batched_pbvs_error(achieved, desired)
        t_err, r_err = np.linalg.norm(y[..., :3], axis=-1), np.linalg.norm(y[..., 3:], axis=-1)
        return (t_err < self.tolerance[0]) & (r_err < self.tolerance[1])


def batched_pbvs_error(T_c_o: np.ndarray, T_cstar_o: np.ndarray) -> np.ndarray:
    """:func:`controllers.geometry.pbvs_error` over a batch of poses given as ``(t, theta u)``.

    ``T_c_o``, ``T_cstar_o``: ``(..., 6)`` object poses in the current and the desired camera
    (m, rad). Returns ``(..., 6)``: ``y_t = R^c_o (R^{c*}_o)^T t^{c*}_o - t^c_o`` (m) and
    ``y_r = log(R^{c*}_o (R^c_o)^T)`` (rad), docs/paper000.md §1.4 item 2.
    """
    a, d = (np.asarray(x, dtype=float) for x in (T_c_o, T_cstar_o))
    if a.shape != d.shape or a.shape[-1:] != (6,):
        raise ValueError(f"poses must both have shape (..., 6), got {a.shape} and {d.shape}")
    shape = a.shape
    a, d = a.reshape(-1, 6), d.reshape(-1, 6)
    R_co, R_so = exp_so3(a[:, 3:]).reshape(-1, 3, 3), exp_so3(d[:, 3:]).reshape(-1, 3, 3)
    y_t = np.einsum("nij,nkj,nk->ni", R_co, R_so, d[:, :3]) - a[:, :3]
    y_r = log_so3(np.einsum("nij,nkj->nik", R_so, R_co)).reshape(-1, 3)
    return np.concatenate([y_t, y_r], axis=1).reshape(shape)


def _goal_pair(achieved_goal: Any, desired_goal: Any) -> tuple[np.ndarray, np.ndarray]:
    """Both goals as float64 arrays of one shape ``(..., k)``."""
    achieved = np.asarray(achieved_goal, dtype=float)
    desired = np.asarray(desired_goal, dtype=float)
    if achieved.shape != desired.shape or achieved.ndim == 0:
        raise ValueError(f"goal shapes differ or are scalar: {achieved.shape} and {desired.shape}")
    return achieved, desired


def _pose_vector(T: np.ndarray) -> np.ndarray:
    """``(t, theta u)`` of a 4x4 pose (m, rad)."""
    return np.concatenate([T[:3, 3], log_so3(T[:3, :3])])
