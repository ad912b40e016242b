"""The serial arms: MJCF kinematics against the published DH tables, and the Cartesian servo."""

import numpy as np
import pytest

from controllers.geometry import inverse, log_so3
from vsenvs import sim as S
from vsenvs.robots.arm import ARM_DH, SerialArm, servo_batch
from vsenvs.robots.chain import KinematicChain

START = {
    "ur10e": np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.3]),
    "iiwa7": np.array([0.2, 0.6, 0.0, -1.2, 0.1, 0.8, 0.0]),
}


def _arm(name: str, **kwargs) -> SerialArm:
    sim = S.Simulation(S.load_spec(f"{name}.xml"))
    joints = [f"joint{i + 1}" for i in range(len(ARM_DH[name].d))]
    return SerialArm(sim, joints, **kwargs)


@pytest.mark.parametrize("name", ["ur10e", "iiwa7"])
def test_mjcf_flange_equals_dh_forward_kinematics(name):
    arm, rng = _arm(name), np.random.default_rng(1)
    for _ in range(50):
        q = rng.uniform(*arm.joint_limits.T)
        arm.set_configuration(q)
        np.testing.assert_allclose(arm.site_pose("flange"), ARM_DH[name].forward(q), atol=1e-9)


def test_published_limits_are_in_the_models():
    ur, iiwa = _arm("ur10e"), _arm("iiwa7")
    np.testing.assert_allclose(np.degrees(ur.speed_limits), [120, 120, 120, 180, 180, 180])
    np.testing.assert_allclose(ur.joint_limits[:, 1], 2 * np.pi)
    np.testing.assert_allclose(iiwa.speed_limits, 1.0)
    np.testing.assert_allclose(
        np.degrees(iiwa.joint_limits[:, 1]), [170, 120, 170, 120, 170, 120, 175]
    )
    # iiwa 7 R800 at q = 0 stands straight up, flange 1.266 m above its base.
    iiwa.set_configuration(np.zeros(7))
    np.testing.assert_allclose(iiwa.site_pose("flange")[:3, 3], [0, 0, 1.266], atol=1e-12)


@pytest.mark.parametrize("name", ["ur10e", "iiwa7"])
def test_site_jacobian_matches_finite_differences(name):
    arm = _arm(name)
    q = START[name]
    arm.set_configuration(q)
    J = arm.site_jacobian("flange")
    T0, h = arm.site_pose("flange"), 1e-6
    for i in range(arm.n_joints):
        dq = np.zeros(arm.n_joints)
        dq[i] = h
        arm.set_configuration(q + dq)
        D = inverse(T0) @ arm.site_pose("flange")
        np.testing.assert_allclose(np.r_[D[:3, 3], log_so3(D[:3, :3])] / h, J[:, i], atol=1e-5)


@pytest.mark.parametrize("name", ["ur10e", "iiwa7"])
def test_servo_executes_a_commanded_body_twist(name):
    """One control period (0.15 s) of a twist at the PBVS action scale: the flange moves by
    D = [exp(tau w), tau v] to within 1e-10 m / rad (the Newton solve's 1e-11 tolerance; the
    servo's 8 ms ticks of differential IK left up to 36 um / 60 urad)."""
    arm, rng = _arm(name), np.random.default_rng(2)
    arm.set_configuration(START[name])
    for _ in range(5):
        twist = rng.uniform(-1, 1, 6) * [0.25, 0.25, 0.25, 0.5, 0.5, 0.5]
        T0 = arm.site_pose("flange")
        report = arm.servo(twist, 0.15, "flange")
        assert report.speed_scale == 1.0 and not report.at_joint_limit
        achieved = inverse(T0) @ arm.site_pose("flange")
        np.testing.assert_allclose(report.achieved, achieved, atol=1e-12)
        np.testing.assert_allclose(report.commanded[:3, 3], 0.15 * twist[:3], atol=1e-15)
        np.testing.assert_allclose(log_so3(report.commanded[:3, :3]), 0.15 * twist[3:], atol=1e-12)
        residual = inverse(report.commanded) @ achieved
        assert np.linalg.norm(residual[:3, 3]) < 1e-10
        assert np.linalg.norm(log_so3(residual[:3, :3])) < 1e-10
        np.testing.assert_allclose(report.tracking_error[0], np.linalg.norm(residual[:3, 3]))


def test_servo_scales_joint_rates_to_the_speed_limits_and_reports_the_lag():
    arm = _arm("ur10e")
    arm.set_configuration(START["ur10e"])
    report = arm.servo(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 20.0]), 0.15, "flange")
    assert report.speed_scale < 1.0
    assert np.all(np.abs(arm.qdot) <= arm.speed_limits * (1 + 1e-12))
    assert report.tracking_error[1] > 0.5  # 3 rad commanded, at most 3.14 rad/s * 0.15 s done


def test_joint_position_limits_hold():
    arm = _arm("iiwa7")
    q = START["iiwa7"].copy()
    q[6] = np.radians(174.0)
    arm.set_configuration(q)
    report = arm.servo(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), 0.15, "flange")
    assert report.at_joint_limit
    assert np.all(arm.q <= arm.joint_limits[:, 1] + 1e-12)
    assert arm.q[6] == pytest.approx(np.radians(175.0), abs=1e-9)
    with pytest.raises(ValueError, match="joint limits"):
        arm.set_configuration(np.full(7, 3.0))


