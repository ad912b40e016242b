"""The tasks on the rig of paper 000 batched: N UR10e arms servoed on their checkerboards.

``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", sensor="keypoints",
...)`` for ``vsenvs/PBVSArm-v1``, ``vsenvs/PBVSArmTracking-v1`` (``error_coordinates="log"``)
and ``vsenvs/IBVS2DArm-v1``; every other kwarg as the single environment's. A step is the
single environment's step on arrays (docs/vector.md): the arm's servo
(:class:`~vsenvs.robots.arm.ArmBatch`, at the flange or the camera), each camera at its own
hand-eye mounting, the board's corners projected from the true poses
(:func:`~vsenvs.sensors.checkerboard.projected_corners`), each copy's pixel noise drawn from
its ``noise`` stream, the integer-pixel detector, then SQPnP per copy
(:func:`~vsenvs.sensors.checkerboard.estimate_pose`, OpenCV's: one call per detected board,
the part of the step that stays a loop over the copies), the channel
(:class:`~vsenvs.sensors.channel.BatchChannel`) and the task's errors. The tracking task's
board motion is the single environment's own part, run on each copy with its arm placed where
the batch has it.
"""

from __future__ import annotations

from abc import abstractmethod
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from controllers.geometry import inverse, pbvs_error
from vsenvs.envs.base import with_context
from vsenvs.envs.batched import BatchedServoEnv
from vsenvs.envs.board import CAMERA, BoardArmEnv
from vsenvs.envs.ibvs2d_arm import IBVS2DArmEnv, corner_features, pixel_error
from vsenvs.envs.pbvs_arm import PBVSArmEnv
from vsenvs.envs.pbvs_tracking import PBVSArmTrackingEnv
from vsenvs.robots.arm import ArmBatch, servo_info
from vsenvs.sensors.channel import BatchChannel
from vsenvs.sensors.checkerboard import (
    detector_pixels,
    estimate_pose,
    projected_corners,
    with_pixel_noise,
)

__all__ = ["IBVS2DVectorEnv", "PBVSTrackingVectorEnv", "PBVSVectorEnv"]


