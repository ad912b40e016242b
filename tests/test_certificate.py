"""The certified non-singularity test of paper 000 (Proposition 4, Remark 5; docs/paper000.md §1.6):
proven lower bounds that bracket the reference values and refuse a singular polytope."""

import numpy as np
import pytest
from pbvs_harness import DEG, RPY, XYZ

from controllers import (
    PBVSMFPT,
    certify_nonsingularity,
    min_norm_point,
    nonsingularity,
    pbvs_polytope,
)
from controllers.pbvs_polytope import (
    _box_constraints,
    _cell_bound,
    _gnomonic,
    _mu0_cell_bound,
    _mu0_lower,
    _rotation_vertices,
    pbvs_factors,
)

SINGULAR = (1 * DEG, 66.95 * DEG)  # docs/paper000.md §1.6: singular from about 66.94 deg


def _distances(V: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """``dist(0, conv{V_k^T z})`` for every row ``z`` of ``directions``."""
    return np.array([np.linalg.norm(min_norm_point(z @ V)) for z in directions])


def _unit(rng: np.random.Generator, n: int, size: int) -> np.ndarray:
    z = rng.normal(size=(size, n))
    return z / np.linalg.norm(z, axis=1, keepdims=True)


@pytest.mark.parametrize(
    ("high_deg", "v0"),
    [
        (30, 0.72648),
        (45, 0.42685),
        (60, 0.11767),
        pytest.param(62, 0.0828, marks=pytest.mark.slow),
        pytest.param(66, 0.0153, marks=pytest.mark.slow),
    ],
)
def test_v0_certificate_brackets_the_reference_within_ten_percent(high_deg, v0):
    c = certify_nonsingularity((1 * DEG, high_deg * DEG))
    assert c.v0_lower <= v0 <= c.v0_upper + 1e-4  # the reference is rounded to its digits
    assert c.v0_lower >= 0.9 * v0
    assert c.mu0_lower is None and c.mu0_upper is None


def test_the_singular_bounds_are_refused():
    """(1 deg, 66.95 deg): sampling alone reported v0 = 2.5e-5 and accepted these bounds."""
    assert certify_nonsingularity(SINGULAR).v0_lower == 0.0
    with pytest.raises(ValueError, match=r"could not certify\s+v0"):
        PBVSMFPT(SINGULAR, XYZ["XYZ-a"])


def test_lower_bounds_hold_on_dense_random_directions():
    rng = np.random.default_rng(5)
    c = certify_nonsingularity(RPY["RPY-c"], XYZ["XYZ-a"])
    R = _rotation_vertices(RPY["RPY-c"])
    assert _distances(R, _unit(rng, 3, 3000)).min() >= c.v0_lower
    M = pbvs_polytope(RPY["RPY-c"], XYZ["XYZ-a"])
    assert _distances(M, _unit(rng, 6, 1000)).min() >= c.mu0_lower


@pytest.mark.parametrize("n", [3, 6])
def test_a_cell_bound_is_below_every_direction_of_its_cone(n):
    """The branch-and-bound lemma: every direction in the cone of the cell's unit vertices has
    at least the cell's bound (checked on small random cells around random centres)."""
    rng = np.random.default_rng(n)
    V = _rotation_vertices(RPY["RPY-b"]) if n == 3 else pbvs_polytope(RPY["RPY-b"], XYZ["XYZ-a"])
    for centre in _unit(rng, n, 4):
        cell = centre + 0.1 * rng.normal(size=(n, n))
        cell /= np.linalg.norm(cell, axis=1, keepdims=True)
        bound = _cell_bound(V, cell)
        inside = rng.dirichlet(np.ones(n), size=300) @ cell
        inside /= np.linalg.norm(inside, axis=1, keepdims=True)
        distances = _distances(V, np.vstack([cell, inside]))
        assert 0.0 < bound <= distances.min()
        assert bound >= 0.5 * distances.min()  # not vacuous on a small cell


def test_the_guaranteed_rate_uses_the_certified_mu0():
    policy = PBVSMFPT(RPY["RPY-a"], XYZ["XYZ-a"], eta=0.5)
    assert "certificate" not in vars(policy)  # the mu0 search waits for its first use
    lower = certify_nonsingularity(RPY["RPY-a"], XYZ["XYZ-a"]).mu0_lower
    assert policy.guaranteed_rate == 0.5 * lower**2
    assert policy.v0 == certify_nonsingularity(RPY["RPY-a"]).v0_lower
    euler = PBVSMFPT(RPY["RPY-a"], XYZ["XYZ-a"], error_coordinates="euler")
    assert euler.guaranteed_rate is None  # Eq. (34) holds at the goal only


def test_the_box_constraints_describe_the_cone_of_the_box_exactly():
    """docs/paper000.md §1.6: ``y^T C_a y >= 0`` for all five ``a`` iff ``y`` or ``-y`` is in
    the cone over the box of the face."""
    rng = np.random.default_rng(3)
    lo, hi = np.array([-1.0, -0.5, 0.0, 0.2, -0.3]), np.array([-0.5, 0.5, 0.1, 1.0, 0.9])
    C = _box_constraints(2, lo, hi)
    inside = np.insert(lo + rng.random((500, 5)) * (hi - lo), 2, 1.0, axis=1)
    inside *= rng.choice((-2.0, 0.5), size=(500, 1))
    assert np.all(np.einsum("na,cab,nb->nc", inside, C, inside) >= -1e-12)
    outside = rng.normal(size=(2000, 6))
    x = np.delete(outside, 2, axis=1) / outside[:, 2:3]
    outside = outside[np.any((x < lo) | (x > hi), axis=1)]
    assert np.all(np.min(np.einsum("na,cab,nb->nc", outside, C, outside), axis=1) < 0.0)


@pytest.mark.parametrize("rpy_xyz", [("RPY-b", "XYZ-a"), ("RPY-c", "XYZ-b")])
def test_a_mu0_cell_bound_is_below_every_direction_of_its_box(rpy_xyz):
    """The S-procedure cell bound of docs/paper000.md §1.6 on a whole cube face and on random
    boxes (each search started from the previous box's map): the separating direction ``u =
    K y`` itself keeps ``u.M_j^T y >= bound |u|`` at the corners and at random directions (so
    the distance is at least the bound), and the bound is within 5 % of the smallest distance
    sampled on boxes of width <= 0.5."""
    rng = np.random.default_rng(11)
    M = pbvs_polytope(RPY[rpy_xyz[0]], XYZ[rpy_xyz[1]])
    K = None
    for width in (2.0, 0.5, 0.05):
        face = int(rng.integers(0, 6))
        lo = rng.uniform(-1.0, 1.0 - width, size=5) if width < 2.0 else -np.ones(5)
        hi = lo + width * (rng.uniform(0.5, 1.0, size=5) if width < 2.0 else 1.0)
        bound, value, K = _mu0_cell_bound(M, face, lo, hi, K)
        corners = np.where(np.indices((2,) * 5).reshape(5, -1).T, hi, lo)
        Y = _gnomonic(face, np.vstack([corners, lo + rng.random((300, 5)) * (hi - lo)]))
        U = Y @ K.T
        separation = np.einsum("na,jab,nb->nj", Y, M, U).min(axis=1) / np.linalg.norm(U, axis=1)
        distances = _distances(M, Y)
        assert 0.0 < bound <= min(separation.min(), distances.min(), value)
        if width <= 0.5:
            assert bound >= 0.95 * distances.min()


def _closed_form(rpy: str, xyz: str) -> float:
    R, t = pbvs_factors(RPY[rpy], XYZ[xyz])[:2]
    return _mu0_lower(R, t, certify_nonsingularity(RPY[rpy]).v0_lower)


@pytest.mark.parametrize(
    ("rpy", "xyz", "mu0"),
    [
        ("RPY-a", "XYZ-a", 0.67500),
        pytest.param("RPY-a", "XYZ-b", 0.48314, marks=pytest.mark.slow),
        pytest.param("RPY-b", "XYZ-a", 0.40780, marks=pytest.mark.slow),
        pytest.param("RPY-b", "XYZ-b", 0.30147, marks=pytest.mark.slow),
        pytest.param("RPY-c", "XYZ-a", 0.10350, marks=pytest.mark.slow),
        pytest.param("RPY-c", "XYZ-b", 0.05936, marks=pytest.mark.slow),
    ],
)
def test_mu0_certificate_brackets_the_reference_within_two_percent(rpy, xyz, mu0):
    """docs/paper000.md §1.6, "Certified bounds": the branch and bound proves at least 98 % of
    the reference for every bound set, beyond the closed form."""
    c = certify_nonsingularity(RPY[rpy], XYZ[xyz])
    assert c.mu0_lower <= mu0 <= c.mu0_upper + 1e-5
    # the search stops at 98 % of its own attained upper bound, which matches the reference
    # to the reference's 5 digits: compare with the smaller of the two
    assert c.mu0_lower >= 0.98 * min(mu0, c.mu0_upper)
    assert c.mu0_lower > _closed_form(rpy, xyz)


@pytest.mark.slow
def test_the_branch_and_bound_mu0_holds_on_dense_random_directions():
    rng = np.random.default_rng(6)
    c = certify_nonsingularity(RPY["RPY-c"], XYZ["XYZ-b"])
    M = pbvs_polytope(RPY["RPY-c"], XYZ["XYZ-b"])
    assert _distances(M, _unit(rng, 6, 2000)).min() >= c.mu0_lower


GOOD_RPY = (0.017, 0.785)
GOOD_XYZ = (0.0, 0.1)


@pytest.mark.parametrize(
    ("rpy", "xyz", "error", "name"),
    [
        # translation bounds far beyond an arm's reach: numpy's LinAlgError before issue 22
        (GOOD_RPY, (0.0, 1e300), ValueError, "xyz_bounds"),
        (GOOD_RPY, (-2.0, 0.1), ValueError, "xyz_bounds"),  # the limit itself is outside
        # booleans are not bounds (np.asarray(..., float) made them 0.0 and 1.0)
        ((False, True), GOOD_XYZ, TypeError, "rpy_bounds"),
        (GOOD_RPY, (False, True), TypeError, "xyz_bounds"),
        (np.array([[False, True]] * 3), GOOD_XYZ, TypeError, "rpy_bounds"),
        ("ab", GOOD_XYZ, TypeError, "rpy_bounds"),
        (GOOD_RPY, ("0", "1"), TypeError, "xyz_bounds"),
        (GOOD_RPY, [[0.0, 0.1], [0.0]], ValueError, "xyz_bounds"),  # ragged
    ],
)
def test_every_public_function_validates_its_bounds_alike(rpy, xyz, error, name):
    """One validator (controllers.validate.bounds) for the math functions and PBVSMFPT."""
    calls = [
        lambda: certify_nonsingularity(rpy, xyz),
        lambda: pbvs_polytope(rpy, xyz),
        lambda: pbvs_factors(rpy, xyz),
        lambda: nonsingularity(rpy, xyz),
        lambda: PBVSMFPT(rpy, xyz),
    ]
    if name == "rpy_bounds":
        calls += [lambda: certify_nonsingularity(rpy), lambda: nonsingularity(rpy)]
    for call in calls:
        with pytest.raises(error, match=name):
            call()


def test_translation_bounds_just_inside_the_limit_are_accepted():
    vertices = pbvs_polytope(GOOD_RPY, (-1.999, 1.999))
    assert vertices.shape == (512, 6, 6) and np.all(np.isfinite(vertices))
