"""A serial arm built from DH parameters, driven by a Cartesian servo (000 §2.2, 002 Eq. (76)).

The arm is kinematic: its joints move between the configurations the servo solves for, with
joint position and speed limits enforced; it is never teleported during an episode. A commanded
body twist ``nu = (v, w)`` of a site, held for ``duration``, defines the target displacement of
the site in its initial frame (docs/paper000.md §1.4)

    D(s) = [exp(s * duration * [w]x), s * duration * v],   s in [0, 1].

Each call solves the inverse kinematics of the end point ``T_0 D(1)`` by Newton's method on the
site Jacobian from the current joints, ``dq = J^+ e`` (002 Eq. (76), with ``e`` the remaining
body motion), to 1e-11 m / rad, and moves the joints along the straight
line to it at constant rate: the joint speed and position limits then hold exactly over the
whole period, and the site lands on the commanded pose (the sampled loops of the papers only see
the poses at the samples). If the line would exceed a joint's speed limit, the site is sent
instead to the farthest point ``T_0 D(s)`` of the commanded path the limits allow (the Cartesian
direction is kept); a joint that would cross its position limit stops the whole arm, on the
line, at that limit. What the servo achieved against what was commanded is returned as a
:class:`ServoReport`.

:func:`servo_batch` is the same servo for N arms at once (the batched environments,
docs/vector.md), on the kinematics of :class:`~vsenvs.robots.chain.KinematicChain`: each copy on
its own course (its Newton steps end at its own tolerance; only the copies beyond their speed
limits search the path). Both call the same functions on arrays with or without a leading batch
axis: :func:`displacement`, :func:`body_error`, :func:`pseudo_inverse_rates`,
:func:`limited_step` and :func:`tracking_error`.

The MJCF assets (``assets/ur10e.xml``, ``assets/iiwa7.xml``) chain one body per DH row,
``T^base_flange = prod_i Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` (standard DH), with the joint
ranges in the MJCF and the joint speed limits in the custom numeric ``joint_speed_limits``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from controllers.geometry import exp_so3, inverse, log_so3, norm, pose
from vsenvs.profiling import part
from vsenvs.robots.chain import KinematicChain
from vsenvs.sim import Simulation

__all__ = [
    "ARM_DH",
    "ArmBatch",
    "IIWA7_DH",
    "UR10E_DH",
    "DHParameters",
    "SerialArm",
    "ServoReport",
    "Kinematics",
    "SiteServo",
    "body_error",
    "displacement",
    "limited_step",
    "pseudo_inverse_rates",
    "servo_batch",
    "servo_info",
    "tracking_error",
]

_NEWTON_STEPS = 8  # Newton steps of one inverse-kinematics solve (2-3 for a control period)
_NEWTON_TOLERANCE = 1e-11  # m / rad: the solve stops below this remaining body motion
_PATH_SEARCHES = 8  # solves along the path when its end is beyond the speed limits (2-5 used)
Kinematics = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""``kinematics(q (M, n), rows (M,)) -> (T^world_site (M, 4, 4), body Jacobian (M, 6, n))``:
the servoed sites of the copies ``rows`` (indices into the batch) at the joints ``q``."""


@dataclass(frozen=True)
class DHParameters:
    """Standard Denavit-Hartenberg table: ``d``, ``a`` (m) and ``alpha`` (rad), one per joint."""

    d: tuple[float, ...]
    a: tuple[float, ...]
    alpha: tuple[float, ...]

    def forward(self, q: np.ndarray) -> np.ndarray:
        """``T^base_flange(q) = prod_i Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, ``q`` in rad."""
        q = np.asarray(q, dtype=float)
        if q.shape != (len(self.d),):
            raise ValueError(f"q must have shape ({len(self.d)},), got {q.shape}")
        T = np.eye(4)
        for qi, d, a, alpha in zip(q, self.d, self.a, self.alpha, strict=True):
            cq, sq, ca, sa = np.cos(qi), np.sin(qi), np.cos(alpha), np.sin(alpha)
            T = T @ np.array(
                [
                    [cq, -sq * ca, sq * sa, a * cq],
                    [sq, cq * ca, -cq * sa, a * sq],
                    [0.0, sa, ca, d],
                    [0.0, 0.0, 0.0, 1.0],
                ]
            )
        return T


