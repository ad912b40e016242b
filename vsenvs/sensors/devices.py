"""The sensors of the three rigs: simulator state in, a :class:`~vsenvs.sensors.channel.Measurement`
out, through the perception functions of this package.

Each sensor has a fast analytic mode (the true quantity, with the noise model of its real
counterpart) and a rendered mode (a MuJoCo image through the same detector a real camera
feeds). Both modes use the same *perceived* camera model: with ``intrinsics_error`` the
detector and PnP use ``K'`` while the image is made with the true ``K``
(:meth:`~vsenvs.camera.CameraModel.perceived`). Dropout, latency and the hold of the
last measurement are not here: they apply to every sensor in
:class:`~vsenvs.sensors.channel.MeasurementChannel`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from controllers import validate
from vsenvs.camera import CameraModel, transform_points
from vsenvs.camera import intrinsics_error as relative_errors
from vsenvs.sensors.ball import detect_ball
from vsenvs.sensors.channel import Measurement
from vsenvs.sensors.checkerboard import (
    Checkerboard,
    detect_corners,
    estimate_pose,
    keypoint_corners,
)
from vsenvs.sensors.markers import detect_markers
from vsenvs.sim import Simulation

__all__ = [
    "DEPTH_NOISE",
    "NOISE_PX",
    "POSITION_NOISE",
    "BallCamera",
    "BoardCamera",
    "CameraSensor",
    "PointCamera",
    "depth_scale",
    "perceived_points",
]

Pose = Callable[[], np.ndarray]
#: ``noise_px`` (px): at most 10 px, under 1 % of the boards' image width and far above the
#: sub-pixel corner noise of a real camera (0.3 px).
NOISE_PX = validate.Interval(0.0, 10.0)
#: ``depth_noise``: relative, below 1 so that ``1 + eps`` keeps every point in front.
DEPTH_NOISE = validate.Interval(0.0, 1.0, high_open=True)
#: ``position_noise`` (m): at most 5 cm, a twentieth of the cable rig (under 1 m across), 50
#: times the paper's 1 mm.
POSITION_NOISE = validate.Interval(0.0, 0.05)


class CameraSensor:
    """What every camera-borne sensor has: the MJCF camera, its true intrinsics, the perceived
    model, and a choice of an analytic or a rendered ``mode``.

    Args:
        sim: the simulation holding the camera ``name`` (it renders with the true ``camera``).
        name: the MJCF camera.
        camera: the true intrinsics.
        mode: one of the class's :attr:`MODES` (the ``sensor`` kwarg of the environments).
        intrinsics_error: relative error of ``(fx, fy, cx, cy)`` of the perceived model.
    """

    MODES: tuple[str, ...]

    def __init__(
        self,
        sim: Simulation,
        name: str,
        camera: CameraModel,
        mode: str,
        intrinsics_error: float | np.ndarray,
    ) -> None:
        self.sim, self.name, self.camera = sim, name, camera
        self.mode = validate.choice("sensor", mode, self.MODES)
        self.set_intrinsics_error(intrinsics_error)

    def set_intrinsics_error(self, error: float | np.ndarray) -> None:
        """Perceive through ``camera.perceived(error)`` from now on (a context's draw at a
        reset, or the kwarg): the one place the perceived model and what is derived from it
        change. ``intrinsics_error`` keeps the four relative errors ``(fx, fy, cx, cy)``."""
        self.intrinsics_error = relative_errors(error)
        self.perceived = self.camera.perceived(self.intrinsics_error)


class BoardCamera(CameraSensor):
    """An eye-in-hand camera seeing a checkerboard: corner pixels, then PnP (paper 000 §5).

    ``mode``: ``"keypoints"`` (corners projected from ``board_pose()``, Gaussian noise of
    ``noise_px`` px, rounded to whole pixels) or ``"image"`` (rendered, detected; the search
    starts around the previous frame's corners, a state :meth:`reset` clears at each episode
    start). The first five arguments are :class:`CameraSensor`'s; ``board`` is the target and
    ``board_pose()`` its pose ``T^c_o`` in the camera, from the simulator.
    """

    MODES = ("keypoints", "image")

    def __init__(
        self,
        *camera: Any,
        board: Checkerboard,
        noise_px: float,
        board_pose: Pose,
    ) -> None:
        super().__init__(*camera)
        self.board, self.board_pose = board, board_pose
        self.noise_px = NOISE_PX.real("noise_px", noise_px)
        self._last: np.ndarray | None = None  # the previous frame's corners ("image")

    def reset(self) -> None:
        """Forget the previous frame: the next image is searched whole (an episode start)."""
        self._last = None

    def corners(self, rng: np.random.Generator) -> np.ndarray | None:
        """Corner pixels ``(N, 2)`` in board order, or None (board not detected)."""
        if self.mode == "image":
            frame = self.sim.render(self.name, self.camera.width, self.camera.height)
            self._last = detect_corners(frame, self.board, near=self._last)
            return self._last
        return keypoint_corners(self.board_pose(), self.camera, self.board, self.noise_px, rng)

    def detect(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray] | None:
        """``(corner pixels (N, 2), estimated T^c_o (4x4))``, or None when not detected."""
        pixels = self.corners(rng)
        if pixels is None:
            return None
        T_c_o = estimate_pose(pixels, self.perceived, self.board)
        return None if T_c_o is None else (pixels, T_c_o)

    def taught_pose(self, T_c_o: np.ndarray) -> np.ndarray | None:
        """What the perception reports with the board truly at ``T_c_o`` ("teach by showing"):
        the corners projected by the true camera, then PnP through the perceived model; None
        if the board is not in view there. The teaching shows exact corners, so the camera
        model's bias is taught and one frame's rounding is not (a taught pose of rounded
        corners is up to 1.2 mrad off, beyond the 1 mrad tolerance of Table 1's scenarios)."""
        pixels = keypoint_corners(T_c_o, self.camera, self.board, rounded=False)
        return None if pixels is None else estimate_pose(pixels, self.perceived, self.board)

    def __call__(self, rng: np.random.Generator) -> Measurement:
        """The sensor's measurement: the estimated board pose ``T^c_o`` (4x4, m), one frame."""
        found = self.detect(rng)
        return Measurement.lost(np.eye(4)) if found is None else Measurement(found[1], np.True_)


class PointCamera(CameraSensor):
    """An eye-in-hand RGB-D camera seeing n coloured point markers (paper 002 Eq. (2)).

    ``mode``: ``"points"`` (the true points ``true_points()`` (n, 3) scaled by ``1 + eps``,
    ``eps ~ U(-depth_noise, depth_noise)`` per point, then seen through the perceived model;
    seen if they project into the image, or always without ``check_visibility``) or
    ``"rgbd"`` (rendered RGB and depth, markers of ``colors`` (n, 3) and ``radius`` (m) found
    by hue). The first five arguments are :class:`CameraSensor`'s.
    """

    MODES = ("points", "rgbd")

    def __init__(
        self,
        *camera: Any,
        colors: np.ndarray,
        radius: float,
        depth_noise: float,
        check_visibility: bool,
        true_points: Pose,
    ) -> None:
        super().__init__(*camera)
        self.colors, self.radius, self.true_points = colors, radius, true_points
        self.depth_noise = DEPTH_NOISE.real("depth_noise", depth_noise)
        self.check_visibility = validate.boolean("check_visibility", check_visibility)

    def set_intrinsics_error(self, error: float | np.ndarray) -> None:
        """As :meth:`CameraSensor.set_intrinsics_error`, refreshing the cached ``K'^-1 K``."""
        super().set_intrinsics_error(error)
        #: ``K'^-1 K`` (3x3): how the perceived camera model sees a true point.
        self.seen_as = self.camera.seen_as(self.perceived)

    def taught(self, points: np.ndarray) -> np.ndarray:
        """What the sensor reports of ``points`` (n, 3, cv frame, m) without noise ("teach by
        showing"): ``K'^-1 K`` applied, so the camera model's error is taught."""
        return points @ self.seen_as.T

    def in_view(self, points: np.ndarray) -> np.ndarray:
        """Mask ``(n,)`` of the points (cv frame, m) in front of the camera and in the image."""
        pixels, _, in_front = self.camera.project(points)
        return in_front & self.camera.in_image(pixels)

    def __call__(self, rng: np.random.Generator) -> Measurement:
        if self.mode == "rgbd":
            rgb, depth = self.sim.render_rgbd(self.name, self.camera.width, self.camera.height)
            points, seen = detect_markers(rgb, depth, self.perceived, self.colors, self.radius)
            return Measurement(points, seen)
        s = self.true_points()
        seen = self.in_view(s) if self.check_visibility else np.ones(len(s), dtype=bool)
        return Measurement(
            perceived_points(s, depth_scale(rng, self.depth_noise, len(s)), self.seen_as), seen
        )


def depth_scale(rng: np.random.Generator, depth_noise: float, n: int) -> np.ndarray:
    """``1 + eps`` (n, 1), ``eps ~ U(-depth_noise, depth_noise)`` per point (docs/paper002.md
    §3.4): one draw of the sensor's ``noise`` stream per frame."""
    return 1.0 + rng.uniform(-depth_noise, depth_noise, (n, 1))


def perceived_points(s: np.ndarray, scale: np.ndarray, seen_as: np.ndarray) -> np.ndarray:
    """The points ``s`` (cv frame, m) scaled by ``scale`` and back-projected through the
    perceived model, ``K'^-1 K (1 + eps) s``; any leading batch axes (``seen_as`` ``(..., 3,
    3)``)."""
    return (s * scale) @ np.swapaxes(seen_as, -1, -2)


class BallCamera(CameraSensor):
    """A fixed RGB-D sensor finding the red ball of paper 001 §5, in world coordinates.

    ``mode``: ``"position"`` (the true centre plus Gaussian noise of ``position_noise`` m per
    axis) or ``"rgbd"`` (rendered, :func:`~vsenvs.sensors.ball.detect_ball`, mapped to the
    world by the camera's known pose). ``ball()`` gives ``(centre (3,) m, radius m)`` from the
    simulator. The first five arguments are :class:`CameraSensor`'s.
    """

    MODES = ("position", "rgbd")

    def __init__(
        self,
        *camera: Any,
        position_noise: float,
        ball: Callable[[], tuple[np.ndarray, float]],
    ) -> None:
        super().__init__(*camera)
        self.position_noise = POSITION_NOISE.real("position_noise", position_noise)
        self.pose, self.ball = self.sim.camera_pose(self.name), ball

    def __call__(self, rng: np.random.Generator) -> Measurement:
        centre, radius = self.ball()
        if self.mode == "position":
            return Measurement(centre + self.position_noise * rng.standard_normal(3), np.True_)
        rgb, depth = self.sim.render_rgbd(self.name, self.camera.width, self.camera.height)
        found = detect_ball(rgb, depth, self.perceived, radius)
        if found is None:
            return Measurement.lost(centre)
        return Measurement(transform_points(self.pose, found[None])[0], np.True_)
