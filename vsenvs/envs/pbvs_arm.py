"""PBVS without hand-eye calibration (paper 000): ``vsenvs/PBVSArm-v1``.

A UR10e carries an eye-in-hand camera at a hand-eye transform ``H = T^f_c`` the controller
does not know, and servoes it to a recorded pose relative to a checkerboard (000 §2.2, §5).
The scene, the arm and the sensor are composed from the shared layers: :mod:`vsenvs.sim`,
:class:`vsenvs.robots.arm.SerialArm` and :mod:`vsenvs.sensors.checkerboard`.
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np

from controllers import validate
from controllers.geometry import (
    euler_xyz,
    inverse,
    log_so3,
    norm,
    pbvs_error,
    rot_xyz,
)
from vsenvs.contexts import ContextSpace, Feature
from vsenvs.envs.base import GOALS
from vsenvs.envs.board import (
    ACTION_SCALE,
    CAMERA_MOUNTS,
    HAND_EYE,
    BoardArmEnv,
    hand_eye_transform,
    mounting,
)
from vsenvs.envs.board import KWARG_BOUNDS as BOARD_BOUNDS
from vsenvs.sensors.channel import Measurement, Reading

__all__ = [
    "CAMERA_MOUNTS",
    "ERROR_COORDINATES",
    "GOALS",
    "RPY_BOUNDS",
    "SCENARIOS",
    "XYZ_BOUNDS",
    "PBVSArmEnv",
    "hand_eye_transform",
]

#: Angular uncertainty ranges (rad), the same interval for yaw, pitch and roll (000 §5).
RPY_BOUNDS = {
    "RPY-a": (float(np.radians(1.0)), float(np.radians(30.0))),
    "RPY-b": (float(np.radians(1.0)), float(np.radians(45.0))),
    "RPY-c": (float(np.radians(1.0)), float(np.radians(60.0))),
}
#: Translational uncertainty ranges (m), the same interval for x, y and z (000 §5).
XYZ_BOUNDS = {"XYZ-a": (0.001, 0.1), "XYZ-b": (0.001, 0.5)}
#: Table 1 of 000: scenario -> (camera mounting, angle bounds, translation bounds).
SCENARIOS = {
    "MFPT-1": ("CAM-a", "RPY-a", "XYZ-a"),
    "MFPT-2": ("CAM-a", "RPY-b", "XYZ-a"),
    "MFPT-3": ("CAM-a", "RPY-c", "XYZ-a"),
    "MFPT-4": ("CAM-a", "RPY-b", "XYZ-b"),
    "MFPT-5": ("CAM-b", "RPY-b", "XYZ-a"),
    "MFPT-6": ("CAM-b", "RPY-c", "XYZ-a"),
}
#: The error coordinates ``y`` the observation can use (docs/paper000.md §1.4).
ERROR_COORDINATES = ("log", "euler")
#: ``tolerance`` (m, rad): at most a quarter of the default start error, exactly 0.2 m and 0.35
#: rad at every reset (``start_translation``, ``start_rotation``), so no default start succeeds.
TOLERANCE = (
    validate.Interval(0.0, 0.05, low_open=True),
    validate.Interval(0.0, 0.1, low_open=True),
)
#: ``hand_eye_bounds`` rows: angles (rad) as the MFPT prior needs, translations (m) as ``hand_eye``.
HAND_EYE_BOUNDS = (HAND_EYE[3], HAND_EYE[0])
KWARG_BOUNDS = {
    **BOARD_BOUNDS,
    "tolerance": TOLERANCE,
    "hand_eye_bounds": HAND_EYE_BOUNDS,
}
#: Bound of the observation ``y`` per component: |y_t| (m, beyond the arm's reach), |y_r| (rad).
_Y_BOUND = np.array([4.0] * 3 + [np.pi] * 3, dtype=np.float32)
#: The hand-eye context features, in the order of ``hand_eye_transform``'s arguments.
HAND_EYE_FEATURES = tuple(f"hand_eye_{axis}" for axis in ("x", "y", "z", "alpha", "beta", "gamma"))
#: Range of the ``intrinsics_error`` context feature (relative).
INTRINSICS_RANGE = (-0.03, 0.03)


class PBVSArmEnv(BoardArmEnv):
    """## Description

    Position-based visual servoing without hand-eye calibration (paper 000). A UR10e (built
    from its DH parameters) stands on a table; a camera is rigidly mounted on its flange at
    the hand-eye transform ``H = T^f_c`` (hidden from the observation, true value in
    ``env.unwrapped.hand_eye``); a 9x6-corner checkerboard (40 mm squares) lies on the table.
    The task is to bring the camera to the recorded desired pose ``c*`` relative to the board.
    The camera sees the board through ``sensor`` and a PnP estimate ``T^c_o``.

    ## Action Space

    ``Box(-1, 1, (6,), float32)``: the flange body twist ``v = (v_f, w_f)`` in the *current*
    flange frame, normalised: physical twist = ``action * action_scale`` with
    ``action_scale = (0.25, 0.25, 0.25 m/s, 0.5, 0.5, 0.5 rad/s)``. It is held for
    ``control_period`` (default 0.15 s, the paper's loop): the commanded flange displacement
    is ``D = [exp(tau [w_f]x), tau v_f]`` (docs/paper000.md §1.4, 000 Procedure 2 step 4, "u := u +
    tau v"), executed by the arm's Cartesian servo (inverse kinematics of the end point, joints
    moved at constant rate, joint speed limits 120 deg/s and 180 deg/s enforced). Components
    outside [-1, 1] are clipped (``info["action_clipped"]``).

    | index | 0-2 | 3-5 |
    | --- | --- | --- |
    | meaning | flange linear velocity (m/s) / 0.25 | flange angular velocity (rad/s) / 0.5 |

    ## Observation Space

    ``Box(-(4, 4, 4, pi, pi, pi), (4, 4, 4, pi, pi, pi), (6,), float32)`` (an estimate beyond
    4 m is clipped): ``y = (R_E^T t_E, log R_E)`` with ``E = T^{c*}_c =
    T^{c*}_o (T^c_o)^{-1}`` computed from the sensor's PnP estimate ``T^c_o`` (docs/paper000.md §1.4
    item 2, :func:`controllers.geometry.pbvs_error`); ``y[:3]`` in m, ``y[3:]`` a rotation vector in
    rad. ``d/dt |y|^2 / 2 = y^T Ad_{H^-1} v`` exactly, the identity MFPT relies on (000 Thm. 3).
    When the board is not detected -- a corner behind the camera or outside the image, no
    chessboard found in the frame (``"image"``), or a failed PnP (no solution, board behind the
    camera, or reprojection RMS above 2 px) -- the last valid ``y`` is repeated (zeros before
    the first detection) and ``info["target_visible"]`` is False.

    ## Rewards

    ``-|y_true|`` per step, ``y_true`` the error of the true camera pose (mixed units, as the
    paper's error norm).

    ## Starting State

    The desired camera looks straight down at the board centre from 0.5 m. The hand-eye ``H``
    is ``hand_eye`` (or drawn uniformly in ``hand_eye_bounds`` for ``"random"``). The start
    camera pose is ``c* E0^{-1}`` with ``E0 = [exp(start_rotation u), start_translation d]``,
    ``d, u`` uniform unit vectors, redrawn until every board corner is at least 5 % of the image
    inside the frame and the flange pose is reachable (000 §5 protocol). The arm starts at
    rest on the IK solution.

    ## Episode End

    Termination: success ``|t_E| < tolerance[0]`` and ``|log R_E| < tolerance[1]`` on the
    true error (1 mm, 0.01 rad; with ``terminate_on_success``); the board undetected for more
    than ``max_lost_frames`` consecutive frames (``info["target_visible"]`` is False on every
    frame without a detection, ``info["lost_frames"]`` counts them); a joint
    reaching its position limit. Truncation: ``max_episode_steps`` of the registration (1000
    steps = 150 s).

    ## Info

    ``is_success``, ``error_true`` and ``error_measured`` (``y``, (6,)), ``translation_error`` and
    ``rotation_error`` (true, m and rad), ``target_visible``, ``lost_frames``, ``saturated`` (the
    servo scaled joint rates down), ``action_clipped``, ``servo_tracking_error`` ((2,): m, rad
    between the commanded and the achieved flange displacement), ``joint_speed_scale`` (< 1: the
    servo slowed the joints), ``at_joint_limit``.

    ## Arguments

    | kwarg | default | meaning |
    | --- | --- | --- |
    | ``sensor`` | ``"keypoints"`` | ``"keypoints"`` or ``"image"`` (below) |
    | ``hand_eye`` | ``"CAM-a"`` | ``"CAM-a"``, ``"CAM-b"``, ``(x, y, z, a, b, g)``, ``"random"``,
    in [-0.5, 0.5] x [-0.5, 0.5] x [-0.5, 0.5] x (-1.5708, 1.5708) x (-1.5708, 1.5708) x (-1.5708,
    1.5708) |
    | ``hand_eye_bounds`` | ``(RPY_BOUNDS["RPY-b"], XYZ_BOUNDS["XYZ-a"])`` | rad, m: the prior, in
    (-1.5708, 1.5708) x [-0.5, 0.5] |
    | ``control_period`` | ``0.15`` | s, in [0.0001, 10] |
    | ``max_lost_frames`` | ``3`` | frames, in [0, 1e+06] |
    | ``terminate_on_success`` | ``True`` | |
    | ``tolerance`` | ``(0.001, 0.01)`` | m, rad, in (0, 0.05] x (0, 0.1] |
    | ``image_size`` | ``(1280, 1024)`` | sensor pixels (the paper's camera), in [16, 4096] |
    | ``fovy_deg`` | ``60.0`` | vertical field of view (deg), in [10, 170] |
    | ``noise_px`` | ``0.3`` | keypoint noise (px), in [0, 10] |
    | ``start_translation``, ``start_rotation`` | ``0.2, 0.35`` | initial error (m, rad),
    start_translation: in [0, 1]; start_rotation: in [0, 3.14159] |
    | ``board_square`` | ``0.04`` | square = border width (m): a 0.48 x 0.36 m board, in [0.005,
    0.2] |
    | ``intrinsics_error`` | ``0.0`` | relative error of (fx, fy, cx, cy) of the PnP camera model,
    in (-0.5, 0.5) |
    | ``latency`` | ``0.0`` | measurement age (s), whole control periods, in [0, 10] |
    | ``dropout`` | ``0.0`` | probability that a frame is lost, in [0, 0.99] |
    | ``render_mode``, ``render_size`` | ``None, (640, 480)`` | scene camera mode, (width, height)
    in [1, 4096] |
    | ``error_coordinates`` | ``"log"`` | ``"log"`` (``y`` above) or ``"euler"`` (Eq. (15)) |
    | ``goal`` | ``"taught"`` | the goal of the measured ``y``: ``"taught"``, ``"metric"`` (below) |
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

    ``goal="taught"`` (the field's practice, "teach by showing"): the desired pose the
    measured ``y`` is taken to is what the perception reports with the camera at the goal and
    no noise (:meth:`~vsenvs.sensors.devices.BoardCamera.taught_pose`, re-taught at each reset,
    so a context's intrinsics error is taught too), so ``y`` vanishes at the true goal however
    the camera model is miscalibrated (it equals ``T_cstar_o`` with a calibrated camera).
    ``"metric"`` takes it to the true ``T_cstar_o``: with ``intrinsics_error`` the measured
    error at the true goal is then the PnP bias (about 20 mm at 3 %), which no law can servo
    away. Success, the reward and ``error_true`` always use the true goal.

    ``error_coordinates="euler"`` observes the paper's Euler-angle pose difference ``y = (t_E,
    Theta(R_E))``, ``Theta`` = XYZ Euler angles ordered by axis (docs/paper000.md §1.4, variant
    ``euler``; the action is unchanged, an Euler increment equals the rotation vector to first
    order). Its Jacobian is ``Ad_{H^-1}`` at the goal only: Theorem 3's Lyapunov identity, and
    with it the global guarantee, holds for ``"log"`` alone. ``error_true`` and the reward use
    the same coordinates; ``translation_error`` and ``rotation_error`` are ``|t_E|`` and the
    rotation angle of ``R_E`` in both.

    ``latency``, ``dropout`` and ``intrinsics_error`` act in the sensor layer
    (docs/architecture.md): the observation is the measurement of ``latency`` s ago, a lost
    frame is held like an undetected board, and the image is made with the true camera while
    PnP uses the perturbed one.

    ``hand_eye_bounds`` is ``((angle lo, hi) rad, (translation lo, hi) m)``, the same interval
    for the three angles and for the three axes: the prior of the MFPT controller.

    Sensors: ``"keypoints"`` projects the corners from the true pose, adds Gaussian noise of
    ``noise_px``, rounds and clips them to the image; ``"image"`` renders the camera frame and
    finds the corners with ``findChessboardCorners`` (first around the previous frame's
    corners, then in the whole image) + ``cornerSubPix``; both then run SQPnP
    (:mod:`vsenvs.sensors.checkerboard`). A corner outside the image or behind the
    camera means "not detected". ``hand_eye`` pose vectors are in m and rad, ``R = R_x(gamma)
    R_y(beta) R_z(alpha)`` (docs/paper000.md §1.2); ``"random"`` draws each episode in
    ``hand_eye_bounds`` (the bounds ``PBVSMFPT.from_env`` reads); a fixed ``H`` outside the bounds
    warns.

    Public attributes: ``action_scale``, ``control_period``, ``tolerance``, ``hand_eye``,
    ``hand_eye_bounds``, ``camera`` (intrinsics), ``board``, ``T_cstar_o``.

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
        hand_eye_bounds: tuple[tuple[float, float], tuple[float, float]] = (
            RPY_BOUNDS["RPY-b"],
            XYZ_BOUNDS["XYZ-a"],
        ),
        tolerance: tuple[float, float] = (0.001, 0.01),
        error_coordinates: str = "log",
        goal: str = "taught",
        **kwargs: Any,
    ) -> None:
        self.error_coordinates = validate.choice(
            "error_coordinates", error_coordinates, ERROR_COORDINATES
        )
        self.goal = validate.choice("goal", goal, GOALS)
        self.hand_eye_bounds = _check_bounds(hand_eye_bounds)
        vector = mounting(hand_eye)
        if not isinstance(vector, str):
            _warn_outside(vector, self.hand_eye_bounds)
        self.tolerance = tuple(validate.entries("tolerance", tolerance, TOLERANCE))
        self._mounting = vector  # the kwarg's pose vector or "random": the context's default
        self._context_mounting: np.ndarray | None = None  # a context's pose vector (m, rad)
        H = vector if isinstance(vector, str) else hand_eye_transform(*vector)
        super().__init__("flange", H, ACTION_SCALE, **kwargs)
        self.tolerance = (float(self.tolerance[0]), float(self.tolerance[1]))
        self.observation_space = gym.spaces.Box(-_Y_BOUND, _Y_BOUND, dtype=np.float32)
        self._taught = self._teach()  # re-taught at resets

    def true_error(self) -> np.ndarray:
        """``y`` of the true camera pose to the true goal (docs/paper000.md §1.4)."""
        return self._error(self.true_object_pose(), self.T_cstar_o)

    @property
    def goal_pose(self) -> np.ndarray:
        """The goal the measured ``y`` is taken to: ``T^{c*}_o`` as the perception reports it
        at the goal (``goal="taught"``), or the true ``T_cstar_o`` (``"metric"``)."""
        return self._taught if self.goal == "taught" else self.T_cstar_o

    def _error(self, T_c_o: np.ndarray, T_goal: np.ndarray) -> np.ndarray:
        """``y`` in ``error_coordinates`` of the object pose ``T_c_o`` to the goal pose
        ``T_goal`` (docs/paper000.md §1.4)."""
        if self.error_coordinates == "log":
            return pbvs_error(T_c_o, T_goal)
        E = T_goal @ inverse(T_c_o)
        return np.concatenate([E[:3, 3], euler_xyz(E[:3, :3])])

    def _start_episode(self, options: dict[str, Any] | None) -> dict[str, Any]:
        info = super()._start_episode(options)
        self._taught = self._teach()  # this episode's camera
        return info

    def _teach(self) -> np.ndarray:
        """The taught goal pose; a goal with the board out of view is a configuration error."""
        taught = self.board_camera.taught_pose(self.T_cstar_o)
        if taught is None:
            raise ValueError("the board is not in view of the camera at the goal pose")
        return taught

    # -- the context (docs/contexts.md) ----------------------------------------------------------
    def _context_space(self) -> ContextSpace:
        """The hand-eye pose within ``hand_eye_bounds`` (the set ``PBVSMFPT.from_env`` is told),
        default the mounting clipped into them (their centre for ``"random"``), and the rig's
        sensor features."""
        (a_lo, a_hi), (t_lo, t_hi) = self.hand_eye_bounds
        lows, highs = [t_lo] * 3 + [a_lo] * 3, [t_hi] * 3 + [a_hi] * 3
        centre = 0.5 * (np.array(lows) + np.array(highs))
        default = centre if isinstance(self._mounting, str) else self._mounting
        units = ("m",) * 3 + ("rad",) * 3
        hand_eye = (
            Feature.around(name, unit, value, lo, hi, "000 §5 Table 1; docs/paper000.md §1.2")
            for name, unit, value, lo, hi in zip(
                HAND_EYE_FEATURES, units, default, lows, highs, strict=True
            )
        )
        return ContextSpace((*hand_eye, *self._sensor_features(INTRINSICS_RANGE)))

    def _apply_context(self, context: dict[str, float]) -> None:
        super()._apply_context(context)
        self._context_mounting = np.array([context[name] for name in HAND_EYE_FEATURES])

    def _context_in_use(self) -> dict[str, float]:
        """The hand-eye pose read back from ``H`` (``R = R_x(gamma) R_y(beta) R_z(alpha)``)."""
        gamma, beta, alpha = euler_xyz(self.hand_eye[:3, :3])
        values = (*self.hand_eye[:3, 3], alpha, beta, gamma)
        pose_vector = dict(zip(HAND_EYE_FEATURES, map(float, values), strict=True))
        return {**pose_vector, **super()._context_in_use()}

    # -- the task ------------------------------------------------------------------------------
    def _draw_hand_eye(self) -> np.ndarray:
        if self._context_mounting is not None:  # a context wins over the hand_eye kwarg
            return hand_eye_transform(*self._context_mounting)
        if not isinstance(self._hand_eye_spec, str):
            return self._hand_eye_spec
        (a_lo, a_hi), (t_lo, t_hi) = self.hand_eye_bounds
        x, y, z = self.spawned.context.uniform(t_lo, t_hi, 3)
        alpha, beta, gamma = self.spawned.context.uniform(a_lo, a_hi, 3)
        return hand_eye_transform(x, y, z, alpha, beta, gamma)

    def _measure(self, rng: np.random.Generator) -> Measurement:
        return self.board_camera(rng)  # the raw measurement: the PnP pose T^c_o

    def _initial_measurement(self) -> np.ndarray:
        return self.goal_pose  # held until the board is first detected: zero error

    def _observe(self, reading: Reading) -> tuple[np.ndarray, dict[str, Any]]:
        y = self._error(reading.value, self.goal_pose) if reading.seen_once else np.zeros(6)
        y_true = self.true_error()
        t_err, r_err = norm(y_true[:3]), norm(y_true[3:])
        if self.error_coordinates == "euler":  # |t_E| as above; the rotation angle of R_E
            r_err = norm(log_so3(rot_xyz(y_true[3:])))
        info = {
            "is_success": t_err < self.tolerance[0] and r_err < self.tolerance[1],
            "error_true": y_true,
            "error_measured": y,
            "translation_error": t_err,
            "rotation_error": r_err,
        }
        return y, info

    def _reward_and_termination(self, info: dict[str, Any]) -> tuple[float, bool]:
        success = self.terminate_on_success and info["is_success"]
        return -norm(info["error_true"]), success or info["at_joint_limit"]


def _check_bounds(bounds: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    """``((angle lo, hi) rad, (translation lo, hi) m)``, validated."""
    b = validate.vector("hand_eye_bounds", bounds, (2, 2))
    if np.any(b[:, 0] > b[:, 1]):
        raise ValueError(
            f"hand_eye_bounds must be ((lo, hi) rad, (lo, hi) m) with lo <= hi, got {bounds!r}"
        )
    for row, unit, bound in zip(
        b, ("angles (rad)", "translations (m)"), HAND_EYE_BOUNDS, strict=True
    ):
        validate.entries(f"hand_eye_bounds {unit}", row, (bound, bound))
    return (float(b[0, 0]), float(b[0, 1])), (float(b[1, 0]), float(b[1, 1]))


def _warn_outside(vector: np.ndarray, bounds: tuple) -> None:
    """A fixed hand-eye pose (m, rad) outside the controller's prior: MFPT has no guarantee."""
    (a_lo, a_hi), (t_lo, t_hi) = bounds
    inside = np.all((vector[:3] >= t_lo) & (vector[:3] <= t_hi))
    inside &= np.all((vector[3:] >= a_lo) & (vector[3:] <= a_hi))
    if not inside:
        warnings.warn(
            f"the hand-eye pose {vector.tolist()} lies outside hand_eye_bounds {bounds}: "
            "PBVSMFPT built from these bounds has no convergence guarantee "
            "(docs/paper000.md §1.5)",
            stacklevel=4,
        )