_HALF_PI = np.pi / 2
#: Universal Robots UR10e, published DH parameters.
UR10E_DH = DHParameters(
    d=(0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655),
    a=(0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0),
    alpha=(_HALF_PI, 0.0, 0.0, _HALF_PI, -_HALF_PI, 0.0),
)
#: KUKA LBR iiwa 7 R800 (docs/paper002.md §3.5), standard KUKA convention.
IIWA7_DH = DHParameters(
    d=(0.34, 0.0, 0.4, 0.0, 0.4, 0.0, 0.126),
    a=(0.0,) * 7,
    alpha=(-_HALF_PI, _HALF_PI, _HALF_PI, -_HALF_PI, -_HALF_PI, _HALF_PI, 0.0),
)
#: DH table of each arm asset ``assets/<name>.xml``.
ARM_DH = {"ur10e": UR10E_DH, "iiwa7": IIWA7_DH}


def pseudo_inverse_rates(J: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """Joint rates ``q_dot = J^+ nu`` (rad/s) for the body twist ``nu`` (m/s, rad/s), 002 Eq. (76);
    ``J (6, n)`` and ``nu (6,)``, or a batch of them (``(N, 6, n)``, ``(N, 6)``).

    ``J`` has n >= 6 columns; for full row rank ``J^+ nu = J^T (J J^T)^{-1} nu`` (a 6x6
    solve, several times faster than an SVD; ``J^{-1} nu`` when ``n = 6``); a singular ``J``
    falls back to the SVD (in a batch: that copy's).
    """
    if J.ndim == 3:
        try:
            if J.shape[2] == 6:
                return np.linalg.solve(J, nu[..., None])[..., 0]
            J_T = np.swapaxes(J, 1, 2)
            return (J_T @ np.linalg.solve(J @ J_T, nu[..., None]))[..., 0]
        except np.linalg.LinAlgError:
            return np.stack([pseudo_inverse_rates(Ji, ni) for Ji, ni in zip(J, nu, strict=True)])
    try:
        if J.shape[1] == 6:
            return np.linalg.solve(J, nu)
        return J.T @ np.linalg.solve(J @ J.T, nu)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(J) @ nu


@dataclass(frozen=True)
class ServoReport:
    """What one :meth:`SerialArm.servo` call did (a :func:`servo_batch` call: each attribute
    with a leading batch axis).

    Attributes:
        commanded: ``T^{s0}_{s*}``, the commanded displacement ``D(1)`` of the site.
        achieved: ``T^{s0}_{s1}``, the displacement the site actually made.
        tracking_error: ``(||t||, ||log R||)`` of ``commanded^{-1} achieved`` (m, rad).
        speed_scale: the smallest uniform factor applied to ``q_dot`` by the speed and
            position limits (1: never limited).
        at_joint_limit: a joint reached its position limit during the period.
    """

    commanded: np.ndarray
    achieved: np.ndarray
    tracking_error: np.ndarray
    speed_scale: Any
    at_joint_limit: Any


class SerialArm:
    """The joints of a serial arm in a :class:`Simulation`, and its Cartesian servo.

    Args:
        sim: the simulation holding the arm (built from an arm asset plus scene).
        joints: the arm's hinge joint names, base to tip.
        speed_limits: joint speed limits (rad/s); default: the model's custom numeric
            ``joint_speed_limits``.
    """

    def __init__(
        self,
        sim: Simulation,
        joints: Sequence[str],
        speed_limits: np.ndarray | None = None,
    ) -> None:
        self.sim = sim
        model = sim.model
        ids = [sim.name_id(mujoco.mjtObj.mjOBJ_JOINT, name) for name in joints]
        if any(model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE for j in ids):
            raise ValueError(f"every arm joint must be a hinge: {list(joints)}")
        self.joint_names = tuple(joints)
        self._qpos = _index(model.jnt_qposadr[ids])
        self._dof = _index(model.jnt_dofadr[ids])
        self.joint_limits = model.jnt_range[ids].copy()
        if speed_limits is None:
            speed_limits = model.numeric("joint_speed_limits").data
        self.speed_limits = np.asarray(speed_limits, dtype=float).copy()
        if self.speed_limits.shape != (len(ids),) or not np.all(self.speed_limits > 0):
            raise ValueError(f"need {len(ids)} positive speed limits, got {speed_limits}")
        self._lower, self._upper = self.joint_limits[:, 0].copy(), self.joint_limits[:, 1].copy()
        # Buffers of the Newton steps (no views kept: a pickled copy would not share them).
        self._jac = np.zeros((6, model.nv))
        self._site_ids: dict[str, int] = {}

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    @property
    def q(self) -> np.ndarray:
        """Joint positions (rad)."""
        return self.sim.data.qpos[self._qpos].copy()

    @property
    def qdot(self) -> np.ndarray:
        """Joint rates of the last servo call (rad/s), constant over its period."""
        return self.sim.data.qvel[self._dof].copy()

    def set_configuration(self, q: np.ndarray) -> None:
        """Place the arm at ``q`` (rad), at rest: for resets only, never during an episode."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n_joints,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be finite with shape ({self.n_joints},), got {q.shape}")
        if not self.within_limits(q):
            raise ValueError(f"q = {q} violates the joint limits {self.joint_limits.tolist()}")
        self.sim.data.qpos[self._qpos] = q
        self.sim.data.qvel[self._dof] = 0.0
        self.sim.kinematics()

    def within_limits(self, q: np.ndarray) -> bool:
        """``q`` lies inside the joint position limits."""
        return bool(np.all(q >= self.joint_limits[:, 0]) and np.all(q <= self.joint_limits[:, 1]))

    def site_pose(self, site: str) -> np.ndarray:
        """``T^world_site`` at the current configuration."""
        return self.sim.site_pose(site)

    def site_jacobian(self, site: str) -> np.ndarray:
        """Body Jacobian ``(6, n)`` of ``site``: ``nu = J q_dot``, ``nu = (v, w)`` in its frame."""
        i = self._site_id(site)
        return self._body_jacobian(i, self.sim.data.site_xmat[i].reshape(3, 3))

    @part("servo")
    def servo(self, twist: np.ndarray, duration: float, site: str) -> ServoReport:
        """Execute the body twist ``twist = (v, w)`` (m/s, rad/s) of ``site`` for ``duration`` s."""
        twist = np.asarray(twist, dtype=float)
        if twist.shape != (6,) or not np.isfinite(twist).all():
            raise ValueError(f"twist must be a finite (6,) vector, got {twist!r}")
        if not duration > 0:
            raise ValueError(f"duration must be positive, got {duration}")
        i = self._site_id(site)
        T0, J0 = self.sim.site_pose_at(i), self.site_jacobian(site)
        q0 = self.sim.data.qpos[self._qpos].copy()
        commanded = displacement(twist, duration)
        budget = self.speed_limits * duration
        fraction = 1.0
        step = self._newton(i, T0 @ commanded, q0, duration, J0, duration * twist)
        peak = float((np.abs(step) / budget).max())
        if peak > 1.0:  # the farthest point D(s) of the path at the speed limits: peak(s) = 1
            for _ in range(_PATH_SEARCHES):
                fraction /= peak
                goal = T0 @ displacement(twist, fraction * duration)
                step = self._newton(i, goal, q0, duration, J0, body_error(T0, goal))
                peak = float((np.abs(step) / budget).max())
                if abs(peak - 1.0) < _NEWTON_TOLERANCE:
                    break
        step, scale, hit = limited_step(step, q0, peak, self.joint_limits)
        self.sim.data.qpos[self._qpos] = q0 + step
        self.sim.data.qvel[self._dof] = step / duration
        self.sim.kinematics(duration)
        achieved = inverse(T0) @ self.sim.site_pose_at(i)
        error = tracking_error(commanded, achieved)
        return ServoReport(commanded, achieved, error, fraction * float(scale), bool(hit))

    def solve_ik(
        self, site: str, T_world_site: np.ndarray, q0: np.ndarray, iterations: int = 200
    ) -> np.ndarray | None:
        """Joint positions placing ``site`` at ``T_world_site`` (Newton on the site Jacobian from
        ``q0``), or None if none within the limits was found to 1e-9 m / rad. The arm is left
        at the solution (or where the search stopped): call it during resets only."""
        self.set_configuration(q0)  # validates q0; every later q is clipped into the limits
        q, i = self.q, self._site_id(site)
        for _ in range(iterations):
            error = body_error(self.sim.site_pose_at(i), T_world_site)
            if np.abs(error).max() < 1e-9:
                return q
            R = self.sim.data.site_xmat[i].reshape(3, 3)
            step = np.linalg.lstsq(self._body_jacobian(i, R), error, rcond=None)[0]
            peak = np.max(np.abs(step))
            q = np.clip(q + step * min(1.0, 0.5 / peak), self._lower, self._upper)
            self.sim.data.qpos[self._qpos] = q
            self.sim.kinematics()
        return None

    def _newton(
        self,
        site: int,
        goal: np.ndarray,
        q0: np.ndarray,
        duration: float,
        J0: np.ndarray,
        first: np.ndarray,
    ) -> np.ndarray:
        """Joint step ``q - q0`` placing ``site`` at ``goal`` (world pose): Newton's method on
        the site Jacobian from ``q0``, at most :data:`_NEWTON_STEPS` steps, to 1e-11 m / rad.

        ``J0`` is the site Jacobian at ``q0`` and ``first`` the body motion from the pose there
        to ``goal`` (``duration * twist`` for the commanded end point). The arm is left at the
        solution; the caller moves it to its final joints.
        """
        data, target = self.sim.data, (goal[:3, 3], _quat(goal[:3, :3]))
        J, error, step = J0, first, np.zeros(q0.shape)
        for k in range(_NEWTON_STEPS):
            if np.abs(error).max() < _NEWTON_TOLERANCE:
                break
            if k:
                J = self._body_jacobian(site, data.site_xmat[site].reshape(3, 3))
            step += pseudo_inverse_rates(J, error / duration) * duration
            data.qpos[self._qpos] = q0 + step
            self.sim.kinematics()
            error = _error_to(data.site_xmat[site].reshape(3, 3), data.site_xpos[site], *target)
        return step

    def _body_jacobian(self, site: int, R: np.ndarray) -> np.ndarray:
        """(6, n) body Jacobian of site index ``site`` whose world orientation is ``R``."""
        mujoco.mj_jacSite(self.sim.model, self.sim.data, self._jac[:3], self._jac[3:], site)
        return np.matmul(R.T, self._jac[:, self._dof].reshape(2, 3, -1)).reshape(6, -1)

    def _site_id(self, site: str) -> int:
        """Index of ``site``, looked up once."""
        i = self._site_ids.get(site)
        if i is None:
            i = self._site_ids[site] = self.sim.name_id(mujoco.mjtObj.mjOBJ_SITE, site)
        return i


class ArmBatch:
    """The joints of N copies of one :class:`SerialArm`, servoed together at ``site`` by
    :func:`servo_batch` on the arm's :class:`~vsenvs.robots.chain.KinematicChain` (the
    batched environments, docs/vector.md).

    Args:
        arm: one copy's arm (its model, joints and limits are every copy's).
        num: N.
        site: the servoed site, fixed in the last link.
    """

    def __init__(self, arm: SerialArm, num: int, site: str) -> None:
        self.chain = KinematicChain.of(arm.sim, arm.joint_names)
        self.site_name = site
        #: Each copy's servoed site in the last link (a camera's mounting changes at resets).
        self.tips = np.tile(self.chain.tip(arm.sim, site), (num, 1, 1))
        self.speed_limits, self.joint_limits = arm.speed_limits, arm.joint_limits
        self.q = np.zeros((num, arm.n_joints))
        self.qdot = np.zeros((num, arm.n_joints))
        #: ``T^world_site (N, 4, 4)`` and the body Jacobians ``(N, 6, n)`` of the servoed sites
        #: at the joints the last :meth:`servo` reached.
        self.site_pose = np.tile(np.eye(4), (num, 1, 1))
        self.site_jacobian = np.zeros((num, 6, arm.n_joints))

    def load(self, i: int, arm: SerialArm) -> None:
        """Continue copy ``i`` from ``arm`` (just reset, at rest, its mounting in its model)."""
        self.q[i], self.qdot[i] = arm.q, 0.0
        self.tips[i] = self.chain.tip(arm.sim, self.site_name)

    def servo(self, twist: np.ndarray, duration: float) -> ServoReport:
        """:meth:`SerialArm.servo` of every copy: the site twists ``twist (N, 6)``."""
        q0 = self.q
        self.q, report, (self.site_pose, self.site_jacobian) = servo_batch(
            lambda q, rows: self.chain.site(q, self.tips[rows]),
            q0,
            twist,
            duration,
            self.speed_limits,
            self.joint_limits,
        )
        self.qdot = (self.q - q0) / duration
        return report


class SiteServo:
    """A plant: the arm holding a body twist of one of its sites for a control period.

    ``act(twist, duration)`` runs :meth:`SerialArm.servo` and reports, in the vocabulary every
    arm-borne environment shares: ``saturated`` (the servo slowed the joints),
    ``joint_speed_scale``, ``servo_tracking_error`` ((2,): m, rad) and ``at_joint_limit``.

    Args:
        arm: the servoed arm.
        site: the site whose body twist the action is (the flange, or a camera).
    """

    def __init__(self, arm: SerialArm, site: str) -> None:
        arm.sim.name_id(mujoco.mjtObj.mjOBJ_SITE, site)
        self.arm, self.site = arm, site

    def act(self, twist: np.ndarray, duration: float) -> dict:
        return servo_info(self.arm.servo(twist, duration, self.site))

    @staticmethod
    def at_rest() -> dict:
        """The diagnostics of a reset, before any motion."""
        return {
            "saturated": False,
            "joint_speed_scale": 1.0,
            "servo_tracking_error": np.zeros(2),
            "at_joint_limit": False,
        }


def servo_info(report: ServoReport) -> dict:
    """The ``info`` entries of one servo call (see :class:`SiteServo`), or of a batch's
    (arrays over the batch)."""
    return {
        "saturated": report.speed_scale < 1.0,
        "joint_speed_scale": report.speed_scale,
        "servo_tracking_error": report.tracking_error,
        "at_joint_limit": report.at_joint_limit,
    }


def _index(addresses: np.ndarray) -> slice | np.ndarray:
    """A slice when the addresses are consecutive (faster numpy indexing), else the array."""
    first = int(addresses[0])
    if np.array_equal(addresses, np.arange(first, first + len(addresses))):
        return slice(first, first + len(addresses))
    return addresses.copy()


def servo_batch(
    kinematics: Kinematics,
    q0: np.ndarray,
    twist: np.ndarray,
    duration: float,
    speed_limits: np.ndarray,
    joint_limits: np.ndarray,
) -> tuple[np.ndarray, ServoReport, tuple[np.ndarray, np.ndarray]]:
    """:meth:`SerialArm.servo` of N arms: the body twists ``twist (N, 6)`` (m/s, rad/s) of their
    sites held for ``duration`` s from the joints ``q0 (N, n)`` (rad), under the joint
    ``speed_limits (n,)`` (rad/s) and ``joint_limits (n, 2)`` (rad), the sites evaluated by
    ``kinematics`` (:data:`Kinematics`); returns the joints at the end of the period, the
    batch's :class:`ServoReport` and ``kinematics`` there (the sites' poses and Jacobians).
    The caller checks the twists (finite) and ``duration > 0``."""
    N = len(q0)
    rows = np.arange(N)
    T0, J0 = kinematics(q0, rows)
    commanded = displacement(twist, np.full(N, duration))
    budget = speed_limits * duration
    fraction = np.ones(N)
    step = _newton_batch(kinematics, rows, T0 @ commanded, q0, duration, J0, duration * twist)
    peak = (np.abs(step) / budget).max(axis=1)
    searching = peak > 1.0  # the farthest point D(s) of the path at the speed limits: peak(s) = 1
    for _ in range(_PATH_SEARCHES):
        s = np.flatnonzero(searching)
        if not s.size:
            break
        fraction[s] /= peak[s]
        goal = T0[s] @ displacement(twist[s], fraction[s] * duration)
        first = body_error(T0[s], goal)
        step[s] = _newton_batch(kinematics, s, goal, q0[s], duration, J0[s], first)
        peak[s] = (np.abs(step[s]) / budget).max(axis=1)
        searching[s] = np.abs(peak[s] - 1.0) >= _NEWTON_TOLERANCE
    step, scale, hit = limited_step(step, q0, peak, joint_limits)
    q1 = q0 + step
    at_q1 = kinematics(q1, rows)
    achieved = inverse(T0) @ at_q1[0]
    report = ServoReport(
        commanded, achieved, tracking_error(commanded, achieved), fraction * scale, hit
    )
    return q1, report, at_q1


def _newton_batch(
    kinematics: Kinematics,
    rows: np.ndarray,
    goal: np.ndarray,
    q0: np.ndarray,
    duration: float,
    J0: np.ndarray,
    first: np.ndarray,
) -> np.ndarray:
    """:meth:`SerialArm._newton` of the copies ``rows``, goals ``goal (M, 4, 4)``, Jacobians
    ``J0`` at ``q0`` and body motions ``first`` to the goals: each copy's steps end at its own
    tolerance."""
    J, error = J0.copy(), first.copy()  # updated in place, per copy
    step = np.zeros(q0.shape)
    for _ in range(_NEWTON_STEPS):
        m = np.flatnonzero(np.abs(error).max(axis=1) >= _NEWTON_TOLERANCE)  # settled stay so
        if not m.size:
            break
        step[m] += pseudo_inverse_rates(J[m], error[m] / duration) * duration
        T, J[m] = kinematics(q0[m] + step[m], rows[m])
        error[m] = body_error(T, goal[m])
    return step


def displacement(twist: np.ndarray, t: Any) -> np.ndarray:
    """``D = [exp(t [w]x), t v]`` (docs/paper000.md §1.4): the site's target displacement after
    ``t`` s of the twist ``(v, w)``; ``(N, 4, 4)`` of ``twist (N, 6)`` and ``t (N,)``."""
    if twist.ndim == 1:
        return pose(exp_so3(t * twist[3:]), t * twist[:3])
    t = np.asarray(t, dtype=float)
    D = np.zeros((*twist.shape[:-1], 4, 4))
    D[..., 3, 3] = 1.0
    D[..., :3, :3] = exp_so3(t[..., None] * twist[..., 3:])
    D[..., :3, 3] = t[..., None] * twist[..., :3]
    return D


def body_error(T: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Body motion ``(R^T (p* - p), log(R^T R*))`` from the site pose ``T = (R, p)`` to the goal
    ``(R*, p*)``: (6,) of 4x4 poses (the rotation by MuJoCo's quaternion difference), (N, 6)
    of (N, 4, 4) (by :func:`~controllers.geometry.log_so3` of a batch)."""
    if T.ndim == 2:
        return _error_to(T[:3, :3], T[:3, 3], goal[:3, 3], _quat(goal[:3, :3]))
    R_T = np.swapaxes(T[..., :3, :3], -1, -2)
    translation = (R_T @ (goal[..., :3, 3] - T[..., :3, 3])[..., None])[..., 0]
    return np.concatenate([translation, log_so3(R_T @ goal[..., :3, :3])], axis=-1)


