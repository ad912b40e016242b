"""The math of paper 000 (docs/paper000.md §1.9 tests 1-9): rotation convention, polytope, Jacobian,
error."""

import itertools

import numpy as np
import pytest
from pbvs_harness import DEG, RPY, SCENARIOS, XYZ, hand_eye, random_error
from scipy.optimize import linprog

from controllers import (
    certificate,
    certify_nonsingularity,
    min_norm_point,
    min_norm_point_qp,
    nonsingularity,
    omega,
    pbvs_factors,
    pbvs_polytope,
    ypr_rotation,
)
from controllers.geometry import (
    adjoint,
    euler_xyz,
    exp_so3,
    hat,
    inverse,
    log_se3,
    log_so3,
    pbvs_error,
    pose,
    rot_xyz,
)
from controllers.pbvs_polytope import q_box, rotation_q

CAM_A_PRINTED = np.array(
    [[0.95987, -0.08662, 0.26673], [0.1134, 0.98977, -0.086627], [-0.25650, 0.11339, 0.95987]]
)
CAM_B_SPEC = np.array(
    [[0.84385, -0.15356, 0.51414], [0.26670, 0.95147, -0.15356], [-0.46561, 0.26670, 0.84385]]
)


def eq18_printed(a: float, b: float, g: float) -> np.ndarray:
    """Paper 000 Eq. (18) exactly as printed."""
    ca, cb, cg, sa, sb, sg = np.cos(a), np.cos(b), np.cos(g), np.sin(a), np.sin(b), np.sin(g)
    return np.array(
        [
            [ca * cb, -ca * sb, sa],
            [sg * sa * cb + cg * sb, -sg * sa * sb + cg * cb, -sg * ca],
            [-cg * sa * cb + sg * sb, cg * sa * sb + sg * cb, cg * ca],
        ]
    )


def eq23_printed(q: np.ndarray) -> np.ndarray:
    """Paper 000 Eq. (23) exactly as printed, ``q = (c_a, c_b, c_g, s_a, s_b, s_g)``."""
    q1, q2, q3, q4, q5, q6 = q
    return np.array(
        [
            [q1 * q2, -q1 * q5, q4],
            [q6 * q4 * q2 + q3 * q5, -q6 * q4 * q5 + q3 * q2, -q6 * q1],
            [-q3 * q4 * q2 + q6 * q5, q3 * q4 * q5 + q6 * q2, q3 * q1],
        ]
    )


def in_polytope(M: np.ndarray, J: np.ndarray) -> bool:
    """LP feasibility of ``sum xi_j M_j = J``, ``xi >= 0``, ``sum xi = 1`` (HiGHS)."""
    n = M.shape[0]
    A = np.vstack([M.reshape(n, -1).T, np.ones((1, n))])
    b = np.concatenate([J.ravel(), [1.0]])
    return linprog(np.zeros(n), A_eq=A, b_eq=b, bounds=(0, None), method="highs").status == 0


def scenario(name: str) -> tuple[np.ndarray, np.ndarray]:
    camera, rpy, xyz = SCENARIOS[name]
    return hand_eye(camera), pbvs_polytope(RPY[rpy], XYZ[xyz])


# -- test 1: rotation convention -----------------------------------------------------------


def test_resolved_rotation_matches_printed_cam_a_and_is_a_rotation():
    R = ypr_rotation(0.09, 0.27, 0.09)
    assert np.abs(R - CAM_A_PRINTED).max() < 1e-5
    assert np.abs(ypr_rotation(0.18, 0.54, 0.18) - CAM_B_SPEC).max() < 1e-5
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-12 and abs(np.linalg.det(R) - 1) < 1e-12
    # the literal Eq. (18) with the printed angles is far from the printed matrix
    assert np.abs(eq18_printed(0.09, 0.27, 0.09) - CAM_A_PRINTED).max() > 0.1


def test_printed_eq18_is_the_resolved_matrix_with_alpha_beta_swapped():
    rng = np.random.default_rng(0)
    for a, b, g in rng.uniform(-np.pi, np.pi, size=(20, 3)):
        expected = rot_xyz((g, a, b))  # R_x(g) R_y(a) R_z(b)
        assert np.abs(eq18_printed(a, b, g) - expected).max() < 1e-15
        assert np.abs(ypr_rotation(a, b, g) - rot_xyz((g, b, a))).max() < 1e-15


