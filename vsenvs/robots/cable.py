"""The three-cable robot of paper 001: its kinematics (pure functions) and its MuJoCo plant.

Frame (paper 001 Section 2, docs/paper001.md §2.1): ``z`` up towards the motors, motors ``A, B, C``
at a common height ``z_m``, ``AB`` parallel to ``y`` (``x_A = x_B``), ``y_B < y_C < y_A`` and
``x_C < x_A``. The end effector is the centre ``p = (x, y, z)`` (m) of a ball hanging from the
three cables, of lengths ``l_i = ||p - M_i||`` (m), Eqs. (19)-(21).

Kinematics: :func:`lengths` (inverse), :func:`position` (forward, trilateration),
:func:`jacobian` (``J = dp/dl``, docs/paper001.md §2.2) and its entry-wise
:func:`jacobian_closed_form`, :func:`det_inverse_jacobian`, :func:`tensions` of the static
equilibrium, :func:`rest_position` (where given lengths hold the ball, slack cables included),
and the validity checks :func:`check_motor_frame`, :func:`edge_distances`, :func:`region_exit`,
:func:`region_violation`, :func:`realisable`. The plant: :class:`CableRobot`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np

from vsenvs.sampling import draw_until
from vsenvs.sim import Simulation

__all__ = [
    "CABLES",
    "PAPER_MOTORS",
    "CableRobot",
    "RegionExit",
    "add_cable_robot",
    "check_motor_frame",
    "det_inverse_jacobian",
    "edge_distances",
    "jacobian",
    "jacobian_closed_form",
    "lengths",
    "position",
    "random_motors",
    "random_point",
    "realisable",
    "region_exit",
    "region_violation",
    "rest_position",
    "tensions",
]

#: Motors A, B, C of the paper's rig (paper 001 Section 6), rows, m.
PAPER_MOTORS = np.array([[0.850, 0.610, 0.665], [0.850, 0.000, 0.665], [0.000, 0.240, 0.665]])

#: Tolerance (m) of the equalities ``x_A = x_B`` and ``z_A = z_B = z_C``.
FRAME_TOL = 1e-9
#: Cable names, in motor order.
CABLES = ("A", "B", "C")
#: Edge names, in :func:`edge_distances` order (entry ``i``: the edge opposite motor ``i``).
EDGES = ("BC", "CA", "AB")


def lengths(p: np.ndarray, motors: np.ndarray) -> np.ndarray:
    """Cable lengths ``l_i = ||p - M_i||`` (m), Eqs. (19)-(21), for a point ``p`` (3,) (m)."""
    p, M = _point(p, "p"), _motors(motors)
    return np.linalg.norm(p - M, axis=1)


def position(lengths: np.ndarray, motors: np.ndarray) -> np.ndarray:
    """Forward kinematics ``g``: the point below the motors at the given cable lengths (m).

    Trilateration (docs/paper001.md §2.1): with equal motor heights, ``||p-A||^2 - ||p-B||^2 = l_A^2
    - l_B^2`` and ``||p-A||^2 - ||p-C||^2 = l_A^2 - l_C^2`` are linear in ``(x, y)``; then
    ``z = z_m - sqrt(l_A^2 - (x-x_A)^2 - (y-y_A)^2)``.

    Raises:
        ValueError: unequal motor heights, collinear motors, or lengths not realisable (the
            three spheres do not meet).
    """
    l, M = _point(lengths, "lengths"), _motors(motors)
    _require(M, "equal heights z_A = z_B = z_C")
    frame = _Triangle(M)
    x, y, radicand = frame.trilaterate(l)
    if radicand < 0.0:
        raise ValueError(f"lengths {l} are not realisable: the three spheres do not meet")
    return np.array(frame.below(x, y, radicand))


def realisable(lengths: np.ndarray, motors: np.ndarray) -> bool:
    """Whether the three spheres of radii ``lengths`` (m) about the motors meet (docs/paper001.md
    §2.1)."""
    l, M = _point(lengths, "lengths"), _motors(motors)
    _require(M, "equal heights z_A = z_B = z_C")
    return bool(np.all(l > 0.0) and _Triangle(M).trilaterate(l)[2] >= 0.0)


def jacobian(p: np.ndarray, motors: np.ndarray) -> np.ndarray:
    """``J = dp/dl = N^{-1} diag(l)`` with ``N`` the rows ``(p - M_i)^T`` (docs/paper001.md §2.2).

    Valid for any motor frame (it is the inverse of the Jacobian of Eqs. (19)-(21)), so it also
    shows which entries flip when an assumption of docs/paper001.md §2.3 is broken. Dimensionless.
    """
    p, M = _point(p, "p"), _motors(motors)
    D = p - M
    return np.linalg.solve(D, np.diag(np.linalg.norm(D, axis=1)))


def jacobian_closed_form(p: np.ndarray, motors: np.ndarray) -> np.ndarray:
    """The entry-wise ``J`` of docs/paper001.md §2.2 (paper 001 Section 5), for a frame of
    docs/paper001.md §2.3.

    With ``d_y = y_A - y_B``, ``d_x = x_A - x_C``, ``d_z = z_A - z`` and
    ``u ^ v = u_x v_y - u_y v_x``; row 3 vanishes on the triangle edges. Dimensionless.

    Raises:
        ValueError: the frame breaks ``x_A = x_B`` or equal heights (then ``J_23 != 0``).
    """
    p, M = _point(p, "p"), _motors(motors)
    _require(M, "equal heights z_A = z_B = z_C", "x_A = x_B (AB parallel to y, Remark 1)")
    (A, B, C), (la, lb, lc) = M, lengths(p, M)
    dy, dx, dz = A[1] - B[1], A[0] - C[0], A[2] - p[2]
    return np.array(
        [
            [-(C[1] - B[1]) * la / (dy * dx), -(A[1] - C[1]) * lb / (dy * dx), lc / dx],
            [-la / dy, lb / dy, 0.0],
            [
                _wedge(p - B, p - C) * la / (dy * dx * dz),
                -_wedge(p - A, p - C) * lb / (dy * dx * dz),
                -(A[0] - p[0]) * lc / (dx * dz),
            ],
        ]
    )


def det_inverse_jacobian(p: np.ndarray, motors: np.ndarray) -> float:
    """``det J^{-1} = (l_A l_B l_C)^{-1} (y_A - y_B)(x_A - x_C)(z_A - z)`` (Section 5, 1/m^0).

    Raises:
        ValueError: the frame breaks ``x_A = x_B`` or equal heights.
    """
    p, M = _point(p, "p"), _motors(motors)
    _require(M, "equal heights z_A = z_B = z_C", "x_A = x_B (AB parallel to y, Remark 1)")
    (A, B, C), l = M, lengths(p, M)
    return float((A[1] - B[1]) * (A[0] - C[0]) * (A[2] - p[2]) / np.prod(l))


def tensions(p: np.ndarray, motors: np.ndarray, weight: float = 1.0) -> np.ndarray:
    """Cable tensions ``tau`` (N) holding a point of weight ``weight`` (N) still at ``p``.

    Solves ``sum_i tau_i (M_i - p) / l_i = (0, 0, weight)`` (docs/paper001.md §2.1). All are
    positive iff the projection of ``p`` is strictly inside the triangle and ``p`` is below the
    motors; a negative tension means that cable would go slack.
    """
    p, M = _point(p, "p"), _motors(motors)
    U = (M - p) / lengths(p, M)[:, None]
    return np.linalg.solve(U.T, np.array([0.0, 0.0, float(weight)]))


def edge_distances(p: np.ndarray, motors: np.ndarray) -> np.ndarray:
    """Signed distances (m) of the ground projection of ``p`` from the lines BC, CA, AB.

    Positive inside triangle ABC; entry ``i`` is the distance from the edge opposite motor
    ``i`` (so a negative entry 0 means beyond edge BC, where ``J_31`` flips, docs/paper001.md §2.3).
    """
    p, M = _point(p, "p"), _motors(motors)
    return np.array(_Triangle(M).edge_distances(p[0], p[1]))


class RegionExit(NamedTuple):
    """How a state is outside the valid region (docs/paper001.md §2.1).

    ``reason``: the text; ``edge``: the triangle edge the projection is beyond (``"AB"``,
    ``"BC"``, ``"CA"``), ``"above the motors"``, or ``""``; ``cable``: the cables that are (or at
    rest would be) slack, e.g. ``"A"`` beyond ``BC`` (tension of the cable opposite the edge
    negative), ``""`` if none is named.
    """

    reason: str
    edge: str
    cable: str


def region_exit(p: np.ndarray, motors: np.ndarray, margin: float = 0.0) -> RegionExit | None:
    """How ``p`` (m) is outside the valid region of docs/paper001.md §2.1, or ``None`` if inside.

    The region: below the motors, and the projection strictly inside the triangle, at more than
    ``margin`` (m) from every edge. Inside it all static tensions are positive (all cables taut,
    :func:`tensions`); beyond an edge the cable of the opposite motor would have to push.
    """
    p, M = _point(p, "p"), _motors(motors)
    return _Triangle(M).region_exit(p[0], p[1], p[2], margin)


def region_violation(p: np.ndarray, motors: np.ndarray, margin: float = 0.0) -> str | None:
    """Why ``p`` (m) is outside the valid region (:func:`region_exit`'s text), or ``None``."""
    exit_ = region_exit(p, motors, margin)
    return None if exit_ is None else exit_.reason


def rest_position(
    lengths: np.ndarray, motors: np.ndarray, tol: float = 1e-9
) -> tuple[np.ndarray, np.ndarray] | None:
    """Where cables of the given lengths (m) hold a hanging point at rest, and which are taut.

    The rest point is the lowest point with ``||p - M_i|| <= l_i`` for every cable (a cable
    pulls, never pushes). It is the lowest point of the intersection of the spheres of some
    subset of cables, so the candidates are: the trilateration (all taut), the lowest point of
    each pair's intersection circle, and the point straight below each motor; the lowest that
    satisfies every cable is it. Returns ``p`` (3,) (m) and the taut mask (3,) (``tol`` m), or
    ``None`` if no point is within every cable's length (the cables are too short to meet).

    Raises:
        ValueError: unequal motor heights (the pair and trilateration formulas need them).
    """
    l, M = _point(lengths, "lengths"), _motors(motors)
    _require(M, "equal heights z_A = z_B = z_C")
    down = np.array([0.0, 0.0, 1.0])
    candidates = [M[i] - l[i] * down for i in range(3)]
    for i, j in ((0, 1), (1, 2), (2, 0)):
        axis = M[j] - M[i]
        d = float(np.linalg.norm(axis))
        a = (d * d + l[i] ** 2 - l[j] ** 2) / (2.0 * d)
        if l[i] ** 2 >= a * a:  # the two spheres meet: a circle in a vertical plane
            candidates.append(M[i] + a * axis / d - np.sqrt(l[i] ** 2 - a * a) * down)
    if realisable(l, M):
        candidates.append(position(l, M))
    feasible = [c for c in candidates if np.all(np.linalg.norm(c - M, axis=1) <= l + tol)]
    if not feasible:
        return None
    p = min(feasible, key=lambda c: c[2])
    return p, np.linalg.norm(p - M, axis=1) >= l - tol


def check_motor_frame(motors: np.ndarray) -> np.ndarray:
    """Validate the motor frame assumptions of docs/paper001.md §2.3 and return the motors as an
    array.

    The assumptions: equal heights ``z_A = z_B = z_C``, ``x_A = x_B`` (Remark 1: ``J_23 = 0``),
    ``y_B < y_C < y_A`` (the paper's "acute triangle", signs of ``J_11``, ``J_12``) and
    ``x_C < x_A`` (row 1 of Eq. (12)).

    Raises:
        ValueError: naming the first broken assumption.
    """
    M = _motors(motors)
    _require(M, *_ASSUMPTIONS)
    return M


# -- the plant ---------------------------------------------------------------------------------
_CABLES = ("cable_A", "cable_B", "cable_C")
_MOTOR_SITES = ("motor_A", "motor_B", "motor_C")
_PILLARS = ("pillar_A", "pillar_B", "pillar_C")
_BALL_JOINTS = ("ball_x", "ball_y", "ball_z")


def add_cable_robot(
    spec: mujoco.MjSpec,
    ball_radius: float = 0.025,
    ball_mass: float = 0.05,
    ball_damping: float = 1.0,
    cable_stiffness_time: float = 0.005,
) -> None:
    """Add the three-cable robot to ``spec``: motor sites on pillars, a red ball, three cables.

    The ball (radius m, mass kg) moves on three slide joints along world x, y, z, so its
    ``qpos`` is its centre ``p`` (m); each has viscous damping ``ball_damping`` (N s/m), which
    makes the ball settle between commands (time constant mass / damping). Each cable is a
    spatial tendon from its motor site to the ball centre whose *upper length limit* is the
    unwound length ``l_i``: the limit constraint pulls when the cable is stretched and never
    pushes, so a cable longer than the distance is slack. ``cable_stiffness_time`` (s) is the
    limit's solref time constant (how stiff a taut cable is). Motor places are set later with
    :meth:`CableRobot.set_motors`; no geom collides.
    """
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[1.5, 1.5, 0.01],
        pos=[0.4, 0.3, 0.0],
        rgba=[0.8, 0.8, 0.78, 1.0],
        contype=0,
        conaffinity=0,
    )
    for site, pillar, motor in zip(_MOTOR_SITES, _PILLARS, PAPER_MOTORS, strict=True):
        spec.worldbody.add_site(
            name=site, pos=motor.tolist(), size=[0.015] * 3, rgba=[0.2, 0.2, 0.2, 1.0]
        )
        spec.worldbody.add_geom(
            name=pillar,
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[0.01, motor[2] / 2, 0.0],
            pos=[motor[0], motor[1], motor[2] / 2],
            rgba=[0.5, 0.5, 0.55, 1.0],
            contype=0,
            conaffinity=0,
        )
    ball = spec.worldbody.add_body(name="ball")
    for joint, axis in zip(_BALL_JOINTS, np.eye(3), strict=True):
        ball.add_joint(
            name=joint,
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=axis.tolist(),
            damping=float(ball_damping),
        )
    ball.add_geom(
        name="ball",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[float(ball_radius), 0.0, 0.0],
        mass=float(ball_mass),
        rgba=[0.85, 0.05, 0.05, 1.0],
        contype=0,
        conaffinity=0,
    )
    ball.add_site(name="ball", size=[0.002] * 3)
    for cable, site in zip(_CABLES, _MOTOR_SITES, strict=True):
        tendon = spec.add_tendon(
            name=cable,
            limited=1,
            range=[0.0, 1.0],
            width=0.0015,
            rgba=[0.1, 0.1, 0.1, 1.0],
            solref_limit=[float(cable_stiffness_time), 1.0],
            solimp_limit=[0.95, 0.99, 0.001, 0.5, 2.0],
        )
        tendon.wrap_site(site)
        tendon.wrap_site("ball")


