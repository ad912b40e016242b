"""docs/paper002.md §3.6 tests 1-9: the sampled-data 3-D IBVS model and laws of paper 002 on the
exact kinematic model (camera pose <- pose exp(T nu^), points fixed in the world). Test 10 (the
joint-speed limits) is in ``test_velocity_limits.py``."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import minimize_scalar

from controllers import (
    IBVSClassic,
    IBVSLyapunovGain,
    equilibrium_axes,
    interaction_matrix,
    landing_function,
    lyapunov_gain,
    project_error,
    quintic,
    sampled_input_matrix,
    sampled_step,
    undesired_equilibrium,
)
from controllers.geometry import exp_se3, exp_so3, hat
from controllers.ibvs import landing_guideline

T = 0.05
LIMITS = np.array([0.1, 0.75])  # v^M (m/s), w^M (rad/s) of the Figs. 8-9 campaign
SCALE = np.array([0.1, 0.1, 0.1, 0.75, 0.75, 0.75])
THETAS = (180, 179, 170, 160, 150, 140, 120)

# docs/paper002.md §3.4 target sets: (A) coplanar 12 x 8 cm rectangle at 0.4 m; (B) 6 points in a 15
# cm box.
SET_A = np.array([[-0.06, -0.04, 0.4], [0.06, -0.04, 0.4], [0.06, 0.04, 0.4], [-0.06, 0.04, 0.4]])
SET_B = np.random.default_rng(3).uniform(-0.075, 0.075, (6, 3)) + [0.0, 0.0, 0.4]
SET_C = np.random.default_rng(7).uniform(-0.1, 0.1, (8, 3)) + [0.02, -0.01, 0.5]


def rigid_step(points: np.ndarray, nu: np.ndarray, t: float) -> np.ndarray:
    """Points (n, 3) seen from a camera that moved by body twist ``nu`` for ``t`` s."""
    M = exp_se3(t * np.asarray(nu))
    return (points - M[:3, 3]) @ M[:3, :3]


def paper_start(s_star: np.ndarray, axis: np.ndarray, theta_deg: float) -> np.ndarray:
    """``s_i(0) = R(r0, theta0) s*_i + p(0)``, ``p(0) = (0.3, 0, 0)`` m (docs/paper002.md §3.4)."""
    return s_star @ exp_so3(np.deg2rad(theta_deg) * axis).T + [0.3, 0.0, 0.0]


def obs(s: np.ndarray, s_star: np.ndarray) -> dict[str, np.ndarray]:
    return {"features": s.ravel(), "target": s_star.ravel(), "velocity_limits": LIMITS}


def closed_loop(policy, s0, s_star, steps, noise=0.0, seed=0):
    """Run ``policy`` on the exact model; returns the true states (steps+1, n, 3), twists."""
    rng = np.random.default_rng(seed)
    states, twists = [s0], []
    for _ in range(steps):
        s = states[-1]
        measured = s * (1.0 + rng.uniform(-noise, noise, (len(s), 1))) if noise else s
        nu, _ = policy.command(obs(measured, s_star), None)
        twists.append(nu)
        states.append(rigid_step(s, nu, T))
    return np.array(states), np.array(twists)


# -- 1. interaction matrix -------------------------------------------------------------------
def test_interaction_matrix_is_the_point_kinematics():
    rng = np.random.default_rng(0)
    s, nu = rng.normal(size=(5, 3)), rng.normal(size=6)
    assert np.allclose(hat(s[0]) @ nu[3:], np.cross(s[0], nu[3:]), atol=1e-15)
    L = interaction_matrix(s.ravel())
    assert L.shape == (15, 6)
    expected = (s @ hat(nu[3:]) - nu[:3]).ravel()  # S^T(w) s_i - v = s_i x w - v
    assert np.allclose(L @ nu, expected, atol=1e-14)
    assert np.allclose(L @ nu, (np.cross(s, nu[3:]) - nu[:3]).ravel(), atol=1e-14)
    assert np.linalg.matrix_rank(interaction_matrix(SET_A[:3])) == 6
    assert np.linalg.matrix_rank(interaction_matrix(SET_B)) == 6
    collinear = np.outer([0.0, 1.0, 2.0], [0.1, 0.0, 0.0]) + [0, 0, 0.4]
    assert np.linalg.matrix_rank(interaction_matrix(collinear)) < 6


def test_interaction_matrix_rejects_bad_points():
    for bad in (np.zeros(7), np.full(6, np.nan), np.zeros((2, 4))):
        with pytest.raises(ValueError):
            interaction_matrix(bad)


# -- 2. P(w), Eq. (38) -------------------------------------------------------------------------
def _p_expm(omega: np.ndarray, t: float) -> np.ndarray:
    A = np.zeros((6, 6))
    A[:3, :3], A[:3, 3:] = -hat(omega), np.eye(3)
    return expm(A * t)[:3, 3:]


def _p_literal(omega: np.ndarray, t: float) -> np.ndarray:
    x = np.linalg.norm(omega) * t
    K = hat(omega / np.linalg.norm(omega))
    return t * (np.eye(3) - (1 - np.cos(x)) / x * K + (x - np.sin(x)) / x * K @ K)


@pytest.mark.parametrize("t", [0.01, 0.05, 0.5])
def test_sampled_input_matrix_matches_expm_at_every_scale(t):
    u = np.array([0.3, -0.8, 0.52])
    u /= np.linalg.norm(u)
    for x in (0.0, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 3.0, 10.0):
        omega = u * x / t
        assert np.max(np.abs(sampled_input_matrix(omega, t) - _p_expm(omega, t))) < 1e-13 * t
    # the literal evaluation loses accuracy by cancellation, so this test can fail
    omega = u * 1e-8 / t
    assert np.max(np.abs(_p_literal(omega, t) - _p_expm(omega, t))) > 1e-13 * t


def test_small_rotation_approximation_eq39():
    rng = np.random.default_rng(1)
    for _ in range(20):
        omega = rng.normal(size=3)
        omega *= rng.uniform(0, 1e-3) / np.linalg.norm(omega)
        approx = T * np.eye(3) + 0.5 * T**2 * (-hat(omega))  # T I + T^2/2 S^T(w)
        assert np.max(np.abs(sampled_input_matrix(omega, T) - approx)) < 1e-9


def test_sampled_input_matrix_rejects_bad_input():
    with pytest.raises(ValueError):
        sampled_input_matrix(np.array([np.nan, 0, 0]), T)
    with pytest.raises(ValueError):
        sampled_input_matrix(np.zeros(3), 0.0)


# -- 3. Eq. (21) is the rigid motion ------------------------------------------------------------
def test_sampled_model_is_the_exact_rigid_step():
    rng = np.random.default_rng(2)
    for _ in range(200):
        s = rng.normal(size=(5, 3))
        nu = np.concatenate([rng.normal(size=3), rng.normal(size=3) * rng.uniform(0, 3)])
        t = rng.uniform(0.01, 0.5)
        model = sampled_step(s.ravel(), nu, t)
        exact = rigid_step(s, nu, t)
        assert np.max(np.abs(model - exact)) < 1e-12
        d0 = np.linalg.norm(s[:, None] - s[None], axis=-1)
        d1 = np.linalg.norm(exact[:, None] - exact[None], axis=-1)
        assert np.max(np.abs(d0 - d1)) < 1e-12


# -- 4. undesired equilibria, Eq. (27) -----------------------------------------------------------
@pytest.mark.parametrize("s_star", [SET_A, SET_B, SET_C], ids=["A", "B", "C"])
def test_undesired_equilibria_are_in_the_kernel(s_star):
    axes = equilibrium_axes(s_star)
    for r in (axes.ra, axes.rb, axes.rc):
        assert np.isclose(np.linalg.norm(r), 1.0)
        assert r[np.argmax(np.abs(r))] > 0
        s_hat = undesired_equilibrium(s_star, r)
        e_hat = (s_hat - s_star).ravel()
        assert np.linalg.norm(e_hat) > 0.01
        assert np.max(np.abs(interaction_matrix(s_hat).T @ e_hat)) < 1e-12
        assert np.allclose((s_hat - s_star).sum(axis=0), 0.0, atol=1e-14)  # Eq. (31)
    generic = undesired_equilibrium(s_star, axes.rab)
    assert np.max(np.abs(interaction_matrix(generic).T @ (generic - s_star).ravel())) > 1e-4
    # labelled by decreasing eigenvalue of the scatter matrix
    c = s_star - s_star.mean(axis=0)
    spread = [r @ (c.T @ c) @ r for r in (axes.ra, axes.rb, axes.rc)]
    assert spread[0] >= spread[1] >= spread[2]
    assert np.isclose(np.linalg.norm(axes.rab), 1.0)


def test_coplanar_third_axis_is_the_plane_normal():
    assert np.allclose(np.abs(equilibrium_axes(SET_A).rc), [0, 0, 1], atol=1e-12)


# -- 5. Proposition 1 ------------------------------------------------------------------------------
def test_proposition_1_trajectories_on_N():
    axis = equilibrium_axes(SET_B).ra
    s_hat = undesired_equilibrium(SET_B, axis)
    e_hat = s_hat - SET_B
    s0 = SET_B @ exp_so3(np.pi * axis).T + [0.3, 0.0, 0.0]  # a translation of s_hat: on N
    law = IBVSClassic(6, SCALE, T, gain=1.0 / T)  # lambda T = 1
    states, twists = closed_loop(law, s0, SET_B, 2)
    assert np.max(np.abs(states[2] - SET_B - e_hat)) < 1e-9
    assert np.max(np.linalg.norm(twists[:, 3:], axis=1)) < 1e-9
    diverging = IBVSClassic(6, SCALE, T, gain=2.1 / T)
    states, _ = closed_loop(diverging, s0, SET_B, 30)
    dist = np.linalg.norm((states - SET_B - e_hat).reshape(len(states), -1), axis=1)
    assert dist[-1] > 10 * dist[0]


# -- 6. landing function, Eq. (60) -----------------------------------------------------------------
def test_quintic_boundary_conditions():
    h = 1e-4
    assert quintic(0.0) == 0.0 and quintic(1.0) == 1.0
    for x in (0.0, 1.0):
        d1 = (quintic(x + h) - quintic(x - h)) / (2 * h)
        d2 = (quintic(x + h) - 2 * quintic(x) + quintic(x - h)) / h**2
        assert abs(d1) < 1e-6 and abs(d2) < 1e-3
    assert np.all(np.diff(quintic(np.linspace(0, 1, 101))) > 0)


def test_landing_function_is_c2_and_bounded():
    mu, e_L, e_H = 0.25 / np.sqrt(6), 0.002, 0.005
    grid = np.linspace(0.0, 0.008, 8001)
    values = np.array([landing_function(e, e_L, e_H, mu) for e in grid])
    assert np.all(values >= mu) and np.all(values <= 1.0)
    assert values[0] == mu and values[-1] == 1.0
    assert np.isclose(landing_function(0.0035, e_L, e_H, mu), mu + (1 - mu) * 0.5)
    h = grid[1] - grid[0]
    d1, d2 = np.gradient(values, h), np.diff(values, 2) / h**2
    assert np.max(np.abs(np.diff(d1))) < 1e-2 * np.max(np.abs(d1))  # no jump in l'
    assert np.max(np.abs(np.diff(d2))) < 0.05 * np.max(np.abs(d2))  # no jump in l''
    with pytest.raises(ValueError):
        landing_function(0.001, e_L=0.005, e_H=0.002)
    with pytest.raises(ValueError):
        landing_function(0.001, mu=0.0)


def test_landing_guideline_of_section_v_c():
    """``e_H = 3 v^M^2 / 2 a_M`` (3 mm for the paper's numbers), ``mu = 0.25/sqrt(n)``; a pure
    translation at ``e_M = e_L`` then moves at ``landing_speed / sqrt(n)``, below 1 cm/s."""
    e_H, mu = landing_guideline(0.1, 5.0, T, 6)
    assert e_H == pytest.approx(0.003) and mu == pytest.approx(0.25 / np.sqrt(6))
    law = IBVSLyapunovGain(6, SCALE, T, e_H=e_H, mu=mu)
    s = SET_B + np.array([0.002, 0.0, 0.0])  # e_M = e_L = 2 mm, pure translation
    nu, _ = law.command(obs(s, SET_B), None)
    assert np.linalg.norm(nu[:3]) == pytest.approx(0.01 / np.sqrt(6))
    assert np.linalg.norm(nu[3:]) < 1e-12
    with pytest.raises(ValueError, match="max_acceleration"):
        landing_guideline(0.1, 10.0, T, 6)  # e_H = 1.5 mm < e_L
    with pytest.raises(ValueError, match="landing_speed"):
        landing_guideline(0.1, 5.0, T, 6, landing_speed=1.0)


# -- 7. Eq. (75) = the constrained minimiser of (59) ----------------------------------------------
def _random_state(rng: np.random.Generator) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    R = exp_so3(rng.uniform(0, np.pi) * axis)
    return SET_B @ R.T + rng.normal(scale=0.1, size=3)


def test_gain_is_the_argmin_of_p1():
    rng = np.random.default_rng(4)
    n = len(SET_B)
    for _ in range(200):
        s = SET_B + (_random_state(rng) - SET_B) * rng.choice([1.0, 0.05, 0.005])
        proj = project_error(s, SET_B)
        limits = rng.uniform([0.01, 0.05], [0.5, 2.0])
        e_M = np.linalg.norm(s - SET_B) / np.sqrt(n)
        land = landing_function(e_M, mu=0.25 / np.sqrt(n))
        lam = lyapunov_gain(proj.nu1, proj.alpha, land, T, *limits)
        w1 = np.linalg.norm(proj.nu1[3:])
        hi = min(
            2 * land / (1 + proj.alpha * w1),
            T * limits[0] / np.linalg.norm(proj.nu1[:3]),
            T * limits[1] / w1,
        )

        def cost(x, land=land, alpha=proj.alpha, w1=w1):
            return -x * (2 * land - alpha * x * w1 - x)  # Eq. (59)

        best = minimize_scalar(cost, bounds=(0.0, hi), method="bounded", options={"xatol": 1e-12})
        assert abs(lam * T - best.x) < 1e-7
        nu = -lam * proj.nu1
        assert np.linalg.norm(nu[:3]) <= limits[0] * (1 + 1e-12)
        assert np.linalg.norm(nu[3:]) <= limits[1] * (1 + 1e-12)


def test_policies_respect_the_observed_limits():
    rng = np.random.default_rng(5)
    laws = [IBVSLyapunovGain(6, SCALE, T), IBVSClassic(6, SCALE, T, gain=10.0, saturate=True)]
    for _ in range(100):
        s = _random_state(rng)
        for law in laws:
            nu, _ = law.command(obs(s, SET_B), None)
            assert np.linalg.norm(nu[:3]) <= LIMITS[0] * (1 + 1e-12)
            assert np.linalg.norm(nu[3:]) <= LIMITS[1] * (1 + 1e-12)


def test_gain_rejects_assumption_violations():
    nu1 = np.ones(6)
    with pytest.raises(ValueError):
        lyapunov_gain(nu1, 0.5, 1.0, T, 0.1, 0.75)  # alpha = |e|/|e_I| < 1 is impossible
    with pytest.raises(ValueError):
        lyapunov_gain(nu1, 1.0, 1.0, T, -0.1, 0.75)
    with pytest.raises(ValueError):
        IBVSClassic(6, SCALE, T, gain=0.0)
    with pytest.raises(ValueError):
        IBVSLyapunovGain(2, SCALE, T)


# -- 8. noise-free closed loops: Lyapunov bound, monotone inside samples --------------------------
def _rising_intervals(states: np.ndarray, twists: np.ndarray, s_star: np.ndarray) -> int:
    rising = 0
    for s, nu in zip(states[:-1], twists, strict=True):
        errors = [np.linalg.norm(rigid_step(s, nu, t) - s_star) for t in np.linspace(0, T, 21)]
        rising += int(np.any(np.diff(errors) > 1e-15))
    return rising


@pytest.mark.parametrize(("axis", "theta"), [("ra", 150), ("rb", 170), ("rab", 120)])
def test_proposition_3_monotone_and_within_bound_62(axis, theta):
    law = IBVSLyapunovGain(6, SCALE, T)
    s0 = paper_start(SET_B, getattr(equilibrium_axes(SET_B), axis), theta)
    states, twists = closed_loop(law, s0, SET_B, 300)
    norms = np.linalg.norm((states - SET_B).reshape(len(states), -1), axis=1)
    assert np.all(np.diff(norms) < 0)
    for s, s_next, nu in zip(states[:-1], states[1:], twists, strict=True):
        proj = project_error(s, SET_B)
        lam_T = np.linalg.norm(nu) / np.linalg.norm(proj.nu1) * T
        w1 = np.linalg.norm(proj.nu1[3:])
        bound = -lam_T * (2 - lam_T * proj.alpha * w1 - lam_T) * np.sum(proj.e_I**2)
        dV = np.sum((s_next - SET_B) ** 2) - np.sum((s - SET_B) ** 2)
        assert dV <= bound + 1e-15
    assert _rising_intervals(states, twists, SET_B) == 0


def test_classical_gain_1_5_has_hidden_oscillations():
    s0 = paper_start(SET_B, equilibrium_axes(SET_B).ra, 150)
    fast = IBVSClassic(6, SCALE, T, gain=1.5 / T)
    states, twists = closed_loop(fast, s0, SET_B, 60)
    assert _rising_intervals(states, twists, SET_B) > 0


# -- 9. the Figs. 8-9 campaign on the exact model ------------------------------------------------
def _time_to_tolerance(s_star, axis, theta, horizon=30.0):
    law = IBVSLyapunovGain(len(s_star), SCALE, T)
    rng = np.random.default_rng(0)
    s = paper_start(s_star, axis, theta)
    for k in range(int(round(horizon / T)) + 1):
        if np.linalg.norm(s - s_star) / np.sqrt(len(s_star)) < 0.002:
            return k * T
        measured = s * (1.0 + rng.uniform(-0.01, 0.01, (len(s), 1)))
        nu, _ = law.command(obs(measured, s_star), None)
        s = rigid_step(s, nu, T)
    return np.inf


@pytest.mark.parametrize("axis", ["ra", "rb", "rab"])
def test_campaign_converges_and_slows_with_the_angle(axis):
    r = getattr(equilibrium_axes(SET_B), axis)
    times = {theta: _time_to_tolerance(SET_B, r, theta) for theta in THETAS}
    assert all(t <= 30.0 for t in times.values()), times
    assert times[120] < times[170] < times[180], times


def test_campaign_reproduces_spec_times_set_b_ra():
    r = equilibrium_axes(SET_B).ra
    assert _time_to_tolerance(SET_B, r, 180) == pytest.approx(22.00, abs=0.051)
    assert _time_to_tolerance(SET_B, r, 120) == pytest.approx(6.50, abs=0.051)


@pytest.mark.parametrize(
    "features",
    [
        np.tile([0.02, -0.01, 0.4], 6),  # all identical: L(s) has rank 3
        (np.linspace(0.0, 1.0, 6)[:, None] * [0.1, 0.05, 0.02] + [0.0, 0.0, 0.4]).ravel(),  # a line
    ],
)
def test_policies_refuse_features_with_a_rank_deficient_interaction_matrix(features):
    """Issue 22: identical (or collinear) points gave a finite twist from the min-norm L^+ e,
    which is not the law of Prop. 2 (it needs rank L(s) = 6)."""
    single = obs(features.reshape(-1, 3), SET_B)
    batched = {k: np.stack([v, v]) for k, v in single.items()}
    for law in (IBVSLyapunovGain(6, SCALE, T), IBVSClassic(6, SCALE, T)):
        for observation in (single, batched):
            with pytest.raises(ValueError, match="features: the interaction matrix has rank"):
                law.predict(observation)


def test_points_at_or_behind_the_camera_are_valid_3d_features():
    """L(s) of 3-D points (Eq. (6)) is defined and of rank 6 for any three non-collinear
    points, z <= 0 included (the kinematic campaign lets points pass behind the camera): the
    law gives its twist there, it is not refused."""
    s = SET_B - [0.0, 0.0, 0.4]  # z in [-0.075, 0.075], some points behind the camera
    assert np.any(s[:, 2] <= 0) and np.linalg.matrix_rank(interaction_matrix(s)) == 6
    nu, _ = IBVSClassic(6, SCALE, T, gain=1.0).command(obs(s, SET_B), None)
    np.testing.assert_allclose(nu, -project_error(s, SET_B).nu1, rtol=1e-12)
    nu, _ = IBVSLyapunovGain(6, SCALE, T).command(obs(s, SET_B), None)
    assert np.all(np.isfinite(nu)) and np.linalg.norm(nu) > 0
