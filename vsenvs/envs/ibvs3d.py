"""The RGB-D 3-D IBVS environments of paper 002 (docs/paper002.md §3): a camera servoed on n 3-D
points.

A camera (on an LBR iiwa 7 flange, or the paper's ideal Cartesian motion device) sees an
object carrying n feature points; the features are the points in the camera frame,
``s = (s_1, ..., s_n)`` (002 Eqs. (2)-(3)), and the goal is the feature set ``s*`` seen from the
goal camera pose. :class:`IBVS3DEnv` is regulation; its tracking variant is
:class:`vsenvs.envs.ibvs3d_tracking.IBVS3DTrackingEnv`.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from controllers import validate
from controllers.geometry import exp_so3, inverse, pose, principal_axes
from vsenvs.camera import INTRINSICS_ERROR, CameraModel, transform_points
from vsenvs.contexts import ContextSpace, Feature
from vsenvs.envs.base import GOALS, SCENE_CAMERA, ServoEnv
from vsenvs.envs.base import KWARG_BOUNDS as TEMPLATE_BOUNDS
from vsenvs.robots.camera_devices import (
    CAMERA,
    VELOCITY_LIMIT_RULES,
    ArmCameraDevice,
    IdealCameraDevice,
    camera_device,
    device_spec,
)
from vsenvs.sensors.channel import Reading
from vsenvs.sensors.devices import DEPTH_NOISE, PointCamera
from vsenvs.sensors.markers import marker_colors
from vsenvs.sim import (
    Simulation,
    add_light,
    add_point_markers,
    add_scene_camera,
    add_table,
)

__all__ = ["FEATURE_PRESETS", "KWARG_BOUNDS", "IBVS3DEnv"]

#: Target feature sets ``s*`` (n, 3) in the goal camera frame (m), docs/paper002.md §3.4: "box" is
# set B : (6 points in a 15 cm box centred at 0.4 m depth, seed 3), "rectangle" set A (coplanar 12 x
# 8 cm).
FEATURE_PRESETS: dict[str, np.ndarray] = {
    "box": np.random.default_rng(3).uniform(-0.075, 0.075, (6, 3)) + [0.0, 0.0, 0.4],
    "rectangle": np.array(
        [[-0.06, -0.04, 0.4], [0.06, -0.04, 0.4], [0.06, 0.04, 0.4], [-0.06, 0.04, 0.4]]
    ),
}
OBJECT = "object"
#: RealSense D435-class colour camera at 640 x 480: fx = fy = 240 / tan(21.25 deg) = 616 px.
D435_FOVY_DEG = 42.5
MARKER_RADIUS = 0.006  # m
FEATURE_BOUND = 10.0  # m: bound of the feature observation (the scene is about 1 m across)
#: Upper bound of ``max_linear_speed`` (m/s) and ``max_angular_speed`` (rad/s): far above the
#: iiwa's Cartesian reach at ``q_dot_M`` and above any useful ideal-device speed for a 1 m scene.
MAX_SPEED = 10.0
#: Lower bound of ``joint_speed_limit`` (rad/s, 0.06 deg/s): slower than any servo joint moves;
#: far below it a period's joint budget sinks to the servo's 1e-11 rad Newton resolution and
#: its path search divides by a zero step.
MIN_JOINT_SPEED = 1e-3
#: Ranges of the context features ``depth_noise`` (relative, up to the "noise x3" condition's
#: 0.03) and ``intrinsics_error`` (relative).
DEPTH_NOISE_RANGE, INTRINSICS_RANGE = (0.0, 0.03), (-0.03, 0.03)
#: ``success_tolerance`` (m): at most the 2 mm of 002 §V, below the smallest e_M a default start
#: draws (2.65 mm: 5 deg and a 3.7 cm translation cancelling the box's centroid motion).
SUCCESS_TOLERANCE = validate.Interval(0.0, 0.002, low_open=True)
#: ``target_features``: markers at least two radii apart (two equal points are one marker),
#: at most 45 of them (their hues stay 8 deg apart, :mod:`vsenvs.sensors.markers`).
MIN_FEATURE_DISTANCE, MAX_FEATURES = 2 * MARKER_RADIUS, 45
#: The physical range of each kwarg (:class:`~controllers.validate.Interval`; a tuple: per
#: component): a start within the observation's 10 m, a joint speed from ``MIN_JOINT_SPEED`` up
#: to the iiwa 7's fastest joint (180 deg/s), the ideal device's speeds in (0, 10].
KWARG_BOUNDS = {
    **TEMPLATE_BOUNDS,
    "initial_rotation_deg": validate.Interval(0.0, 180.0),
    "initial_translation": validate.Interval(-FEATURE_BOUND, FEATURE_BOUND),
    "depth_noise": DEPTH_NOISE,
    "max_linear_speed": validate.Interval(0.0, MAX_SPEED, low_open=True),
    "max_angular_speed": validate.Interval(0.0, MAX_SPEED, low_open=True),
    "joint_speed_limit": validate.Interval(MIN_JOINT_SPEED, np.pi),
    "success_tolerance": SUCCESS_TOLERANCE,
    "intrinsics_error": INTRINSICS_ERROR,
}


class IBVS3DEnv(ServoEnv):
    """## Description

    Sampled-data image-based visual servoing with 3-D point features (paper 002, docs/paper002.md
    §3). An eye-in-hand RGB-D camera (640 x 480, D435-class intrinsics) sees an object carrying n
    points; the features are the points in the camera frame, ``s_i`` (m, OpenCV frame: z along
    the optical axis), and the task is to bring ``s`` to ``s*``, the points seen from the goal
    pose. ``robot="iiwa7"``: the camera sits 0.10 m along the flange z of an LBR iiwa 7 R800
    and the held twist is executed through the joints by ``q_dot = J^+ nu`` (Eq. (76)) at the
    physics rate with ``|q_dot_i| <= q_dot_M``; ``robot="ideal"``: the ideal Cartesian motion
    device of the paper's simulations, exact rigid motion ``T <- T exp(T_s nu^)`` (docs/paper002.md
    §3.1).

    ## Action Space

    ``Box(-1, 1, (6,), float32)``, the camera body twist ``nu = (v, w)`` held for
    ``control_period`` s, scaled by ``action_scale = (v0, v0, v0, w0, w0, w0)``:

    | index | quantity | unit (after scaling) |
    | --- | --- | --- |
    | 0-2 | linear velocity v in the camera frame | m/s |
    | 3-5 | angular velocity w in the camera frame | rad/s |

    ## Observation Space

    ``Dict``: ``features`` (3n,) the measured ``s`` (m); ``target`` (3n,) ``s*`` (m);
    ``velocity_limits`` (2,) ``(v^M, w^M)`` (m/s, rad/s) for the next step (ideal: fixed; iiwa:
    from the camera Jacobian, docs/paper002.md §3.5, ``velocity_limit_rule``). All float32. A point
    not seen keeps its last measurement (its true position if it was never seen).

    ## Rewards

    ``-e_M`` with ``e_M = |s - s*| / sqrt(n)`` the true RMS point error (m).

    ## Starting State

    ``s_i(0) = R(r0, theta0) s*_i + p0`` (002 Eq. (11), docs/paper002.md §3.4 "paper" convention),
    i.e. the camera starts at ``T_goal (R0^T, -R0^T p0)``. ``theta0 = initial_rotation_deg``
    (default U(5, 30) deg), ``r0 = initial_axis`` ("ra", "rb", "rab": the undesired-equilibrium axes
    of Eq. (27), docs/paper002.md §3.2; "random" (default); or a 3-vector), ``p0 =
    initial_translation`` (default: a random direction, 2-8 cm; the Figs. 8-9 campaign uses (0.3, 0,
    0) m). Random draws are repeated until every point is in view (with ``check_visibility``) and,
    on the iiwa, the start is reachable (a ValueError at reset if 100 draws find none).

    ## Episode End

    Termination: success ``e_M < success_tolerance`` (true error; if ``terminate_on_success``),
    fewer than ``min_visible_points`` points in view, or an iiwa joint at its position limit.
    Truncation: ``max_episode_steps`` of the registration (800 steps = 40 s).

    ## Arguments

    | kwarg | default | meaning |
    | --- | --- | --- |
    | ``robot`` | ``"iiwa7"`` | ``"iiwa7"`` or ``"ideal"`` |
    | ``sensor`` | ``"points"`` | ``"points"`` or ``"rgbd"`` (below) |
    | ``target_features`` | ``"box"`` | ``s*`` (n, 3) m, within 10 m, or a preset name; 3 to 45
    points, each pair at least 0.012 m apart (one marker each) |
    | ``initial_rotation_deg`` | ``None`` | theta0 (deg); None: U(5, 30) deg, in [0, 180] |
    | ``initial_axis`` | ``"random"`` | r0 |
    | ``initial_translation`` | ``None`` | p0 (m); None: random direction, 2-8 cm, in [-10, 10] |
    | ``check_visibility`` | ``True`` | ``"points"``: see only points in the image (below) |
    | ``control_period`` | ``0.05`` | T (s), in [0.0001, 10] |
    | ``depth_noise`` | ``0.01`` | relative depth noise of ``"points"``, in [0, 1) |
    | ``max_linear_speed`` | ``0.1`` | v^M of the ideal device, v0 (m/s), in (0, 10] |
    | ``max_angular_speed`` | ``0.75`` | w^M of the ideal device, w0 (rad/s), in (0, 10] |
    | ``joint_speed_limit`` | ``1.0`` | ``q_dot_M`` (rad/s), the FRI set-up of 002 §V-A, in [0.001,
    3.14159] |
    | ``velocity_limit_rule`` | ``"nominal"`` | iiwa limits (below): nominal, joint, svd, paper |
    | ``min_visible_points`` | ``None`` | fewer points in view end the episode; None: n |
    | ``success_tolerance`` | ``0.002`` | e_M tolerance (m), in (0, 0.002] |
    | ``terminate_on_success`` | ``True`` | end the episode at success |
    | ``max_lost_frames`` | ``0`` | consecutive lost frames tolerated (below), in [0, 1e+06] |
    | ``intrinsics_error`` | ``0.0`` | relative error of (fx, fy, cx, cy) of the back-projection, in
    (-0.5, 0.5) |
    | ``latency`` | ``0.0`` | measurement age (s), whole control periods, in [0, 10] |
    | ``dropout`` | ``0.0`` | probability that a frame is lost, in [0, 0.99] |
    | ``render_mode``, ``render_size`` | ``None, (640, 480)`` | scene camera mode, (width, height)
    in [1, 4096] |
    | ``goal`` | ``"taught"`` | the ``target`` observed: ``"taught"``, ``"metric"`` (below) |
    | ``context`` | ``None`` | None, a dict or a distribution: the features win over their kwargs |
    | ``context_visible`` | ``False`` | append the context to the observation (docs/contexts.md) |
    | ``obs_type`` | ``"state"`` | ``"state"``, ``"pixels"`` or ``"state_pixels"`` (below) |
    | ``pixel_size`` | ``(84, 84)`` | (width, height) of the ``"pixels"`` image, whole pixels
    in [4, 4096] |

    ``obs_type="pixels"`` observes the eye-in-hand colour camera instead: an RGB ``Box(0, 255,
    (H, W, 3), uint8)`` rendered at ``pixel_size = (W, H)``; ``"state_pixels"`` a Dict of the
    observation above and ``"pixels"``. The image goes through the sensor channel with the
    measurement (``latency`` delays it, a dropped frame holds the last one;
    docs/architecture.md, "Pixel observations").

    A frame with fewer than ``min_visible_points`` points seen (or dropped) is lost; the
    episode ends after more than ``max_lost_frames`` lost frames in a row (0: at once). The
    realism kwargs act in the sensor layer (docs/architecture.md): the observed ``s`` is the
    measurement of ``latency`` s ago; with ``intrinsics_error`` the points are back-projected
    with the perturbed ``K'`` (for ``"points"``: ``s' = K'^-1 K s``, exactly what projecting
    with ``K`` and back-projecting with ``K'`` gives). With ``goal="taught"`` (the default) the
    observed ``target`` is ``s*`` as the sensor reports it at the goal (``K'^-1 K s*``, teach by
    showing), so the measured error vanishes at the true goal; ``"metric"`` observes the true
    ``s*``, and a law that sees only the measurement then settles off the goal (2.5 mm at 1 %,
    7.4 mm at 3 %, beyond the 2 mm tolerance). Success and the reward use the true ``s*``.

    Sensors: ``"points"`` (fast) gives the true points scaled by ``1 + eps``,
    ``eps ~ U(-depth_noise, depth_noise)`` per point and step (docs/paper002.md §3.4); with
    ``check_visibility`` a point is seen only if it projects into the image in front of the
    camera (off: the purely kinematic Figs. 8-9 campaign, where points may pass behind the
    camera). ``"rgbd"`` renders RGB and metric depth; each point is a coloured sphere found by
    its hue, its depth read at the centroid and back-projected by Eq. (2), matched by colour.
    Limits on the iiwa (docs/paper002.md §3.5): ``"nominal"`` keeps the ratio ``(v0, w0)`` scaled by
    the triangle bound on ``J^+``; ``"joint"`` keeps it scaled by the exact per-joint bound (every
    twist of the box maps to ``|q_dot_j| <= q_dot_M``, the largest such limits); ``"svd"`` is the
    corrected Eqs. (78)-(79). These three guarantee the joint-speed limit. ``"paper"`` is the
    printed Eqs. (78)-(79), which do not (a warning at construction; the servo then slows the
    joints, ``info["joint_speed_scale"] < 1``). All are capped at ``(v0, w0)``, the
    ``action_scale``.

    ``info``: ``is_success``, ``error_true`` and ``error_measured`` (3n,) ``s - s*`` (m),
    ``e_M_true``, ``e_M``, ``visible`` (n,), ``target_visible`` (all seen), ``twist`` (the
    executed physical twist), ``velocity_limits`` (those the twist was judged against),
    ``saturated`` (the twist exceeded them), and on the iiwa ``servo_tracking_error`` (m, rad),
    ``joint_speed`` (rad/s, the servo's constant joint rates over the period),
    ``joint_speed_scale`` (< 1: the servo had to slow the joints), ``at_joint_limit``.

    ## Version History

    * v1: each reset's seed spawns one random stream per consumer (start, context, noise,
      dropout, disturbance: docs/architecture.md), so seeded episodes differ from v0's;
      dynamics, rewards and spaces are unchanged; new kwargs ``context``,
      ``context_visible`` and ``goal`` (a taught goal, equal to v0's with the default
      calibrated camera).
    * v0: initial version.
    """

    KWARG_BOUNDS = KWARG_BOUNDS

    plant: IdealCameraDevice | ArmCameraDevice  # the template's plant, as this task builds it

    def __init__(
        self,
        robot: str = "iiwa7",
        sensor: str = "points",
        target_features: str | np.ndarray = "box",
        initial_rotation_deg: float | None = None,
        initial_axis: str | np.ndarray = "random",
        initial_translation: ArrayLike | None = None,
        check_visibility: bool = True,
        control_period: float = 0.05,
        depth_noise: float = 0.01,
        max_linear_speed: float = 0.1,
        max_angular_speed: float = 0.75,
        joint_speed_limit: float = 1.0,
        velocity_limit_rule: str = "nominal",
        min_visible_points: int | None = None,
        success_tolerance: float = 0.002,
        terminate_on_success: bool = True,
        max_lost_frames: int = 0,
        intrinsics_error: float = 0.0,
        goal: str = "taught",
        **kwargs: Any,
    ) -> None:
        self.goal = validate.choice("goal", goal, GOALS)
        bounds = KWARG_BOUNDS
        nominal = (
            bounds["max_linear_speed"].real("max_linear_speed", max_linear_speed),
            bounds["max_angular_speed"].real("max_angular_speed", max_angular_speed),
        )
        self.robot = validate.choice("robot", robot, ("iiwa7", "ideal"))
        self.rule = validate.choice(
            "velocity_limit_rule", velocity_limit_rule, tuple(VELOCITY_LIMIT_RULES)
        )
        self.target_features = _target(target_features)
        self.n_points = n = len(self.target_features)
        if initial_rotation_deg is not None:
            initial_rotation_deg = bounds["initial_rotation_deg"].real(
                "initial_rotation_deg", initial_rotation_deg
            )
        self.initial_rotation_deg = initial_rotation_deg
        self.initial_axis = _axis(initial_axis)
        axes = principal_axes(self.target_features)  # the undesired equilibria's, Eq. (27c)
        self._named_axes = {"ra": axes[0], "rb": axes[1], "rab": axes[0] + axes[1]}
        if initial_translation is not None:
            initial_translation = bounds["initial_translation"].vector(
                "initial_translation", initial_translation, (3,)
            )
        self.initial_translation = initial_translation
        self.min_visible_points = (
            n
            if min_visible_points is None
            else validate.integer("min_visible_points", min_visible_points, 3, n)
        )
        qdot_max = bounds["joint_speed_limit"].real("joint_speed_limit", joint_speed_limit)
        self.success_tolerance = SUCCESS_TOLERANCE.real("success_tolerance", success_tolerance)
        self.terminate_on_success = validate.boolean("terminate_on_success", terminate_on_success)
        self.colors = marker_colors(n)
        sim = Simulation(_scene(self.robot, self.target_features, self.colors))
        self.camera = CameraModel.from_fovy(640, 480, D435_FOVY_DEG)
        self.plant = camera_device(self.robot, sim, qdot_max, self.rule, nominal)
        self.T_goal = self.plant.T_home
        self.point_camera = PointCamera(
            sim,
            CAMERA,
            self.camera,
            sensor,
            intrinsics_error,
            colors=self.colors,
            radius=MARKER_RADIUS,
            depth_noise=depth_noise,
            check_visibility=check_visibility,
            true_points=self._frame_features,
        )
        self.sensor, self.depth_noise = sensor, self.point_camera.depth_noise
        self.check_visibility = self.point_camera.check_visibility
        scale = np.repeat(nominal, 3)
        super().__init__(
            sim,
            self.plant,
            self.point_camera,
            scale,
            control_period,
            self.enough_points,
            max_lost_frames=max_lost_frames,
            **kwargs,
        )
        shape = (3 * n,)
        self.observation_space = gym.spaces.Dict(
            {
                "features": gym.spaces.Box(-FEATURE_BOUND, FEATURE_BOUND, shape, np.float32),
                "target": gym.spaces.Box(-FEATURE_BOUND, FEATURE_BOUND, shape, np.float32),
                "velocity_limits": gym.spaces.Box(0.0, max(nominal), (2,), np.float32),
            }
        )
        self._object_pose = self.T_goal.copy()
        #: The object's points in the world frame (n, 3), m.
        self.world_points = transform_points(self._object_pose, self.target_features)
        self._teach()

    def _teach(self) -> None:
        """The goal the observation's ``target`` and the measured error use (``goal``): what
        the sensor reports of the true ``s*`` without noise, or ``s*`` itself (``"metric"``).
        Taught again whenever a context changes the camera model."""
        s_star = self.target_features
        self.goal_features = self.point_camera.taught(s_star) if self.goal == "taught" else s_star
        #: The observation's ``target`` entry: the goal points, flattened, float32.
        self.target_observed = self.goal_features.ravel().astype(np.float32)

    @property
    def camera_sensor(self) -> PointCamera:
        return self.point_camera

    # -- named quantities (docs/paper002.md §3.1) ----------------------------------------------
    def true_features(self) -> np.ndarray:
        """``s`` (n, 3): the true points in the current camera frame (m)."""
        return transform_points(inverse(self.plant.T_world_camera), self.world_points)

    def _frame_features(self) -> np.ndarray:
        """:meth:`true_features` once per frame, shared by the sensor and the observation
        (:meth:`~vsenvs.envs.base.ServoEnv._per_frame`)."""
        return self._per_frame("s", self.true_features)

    def place_object(self, offset: np.ndarray) -> None:
        """Put the object at ``offset`` (4x4) in the goal camera frame (the identity: where
        its points are ``s*`` from the goal pose)."""
        self._object_pose = self.T_goal @ offset
        self.world_points = transform_points(self._object_pose, self.target_features)
        self.sim.set_mocap_pose(OBJECT, self._object_pose)
        self.sim.kinematics()

    # -- the context (docs/contexts.md) ----------------------------------------------------------
    def _context_space(self) -> ContextSpace:
        """The sensor's ``depth_noise`` and ``intrinsics_error``, defaults the kwargs'."""
        error = float(np.mean(self.point_camera.intrinsics_error))
        return ContextSpace(
            (
                Feature.around(
                    "depth_noise",
                    "relative",
                    self.depth_noise,
                    *DEPTH_NOISE_RANGE,
                    "docs/paper002.md §3.4",
                ),
                Feature.around(
                    "intrinsics_error",
                    "relative",
                    error,
                    *INTRINSICS_RANGE,
                    "docs/architecture.md (intrinsics error), docs/contexts.md",
                ),
            )
        )

    def _apply_context(self, context: dict[str, float]) -> None:
        self.point_camera.depth_noise = self.depth_noise = context["depth_noise"]
        self.point_camera.set_intrinsics_error(context["intrinsics_error"])
        self._teach()

    def _context_in_use(self) -> dict[str, float]:
        """The sensor's features (a (4,) ``intrinsics_error`` kwarg reads back as its mean)."""
        return {
            "depth_noise": self.point_camera.depth_noise,
            "intrinsics_error": float(np.mean(self.point_camera.intrinsics_error)),
        }

    # -- the task ------------------------------------------------------------------------------
    def _start_episode(self, options: dict[str, Any] | None) -> dict[str, Any]:
        del options
        self.place_object(np.eye(4))
        fixed = self._start_is_fixed()
        for _ in range(100):
            R0, p0 = self._draw_start()
            T_start = self.T_goal @ pose(R0.T, -R0.T @ p0)
            if self.plant.place(T_start) and (fixed or self._all_in_view()):
                break
            if fixed:
                raise ValueError("the requested start pose is out of the iiwa's reach")
        else:
            raise ValueError(
                "no reachable start with every point in view in 100 draws: initial_rotation_deg, "
                "initial_axis, initial_translation and target_features allow none"
            )
        self.sim.kinematics()
        return {"initial_rotation": R0, "initial_translation": p0, **self.plant.at_rest()}

    def _initial_measurement(self) -> np.ndarray:
        return self.true_features()  # a point never seen keeps its true position

    def _observe(self, reading: Reading) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        e_true, e_meas, e_M_true, e_M = point_errors(
            self._frame_features(), reading.value, self.target_features, self.goal_features
        )
        limits = self.plant.velocity_limits()
        observation = {  # projected onto the Box by the template (and the goal variant)
            "features": reading.value.ravel(),
            "target": self.target_observed,
            "velocity_limits": np.array(limits, dtype=np.float32),
        }
        info = {
            "is_success": bool(e_M_true < self.success_tolerance),
            "error_true": e_true,
            "error_measured": e_meas,
            "e_M_true": float(e_M_true),
            "e_M": float(e_M),
            "visible": reading.seen.copy(),
        }
        return observation, info

    def _reward_and_termination(self, info: dict[str, Any]) -> tuple[float, bool]:
        done = self.terminate_on_success and info["is_success"]
        return -info["e_M_true"], bool(done or info.get("at_joint_limit", False))

    # -- helpers -------------------------------------------------------------------------------
    def _start_is_fixed(self) -> bool:
        """The start has no random part (its visibility is then not enforced)."""
        random_axis = isinstance(self.initial_axis, str) and self.initial_axis == "random"
        return (
            self.initial_rotation_deg is not None
            and not random_axis
            and self.initial_translation is not None
        )

    def _draw_start(self) -> tuple[np.ndarray, np.ndarray]:
        rng = self.spawned.start
        theta = self.initial_rotation_deg
        theta = rng.uniform(5.0, 30.0) if theta is None else theta
        axis = self.initial_axis
        if isinstance(axis, str):
            axis = rng.normal(size=3) if axis == "random" else self._named_axes[axis]
        axis = axis / np.linalg.norm(axis)
        p0 = self.initial_translation
        if p0 is None:
            direction = rng.normal(size=3)
            p0 = direction / np.linalg.norm(direction) * rng.uniform(0.02, 0.08)
        return exp_so3(np.deg2rad(theta) * axis), np.array(p0, dtype=float)

    def enough_points(self, seen: np.ndarray) -> Any:
        """Whether a frame's mask ``(n,)`` (or ``(N, n)``: one per copy) counts as a detection."""
        return np.sum(seen, axis=-1) >= self.min_visible_points

    def _all_in_view(self) -> bool:
        return bool(np.all(self.point_camera.in_view(self.true_features())))