class CableRobot:
    """The simulated plant of paper 001: motors that wind cables on pulleys, a hanging ball.

    Motor ``i`` turns at ``omega_i`` (rad/s) and unwinds its cable at ``r_i omega_i`` (m/s),
    ``r`` the pulley radii (m) (docs/paper001.md §2.1): :meth:`command` ramps the cables' upper
    length limits accordingly while the dynamics runs. Named accessors give the quantities of the
    paper (ball centre ``p``, unwound lengths ``l``, motor angles, slack cables).

    Args:
        sim: a :class:`Simulation` of a scene built with :func:`add_cable_robot`.
        motor_speed_limit: the motors' top speed (rad/s): a command at it is ``saturated``.
        motor_steps_per_rev: ``None``: ideal motors (any angle); an integer: stepper motors
            with that many steps per revolution (200 on the paper's rig, Section 5). Each
            command then moves a motor to the step nearest the *commanded* angle (the sum of all
            commands since the reset), so the angle is a multiple of ``2 pi / steps`` and its
            error is at most half a step and never accumulates; the cable follows the stepped
            angle.
    """

    def __init__(
        self,
        sim: Simulation,
        motor_speed_limit: float = np.inf,
        motor_steps_per_rev: int | None = None,
    ) -> None:
        self.sim, self.motor_speed_limit = sim, float(motor_speed_limit)
        self.motor_steps_per_rev = motor_steps_per_rev
        model, obj = sim.model, mujoco.mjtObj
        self._cables = np.array([sim.name_id(obj.mjOBJ_TENDON, c) for c in _CABLES])
        self._sites = [sim.name_id(obj.mjOBJ_SITE, s) for s in _MOTOR_SITES]
        self._pillars = [sim.name_id(obj.mjOBJ_GEOM, g) for g in _PILLARS]
        self._ball = sim.name_id(obj.mjOBJ_GEOM, "ball")
        joints = [sim.name_id(obj.mjOBJ_JOINT, j) for j in _BALL_JOINTS]
        self._qpos = model.jnt_qposadr[joints]
        self._dofs = model.jnt_dofadr[joints]
        self.radii = np.full(3, 0.01)
        self.motor_angles = np.zeros(3)
        #: Sum of the commanded angle increments since the reset (rad); = ``motor_angles`` for
        #: ideal motors.
        self.commanded_angles = np.zeros(3)
        self._triangle = _Triangle(self.motors)  # the region checks of the current motors

    # -- named accessors -------------------------------------------------------------------
    @property
    def motors(self) -> np.ndarray:
        """Motor places A, B, C (3, 3) (m), rows."""
        return self.sim.model.site_pos[self._sites].copy()

    @property
    def ball_position(self) -> np.ndarray:
        """True ball centre ``p`` (m)."""
        return self.sim.data.qpos[self._qpos].copy()

    @property
    def ball_radius(self) -> float:
        """Ball radius (m)."""
        return float(self.sim.model.geom_size[self._ball, 0])

    @property
    def unwound_lengths(self) -> np.ndarray:
        """Unwound cable lengths ``l`` (m): the commanded lengths, each cable's upper limit."""
        return self.sim.model.tendon_range[self._cables, 1].copy()

    @property
    def cable_distances(self) -> np.ndarray:
        """Motor-to-ball distances ``||p - M_i||`` (m) in the simulation (taut: ~ ``l``)."""
        return self.sim.data.ten_length[self._cables].copy()

    def slack(self, tol: float = 5e-4) -> np.ndarray:
        """Which cables are slack: shorter between motor and ball than unwound by > ``tol`` m."""
        return self.cable_distances < self.unwound_lengths - tol

    def violation(self) -> RegionExit | None:
        """How the robot left the valid region (docs/paper001.md §2.1), or None.

        The ball must be in the region (the edge it crossed and the cable opposite), and so must
        the static equilibrium of the commanded lengths: unrealisable lengths, or lengths whose
        trilateration is outside the region, need a slack cable at rest (named from
        :func:`rest_position`: one slack cable puts the ball on the edge of the other two; two
        name no edge, the ball hangs below the third motor). (A cable slack for a
        moment while the ball catches up with fast unwinding is dynamics, reported in
        ``info["slack"]``, not an exit.)
        """
        triangle, l = self._triangle, self.unwound_lengths
        x, y, z = self.ball_position.tolist()
        exit_ = triangle.region_exit(x, y, z, 0.0)
        if exit_ is not None:
            return exit_._replace(reason=f"ball {exit_.reason}")
        trilateration = None
        x, y, radicand = triangle.trilaterate(l)
        if (l > 0.0).all() and radicand >= 0.0:  # realisable
            trilateration = triangle.region_exit(*triangle.below(x, y, radicand), 0.0)
            if trilateration is None:
                return None
            reason = "commanded lengths need a slack cable: their trilateration is "
            reason += trilateration.reason
        else:
            reason = "commanded lengths are not realisable: a cable is slack"
        rest = rest_position(l, triangle.M)
        if rest is None:
            reason = "commanded lengths are not realisable: the cables are too short to meet"
            return RegionExit(reason, "", "")
        slack = [i for i, taut in enumerate(rest[1]) if not taut]
        if len(slack) == 1:  # the ball hangs from the other two, on their edge
            return RegionExit(reason, EDGES[slack[0]], CABLES[slack[0]])
        if not slack and trilateration is not None:  # taut to within tolerance: at the edge
            return trilateration._replace(reason=reason)
        return RegionExit(reason, "", "".join(CABLES[i] for i in slack))  # below one motor

    # -- state changes ---------------------------------------------------------------------
    def set_motors(self, motors: np.ndarray) -> None:
        """Move the motors (and their pillars) to ``motors`` (3, 3) (m), checked (docs/paper001.md
        §2.3)."""
        M = check_motor_frame(motors)
        model = self.sim.model
        model.site_pos[self._sites] = M
        model.geom_pos[self._pillars] = np.column_stack([M[:, :2], M[:, 2] / 2])
        model.geom_size[self._pillars, 1] = M[:, 2] / 2
        self._triangle = _Triangle(M.copy())

    def reset(self, p: np.ndarray, settle_time: float = 0.2) -> None:
        """Place the ball at rest at ``p`` (m) with taut cables of length ``||p - M_i||``.

        Then let it settle for ``settle_time`` (s) so it hangs in static equilibrium.
        """
        data = self.sim.data
        data.qpos[self._qpos] = _point(p, "p")
        data.qvel[self._dofs] = 0.0
        self.sim.model.tendon_range[self._cables, 1] = lengths(p, self.motors)
        self.motor_angles, self.commanded_angles = np.zeros(3), np.zeros(3)
        self.sim.forward()
        self.sim.step(int(round(settle_time / self.sim.timestep)))

    def act(self, omega: np.ndarray, duration: float) -> dict:
        """:meth:`command`, reporting ``saturated``: a motor commanded at its top speed."""
        self.command(omega, duration)
        return {"saturated": bool(np.abs(omega).max() >= self.motor_speed_limit)}

    def command(self, omega: np.ndarray, duration: float) -> None:
        """Turn the motors at ``omega`` (3,) (rad/s) for ``duration`` (s): ``l' = r omega``.

        The length limits ramp linearly at every physics step (the motors are ideal velocity
        sources; their own dynamics is not modelled). Stepper motors ramp to the length of the
        step nearest the commanded angle instead (``motor_steps_per_rev``).
        """
        model, dt = self.sim.model, self.sim.timestep
        omega = np.asarray(omega, dtype=float)
        upper = model.tendon_range[:, 1]  # a view: the cables' length limits
        start = upper[self._cables]
        n = max(1, int(round(duration / dt)))
        ticks = np.arange(1, n + 1)
        self.commanded_angles = self.commanded_angles + omega * n * dt
        if self.motor_steps_per_rev is None:
            ramp = start + np.multiply.outer(ticks * dt, self.radii * omega)
            self.motor_angles = self.motor_angles + omega * n * dt
        else:
            step = 2.0 * np.pi / self.motor_steps_per_rev
            angles = np.round(self.commanded_angles / step) * step
            ramp = start + np.multiply.outer(ticks / n, self.radii * (angles - self.motor_angles))
            self.motor_angles = angles
        for lengths_k in ramp:
            upper[self._cables] = lengths_k
            self.sim.step()


