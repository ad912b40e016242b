"""``vsenvs/IBVS2DArm-v1``: classical 2-D image-based visual servoing on the rig of paper 000.

The composition the other environments are made of, with nothing new but the task: the
UR10e of ``PBVSArm`` with a *calibrated* hand-eye pose, servoed at its camera; the same
checkerboard sensor, reporting its corners as normalised image points with their depths;
success when every corner is within half a pixel of where it is in the goal image.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from controllers import validate
from vsenvs.camera import CameraModel, transform_points
from vsenvs.contexts import ContextSpace
from vsenvs.envs.board import ACTION_SCALE, BoardArmEnv, hand_eye_transform, mounting
from vsenvs.envs.board import KWARG_BOUNDS as BOARD_BOUNDS
from vsenvs.sensors.channel import Measurement, Reading
from vsenvs.sensors.checkerboard import Checkerboard

__all__ = ["KWARG_BOUNDS", "IBVS2DArmEnv", "corner_features", "pixel_error"]

#: ``success_tolerance`` (px): at most 10 px, far below the smallest largest-corner error a
#: default start draws (a 0.2 m, 0.35 rad displacement: 63 px, the least of 150 seeded resets).
SUCCESS_TOLERANCE = validate.Interval(0.0, 10.0, low_open=True)
KWARG_BOUNDS = {**BOARD_BOUNDS, "success_tolerance": SUCCESS_TOLERANCE}
#: Bound of a normalised image coordinate (a 60 deg field of view spans about +-0.7).
FEATURE_BOUND = 5.0
#: Bound of a depth estimate (m): the arm reaches about 1.3 m.
DEPTH_BOUND = 10.0
#: Range of the ``intrinsics_error`` context feature (relative): the "intrinsics +5 %" condition.
INTRINSICS_RANGE = (-0.05, 0.05)


class IBVS2DArmEnv(BoardArmEnv):
    """## Description

    Image-based visual servoing of point features (Chaumette & Hutchinson, "Visual servo
    control part I", IEEE RAM 2006), as ViSP users know it. The UR10e of
    :class:`~vsenvs.envs.pbvs_arm.PBVSArmEnv` carries the same camera, now at a calibrated
    (known, public) hand-eye pose ``hand_eye``; the task is to bring the image of the
    checkerboard's n = 54 inner corners to the image recorded at the goal pose (0.5 m above
    the board, looking straight down).

    ## Action Space

    ``Box(-1, 1, (6,), float32)``: the camera body twist ``nu = (v, w)`` in the current
    (OpenCV) camera frame, scaled by ``action_scale = (0.25, 0.25, 0.25 m/s, 0.5, 0.5, 0.5
    rad/s)`` and held for ``control_period``; the arm's Cartesian servo executes it at the
    camera (inverse kinematics of the end point, joint speed and position limits enforced).

    ## Observation Space

    ``Dict``, float32: ``features`` (2n,) the measured normalised corners ``(x_1, y_1, ...)``,
    ``x = (u - c_x) / f_x``, ``y = (v - c_y) / f_y`` (pixels through the perception's camera
    model), clipped to +-5; ``target`` (2n,) the same at the goal; ``depths`` (n,) the corners'
    depths ``Z_i`` (m) from the PnP pose estimate, clipped to (0, 10]. Undetected frames hold
    the last measurement (the goal's before the first detection).

    ## Rewards

    ``-max_i |p_i - p*_i|`` (px): the largest true image distance of a corner from its goal,
    at most ``pixel_error_bound`` (below).

    ## Starting State

    As :class:`~vsenvs.envs.pbvs_arm.PBVSArmEnv`: the goal camera pose displaced by
    ``[exp(start_rotation u), start_translation d]`` with random unit ``d, u``, redrawn until
    every corner is 5 % inside the image and the pose is reachable.

    ## Episode End

    Termination: success, every corner's true image position within ``success_tolerance`` px
    of its goal (with ``terminate_on_success``); the board undetected for more than
    ``max_lost_frames`` frames; a joint at its position limit. Truncation: ``max_episode_steps``
    of the registration (500 steps = 75 s).

    A corner at or behind the camera plane has no image, so its true pixel error is undefined:
    it counts as ``pixel_error_bound = 2 * 5 * max(f_x, f_y)`` px per component (the width, in
    pixels, of the observed normalised plane; 8868 px at the defaults), and every component of
    ``info["error_true"]`` is clipped to that bound, so the reward and the info stay finite. Such
    a board is not detected either: the frame is lost, and the episode ends once more than
    ``max_lost_frames`` frames in a row are.

    ## Arguments

    | kwarg | default | meaning |
    | --- | --- | --- |
    | ``sensor`` | ``"keypoints"`` | ``"keypoints"`` or ``"image"`` (as PBVSArm) |
    | ``hand_eye`` | ``"CAM-a"`` | the calibrated mounting: name or ``(x, y, z, a, b, g)``, in
    [-0.5, 0.5] x [-0.5, 0.5] x [-0.5, 0.5] x (-1.5708, 1.5708) x (-1.5708, 1.5708) x (-1.5708,
    1.5708) |
    | ``control_period`` | ``0.15`` | s, in [0.0001, 10] |
    | ``max_lost_frames`` | ``3`` | frames, in [0, 1e+06] |
    | ``terminate_on_success`` | ``True`` | |
    | ``success_tolerance`` | ``0.5`` | px, every corner, in (0, 10] |
    | ``image_size`` | ``(1280, 1024)`` | sensor pixels, in [16, 4096] |
    | ``fovy_deg`` | ``60.0`` | vertical field of view (deg), in [10, 170] |
    | ``noise_px`` | ``0.3`` | keypoint noise (px), in [0, 10] |
    | ``start_translation``, ``start_rotation`` | ``0.2, 0.35`` | initial error (m, rad),
    start_translation: in [0, 1]; start_rotation: in [0, 3.14159] |
    | ``board_square`` | ``0.04`` | square = border width (m), in [0.005, 0.2] |
    | ``intrinsics_error`` | ``0.0`` | relative error of (fx, fy, cx, cy) of the perception, in
    (-0.5, 0.5) |
    | ``latency`` | ``0.0`` | measurement age (s), whole control periods, in [0, 10] |
    | ``dropout`` | ``0.0`` | probability that a frame is lost, in [0, 0.99] |
    | ``render_mode``, ``render_size`` | ``None, (640, 480)`` | scene camera mode, (width, height)
    in [1, 4096] |
    | ``context`` | ``None`` | None, a dict or a distribution: the features win over their kwargs |
    | ``context_visible`` | ``False`` | append the context to the observation (docs/contexts.md) |
    | ``obs_type`` | ``"state"`` | ``"state"``, ``"pixels"`` or ``"state_pixels"`` (below) |
    | ``pixel_size`` | ``(84, 84)`` | (width, height) of the ``"pixels"`` image, whole pixels
    in [4, 4096] |

    ``obs_type="pixels"`` observes the eye-in-hand camera instead: an RGB ``Box(0, 255, (H, W,
    3), uint8)`` rendered at ``pixel_size = (W, H)``; ``"state_pixels"`` a Dict of the
    observation above and ``"pixels"``. The image goes through the sensor channel with the
    measurement (``latency`` delays it, a dropped frame holds the last one;
    docs/architecture.md, "Pixel observations").

    With ``intrinsics_error`` the image is made with the true camera and normalised (and PnP
    solved) with the perturbed one; the target is what that perception reports at the goal
    ("teach by showing"), so the error is still zero there. Public attributes:
    ``action_scale``, ``control_period``, ``hand_eye``, ``camera``, ``board``, ``n_points``,
    ``target_depths`` (the goal's ``Z*``, m), ``goal_pixels`` (the corners' true pixels at the
    goal, (n, 2)), ``T_cstar_o``, ``pixel_error_bound`` (px).

    ## Version History

    * v1: each reset's seed spawns one random stream per consumer (start, context, noise,
      dropout, disturbance: docs/architecture.md), so seeded episodes differ from v0's;
      dynamics, rewards, spaces and kwargs are unchanged.
    * v0: initial version.
    """

    KWARG_BOUNDS = KWARG_BOUNDS

    def __init__(
        self,
        hand_eye: str | tuple[float, ...] = "CAM-a",
        success_tolerance: float = 0.5,
        **kwargs: Any,
    ) -> None:
        vector = mounting(hand_eye)
        if isinstance(vector, str):
            raise ValueError("hand_eye must be a calibrated mounting, not 'random'")
        self.success_tolerance = SUCCESS_TOLERANCE.real("success_tolerance", success_tolerance)
        H = hand_eye_transform(*vector)
        super().__init__("camera", H, ACTION_SCALE, **kwargs)
        self.n_points = n = self.board.cols * self.board.rows
        self.pixel_error_bound = 2.0 * FEATURE_BOUND * max(self.camera.fx, self.camera.fy)
        self.goal_pixels = self._pixels(self.T_cstar_o)
        self._teach()
        bound = np.full(2 * n, FEATURE_BOUND, np.float32)
        self.observation_space = gym.spaces.Dict(
            {
                "features": gym.spaces.Box(-bound, bound, dtype=np.float32),
                "target": gym.spaces.Box(-bound, bound, dtype=np.float32),
                "depths": gym.spaces.Box(0.0, DEPTH_BOUND, (n,), np.float32),
            }
        )

    def _teach(self) -> None:
        """The target and its depths: what the perception reports at the goal (teach by
        showing), again whenever a context changes the perceived camera model."""
        goal = self._features(self.goal_pixels, self.T_cstar_o)
        self.target, self.target_depths = goal[: 2 * self.n_points], goal[2 * self.n_points :]

    # -- the context (docs/contexts.md) ----------------------------------------------------------
    def _context_space(self) -> ContextSpace:
        return ContextSpace(self._sensor_features(INTRINSICS_RANGE))

    def _apply_context(self, context: dict[str, float]) -> None:
        super()._apply_context(context)
        self._teach()

    # -- the task ------------------------------------------------------------------------------
    def _measure(self, rng: np.random.Generator) -> Measurement:
        found = self.board_camera.detect(rng)
        if found is None:
            return Measurement.lost(np.zeros(3 * self.n_points))
        return Measurement(self._features(*found), np.True_)

    def _initial_measurement(self) -> np.ndarray:
        return np.concatenate([self.target, self.target_depths])

    def _observe(self, reading: Reading) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        n = self.n_points
        features, depths = reading.value[: 2 * n], reading.value[2 * n :]
        pixel_error = self._pixel_error(self.true_object_pose())
        distance = np.minimum(np.linalg.norm(pixel_error, axis=1), self.pixel_error_bound)
        observation = {
            "features": features,  # each projected onto its Box by the template
            "target": self.target,
            "depths": np.maximum(depths, 1e-6),  # Z > 0, as the interaction matrix needs
        }
        info = {
            "is_success": bool(distance.max() < self.success_tolerance),
            "error_true": pixel_error.ravel(),
            "error_measured": features - self.target,
            "pixel_error": float(distance.max()),
        }
        return observation, info

    def _reward_and_termination(self, info: dict[str, Any]) -> tuple[float, bool]:
        success = self.terminate_on_success and info["is_success"]
        return -info["pixel_error"], bool(success or info["at_joint_limit"])

    # -- helpers -------------------------------------------------------------------------------
    def _pixels(self, T_c_o: np.ndarray) -> np.ndarray:
        """True image positions ``(n, 2)`` (px) of the corners with the board at ``T_c_o``."""
        points = transform_points(T_c_o, self.board.object_points())
        return self.camera.project(points)[0]

    def _pixel_error(self, T_c_o: np.ndarray) -> np.ndarray:
        return pixel_error(self.camera, self.board, T_c_o, self.goal_pixels, self.pixel_error_bound)

    def _features(self, pixels: np.ndarray, T_c_o: np.ndarray) -> np.ndarray:
        return corner_features(pixels, T_c_o, self.board_camera.perceived, self.board)


def pixel_error(
    camera: CameraModel,
    board: Checkerboard,
    T_c_o: np.ndarray,
    goal_pixels: np.ndarray,
    bound: float,
) -> np.ndarray:
    """``p_i - p*_i`` (n, 2) (px) of the true corners with the board at ``T_c_o`` (4x4, or a batch
    (N, 4, 4): (N, n, 2)) from ``goal_pixels``, components clipped to ``bound``; a corner at or
    behind the camera plane (no pixel) is at the bound (the class docstring, Episode End)."""
    grid = board.object_points()
    points = transform_points(T_c_o, np.broadcast_to(grid, (*T_c_o.shape[:-2], *grid.shape)))
    error = camera.project(points)[0] - goal_pixels
    return np.clip(np.nan_to_num(error, nan=bound), -bound, bound)


def corner_features(
    pixels: np.ndarray, T_c_o: np.ndarray, camera: CameraModel, board: Checkerboard
) -> np.ndarray:
    """``(x_1, y_1, ..., x_n, y_n, Z_1, ..., Z_n)`` of one frame's corner ``pixels`` through the
    perception's camera model ``camera``, the depths from the PnP pose ``T_c_o``."""
    xy = (pixels - [camera.cx, camera.cy]) / [camera.fx, camera.fy]
    depths = transform_points(T_c_o, board.object_points())[:, 2]
    return np.concatenate([xy.ravel(), depths])
