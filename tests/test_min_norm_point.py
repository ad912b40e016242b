"""The exact min-norm point (docs/conventions.md §0): certificate, agreement with piqp, degenerate
inputs."""

import numpy as np
import pytest

from controllers import certificate, min_norm_point, min_norm_point_qp, omega, pbvs_factors

DEG = np.pi / 180.0


def _instances(n_instances: int, seed: int = 3):
    """Random clouds of several sizes and dimensions, some far from the origin, some around it,
    plus PBVS problems (512 points in R^6)."""
    rng = np.random.default_rng(seed)
    factors = pbvs_factors((1 * DEG, 45 * DEG), (0.001, 0.1))
    for k in range(n_instances):
        if k % 4 == 3:
            yield omega(factors, rng.normal(size=6) * rng.uniform(0.05, 1.0))
            continue
        n = int(rng.choice([1, 2, 3, 7, 30, 200]))
        d = int(rng.choice([1, 2, 3, 6, 10]))
        shift = rng.normal(size=d) * rng.uniform(0.0, 3.0)
        yield rng.normal(size=(n, d)) * rng.uniform(0.1, 1.0) + shift


def test_agrees_with_piqp_and_certificate_holds():
    """Issue 2 acceptance 2: >= 200 instances, objective within 1e-8 of piqp (lifted form,
    tight tolerances), both certificate parts <= 1e-12 in absolute terms (measured 3e-14)."""
    worst_objective, worst_certificate, shapes = 0.0, 0.0, []
    for P in _instances(240):
        w, xi = min_norm_point(P, return_weights=True)
        worst_certificate = max(worst_certificate, *certificate(P, w, xi))
        w_qp, _ = min_norm_point_qp(P, "piqp", form="lifted")
        worst_objective = max(worst_objective, abs(w @ w - w_qp @ w_qp))
        assert w @ w <= w_qp @ w_qp + 1e-8  # the exact answer is never worse
        shapes.append(P.shape)
    assert len(shapes) >= 200 and len(set(shapes)) >= 20  # several sizes and dimensions
    assert worst_objective <= 1e-8
    assert worst_certificate <= 1e-12


def test_dense_form_agrees():
    rng = np.random.default_rng(5)
    for _ in range(10):
        P = rng.normal(size=(40, 4)) + rng.normal(size=4)
        w = min_norm_point(P)
        w_qp, xi = min_norm_point_qp(P, "piqp", form="dense")
        assert abs(w @ w - w_qp @ w_qp) <= 1e-8
        assert np.allclose(xi @ P, w_qp)


@pytest.mark.parametrize(
    ("points", "expected"),
    [
        ([[2.0, 1.0]], [2.0, 1.0]),  # one point
        ([[1.0, -1.0], [1.0, 1.0]], [1.0, 0.0]),  # a segment, interior optimum
        ([[1.0, -1.0], [1.0, 1.0], [1.0, 1.0], [1.0, -1.0]], [1.0, 0.0]),  # duplicates
        ([[1.0, 2.0], [1.0, 3.0], [1.0, 5.0]], [1.0, 2.0]),  # collinear, vertex optimum
        ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [1 / 3, 1 / 3, 1 / 3]),  # simplex
        ([[-1.0, -1.0], [1.0, -1.0], [0.0, 2.0], [0.0, 0.5]], [0.0, 0.0]),  # origin inside
        ([[-1.0, 0.0], [1.0, 0.0], [3.0, 0.0]], [0.0, 0.0]),  # origin on a dependent segment
        ([[0.0, 0.0], [0.0, 0.0]], [0.0, 0.0]),  # all zero
        ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [2.0, 2.0, 0.0]], [0.5, 0.5, 0.0]),
    ],
)
def test_degenerate_inputs(points, expected):
    P = np.array(points)
    w, xi = min_norm_point(P, return_weights=True)
    assert np.allclose(w, expected, atol=1e-12)
    membership, gap = certificate(P, w, xi)
    assert membership <= 1e-12 and gap <= 1e-12


def test_affinely_dependent_cloud_in_a_plane():
    rng = np.random.default_rng(11)
    basis = np.linalg.qr(rng.normal(size=(5, 2)))[0]  # a 2-D plane in R^5
    P = (rng.normal(size=(60, 2)) + [3.0, -1.0]) @ basis.T
    w, xi = min_norm_point(P, return_weights=True)
    w_qp, _ = min_norm_point_qp(P, "piqp")
    assert abs(w @ w - w_qp @ w_qp) <= 1e-8
    assert max(certificate(P, w, xi)) <= 1e-12