def random_motors(rng: np.random.Generator) -> np.ndarray:
    """Motors A, B, C satisfying docs/paper001.md §2.3: ``x_A = x_B``, equal heights, ``y_B < y_C <
    y_A``, ``x_C < x_A``; sizes around the paper's rig (m)."""
    x_ab, x_c = rng.uniform(0.75, 0.95), rng.uniform(-0.10, 0.10)
    y_b = rng.uniform(-0.05, 0.05)
    y_a = y_b + rng.uniform(0.50, 0.70)
    y_c = y_b + rng.uniform(0.25, 0.75) * (y_a - y_b)
    z_m = rng.uniform(0.60, 0.75)
    return np.array([[x_ab, y_a, z_m], [x_ab, y_b, z_m], [x_c, y_c, z_m]])


def random_point(rng: np.random.Generator, motors: np.ndarray, margin: float) -> np.ndarray:
    """Uniform over the triangle shrunk by ``margin`` (m), ``z`` in ``[0.10, z_m - 0.10]``."""
    z_m = motors[0, 2]
    lo, hi = motors[:, :2].min(axis=0), motors[:, :2].max(axis=0)
    return draw_until(
        lambda: np.append(rng.uniform(lo, hi), rng.uniform(0.10, z_m - 0.10)),
        lambda p: bool(np.all(edge_distances(p, motors) > margin)),
        _POINT_DRAWS,
        f"point {margin} m inside the triangle of the motors {motors.tolist()} (reduce "
        "region_margin)",
    )


