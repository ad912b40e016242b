"""controllers.geometry: SO(3)/SE(3) helpers against each other, scipy and ``expm``.

Conventions: docs/conventions.md §0.
"""

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from controllers.geometry import (
    _left_jacobian,
    adjoint,
    euler_xyz,
    exp_se3,
    exp_so3,
    hat,
    inverse,
    log_se3,
    log_so3,
    norm,
    pose,
    rot_xyz,
    twist_hat,
    vee,
)

RNG = np.random.default_rng(0)
VECTORS = RNG.normal(size=(10, 3))
TWISTS = RNG.normal(size=(10, 6))


def random_pose(rng):
    return pose(exp_so3(rng.uniform(-1, 1, 3) * 1.5), rng.normal(size=3))


@pytest.mark.parametrize("p", VECTORS)
def test_hat_is_the_cross_product_and_vee_inverts_it(p):
    q = RNG.normal(size=3)
    assert np.allclose(hat(p) @ q, np.cross(p, q), atol=1e-15)
    assert np.allclose(hat(p), -hat(p).T) and np.allclose(vee(hat(p)), p)


@pytest.mark.parametrize("scale", [1e-9, 1e-7, 1e-5, 1e-3, 0.5, 2.0, 3.1])
def test_exponentials_match_expm_and_logs_invert_them(scale):
    for nu in TWISTS:
        nu = nu / np.linalg.norm(nu[3:]) * scale
        assert np.allclose(exp_so3(nu[3:]), expm(hat(nu[3:])), atol=1e-13)
        assert np.allclose(exp_se3(nu), expm(twist_hat(nu)), atol=1e-12)
        assert np.allclose(log_so3(exp_so3(nu[3:])), nu[3:], atol=1e-12)
        assert np.allclose(log_se3(exp_se3(nu)), nu, atol=1e-9 if scale > 3 else 1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-8, 1e-6, 1e-4, 0.3, 2.0, np.pi - 1e-8, np.pi])
def test_the_closed_forms_equal_scipy_at_every_angle_and_batched(angle):
    """The float closed forms (Rodrigues, Shepperd's quaternion) equal scipy's ``Rotation`` to
    rounding, from the identity to a half turn (where ``u`` and ``-u`` are the same rotation),
    and stacked inputs take scipy's batched path with the same result."""
    axes = RNG.normal(size=(50, 3))
    phis = angle * axes / np.linalg.norm(axes, axis=1, keepdims=True)
    matrices = Rotation.from_rotvec(phis).as_matrix()
    for phi, R in zip(phis, matrices, strict=True):
        np.testing.assert_allclose(exp_so3(phi), R, atol=1e-15)
        log = log_so3(R)
        if angle > np.pi - 1e-6 and log @ phi < 0:
            log = -log
        # within 1e-8 of a half turn the axis is ill-conditioned in R (rounding / (pi - angle))
        np.testing.assert_allclose(log, phi, atol=1e-7 if np.pi - 1e-6 < angle < np.pi else 1e-15)
    np.testing.assert_allclose(exp_so3(phis), matrices, atol=1e-15)
    np.testing.assert_allclose(exp_so3(phis)[7], exp_so3(phis[7]), atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(log_so3(matrices), axis=1), angle, atol=1e-7)


def test_pose_and_inverse():
    rng = np.random.default_rng(1)
    for _ in range(10):
        T = random_pose(rng)
        assert np.allclose(inverse(T) @ T, np.eye(4), atol=1e-14)
        assert np.allclose(inverse(T), np.linalg.inv(T), atol=1e-13)


def test_norm_is_numpys_norm_to_the_bit():
    rng = np.random.default_rng(2)
    for _ in range(200):
        v = rng.normal(size=6) * 10.0 ** rng.uniform(-12, 3)
        T = random_pose(rng)
        for part in (v, v[:3], v[3:], T[:3, 3], T[0, :3]):  # contiguous and strided
            assert norm(part) == np.linalg.norm(part)
            assert isinstance(norm(part), float)


