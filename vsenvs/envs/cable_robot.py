"""``vsenvs/CableRobot-v1``: the three-cable robot of paper 001, a red ball, an RGB-D sensor."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from controllers import validate
from vsenvs.camera import INTRINSICS_ERROR
from vsenvs.contexts import ContextSpace, Feature
from vsenvs.envs.base import KWARG_BOUNDS as TEMPLATE_BOUNDS
from vsenvs.envs.base import SCENE_CAMERA, ServoEnv
from vsenvs.robots.cable import (
    PAPER_MOTORS,
    CableRobot,
    RegionExit,
    add_cable_robot,
    check_motor_frame,
    random_motors,
    random_point,
    region_violation,
)
from vsenvs.sensors.channel import Reading
from vsenvs.sensors.devices import POSITION_NOISE, BallCamera
from vsenvs.sim import Simulation, add_light, add_scene_camera, new_spec

__all__ = ["KWARG_BOUNDS", "P0", "PT", "CableRobotEnv"]

#: Start and target of the paper's experiment (paper 001 Section 6), m.
P0 = np.array([0.540, 0.220, 0.459])
PT = np.array([0.400, 0.400, 0.150])
#: The paper's sensor place (Section 6) and the workspace point it looks at, m.
SENSOR_POSE = ((1.737, 0.286, 0.225), (0.45, 0.30, 0.30))
SENSOR = "sensor"
#: 640x480 at the vertical field of view of a PrimeSense Carmine (45 deg; 57.8 deg across).
SENSOR_SIZE, SENSOR_FOVY = (640, 480), 45.0
#: Range of uniformly drawn pulley radii for ``pulley_radii="random"`` (m), also the range
#: of the radius context features: the intervals CableMFPT's defaults assume (docs/paper001.md).
RADIUS_RANGE = (0.008, 0.012)
#: Range of the ``position_noise`` context feature (m): up to the "noise x3" condition's 3 mm.
POSITION_NOISE_RANGE = (0.0, 0.003)
#: The pulley-radius context features of motors A, B, C.
RADIUS_FEATURES = ("pulley_radius_A", "pulley_radius_B", "pulley_radius_C")
#: ``camera_pose``: coordinate bound (m; the rig is under 1 m across) and the least distance of
#: the look-at point (m), also the least sine of the view direction's angle from the vertical.
CAMERA_POSE_BOUND, MIN_LOOK_DISTANCE = 10.0, 1e-3
#: Largest ``action_scale`` (rad/s per unit action, about 10,000 rpm): beyond any motor of the rig.
MAX_ACTION_SCALE = 1000.0
_TIMESTEP = 0.002  # s, physics step
#: The ball's radius (m, :func:`~vsenvs.robots.cable.add_cable_robot`): a fixed ``p_start`` or
#: ``p_ref`` keeps the ball between the floor (z = 0) and the motors' plane, this far from each.
BALL_CLEARANCE = 0.025
#: ``motors``: coordinates within 10 m, a common height from 0.25 m (room for the drawn points'
#: z band [0.10, z_m - 0.10] m) to 10 m.
MOTOR_COORDINATE, MOTOR_HEIGHT = validate.Interval(-10.0, 10.0), validate.Interval(0.25, 10.0)
#: The physical range of each kwarg (:class:`~controllers.validate.Interval`; a tuple: per
#: component, None where the valid region alone bounds it): a pulley from 1 mm to 10 cm; a
#: tolerance below an eighth of the default start's 0.38 m error; noise, margin and slack far
#: below the rig's size (under 1 m across); a damping whose settling time mass / damping lies
#: in [5 ms, 0.5 s]; a penalty at most 100 m of error (the reward's unit); at most 10^6 motor
#: steps per revolution (microstepped steppers have about 5e4).
HEIGHT = validate.Interval(BALL_CLEARANCE, PAPER_MOTORS[0, 2] - BALL_CLEARANCE)
# Any: an Interval per kwarg, or a tuple of them per entry (p_start, p_ref).
KWARG_BOUNDS: dict[str, Any] = {
    **TEMPLATE_BOUNDS,
    "pulley_radii": validate.Interval(0.001, 0.1),
    "p_start": (None, None, HEIGHT),
    "p_ref": (None, None, HEIGHT),
    "action_scale": validate.Interval(0.0, MAX_ACTION_SCALE, low_open=True),
    "position_noise": POSITION_NOISE,
    "ball_damping": validate.Interval(0.1, 10.0),
    "success_tolerance": validate.Interval(0.0, 0.05, low_open=True),
    "region_margin": validate.Interval(0.0, 0.1),
    "slack_tolerance": validate.Interval(0.0, 0.01),
    "region_penalty": validate.Interval(0.0, 100.0),
    "intrinsics_error": INTRINSICS_ERROR,
    "motor_steps_per_rev": validate.Interval(1, 10**6),
}


class CableRobotEnv(ServoEnv):
    """## Description

    The cable robot of paper 001 (Blanchini et al., IFAC 2023), Figs. 1-2: a red ball hangs from
    three cables wound on the pulleys of motors at ``A``, ``B``, ``C`` (common height ``z_m``,
    ``x_A = x_B``, ``y_B < y_C < y_A``, ``x_C < x_A``; docs/paper001.md §2.3). Motor ``i`` turning
    at ``omega_i`` unwinds its cable at ``r_i omega_i`` with pulley radii ``r`` unknown to the
    controller (docs/paper001.md §2.1). Each cable is a MuJoCo spatial tendon whose upper length
    limit is the unwound length ``l_i``: it pulls, never pushes, and goes slack if longer than the
    distance. The task is to bring the ball centre ``p`` to ``p_ref`` from the error measured by a
    sensor.

    The ball (radius 25 mm, 50 g) has viscous damping ``ball_damping`` (1 N s/m) on each axis
    and a taut cable a 5 ms constraint time constant. Measured (50 random 0.1 s commands of up
    to 5 rad/s from P0): at the end of a command the ball lags the trilateration of the
    commanded lengths by 0.31 mm (median; at most 0.79 mm); once the motors stop it is within
    0.1 mm of it after 12 ms (at most 18 ms) and settles to a residual 0.03 mm, the cables'
    static stretch under its weight. So the plant is static between commands, as paper 001's
    Eq. (1) assumes. Near an edge of the triangle one tension is small and the ball follows
    fast unwinding more slowly (a cable may go slack for a moment; ``info["slack"]``).

    ## Action Space

    ``Box(-1, 1, (3,), float32)``: the motor angular velocities of A, B, C in units of
    ``action_scale`` (rad/s each), held for ``control_period`` s; components outside [-1, 1]
    are clipped (``info["action_clipped"]``).

    | index | action | unit |
    | --- | --- | --- |
    | 0, 1, 2 | ``omega_A, omega_B, omega_C / action_scale`` | rad/s per unit |

    ## Observation Space

    ``Box(-2, 2, (3,), float32)``: the measured error ``e = p - p_ref`` (m), paper 001
    Eqs. (9)-(11). ``sensor="position"``: the true centre plus white Gaussian noise of
    ``position_noise`` m per axis. ``sensor="rgbd"``: a 640x480 PrimeSense-class RGB-D camera at
    ``camera_pose`` renders a frame, :func:`~vsenvs.sensors.ball.detect_ball` finds the ball
    (difference of Gaussians on the red channel, depth read there, back-projected, radius added
    along the ray; Section 6) and the sensor's known extrinsics ``sensor_pose`` (intrinsics
    ``sensor_camera``) map it to the world. While the ball is not found the last measurement is
    repeated, zero error before the first one (``info["target_visible"] = False``).

    ## Rewards

    ``-||e_true||`` (m) each step, minus ``region_penalty`` on the step that leaves the valid
    region.

    ## Starting State

    Motors, radii, ``p_start`` and ``p_ref`` as given, or drawn (``"random"``) from the
    episode's streams: motors and radii from ``context``, the points from ``start``.
    Drawn points are at least ``region_margin`` m inside every edge of the
    triangle (3 cm: there the Jacobian entries' ratio ``max|J_ik| / min|J_ik|`` is at most
    61.5, inside the ``beta / alpha = 100`` of Eq. (15) even with radii 1.5 apart; docs/paper001.md
    §2.4) and have ``z`` in ``[0.10, z_m - 0.10]`` m. The ball starts at rest at ``p_start`` with
    taut cables, settled for 0.2 s.

    ## Episode End

    Termination: success ``||e_true|| < success_tolerance`` (if ``terminate_on_success``);
    leaving the valid region (docs/paper001.md §2.1: the ball's projection not strictly inside the
    triangle or the ball above the motors; or commanded lengths that need a slack cable at rest,
    i.e. unrealisable lengths or lengths whose trilateration is outside the region), reported in
    ``info["left_region"]`` with the reason in ``info["region_violation"]``, the edge crossed in
    ``info["violation_edge"]`` (``"AB"``, ``"BC"``, ``"CA"``, ``"above the motors"``; for the
    commanded lengths the edge their rest point lies on) and the cable that goes slack in
    ``info["violation_cable"]`` (``"A"``, ``"B"``, ``"C"``, or several; ``""`` if none is
    named; all three are ``""`` inside the region). A cable slack for
    a moment while the ball catches up with fast unwinding is dynamics, not an exit: it is
    reported per cable in ``info["slack"]`` (slack > ``slack_tolerance``); the ball not found
    for more than ``max_lost_frames`` consecutive frames. Truncation: ``max_episode_steps``
    (1000 steps = 100 s) of ``register``.

    ## Arguments

    | kwarg | default | meaning |
    | --- | --- | --- |
    | ``sensor`` | ``"position"`` | ``"position"`` (true centre + noise) or ``"rgbd"`` (rendered) |
    | ``motors`` | ``PAPER_MOTORS`` | (3, 3) rows A, B, C (m), or ``"random"`` (docs/paper001.md
    §2.3 frames); coordinates in [-10, 10], height z_m in [0.25, 10] |
    | ``pulley_radii`` | ``(0.01, 0.01, 0.01)`` | (3,) m, or ``"random"`` (uniform 8-12 mm), in
    [0.001, 0.1] |
    | ``p_start`` | ``P0`` | (3,) m, or ``"random"``; P0 = (0.540, 0.220, 0.459); z in [0.025, 0.64]
    (the ball between floor and motors: [0.025, z_m - 0.025]) |
    | ``p_ref`` | ``PT`` | (3,) m, or ``"random"``; PT = (0.400, 0.400, 0.150); z in [0.025, 0.64]
    (the ball between floor and motors: [0.025, z_m - 0.025]) |
    | ``control_period`` | ``0.1`` | s each action is held (10 Hz: frame, detection, command), in
    [0.0001, 10] |
    | ``action_scale`` | ``10.0`` | rad/s per unit action, <= 1000 (``r gamma = 2``: unsaturated),
    in (0, 1000] |
    | ``position_noise`` | ``0.001`` | m, standard deviation per axis of ``sensor="position"``, in
    [0, 0.05] |
    | ``ball_damping`` | ``1.0`` | N s/m, viscous damping of the ball on each axis, in [0.1, 10] |
    | ``camera_pose`` | ``SENSOR_POSE`` | sensor position (1.737, 0.286, 0.225), look-at (m) |
    | ``success_tolerance`` | ``0.01`` | m on ``||e_true||`` (Section 6), in (0, 0.05] |
    | ``region_margin`` | ``0.03`` | m from the edges for drawn points, in [0, 0.1] |
    | ``slack_tolerance`` | ``5e-4`` | m of slack reported as a slack cable in ``info["slack"]``, in
    [0, 0.01] |
    | ``max_lost_frames`` | ``3`` | frames without the ball before terminating, in [0, 1e+06] |
    | ``region_penalty`` | ``1.0`` | reward subtracted on leaving the region, in [0, 100] |
    | ``terminate_on_success`` | ``True`` | end the episode at the tolerance |
    | ``intrinsics_error`` | ``0.0`` | relative error of (fx, fy, cx, cy) of the ``"rgbd"`` model,
    in (-0.5, 0.5) |
    | ``motor_steps_per_rev`` | ``None`` | None: ideal motors; 200: the rig's steppers (below), in
    [1, 1e+06] |
    | ``latency`` | ``0.0`` | measurement age (s), whole control periods, in [0, 10] |
    | ``dropout`` | ``0.0`` | probability that a frame is lost, in [0, 0.99] |
    | ``render_mode``, ``render_size`` | ``None, (640, 480)`` | scene camera mode, (width, height)
    in [1, 4096] |
    | ``context`` | ``None`` | None, a dict or a distribution: the features win over their kwargs |
    | ``context_visible`` | ``False`` | append the context to the observation (docs/contexts.md) |
    | ``obs_type`` | ``"state"`` | ``"state"``, ``"pixels"`` or ``"state_pixels"`` (below) |
    | ``pixel_size`` | ``(84, 84)`` | (width, height) of the ``"pixels"`` image, whole pixels
    in [4, 4096] |

    ``obs_type="pixels"`` observes the fixed RGB-D sensor's colour camera at ``camera_pose``
    instead: an RGB ``Box(0, 255, (H, W, 3), uint8)`` rendered at ``pixel_size = (W, H)``;
    ``"state_pixels"`` a Dict of the observation above and ``"pixels"``. The image goes through
    the sensor channel with the measurement (``latency`` delays it, a dropped frame holds the
    last one; docs/architecture.md, "Pixel observations").

    Fixed ``p_start`` and ``p_ref`` outside the valid region raise at construction (with
    ``motors="random"``: at the reset that draws the motors). ``camera_pose`` coordinates lie
    within 10 m of the origin, its look-at point at least 1 mm from its position and not
    straight above or below it.

    The realism kwargs act in the sensor layer (docs/architecture.md): the observed error is
    the measurement of ``latency`` s ago, a dropped frame is held like a ball not found, and
    the ``"rgbd"`` detector back-projects with the perturbed intrinsics (``"position"`` has no
    camera model, so ``intrinsics_error`` does not change it).

    Stepper motors (``motor_steps_per_rev``, paper 001 Section 5: 200 steps per revolution):
    after each command a motor stands at the step nearest its commanded angle, the sum of the
    commanded increments since the reset (``info["commanded_motor_angles"]``, rad), so
    ``info["motor_angles"]`` is a multiple of ``2 pi / steps``, at most half a step from the
    commanded angle, and the error does not accumulate; the cable follows the stepped angle.

    ## Version History

    * v1: each reset's seed spawns one random stream per consumer (start, context, noise,
      dropout, disturbance: docs/architecture.md), so seeded episodes differ from v0's;
      dynamics, rewards, spaces and kwargs are unchanged.
    * v0: initial version.
    """

    KWARG_BOUNDS = KWARG_BOUNDS

    plant: CableRobot  # the template's plant, as this task builds it

    def __init__(
        self,
        sensor: str = "position",
        motors: np.ndarray | str = PAPER_MOTORS,
        pulley_radii: ArrayLike | str = (0.01, 0.01, 0.01),
        p_start: np.ndarray | str = P0,
        p_ref: np.ndarray | str = PT,
        control_period: float = 0.1,
        action_scale: float = 10.0,
        position_noise: float = 0.001,
        ball_damping: float = 1.0,
        camera_pose: tuple[ArrayLike, ArrayLike] = SENSOR_POSE,
        success_tolerance: float = 0.01,
        region_margin: float = 0.03,
        slack_tolerance: float = 5e-4,
        region_penalty: float = 1.0,
        terminate_on_success: bool = True,
        intrinsics_error: float = 0.0,
        motor_steps_per_rev: int | None = None,
        **kwargs: Any,
    ) -> None:
        self._motors = _choice(motors, "motors", (3, 3))
        self._radii = _choice(pulley_radii, "pulley_radii", (3,))
        if not isinstance(self._radii, str):
            KWARG_BOUNDS["pulley_radii"].vector("pulley_radii", self._radii, (3,))
        if not isinstance(self._motors, str):
            MOTOR_COORDINATE.vector("motors", self._motors, (3, 3))
            MOTOR_HEIGHT.real("motors height z_m", self._motors[0, 2])
        self._p_start = _choice(p_start, "p_start", (3,))
        self._p_ref = _choice(p_ref, "p_ref", (3,))
        if not isinstance(self._motors, str):  # fixed motors: check the fixed points now
            check_motor_frame(self._motors)
            for name, point in (("p_start", self._p_start), ("p_ref", self._p_ref)):
                if not isinstance(point, str):
                    _inside_region(point, name, self._motors)
        bounds = KWARG_BOUNDS
        self.success_tolerance = bounds["success_tolerance"].real(
            "success_tolerance", success_tolerance
        )
        self.region_margin = bounds["region_margin"].real("region_margin", region_margin)
        self.slack_tolerance = bounds["slack_tolerance"].real("slack_tolerance", slack_tolerance)
        self.region_penalty = bounds["region_penalty"].real("region_penalty", region_penalty)
        self.terminate_on_success = validate.boolean("terminate_on_success", terminate_on_success)
        scale = bounds["action_scale"].real("action_scale", action_scale)
        damping = bounds["ball_damping"].real("ball_damping", ball_damping)
        sim = Simulation(_scene(_camera_pose(camera_pose), damping))
        if motor_steps_per_rev is not None:
            motor_steps_per_rev = bounds["motor_steps_per_rev"].integer(
                "motor_steps_per_rev", motor_steps_per_rev
            )
        self.motor_steps_per_rev = motor_steps_per_rev
        self.plant = CableRobot(sim, scale, motor_steps_per_rev)
        # The sensor is fixed in the world: its intrinsics and known extrinsics are constants.
        self.sensor_camera = sim.camera_model(SENSOR, *SENSOR_SIZE)
        camera = BallCamera(
            sim,
            SENSOR,
            self.sensor_camera,
            sensor,
            intrinsics_error,
            position_noise=position_noise,
            ball=self._ball,
        )
        self.sensor, self.position_noise, self.sensor_pose = (
            camera.mode,
            camera.position_noise,
            camera.pose,
        )
        self.ball_camera = camera
        self._context_radii: np.ndarray | None = None  # a context's radii (m)
        super().__init__(sim, self.plant, camera, np.full(3, scale), control_period, **kwargs)
        # |e| is bounded by the workspace (under 1 m across); 2 m leaves room for sensor noise.
        self.observation_space = gym.spaces.Box(-2.0, 2.0, shape=(3,), dtype=np.float32)
        self.p_ref = np.zeros(3)

    @property
    def camera_sensor(self) -> BallCamera:
        return self.ball_camera

    def _ball(self) -> tuple[np.ndarray, float]:
        return self.plant.ball_position, self.plant.ball_radius

    # -- the context (docs/contexts.md) ----------------------------------------------------------
    def _context_space(self) -> ContextSpace:
        """The pulley radii in ``RADIUS_RANGE`` (defaults the kwarg's, clipped; 10 mm for
        ``"random"``) and the ``"position"`` sensor's noise."""
        radii = np.full(3, np.mean(RADIUS_RANGE)) if isinstance(self._radii, str) else self._radii
        source = "001 §5; docs/paper001.md §2.1"
        return ContextSpace(
            (
                *(
                    Feature.around(name, "m", r, *RADIUS_RANGE, source)
                    for name, r in zip(RADIUS_FEATURES, radii, strict=True)
                ),
                Feature.around(
                    "position_noise",
                    "m",
                    self.position_noise,
                    *POSITION_NOISE_RANGE,
                    "001 Section 6; docs/contexts.md",
                ),
            )
        )

    def _apply_context(self, context: dict[str, float]) -> None:
        self._context_radii = np.array([context[name] for name in RADIUS_FEATURES])
        self.ball_camera.position_noise = self.position_noise = context["position_noise"]

    def _context_in_use(self) -> dict[str, float]:
        radii = dict(zip(RADIUS_FEATURES, map(float, self.plant.radii), strict=True))
        return {**radii, "position_noise": self.ball_camera.position_noise}

    # -- the task ------------------------------------------------------------------------------
    def _start_episode(self, options: dict[str, Any] | None) -> dict[str, Any]:
        del options
        rng = self.spawned.context
        motors = random_motors(rng) if isinstance(self._motors, str) else self._motors
        self.plant.set_motors(motors)
        if self._context_radii is not None:  # a context wins over the pulley_radii kwarg
            radii = self._context_radii
        elif isinstance(self._radii, str):
            radii = rng.uniform(*RADIUS_RANGE, 3)
        else:
            radii = self._radii
        self.plant.radii = np.array(radii, dtype=float)
        self.p_ref = self._point(self._p_ref, "p_ref")
        self.plant.reset(self._point(self._p_start, "p_start"))
        return {
            "saturated": False,
            "motors": motors.copy(),
            "pulley_radii": self.plant.radii.copy(),
        }

    def _initial_measurement(self) -> np.ndarray:
        return self.p_ref.copy()  # no measurement yet: zero error until one comes

    def _observe(self, reading: Reading) -> tuple[np.ndarray, dict[str, Any]]:
        p = self.plant.ball_position
        error_true, error_measured = p - self.p_ref, reading.value - self.p_ref
        violation = self.plant.violation() or RegionExit("", "", "")
        info = {
            "is_success": bool(np.linalg.norm(error_true) < self.success_tolerance),
            "error_true": error_true,
            "error_measured": error_measured,
            "left_region": bool(violation.reason),
            "region_violation": violation.reason,
            "violation_edge": violation.edge,
            "violation_cable": violation.cable,
            "slack": self.plant.slack(self.slack_tolerance),
            "position": p,
            "cable_lengths": self.plant.unwound_lengths,
            "motor_angles": self.plant.motor_angles.copy(),
            "commanded_motor_angles": self.plant.commanded_angles.copy(),
        }
        return error_measured, info  # projected onto the Box by the template

    def _reward_and_termination(self, info: dict[str, Any]) -> tuple[float, bool]:
        reward = -float(np.linalg.norm(info["error_true"]))
        reward -= self.region_penalty * info["left_region"]
        success = self.terminate_on_success and info["is_success"]
        return reward, bool(info["left_region"] or success)

    # -- helpers -----------------------------------------------------------------------------
    def _point(self, choice: np.ndarray | str, name: str) -> np.ndarray:
        """A given point checked against the valid region, or one drawn inside it."""
        if isinstance(choice, str):
            return random_point(self.spawned.start, self.plant.motors, self.region_margin)
        return _inside_region(choice, name, self.plant.motors)


