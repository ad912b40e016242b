"""Every controller checks its arguments with controllers/validate.py: a bad value raises
ValueError (right kind, out of range) or TypeError (wrong kind) naming the argument, at
construction (or in ``from_env``), never later in ``predict``."""

from types import SimpleNamespace

import numpy as np
import pytest

from controllers import (
    PBVSMFPT,
    CableMFPT,
    IBVS2DClassic,
    IBVSClassic,
    IBVSLyapunovGain,
    PBVSGradient,
    Policy,
    project_error,
)

RPY = (float(np.radians(1.0)), float(np.radians(30.0)))  # RPY-a of paper 000 (rad)
XYZ = (0.001, 0.1)  # XYZ-a (m)
SCALE6 = np.array([0.1, 0.1, 0.1, 0.75, 0.75, 0.75])
NAN = float("nan")

BASE = {
    PBVSMFPT: {"rpy_bounds": RPY, "xyz_bounds": XYZ},
    PBVSGradient: {"hand_eye": np.eye(4)},
    CableMFPT: {"gamma": 200.0, "action_scale": 10.0, "control_period": 0.1},
    IBVSLyapunovGain: {"n_points": 6, "action_scale": SCALE6, "control_period": 0.05},
    IBVSClassic: {"n_points": 6, "action_scale": SCALE6, "control_period": 0.05},
    IBVS2DClassic: {"n_points": 4, "action_scale": SCALE6},
}

