"""Cartesian velocity limits that keep ``q_dot = J^+ nu`` under a joint-speed bound
(docs/paper002.md §3.5).

Paper 002 Eqs. (76)-(79) turn the joint-speed limit ``q_dot_M`` (rad/s) of the arm into limits
``(v^M, w^M)`` (m/s, rad/s) on the norms of the camera twist. The printed (78)-(79) use the
largest singular value of ``J`` and do not bound ``|J^+ nu|``; the corrected form applies them
to ``J^+`` (docs/paper002.md §3.5). :func:`cartesian_velocity_limits` and
:func:`nominal_velocity_limits` guarantee ``|v| <= v^M and |w| <= w^M  =>  |J^+ (v, w)|_2 <=
q_dot_M``; :func:`joint_velocity_limits` guarantees the per-joint bound ``|J^+ (v, w)|_inf <=
q_dot_M`` exactly (the tightest limits of that ratio); :func:`printed_velocity_limits` is the
printed form, which guarantees nothing. Each takes one Jacobian ``(6, m)`` or a batch of them
``(N, 6, m)`` (the batched environments: then ``(v^M, w^M)`` are ``(N,)`` arrays). Pure numpy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "cartesian_velocity_limits",
    "joint_velocity_limits",
    "nominal_velocity_limits",
    "printed_velocity_limits",
]


def cartesian_velocity_limits(J: np.ndarray, qdot_max: float) -> tuple[float, float]:
    """Corrected Eqs. (78)-(79): ``v^M = qdot_M s_min |u_{1:3}|``, ``w^M = qdot_M s_min |u_{4:6}|``.

    ``J``: (6, m) twist Jacobian (rows: linear m/s, angular rad/s, per rad/s of each joint),
    full row rank; ``u`` is the left singular vector of its smallest singular value ``s_min``.
    Then ``|nu| <= qdot_M s_min`` and ``|J^+ nu| <= qdot_M`` (docs/paper002.md §3.5). Conservative
    near singularities (``w^M`` can fall below 1e-3 rad/s).
    """
    J = _check(J, qdot_max)
    U, sigma, _ = np.linalg.svd(J)
    u, s_min = U[..., 5], sigma[..., 5]
    return _pair(qdot_max * s_min * _norm(u[..., :3]), qdot_max * s_min * _norm(u[..., 3:]))


def nominal_velocity_limits(
    J: np.ndarray, qdot_max: float, nominal: tuple[float, float] = (0.1, 0.75)
) -> tuple[float, float]:
    """Limits ``c (v_0, w_0)`` with the nominal ratio kept, by the triangle bound (docs/paper002.md
    §3.5).

    ``c = qdot_M / (|J^+_{:,1:3}|_2 v_0 + |J^+_{:,4:6}|_2 w_0)``: any twist with ``|v| <= c v_0``
    and ``|w| <= c w_0`` has ``|J^+ nu| <= qdot_M``. ``nominal = (v_0, w_0)`` (m/s, rad/s).
    """
    J = _check(J, qdot_max)
    v0, w0 = _nominal(nominal)
    J_pinv = np.linalg.pinv(J)
    spectral = [np.linalg.norm(J_pinv[..., k], 2, axis=(-2, -1)) for k in (slice(3), slice(3, 6))]
    c = qdot_max / (spectral[0] * v0 + spectral[1] * w0)
    return _pair(c * v0, c * w0)


def joint_velocity_limits(
    J: np.ndarray, qdot_max: float, nominal: tuple[float, float] = (0.1, 0.75)
) -> tuple[float, float]:
    """Limits ``c (v_0, w_0)`` that are exact for the per-joint bound (docs/paper002.md §3.5).

    With ``J^+ = [A, B]`` (rows ``A_j``, ``B_j``: joint ``j``'s rates per m/s and per rad/s), the
    largest ``|q_dot_j|`` over the box ``|v| <= v^M, |w| <= w^M`` is ``|A_j| v^M + |B_j| w^M``
    (each term reaches its norm with ``v`` along ``A_j`` and ``w`` along ``B_j``). So
    ``c = q_dot_M / max_j (|A_j| v_0 + |B_j| w_0)`` makes the whole box map into
    ``|q_dot_j| <= q_dot_M`` for every joint, and no larger ``c`` does. ``nominal = (v_0, w_0)``
    (m/s, rad/s).
    """
    J = _check(J, qdot_max)
    v0, w0 = _nominal(nominal)
    J_pinv = np.linalg.pinv(J)
    rows = _norm(J_pinv[..., :3]) * v0 + _norm(J_pinv[..., 3:]) * w0
    c = qdot_max / rows.max(axis=-1)
    return _pair(c * v0, c * w0)


def printed_velocity_limits(J: np.ndarray, qdot_max: float) -> tuple[float, float]:
    """Printed Eqs. (78)-(79): ``(v^M, w^M) = q_dot_M (|u_{1:3}|, |u_{4:6}|) / s_1``.

    ``s_1`` is the *largest* singular value of ``J`` and ``u`` its left singular vector. The form
    has the wrong dimension and does not bound ``|J^+ nu|`` (docs/paper002.md §3.5: up to 88 rad/s
    for ``q_dot_M = 1`` rad/s on the iiwa); kept to show that.
    """
    J = _check(J, qdot_max)
    U, sigma, _ = np.linalg.svd(J)
    u, s_max = U[..., 0], sigma[..., 0]
    return _pair(qdot_max / s_max * _norm(u[..., :3]), qdot_max / s_max * _norm(u[..., 3:]))


def _norm(x: np.ndarray) -> np.ndarray:
    return np.linalg.norm(x, axis=-1)


def _pair(v_max: np.ndarray, w_max: np.ndarray) -> tuple[Any, Any]:
    """``(v^M, w^M)``: floats of one Jacobian, ``(N,)`` arrays of a batch."""
    if np.ndim(v_max) == 0:
        return float(v_max), float(w_max)
    return v_max, w_max


def _nominal(nominal: tuple[float, float]) -> tuple[float, float]:
    v0, w0 = (float(x) for x in nominal)
    if not (v0 > 0 and w0 > 0 and np.isfinite(v0 + w0)):
        raise ValueError(f"nominal limits must be positive, got {nominal!r}")
    return v0, w0


def _check(J: np.ndarray, qdot_max: float) -> np.ndarray:
    J = np.asarray(J, dtype=float)
    if J.ndim not in (2, 3) or J.shape[-2] != 6 or J.shape[-1] < 6:
        raise ValueError(f"J must be a (6, m) Jacobian with m >= 6, got shape {J.shape}")
    if not np.all(np.isfinite(J)):
        raise ValueError("J contains NaN or inf")
    if not (np.isfinite(qdot_max) and qdot_max > 0):
        raise ValueError(f"qdot_max must be positive (rad/s), got {qdot_max!r}")
    if np.any(np.linalg.matrix_rank(J) < 6):
        raise ValueError("J is singular (rank < 6): no Cartesian speed keeps J^+ nu bounded")
    return J
