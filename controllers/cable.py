"""Model-free plant tuning of the cable robot (paper 001): :class:`CableMFPT`.

The controller knows only the sign pattern ``Sigma`` of ``J = dp/dl`` (Eq. (12)) and rough
bounds ``alpha <= |J_ik| <= beta`` (Eq. (13)): the Jacobian lies in the interval family of
Eq. (14). Each step it moves the motors by ``dtheta_k = -gamma w*(e_k)`` (Theorem 1, Eqs.
(7)-(8)), with ``w*`` the min-norm point of ``{M^T e : M in the family}``, a box, so ``w*``
has the closed form of Section 4.1 (docs/paper001.md §2.5). Motor places, pulley radii and cable
lengths stay unknown: the unknown common scale they add is absorbed by ``gamma`` (Prop. 2).
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from controllers.policy import Policy, env_attribute
from controllers.validate import real, vector

__all__ = [
    "SIGMA_EQ12",
    "CableMFPT",
    "interval_bounds",
    "interval_min_norm_point",
    "interval_vertices",
]

#: Sign pattern of ``J = dp/dl`` for the paper's frame, Eq. (12) (docs/paper001.md §2.3).
SIGMA_EQ12 = np.array([[-1, -1, 1], [-1, 1, 0], [-1, -1, -1]])


def interval_bounds(sigma: np.ndarray, alpha: float, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Entry-wise bounds ``(L, U)`` of the interval family, Eq. (14) (docs/paper001.md §2.5).

    ``[L_ij, U_ij] = [alpha, beta]`` where ``sigma_ij = +1``, ``[-beta, -alpha]`` where it is
    ``-1`` and ``[0, 0]`` where it is ``0``. ``alpha``, ``beta`` are dimensionless (Eq. (13)).

    Raises:
        ValueError: ``sigma`` is not a (3, 3) array of -1, 0, +1, or not ``0 < alpha < beta``.
    """
    S = np.asarray(sigma)
    if S.shape != (3, 3) or not np.all(np.isin(S, (-1, 0, 1))):
        raise ValueError(f"sigma must be a (3, 3) array of -1, 0, +1, got {sigma!r}")
    if not (np.isfinite(beta) and 0.0 < alpha < beta):
        raise ValueError(f"the bounds of Eq. (13) need 0 < alpha < beta, got {alpha}, {beta}")
    lower = np.where(S > 0, alpha, -beta) * (S != 0)
    upper = np.where(S > 0, beta, -alpha) * (S != 0)
    return lower, upper