CASES = [
    # PBVSMFPT
    (PBVSMFPT, {"eta": 0.0}, ValueError, "eta"),
    (PBVSMFPT, {"eta": -1.0}, ValueError, "eta"),
    (PBVSMFPT, {"eta": NAN}, ValueError, "eta"),
    (PBVSMFPT, {"eta": "0.5"}, TypeError, "eta"),
    (PBVSMFPT, {"eta": True}, TypeError, "eta"),
    (PBVSMFPT, {"solver": "foo"}, ValueError, "solver"),
    (PBVSMFPT, {"solver": None}, ValueError, "solver"),
    (PBVSMFPT, {"action_scale": np.ones((6, 6))}, ValueError, "action_scale"),
    (PBVSMFPT, {"action_scale": np.ones(5)}, ValueError, "action_scale"),
    (PBVSMFPT, {"action_scale": 0.0}, ValueError, "action_scale"),
    (PBVSMFPT, {"action_scale": [1, 1, 1, 1, 1, np.inf]}, ValueError, "action_scale"),
    (PBVSMFPT, {"action_scale": "big"}, TypeError, "action_scale"),
    (PBVSMFPT, {"rpy_bounds": "ab"}, TypeError, "rpy_bounds"),
    (PBVSMFPT, {"rpy_bounds": (0.5, 0.1)}, ValueError, "rpy_bounds"),  # lo > hi
    (PBVSMFPT, {"rpy_bounds": (0.1, 0.2, 0.3)}, ValueError, "rpy_bounds"),
    (PBVSMFPT, {"rpy_bounds": (0.1, 2.0)}, ValueError, "rpy_bounds"),  # outside (-pi/2, pi/2)
    (PBVSMFPT, {"rpy_bounds": (-1.5, 1.5)}, ValueError, "rpy_bounds"),  # singular, v0 = 0
    (PBVSMFPT, {"xyz_bounds": np.zeros((3, 3))}, ValueError, "xyz_bounds"),
    (PBVSMFPT, {"xyz_bounds": (0.0, NAN)}, ValueError, "xyz_bounds"),
    # PBVSGradient
    (PBVSGradient, {"rho": 0.0}, ValueError, "rho"),
    (PBVSGradient, {"rho": np.inf}, ValueError, "rho"),
    (PBVSGradient, {"rho": "0.4"}, TypeError, "rho"),
    (PBVSGradient, {"hand_eye": np.eye(3)}, ValueError, "hand_eye"),
    (PBVSGradient, {"hand_eye": np.full((4, 4), NAN)}, ValueError, "hand_eye"),
    (PBVSGradient, {"hand_eye": 2.0 * np.eye(4)}, ValueError, "hand_eye"),  # not rigid
    (PBVSGradient, {"hand_eye": "H"}, TypeError, "hand_eye"),
    (PBVSGradient, {"action_scale": np.ones((6, 6))}, ValueError, "action_scale"),
    # CableMFPT
    (CableMFPT, {"gamma": -1.0}, ValueError, "gamma"),
    (CableMFPT, {"gamma": NAN}, ValueError, "gamma"),
    (CableMFPT, {"gamma": "200"}, TypeError, "gamma"),
    (CableMFPT, {"control_period": 0.0}, ValueError, "control_period"),
    (CableMFPT, {"control_period": None}, TypeError, "control_period"),
    (CableMFPT, {"sigma": np.full((3, 3), 2)}, ValueError, "sigma"),
    (CableMFPT, {"sigma": np.ones(3)}, ValueError, "sigma"),
    (CableMFPT, {"sigma": "+-0"}, TypeError, "sigma"),
    (CableMFPT, {"alpha": -1.0}, ValueError, "alpha"),
    (CableMFPT, {"alpha": "a"}, TypeError, "alpha"),
    (CableMFPT, {"beta": NAN}, ValueError, "beta"),
    (CableMFPT, {"alpha": 0.5, "beta": 0.1}, ValueError, "alpha < beta"),
    (CableMFPT, {"action_scale": np.ones(6)}, ValueError, "action_scale"),
    (CableMFPT, {"action_scale": np.ones((3, 3))}, ValueError, "action_scale"),
    # IBVSLyapunovGain
    (IBVSLyapunovGain, {"n_points": 4.5}, TypeError, "n_points"),
    (IBVSLyapunovGain, {"n_points": 2}, ValueError, "n_points"),
    (IBVSLyapunovGain, {"n_points": "6"}, TypeError, "n_points"),
    (IBVSLyapunovGain, {"n_points": True}, TypeError, "n_points"),
    (IBVSLyapunovGain, {"control_period": 0.0}, ValueError, "control_period"),
    (IBVSLyapunovGain, {"control_period": NAN}, ValueError, "control_period"),
    (IBVSLyapunovGain, {"e_L": -0.001}, ValueError, "e_L"),
    (IBVSLyapunovGain, {"e_L": 0.01}, ValueError, "e_L"),  # e_L > e_H
    (IBVSLyapunovGain, {"e_H": "5 mm"}, TypeError, "e_H"),
    (IBVSLyapunovGain, {"mu": 0.0}, ValueError, "mu"),
    (IBVSLyapunovGain, {"mu": 1.5}, ValueError, "mu"),
    (IBVSLyapunovGain, {"mu": NAN}, ValueError, "mu"),
    (IBVSLyapunovGain, {"alpha_floor": NAN}, ValueError, "alpha_floor"),
    (IBVSLyapunovGain, {"alpha_floor": -1e-9}, ValueError, "alpha_floor"),
    (IBVSLyapunovGain, {"alpha_floor": "0"}, TypeError, "alpha_floor"),
    (IBVSLyapunovGain, {"action_scale": np.ones((6, 6))}, ValueError, "action_scale"),
    (IBVSLyapunovGain, {"action_scale": np.ones(3)}, ValueError, "action_scale"),
    # IBVSClassic
    (IBVSClassic, {"gain": 0.0}, ValueError, "gain"),
    (IBVSClassic, {"gain": -1.0}, ValueError, "gain"),
    (IBVSClassic, {"gain": NAN}, ValueError, "gain"),
    (IBVSClassic, {"gain": "1"}, TypeError, "gain"),
    (IBVSClassic, {"saturate": "False"}, TypeError, "saturate"),
    (IBVSClassic, {"saturate": 1}, TypeError, "saturate"),
    (IBVSClassic, {"n_points": 6.0}, TypeError, "n_points"),
    (IBVSClassic, {"control_period": -0.05}, ValueError, "control_period"),
    (IBVSClassic, {"action_scale": np.ones((6, 6))}, ValueError, "action_scale"),
    # IBVS2DClassic
    (IBVS2DClassic, {"n_points": 2}, ValueError, "n_points"),
    (IBVS2DClassic, {"n_points": 4.5}, TypeError, "n_points"),
    (IBVS2DClassic, {"gain": 0.0}, ValueError, "gain"),
    (IBVS2DClassic, {"gain": "0.5"}, TypeError, "gain"),
    (IBVS2DClassic, {"depth": "foo"}, ValueError, "depth"),
    (IBVS2DClassic, {"depth": "desired"}, ValueError, "target_depths"),
    (IBVS2DClassic, {"target_depths": [1.0, -1.0, 1.0, 1.0]}, ValueError, "target_depths"),
    (IBVS2DClassic, {"target_depths": np.ones(5)}, ValueError, "target_depths"),
    (IBVS2DClassic, {"action_scale": np.ones((6, 6))}, ValueError, "action_scale"),
]


