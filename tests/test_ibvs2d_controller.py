"""Classical 2-D IBVS (controllers/ibvs2d.py): Eq. (11) of Chaumette & Hutchinson 2006 against
finite differences, the closed loop on an exact kinematic camera model, the SB3 protocol, and
bad inputs. No simulator: points are projected from camera poses integrated with exp_se3."""

import numpy as np
import pytest

from controllers import IBVS2DClassic, point_interaction_matrix
from controllers.geometry import exp_se3, exp_so3, inverse, pose

T = 0.05  # s, control period of the kinematic loop
SCALE = np.array([0.25, 0.25, 0.25, 0.5, 0.5, 0.5])  # m/s, rad/s per unit action
DEPTHS = ("current", "desired", "mean")
GOAL = np.array([-0.1, -0.1, 0.1, -0.1, 0.1, 0.1, -0.1, 0.12])  # four image points, rank L = 6


def project(T_cw: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalised image points (2n,) interleaved and depths (n,) of world points P (n, 3)."""
    Pc = P @ T_cw[:3, :3].T + T_cw[:3, 3]
    return (Pc[:, :2] / Pc[:, 2:]).ravel(), Pc[:, 2]


def scene(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n world points near the origin and the goal camera pose T^w_c* 0.6 m in front of them."""
    P = np.column_stack([rng.uniform(-0.15, 0.15, (n, 2)), rng.uniform(-0.05, 0.05, n)])
    return P, pose(np.eye(3), [0.0, 0.0, -0.6])


def displaced(T_wg: np.ndarray, rng: np.random.Generator, metres: float, degrees: float):
    """The goal pose moved by ``metres`` along and rotated ``degrees`` about random axes."""
    axis, direction = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
    return T_wg @ pose(exp_so3(np.radians(degrees) * axis), metres * direction)


def obs(s, s_star, Z) -> dict[str, np.ndarray]:
    return {
        "features": np.asarray(s, np.float32),
        "target": np.asarray(s_star, np.float32),
        "depths": np.asarray(Z, np.float32),
    }


# -- the interaction matrix ------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(5))
def test_interaction_matrix_matches_finite_differences(seed):
    """(s(eps) - s(-eps)) / 2 eps == L nu for the camera moved by exp(eps hat(nu))."""
    rng = np.random.default_rng(seed)
    n = 5
    P = np.column_stack([rng.uniform(-0.4, 0.4, (n, 2)), rng.uniform(0.5, 2.0, n)])  # camera frame
    nu = rng.normal(size=6)
    s0, Z0 = project(np.eye(4), P)
    eps = 1e-6
    s_plus = project(inverse(exp_se3(eps * nu)), P)[0]
    s_minus = project(inverse(exp_se3(-eps * nu)), P)[0]
    L = point_interaction_matrix(s0, Z0)
    assert L.shape == (2 * n, 6)
    np.testing.assert_allclose((s_plus - s_minus) / (2 * eps), L @ nu, rtol=1e-6, atol=1e-9)


def test_interaction_matrix_rows_are_eq_11():
    """One point, hand-written Eq. (11): catches a swapped row or column order."""
    x, y, Z = 0.2, -0.3, 1.5
    expected = [
        [-1 / Z, 0.0, x / Z, x * y, -(1 + x * x), y],
        [0.0, -1 / Z, y / Z, 1 + y * y, -x * y, -x],
    ]
    np.testing.assert_allclose(point_interaction_matrix([x, y], [Z]), expected, rtol=1e-15)


# -- closed loop on the exact kinematic model --------------------------------------------------


def servo(policy, P, T_wg, T_wc, steps):
    """Run the loop: twist from predict x action_scale held for T via exp_se3; errors |e_k|."""
    s_star, _ = project(inverse(T_wg), P)
    errors = []
    for _ in range(steps):
        s, Z = project(inverse(T_wc), P)
        errors.append(float(np.linalg.norm(s - s_star)))
        action, state = policy.predict(obs(s, s_star, Z))
        assert state is None and action.shape == (6,) and np.max(np.abs(action)) <= 1.0
        T_wc = T_wc @ exp_se3(T * action * policy.action_scale)
    return np.array(errors)


@pytest.mark.parametrize("depth", DEPTHS)
@pytest.mark.parametrize("seed", range(4))
def test_closed_loop_converges_from_displaced_starts(depth, seed):
    rng = np.random.default_rng(100 + seed)
    n = 4 + seed % 3
    P, T_wg = scene(rng, n)
    Z_star = project(inverse(T_wg), P)[1]
    policy = IBVS2DClassic(n, gain=1.0, depth=depth, target_depths=Z_star, action_scale=SCALE)
    errors = servo(policy, P, T_wg, displaced(T_wg, rng, 0.10, 10.0), steps=300)
    assert errors[0] > 0.05
    assert errors[-1] < 1e-4


@pytest.mark.parametrize("seed", range(3))
def test_current_law_decreases_the_error_monotonically(seed):
    """With L(s, Z) and exact depths, de/dt = -lambda L L^+ e: |e_k| falls every step, at about
    the rate 1 - lambda T for small lambda T."""
    rng = np.random.default_rng(200 + seed)
    P, T_wg = scene(rng, 6)
    gain = 0.5
    policy = IBVS2DClassic(6, gain=gain, action_scale=SCALE)
    errors = servo(policy, P, T_wg, displaced(T_wg, rng, 0.10, 10.0), steps=200)
    ratios = errors[1:] / errors[:-1]
    assert np.all(ratios < 1.0)
    assert np.all(ratios < 1.0 - 0.5 * gain * T)


def test_laws_use_the_depths_they_name():
    """current ignores target_depths, desired ignores the observed depths, mean averages."""
    rng = np.random.default_rng(3)
    s, s_star = rng.uniform(-0.3, 0.3, (2, 8))
    Z, Z_star = rng.uniform(0.5, 1.5, (2, 4))
    o = {"features": s, "target": s_star, "depths": Z}
    laws = {d: IBVS2DClassic(4, 0.7, d, Z_star) for d in DEPTHS}
    e = s - s_star
    L, L_star = point_interaction_matrix(s, Z), point_interaction_matrix(s_star, Z_star)
    expected = {"current": L, "desired": L_star, "mean": 0.5 * (L + L_star)}
    for d, law in laws.items():
        nu, _ = law.command(o, None)
        np.testing.assert_allclose(nu, -0.7 * np.linalg.pinv(expected[d]) @ e, rtol=1e-12)
    other = IBVS2DClassic(4, 0.7, "current", Z_star * 2.0).command(o, None)[0]
    np.testing.assert_array_equal(other, laws["current"].command(o, None)[0])
    moved = dict(o, depths=Z * 3.0)
    np.testing.assert_array_equal(
        laws["desired"].command(moved, None)[0], laws["desired"].command(o, None)[0]
    )
    assert not np.allclose(laws["mean"].command(moved, None)[0], laws["mean"].command(o, None)[0])


# -- SB3 protocol ------------------------------------------------------------------------------


def test_batched_predict_equals_single_and_saturation_keeps_direction():
    rng = np.random.default_rng(4)
    n, n_envs = 5, 3
    batch = obs(
        rng.uniform(-0.3, 0.3, (n_envs, 2 * n)),
        rng.uniform(-0.3, 0.3, (n_envs, 2 * n)),
        rng.uniform(0.5, 1.5, (n_envs, n)),
    )
    policy = IBVS2DClassic(n, gain=5.0, depth="mean", target_depths=np.ones(n), action_scale=SCALE)
    actions, state = policy.predict(batch, episode_start=np.array([True, False, True]))
    assert actions.shape == (n_envs, 6) and actions.dtype == np.float32 and state is None
    for i in range(n_envs):
        single, single_state = policy.predict({k: v[i] for k, v in batch.items()})
        assert single_state is None
        np.testing.assert_array_equal(actions[i], single)
        physical = policy.command({k: v[i] for k, v in batch.items()}, None)[0] / SCALE
        assert np.isclose(np.max(np.abs(single)), 1.0)  # gain 5 saturates these errors
        np.testing.assert_allclose(single, physical / np.max(np.abs(physical)), rtol=1e-6)
    again, _ = policy.predict(batch, state=None, episode_start=np.ones(n_envs, bool))
    np.testing.assert_array_equal(again, actions)


class FakeEnv:
    """The public attributes IBVS2DClassic.from_env reads (vsenvs/IBVS2DArm-v1's contract)."""

    def __init__(self, n_points=4, with_depths=True):
        self.action_scale = SCALE.copy()
        self.n_points = n_points
        if with_depths:
            self.target_depths = np.linspace(0.5, 0.8, n_points)

    @property
    def unwrapped(self):
        return self


def test_from_env_reads_the_public_attributes():
    env = FakeEnv(5)
    policy = IBVS2DClassic.from_env(env, gain=0.8, depth="desired")
    assert policy.n_points == 5 and policy.gain == 0.8 and policy.depth == "desired"
    np.testing.assert_array_equal(policy.action_scale, SCALE)
    np.testing.assert_array_equal(policy.target_depths, env.target_depths)
    assert policy.observation_shape == {"features": (10,), "target": (10,), "depths": (5,)}
    assert IBVS2DClassic.from_env(FakeEnv(4, with_depths=False)).target_depths is None
    with pytest.raises(ValueError, match="target_depths"):
        IBVS2DClassic.from_env(FakeEnv(4, with_depths=False), depth="mean")
    with pytest.raises(ValueError, match="gain"):
        IBVS2DClassic.from_env(env, gain=-1.0)
    with pytest.raises(ValueError, match="depth"):
        IBVS2DClassic.from_env(env, depth="foo")


# -- bad inputs --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("features", "depths", "error", "name"),
    [
        (np.zeros(7), np.ones(3), ValueError, "features"),  # odd length
        (np.zeros(0), np.ones(0), ValueError, "features"),
        (np.zeros((4, 2)), np.ones(4), ValueError, "features"),  # not interleaved (2n,)
        (np.zeros(8), np.ones(3), ValueError, "depths"),
        (np.zeros(8), np.ones((4, 1)), ValueError, "depths"),
        ([0.0, np.nan, 0.0, 0.0], [1.0, 1.0], ValueError, "features"),
        (np.zeros(4), [1.0, np.inf], ValueError, "depths"),
        (np.zeros(4), [1.0, 0.0], ValueError, "depths"),
        (np.zeros(4), [1.0, -2.0], ValueError, "depths"),
        ("abcd", [1.0, 1.0], TypeError, "features"),
        (np.zeros(4), None, TypeError, "depths"),
    ],
)
def test_interaction_matrix_rejects_bad_inputs(features, depths, error, name):
    with pytest.raises(error, match=name):
        point_interaction_matrix(features, depths)


