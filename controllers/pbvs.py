"""PBVS controllers of paper 000: model-free plant tuning (MFPT) and the gradient baseline.

Both see the observation ``y = (R_E^T t_E, log R_E)`` of ``E = T^{c*}_c`` (docs/paper000.md §1.4; m,
rad; :func:`controllers.geometry.pbvs_error` computes it from two object poses) and command the
flange body twist ``v = (v_f, omega_f)`` in the current flange frame (m/s, rad/s), normalised by
``action_scale`` (:class:`controllers.policy.Policy`).
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Sequence
from typing import Any

import numpy as np
import qpsolvers

from controllers.geometry import adjoint, exp_so3, pose
from controllers.min_norm_point import min_norm_point, min_norm_point_qp
from controllers.pbvs_polytope import (
    Bounds,
    Certificate,
    certify_nonsingularity,
    omega,
    pbvs_factors,
)
from controllers.policy import Policy, env_attribute
from controllers.validate import choice, integer, real, vector

__all__ = ["PBVS_ACTION_SCALE", "PBVSGradient", "PBVSMFPT", "calibrated_hand_eye"]

_LOGGER = logging.getLogger(__name__)

PBVS_ACTION_SCALE = np.array([0.25, 0.25, 0.25, 0.5, 0.5, 0.5])
"""Default ``action_scale``: 0.25 m/s per linear and 0.5 rad/s per angular unit action, the
numbers of the PBVS rig (tested equal; ``from_env`` reads the environment's own)."""


class PBVSMFPT(Policy[np.ndarray]):
    """MFPT for PBVS without hand-eye calibration: ``v = -eta w*`` (Theorem 3, Eq. (30)).

    ``w*`` is the minimum-norm point of ``conv{M_j^T y}`` over the 512 vertices of the Jacobian
    polytope (Eqs. (29), (31), (36)-(37); docs/paper000.md §1.5). Only interval bounds on the
    hand-eye pose are known. In continuous time ``d/dt |y|^2 / 2 <= -eta mu0^2 |y|^2`` (Eq. (34)).
    ``Omega(y)`` is linear in ``y`` and ``w*`` scale-equivariant, so the law is positively
    homogeneous: an observation too large for float64 is rescaled and gives the saturated
    direction (:attr:`controllers.policy.Policy.homogeneous`).

    Args:
        rpy_bounds: bounds on the hand-eye angles (alpha, beta, gamma), rad: a pair ``(lo, hi)``
            or a ``(3, 2)`` array, strictly inside ``(-pi/2, pi/2)``.
        xyz_bounds: bounds on the hand-eye translation (x, y, z), m, same shapes, strictly
            inside ``(-2, 2)`` m (:data:`controllers.pbvs_polytope.MAX_TRANSLATION`).
        eta: gain of Eq. (30), 1/s (> 0). Remark 4: keep ``eta * control_period`` below ~1.5.
        action_scale: physical units per unit action, ``(6,)`` (m/s, rad/s).
        solver: ``"exact"`` (Wolfe's algorithm) or a ``qpsolvers`` backend name, which solves
            Eq. (36) in the lifted sparse form.
        error_coordinates: the coordinates of the observed ``y`` (docs/paper000.md §1.4):
            ``"log"`` (``(R_E^T t_E, log R_E)``, the Lyapunov identity holds globally) or
            ``"euler"`` (the paper's Eq. (15), ``(t_E, XYZ-Euler(R_E))``). Both use the same
            polytope: its goal Jacobian is ``Ad_{H^-1}`` in either (docs/paper000.md §1.3); with
            ``"euler"`` that holds at the goal only, so no rate is guaranteed.

    Raises:
        TypeError: a non-numeric argument (named in the message).
        ValueError: malformed bounds, bounds whose non-singularity the certified test of
            :func:`controllers.pbvs_polytope.certify_nonsingularity` cannot prove
            (``v0_lower == 0``, Proposition 4), a
            non-positive ``eta``, an ``action_scale`` that is not a positive scalar or
            ``(6,)`` vector, or an unknown solver.
    """

    homogeneous = True

    def __init__(
        self,
        rpy_bounds: Bounds,
        xyz_bounds: Bounds,
        eta: float = 0.5,
        action_scale: float | np.ndarray = PBVS_ACTION_SCALE,
        solver: str = "exact",
        error_coordinates: str = "log",
    ) -> None:
        super().__init__(action_scale, (6,), 6)
        eta = real("eta", eta, 0.0, low_open=True)
        self.error_coordinates = choice("error_coordinates", error_coordinates, ["log", "euler"])
        self.factors = pbvs_factors(rpy_bounds, xyz_bounds)  # validates both
        solver = choice("solver", solver, ["exact", *qpsolvers.available_solvers])
        self.rpy_bounds, self.xyz_bounds = rpy_bounds, xyz_bounds
        v0 = certify_nonsingularity(rpy_bounds)  # mu0's search waits for guaranteed_rate
        if v0.v0_lower <= 0.0:
            raise ValueError(
                f"rpy_bounds {np.asarray(rpy_bounds).tolist()}: the test could not certify "
                f"v0 > 0 (certified v0 >= {v0.v0_lower}, smallest sampled "
                f"v0 = {v0.v0_upper:.3g}; Proposition 4 needs v0 > 0): the "
                "polytope may be singular, narrow the angle bounds"
            )
        self.v0 = v0.v0_lower
        self.eta = eta
        self.solver = solver

    @functools.cached_property
    def certificate(self) -> Certificate:
        """The certified ``(v0, mu0)`` bounds of the polytope (docs/paper000.md §1.6), computed
        on first use: the ``mu0`` search takes a few seconds, which a controller that only acts
        should not pay."""
        return certify_nonsingularity(self.rpy_bounds, self.xyz_bounds)

    @property
    def guaranteed_rate(self) -> float | None:
        """Proven decay rate ``eta mu0^2`` of ``|y|`` (1/s; Remark 1, Eq. (34)), with the
        certified ``mu0_lower`` (docs/paper000.md §1.6); ``None`` for ``"euler"`` coordinates,
        where Eq. (34) holds only at the goal, and without translation bounds (no ``mu0``)."""
        if self.error_coordinates == "euler":
            return None
        mu0 = self.certificate.mu0_lower
        return None if mu0 is None else self.eta * mu0**2

    @classmethod
    def from_env(
        cls,
        env: Any,
        rpy_bounds: Bounds | None = None,
        xyz_bounds: Bounds | None = None,
        eta: float = 0.5,
        **kwargs: Any,
    ) -> PBVSMFPT:
        """Controller for ``env`` (a Gymnasium env, wrapped or not, or an SB3 VecEnv).

        Reads the env's public ``action_scale``, ``control_period`` (logs a warning when
        ``eta * control_period`` exceeds Remark 4's ~1.5, above which the sampled loop chatters,
        docs/paper000.md §1.8) and, for bounds not given, its ``hand_eye_bounds`` ``((rpy_lo,
        rpy_hi), (xyz_lo, xyz_hi))`` (rad, m), and its ``error_coordinates`` (``"log"`` if it
        has none; passing other coordinates than the env's is a ``ValueError``).
        """
        eta = real("eta", eta, 0.0, low_open=True)
        try:
            observed = env_attribute(env, "error_coordinates")
        except AttributeError:
            observed = "log"
        coordinates = kwargs.setdefault("error_coordinates", observed)
        if coordinates != observed:
            raise ValueError(
                f"error_coordinates={coordinates!r} but the env observes {observed!r} coordinates"
            )
        if rpy_bounds is None or xyz_bounds is None:
            try:
                rpy_env, xyz_env = env_attribute(env, "hand_eye_bounds")
            except AttributeError:
                raise ValueError(
                    "pass rpy_bounds and xyz_bounds: the env has no hand_eye_bounds attribute"
                ) from None
            rpy_bounds = rpy_env if rpy_bounds is None else rpy_bounds
            xyz_bounds = xyz_env if xyz_bounds is None else xyz_bounds
        _check_sampling("PBVSMFPT eta", eta, env_attribute(env, "control_period"), 1.5)
        scale = env_attribute(env, "action_scale")
        return cls(rpy_bounds, xyz_bounds, eta=eta, action_scale=scale, **kwargs)

    def min_norm_direction(
        self, y: np.ndarray, start: Sequence[int] | np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``w* = (M*)^T y`` (Eq. (31)) and the support of its weights (Eq. (37)).

        ``start``: an optional warm start for the exact solver (a previous support).
        """
        P = omega(self.factors, y)
        if self.solver == "exact":
            w, xi = min_norm_point(P, return_weights=True, start=start)
        else:
            w, xi = min_norm_point_qp(P, self.solver)
        return w, np.flatnonzero(xi > 0.0)

    def command(self, observation: np.ndarray, memory: Any) -> tuple[np.ndarray, Any]:
        """Flange body twist ``v = -eta w*`` (m/s, rad/s). Static: a warm start from the
        previous step's support made the closed loop's solves slower (the supports hold one
        to four points and the noisy measurement changes them), so every step starts cold."""
        return -self.eta * self.min_norm_direction(np.asarray(observation, dtype=float))[0], memory


class PBVSGradient(Policy[np.ndarray]):
    """Full-information gradient law ``v = -rho J^{-1} y = -rho Ad_H y`` (Eq. (40), docs/paper000.md
    §1.5).

    With the true goal Jacobian ``J = Ad_{H^-1}`` the camera body twist is exactly ``-rho y``.
    The law is linear, so an observation too large for float64 is rescaled and gives the
    saturated direction (:attr:`controllers.policy.Policy.homogeneous`).

    Args:
        hand_eye: the true hand-eye transform ``H = T^f_c`` (4x4, metres).
        rho: gain, 1/s (> 0); the paper uses 0.4.
        action_scale: physical units per unit action, ``(6,)`` (m/s, rad/s).

    Raises:
        TypeError: a non-numeric argument (named in the message).
        ValueError: ``hand_eye`` is not a rigid transform, ``rho`` is not positive, or
            ``action_scale`` is not a positive scalar or ``(6,)`` vector.
    """

    homogeneous = True

    def __init__(
        self,
        hand_eye: np.ndarray,
        rho: float = 0.4,
        action_scale: float | np.ndarray = PBVS_ACTION_SCALE,
    ) -> None:
        super().__init__(action_scale, (6,), 6)
        H = vector("hand_eye", hand_eye, (4, 4))
        R = H[:3, :3]
        rigid = np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0.0
        if not rigid or not np.allclose(H[3], [0.0, 0.0, 0.0, 1.0]):
            raise ValueError("hand_eye must be a rigid transform (rotation block in SO(3))")
        self.hand_eye = H
        self.rho = real("rho", rho, 0.0, low_open=True)
        self._gain = -self.rho * adjoint(H)

    @classmethod
    def from_env(
        cls,
        env: Any,
        rho: float = 0.4,
        hand_eye_error: tuple[float, float] = (0.0, 0.0),
        seed: int = 0,
    ) -> PBVSGradient:
        """Controller for ``env``: reads its (privileged) ``hand_eye``, its ``action_scale`` and
        its ``control_period`` (a warning is logged when ``rho * control_period > 1``: near the
        goal the sampled loop is ``y_{k+1} ~ (1 - rho tau) y_k``, which then overshoots).

        ``hand_eye_error = (angle, distance)`` (rad in ``[0, pi]``, m): Eq. (40) with the pose a
        calibration would give, :func:`calibrated_hand_eye` of the true one (``(0, 0)``: the
        true pose itself), its random axis and direction drawn from
        ``numpy.random.default_rng(seed)``.
        """
        rho = real("rho", rho, 0.0, low_open=True)
        angle, distance = vector("hand_eye_error", hand_eye_error, (2,), 0.0)
        if angle > np.pi:
            raise ValueError(f"hand_eye_error angle must lie in [0, pi] rad, got {angle!r}")
        rng = np.random.default_rng(integer("seed", seed, 0))
        _check_sampling("PBVSGradient rho", rho, env_attribute(env, "control_period"), 1.0)
        H = calibrated_hand_eye(env_attribute(env, "hand_eye"), angle, distance, rng)
        return cls(H, rho=rho, action_scale=env_attribute(env, "action_scale"))

    def command(self, observation: np.ndarray, memory: Any) -> tuple[np.ndarray, Any]:
        """Flange body twist ``v = -rho Ad_H y`` (m/s, rad/s)."""
        return self._gain @ np.asarray(observation, dtype=float), memory


def calibrated_hand_eye(
    hand_eye: np.ndarray, angle: float, distance: float, rng: np.random.Generator
) -> np.ndarray:
    """A hand-eye calibration's result: the true ``H = T^f_c`` (4x4, m) rotated by ``angle``
    (rad) about a random axis of the camera frame and shifted by ``distance`` (m) in a random
    direction of the flange frame (both uniform on the unit sphere, drawn from ``rng``)."""
    axis, direction = rng.normal(size=(2, 3))
    rotation = exp_so3(angle * axis / np.linalg.norm(axis))
    H = np.asarray(hand_eye, dtype=float)
    return pose(H[:3, :3] @ rotation, H[:3, 3] + distance * direction / np.linalg.norm(direction))


def _check_sampling(name: str, gain: float, period: float, limit: float) -> None:
    """Log a warning when ``gain * period`` (gain in 1/s, period in s) exceeds ``limit``."""
    if gain * period > limit:
        _LOGGER.warning(
            "%s = %g at control_period %g s: gain * period = %.2f > %g, the sampled loop "
            "chatters or diverges (000 Remark 4)",
            name,
            gain,
            period,
            gain * period,
            limit,
        )