def test_warm_start_changes_nothing_but_the_path():
    rng = np.random.default_rng(2)
    factors = pbvs_factors((1 * DEG, 60 * DEG), (0.001, 0.1))
    for _ in range(30):
        P = omega(factors, rng.normal(size=6))
        w = min_norm_point(P)
        for start in ([0], rng.choice(512, size=5, replace=False), np.arange(512)):
            assert np.allclose(min_norm_point(P, start=start), w, atol=1e-12)
        support = np.flatnonzero(min_norm_point(P, return_weights=True)[1])
        assert np.allclose(min_norm_point(P, start=support), w, atol=1e-14)


def test_certificate_rejects_wrong_candidates():
    P = np.array([[1.0, -1.0], [1.0, 1.0], [2.0, 0.0]])
    xi = np.array([0.5, 0.5, 0.0])
    assert max(certificate(P, np.array([1.0, 0.0]), xi)) <= 1e-15
    # a shrunken point passes the separation test but is not in the hull
    membership, gap = certificate(P, np.array([0.5, 0.0]), xi)
    assert gap <= 0.0 and membership > 0.1
    # a member of the hull that is not the nearest point fails the separation test
    membership, gap = certificate(P, np.array([1.0, 0.5]), np.array([0.25, 0.75, 0.0]))
    assert membership <= 1e-15 and gap > 0.1
    # negative or non-normalised weights are not a convex combination
    assert certificate(P, np.array([1.0, 0.0]), np.array([1.5, 0.5, -1.0]))[0] > 0.5


@pytest.mark.parametrize(
    "points", [np.zeros((0, 3)), np.zeros(3), np.zeros((2, 2, 2)), [[1.0, np.nan]], [[np.inf]]]
)
def test_bad_points_raise(points):
    with pytest.raises(ValueError, match="points"):
        min_norm_point(points)


def test_bad_arguments_raise():
    P = np.eye(3)
    with pytest.raises(ValueError, match="start"):
        min_norm_point(P, start=[3])
    with pytest.raises(ValueError, match="solver"):
        min_norm_point_qp(P, "no-such-solver")
    with pytest.raises(ValueError, match="form"):
        min_norm_point_qp(P, "piqp", form="sparse")
    with pytest.raises(ValueError, match="expected"):
        certificate(P, np.zeros(2), np.zeros(3))


@pytest.mark.parametrize("exponent", [-300, -250, -200, -154, -100, 0, 100, 154, 200, 250, 300])
def test_answer_is_scale_equivariant_over_the_whole_float_range(exponent):
    """``w*(c P) = c w*(P)`` for c = 1e-300..1e300: squared norms of such points under- or
    overflow, so without the rescaling 1e-200 gave relative error 1.0 and 1e200 "NaN or inf"."""
    scale = 10.0**exponent
    for P in _instances(12, seed=5):
        w, xi = min_norm_point(P, return_weights=True)
        w_scaled, xi_scaled = min_norm_point(P * scale, return_weights=True)
        assert np.abs(w_scaled / scale - w).max() <= 1e-12 * np.abs(P).max()
        np.testing.assert_allclose(xi_scaled, xi, atol=1e-12)


def test_power_of_two_scaling_is_exact():
    """Scaling by 2^k changes no rounding: the answer is exactly 2^k times the unscaled one."""
    for P in _instances(12, seed=6):
        w = min_norm_point(P)
        for k in (-1000, -500, 500, 1000):
            np.testing.assert_array_equal(min_norm_point(np.ldexp(P, k)), np.ldexp(w, k))


def test_an_entering_point_with_a_weight_below_the_tolerance_is_not_a_crash():
    """Eight PBVS-like points (issue 12, reduced from a 3072-point cloud: the points Wolfe's
    path visits and the largest one, which sets the tolerances). The last point to enter got
    an affine weight of 7e-15, positive but below the weight tolerance, and no corral point
    blocked the minor cycle: it raised "zero-size array to reduction operation minimum"."""
    a, b, c = 8.6589350392075404e-01, 1.4959520526013315e-01, 1.2408935039207540e00
    P = np.array(
        [
            [0.038288482847359993, 0.047944296189141811, -0.061647939626439649,
             -0.082643754680728806, -0.13041622589010859, 0.16999144485720633],
            [0.0, 0.0, 0.0, a, b, -c],
            [-a, -b, c, 1.3904887091808872e-03, -2.1067870078415080e-03, 7.1629829866062084e-04],
            [0.0, 0.0, 0.0, -0.99969541350954794, -9.0307433190960993e-03, 8.4202876851731095e-03],
            [0.0, 0.0, 0.0, 0.86602540378443860, -0.017449748351250485, 0.99969541350954794],
            [0.0, 0.0, 0.0, -0.49992384757819575, -1.6157792752880473, 0.11576162414605773],
            [-a, -b, c, 0.016200414029934069, -0.21067870078415082, -0.014093627022092561],
            [0.0, 0.0, 0.0, -0.99969541350954794, -1.6157792752880473, 0.11576162414605773],
        ]
    )  # fmt: skip
    w, xi = min_norm_point(P, return_weights=True)
    assert max(certificate(P, w, xi)) <= 1e-12
    w_qp, _ = min_norm_point_qp(P, "piqp")
    assert w @ w <= w_qp @ w_qp + 1e-12