def _id(case) -> str:
    cls, kwargs, error, _ = case
    return f"{cls.__name__}-{'-'.join(kwargs)}-{error.__name__}"


@pytest.mark.parametrize(("cls", "kwargs", "error", "name"), CASES, ids=map(_id, CASES))
def test_constructor_rejects_bad_argument(cls, kwargs, error, name):
    with pytest.raises(error, match=name):
        cls(**{**BASE[cls], **kwargs})


@pytest.mark.parametrize("cls", list(BASE))
def test_base_arguments_are_accepted(cls):
    """The table's baseline is valid, so each failure above is due to its bad kwarg alone."""
    policy = cls(**BASE[cls])
    assert isinstance(policy, Policy)


# -- from_env kwargs ---------------------------------------------------------------------------


class FakeEnv:
    """Public attributes the controllers' ``from_env`` read (no Gymnasium, no MuJoCo)."""

    def __init__(self, action_scale, **attributes):
        self.action_scale = np.asarray(action_scale, dtype=float)
        self.control_period = 0.05
        self.__dict__.update(attributes)

    @property
    def unwrapped(self):
        return self


def _envs():
    ibvs = FakeEnv(SCALE6, observation_space={"target": SimpleNamespace(shape=(18,))})
    return {
        PBVSMFPT: FakeEnv(np.ones(6), hand_eye_bounds=(RPY, XYZ)),
        PBVSGradient: FakeEnv(np.ones(6), hand_eye=np.eye(4)),
        CableMFPT: FakeEnv(np.full(3, 10.0)),
        IBVSLyapunovGain: ibvs,
        IBVSClassic: ibvs,
        IBVS2DClassic: FakeEnv(SCALE6, n_points=4, target_depths=np.ones(4)),
    }


FROM_ENV_CASES = [
    (PBVSMFPT, {"eta": "fast"}, TypeError, "eta"),
    (PBVSMFPT, {"eta": -0.5}, ValueError, "eta"),
    (PBVSMFPT, {"solver": "foo"}, ValueError, "solver"),
    (PBVSMFPT, {"rpy_bounds": (0.5, 0.1)}, ValueError, "rpy_bounds"),
    (PBVSGradient, {"rho": "slow"}, TypeError, "rho"),
    (PBVSGradient, {"rho": 0.0}, ValueError, "rho"),
    (CableMFPT, {"gamma": -200.0}, ValueError, "gamma"),
    (CableMFPT, {"alpha": NAN}, ValueError, "alpha"),
    (IBVSLyapunovGain, {"mu": 2.0}, ValueError, "mu"),
    (IBVSLyapunovGain, {"alpha_floor": NAN}, ValueError, "alpha_floor"),
    (IBVSClassic, {"gain": 0.0}, ValueError, "gain"),
    (IBVSClassic, {"saturate": "yes"}, TypeError, "saturate"),
    (IBVS2DClassic, {"gain": -1.0}, ValueError, "gain"),
    (IBVS2DClassic, {"depth": "foo"}, ValueError, "depth"),
]


@pytest.mark.parametrize(
    ("cls", "kwargs", "error", "name"), FROM_ENV_CASES, ids=map(_id, FROM_ENV_CASES)
)
def test_from_env_rejects_bad_kwargs(cls, kwargs, error, name):
    env = _envs()[cls]
    cls.from_env(env)  # the fake env itself is valid
    with pytest.raises(error, match=name):
        cls.from_env(env, **kwargs)


def test_bad_env_action_scale_is_named():
    env = FakeEnv(np.ones((6, 6)), hand_eye=np.eye(4))
    with pytest.raises(ValueError, match="action_scale"):
        PBVSGradient.from_env(env)


# -- the known holes -----------------------------------------------------------------------------


def test_action_scale_must_be_a_scalar_or_the_action_length():
    """PBVSMFPT(action_scale=np.ones((6, 6))) used to return a (6, 6) action."""
    with pytest.raises(ValueError, match="action_scale"):
        PBVSMFPT(RPY, XYZ, action_scale=np.ones((6, 6)))
    y = np.array([0.01, -0.02, 0.03, 0.01, 0.0, -0.01])
    for scale in (0.5, np.float32(0.5), np.array(0.5), np.full(6, 0.5), [0.5] * 6):
        action, _ = PBVSMFPT(RPY, XYZ, action_scale=scale).predict(y)
        assert action.shape == (6,)