def test_inverse_kinematics_reaches_a_reachable_pose():
    arm, rng = _arm("ur10e"), np.random.default_rng(3)
    target_q = START["ur10e"] + rng.uniform(-0.3, 0.3, 6)
    target = ARM_DH["ur10e"].forward(target_q)
    q = arm.solve_ik("flange", target, START["ur10e"])
    assert q is not None
    np.testing.assert_allclose(ARM_DH["ur10e"].forward(q), target, atol=1e-8)


def test_bad_servo_input_raises():
    arm = _arm("ur10e")
    with pytest.raises(ValueError, match="twist"):
        arm.servo(np.array([np.nan, 0, 0, 0, 0, 0]), 0.15, "flange")
    with pytest.raises(ValueError, match="twist"):
        arm.servo(np.zeros(5), 0.15, "flange")
    with pytest.raises(ValueError, match="duration"):
        arm.servo(np.zeros(6), 0.0, "flange")
    with pytest.raises(ValueError, match="no site"):
        arm.servo(np.zeros(6), 0.15, "nowhere")


def test_a_joint_just_beyond_one_period_of_travel_from_its_limit_stays_inside():
    """Farther from its limit than its speed limit allows in the period, a joint is not checked
    tick by tick; at full speed towards the limit it still ends inside, not at the limit."""
    arm = _arm("iiwa7")
    q = START["iiwa7"].copy()
    travel = arm.speed_limits[6] * 0.15
    q[6] = arm.joint_limits[6, 1] - travel * (1 + 1e-3)
    arm.set_configuration(q)
    report = arm.servo(np.array([0.0, 0.0, 0.0, 0.0, 0.0, 20.0]), 0.15, "flange")
    assert not report.at_joint_limit and report.speed_scale < 1.0
    assert arm.joint_limits[6, 1] - travel * 1.01 < arm.q[6] < arm.joint_limits[6, 1]
    np.testing.assert_allclose(np.abs(arm.qdot).max(), arm.speed_limits.max(), rtol=1e-9)


@pytest.mark.parametrize("name", ["ur10e", "iiwa7"])
def test_the_chain_on_arrays_is_mujocos_kinematics(name):
    """KinematicChain's site poses and body Jacobians of a batch of configurations are
    MuJoCo's, configuration by configuration, to rounding."""
    arm, rng = _arm(name), np.random.default_rng(3)
    chain = KinematicChain.of(arm.sim, arm.joint_names)
    q = rng.uniform(*arm.joint_limits.T, size=(16, arm.n_joints))
    T, J = chain.site(q, chain.tip(arm.sim, "flange"))
    for k in range(len(q)):
        arm.set_configuration(q[k])
        np.testing.assert_allclose(T[k], arm.site_pose("flange"), rtol=0, atol=1e-14)
        np.testing.assert_allclose(J[k], arm.site_jacobian("flange"), rtol=0, atol=1e-14)


def test_a_chain_must_be_hinges_about_z_in_sequence():
    arm = _arm("ur10e")
    with pytest.raises(ValueError, match="joint 'joint3'"):
        KinematicChain.of(arm.sim, ["joint1", "joint3"])


@pytest.mark.parametrize("name", ["ur10e", "iiwa7"])
def test_the_batched_servo_is_the_servo_of_each_arm(name):
    """servo_batch on the chain gives every copy what SerialArm.servo gives that arm alone:
    copies inside their speed limits, beyond them (the path search, slowed joints) and at a
    joint's position limit, in one batch."""
    arm, rng = _arm(name, speed_limits=np.full(len(ARM_DH[name].d), 1.0)), np.random.default_rng(4)
    chain = KinematicChain.of(arm.sim, arm.joint_names)
    tip = chain.tip(arm.sim, "flange")
    N = 12
    q0 = np.tile(START[name], (N, 1)) + rng.uniform(-0.2, 0.2, (N, arm.n_joints))
    twist = rng.uniform(-1, 1, (N, 6)) * np.array([0.3, 0.3, 0.3, 1.0, 1.0, 1.0])
    twist[: N // 3] *= 0.05  # inside the speed limits
    limits = arm.joint_limits.copy()  # joint 1 within 0.5 rad of the start: four copies at it
    limits[0] = START[name][0] - 0.5, START[name][0] + 0.5
    q0[-4:, 0] = (
        limits[0, 1] - 0.002,
        limits[0, 0] + 0.002,
        limits[0, 1] - 0.002,
        limits[0, 0] + 0.002,
    )
    q1, report, _ = servo_batch(
        lambda q, rows: chain.site(q, tip), q0, twist, 0.15, arm.speed_limits, limits
    )
    arm.joint_limits[:] = limits
    arm._lower, arm._upper = limits[:, 0].copy(), limits[:, 1].copy()
    for k in range(N):
        arm.set_configuration(q0[k])
        single = arm.servo(twist[k], 0.15, "flange")
        np.testing.assert_allclose(q1[k], arm.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(report.achieved[k], single.achieved, rtol=0, atol=1e-12)
        np.testing.assert_allclose(report.tracking_error[k], single.tracking_error, atol=1e-12)
        assert abs(report.speed_scale[k] - single.speed_scale) < 1e-12
        assert report.at_joint_limit[k] == single.at_joint_limit
    assert report.speed_scale[: N // 3].min() == 1.0 and report.speed_scale.min() < 0.5
    assert report.at_joint_limit.any() and not report.at_joint_limit.all()