def _scene(camera_pose: np.ndarray, ball_damping: float) -> Any:
    """The rig: cable robot, light, the RGB-D sensor and the scene camera."""
    spec = new_spec(_TIMESTEP, implicit=True)
    add_cable_robot(spec, ball_damping=ball_damping)
    add_light(spec, [0.9, 0.3, 2.5], [-0.3, 0.0, -1.0], directional=False, diffuse=(0.8,) * 3)
    add_scene_camera(spec, SENSOR, camera_pose[0], camera_pose[1], fovy_deg=SENSOR_FOVY)
    add_scene_camera(spec, SCENE_CAMERA, np.array([1.9, -1.0, 1.3]), np.array([0.45, 0.3, 0.3]))
    return spec


def _camera_pose(value: Any) -> np.ndarray:
    """The ``camera_pose`` kwarg as (2, 3): a position and a look-at point (m).

    Both within ``CAMERA_POSE_BOUND`` m of the origin, the look-at point at least
    ``MIN_LOOK_DISTANCE`` from the position and not straight above or below it (the camera's
    image up is world z, docs/paper001.md §2.1 frame), so the camera frame is defined.
    """
    bound = CAMERA_POSE_BOUND
    pose = validate.vector("camera_pose", value, (2, 3), -bound, bound)
    forward = pose[1] - pose[0]
    distance = float(np.linalg.norm(forward))
    if distance < MIN_LOOK_DISTANCE:
        raise ValueError(
            f"camera_pose must look at a point at least {MIN_LOOK_DISTANCE} m from its "
            f"position, got {pose.tolist()}"
        )
    if np.linalg.norm(forward[:2]) < MIN_LOOK_DISTANCE * distance:
        raise ValueError(f"camera_pose must not look straight up or down, got {pose.tolist()}")
    return pose


def _inside_region(point: np.ndarray, name: str, motors: np.ndarray) -> np.ndarray:
    """A copy of the fixed point ``name`` (m), or a ValueError if outside the valid region."""
    violation = region_violation(point, motors)
    if violation is not None:
        raise ValueError(f"{name} = {point} is outside the valid region of the motors: {violation}")
    height = validate.Interval(BALL_CLEARANCE, motors[0, 2] - BALL_CLEARANCE)
    validate.entries(name, point, (None, None, height))  # the ball between floor and motors
    return point.copy()


def _choice(value: Any, name: str, shape: tuple[int, ...]) -> np.ndarray | str:
    """``"random"`` or a finite array of ``shape``."""
    if isinstance(value, str):
        return validate.choice(name, value, ("random",))
    return validate.vector(name, value, shape)
