"""The camera carriers of the 3-D IBVS task (paper 002): the ideal device and the iiwa 7.

Both take a held camera body twist and report the Cartesian velocity limits ``(v^M, w^M)``
(m/s, rad/s) of the next step; the scene provides a camera named :data:`CAMERA` (on the iiwa
flange, or on the mocap body :data:`CAMERA_MOUNT` of the ideal device).
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np

from controllers.geometry import exp_se3, pose
from vsenvs.robots.arm import IIWA7_DH, SerialArm, servo_info
from vsenvs.robots.velocity_limits import (
    cartesian_velocity_limits,
    joint_velocity_limits,
    nominal_velocity_limits,
    printed_velocity_limits,
)
from vsenvs.sim import Simulation, add_camera_body, add_mocap_body, load_spec, new_spec

__all__ = [
    "CAMERA",
    "CAMERA_MOUNT",
    "IIWA_CAMERA",
    "IIWA_HOME",
    "IIWA_JOINTS",
    "ArmCameraDevice",
    "IdealCameraDevice",
    "VELOCITY_LIMIT_RULES",
    "camera_device",
    "device_spec",
    "exceeds",
    "rigid_motion",
]

CAMERA = "camera"
CAMERA_MOUNT = "camera_mount"
#: iiwa home configuration (rad): the camera 0.5 m in front of the base, 0.5 m up, looking down.
IIWA_HOME = np.array([0.0, 0.25, 0.0, -1.32, 0.0, 1.57, -np.pi / 2])
#: Camera mount on the iiwa: 0.10 m along the flange z axis, optical axis = flange z.
IIWA_CAMERA = pose(np.eye(3), [0.0, 0.0, 0.10])
IIWA_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
#: The iiwa's Cartesian limits ``rule(J, q_dot_M, (v_0, w_0)) -> (v^M, w^M)`` by name
#: (docs/paper002.md §3.5): the triangle bound with the nominal ratio, the exact per-joint bound
#: with that ratio, the corrected Eqs. (78)-(79) and the printed ones.
VELOCITY_LIMIT_RULES: dict[str, Callable[..., tuple[float, float]]] = {
    "nominal": nominal_velocity_limits,
    "joint": joint_velocity_limits,
    "svd": lambda J, qdot_max, nominal: cartesian_velocity_limits(J, qdot_max),
    "paper": lambda J, qdot_max, nominal: printed_velocity_limits(J, qdot_max),
}


def exceeds(twist: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Whether the twist ``(v, w)`` exceeds the limits ``(v^M, w^M)`` (relative tolerance
    1e-6); any leading batch axes (``twist (..., 6)``, ``limits (..., 2)``)."""
    v, w = twist[..., :3], twist[..., 3:]
    speed = np.sqrt(np.stack([(v * v).sum(-1), (w * w).sum(-1)], -1))
    return (speed > limits * (1 + 1e-6)).any(-1)


def rigid_motion(T_world_camera: np.ndarray, twist: np.ndarray, period: float) -> np.ndarray:
    """The ideal device's next pose ``T exp(T_s nu^)`` (docs/paper002.md §3.1); any leading
    batch axis (``(N, 4, 4)`` by ``(N, 6)``)."""
    return T_world_camera @ exp_se3(period * twist)


class _CameraDevice(ABC):
    """What both carriers share: the held twist judged against the limits last reported.

    ``act`` reports ``twist`` (the executed physical twist), ``velocity_limits`` (those it was
    judged against: the ones the observation the action answers carried) and ``saturated``
    (the twist exceeded them, relative tolerance 1e-6).
    """

    limits: tuple[float, float]

    def velocity_limits(self) -> tuple[float, float]:
        """``(v^M, w^M)`` (m/s, rad/s) for the next step; remembered to judge the next twist."""
        self.limits = self._limits()
        return self.limits

    def act(self, twist: np.ndarray, period: float) -> dict[str, Any]:
        limits = np.array(self.limits)
        saturated = bool(exceeds(twist, limits))
        info = {"twist": twist, "velocity_limits": limits, "saturated": saturated}
        return {**info, **self.move(twist, period)}

    def at_rest(self) -> dict[str, Any]:
        """The diagnostics of a reset."""
        limits = np.array(self.velocity_limits())
        return {"twist": np.zeros(6), "velocity_limits": limits, "saturated": False}

    @abstractmethod
    def _limits(self) -> tuple[float, float]:
        """``(v^M, w^M)`` (m/s, rad/s) at the current configuration."""

    @abstractmethod
    def move(self, twist: np.ndarray, period: float) -> dict[str, Any]:
        """Execute the camera twist for ``period`` s; the carrier's own diagnostics."""


