"""Classical 2-D image-based visual servoing of point features, as ViSP users know it.

Features are n normalised image points ``s = (x_1, y_1, ..., x_n, y_n)`` (dimensionless,
``x = X/Z``, ``y = Y/Z`` in the OpenCV camera frame: x right, y down, z forward) with depths
``Z_i`` (m). The input is the camera body twist ``nu = (v, w)`` in the camera frame (m/s,
rad/s). :func:`point_interaction_matrix` is ``L_s`` of Chaumette & Hutchinson, "Visual servo
control part I: basic approaches" (IEEE RAM 2006), Eq. (11); :class:`IBVS2DClassic` is their
law ``nu = -lambda L^+ e`` (Eqs. (4)-(5)) with the three usual choices of ``L`` (Section
"Approximating the interaction matrix"; ViSP's ``vpServo::CURRENT``, ``DESIRED``, ``MEAN``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.policy import Policy, env_attribute
from controllers.validate import choice, full_rank, integer, real, vector

__all__ = ["DEPTH_CHOICES", "IBVS2DClassic", "point_interaction_matrix"]

DEPTH_CHOICES = ("current", "desired", "mean")
"""Which interaction matrix :class:`IBVS2DClassic` inverts: ``L(s, Z)``, ``L(s*, Z*)`` or
their mean."""


def point_interaction_matrix(features: np.ndarray, depths: np.ndarray) -> np.ndarray:
    """Interaction matrix ``L`` (2n, 6) of n image points: Chaumette & Hutchinson 2006, Eq. (11).

    Block row i is ``[[-1/Z, 0, x/Z, x y, -(1 + x^2), y], [0, -1/Z, y/Z, 1 + y^2, -x y, -x]]``,
    so ``ds/dt = L nu`` for the camera body twist ``nu = (v, w)`` (m/s, rad/s) in the camera
    frame. ``features``: (2n,) interleaved ``x_1, y_1, x_2, y_2, ...`` (normalised, no unit);
    ``depths``: (n,) ``Z_i > 0`` (m).

    Raises:
        TypeError: a non-numeric input.
        ValueError: wrong shapes, NaN or inf, or a depth ``<= 0`` (the input is named).
    """
    s = vector("features", features, (None,))
    if s.size == 0 or s.size % 2:
        raise ValueError(f"features must hold 2n > 0 coordinates, got shape {s.shape}")
    Z = vector("depths", depths, (s.size // 2,), 0.0, low_open=True)
    x, y = s[0::2], s[1::2]
    L = np.empty((s.size, 6))
    L[0::2] = np.stack([-1.0 / Z, 0.0 * Z, x / Z, x * y, -(1.0 + x * x), y], axis=1)
    L[1::2] = np.stack([0.0 * Z, -1.0 / Z, y / Z, 1.0 + y * y, -x * y, -x], axis=1)
    return L


class IBVS2DClassic(Policy[dict[str, np.ndarray]]):
    """Classical 2-D IBVS ``nu = -lambda L^+ e``, ``e = s - s*`` (Chaumette & Hutchinson, Eq. (5)).

    ``L`` is chosen by ``depth``: ``"current"`` ``L(s, Z)`` with the observed depth estimates
    (locally exponential decrease of ``e``, camera paths can be long), ``"desired"``
    ``L(s*, Z*)`` with the goal depths (constant, cheap, may leave the field of view far from
    the goal), ``"mean"`` ``(L(s, Z) + L(s*, Z*)) / 2`` (ViSP's ``vpServo::MEAN``, Malis 2004).
    The physical action is the camera body twist (m/s, rad/s), normalised by ``action_scale``
    with direction-preserving saturation (:class:`controllers.policy.Policy`). ``L`` holds
    ``x y``, ``x^2`` and ``1/Z``, so the law is not homogeneous: features or depths whose ``L`` or
    ``L^+`` overflow float64 (``|x|`` beyond about 1e154) are a ``ValueError`` naming the
    observation (:mod:`controllers.policy`), never a NaN twist or numpy's LinAlgError.

    Observation: a Dict with ``features`` (2n,) and ``target`` (2n,) (normalised image points
    ``s`` and ``s*``, interleaved x, y) and ``depths`` (n,) (estimates of ``Z_i``, m).

    Args:
        n_points: number of points n, >= 3. Three points give a square ``L`` but several camera
            poses share the same image (4 solutions of the P3P problem) and ``L`` has
            singularities, so use 4 or more (Chaumette & Hutchinson, "The Interaction Matrix").
        gain: lambda (1/s), > 0; with control period T, ``lambda T`` well below 1.
        depth: ``"current"``, ``"desired"`` or ``"mean"`` (see above).
        target_depths: the goal depths ``Z*`` (n,) (m, > 0); required for ``"desired"`` and
            ``"mean"``.
        action_scale: physical units per unit action, a scalar or ``(6,)`` (m/s x3, rad/s x3);
            the env's ``action_scale``. The default 1 makes the action the twist itself.

    Raises:
        TypeError, ValueError: a bad argument, named in the message (:mod:`controllers.validate`).
    """

    def __init__(
        self,
        n_points: int,
        gain: float = 0.5,
        depth: str = "current",
        target_depths: np.ndarray | None = None,
        action_scale: float | np.ndarray = 1.0,
    ) -> None:
        n_points = integer("n_points", n_points, 3)
        shape = (2 * n_points,)
        super().__init__(
            action_scale, {"features": shape, "target": shape, "depths": (n_points,)}, 6
        )
        self.n_points = n_points
        self.gain = real("gain", gain, 0.0, low_open=True)
        self.depth = choice("depth", depth, DEPTH_CHOICES)
        if target_depths is None:
            if self.depth != "current":
                raise ValueError(f'target_depths (n,) is required for depth="{self.depth}"')
            self.target_depths = None
        else:
            self.target_depths = vector(
                "target_depths", target_depths, (n_points,), 0.0, low_open=True
            )

    @classmethod
    def from_env(cls, env: Any, gain: float = 0.5, depth: str = "current") -> IBVS2DClassic:
        """The law for ``env`` (a Gymnasium env, through wrappers, or an SB3 VecEnv).

        Reads the env's public ``action_scale`` (6,), ``n_points`` and ``target_depths`` (n,)
        (the depths ``Z*`` of the points at the goal pose, m; not needed for ``"current"``).
        """
        gain = real("gain", gain, 0.0, low_open=True)
        depth = choice("depth", depth, DEPTH_CHOICES)
        try:
            target_depths = env_attribute(env, "target_depths")
        except AttributeError:
            if depth != "current":
                raise ValueError(
                    f'depth="{depth}" needs target_depths: the env has no target_depths attribute'
                ) from None
            target_depths = None
        return cls(
            env_attribute(env, "n_points"),
            gain=gain,
            depth=depth,
            target_depths=target_depths,
            action_scale=env_attribute(env, "action_scale"),
        )

    def interaction_matrix(
        self, features: np.ndarray, target: np.ndarray, depths: np.ndarray
    ) -> np.ndarray:
        """The ``L`` (2n, 6) the law inverts, for ``s`` = ``features``, ``s*`` = ``target``."""
        if self.depth == "current":
            return point_interaction_matrix(features, depths)
        assert self.target_depths is not None  # required unless depth="current" (__init__)
        L_star = point_interaction_matrix(target, self.target_depths)
        if self.depth == "desired":
            return L_star
        return 0.5 * (point_interaction_matrix(features, depths) + L_star)

    def command(self, observation: dict[str, np.ndarray], memory: Any) -> tuple[np.ndarray, Any]:
        """Camera body twist ``nu = -lambda L^+ (s - s*)`` (m/s, rad/s) for one observation.

        Raises:
            ValueError: ``depths <= 0`` (a point at or behind the camera), or image points
                (``features``, or ``target`` for ``"desired"``) that give the inverted ``L``
                rank < 6: coinciding points, or one of the singular configurations of three
                points. ``L^+`` would then silently drop the directions ``L`` cannot see.
        """
        s = np.asarray(observation["features"], dtype=float)
        s_star = np.asarray(observation["target"], dtype=float)
        L = self.interaction_matrix(s, s_star, np.asarray(observation["depths"], dtype=float))
        full_rank(
            _RANK_NAMES[self.depth],
            L,
            "the image points coincide or are in a singular configuration",
        )
        return -self.gain * (np.linalg.pinv(L) @ (s - s_star)), memory


_RANK_NAMES = {"current": "features", "desired": "target", "mean": "features and target"}
"""The observation entries the inverted ``L`` is built from, for each ``depth``."""