def test_adjoint_maps_body_twists_and_matches_spec_formulas():
    rng = np.random.default_rng(2)
    for nu in TWISTS:
        T = random_pose(rng)
        # T exp(nu^) T^-1 = exp((Ad_T nu)^): Ad_T moves a body twist of b into frame a
        assert np.allclose(T @ twist_hat(nu) @ inverse(T), twist_hat(adjoint(T) @ nu))
        R, t = T[:3, :3], T[:3, 3]
        spec_inverse = np.block([[R.T, -R.T @ hat(t)], [np.zeros((3, 3)), R.T]])
        assert np.allclose(adjoint(inverse(T)), spec_inverse, atol=1e-14)
        assert np.allclose(adjoint(inverse(T)) @ adjoint(T), np.eye(6), atol=1e-13)


def test_euler_xyz_is_intrinsic_x_then_y_then_z():
    rng = np.random.default_rng(3)
    for a, b, c in rng.uniform(-1.5, 1.5, size=(10, 3)):
        expected = expm(hat([a, 0, 0])) @ expm(hat([0, b, 0])) @ expm(hat([0, 0, c]))
        assert np.allclose(rot_xyz((a, b, c)), expected, atol=1e-14)
        assert np.allclose(rot_xyz((a, b, c)), Rotation.from_euler("zyx", [c, b, a]).as_matrix())
        assert np.allclose(euler_xyz(rot_xyz((a, b, c))), (a, b, c), atol=1e-12)


def test_euler_and_rotation_vector_agree_to_first_order():
    phi = np.array([1e-6, -2e-6, 3e-6])
    assert np.allclose(euler_xyz(exp_so3(phi)), phi, atol=1e-11)


def _exact_left_jacobian(phi: np.ndarray) -> np.ndarray:
    """``V(phi) = I + (1 - cos t)/t^2 K + (t - sin t)/t^3 K^2`` of the float64 ``phi``, in
    50-digit arithmetic (mpmath), rounded to float64 at the end."""
    mpmath = pytest.importorskip("mpmath")
    with mpmath.workdps(50):
        p = [mpmath.mpf(float(x)) for x in phi]
        K = mpmath.matrix([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
        t = mpmath.sqrt(p[0] ** 2 + p[1] ** 2 + p[2] ** 2)
        a = (1 - mpmath.cos(t)) / t**2
        b = (t - mpmath.sin(t)) / t**3
        V = mpmath.eye(3) + a * K + b * K * K
        return np.array([[float(V[i, j]) for j in range(3)] for i in range(3)])


def test_the_se3_exponential_is_accurate_at_every_angle():
    """Issue 22: ``(1 - cos t)/t^2`` cancelled, so V lost five digits (1e-11 relative) for
    angles in [1e-6, 1e-5); now V, exp_se3's translation and log_se3 are within 1e-15
    relative of 50-digit references for angles log-spaced from 1e-12 to pi."""
    rng = np.random.default_rng(22)
    for angle in np.concatenate([np.geomspace(1e-12, np.pi, 120), [0.2, np.nextafter(0.2, 0)]]):
        axis = rng.normal(size=3)
        phi = angle * axis / np.linalg.norm(axis)
        v = rng.normal(size=3)
        V = _exact_left_jacobian(phi)
        assert np.linalg.norm(_left_jacobian(phi) - V) <= 1e-15 * np.linalg.norm(V), angle
        T = exp_se3(np.concatenate([v, phi]))
        assert np.linalg.norm(T[:3, 3] - V @ v) <= 1e-15 * np.linalg.norm(V @ v), angle
        assert np.linalg.norm(log_se3(pose(T[:3, :3], V @ v))[:3] - v) <= 1e-14 * np.linalg.norm(v)


def test_log_so3_of_a_batch_is_the_log_of_each_rotation():
    """The batched path takes the one-matrix path's Shepperd case for every rotation: at random
    rotations, the identity, tiny angles and the half turns about each axis."""
    edge = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0])]
    edge += [np.diag([-1.0, -1.0, 1.0]), exp_so3(np.array([1e-9, -2e-9, 3e-10]))]
    edge += [exp_so3(np.array([np.pi - 1e-9, 0.0, 0.0])), exp_so3(np.array([0.0, 2.0, -1.5]))]
    R = np.concatenate([Rotation.random(500, random_state=2).as_matrix(), edge])
    batch = log_so3(R)
    one_by_one = np.array([log_so3(r) for r in R])
    np.testing.assert_allclose(batch, one_by_one, rtol=0, atol=1e-15)
    np.testing.assert_allclose(exp_so3(batch), R, rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="shape"):
        log_so3(np.eye(4))