class IdealCameraDevice(_CameraDevice):
    """The ideal Cartesian motion device (002 §II-B): exact rigid motion of a free camera.

    The camera pose follows ``T <- T exp(T_s nu^)`` (docs/paper002.md §3.1) with no dynamics; a
    mocap body carries the camera in MuJoCo for rendering only.
    """

    def __init__(self, sim: Simulation, limits: tuple[float, float]) -> None:
        self.sim, self.nominal, self.limits = sim, limits, limits
        self.T_world_camera = np.eye(4)
        #: The goal camera pose: where the iiwa's camera is at ``IIWA_HOME``.
        self.T_home = IIWA7_DH.forward(IIWA_HOME) @ IIWA_CAMERA

    def place(self, T_world_camera: np.ndarray) -> bool:
        self.T_world_camera = np.array(T_world_camera, dtype=float)
        self.sim.set_mocap_pose(CAMERA_MOUNT, self.T_world_camera)
        return True

    def _limits(self) -> tuple[float, float]:
        return self.nominal

    def move(self, twist: np.ndarray, period: float) -> dict[str, Any]:
        self.place(rigid_motion(self.T_world_camera, twist, period))
        self.sim.kinematics()  # the mocap camera where the pose says (rendered sensors)
        return {}


class ArmCameraDevice(_CameraDevice):
    """The camera on the iiwa 7 flange, servoed through the joints (002 Eq. (76), docs/paper002.md
    §3.5).

    The held twist is executed by the arm's Cartesian servo at the physics rate under the
    joint-speed limit; the per-step Cartesian limits come from the camera Jacobian by ``rule``,
    a name in :data:`VELOCITY_LIMIT_RULES` (``"paper"`` warns: its limits can exceed the
    joint-speed limit, which the servo then enforces by slowing the joints).
    """

    def __init__(
        self, sim: Simulation, qdot_max: float, rule: str, nominal: tuple[float, float]
    ) -> None:
        if rule == "paper":
            warnings.warn(
                'velocity_limit_rule="paper" (the printed Eqs. (78)-(79)) can exceed the '
                "joint-speed limit (docs/paper002.md §3.5)",
                stacklevel=3,
            )
        self.sim, self.qdot_max, self.rule, self.nominal = sim, qdot_max, rule, nominal
        self.limits = nominal
        self.arm = SerialArm(sim, IIWA_JOINTS, speed_limits=np.full(7, qdot_max))
        self.arm.set_configuration(IIWA_HOME)
        #: The goal camera pose: the camera at ``IIWA_HOME``.
        self.T_home = self.T_world_camera

    @property
    def T_world_camera(self) -> np.ndarray:
        return self.sim.site_pose(CAMERA)

    def place(self, T_world_camera: np.ndarray) -> bool:
        return self.arm.solve_ik(CAMERA, T_world_camera, IIWA_HOME) is not None

    def _limits(self) -> tuple[float, float]:
        J = self.arm.site_jacobian(CAMERA)
        v_max, w_max = VELOCITY_LIMIT_RULES[self.rule](J, self.qdot_max, self.nominal)
        return min(v_max, self.nominal[0]), min(w_max, self.nominal[1])

    def move(self, twist: np.ndarray, period: float) -> dict[str, Any]:
        # The servo moves the site along D(s) = (exp(s[w]x), s v) (vsenvs.robots.arm); this v
        # makes its end point the exact rigid motion exp(T nu^) of docs/paper002.md §3.1.
        v = exp_se3(period * twist)[:3, 3] / period
        report = servo_info(self.arm.servo(np.concatenate([v, twist[3:]]), period, CAMERA))
        del report["saturated"]  # here: judged against the Cartesian limits (_CameraDevice.act)
        return {**report, "joint_speed": float(np.max(np.abs(self.arm.qdot)))}

    def at_rest(self) -> dict[str, Any]:
        report = {"joint_speed_scale": 1.0, "servo_tracking_error": np.zeros(2)}
        return {**super().at_rest(), **report, "joint_speed": 0.0, "at_joint_limit": False}


def device_spec(robot: str, fovy_deg: float) -> Any:
    """The scene's start for ``robot``: the iiwa with its flange camera (``"iiwa7"``), or a
    free camera on the mocap body :data:`CAMERA_MOUNT` (``"ideal"``); vertical fov in deg."""
    if robot == "iiwa7":
        spec = load_spec("iiwa7.xml")
        add_camera_body(spec, "flange", CAMERA, IIWA_CAMERA, fovy_deg)
    else:
        spec = new_spec()
        add_mocap_body(spec, CAMERA_MOUNT)
        add_camera_body(spec, CAMERA_MOUNT, CAMERA, np.eye(4), fovy_deg)
    return spec


def camera_device(
    robot: str, sim: Simulation, qdot_max: float, rule: str, nominal: tuple[float, float]
) -> IdealCameraDevice | ArmCameraDevice:
    """The carrier of a scene built on :func:`device_spec` (arguments as the classes')."""
    if robot == "iiwa7":
        return ArmCameraDevice(sim, qdot_max, rule, nominal)
    return IdealCameraDevice(sim, nominal)
