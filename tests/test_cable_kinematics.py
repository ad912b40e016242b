"""Kinematics of the cable robot of paper 001: docs/paper001.md §2.7 tests 1-4 and the validity
checks."""

import numpy as np
import pytest

from controllers.cable import SIGMA_EQ12
from vsenvs.envs.cable_robot import P0, PT
from vsenvs.robots.cable import (
    PAPER_MOTORS,
    check_motor_frame,
    det_inverse_jacobian,
    edge_distances,
    jacobian,
    jacobian_closed_form,
    lengths,
    position,
    realisable,
    region_exit,
    region_violation,
    rest_position,
    tensions,
)


def interior_points(n: int, seed: int = 0, motors: np.ndarray = PAPER_MOTORS) -> np.ndarray:
    """``n`` points with projection strictly inside the triangle and z in [0.05, 0.60] m."""
    rng = np.random.default_rng(seed)
    bary = rng.dirichlet(np.ones(3), size=n)
    bary = 0.98 * bary + 0.02 / 3  # keep off the edges themselves
    xy = bary @ motors[:, :2]
    return np.column_stack([xy, rng.uniform(0.05, 0.60, n)])


def test_position_inverts_lengths() -> None:
    for p in interior_points(500):
        np.testing.assert_allclose(position(lengths(p, PAPER_MOTORS), PAPER_MOTORS), p, atol=1e-12)


def test_jacobian_matches_closed_form_and_finite_differences() -> None:
    h = 1e-6
    for p in interior_points(200, seed=1):
        J = jacobian(p, PAPER_MOTORS)
        np.testing.assert_allclose(jacobian_closed_form(p, PAPER_MOTORS), J, atol=1e-12)
        l0 = lengths(p, PAPER_MOTORS)
        fd = np.column_stack(
            [
                (position(l0 + h * d, PAPER_MOTORS) - position(l0 - h * d, PAPER_MOTORS)) / (2 * h)
                for d in np.eye(3)
            ]
        )
        np.testing.assert_allclose(fd, J, atol=1e-7)


def test_det_inverse_jacobian_formula() -> None:
    for p in interior_points(200, seed=2):
        exact = np.linalg.det(np.linalg.inv(jacobian(p, PAPER_MOTORS)))
        assert det_inverse_jacobian(p, PAPER_MOTORS) == pytest.approx(exact, rel=1e-10)


def test_sign_pattern_holds_inside_the_region() -> None:
    """Eq. (12) on the closed form and on ``N^{-1} diag(l)``, whose ``J_23`` is 0 to round-off."""
    for p in interior_points(1000, seed=3):
        J = jacobian_closed_form(p, PAPER_MOTORS)
        assert J[1, 2] == 0.0
        np.testing.assert_array_equal(np.sign(J), SIGMA_EQ12)
        numeric = jacobian(p, PAPER_MOTORS)
        assert abs(numeric[1, 2]) < 1e-14
        numeric[1, 2] = 0.0
        np.testing.assert_array_equal(np.sign(numeric), SIGMA_EQ12)


def _frame(**changes: float) -> np.ndarray:
    M = PAPER_MOTORS.copy()
    for name, value in changes.items():
        M["ABC".index(name[1]), "xyz".index(name[0])] = value
    return M


def _beyond(edge: str, by: float = 0.02, z: float = 0.3) -> np.ndarray:
    """A point ``by`` m beyond the midpoint of an edge of the paper's triangle."""
    a, b = (PAPER_MOTORS["ABC".index(name), :2] for name in edge)
    normal = np.array([b[1] - a[1], a[0] - b[0]]) / np.linalg.norm(b - a)
    if normal @ (PAPER_MOTORS[:, :2].mean(axis=0) - a) > 0:
        normal = -normal
    return np.append(0.5 * (a + b) + by * normal, z)


CENTROID = np.append(PAPER_MOTORS[:, :2].mean(axis=0), 0.3)


