"""The UR10e-and-checkerboard rig of paper 000 §5, shared by ``PBVSArm`` and ``IBVS2DArm``.

:class:`BoardArmEnv` composes the plant (a UR10e built from its DH parameters, servoed at a
site: the flange, or the camera), the sensor (the eye-in-hand camera seeing a 9x6-corner
checkerboard through :class:`~vsenvs.sensors.devices.BoardCamera`) and what both tasks share:
the board on the table, the desired camera pose 0.5 m above its centre, the hand-eye mounting
and the start drawn as a random displacement from the goal with the whole board in view. A
task on this rig implements the observation, the reward and the success (its
:class:`~vsenvs.envs.base.ServoEnv` hooks).
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any

import numpy as np

from controllers import validate
from controllers.geometry import exp_so3, inverse, pose, ypr_rotation
from vsenvs.camera import INTRINSICS_ERROR
from vsenvs.contexts import Feature
from vsenvs.envs.base import KWARG_BOUNDS as TEMPLATE_BOUNDS
from vsenvs.envs.base import SCENE_CAMERA, ServoEnv
from vsenvs.robots.arm import SerialArm, SiteServo
from vsenvs.sampling import draw_until
from vsenvs.sensors.channel import Measurement
from vsenvs.sensors.checkerboard import Checkerboard, keypoint_corners
from vsenvs.sensors.devices import NOISE_PX, BoardCamera
from vsenvs.sim import (
    Simulation,
    add_camera_body,
    add_light,
    add_scene_camera,
    add_table,
    add_textured_panel,
    asset_path,
    load_spec,
)

__all__ = [
    "ACTION_SCALE",
    "CAMERA_MOUNTS",
    "KWARG_BOUNDS",
    "BoardArmEnv",
    "hand_eye_transform",
    "mounting",
    "random_displacement",
]

#: The paper's camera mountings (000 §5) as ``(x, y, z, alpha, beta, gamma)`` (m, rad).
CAMERA_MOUNTS = {
    "CAM-a": (0.03, 0.07, 0.03, 0.09, 0.27, 0.09),
    "CAM-b": (0.03, 0.07, 0.03, 0.18, 0.54, 0.18),
}
CAMERA = "camera"
#: The rig's action scale: 0.25 m/s per linear and 0.5 rad/s per angular unit action (000 §5's
#: speeds; the PBVS controllers' default ``action_scale`` is the same, tested).
ACTION_SCALE = np.array([0.25, 0.25, 0.25, 0.5, 0.5, 0.5])
_JOINTS = tuple(f"joint{i}" for i in range(1, 7))
_HOME = np.array([0.0, -1.6, -1.7, -1.4, 1.57, 0.0])  # elbow up, wrist down: the IK seed
_BOARD_CENTER = np.array([0.75, 0.0, 0.002])  # board centre on the table, base frame (m)
_CAMERA_HEIGHT = 0.5  # desired camera height above the board (m)
_VISIBLE_MARGIN = 0.05  # start poses keep every corner this fraction of the image inside
_MAX_START_DRAWS = 200
#: Range of the ``noise_px`` context feature (px): up to the "noise x3" condition's 0.9 px.
NOISE_PX_RANGE = (0.0, 1.0)
#: Physical ranges of the rig's kwargs (:class:`~controllers.validate.Interval`): an image side
#: (px, whole) from a thumbnail to 4K, a field of view from 10 deg (the smallest board fits) to
#: a fisheye, a start within the arm's reach (about 1.3 m), a printable board square, the
#: mounting ``hand_eye`` within 0.5 m of the flange along each axis (the widest translation box
#: of 000 Table 1, XYZ-b) and turned by less than 90 deg about each axis.
IMAGE_SIDE = validate.Interval(16, 4096)
HAND_EYE = (validate.Interval(-0.5, 0.5),) * 3 + (
    validate.Interval(-np.pi / 2, np.pi / 2, low_open=True, high_open=True),
) * 3
KWARG_BOUNDS: dict[str, Any] = {
    **TEMPLATE_BOUNDS,
    "image_size": IMAGE_SIDE,
    "fovy_deg": validate.Interval(10.0, 170.0),
    "noise_px": NOISE_PX,
    "start_translation": validate.Interval(0.0, 1.0),
    "start_rotation": validate.Interval(0.0, np.pi),
    "board_square": validate.Interval(0.005, 0.2),
    "intrinsics_error": INTRINSICS_ERROR,
    "hand_eye": HAND_EYE,
}


def hand_eye_transform(
    x: float, y: float, z: float, alpha: float, beta: float, gamma: float
) -> np.ndarray:
    """``H = T^f_c`` from a pose vector: ``R = R_x(gamma) R_y(beta) R_z(alpha)``
    (000 Eq. (18), resolved in docs/paper000.md §1.2).

    ``(x, y, z)`` in m; ``alpha`` yaw about z, ``beta`` pitch about y, ``gamma`` roll about x,
    in rad. CAM-a gives the matrix printed in 000 §5 to 1e-5.
    """
    return pose(ypr_rotation(alpha, beta, gamma), (x, y, z))


def random_displacement(rng: np.random.Generator, translation: float, rotation: float):
    """``[exp(rotation u), translation d]`` (m, rad) with uniform random unit vectors ``d, u``
    (``d`` drawn first, from ``rng``)."""
    d, u = rng.normal(size=(2, 3))
    return pose(exp_so3(rotation * u / np.linalg.norm(u)), translation * d / np.linalg.norm(d))


class BoardArmEnv(ServoEnv):
    """The rig (module docstring); the kwargs (and the template's, passed on) are those of the
    tasks' Arguments tables, with their defaults here, once.

    Args:
        servo_site: ``"flange"`` (the action is the flange twist) or ``"camera"``.
        hand_eye: the fixed ``H = T^f_c`` (4x4) or ``"random"`` (drawn by :meth:`_draw_hand_eye`).
        action_scale: physical units per unit action.

    These three are the task's (positional only): a user's kwarg of one of their names is the
    template's unknown-kwarg ``TypeError``.
    """

    def __init__(
        self,
        servo_site: str,
        hand_eye: np.ndarray | str,
        action_scale: np.ndarray,
        /,
        *,
        sensor: str = "keypoints",
        control_period: float = 0.15,
        terminate_on_success: bool = True,
        image_size: tuple[int, int] = (1280, 1024),
        fovy_deg: float = 60.0,
        noise_px: float = 0.3,
        start_translation: float = 0.2,
        start_rotation: float = 0.35,
        board_square: float = 0.04,
        intrinsics_error: float | np.ndarray = 0.0,
        **template: Any,
    ) -> None:
        self.terminate_on_success = validate.boolean("terminate_on_success", terminate_on_success)
        size = IMAGE_SIDE.vector("image_size", image_size, (2,))
        if np.any(size != np.round(size)):
            raise ValueError(f"image_size must be whole numbers of pixels, got {image_size!r}")
        fovy = KWARG_BOUNDS["fovy_deg"].real("fovy_deg", fovy_deg)
        self.start_displacement = (
            KWARG_BOUNDS["start_translation"].real("start_translation", start_translation),
            KWARG_BOUNDS["start_rotation"].real("start_rotation", start_rotation),
        )
        square = KWARG_BOUNDS["board_square"].real("board_square", board_square)
        self.board = Checkerboard(square=square, border=square)
        self._T_board_centre = pose(np.eye(3), self.board.center)  # the mocap body in the board
        sim = _build_scene(self.board, fovy)
        self.camera = sim.camera_model(CAMERA, int(size[0]), int(size[1]))
        self.arm = SerialArm(sim, _JOINTS)
        board_camera = BoardCamera(
            sim,
            CAMERA,
            self.camera,
            sensor,
            intrinsics_error,
            board=self.board,
            noise_px=noise_px,
            board_pose=self.true_object_pose,
        )
        self.sensor, self.noise_px = board_camera.mode, board_camera.noise_px
        self.board_camera = board_camera
        super().__init__(
            sim,
            SiteServo(self.arm, servo_site),
            self._measure,
            action_scale,
            control_period,
            **template,
        )
        self._hand_eye_spec = hand_eye
        self._goal_joints: dict[tuple[bytes, ...], np.ndarray | None] = {}
        self._T_link_flange = inverse(sim.body_pose("link6")) @ sim.site_pose("flange")
        self.T_world_board = self._initial_board_pose()
        T_world_cstar = pose(np.diag([1.0, -1.0, -1.0]), _BOARD_CENTER + [0, 0, _CAMERA_HEIGHT])
        #: Desired object pose in the camera, recorded at the goal (000 §5 protocol).
        self.T_cstar_o = inverse(T_world_cstar) @ self.T_world_board
        if not self.fully_visible(self.T_cstar_o):
            raise ValueError(
                f"the board does not fit in the image at the goal pose 0.5 m above it: "
                f"fovy_deg={fovy_deg!r} is too narrow for board_square={board_square!r}"
            )
        #: The true ``H = T^f_c`` (4x4, m); for ``"random"`` drawn at each reset.
        self.hand_eye = hand_eye.copy() if isinstance(hand_eye, np.ndarray) else np.eye(4)

    # -- named quantities --------------------------------------------------------------------
    def set_target_pose(self, T_world_board: np.ndarray) -> None:
        """Move the checkerboard to ``T_world_board`` (the board frame of the sensor module)."""
        self.T_world_board = np.asarray(T_world_board, dtype=float).copy()
        self.sim.set_mocap_pose("board", self.T_world_board @ self._T_board_centre)
        self.sim.kinematics()

    @property
    def camera_sensor(self) -> BoardCamera:
        return self.board_camera

    def true_object_pose(self) -> np.ndarray:
        """``T^c_o`` of the board in the (OpenCV) camera frame, from the simulator (once per
        frame: :meth:`~vsenvs.envs.base.ServoEnv._per_frame`)."""
        return self._per_frame("T_c_o", self._board_in_camera).copy()

    def _board_in_camera(self) -> np.ndarray:
        return inverse(self.sim.camera_pose(CAMERA)) @ self.T_world_board

    # -- the shared part of the task ---------------------------------------------------------
    def _start_episode(self, options: dict[str, Any] | None) -> dict[str, Any]:
        """Board on the table, the hand-eye mounting, a visible and reachable start at rest."""
        del options
        self.board_camera.reset()
        self.set_target_pose(self._initial_board_pose())
        self.hand_eye = self._draw_hand_eye()
        self.sim.set_body_offset(CAMERA, self._T_link_flange @ self.hand_eye)
        q_goal = self._goal_configuration()
        if q_goal is None:
            raise ValueError(
                "the desired camera pose is out of the arm's reach with this hand_eye "
                "(or board_square)"
            )

        def candidate() -> np.ndarray | None:  # the joints of a visible, reachable start
            E0 = random_displacement(self.spawned.start, *self.start_displacement)
            T_c_o = inverse(E0) @ self.T_cstar_o  # E = T^{c*}_c = T^{c*}_o (T^c_o)^{-1}
            if not self.fully_visible(T_c_o):
                return None
            return self.arm.solve_ik("flange", self._flange_for(T_c_o), q_goal)

        q0 = draw_until(
            candidate,
            lambda q: q is not None,
            _MAX_START_DRAWS,
            f"visible, reachable start pose: reduce start_translation / start_rotation "
            f"{self.start_displacement} or board_square {self.board.square}, widen fovy_deg "
            "or move the hand_eye",
        )
        assert q0 is not None  # draw_until returns an accepted draw
        self.arm.set_configuration(q0)
        return SiteServo.at_rest()

    def _goal_configuration(self) -> np.ndarray | None:
        """Joints of the desired camera pose (the seed of the start's IK), solved once per
        hand-eye mounting, board pose and desired pose: a fixed mounting solves it once."""
        key = (self.hand_eye.tobytes(), self.T_world_board.tobytes(), self.T_cstar_o.tobytes())
        if key not in self._goal_joints:
            if len(self._goal_joints) > 64:  # a random mounting: keep the cache bounded
                self._goal_joints.clear()
            T_flange = self._flange_for(self.T_cstar_o)
            self._goal_joints[key] = self.arm.solve_ik("flange", T_flange, _HOME)
        return self._goal_joints[key]

    def _initial_board_pose(self) -> np.ndarray:
        """Board pose at the start of an episode: centred on the table, printed face up."""
        return pose(np.diag([1.0, -1.0, -1.0]), _BOARD_CENTER) @ pose(np.eye(3), -self.board.center)

    def _draw_hand_eye(self) -> np.ndarray:
        """The episode's ``H``: the fixed one. A task that accepts ``"random"`` draws it in its
        override (PBVS); the others refuse ``"random"`` at construction (IBVS2DArm)."""
        assert not isinstance(self._hand_eye_spec, str), "'random' needs a task that draws H"
        return self._hand_eye_spec

    # -- the rig's context features (docs/contexts.md) ---------------------------------------
    def _sensor_features(self, intrinsics_range: tuple[float, float]) -> tuple[Feature, ...]:
        """``intrinsics_error`` (relative, one for fx, fy, cx, cy) and ``noise_px`` (px),
        defaults the kwargs'."""
        return (
            Feature.around(
                "intrinsics_error",
                "relative",
                float(np.mean(self.board_camera.intrinsics_error)),
                *intrinsics_range,
                "docs/architecture.md (intrinsics error), docs/contexts.md",
            ),
            Feature.around(
                "noise_px", "px", self.noise_px, *NOISE_PX_RANGE, "000 §5; docs/contexts.md"
            ),
        )

    def _apply_context(self, context: dict[str, float]) -> None:
        self.board_camera.set_intrinsics_error(context["intrinsics_error"])
        self.board_camera.noise_px = self.noise_px = context["noise_px"]

    def _context_in_use(self) -> dict[str, float]:
        """The sensor's features (a (4,) ``intrinsics_error`` kwarg reads back as its mean)."""
        return {
            "intrinsics_error": float(np.mean(self.board_camera.intrinsics_error)),
            "noise_px": self.board_camera.noise_px,
        }

    @abstractmethod
    def _measure(self, rng: np.random.Generator) -> Measurement:
        """The task's measurement from :attr:`board_camera` (the sensor of the template)."""

    def _flange_for(self, T_c_o: np.ndarray) -> np.ndarray:
        """World flange pose that puts the board at ``T_c_o`` in the camera: ``T_wo T_oc H^-1``."""
        return self.T_world_board @ inverse(T_c_o) @ inverse(self.hand_eye)

    def fully_visible(self, T_c_o: np.ndarray) -> bool:
        """Every corner at least 5 % of the image inside the frame with the board at ``T_c_o``."""
        pixels = keypoint_corners(T_c_o, self.camera, self.board)
        if pixels is None:
            return False
        margin = _VISIBLE_MARGIN * np.array([self.camera.width, self.camera.height])
        upper = np.array([self.camera.width, self.camera.height]) - margin
        return bool(np.all(pixels >= margin) and np.all(pixels <= upper))


def mounting(hand_eye: Any) -> np.ndarray | str:
    """The ``hand_eye`` kwarg: a mounting name, a pose vector ``(x, y, z, alpha, beta, gamma)``
    (m, rad) or ``"random"``; returns ``"random"`` or the pose vector (6,)."""
    if isinstance(hand_eye, str):
        if hand_eye == "random":
            return hand_eye
        validate.choice("hand_eye", hand_eye, [*CAMERA_MOUNTS, "random"])
        hand_eye = CAMERA_MOUNTS[hand_eye]
    return validate.entries("hand_eye", hand_eye, HAND_EYE)


def _build_scene(board: Checkerboard, fovy_deg: float) -> Simulation:
    """UR10e on a table, camera on the flange, checkerboard (mocap) and a scene camera."""
    spec = load_spec("ur10e.xml")
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 1024
    add_light(spec, [0.5, 0.5, 3.0], [0.0, 0.0, -1.0])
    add_light(spec, [-1.0, -1.0, 2.0], [0.5, 0.5, -1.0])
    add_table(spec, "table", [0.4, 0.0, 0.0], (0.9, 0.7, 0.02))
    width, height = board.size
    add_textured_panel(spec, "board", asset_path("checkerboard.png"), width, height)
    add_camera_body(spec, "flange", CAMERA, np.eye(4), fovy_deg)
    add_scene_camera(spec, SCENE_CAMERA, [2.2, -1.6, 1.5], [0.45, 0.0, 0.35])
    return Simulation(spec)
