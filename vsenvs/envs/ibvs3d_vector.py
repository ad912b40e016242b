"""The 3-D IBVS tasks of paper 002 batched: N cameras, on the ideal device or the iiwa 7, servoed
on their point sets.

``gym.make_vec("vsenvs/IBVS3D-v1", num_envs=N, vectorization_mode="vector_entry_point",
sensor="points", ...)`` (and ``"vsenvs/IBVS3DTracking-v1"``, whose objects move); every other
kwarg as :class:`~vsenvs.envs.ibvs3d.IBVS3DEnv`'s. A step is the single environment's step on
arrays (docs/vector.md): the carrier's motion (the ideal device's rigid motion
``T <- T exp(T_s nu^)``, :func:`~vsenvs.robots.camera_devices.rigid_motion`; the iiwa's
Cartesian servo, :func:`~vsenvs.robots.arm.servo_batch` on the
:class:`~vsenvs.robots.chain.KinematicChain` of its model, and its next Cartesian limits from
the camera Jacobians by the environment's rule), the points in each camera frame, the
sensor's depth noise drawn from each copy's ``noise`` stream
(:func:`~vsenvs.sensors.devices.depth_scale`) and its visibility, the channel
(:class:`~vsenvs.sensors.channel.BatchChannel`) and the task's errors
(:func:`~vsenvs.envs.ibvs3d.point_errors`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from controllers.geometry import exp_se3, inverse
from vsenvs.camera import transform_points
from vsenvs.envs.base import with_context
from vsenvs.envs.batched import BatchedServoEnv
from vsenvs.envs.ibvs3d import IBVS3DEnv, point_errors
from vsenvs.envs.ibvs3d_tracking import IBVS3DTrackingEnv
from vsenvs.envs.target_motion import ScriptedObjectMotion, human_like_motion
from vsenvs.robots.arm import ArmBatch, servo_info
from vsenvs.robots.camera_devices import (
    CAMERA,
    VELOCITY_LIMIT_RULES,
    ArmCameraDevice,
    exceeds,
    rigid_motion,
)
from vsenvs.sensors.channel import BatchChannel
from vsenvs.sensors.devices import depth_scale, perceived_points

__all__ = ["IBVS3DTrackingVectorEnv", "IBVS3DVectorEnv"]


class IBVS3DVectorEnv(BatchedServoEnv):
    """``num_envs`` copies of :class:`~vsenvs.envs.ibvs3d.IBVS3DEnv` with ``sensor="points"``
    (the rendered ``"rgbd"`` sensor is not batched), advanced together (module docstring);
    the arguments as :class:`~vsenvs.envs.batched.BatchedServoEnv`'s."""

    copies: Sequence[IBVS3DEnv]
    TASK: Callable[..., IBVS3DEnv] = IBVS3DEnv
    BATCHED = {"sensor": "points"}

    def __init__(self, num_envs: int, **kwargs: Any) -> None:
        super().__init__(num_envs, **kwargs)
        env, N = self.copies[0], self.num_envs
        n = env.n_points
        self.T_world_camera = np.tile(np.eye(4), (N, 1, 1))
        self.world_points = np.zeros((N, n, 3))
        self.goal_features = np.zeros((N, n, 3))
        self.seen_as = np.tile(np.eye(3), (N, 1, 1))
        self.depth_noise = np.zeros(N)
        self.channel = BatchChannel(N, env.realism, env.enough_points, (n, 3), (n,))
        # (v^M, w^M) the next twists are judged against (the ideal device's: fixed, nominal).
        self.limits = np.tile(np.array(env.plant.nominal), (N, 1))
        plant = env.plant
        self.arm = ArmBatch(plant.arm, N, CAMERA) if isinstance(plant, ArmCameraDevice) else None
        self.target_observed = np.zeros((N, 3 * n), dtype=np.float32)  # each copy's observed goal

    def _load(self, i: int) -> None:
        env = self.copies[i]
        streams = env.spawned
        self.T_world_camera[i] = env.plant.T_world_camera
        self.limits[i] = env.plant.limits
        if self.arm is not None:
            assert isinstance(env.plant, ArmCameraDevice)
            self.arm.load(i, env.plant.arm)
        self.world_points[i] = env.world_points
        self.goal_features[i] = env.goal_features
        self.target_observed[i] = env.target_observed
        self.seen_as[i] = env.point_camera.seen_as
        self.depth_noise[i] = env.point_camera.depth_noise
        self.channel.load(i, env.channel, streams.dropout)

    def _advance(
        self, actions: np.ndarray, clipped: np.ndarray
    ) -> tuple[Any, np.ndarray, np.ndarray, dict[str, Any]]:
        env, N = self.copies[0], self.num_envs
        twist = actions * env.action_scale
        judged = self.limits.copy()
        saturated = exceeds(twist, judged)
        carrier = self._move_carrier(twist, env.control_period)
        self._move_object()
        s = transform_points(inverse(self.T_world_camera), self.world_points)
        n = s.shape[1]
        seen = env.point_camera.in_view(s) if env.check_visibility else np.ones((N, n), bool)
        draws = zip(self._noise, self.depth_noise, strict=True)
        scale = np.stack([depth_scale(rng, d, n) for rng, d in draws])  # type: ignore[arg-type]
        held, seen = self.channel.read(perceived_points(s, scale, self.seen_as), seen)
        e_true, e_meas, e_M_true, e_M = point_errors(
            s, held, env.target_features, self.goal_features
        )
        success = e_M_true < env.success_tolerance
        observation = {
            "features": held.reshape(N, -1),
            "target": self.target_observed.copy(),
            "velocity_limits": self.limits.astype(np.float32),
        }
        if env.context_visible:
            observation = with_context(observation, self.context_observation.copy())
        info = {
            "action_clipped": clipped,
            "context": {name: value.copy() for name, value in self.context.items()},
            "twist": twist,
            "velocity_limits": judged,
            "saturated": saturated,
            **carrier,
            "is_success": success,
            "error_true": e_true,
            "error_measured": e_meas,
            "e_M_true": e_M_true,
            "e_M": e_M,
            "visible": seen,
            "target_visible": seen.all(-1),
            "lost_frames": self.channel.lost.copy(),
        }
        terminated = (env.terminate_on_success & success) | (
            self.channel.lost > env.max_lost_frames
        )
        return self._project(observation), -e_M_true, terminated, info

    def _move_carrier(self, twist: np.ndarray, period: float) -> dict[str, np.ndarray]:
        """The carrier's ``move`` on the batch, and the limits of the next step; its info."""
        if self.arm is None:
            self.T_world_camera = rigid_motion(self.T_world_camera, twist, period)
            return {}
        plant = self.copies[0].plant
        assert isinstance(plant, ArmCameraDevice)
        # as ArmCameraDevice.move: this v makes the servo's end point exp(T nu^)
        v = exp_se3(period * twist)[:, :3, 3] / period
        report = self.arm.servo(np.concatenate([v, twist[:, 3:]], axis=1), period)
        self.T_world_camera, J = self.arm.site_pose, self.arm.site_jacobian  # at the camera
        v_max, w_max = VELOCITY_LIMIT_RULES[plant.rule](J, plant.qdot_max, plant.nominal)
        self.limits = np.stack(
            [np.minimum(v_max, plant.nominal[0]), np.minimum(w_max, plant.nominal[1])], axis=1
        )
        info = servo_info(report)
        del info["saturated"]  # judged against the Cartesian limits, as ArmCameraDevice.act
        return {**info, "joint_speed": np.abs(self.arm.qdot).max(axis=1)}

    def _move_object(self) -> None:
        """The disturbance part's ``advance`` on the batch (regulation: the object stays)."""