@pytest.mark.parametrize(
    ("motors", "p", "flipped"),
    [
        (PAPER_MOTORS, _beyond("AB"), [(2, 2)]),
        (PAPER_MOTORS, _beyond("BC"), [(2, 0)]),
        (PAPER_MOTORS, _beyond("AC"), [(2, 1)]),
        (PAPER_MOTORS, np.append(CENTROID[:2], 0.8), [(2, 0), (2, 1), (2, 2)]),
        (_frame(yC=-0.1), None, [(0, 0)]),
        (_frame(yC=0.8), None, [(0, 1)]),
        (_frame(xC=1.5), None, [(0, 0), (0, 1), (0, 2)]),
    ],
    ids=["beyond-AB", "beyond-BC", "beyond-AC", "above-motors", "yB>yC", "yC>yA", "xC>xA"],
)
def test_each_broken_assumption_flips_its_entries(motors, p, flipped) -> None:
    """docs/paper001.md §2.3's table: exactly the listed entries change sign."""
    if p is None:
        p = np.append(motors[:, :2].mean(axis=0), 0.3)
    J = jacobian_closed_form(p, motors)
    np.testing.assert_allclose(J, jacobian(p, motors), atol=1e-12)
    differs = np.argwhere(np.sign(J) != SIGMA_EQ12)
    assert sorted(map(tuple, differs)) == flipped


@pytest.mark.parametrize("change", [{"xA": 0.9}, {"zB": 0.7}])
def test_remark_1_j23_nonzero_without_ab_parallel_to_y(change) -> None:
    M = _frame(**change)
    assert abs(jacobian(CENTROID, M)[1, 2]) > 1e-3
    with pytest.raises(ValueError, match="x_A = x_B|equal heights"):
        jacobian_closed_form(CENTROID, M)


def test_edge_distances_are_the_signed_distances_to_the_lines() -> None:
    """Against the line through the two motors of each edge, by its unit normal (any frame)."""
    rng = np.random.default_rng(7)
    for motors in [PAPER_MOTORS, *(_frame(xC=x, yC=y) for x, y in rng.uniform(-0.2, 0.5, (5, 2)))]:
        for p in rng.uniform(-0.5, 1.5, (50, 3)):
            d = edge_distances(p, motors)
            for i in range(3):
                a, b, opposite = (motors[(i + k) % 3, :2] for k in (1, 2, 0))
                normal = np.array([a[1] - b[1], b[0] - a[0]]) / np.linalg.norm(b - a)
                normal *= np.sign(normal @ (opposite - a))  # pointing into the triangle
                assert d[i] == pytest.approx(normal @ (p[:2] - a), abs=1e-12)


def test_plant_region_checks_match_the_pure_functions() -> None:
    """The plant's per-frame checks (set once at set_motors) name what region_exit names."""
    from vsenvs.envs.cable_robot import CableRobotEnv

    env = CableRobotEnv(motors="random", p_start="random", p_ref="random")
    rng = np.random.default_rng(8)
    for seed in range(5):
        env.reset(seed=seed)
        plant, motors = env.plant, env.plant.motors
        for p in rng.uniform([-0.2, -0.2, 0.05], [1.1, 0.9, 0.9], (40, 3)):
            env.sim.data.qpos[plant._qpos] = p
            env.sim.model.tendon_range[plant._cables, 1] = lengths(p, motors)
            got, want = plant.violation(), region_exit(p, motors)
            if want is None:
                assert got is None
            else:
                assert got == want._replace(reason=f"ball {want.reason}")


def test_tensions_positive_inside_negative_beyond_an_edge() -> None:
    for p in interior_points(500, seed=4):
        assert np.all(tensions(p, PAPER_MOTORS) > 0.0)
        assert region_violation(p, PAPER_MOTORS) is None
    for edge, opposite in [("BC", 0), ("AC", 1), ("AB", 2)]:
        p = _beyond(edge)
        tau = tensions(p, PAPER_MOTORS)
        assert tau[opposite] < 0.0 and np.delete(tau, opposite).min() > 0.0
        assert "triangle" in region_violation(p, PAPER_MOTORS)
        assert edge_distances(p, PAPER_MOTORS)[opposite] == pytest.approx(-0.02)
    assert "above the motors" in region_violation(np.append(CENTROID[:2], 0.7), PAPER_MOTORS)


