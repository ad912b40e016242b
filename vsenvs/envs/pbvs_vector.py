"""The PBVS task of paper 000 batched: N UR10e arms servoed on their checkerboards.

``gym.make_vec("vsenvs/PBVSArm-v1", num_envs=N, vectorization_mode="vector_entry_point",
sensor="keypoints", ...)``; every other kwarg as :class:`~vsenvs.envs.pbvs_arm.PBVSArmEnv`'s
except ``error_coordinates="euler"`` (the batch observes ``"log"``). A step is the single
environment's step on arrays (docs/vector.md): the flange servo
(:class:`~vsenvs.robots.arm.ArmBatch`), each camera at its own hand-eye mounting, the board's
corners projected from the true poses (:func:`~vsenvs.sensors.checkerboard.projected_corners`),
each copy's pixel noise drawn from its ``noise`` stream, the integer-pixel detector, then
SQPnP per copy (:func:`~vsenvs.sensors.checkerboard.estimate_pose`, OpenCV's: one call per
detected board, the part of the step that stays per copy), the channel
(:class:`~vsenvs.sensors.channel.BatchChannel`) and the task's errors
(:func:`~controllers.geometry.pbvs_error`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from controllers.geometry import inverse, pbvs_error
from vsenvs.camera import CameraModel
from vsenvs.envs.batched import BatchedServoEnv
from vsenvs.envs.board import CAMERA
from vsenvs.envs.pbvs_arm import PBVSArmEnv
from vsenvs.robots.arm import ArmBatch, servo_info
from vsenvs.sensors.channel import BatchChannel
from vsenvs.sensors.checkerboard import (
    detector_pixels,
    estimate_pose,
    projected_corners,
    with_pixel_noise,
)

__all__ = ["PBVSVectorEnv"]


class PBVSVectorEnv(BatchedServoEnv):
    """``num_envs`` copies of :class:`~vsenvs.envs.pbvs_arm.PBVSArmEnv` with
    ``sensor="keypoints"`` and ``error_coordinates="log"``, advanced together (module
    docstring); ``max_episode_steps`` and ``autoreset_mode`` as
    :class:`~vsenvs.envs.batched.BatchedServoEnv`'s."""

    copies: Sequence[PBVSArmEnv]

    def __init__(
        self,
        num_envs: int,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **kwargs: Any,
    ) -> None:
        for key, batched in (("sensor", "keypoints"), ("error_coordinates", "log")):
            if kwargs.get(key, batched) != batched:
                raise ValueError(
                    f"the batched PBVSArmEnv needs {key}={batched!r}, got {kwargs[key]!r}: use "
                    "gym.make_vec(..., vectorization_mode='sync') for the others"
                )
        super().__init__(lambda: PBVSArmEnv(**kwargs), num_envs, max_episode_steps, autoreset_mode)
        env, N = self.copies[0], self.num_envs
        names = env.context_space.names
        self.arm = ArmBatch(env.arm, N, "flange")
        self.camera_in_link = np.tile(np.eye(4), (N, 1, 1))  # each copy's hand-eye mounting
        self.T_world_board = np.tile(np.eye(4), (N, 1, 1))
        self.goal = np.tile(np.eye(4), (N, 1, 1))  # the pose the measured y is taken to
        self.noise_px = np.zeros(N)
        self.perceived: list[CameraModel] = [env.board_camera.perceived] * N
        self.context = {name: np.zeros(N) for name in names}
        self.context_observation = np.zeros((N, len(names)), dtype=np.float32)
        self._noise: list[np.random.Generator | None] = [None] * N
        self.channel = BatchChannel(N, env.realism, lambda seen: seen, (4, 4), ())

    def _load(self, i: int) -> None:
        env = self.copies[i]
        self.arm.load(i, env.arm)
        link = self.arm.chain.links(self.arm.q[i : i + 1])[
            0, -1
        ]  # the last link, as the chain has it
        self.camera_in_link[i] = inverse(link) @ env.sim.camera_pose(CAMERA)
        self.T_world_board[i] = env.T_world_board
        self.goal[i] = env.goal_pose
        self.noise_px[i] = env.board_camera.noise_px
        self.perceived[i] = env.board_camera.perceived
        for name, value in (env.context or {}).items():
            self.context[name][i] = value
        if env.context_visible:
            self.context_observation[i] = env.context_observation
        self._noise[i] = env.spawned.noise
        self.channel.load(i, env.channel, env.spawned.dropout)

    def _advance(
        self, actions: np.ndarray, clipped: np.ndarray
    ) -> tuple[Any, np.ndarray, np.ndarray, dict[str, Any]]:
        env = self.copies[0]
        servo = servo_info(self.arm.servo(actions * env.action_scale, env.control_period))
        T_world_camera = self.arm.site(self.camera_in_link)[0]
        T_c_o = inverse(T_world_camera) @ self.T_world_board  # each board in its camera, true
        estimates, seen = self._perceive(T_c_o)
        held, seen = self.channel.read(estimates, seen)
        y = np.where(self.channel.seen_once[:, None], pbvs_error(held, self.goal), 0.0)
        y_true = pbvs_error(T_c_o, env.T_cstar_o)
        t_err = np.sqrt((y_true[:, :3] ** 2).sum(axis=1))
        r_err = np.sqrt((y_true[:, 3:] ** 2).sum(axis=1))
        success = (t_err < env.tolerance[0]) & (r_err < env.tolerance[1])
        observation = y.astype(np.float32)
        if env.context_visible:
            observation = np.concatenate([observation, self.context_observation], axis=1)
        info = {
            "action_clipped": clipped,
            "context": {name: value.copy() for name, value in self.context.items()},
            **servo,
            "is_success": success,
            "error_true": y_true,
            "error_measured": y,
            "translation_error": t_err,
            "rotation_error": r_err,
            "target_visible": seen,
            "lost_frames": self.channel.lost.copy(),
        }
        terminated = (env.terminate_on_success & success) | servo["at_joint_limit"]
        terminated |= self.channel.lost > env.max_lost_frames
        reward = -np.sqrt((y_true**2).sum(axis=1))
        return self._project(observation), reward, terminated, info

    def _perceive(self, T_c_o: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The keypoint sensor of every copy: ``(estimated T^c_o (N, 4, 4), detected (N,))``
        (the identity where the board was not detected, as a lost measurement holds)."""
        env = self.copies[0]
        pixels, detected = projected_corners(T_c_o, env.camera, env.board)
        for i in np.flatnonzero(detected & (self.noise_px > 0)).tolist():
            rng = self._noise[i]
            assert rng is not None
            pixels[i] = with_pixel_noise(pixels[i], float(self.noise_px[i]), rng)
        pixels = detector_pixels(pixels, env.camera)
        estimates = np.tile(np.eye(4), (self.num_envs, 1, 1))
        seen = np.zeros(self.num_envs, dtype=bool)
        for i in np.flatnonzero(detected).tolist():
            found = estimate_pose(pixels[i], self.perceived[i], env.board)
            if found is not None:
                estimates[i], seen[i] = found, True
        return estimates, seen
