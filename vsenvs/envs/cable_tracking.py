"""``vsenvs/CableRobotTracking-v1``: the cable robot of paper 001 following a moving reference.

The regulation task of :class:`~vsenvs.envs.cable_robot.CableRobotEnv` plus one disturbance
part, :class:`CircularReference`: the reference ``p_ref`` runs around a horizontal circle
inside the valid region, so the servo has to track rather than settle.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers import validate
from vsenvs.envs.cable_robot import KWARG_BOUNDS as CABLE_BOUNDS
from vsenvs.envs.cable_robot import CableRobotEnv
from vsenvs.robots.cable import PAPER_MOTORS, region_violation

__all__ = ["KWARG_BOUNDS", "PATH_CENTRE", "CableRobotTrackingEnv", "CircularReference"]

#: Centre of the default path (m): near the centroid of the paper's motor triangle, 16 cm or
#: more from every edge, halfway up.
PATH_CENTRE = np.array([0.55, 0.30, 0.30])
#: ``path_radius`` (m: the default centre is 16 cm from every edge, so 0.1 m keeps the circle
#: inside the default 3 cm margin) and ``path_period`` (s per lap).
PATH_RADIUS, PATH_PERIOD = validate.Interval(0.0, 0.1), validate.Interval(1.0, 1e4)
KWARG_BOUNDS = {**CABLE_BOUNDS, "path_radius": PATH_RADIUS, "path_period": PATH_PERIOD}
_PATH_CHECKS = 72  # points of the circle checked against the valid region (every 5 deg)


class CircularReference:
    """Disturbance part: ``p_ref(t) = c + radius (cos W t, sin W t, 0)``, ``W = 2 pi / period``.

    The centre ``c`` is the task's ``p_ref`` at the reset; the whole circle must lie inside
    the valid region, ``margin`` m from every edge (checked at each reset, since the motors may
    be drawn then: a ``ValueError`` naming ``path_radius`` otherwise). It draws nothing.
    """

    def __init__(self, radius: float, period: float) -> None:
        self.radius = PATH_RADIUS.real("path_radius", radius)
        self.period = PATH_PERIOD.real("path_period", period)
        self._centre = np.zeros(3)
        self._time = 0.0

    def point_at_start(self, centre: np.ndarray) -> np.ndarray:
        """The path's first point about ``centre`` (m)."""
        return centre + self.radius * np.array([1.0, 0.0, 0.0])

    def point(self, t: float) -> np.ndarray:
        """The reference at episode time ``t`` (s)."""
        phase = 2.0 * np.pi * t / self.period
        return self._centre + self.radius * np.array([np.cos(phase), np.sin(phase), 0.0])

    def check(self, centre: np.ndarray, motors: np.ndarray, margin: float) -> None:
        """ValueError naming ``path_radius``, ``p_ref`` and ``motors`` unless the circle about
        ``centre`` stays ``margin`` m inside the valid region of ``motors``."""
        for phase in np.linspace(0.0, 2.0 * np.pi, _PATH_CHECKS, endpoint=False):
            point = centre + self.radius * np.array([np.cos(phase), np.sin(phase), 0.0])
            violation = region_violation(point, motors, margin)
            if violation is not None:
                raise ValueError(
                    f"path_radius={self.radius} m around p_ref={np.asarray(centre).tolist()} "
                    f"leaves the valid region of the motors {np.asarray(motors).tolist()} "
                    f"({margin} m inside): {violation}"
                )

    def start(self, env: CableRobotEnv, rng: np.random.Generator) -> dict[str, Any]:
        del rng
        self.check(env.p_ref, env.plant.motors, env.region_margin)
        self._centre, self._time = env.p_ref.copy(), 0.0
        env.p_ref = self.point(0.0)
        return {"reference": env.p_ref.copy()}

    def advance(self, env: CableRobotEnv, rng: np.random.Generator) -> dict[str, Any]:
        del rng
        self._time += env.control_period
        env.p_ref = self.point(self._time)
        return {"reference": env.p_ref.copy()}


class CableRobotTrackingEnv(CableRobotEnv):
    """## Description

    ``vsenvs/CableRobotTracking-v1``: :class:`~vsenvs.envs.cable_robot.CableRobotEnv` with the
    reference moving around a horizontal circle of radius ``path_radius`` about ``p_ref``
    (:class:`CircularReference`, ``env.unwrapped.disturbance``), once every ``path_period`` s,
    starting at ``p_ref + (path_radius, 0, 0)`` where the ball starts. The motion is a
    disturbance the servo has to reject; the measure is the tracking error after the
    transient. Everything not listed here is as in ``CableRobot``.

    ## Observation Space

    As ``CableRobot``: the measured ``e = p - p_ref(t)`` (m), ``p_ref(t)`` the moving reference.

    ## Rewards

    ``-||e_true||`` (m) each step (minus ``region_penalty`` on leaving the region).

    ## Episode End

    Success (``||e_true|| < success_tolerance``) never ends an episode; leaving the valid
    region and losing the ball do, as in ``CableRobot``. Truncation after 900 steps (90 s,
    1.5 laps). ``info["reference"]`` is the reference of the step (m).

    ## Arguments

    As ``CableRobot``, with these defaults and additions:

    | kwarg | default | meaning |
    | --- | --- | --- |
    | ``path_radius`` | ``0.05`` | m, in [0, 0.1]; the circle must stay ``region_margin`` inside |
    | ``path_period`` | ``60.0`` | s per lap, in [1, 10000] |
    | ``p_ref`` | ``PATH_CENTRE`` | (3,) m: the circle's centre (or ``"random"``); z in
    [0.025, 0.64] |
    | ``p_start`` | ``None`` | (3,) m; None: the path's first point; z in [0.025, 0.64] |
    | ``success_tolerance`` | ``0.01`` | m on ``||e_true||``, in (0, 0.05] |
    | ``terminate_on_success`` | ``False`` | must stay False |

    ## Version History

    * v1: initial version (the suite's v1 streams: docs/architecture.md).
    """

    KWARG_BOUNDS = KWARG_BOUNDS

    def __init__(
        self,
        path_radius: float = 0.05,
        path_period: float = 60.0,
        p_ref: np.ndarray | str = PATH_CENTRE,
        p_start: np.ndarray | str | None = None,
        terminate_on_success: bool = False,
        **kwargs: Any,
    ) -> None:
        if terminate_on_success is not False:
            raise ValueError("terminate_on_success must be False: success never ends tracking")
        reference = CircularReference(path_radius, path_period)
        motors = kwargs.get("motors", PAPER_MOTORS)
        margin = CABLE_BOUNDS["region_margin"].real(
            "region_margin", kwargs.get("region_margin", 0.03)
        )
        if not isinstance(p_ref, str):
            p_ref = validate.entries("p_ref", p_ref, CABLE_BOUNDS["p_ref"])
            if not isinstance(motors, str):  # a fixed path: checked now, else at each reset
                reference.check(p_ref, validate.vector("motors", motors, (3, 3)), margin)
        if p_start is None:  # the path's first point (a drawn centre: a drawn start)
            p_start = p_ref if isinstance(p_ref, str) else reference.point_at_start(p_ref)
        super().__init__(
            p_ref=p_ref, p_start=p_start, terminate_on_success=terminate_on_success, **kwargs
        )
        self.disturbance = reference