def test_region_exit_names_the_edge_and_the_cable_that_would_push() -> None:
    for edge, name, cable in [("BC", "BC", "A"), ("AC", "CA", "B"), ("AB", "AB", "C")]:
        p = _beyond(edge)
        exit_ = region_exit(p, PAPER_MOTORS)
        assert (exit_.edge, exit_.cable) == (name, cable)
        assert tensions(p, PAPER_MOTORS)["ABC".index(cable)] < 0.0
        assert exit_.reason == region_violation(p, PAPER_MOTORS)
    above = region_exit(np.append(CENTROID[:2], 0.7), PAPER_MOTORS)
    assert (above.edge, above.cable) == ("above the motors", "")
    assert region_exit(CENTROID, PAPER_MOTORS) is None


def test_rest_position_is_the_trilateration_inside_and_slackens_a_long_cable() -> None:
    for p in interior_points(200, seed=6):
        rest, taut = rest_position(lengths(p, PAPER_MOTORS), PAPER_MOTORS)
        np.testing.assert_allclose(rest, p, atol=1e-12)
        assert taut.all()
    for i, edge in enumerate(("BC", "CA", "AB")):
        l = lengths(CENTROID, PAPER_MOTORS)
        l[i] += 0.3  # cable i far too long: the ball hangs from the other two, on their edge
        rest, taut = rest_position(l, PAPER_MOTORS)
        assert list(taut) == [j != i for j in range(3)]
        assert edge_distances(rest, PAPER_MOTORS)[i] == pytest.approx(0.0, abs=1e-12)
        assert region_exit(rest, PAPER_MOTORS).edge == edge
        # no lower point keeps every cable within its length (checked on a cloud around it)
        cloud = rest + np.random.default_rng(i).normal(scale=0.02, size=(2000, 3))
        within = np.all(np.linalg.norm(cloud[:, None] - PAPER_MOTORS, axis=2) <= l, axis=1)
        assert np.all(cloud[within, 2] >= rest[2] - 1e-12)
    assert rest_position(lengths(P0, PAPER_MOTORS) * [0.3, 1.0, 1.0], PAPER_MOTORS) is None


def test_statics_is_the_third_row_of_the_jacobian() -> None:
    """Virtual work: a unit weight pulls each cable with ``tau_i = -dz/dl_i``."""
    for p in interior_points(50, seed=5):
        np.testing.assert_allclose(tensions(p, PAPER_MOTORS), -jacobian(p, PAPER_MOTORS)[2])


def test_paper_points_and_margins() -> None:
    """P_T is 1.29 cm inside edge AC (docs/paper001.md §2.4), P_0 12.75 cm from its nearest edge."""
    assert edge_distances(PT, PAPER_MOTORS).min() == pytest.approx(0.0129, abs=1e-4)
    assert edge_distances(P0, PAPER_MOTORS).min() == pytest.approx(0.1275, abs=1e-4)
    assert region_violation(PT, PAPER_MOTORS, margin=0.01) is None
    assert region_violation(PT, PAPER_MOTORS, margin=0.02) is not None


def test_unrealisable_lengths_are_refused() -> None:
    l = lengths(P0, PAPER_MOTORS)
    assert realisable(l, PAPER_MOTORS)
    short = l * np.array([0.5, 1.0, 1.0])  # A's sphere no longer reaches the other two
    assert not realisable(short, PAPER_MOTORS)
    with pytest.raises(ValueError, match="not realisable"):
        position(short, PAPER_MOTORS)


@pytest.mark.parametrize(
    ("change", "name"),
    [
        ({"zC": 0.7}, "equal heights"),
        ({"xB": 0.8}, "x_A = x_B"),
        ({"yC": -0.1}, "y_B < y_C"),
        ({"yC": 0.8}, "y_C < y_A"),
        ({"xC": 1.5}, "x_C < x_A"),
    ],
)
def test_motor_frame_check_names_the_broken_assumption(change, name) -> None:
    np.testing.assert_array_equal(check_motor_frame(PAPER_MOTORS), PAPER_MOTORS)
    with pytest.raises(ValueError, match=name):
        check_motor_frame(_frame(**change))


@pytest.mark.parametrize(
    "bad", [np.zeros(2), np.array([0.5, np.nan, 0.3]), np.array([np.inf, 0.2, 0.3])]
)
def test_bad_points_raise(bad) -> None:
    with pytest.raises(ValueError, match="finite"):
        lengths(bad, PAPER_MOTORS)
    with pytest.raises(ValueError, match="motors"):
        lengths(P0, PAPER_MOTORS[:2])
