"""The 3-D IBVS task of paper 002 with a moving object: ``vsenvs/IBVS3DTracking-v1``.

Regulation (:class:`~vsenvs.envs.ibvs3d.IBVS3DEnv`) plus a disturbance part,
:class:`~vsenvs.envs.target_motion.ScriptedObjectMotion` (002 §V-D).
"""

from __future__ import annotations

from typing import Any

from numpy.typing import ArrayLike

from vsenvs.envs.ibvs3d import KWARG_BOUNDS, IBVS3DEnv
from vsenvs.envs.target_motion import MOTION_AMPLITUDE, MOTION_SPEED, ScriptedObjectMotion

__all__ = ["IBVS3DTrackingEnv"]

# Any: an Interval per kwarg, or a tuple of them per entry (motion_amplitude).
TRACKING_BOUNDS: dict[str, Any] = {
    **KWARG_BOUNDS,
    "motion_amplitude": MOTION_AMPLITUDE,
    "motion_speed": MOTION_SPEED,
}


class IBVS3DTrackingEnv(IBVS3DEnv):
    """## Description

    :class:`IBVS3DEnv` with the object moved by a scripted human-like motion (002 §V-D,
    :func:`~vsenvs.envs.target_motion.human_like_motion`): slow then fast translations
    (camera y, then z) and rotations (about the camera y, x, z axes through the object's
    centre), with pauses between; the goal
    ``s*`` is fixed, so the motion is a disturbance to reject. Success never ends an episode.

    ## Arguments

    As :class:`IBVS3DEnv` (``terminate_on_success`` must stay False), plus the motion and a
    small default start offset (3 deg about a random axis, 1 cm along the optical axis):

    | kwarg | default | meaning |
    | --- | --- | --- |
    | ``motion_amplitude`` | ``(0.1, 0.35)`` | (m, rad) of the translations and rotations, in [0, 1]
    x [0, 3.14159] |
    | ``motion_speed`` | ``1.0`` | rate factor (the script lasts 43 s at speed 1), in [0.1, 10] |
    | ``initial_rotation_deg`` | ``3.0`` | theta0 (deg), in [0, 180] |
    | ``initial_translation`` | ``(0.0, 0.0, 0.01)`` | p0 (m), in [-10, 10] |

    ## Version History

    * v1: each reset's seed spawns one random stream per consumer (start, context, noise,
      dropout, disturbance: docs/architecture.md), so seeded episodes differ from v0's;
      dynamics, rewards and spaces are unchanged; new kwargs ``context``,
      ``context_visible`` and ``goal`` (a taught goal, equal to v0's with the default
      calibrated camera).
    * v0: initial version.
    """

    KWARG_BOUNDS = TRACKING_BOUNDS

    def __init__(
        self,
        motion_amplitude: tuple[float, float] = (0.1, 0.35),
        motion_speed: float = 1.0,
        initial_rotation_deg: float | None = 3.0,
        initial_translation: ArrayLike | None = (0.0, 0.0, 0.01),
        **kwargs: Any,
    ) -> None:
        kwargs.setdefault("terminate_on_success", False)
        if kwargs["terminate_on_success"] is not False:
            raise ValueError("terminate_on_success must be False: success never ends tracking")
        super().__init__(
            initial_rotation_deg=initial_rotation_deg,
            initial_translation=initial_translation,
            **kwargs,
        )
        self.disturbance = ScriptedObjectMotion(motion_amplitude, motion_speed)
