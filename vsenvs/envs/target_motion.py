"""The scripted target motion of the 3-D IBVS tracking task (paper 002 §V-D).

:func:`human_like_motion` is a pure function of time, so an episode's target path is
reproducible and the same for every policy; :class:`ScriptedObjectMotion` is the disturbance
part that plays it on an :class:`~vsenvs.envs.ibvs3d.IBVS3DEnv` (the object is a disturbance
the servo has to reject).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers import validate
from controllers.geometry import exp_so3, pose

__all__ = ["ScriptedObjectMotion", "human_like_motion"]


def human_like_motion(
    t: float | np.ndarray,
    centre: np.ndarray,
    amplitude: tuple[float, float] = (0.1, 0.35),
    speed: float = 1.0,
) -> np.ndarray:
    """Object displacement ``M(t)`` (4x4, in the goal camera frame) of the tracking script;
    ``(N, 4, 4)`` of the times ``t`` ``(N,)`` (the batched environments).

    After 002 §V-D: a slow translation (camera y, "up"), a fast return; the same towards the
    camera (z); then slow rotations about the camera y, x and z axes through ``centre`` (m),
    each followed by a fast return. ``amplitude = (m, rad)``; ``speed`` scales every rate
    (times divide by it). Each segment follows a cosine profile; they never overlap and each
    pair returns to the start, so the offsets add exactly. The script ends at ``43/speed`` s.
    """
    a_t, a_r = amplitude
    times = np.asarray(t, dtype=float)[..., None]
    x = np.clip((times * speed - _STARTS) / _DURATIONS, 0.0, 1.0)
    phase = 0.5 * (1.0 - np.cos(np.pi * x))
    # Each offset sums its segments' terms: a column of _MOVES or _TURNS holds at most one +1
    # and one -1, so every product is exact and the sum does not depend on its order.
    translation, rotation = (phase * a_t) @ _MOVES, (phase * a_r) @ _TURNS
    R = exp_so3(rotation)
    if R.ndim == 2:
        return pose(R, centre - R @ centre + translation)
    M = np.tile(np.eye(4), (len(R), 1, 1))
    M[:, :3, :3] = R
    M[:, :3, 3] = centre - (R @ centre) + translation
    return M


#: ``motion_amplitude`` (m, rad): up to the 1 m scene and a half turn; ``motion_speed``: the
#: script from 430 s down to 4.3 s.
MOTION_AMPLITUDE = (validate.Interval(0.0, 1.0), validate.Interval(0.0, np.pi))
MOTION_SPEED = validate.Interval(0.1, 10.0)


class ScriptedObjectMotion:
    """Disturbance part: the object at :func:`human_like_motion` of the episode's time, about
    the centre of its points (it draws nothing).

    Args:
        amplitude: ``(m, rad)`` of the translations and rotations, >= 0.
        speed: rate factor (> 0; the script lasts ``43 / speed`` s).
    """

    def __init__(self, amplitude: tuple[float, float], speed: float) -> None:
        a = validate.entries("motion_amplitude", amplitude, MOTION_AMPLITUDE)
        self.amplitude = (float(a[0]), float(a[1]))
        self.speed = MOTION_SPEED.real("motion_speed", speed)
        #: The episode's time (s), accumulated one control period per step.
        self.time = 0.0

    def start(self, env: Any, rng: np.random.Generator) -> dict[str, Any]:
        del rng
        self.time = 0.0
        return {}

    def advance(self, env: Any, rng: np.random.Generator) -> dict[str, Any]:
        del rng
        self.time += env.control_period
        centre = env.target_features.mean(axis=0)
        env.place_object(human_like_motion(self.time, centre, self.amplitude, self.speed))
        return {}


# (start s, duration s, translation / amplitude, rotation / amplitude) at speed 1.
_SCRIPT = (
    (2.0, 4.0, (0, -1, 0), (0, 0, 0)),
    (7.0, 0.8, (0, 1, 0), (0, 0, 0)),
    (10.0, 4.0, (0, 0, -1), (0, 0, 0)),
    (15.0, 0.8, (0, 0, 1), (0, 0, 0)),
    (18.0, 5.0, (0, 0, 0), (0, 1, 0)),
    (24.0, 0.8, (0, 0, 0), (0, -1, 0)),
    (27.0, 5.0, (0, 0, 0), (1, 0, 0)),
    (33.0, 0.8, (0, 0, 0), (-1, 0, 0)),
    (36.0, 5.0, (0, 0, 0), (0, 0, 1)),
    (42.0, 0.8, (0, 0, 0), (0, 0, -1)),
)
_STARTS, _DURATIONS = (np.array([row[k] for row in _SCRIPT], float) for k in (0, 1))
_MOVES, _TURNS = (np.array([row[k] for row in _SCRIPT], float) for k in (2, 3))
