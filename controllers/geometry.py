"""SO(3) and SE(3) helpers shared by the environments and the controllers (docs/conventions.md §0).

Conventions: ``T^a_b`` is the 4x4 pose of frame b in frame a; twists are ordered
(linear, angular); a body twist of b is expressed in b, ``dT/dt = T hat(nu)``. This module
is pure numpy/scipy (no MuJoCo), so the controllers may use it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

__all__ = [
    "adjoint",
    "euler_xyz",
    "exp_se3",
    "exp_so3",
    "hat",
    "inverse",
    "log_se3",
    "log_so3",
    "norm",
    "pbvs_error",
    "pose",
    "principal_axes",
    "rot_xyz",
    "twist_hat",
    "vee",
    "ypr_rotation",
]


def hat(p: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix ``[p]x`` with ``hat(p) @ q == cross(p, q)`` (docs/conventions.md
    §0)."""
    p = np.asarray(p, dtype=float)
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def vee(S: np.ndarray) -> np.ndarray:
    """Inverse of :func:`hat` (the skew part of ``S``)."""
    S = np.asarray(S, dtype=float)
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``phi`` (rad), or ``(N, 3, 3)`` of ``(N, 3)``.

    One vector: Rodrigues' formula ``I + sin(t)/t K + (1 - cos t)/t^2 K^2`` (``K = [phi]x``,
    ``t = |phi|``; Taylor terms below ``t = 1e-4``, ``1 - cos t = 2 sin^2(t/2)`` above, free of
    cancellation), in floats: the environments' hot path.
    """
    phi = np.asarray(phi, dtype=float)
    if phi.shape != (3,):
        return Rotation.from_rotvec(phi).as_matrix()
    x, y, z = phi.tolist()
    t2 = x * x + y * y + z * z
    if t2 < 1e-8:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, 2.0 * math.sin(0.5 * t) ** 2 / t2
    return np.array(
        [
            [1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
            [b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x],
            [b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)],
        ]
    )


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector ``theta*u`` of ``R`` (rad), ``theta`` in [0, pi]; ``(N, 3)`` of ``(N, 3,
    3)``.

    One matrix: its unit quaternion by Shepperd's method (the largest of the four squared
    components first: exact to rounding at every angle, including pi), then ``2 atan2(|v|,
    w) v / |v|``, in floats: the environments' hot path.
    """
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        return _log_so3_batch(R)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    trace = r00 + r11 + r22
    if trace >= r00 and trace >= r11 and trace >= r22:
        w = 0.5 * math.sqrt(max(1.0 + trace, 0.0))
        x, y, z = (r21 - r12) / (4 * w), (r02 - r20) / (4 * w), (r10 - r01) / (4 * w)
    elif r00 >= r11 and r00 >= r22:
        x = 0.5 * math.sqrt(max(1.0 + r00 - r11 - r22, 0.0))
        w, y, z = (r21 - r12) / (4 * x), (r01 + r10) / (4 * x), (r02 + r20) / (4 * x)
    elif r11 >= r22:
        y = 0.5 * math.sqrt(max(1.0 - r00 + r11 - r22, 0.0))
        w, x, z = (r02 - r20) / (4 * y), (r01 + r10) / (4 * y), (r12 + r21) / (4 * y)
    else:
        z = 0.5 * math.sqrt(max(1.0 - r00 - r11 + r22, 0.0))
        w, x, y = (r10 - r01) / (4 * z), (r02 + r20) / (4 * z), (r12 + r21) / (4 * z)
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    # theta / s with theta = 2 atan2(s, w); its series 2/w (1 - s^2/(3 w^2)) where s/w is tiny
    factor = 2.0 * math.atan2(s, w) / s if s > 1e-6 * w else 2.0 / w * (1.0 - s * s / (3 * w * w))
    return np.array([x * factor, y * factor, z * factor])


def _log_so3_batch(R: np.ndarray) -> np.ndarray:
    """:func:`log_so3` of each of the rotations ``R (N, 3, 3)``: the one-matrix path's first
    Shepperd case (``trace`` the largest: every rotation up to 90 deg, the batched servo's
    Newton errors) on arrays, with its operations in its order; the one-matrix path itself
    for the other rotations."""
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise ValueError(f"rotations must have shape (3, 3) or (N, 3, 3), got {R.shape}")
    r00, r11, r22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    trace = r00 + r11 + r22
    first = (trace >= r00) & (trace >= r11) & (trace >= r22)
    w = np.where(first, 0.5 * np.sqrt(np.maximum(1.0 + trace, 0.0)), 1.0)  # the others: below
    d = 4 * w
    x, y, z = (
        (R[:, 2, 1] - R[:, 1, 2]) / d,
        (R[:, 0, 2] - R[:, 2, 0]) / d,
        (R[:, 1, 0] - R[:, 0, 1]) / d,
    )
    s = np.sqrt(x * x + y * y + z * z)
    small = s <= 1e-6 * w  # w >= 1/2 in this case
    factor = np.where(
        small,
        2.0 / w * (1.0 - s * s / (3 * w * w)),
        2.0 * np.arctan2(s, w) / np.where(small, 1.0, s),
    )
    out = np.stack([x * factor, y * factor, z * factor], axis=-1)
    for i in np.flatnonzero(~first).tolist():
        out[i] = log_so3(R[i])
    return out