def _near_and_far(rng: np.random.Generator, s: float) -> tuple[np.ndarray, np.ndarray]:
    """A random cloud ``C`` (``|w_C| >= 0.5``) scaled by ``s <= 1`` beside far points (size
    about 10) all beyond the hyperplane ``{p : p . u = |w_C|}``, ``u = w_C / |w_C|``: the
    min-norm point of the union is ``s w_C``."""
    d = int(rng.choice([2, 3, 6]))
    w_C = np.zeros(d)
    while np.linalg.norm(w_C) < 0.5:  # the origin is not in (or next to) conv C
        C = rng.normal(size=(int(rng.choice([2, 3, 7, 30])), d)) + 3.0 * rng.normal(size=d)
        w_C = min_norm_point(C)
    u = w_C / np.linalg.norm(w_C)
    far = 10.0 * u + 5.0 * rng.normal(size=(20, d))
    far += np.maximum(0.0, 1.0 + np.linalg.norm(w_C) - far @ u)[:, None] * u  # > s |w_C|
    return np.vstack([s * C, far]), s * w_C


@pytest.mark.parametrize("exponent", [0, -4, -8, -12, -16, -50, -100, -150])
def test_points_near_the_origin_are_resolved_beside_far_ones(exponent):
    """Issue 22: the optimality and affine-independence tests were relative to the largest
    point, so [[1, 0], [s, s], [s, -s]] gave (s, s) (relative error 1) for s <= 1e-8 and
    [[1e300, 0], [1e-300, 1e-300]] returned w = 0 with weights [0, 1]. Now the answer is
    accurate relative to its own size wherever the squared norms are normal floats, and w is
    always the weights' combination of the points."""
    rng = np.random.default_rng(40 - exponent)
    s = 10.0**exponent
    for _ in range(20):
        P, expected = _near_and_far(rng, s)
        w, xi = min_norm_point(P, return_weights=True)
        assert np.linalg.norm(w - expected) <= 1e-9 * np.linalg.norm(expected)
        assert np.abs(w - xi @ P).max() <= 1e-14 * np.abs(expected).max()
        assert xi.min() >= 0.0 and abs(xi.sum() - 1.0) <= 1e-14
    for t in (1e-8, 1e-100, 1e-150):
        w = min_norm_point([[1.0, 0.0], [t, t], [t, -t]])
        assert np.allclose(w, [t, 0.0], rtol=1e-12, atol=0.0)


@pytest.mark.parametrize(
    "points",
    [
        [[1e300, 0.0], [1e-300, 1e-300]],  # issue 22: w = 0 while the weights said [0, 1]
        [[1.0, 0.0], [1e-160, 0.0], [2.0, 1.0]],
    ],
)
def test_points_beyond_the_dynamic_range_are_refused(points):
    with pytest.raises(ValueError, match="points: point 1 .* dynamic range"):
        min_norm_point(points)
    # an exact zero is not a tiny point: the answer is the origin
    P = np.array(points)
    P[1] = 0.0
    assert np.array_equal(min_norm_point(P), [0.0, 0.0])


@pytest.mark.parametrize(
    "points",
    [
        [[1.0 + 1.0j, 0.0], [2.0, 1.0]],  # numpy dropped the imaginary part with a warning
        np.array([[1.0, 0.0], [2.0, 1.0]], dtype=complex),
        [[True, False], [False, True]],
        [["1", "0"]],
        "points",
    ],
)
def test_non_real_points_raise_type_error(points):
    with pytest.raises(TypeError, match="points"):
        min_norm_point(points)


@pytest.mark.parametrize(
    ("start", "error"),
    [
        ("a", TypeError),  # failed inside numpy without naming start
        ([0.5], TypeError),  # was truncated to index 0
        ([1.0, 2.0], TypeError),
        ([True], TypeError),
        ([[0, 1]], ValueError),
        ([-1], ValueError),
        ([0, 3], ValueError),
        ([[0], [1, 2]], ValueError),  # ragged
    ],
)
def test_bad_start_raises_naming_start(start, error):
    with pytest.raises(error, match="start"):
        min_norm_point(np.eye(3), start=start)


def test_good_starts_are_accepted():
    P = np.eye(3)
    w = min_norm_point(P)
    for start in ([], (), [2, 0, 2], np.array([1, 2], dtype=np.uint8), range(3)):
        assert np.allclose(min_norm_point(P, start=start), w, atol=1e-15)