def test_non_integer_point_count_fails_at_construction():
    """IBVSLyapunovGain(4.5, ...) used to be accepted and fail only in predict."""
    with pytest.raises(TypeError, match="n_points"):
        IBVSLyapunovGain(4.5, SCALE6, 0.05)
    assert IBVSLyapunovGain(np.int64(4), SCALE6, 0.05).n_points == 4


@pytest.mark.parametrize("floor", [NAN, -1.0, np.inf])
def test_alpha_floor_refuses_nan_and_negatives(floor):
    with pytest.raises(ValueError, match="alpha_floor"):
        IBVSLyapunovGain(4, SCALE6, 0.05, alpha_floor=floor)
    with pytest.raises(ValueError, match="alpha_floor"):
        project_error(np.ones(12), np.zeros(12), alpha_floor=floor)
    assert IBVSLyapunovGain(4, SCALE6, 0.05, alpha_floor=0.0).alpha_floor == 0.0


@pytest.mark.parametrize("cls", [IBVSClassic, IBVSLyapunovGain])
def test_missing_dict_key_is_a_value_error_naming_it(cls):
    policy = cls(4, SCALE6, 0.05)
    square = np.array([[0.0, 0.0, 0.5], [0.1, 0.0, 0.5], [0.0, 0.1, 0.5], [0.1, 0.1, 0.6]])
    observation = {"features": square.ravel(), "target": square.ravel() + 0.01}
    with pytest.raises(ValueError, match="velocity_limits"):
        policy.predict(observation)
    with pytest.raises(ValueError, match="velocity_limits"):  # batched too
        policy.predict({k: np.stack([v, v]) for k, v in observation.items()})
    action, _ = policy.predict({**observation, "velocity_limits": np.array([0.1, 0.75])})
    assert action.shape == (6,)


class _Static(Policy):
    def command(self, observation, memory):
        return np.asarray(observation, dtype=float), memory


@pytest.mark.parametrize(
    ("scale", "error"),
    [
        (np.ones((2, 2)), ValueError),
        ([], ValueError),
        ("1", TypeError),
        (None, TypeError),
        (True, TypeError),
        (1 + 2j, TypeError),
        ([1.0, -1.0], ValueError),
    ],
)
def test_policy_base_action_scale(scale, error):
    with pytest.raises(error, match="action_scale"):
        _Static(scale, (2,))


def test_policy_base_keeps_scalar_and_vector_scales():
    assert _Static(2, (2,)).action_scale.shape == ()
    np.testing.assert_array_equal(_Static([1, 2], (2,)).action_scale, [1.0, 2.0])
    with pytest.raises(ValueError, match="action_scale"):
        _Static([1.0, 2.0, 3.0], (2,), action_size=2)
    with pytest.raises(TypeError, match="action_size"):
        _Static(1.0, (2,), action_size=2.0)


# -- observations beyond float64 (issue 12) ------------------------------------------------------


@pytest.mark.parametrize("cls", [IBVSClassic, IBVSLyapunovGain])
def test_ibvs_features_too_large_for_float64_are_named(cls):
    """|e| of features ~1e200 overflows: the landing function used to complain about ``e_M``,
    Eq. (75) about ``alpha = 0``, or the action was NaN."""
    points = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [-1.0, 0.0, 0.3], [0.2, -1.0, 0.8]])
    observation = {
        "features": points.ravel() * 1e200,  # not collinear: L(s) has rank 6
        "target": np.zeros(12),
        "velocity_limits": np.array([0.1, 0.75]),
    }
    with pytest.raises(ValueError, match=r"observation \(features, target, velocity_limits\)"):
        cls(4, SCALE6, 0.05).predict(observation)


@pytest.mark.parametrize("cls", [PBVSMFPT, PBVSGradient, CableMFPT])
def test_homogeneous_laws_saturate_in_the_same_direction_at_any_size(cls):
    """The three laws are positively homogeneous: ``2^k y`` gets the saturated action of ``y``
    (bit for bit), also where the physical action overflows (NaN actions before)."""
    policy = cls(**BASE[cls])
    y = np.array([0.2, -0.1, 0.3, 0.05, -0.2, 0.1])[: 3 if cls is CableMFPT else 6]
    action = policy.predict(np.ldexp(y, 40))[0]
    assert np.isclose(np.max(np.abs(action)), 1.0)
    for k in (510, 600, 1000, 1021):
        np.testing.assert_array_equal(policy.predict(np.ldexp(y, k))[0], action)