def norm(v: np.ndarray) -> float:
    """Euclidean norm of a real float vector: ``np.linalg.norm(v)`` to the bit (the same
    ``sqrt(v . v)`` of ``v`` made contiguous) without its dispatch, for the environments' hot
    path."""
    v = v.ravel()
    return math.sqrt(v.dot(v))


_IDENTITY4 = np.eye(4)


def pose(R: ArrayLike, t: ArrayLike) -> np.ndarray:
    """4x4 homogeneous transform from a rotation ``R`` and a translation ``t`` (m)."""
    T = _IDENTITY4.copy()  # half the cost of np.eye(4), on every pose of every step
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def inverse(T: np.ndarray) -> np.ndarray:
    """``T^{-1}`` of a rigid transform, computed as ``(R^T, -R^T t)``; ``(N, 4, 4)`` of ``(N, 4,
    4)``."""
    if T.ndim > 2:
        R_T = np.swapaxes(T[..., :3, :3], -1, -2)
        out = np.broadcast_to(_IDENTITY4, T.shape).copy()
        out[..., :3, :3] = R_T
        out[..., :3, 3] = -(R_T @ T[..., :3, 3, None])[..., 0]
        return out
    R_T = T[:3, :3].T
    return pose(R_T, -R_T @ T[:3, 3])


def twist_hat(nu: np.ndarray) -> np.ndarray:
    """4x4 matrix ``[[hat(w), v], [0, 0]]`` of the twist ``nu = (v, w)``."""
    M = np.zeros((4, 4))
    M[:3, :3] = hat(nu[3:])
    M[:3, 3] = nu[:3]
    return M


def _left_jacobian(phi: np.ndarray) -> np.ndarray:
    """Left Jacobian ``J_l(phi) = I + (1 - cos t)/t^2 K + (t - sin t)/t^3 K^2`` of SO(3)
    (``K = [phi]x``, ``t = |phi|``), the ``V`` matrix of the SE(3) exponential.

    Both coefficients are evaluated without cancellation: ``(1 - cos t)/t^2 = (sin(t/2) /
    (t/2))^2 / 2`` at every angle, ``(t - sin t)/t^3`` by its Taylor series (six terms,
    truncation below 1e-19 relative) under :data:`_SERIES_BELOW`, where the direct quotient
    loses ``log10(6 / t^2)`` digits. ``V`` is then within 1e-15 (relative, Frobenius) of the
    exact matrix of the float64 ``phi`` (``tests/test_geometry.py``, against 50-digit mpmath).
    """
    theta = float(np.linalg.norm(phi))
    K = hat(phi)
    half = 0.5 * theta
    a = 0.5 if half == 0.0 else 0.5 * (math.sin(half) / half) ** 2
    b = _series(theta * theta) if theta < _SERIES_BELOW else (theta - math.sin(theta)) / theta**3
    return np.eye(3) + a * K + b * K @ K


def _series(t2: Any) -> Any:
    """``(t - sin t)/t^3`` by its Taylor series in ``t2 = t^2`` (six terms; a float or an
    array of them)."""
    return 1 / 6 + t2 * (
        -1 / 120 + t2 * (1 / 5040 + t2 * (-1 / 362880 + t2 * (1 / 39916800 - t2 / 6227020800)))
    )


_SERIES_BELOW = 0.2
"""Angle (rad) under which :func:`_left_jacobian` sums the series of ``(t - sin t)/t^3``: its
first omitted term, ``t^12 / 15!``, is below 1e-19 of the sum there (the direct quotient
would lose two digits at 0.2 rad, all of them below 1e-8 rad)."""


def exp_se3(nu: np.ndarray) -> np.ndarray:
    """Rigid motion ``exp(hat(nu))`` of the twist ``nu = (v, w)`` held for unit time;
    ``(N, 4, 4)`` of ``(N, 6)`` (the batched environments, :mod:`vsenvs.envs.batched`)."""
    nu = np.asarray(nu, dtype=float)
    if nu.shape != (6,):
        return _exp_se3_batch(nu)
    return pose(exp_so3(nu[3:]), _left_jacobian(nu[3:]) @ nu[:3])


