"""The PBVS task of paper 000 with a moving board: ``vsenvs/PBVSArmTracking-v1``.

Regulation (:class:`~vsenvs.envs.pbvs_arm.PBVSArmEnv`) plus a disturbance part,
:class:`BoardMotion`: the board is displaced on success and at random, and may move
continuously (000 Prop. 3's tracking bound).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers import validate
from controllers.geometry import exp_so3, inverse, pose
from vsenvs.envs.board import CAMERA, BoardArmEnv, random_displacement
from vsenvs.envs.pbvs_arm import KWARG_BOUNDS, PBVSArmEnv

__all__ = ["BoardMotion", "PBVSArmTrackingEnv"]

#: Draws of a displacement that keeps the board in view before the request is refused.
MAX_DRAWS = 200

#: The tracking motion: a displacement that keeps the board in view, at most ten random ones per
#: second, a continuous motion at most twice the arm's action scale (0.5 m/s, 1 rad/s), periods
#: from 1 s to about 3 h.
DISPLACEMENT = (validate.Interval(0.0, 0.2), validate.Interval(0.0, 0.5))
TARGET_SPEED = (validate.Interval(0.0, 0.5), validate.Interval(0.0, 1.0))
TRACKING_BOUNDS = {
    **KWARG_BOUNDS,
    "displacement": DISPLACEMENT,
    "displacement_rate": validate.Interval(0.0, 10.0),
    "target_speed": TARGET_SPEED,
    "target_period": validate.Interval(1.0, 1e4),
}


class PBVSArmTrackingEnv(PBVSArmEnv):
    """## Description

    ``vsenvs/PBVSArmTracking-v1``: the PBVS task of :class:`PBVSArmEnv` with a moving board
    (000 §5, tracking experiment, Fig. 6). Everything not listed here is as in
    :class:`PBVSArmEnv`.

    A :class:`BoardMotion` part (``env.unwrapped.disturbance``) moves the board, its draws from
    the episode's ``disturbance`` stream (so the sensor's settings never change them):

    * **Displacements.** When the true error is within ``tolerance`` (1 mm, 0.001 rad), and at
      random instants (rate ``displacement_rate`` 1/s), the board is displaced by
      ``[exp(displacement[1] u), displacement[0] d]`` in its own frame (random unit ``d, u``;
      redrawn until the board stays fully visible; when none of 200 draws does, as when a
      policy has turned the camera from the board, it is not displaced). ``info["target_moved"]``
      flags it.
    * **Continuous motion.** With ``target_speed = (v_max m/s, w_max rad/s)`` non-zero, the
      board also oscillates: ``T_o(t) = T_o(0) [exp(sin(W t) a_r u'), sin(W t) a_t d']`` with
      ``W = 2 pi / target_period``, ``a_t = v_max / W``, ``a_r = w_max / W``, so its body
      twist is bounded by ``(v_max, w_max)``. The error rate it causes is bounded (to first
      order in ``|log R_E|``) by :attr:`target_error_rate` ``s_max = sqrt((v_max + |t*| w_max)^2
      + w_max^2)``, ``|t*| = |t^{c*}_o|``; 000 Prop. 3 then bounds the settled ``|y|`` by
      ``s_max / (eta mu0^2)``, ``mu0`` of the controller's bounds (Remark 5, docs/paper000.md §1.6).

    ## Action Space

    As :class:`PBVSArmEnv`: the normalised flange body twist, held for ``control_period``.

    ## Observation Space

    As :class:`PBVSArmEnv`: ``y = (R_E^T t_E, log R_E)`` (m, rad) of the PnP estimate, relative
    to the desired pose ``T_cstar_o`` *with respect to the moving board*.

    ## Rewards

    As :class:`PBVSArmEnv`: ``-|y_true|`` per step.

    ## Starting State

    As :class:`PBVSArmEnv`; in addition the directions ``d', u'`` of the continuous motion are
    drawn (uniform unit vectors) and its time ``t`` starts at 0.

    ## Episode End

    Not on success (``terminate_on_success=False``); target lost and joint limits as in
    :class:`PBVSArmEnv`; truncation after 2000 steps (300 s). ``info`` also holds
    ``target_moved`` (a random displacement happened during the step).

    ## Arguments

    | kwarg | default | meaning |
    | --- | --- | --- |
    | ``tolerance`` | ``(0.001, 0.001)`` | m, rad (000 §5 tracking), in (0, 0.05] x (0, 0.1] |
    | ``terminate_on_success`` | ``False`` | |
    | ``displacement`` | ``(0.05, 0.1)`` | board displacement size (m, rad), in [0, 0.2] x [0, 0.5]
    |
    | ``displacement_rate`` | ``0.02`` | random displacements per second (besides on success), in
    [0, 10] |
    | ``target_speed`` | ``(0.0, 0.0)`` | bound of the continuous board motion (m/s, rad/s), in [0,
    0.5] x [0, 1] |
    | ``target_period`` | ``20.0`` | period of the continuous motion (s), in [1, 10000] |
    | ``displace_on_success`` | ``True`` | displace the board whenever the tolerance is met |

    ## Version History

    * v1: each reset's seed spawns one random stream per consumer (start, context, noise,
      dropout, disturbance: docs/architecture.md), so seeded episodes differ from v0's;
      dynamics, rewards, spaces and kwargs are unchanged.
    * v0: initial version.
    """

    KWARG_BOUNDS = TRACKING_BOUNDS
    disturbance: BoardMotion  # the template's disturbance, as this task sets it

    def __init__(
        self,
        tolerance: tuple[float, float] = (0.001, 0.001),
        terminate_on_success: bool = False,
        displacement: tuple[float, float] = (0.05, 0.1),
        displacement_rate: float = 0.02,
        target_speed: tuple[float, float] = (0.0, 0.0),
        target_period: float = 20.0,
        displace_on_success: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(tolerance=tolerance, terminate_on_success=terminate_on_success, **kwargs)
        self.disturbance = BoardMotion(
            displacement, displacement_rate, target_speed, target_period, displace_on_success
        )

    @property
    def target_error_rate(self) -> float:
        """``s_max`` (1/s, mixed units like ``y``): bound on ``|dy/dt|`` caused by the motion."""
        v, w = self.disturbance.target_speed
        return float(np.hypot(v + np.linalg.norm(self.T_cstar_o[:3, 3]) * w, w))


class BoardMotion:
    """The board's motion in the tracking experiment (000 §5, Fig. 6), a disturbance part of
    :class:`~vsenvs.envs.board.BoardArmEnv` (:class:`PBVSArmTrackingEnv` documents it):
    random displacements (on success and at random instants) of an anchor pose, about which
    the board oscillates. Draws come from the episode's ``disturbance`` stream."""

    def __init__(
        self,
        displacement: tuple[float, float],
        displacement_rate: float,
        target_speed: tuple[float, float],
        target_period: float,
        displace_on_success: bool,
    ) -> None:
        d = validate.entries("displacement", displacement, DISPLACEMENT)
        self.displacement = (float(d[0]), float(d[1]))
        rate = TRACKING_BOUNDS["displacement_rate"]
        self.displacement_rate = rate.real("displacement_rate", displacement_rate)
        v = validate.entries("target_speed", target_speed, TARGET_SPEED)
        self.target_speed = (float(v[0]), float(v[1]))
        period = TRACKING_BOUNDS["target_period"]
        self.target_period = period.real("target_period", target_period)
        self.displace_on_success = validate.boolean("displace_on_success", displace_on_success)
        self._anchor = np.eye(4)
        self._steps = 0  # control periods since the reset: the motion's clock t = steps * tau
        self._motion = np.zeros((2, 3))

    def start(self, env: BoardArmEnv, rng: np.random.Generator) -> dict[str, Any]:
        """Anchor at the board's start pose; the oscillation's directions ``d', u'``."""
        self._anchor = env.T_world_board.copy()
        self._steps = 0
        directions = rng.normal(size=(2, 3))
        self._motion = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        return {"target_moved": False}

    def advance(self, env: BoardArmEnv, rng: np.random.Generator) -> dict[str, Any]:
        """Random displacement (after success or at a random instant), then the oscillation."""
        chance = 1.0 - np.exp(-self.displacement_rate * env.control_period)
        on_success = self.displace_on_success and env.succeeded
        moved = bool(on_success or rng.random() < chance)
        if moved:
            T_c_world = inverse(env.sim.camera_pose(CAMERA))
            for _ in range(MAX_DRAWS):
                anchor = self._anchor @ random_displacement(rng, *self.displacement)
                if env.fully_visible(T_c_world @ anchor):
                    self._anchor = anchor
                    break
            else:  # the camera has turned from the board: no displacement keeps it in view
                moved = False
        self._steps += 1
        W = 2.0 * np.pi / self.target_period
        s = np.sin(W * self._steps * env.control_period)
        (v, w), (d, u) = self.target_speed, self._motion
        env.set_target_pose(self._anchor @ pose(exp_so3(s * w / W * u), s * v / W * d))
        return {"target_moved": moved}