class IBVS3DTrackingVectorEnv(IBVS3DVectorEnv):
    """:class:`IBVS3DVectorEnv` of :class:`~vsenvs.envs.ibvs3d_tracking.IBVS3DTrackingEnv`:
    each copy's object at :func:`~vsenvs.envs.target_motion.human_like_motion` of its own
    episode time, as its :class:`~vsenvs.envs.target_motion.ScriptedObjectMotion` plays it."""

    TASK = IBVS3DTrackingEnv

    def __init__(self, num_envs: int, **kwargs: Any) -> None:
        super().__init__(num_envs, **kwargs)
        self.time = np.zeros(self.num_envs)

    def _load(self, i: int) -> None:
        super()._load(i)
        motion = self.copies[i].disturbance
        assert isinstance(motion, ScriptedObjectMotion)
        self.time[i] = motion.time

    def _move_object(self) -> None:
        env = self.copies[0]
        motion = env.disturbance
        assert isinstance(motion, ScriptedObjectMotion)
        self.time += env.control_period  # accumulated as the part accumulates it
        centre = env.target_features.mean(axis=0)
        offsets = human_like_motion(self.time, centre, motion.amplitude, motion.speed)
        points = np.broadcast_to(env.target_features, self.world_points.shape)
        self.world_points = transform_points(env.T_goal @ offsets, points)