# -- helpers ---------------------------------------------------------------------------------
_POINT_DRAWS = 10_000  # the triangle's share of its bounding box is 1/2: a margin leaving 1 % fails
_ASSUMPTIONS = {
    "equal heights z_A = z_B = z_C": lambda M: np.ptp(M[:, 2]) <= FRAME_TOL,
    "x_A = x_B (AB parallel to y, Remark 1)": lambda M: abs(M[0, 0] - M[1, 0]) <= FRAME_TOL,
    "y_B < y_C": lambda M: M[1, 1] < M[2, 1],
    "y_C < y_A": lambda M: M[2, 1] < M[0, 1],
    "x_C < x_A": lambda M: M[2, 0] < M[0, 0],
}


def _require(M: np.ndarray, *names: str) -> None:
    for name in names:
        if not _ASSUMPTIONS[name](M):
            raise ValueError(f"motors break the frame assumption {name}: A, B, C = {M}")


class _Triangle:
    """What the region checks and the trilateration need of a motor frame ``M``, computed once.

    The plant keeps one per frame (:meth:`CableRobot.set_motors`), so a step evaluates the
    checks in scalar arithmetic without revalidating or re-deriving the frame. ``M`` is not
    checked here (the public functions do).
    """

    def __init__(self, M: np.ndarray) -> None:
        self.M = M
        self.z_m = float(M[:, 2].min())
        V = M[:, :2]
        # Edge i (opposite motor i) from a = V[i+1] along e = V[i+2] - V[i+1], oriented (side)
        # so that the opposite motor is at a positive distance.
        self.edges = []
        for i in range(3):
            a, b, opposite = V[(i + 1) % 3], V[(i + 2) % 3], V[i]
            edge = b - a
            side = float(np.sign(_wedge(edge, opposite - a)))
            norm = float(np.linalg.norm(edge))
            self.edges.append((*a.tolist(), *edge.tolist(), side, norm))
        A, B, C = M
        # Trilateration: K (x, y) = rhs(l), K = 2 [A - B; A - C] (ground components).
        self.K = (2.0 * np.array([A[:2] - B[:2], A[:2] - C[:2]])).tolist()
        (k00, k01), (k10, k11) = self.K
        self.det = k00 * k11 - k01 * k10
        self.offsets = (float(A @ A - B @ B), float(A @ A - C @ C))
        self.A = (float(A[0]), float(A[1]), float(A[2]))

    def edge_distances(self, x: float, y: float) -> tuple[float, float, float]:
        """Signed distances (m) of ``(x, y)`` from the lines BC, CA, AB (:func:`edge_distances`)."""
        bc, ca, ab = (
            side * (ex * (y - ay) - ey * (x - ax)) / norm
            for ax, ay, ex, ey, side, norm in self.edges
        )
        return bc, ca, ab

    def region_exit(self, x: float, y: float, z: float, margin: float) -> RegionExit | None:
        """:func:`region_exit` of the point ``(x, y, z)`` (m)."""
        if not z < self.z_m:
            reason = f"above the motors (z = {z:.4f} m >= z_m = {self.z_m:.4f} m)"
            return RegionExit(reason, "above the motors", "")
        d = self.edge_distances(x, y)
        nearest = min(d)
        if not nearest > margin:
            i = d.index(nearest)
            reason = (
                f"projection not inside the triangle ({nearest:.4f} m from edge {EDGES[i]}, "
                f"margin {margin} m)"
            )
            return RegionExit(reason, EDGES[i], CABLES[i])
        return None

    def trilaterate(self, l: np.ndarray) -> tuple[float, float, float]:
        """``(x, y)`` of the sphere intersection and ``(z_m - z)^2`` (negative: none meet).

        ``A - B`` and ``A - C`` have no z component (equal heights), so z drops out of both
        sphere differences; the 2x2 system is solved by Cramer's rule.
        """
        if abs(self.det) < FRAME_TOL:
            raise ValueError(f"motors A, B, C = {self.M} are collinear")
        la, lb, lc = l.tolist()
        r0 = self.offsets[0] - la**2 + lb**2
        r1 = self.offsets[1] - la**2 + lc**2
        (k00, k01), (k10, k11) = self.K
        x = (r0 * k11 - k01 * r1) / self.det
        y = (k00 * r1 - r0 * k10) / self.det
        ax, ay, _ = self.A
        return x, y, la**2 - ((x - ax) ** 2 + (y - ay) ** 2)

    def below(self, x: float, y: float, radicand: float) -> tuple[float, float, float]:
        """The trilaterated point ``(x, y, z_A - sqrt(radicand))`` (m), below the motors."""
        return x, y, self.A[2] - math.sqrt(radicand)


def _wedge(u: np.ndarray, v: np.ndarray) -> float:
    """``u ^ v = u_x v_y - u_y v_x`` of the ground projections (docs/paper001.md §2.2)."""
    return float(u[0] * v[1] - u[1] * v[0])


def _point(x: np.ndarray, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (3,) or not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be a finite (3,) array, got {x!r}")
    return x


def _motors(motors: np.ndarray) -> np.ndarray:
    M = np.asarray(motors, dtype=float)
    if M.shape != (3, 3) or not np.all(np.isfinite(M)):
        raise ValueError(f"motors must be a finite (3, 3) array of rows A, B, C (m), got {M!r}")
    return M