def _exp_se3_batch(nu: np.ndarray) -> np.ndarray:
    """:func:`exp_se3` of each row of ``nu`` ``(N, 6)``: the same coefficients as
    :func:`_left_jacobian` (its series below :data:`_SERIES_BELOW`), evaluated on arrays."""
    if nu.ndim != 2 or nu.shape[1] != 6:
        raise ValueError(f"twists must have shape (6,) or (N, 6), got {nu.shape}")
    phi = nu[:, 3:]
    theta = np.sqrt(np.einsum("ij,ij->i", phi, phi))
    half = 0.5 * theta
    safe = np.where(half == 0.0, 1.0, half)
    a = np.where(half == 0.0, 0.5, 0.5 * (np.sin(safe) / safe) ** 2)
    big = np.where(theta < _SERIES_BELOW, 1.0, theta)
    b = np.where(theta < _SERIES_BELOW, _series(theta * theta), (big - np.sin(big)) / big**3)
    K = np.zeros((len(nu), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -phi[:, 2], phi[:, 1], -phi[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = phi[:, 2], -phi[:, 1], phi[:, 0]
    V = np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)
    T = np.broadcast_to(_IDENTITY4, (len(nu), 4, 4)).copy()
    T[:, :3, :3] = exp_so3(phi)
    T[:, :3, 3] = (V @ nu[:, :3, None])[..., 0]
    return T


def log_se3(T: np.ndarray) -> np.ndarray:
    """Twist coordinates ``xi = (rho, phi)`` with ``exp_se3(xi) == T`` (rotation angle < pi)."""
    phi = log_so3(T[:3, :3])
    return np.concatenate([np.linalg.solve(_left_jacobian(phi), T[:3, 3]), phi])


def adjoint(T: np.ndarray) -> np.ndarray:
    """``Ad_T = [[R, [t]x R], [0, R]]``: maps a body twist in b to one in a, ``T = T^a_b``."""
    R, t = T[:3, :3], T[:3, 3]
    A = np.zeros((6, 6))
    A[:3, :3] = R
    A[:3, 3:] = hat(t) @ R
    A[3:, 3:] = R
    return A


def rot_xyz(angles: ArrayLike) -> np.ndarray:
    """``R_x(a) R_y(b) R_z(c)`` for ``angles = (a, b, c)`` (rad), intrinsic x-y'-z''."""
    return Rotation.from_euler("XYZ", np.asarray(angles, dtype=float)).as_matrix()


def euler_xyz(R: np.ndarray) -> np.ndarray:
    """Angles ``(a, b, c)`` with ``rot_xyz((a, b, c)) == R``, ordered by axis (docs/paper000.md §1.4
    item 4)."""
    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_euler("XYZ")


def principal_axes(points: np.ndarray) -> np.ndarray:
    """Principal axes (rows, 3x3) of a point set ``(N, 3)``: unit eigenvectors of the scatter
    matrix ``sum (p_i - c)(p_i - c)^T`` by decreasing eigenvalue, each signed so that its
    largest-magnitude component is positive (a reproducible labelling, docs/paper002.md §3.2)."""
    points = np.asarray(points, dtype=float)
    centred = points - points.mean(axis=0)
    values, vectors = np.linalg.eigh(centred.T @ centred)
    axes = vectors[:, np.argsort(values)[::-1]].T
    signs = np.sign(axes[np.arange(3), np.argmax(np.abs(axes), axis=1)])
    return axes * signs[:, None]


def pbvs_error(T_c_o: np.ndarray, T_cstar_o: np.ndarray) -> np.ndarray:
    """PBVS error ``y = (R_E^T t_E, log R_E)`` of ``E = T^{c*}_c`` from two object poses.

    ``T_c_o`` is the object in the current camera (e.g. from PnP), ``T_cstar_o`` the object in
    the desired camera (4x4, metres). Paper 000's MFPT error, resolved (docs/paper000.md §1.4 item
    2): ``y_t = R^c_o (R^{c*}_o)^T t^{c*}_o - t^c_o`` (m) and
    ``y_r = log(R^{c*}_o (R^c_o)^T)`` (rad), i.e. ``-(t^c_{c*}, theta u^c_{c*})``. Either
    pose may be a batch ``(N, 4, 4)``: then ``y`` is ``(N, 6)``.
    """
    if T_c_o.ndim > 2 or T_cstar_o.ndim > 2:  # a batch (N, 4, 4): the same products per pose
        R_co, t_co = T_c_o[..., :3, :3], T_c_o[..., :3, 3:]
        R_so_T = np.swapaxes(T_cstar_o[..., :3, :3], -1, -2)
        y_t = (R_co @ (R_so_T @ T_cstar_o[..., :3, 3:]) - t_co)[..., 0]
        rotation = np.broadcast_to(
            np.swapaxes(R_so_T, -1, -2) @ np.swapaxes(R_co, -1, -2), (*y_t.shape[:-1], 3, 3)
        )
        return np.concatenate([y_t, log_so3(np.ascontiguousarray(rotation))], axis=-1)
    R_co, t_co = T_c_o[:3, :3], T_c_o[:3, 3]
    R_so, t_so = T_cstar_o[:3, :3], T_cstar_o[:3, 3]
    y_t = R_co @ (R_so.T @ t_so) - t_co
    return np.concatenate([y_t, log_so3(R_so @ R_co.T)])


def ypr_rotation(alpha: float, beta: float, gamma: float) -> np.ndarray:
    """Hand-eye rotation ``R^f_c = R_x(gamma) R_y(beta) R_z(alpha)`` (Eq. (18) resolved,
    docs/paper000.md §1.2).

    ``alpha`` (yaw, about z), ``beta`` (pitch, about y), ``gamma`` (roll, about x), in rad.
    The printed Eq. (18) is this matrix with ``alpha`` and ``beta`` interchanged.
    """
    return rot_xyz((gamma, beta, alpha))