def interval_vertices(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The ``2^k`` vertex matrices ``(2^k, n, m)`` of the box ``lower <= M <= upper``.

    ``k`` is the number of entries with ``lower < upper`` (8 for Eq. (14): 256 vertices).
    """
    lo, up = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    free = np.flatnonzero(lo < up)
    corners = np.array(list(itertools.product((0, 1), repeat=free.size)), dtype=bool)
    V = np.broadcast_to(lo.ravel(), (len(corners), lo.size)).copy()
    V[:, free] = np.where(corners, up.ravel()[free], lo.ravel()[free])
    return V.reshape(len(corners), *lo.shape)


def interval_min_norm_point(e: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Closed-form min-norm point ``w*`` of ``{M^T e : lower <= M <= upper}`` (docs/paper001.md
    §2.5).

    Columns are independent, so the set is the box ``prod_j [m_j^-, m_j^+]`` with
    ``m_j^+ = sum_i max(e_i L_ij, e_i U_ij)`` and ``m_j^- = sum_i min(e_i L_ij, e_i U_ij)``
    (Section 4.1's ``mu`` and ``eta``); ``w*_j`` is the point of ``[m_j^-, m_j^+]`` nearest 0.
    Same units as ``e`` (the entries of ``M`` are dimensionless).
    """
    e = np.asarray(e, dtype=float)
    if e.shape != (np.shape(lower)[0],) or not np.all(np.isfinite(e)):
        raise ValueError(f"e must be a finite ({np.shape(lower)[0]},) array, got {e!r}")
    lo_terms, up_terms = e[:, None] * lower, e[:, None] * upper
    m_hi = np.maximum(lo_terms, up_terms).sum(axis=0)
    m_lo = np.minimum(lo_terms, up_terms).sum(axis=0)
    return np.where(m_lo > 0.0, m_lo, np.where(m_hi < 0.0, m_hi, 0.0))


class CableMFPT(Policy[np.ndarray]):
    """MFPT for the cable robot: ``dtheta_k = -gamma w*(e_k)`` (paper 001 Thm. 1, docs/paper001.md
    §2.5).

    Observation: the measured error ``e = p - p_ref`` (3,) (m). The physical action is the
    motor angular velocity ``omega = dtheta_k / control_period`` (rad/s), held for one period,
    normalised by ``action_scale`` (direction-preserving saturation, :class:`Policy`). The law
    is positively homogeneous in ``e`` (``w*(c e) = c w*(e)``, a box scaled by ``c``), so an
    error too large for float64 is rescaled and gives the saturated direction
    (:attr:`Policy.homogeneous`).

    Args:
        gamma: loop gain (rad/m). With pulley radius ``r`` (m) the dimensionless loop gain is
            ``r gamma``; docs/paper001.md §2.6 tabulates it (``r gamma = 2``: 283 steps from P0 to
            PT).
        action_scale: rad/s per unit action (the env's ``action_scale``).
        control_period: seconds each command is held (the env's ``control_period``).
        sigma: sign pattern of ``dp/dl``, default Eq. (12).
        alpha: lower bound of Eq. (13) on ``|J_ik|`` (dimensionless).
        beta: upper bound of Eq. (13) on ``|J_ik|``; only ``beta / alpha`` matters, Eq. (15).

    Raises:
        TypeError: a non-numeric argument (named in the message).
        ValueError: bad arguments (named in the message; ``action_scale`` must be a positive
            scalar or ``(3,)`` vector), or a family (sigma, alpha, beta) that is not robustly
            non-singular (Prop. 1: the vertex determinants do not share one strict sign).
    """

    homogeneous = True

    def __init__(
        self,
        gamma: float,
        action_scale: float | np.ndarray,
        control_period: float,
        sigma: np.ndarray = SIGMA_EQ12,
        alpha: float = 5e-3,
        beta: float = 0.5,
    ) -> None:
        super().__init__(action_scale, (3,), 3)
        self.gamma = real("gamma", gamma, 0.0, low_open=True)  # rad/m
        self.control_period = real("control_period", control_period, 0.0, low_open=True)  # s
        vector("sigma", sigma, (3, 3))  # entries in {-1, 0, 1}: interval_bounds
        alpha = real("alpha", alpha, 0.0, low_open=True)
        beta = real("beta", beta, 0.0, low_open=True)  # alpha < beta: interval_bounds
        self.lower, self.upper = interval_bounds(sigma, alpha, beta)
        dets = np.linalg.det(interval_vertices(self.lower, self.upper))
        if not (dets.min() > 0.0 or dets.max() < 0.0):
            raise ValueError(
                "the interval family of Eq. (14) is not robustly non-singular (Prop. 1): "
                f"vertex determinants span [{dets.min():.3g}, {dets.max():.3g}]"
            )

    @classmethod
    def from_env(cls, env: Any, gamma: float = 200.0, **kwargs: Any) -> CableMFPT:
        """Controller for ``env`` (reads only its public ``action_scale``, ``control_period``).

        The default ``gamma = 200`` rad/m is ``r gamma = 2`` for the default 0.01 m pulleys.
        """
        return cls(
            gamma,
            env_attribute(env, "action_scale"),
            env_attribute(env, "control_period"),
            **kwargs,
        )

    def increment(self, error: np.ndarray) -> np.ndarray:
        """Motor-angle increment ``dtheta_k = -gamma w*(e_k)`` (rad) for the error ``e`` (m)."""
        return -self.gamma * interval_min_norm_point(error, self.lower, self.upper)

    def command(self, observation: np.ndarray, memory: Any) -> tuple[np.ndarray, Any]:
        """Motor angular velocities (rad/s) that realise :meth:`increment` over one period."""
        return self.increment(observation) / self.control_period, memory