class BoardArmVectorEnv(BatchedServoEnv):
    """``num_envs`` copies of a :class:`~vsenvs.envs.board.BoardArmEnv` task with
    ``sensor="keypoints"`` advanced together (module docstring): the rig, its keypoint sensor
    and the channel; a task gives the measurement of a detected board and its observation.
    ``max_episode_steps`` and ``autoreset_mode`` as
    :class:`~vsenvs.envs.batched.BatchedServoEnv`'s."""

    copies: Sequence[BoardArmEnv]
    BATCHED = {"sensor": "keypoints"}

    def __init__(self, num_envs: int, **kwargs: Any) -> None:
        super().__init__(num_envs, **kwargs)
        env, N = self.copies[0], self.num_envs
        site = env.plant.site  # type: ignore[attr-defined]
        self.arm = ArmBatch(env.arm, N, site)
        self.camera_in_site = np.tile(np.eye(4), (N, 1, 1))  # each copy's camera (mounting)
        self.T_world_board = np.tile(np.eye(4), (N, 1, 1))
        self.noise_px = np.zeros(N)
        self.perceived = [env.board_camera.perceived] * N
        self.channel = BatchChannel(N, env.realism, lambda seen: seen, self._value_shape(env), ())

    # -- what a task adds --------------------------------------------------------------------
    @staticmethod
    @abstractmethod
    def _value_shape(env: BoardArmEnv) -> tuple[int, ...]:
        """The shape of one copy's measured value."""

    @abstractmethod
    def _measurement(self, i: int, pixels: np.ndarray, T_c_o: np.ndarray) -> np.ndarray:
        """Copy ``i``'s measured value from its detected corner ``pixels`` and PnP pose."""

    @abstractmethod
    def _task(
        self, held: np.ndarray, T_c_o: np.ndarray, servo: dict[str, Any]
    ) -> tuple[Any, np.ndarray, np.ndarray, dict[str, Any]]:
        """``(observation, reward, terminated by the task, task info)`` of the held values and
        the true board poses ``T_c_o (N, 4, 4)``."""

    # -- the rig -----------------------------------------------------------------------------
    def _load(self, i: int) -> None:
        env = self.copies[i]
        self.arm.load(i, env.arm)
        servoed = env.sim.site_pose(self.arm.site_name)  # where the camera is on it, in MuJoCo
        self.camera_in_site[i] = inverse(servoed) @ env.sim.camera_pose(CAMERA)
        self.T_world_board[i] = env.T_world_board
        self.noise_px[i] = env.board_camera.noise_px
        self.perceived[i] = env.board_camera.perceived
        self.channel.load(i, env.channel, env.spawned.dropout)

    def _advance(
        self, actions: np.ndarray, clipped: np.ndarray
    ) -> tuple[Any, np.ndarray, np.ndarray, dict[str, Any]]:
        env = self.copies[0]
        servo = servo_info(self.arm.servo(actions * env.action_scale, env.control_period))
        moved = self._move_board()
        T_world_camera = self.arm.site_pose @ self.camera_in_site
        T_c_o = inverse(T_world_camera) @ self.T_world_board  # each board in its camera, true
        held, seen = self.channel.read(*self._perceive(T_c_o))
        observation, reward, terminated, task = self._task(held, T_c_o, servo)
        if env.context_visible:
            observation = with_context(observation, self.context_observation.copy())
        info = {
            "action_clipped": clipped,
            "context": {name: value.copy() for name, value in self.context.items()},
            **servo,
            **moved,
            **task,
            "target_visible": seen,
            "lost_frames": self.channel.lost.copy(),
        }
        terminated = terminated | servo["at_joint_limit"]
        terminated |= self.channel.lost > env.max_lost_frames
        return self._project(observation), reward, terminated, info

    def _move_board(self) -> dict[str, np.ndarray]:
        """The disturbance part's ``advance`` (regulation: the board stays)."""
        return {}

    def _perceive(self, T_c_o: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The keypoint sensor of every copy: ``(measured values, detected (N,))`` (zero
        where the board was not detected, as a lost measurement holds)."""
        env = self.copies[0]
        pixels, detected = projected_corners(T_c_o, env.camera, env.board)
        for i in np.flatnonzero(detected & (self.noise_px > 0)).tolist():
            rng = self._noise[i]
            assert rng is not None
            pixels[i] = with_pixel_noise(pixels[i], float(self.noise_px[i]), rng)
        pixels = detector_pixels(pixels, env.camera)
        values = np.zeros(self.channel.held.shape)
        seen = np.zeros(self.num_envs, dtype=bool)
        for i in np.flatnonzero(detected).tolist():
            found = estimate_pose(pixels[i], self.perceived[i], env.board)
            if found is not None:
                values[i], seen[i] = self._measurement(i, pixels[i], found), True
        return values, seen


class PBVSVectorEnv(BoardArmVectorEnv):
    """:class:`BoardArmVectorEnv` of :class:`~vsenvs.envs.pbvs_arm.PBVSArmEnv` (paper 000):
    the measured value is the PnP pose, the observation ``y`` to each copy's goal."""

    copies: Sequence[PBVSArmEnv]
    TASK: Callable[..., BoardArmEnv] = PBVSArmEnv
    BATCHED = {"sensor": "keypoints", "error_coordinates": "log"}

    def __init__(self, num_envs: int, **kwargs: Any) -> None:
        super().__init__(num_envs, **kwargs)
        self.goal = np.tile(np.eye(4), (self.num_envs, 1, 1))  # the pose y is taken to

    @staticmethod
    def _value_shape(env: BoardArmEnv) -> tuple[int, ...]:
        return (4, 4)

    def _load(self, i: int) -> None:
        super()._load(i)
        self.goal[i] = self.copies[i].goal_pose

    def _measurement(self, i: int, pixels: np.ndarray, T_c_o: np.ndarray) -> np.ndarray:
        return T_c_o

    def _task(
        self, held: np.ndarray, T_c_o: np.ndarray, servo: dict[str, Any]
    ) -> tuple[Any, np.ndarray, np.ndarray, dict[str, Any]]:
        env = self.copies[0]
        y = np.where(self.channel.seen_once[:, None], pbvs_error(held, self.goal), 0.0)
        y_true = pbvs_error(T_c_o, env.T_cstar_o)
        t_err = np.sqrt((y_true[:, :3] ** 2).sum(axis=1))
        r_err = np.sqrt((y_true[:, 3:] ** 2).sum(axis=1))
        success = (t_err < env.tolerance[0]) & (r_err < env.tolerance[1])
        info = {
            "is_success": success,
            "error_true": y_true,
            "error_measured": y,
            "translation_error": t_err,
            "rotation_error": r_err,
        }
        reward = -np.sqrt((y_true**2).sum(axis=1))
        return y.astype(np.float32), reward, env.terminate_on_success & success, info


class PBVSTrackingVectorEnv(PBVSVectorEnv):
    """:class:`PBVSVectorEnv` of :class:`~vsenvs.envs.pbvs_tracking.PBVSArmTrackingEnv`: each
    copy's board moved by its own :class:`~vsenvs.envs.pbvs_tracking.BoardMotion` (the single
    environment's part and its ``disturbance`` stream), its arm first placed where the batch
    has it (the part draws displacements that keep the board in that camera's view)."""

    copies: Sequence[PBVSArmTrackingEnv]
    TASK = PBVSArmTrackingEnv

    def _move_board(self) -> dict[str, np.ndarray]:
        moved = np.zeros(self.num_envs, dtype=bool)
        for i, copy in enumerate(self.copies):
            copy.arm.set_configuration(self.arm.q[i])
            assert copy.streams is not None
            moved[i] = copy.disturbance.advance(copy, copy.streams.disturbance)["target_moved"]
            self.T_world_board[i] = copy.T_world_board
        return {"target_moved": moved}

    def _task(
        self, held: np.ndarray, T_c_o: np.ndarray, servo: dict[str, Any]
    ) -> tuple[Any, np.ndarray, np.ndarray, dict[str, Any]]:
        result = super()._task(held, T_c_o, servo)
        for copy, success in zip(self.copies, result[3]["is_success"].tolist(), strict=True):
            copy.succeeded = success  # what the next displacement on success reads
        return result


class IBVS2DVectorEnv(BoardArmVectorEnv):
    """:class:`BoardArmVectorEnv` of :class:`~vsenvs.envs.ibvs2d_arm.IBVS2DArmEnv`: the measured
    value is the corners' normalised image points and their PnP depths."""

    copies: Sequence[IBVS2DArmEnv]
    TASK = IBVS2DArmEnv

    def __init__(self, num_envs: int, **kwargs: Any) -> None:
        super().__init__(num_envs, **kwargs)
        self.target = np.zeros((self.num_envs, 2 * self.copies[0].n_points))  # each one's taught

    @staticmethod
    def _value_shape(env: BoardArmEnv) -> tuple[int, ...]:
        assert isinstance(env, IBVS2DArmEnv)
        return (3 * env.n_points,)

    def _load(self, i: int) -> None:
        super()._load(i)
        self.target[i] = self.copies[i].target

    def _measurement(self, i: int, pixels: np.ndarray, T_c_o: np.ndarray) -> np.ndarray:
        return corner_features(pixels, T_c_o, self.perceived[i], self.copies[i].board)

    def _task(
        self, held: np.ndarray, T_c_o: np.ndarray, servo: dict[str, Any]
    ) -> tuple[Any, np.ndarray, np.ndarray, dict[str, Any]]:
        env = self.copies[0]
        n = env.n_points
        features, depths = held[:, : 2 * n], held[:, 2 * n :]
        error = pixel_error(env.camera, env.board, T_c_o, env.goal_pixels, env.pixel_error_bound)
        distance = np.minimum(np.linalg.norm(error, axis=-1), env.pixel_error_bound).max(axis=-1)
        observation = {
            "features": features,
            "target": self.target.copy(),
            "depths": np.maximum(depths, 1e-6),
        }
        success = distance < env.success_tolerance
        info = {
            "is_success": success,
            "error_true": error.reshape(self.num_envs, -1),
            "error_measured": features - self.target,
            "pixel_error": distance,
        }
        return observation, -distance, env.terminate_on_success & success, info