def point_errors(
    s: np.ndarray, measured: np.ndarray, s_star: np.ndarray, goal: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(s - s*, s_measured - s*_goal, e_M_true, e_M)``: the errors ``(..., 3n)`` and their RMS
    over the n points ``|e| / sqrt(n)`` (002 §V); any leading batch axes."""
    n = s.shape[-2]
    e_true = (s - s_star).reshape(*s.shape[:-2], 3 * n)
    e_meas = (measured - goal).reshape(*measured.shape[:-2], 3 * n)
    root_n = math.sqrt(n)
    rms = [np.sqrt(np.einsum("...i,...i->...", e, e)) / root_n for e in (e_true, e_meas)]
    return e_true, e_meas, rms[0], rms[1]


def _scene(robot: str, s_star: np.ndarray, colors: np.ndarray) -> Any:
    """The iiwa (or a mocap camera), a table, the marker object and the scene camera."""
    spec = device_spec(robot, D435_FOVY_DEG)
    add_light(spec, [0.5, 0.0, 2.0], [0.0, 0.0, -1.0])
    add_table(spec, "table", np.array([0.5, 0.0, -0.05]), (0.6, 0.6, 0.02), (0.8, 0.8, 0.8, 1))
    add_point_markers(spec, OBJECT, s_star, colors, MARKER_RADIUS)
    add_scene_camera(spec, SCENE_CAMERA, np.array([1.6, -1.2, 1.2]), np.array([0.4, 0.0, 0.3]))
    return spec


def _target(value: str | np.ndarray) -> np.ndarray:
    if isinstance(value, str):
        return FEATURE_PRESETS[
            validate.choice("target_features", value, list(FEATURE_PRESETS))
        ].copy()
    points = validate.vector("target_features", value, (None, 3), -FEATURE_BOUND, FEATURE_BOUND)
    if len(points) < 3:
        raise ValueError(f"target_features must have shape (n >= 3, 3), got {points.shape}")
    if np.any(points[:, 2] <= 0):
        raise ValueError("target_features must be finite points in front of the goal camera")
    if len(points) > MAX_FEATURES:
        raise ValueError(
            f"target_features must hold at most {MAX_FEATURES} points, got {len(points)}"
        )
    gaps = np.linalg.norm(points[:, None] - points[None], axis=-1)[np.triu_indices(len(points), 1)]
    if gaps.min() < MIN_FEATURE_DISTANCE:
        raise ValueError(
            f"target_features must be points at least {MIN_FEATURE_DISTANCE} m apart (one "
            f"marker each), closest pair {gaps.min():.3g} m"
        )
    if np.linalg.matrix_rank(points[1:] - points[0], tol=1e-6) < 2:
        raise ValueError("target_features must hold 3 non-collinear points (rank L(s*) = 6)")
    return points


def _axis(value: str | np.ndarray) -> str | np.ndarray:
    if isinstance(value, str):
        return validate.choice("initial_axis", value, ("ra", "rb", "rab", "random"))
    axis = validate.vector("initial_axis", value, (3,))
    if np.linalg.norm(axis) == 0:
        raise ValueError("initial_axis must be non-zero")
    return axis