def test_rotation_q_is_the_resolved_rotation_on_actual_angles():
    rng = np.random.default_rng(1)
    for a, b, g in rng.uniform(-1.5, 1.5, size=(10, 3)):
        q = [np.cos(a), np.cos(b), np.cos(g), np.sin(a), np.sin(b), np.sin(g)]
        assert np.abs(rotation_q(q) - ypr_rotation(a, b, g)).max() < 1e-15


# -- test 2: vertex counts and the alpha/beta swap -----------------------------------------


def test_vertex_counts_and_structure():
    factors = pbvs_factors(RPY["RPY-a"], XYZ["XYZ-a"])
    M = pbvs_polytope(RPY["RPY-a"], XYZ["XYZ-a"])
    assert factors.R.shape == (64, 3, 3) and factors.t.shape == (8, 3) and M.shape == (512, 6, 6)
    k, i = 37, 5  # vertex 8k + i is M_{k,i} of Eq. (29)
    RT = factors.R[k].T
    expected = np.block([[RT, -RT @ hat(factors.t[i])], [np.zeros((3, 3)), RT]])
    assert np.array_equal(M[8 * k + i], expected)
    rng = np.random.default_rng(2)
    for y in rng.normal(size=(5, 6)):
        assert np.abs(omega(factors, y) - np.einsum("jab,a->jb", M, y)).max() < 1e-14


def test_per_axis_bounds_are_taken_axis_by_axis():
    """A ``(3, 2)`` array bounds each angle (alpha, beta, gamma) or axis (x, y, z) separately;
    a pair applies to all three."""
    xyz = np.array([[0.001, 0.1], [-0.2, 0.05], [0.3, 0.5]])
    t = pbvs_factors(RPY["RPY-a"], xyz).t
    assert t.shape == (8, 3) and {tuple(row) for row in t} == set(itertools.product(*xyz))
    rpy = np.array([[1 * DEG, 10 * DEG], [-20 * DEG, 40 * DEG], [5 * DEG, 30 * DEG]])
    box = q_box(rpy)  # rows (c_a, c_b, c_g, s_a, s_b, s_g)
    np.testing.assert_allclose(box[3:], np.sin(rpy))
    assert box[1, 1] == 1.0 and box[0, 1] == np.cos(1 * DEG)  # beta's interval holds 0
    pair = pbvs_polytope(RPY["RPY-b"], XYZ["XYZ-a"])
    np.testing.assert_array_equal(pair, pbvs_polytope([RPY["RPY-b"]] * 3, [XYZ["XYZ-a"]] * 3))


def _vertex_set(R: np.ndarray) -> np.ndarray:
    flat = np.round(R.reshape(len(R), 9), 12)
    return flat[np.lexsort(flat.T[::-1])]


@pytest.mark.parametrize("rpy", ["RPY-a", "RPY-b", "RPY-c"])
def test_equal_bounds_make_the_literal_eq23_vertex_set_identical(rpy):
    box = q_box(RPY[rpy])
    literal = np.array([eq23_printed(q) for q in pbvs_factors_q(box)])
    assert np.array_equal(_vertex_set(literal), _vertex_set(pbvs_factors(RPY[rpy], (0, 0)).R))


def test_unequal_bounds_make_the_swap_matter():
    rpy = np.array([[1 * DEG, 10 * DEG], [20 * DEG, 40 * DEG], [1 * DEG, 30 * DEG]])
    literal = np.array([eq23_printed(q) for q in pbvs_factors_q(q_box(rpy))])
    assert not np.array_equal(_vertex_set(literal), _vertex_set(pbvs_factors(rpy, (0, 0)).R))
    # ... and the resolved vertices contain every rotation with angles in the bounds
    rng = np.random.default_rng(3)
    R = pbvs_factors(rpy, (0, 0)).R
    for angles in rng.uniform(rpy[:, 0], rpy[:, 1], size=(10, 3)):
        J = ypr_rotation(*angles)
        assert in_polytope(R, J)