@pytest.mark.parametrize(
    ("kwargs", "error", "name"),
    [
        ({"n_points": 2}, ValueError, "n_points"),
        ({"n_points": 4.5}, TypeError, "n_points"),
        ({"n_points": "4"}, TypeError, "n_points"),
        ({"gain": 0.0}, ValueError, "gain"),
        ({"gain": -0.5}, ValueError, "gain"),
        ({"gain": np.nan}, ValueError, "gain"),
        ({"gain": "0.5"}, TypeError, "gain"),
        ({"depth": "foo"}, ValueError, "depth"),
        ({"depth": None}, ValueError, "depth"),
        ({"depth": "desired"}, ValueError, "target_depths"),
        ({"depth": "mean"}, ValueError, "target_depths"),
        ({"depth": "mean", "target_depths": np.ones(3)}, ValueError, "target_depths"),
        ({"target_depths": [1.0, 1.0, 0.0, 1.0]}, ValueError, "target_depths"),
        ({"target_depths": [1.0, 1.0, np.nan, 1.0]}, ValueError, "target_depths"),
        ({"action_scale": np.ones((6, 6))}, ValueError, "action_scale"),
        ({"action_scale": np.ones(5)}, ValueError, "action_scale"),
        ({"action_scale": -1.0}, ValueError, "action_scale"),
    ],
)
def test_constructor_rejects_bad_arguments(kwargs, error, name):
    with pytest.raises(error, match=name):
        IBVS2DClassic(**{"n_points": 4, **kwargs})