def _error_to(R: np.ndarray, p: np.ndarray, position: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """:func:`body_error` of one pose ``(R, p)`` to the goal at ``position`` whose rotation
    has the unit quaternion ``quat`` (:func:`_quat`, once per goal in a solve)."""
    error = np.empty(6)
    mujoco.mju_subQuat(error[3:], quat, _quat(R))
    error[:3] = R.T @ (position - p)
    return error


def limited_step(
    step: np.ndarray, q0: np.ndarray, peak: Any, joint_limits: np.ndarray
) -> tuple[np.ndarray, Any, Any]:
    """``(step, speed scale, at a joint limit)`` of the joint ``step`` from ``q0`` whose largest
    share of the speed budget is ``peak``: slowed uniformly where ``peak > 1`` (the path search
    did not settle), then stopped on the line at the first position limit. ``(n,)`` or a batch
    ``(N, n)`` (then ``peak (N,)``)."""
    lo, hi = joint_limits[:, 0] - q0, joint_limits[:, 1] - q0
    if step.ndim == 1:  # one arm: the same steps on its scalars (the single servo's hot path)
        scale = 1.0
        if peak > 1.0:
            step, scale = step / peak, 1.0 / peak
        hit = bool((step < lo).any() or (step > hi).any())
        if hit:
            cut = max(float(_reach(step, lo, hi)), 0.0)
            step, scale = step * cut, scale * cut
        return step, scale, hit
    slowed = np.maximum(peak, 1.0)
    step, scales = step / slowed[:, None], 1.0 / slowed
    hits = ((step < lo) | (step > hi)).any(axis=-1)
    if hits.any():
        cuts = np.where(hits, np.maximum(_reach(step, lo, hi), 0.0), 1.0)
        step, scales = step * cuts[:, None], scales * cuts
    return step, scales, hits


def _reach(step: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The fraction of ``step`` (last axis: the joints) that reaches the first position limit
    (``lo``, ``hi``: the limits' offsets from the start)."""
    safe = np.where(step == 0.0, 1.0, step)
    bound = np.where(step < 0.0, lo / safe, np.where(step > 0.0, hi / safe, np.inf))
    return bound.min(axis=-1)


def tracking_error(commanded: np.ndarray, achieved: np.ndarray) -> np.ndarray:
    """``(||t||, ||log R||)`` (m, rad) of ``commanded^{-1} achieved``: (2,), or (N, 2)."""
    residual = inverse(commanded) @ achieved
    t = residual[..., :3, 3]
    if residual.ndim == 2:
        rotation = np.zeros(3)
        mujoco.mju_subQuat(rotation, _quat(residual[:3, :3]), _IDENTITY_QUAT)
        return np.array([norm(t), norm(rotation)])
    rotation = log_so3(residual[..., :3, :3])
    return np.sqrt(np.stack([(t * t).sum(-1), (rotation * rotation).sum(-1)], axis=-1))


_IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


def _quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the rotation matrix ``R``."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R).ravel())
    return quat