def pbvs_factors_q(box: np.ndarray) -> np.ndarray:
    """The 64 vertices of a q-box (any order)."""
    grids = np.meshgrid(*box, indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


# -- test 3: the Jacobian of u -> X(H^-1 T(u) H) -------------------------------------------


@pytest.mark.parametrize("camera", ["CAM-a", "CAM-b"])
@pytest.mark.parametrize("coordinates", ["rotvec", "euler"])
def test_central_difference_jacobian_is_the_inverse_adjoint(camera, coordinates):
    H = hand_eye(camera)
    to_matrix, to_vector = (exp_so3, log_so3) if coordinates == "rotvec" else (rot_xyz, euler_xyz)

    def g(u):
        T = inverse(H) @ pose(to_matrix(u[3:]), u[:3]) @ H
        return np.concatenate([T[:3, 3], to_vector(T[:3, :3])])

    h = 1e-6
    J = np.column_stack([(g(h * e) - g(-h * e)) / (2 * h) for e in np.eye(6)])
    assert np.abs(J - adjoint(inverse(H))).max() < 1e-8


# -- test 4: LP membership of the goal Jacobian --------------------------------------------


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_true_jacobian_is_in_the_polytope_and_wrong_ones_are_not(name):
    H, M = scenario(name)
    R, t = H[:3, :3], H[:3, 3]
    J = adjoint(inverse(H))
    assert in_polytope(M, J)
    assert not in_polytope(M, -J)
    # the matrix of Eq. (19) equals [-(p3, p2, p1)]x (docs/paper000.md §1.3)
    printed_skew = hat(-t[::-1])
    assert not in_polytope(M, np.block([[R.T, -R.T @ printed_skew], [np.zeros((3, 3)), R.T]]))
    eq17 = np.block([[R.T, -R.T @ hat(t)], [np.zeros((3, 3)), R]])
    assert not in_polytope(M, eq17)
    flip = np.eye(6)[[0, 1, 2, 5, 4, 3]]  # angles listed as (alpha, beta, gamma) = (z, y, x)
    assert not in_polytope(M, flip @ J @ flip)


def test_cam_b_is_outside_rpy_a():
    J = adjoint(inverse(hand_eye("CAM-b")))
    for xyz in XYZ.values():
        assert not in_polytope(pbvs_polytope(RPY["RPY-a"], xyz), J)


# -- tests 5 and 6: the error y ------------------------------------------------------------


def recommended_y(E: np.ndarray) -> np.ndarray:
    return np.concatenate([E[:3, :3].T @ E[:3, 3], log_so3(E[:3, :3])])


def error_jacobian(E: np.ndarray, H: np.ndarray, y_of) -> np.ndarray:
    """Central differences of ``Delta -> y(E H^-1 D(Delta) H)``, ``D = [exp(d_phi), d_t]``."""

    def y_plus(delta):
        return y_of(E @ inverse(H) @ pose(exp_so3(delta[3:]), delta[:3]) @ H)

    h = 1e-6
    return np.column_stack([(y_plus(h * e) - y_plus(-h * e)) / (2 * h) for e in np.eye(6)])


@pytest.mark.parametrize("name", ["MFPT-1", "MFPT-6"])
def test_lyapunov_identity_holds_at_large_errors(name):
    H, _ = scenario(name)
    rng = np.random.default_rng(4)
    for _ in range(6):
        E = random_error(rng, 0.3, 0.5)
        y = recommended_y(E)
        Jy = error_jacobian(E, H, recommended_y)
        assert np.abs(y @ Jy - y @ adjoint(inverse(H))).max() < 1e-8


def test_se3_log_is_in_the_polytope_near_the_goal_and_the_recommended_y_is_not():
    H, M = scenario("MFPT-1")
    rng = np.random.default_rng(5)
    E = random_error(rng, 0.03, 0.05)
    assert in_polytope(M, error_jacobian(E, H, log_se3))
    assert not in_polytope(M, error_jacobian(E, H, recommended_y))


def test_error_from_object_poses_equals_the_error_of_the_camera_pose():
    rng = np.random.default_rng(6)
    for _ in range(20):
        T_cstar_o = pose(exp_so3(rng.normal(size=3)), rng.normal(size=3))
        E = random_error(rng, rng.uniform(0.0, 1.0), rng.uniform(0.0, 3.0))  # T^{c*}_c
        T_c_o = inverse(E) @ T_cstar_o
        assert np.abs(pbvs_error(T_c_o, T_cstar_o) - recommended_y(E)).max() < 1e-12


# -- test 7: the min-norm point on PBVS problems --------------------------------------------


def test_min_norm_point_on_pbvs_problems():
    factors = pbvs_factors(RPY["RPY-b"], XYZ["XYZ-b"])
    rng = np.random.default_rng(7)
    for _ in range(20):
        P = omega(factors, rng.normal(size=6) * 0.3)
        w, xi = min_norm_point(P, return_weights=True)
        membership, gap = certificate(P, w, xi)
        assert membership <= 1e-12 and gap <= 1e-12
        w_qp, _ = min_norm_point_qp(P, "piqp")
        assert abs(w @ w - w_qp @ w_qp) <= 1e-8


# -- tests 8 and 9: non-singularity ----------------------------------------------------------


@pytest.mark.parametrize(
    ("high_deg", "v0"),
    [(30, 0.72648), (45, 0.42685), (60, 0.11767), (62, 0.0828), (65, 0.0318), (66, 0.0153)],
)
def test_v0_reproduces_the_table(high_deg, v0):
    assert nonsingularity((1 * DEG, high_deg * DEG)) == (pytest.approx(v0, abs=2e-4), None)


@pytest.mark.parametrize("high_deg", [70, 85])
def test_v0_is_zero_for_wide_bounds(high_deg):
    assert nonsingularity((1 * DEG, high_deg * DEG))[0] == 0.0


@pytest.mark.parametrize(
    ("rpy", "xyz", "mu0"),
    [
        ("RPY-a", "XYZ-a", 0.67500),
        ("RPY-a", "XYZ-b", 0.48314),
        ("RPY-b", "XYZ-a", 0.40780),
        ("RPY-b", "XYZ-b", 0.30147),
        ("RPY-c", "XYZ-a", 0.10350),
        ("RPY-c", "XYZ-b", 0.05936),
    ],
)
def test_mu0_reproduces_the_table_and_the_certificate_brackets_it(rpy, xyz, mu0):
    v0, value = nonsingularity(RPY[rpy], XYZ[xyz])
    assert value == pytest.approx(mu0, abs=2e-4)
    assert value <= v0
    c = certify_nonsingularity(RPY[rpy], XYZ[xyz])  # docs/paper000.md §1.6, certified bounds
    assert 0.0 < c.mu0_lower <= mu0 <= c.mu0_upper + 1e-5
    assert c.mu0_lower <= c.v0_lower and c.mu0_upper == value


def test_mu0_is_an_upper_bound_of_sampled_distances():
    """Every direction's distance is at least mu0 (the sampled minimum is refined, not missed)."""
    rng = np.random.default_rng(8)
    factors = pbvs_factors(RPY["RPY-a"], XYZ["XYZ-a"])
    mu0 = nonsingularity(RPY["RPY-a"], XYZ["XYZ-a"])[1]
    ys = rng.normal(size=(200, 6))
    distances = [np.linalg.norm(min_norm_point(omega(factors, y / np.linalg.norm(y)))) for y in ys]
    assert 0.67 <= mu0 <= 0.68 and min(distances) >= mu0 - 1e-12


# -- bad bounds ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("rpy", "xyz", "message"),
    [
        ((0.5, 0.1), (0.0, 0.1), "lo > hi"),
        ((0.1, 0.5), (0.2, 0.1), "lo > hi"),
        ((0.1, np.nan), (0.0, 0.1), "NaN or inf"),
        ((0.1, 0.5), (0.0, np.inf), "NaN or inf"),
        ((0.1, np.pi / 2), (0.0, 0.1), "inside"),
        ((-2.0, 0.5), (0.0, 0.1), "inside"),
        ((0.1, 0.2, 0.3), (0.0, 0.1), "shape"),
        (np.zeros((2, 3)), (0.0, 0.1), "shape"),
        ((0.1, 0.5), np.zeros((3, 3)), "shape"),
    ],
)
def test_bad_bounds_raise(rpy, xyz, message):
    with pytest.raises(ValueError, match=message):
        pbvs_polytope(rpy, xyz)
    with pytest.raises(ValueError, match=message):
        nonsingularity(rpy, xyz)


def test_bounds_around_zero_use_cosine_one():
    box = q_box((-0.2, 0.3))
    assert np.allclose(box[:3], [[np.cos(0.3), 1.0]] * 3)
    assert np.allclose(box[3:], [[np.sin(-0.2), np.sin(0.3)]] * 3)