def test_bad_observations_name_the_entry():
    policy = IBVS2DClassic(4)
    good = obs(np.zeros(8), np.zeros(8), np.ones(4))
    with pytest.raises(ValueError, match="depths"):
        policy.predict({k: v for k, v in good.items() if k != "depths"})
    with pytest.raises(ValueError, match="depths"):
        policy.predict(dict(good, depths=np.array([1.0, 1.0, 0.0, 1.0], np.float32)))
    with pytest.raises(ValueError, match="features"):
        policy.predict(dict(good, features=np.zeros(6, np.float32)))
    with pytest.raises(ValueError, match="target"):
        policy.predict(dict(good, target=np.full(8, np.nan, np.float32)))


@pytest.mark.parametrize(
    ("features", "depths"),
    [
        (np.array([1e200, 0.1, 0.2, 0.1, 0.3, -0.2, 0.1, 0.1]), np.ones(4)),  # x y overflows
        (np.full(8, 0.1), np.array([1.0, 1.0, 1e-320, 1.0])),  # 1/Z overflows
    ],
)
def test_observations_float64_cannot_compute_are_named(features, depths):
    """Huge features gave numpy's "SVD did not converge" (LinAlgError) or NaN actions."""
    with pytest.raises(ValueError, match=r"observation \(features, target, depths\) is too large"):
        IBVS2DClassic(4).predict({"features": features, "target": np.zeros(8), "depths": depths})


@pytest.mark.parametrize(
    ("depth", "features", "target", "name"),
    [
        ("current", np.tile([0.1, -0.05], 4), GOAL, "features"),  # all identical: rank 2
        ("mean", np.tile([0.1, -0.05], 4), np.tile([0.1, -0.05], 4), "features and target"),
        ("desired", GOAL, np.tile([0.1, -0.05], 4), "target"),
    ],
)
def test_image_points_with_a_rank_deficient_interaction_matrix_are_refused(
    depth, features, target, name
):
    """Issue 22: identical image points gave a finite twist from pinv of a rank-2 L."""
    policy = IBVS2DClassic(4, depth=depth, target_depths=np.ones(4))
    with pytest.raises(ValueError, match=f"^{name}: the interaction matrix has rank 2 < 6"):
        policy.predict(obs(features, target, np.ones(4)))


def test_the_refusal_is_about_the_inverted_matrix_only():
    """With ``"desired"`` the law inverts L(s*, Z*): identical current points are fine."""
    policy = IBVS2DClassic(4, depth="desired", target_depths=np.ones(4))
    action, _ = policy.predict(obs(np.tile([0.1, -0.05], 4), GOAL, np.ones(4)))
    assert np.all(np.isfinite(action)) and np.abs(action).max() > 0
