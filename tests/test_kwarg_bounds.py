"""Every bounded kwarg of every catalog ID (issue 22): its physical range is the class's
``KWARG_BOUNDS`` (one :class:`~controllers.validate.Interval` per kwarg or per component), the
validation reads it, the Arguments table states it, values just inside build and reset, values
just outside (and 1e308, -1e308, nan, inf) are errors naming the kwarg, and every context
feature's range lies inside the bound of the kwarg it replaces (docs/contexts.md)."""

from __future__ import annotations

import inspect
import math
import re

import gymnasium as gym
import numpy as np
import pytest

import vsenvs  # noqa: F401  (registers the IDs)
from controllers.validate import Interval
from vsenvs.catalog import DECLARATIONS, resolve
from vsenvs.envs.board import CAMERA_MOUNTS
from vsenvs.envs.cable_robot import RADIUS_FEATURES
from vsenvs.envs.cable_tracking import PATH_CENTRE
from vsenvs.envs.pbvs_arm import HAND_EYE_FEATURES, RPY_BOUNDS, XYZ_BOUNDS

#: A numeric value to perturb where a kwarg's default is a name or None.
BASE = {
    "hand_eye": np.array(CAMERA_MOUNTS["CAM-a"]),
    "initial_rotation_deg": 10.0,
    "initial_translation": np.array([0.0, 0.0, 0.05]),
    "p_start": PATH_CENTRE + [0.05, 0.0, 0.0],  # only the tracking task defaults it to None
    "motor_steps_per_rev": 200,
}
#: Kwargs that make a start fixed (so an extreme start is not redrawn for visibility).
FIXED_START = {"robot": "ideal", "initial_axis": "ra"}
COMPANIONS = {
    "initial_rotation_deg": {**FIXED_START, "initial_translation": (0.0, 0.0, 0.0)},
    "initial_translation": {**FIXED_START, "initial_rotation_deg": 0.0},
    "latency": {"control_period": 0.1},  # 10 s is then 100 whole periods
    "fovy_deg": {"board_square": 0.005},  # the narrowest view with the smallest board
    "board_square": {"fovy_deg": 170.0},  # the largest board with the widest view
}
#: Kwargs whose bound is necessary, not sufficient: inside it, a reset may still name the kwarg
#: (the arm cannot reach the goal with a camera 0.5 m off the flange in some directions).
COUPLED = {"hand_eye": "out of the arm's reach with this hand_eye"}


def _class(env_id: str) -> type:
    return resolve(DECLARATIONS[env_id].entry_point)


def _default(cls: type, name: str):
    for klass in cls.__mro__:
        parameters = inspect.signature(klass.__init__).parameters
        if name in parameters and parameters[name].default is not inspect.Parameter.empty:
            return parameters[name].default
    raise AssertionError(f"{cls.__name__} has no default for {name}")


def _base(cls: type, name: str):
    default = _default(cls, name)
    if isinstance(default, str) or default is None:
        return BASE[name]
    return default


def _step(x: float) -> float:
    return 1e-6 * max(1.0, abs(x))


def _inside(bound: Interval) -> list[float]:
    values = []
    if bound.low is not None:
        values.append(bound.low + _step(bound.low) if bound.low_open else bound.low)
    if bound.high is not None:
        values.append(bound.high - _step(bound.high) if bound.high_open else bound.high)
    return values


def _outside(bound: Interval, integer: bool) -> list[float]:
    values = []
    if bound.low is not None:
        values.append(bound.low - (1 if integer else 0 if bound.low_open else _step(bound.low)))
    if bound.high is not None:
        values.append(bound.high + (1 if integer else 0 if bound.high_open else _step(bound.high)))
    return values + ([10**30] if integer else [1e308, -1e308, math.nan, math.inf])


def _with(base, index, x):
    """``base`` with component ``index`` (None: every entry) set to ``x``."""
    if np.ndim(base) == 0:
        return x
    value = np.array(base, dtype=float)
    if index is None:
        value[...] = x
    else:
        value[index] = x
    return value


def _cases(kind: str):
    for env_id in DECLARATIONS:
        cls = _class(env_id)
        for name, bound in cls.KWARG_BOUNDS.items():
            parts = [(None, bound)] if isinstance(bound, Interval) else list(enumerate(bound))
            base = _base(cls, name)
            integer = isinstance(base, int) and not isinstance(base, bool) or name.endswith("_rev")
            for index, part in parts:
                if part is None:
                    continue
                xs = _inside(part) if kind == "inside" else _outside(part, integer)
                for x in xs:
                    value = _with(base, index, int(x) if integer else x)
                    yield pytest.param(env_id, name, value, id=f"{env_id}-{name}[{index}]={x!r}")


@pytest.mark.parametrize("env_id, name, value", list(_cases("inside")))
def test_a_value_just_inside_its_bound_builds_and_resets(env_id, name, value):
    kwargs = {**COMPANIONS.get(name, {}), name: value}
    env = gym.make(env_id, **kwargs)
    try:
        env.reset(seed=0)
    except ValueError as error:
        if name not in COUPLED or COUPLED[name] not in str(error):
            raise
    env.close()


@pytest.mark.parametrize("env_id, name, value", list(_cases("outside")))
def test_a_value_outside_its_bound_is_an_error_naming_the_kwarg(env_id, name, value):
    kwargs = {**COMPANIONS.get(name, {}), name: value}
    with pytest.raises((ValueError, TypeError), match=name):
        env = gym.make(env_id, **kwargs)
        env.reset(seed=0)


def _row(cls: type, name: str) -> str | None:
    """The Arguments-table row naming ``name`` in the nearest docstring of ``cls``'s MRO."""
    for klass in cls.__mro__:
        table = (klass.__doc__ or "").partition("## Arguments")[2].split("## ")[0]
        found = re.search(rf"^\s*\|[^|\n]*``{name}``.*?(?=^\s*\||\n\s*\n|\Z)", table, re.S | re.M)
        if found:
            return " ".join(found.group(0).split())
    return None


@pytest.mark.parametrize("env_id", list(DECLARATIONS))
def test_every_bound_is_stated_in_the_arguments_table(env_id):
    cls = _class(env_id)
    for name, bound in cls.KWARG_BOUNDS.items():
        row = _row(cls, name)
        assert row is not None, f"{cls.__name__}: no Arguments row for {name}"
        parts = [bound] if isinstance(bound, Interval) else [b for b in bound if b is not None]
        for part in parts:
            assert str(part) in row, (name, str(part), row)


def test_a_latency_below_one_period_is_not_rounded_to_zero():
    env_id = next(iter(DECLARATIONS))
    with pytest.raises(ValueError, match="latency must be a whole number of control periods"):
        gym.make(env_id, latency=1e-9)


def test_two_equal_target_features_are_refused():
    points = [[0.0, 0.0, 0.4], [0.0, 0.0, 0.4], [0.1, 0.0, 0.4], [0.0, 0.1, 0.4]]
    ids = [i for i in DECLARATIONS if _takes(_class(i), "target_features")]
    assert ids
    for env_id in ids:
        with pytest.raises(ValueError, match="target_features must be points at least"):
            gym.make(env_id, target_features=points)


def _takes(cls: type, name: str) -> bool:
    return any(name in inspect.signature(k.__init__).parameters for k in cls.__mro__)


TOLERANCES = ("tolerance", "success_tolerance")


@pytest.mark.parametrize("env_id", [i for i, d in DECLARATIONS.items() if d.kind != "tracking"])
def test_no_default_start_succeeds_at_the_largest_tolerance(env_id):
    """The tolerances' upper bounds lie below the smallest start error the defaults draw."""
    cls = _class(env_id)
    (name,) = [n for n in TOLERANCES if n in cls.KWARG_BOUNDS]
    bound = cls.KWARG_BOUNDS[name]
    largest = bound.high if isinstance(bound, Interval) else tuple(b.high for b in bound)
    env = gym.make(env_id, **{name: largest})
    for seed in range(5):
        _, info = env.reset(seed=seed)
        assert not info["is_success"], (env_id, seed)
    env.close()


#: The cases issue 22 lists, each refused by a message naming the kwarg.
ISSUE_CASES = [
    ("vsenvs/CableRobot-v1", {"success_tolerance": 1e308}),  # success at reset
    ("vsenvs/IBVS3D-v1", {"success_tolerance": 1e308}),
    ("vsenvs/IBVS2DArm-v1", {"success_tolerance": 1e308}),
    ("vsenvs/PBVSArm-v1", {"tolerance": (1e308, 1e308)}),
    ("vsenvs/IBVS3D-v1", {"max_lost_frames": 10**30}),
    ("vsenvs/PBVSArm-v1", {"noise_px": 1e308}),
    ("vsenvs/CableRobot-v1", {"position_noise": 1e308}),
    ("vsenvs/CableRobot-v1", {"p_ref": (0.4, 0.4, -10.0)}),
    ("vsenvs/CableRobotTracking-v1", {"p_ref": (0.55, 0.3, -10.0)}),
    ("vsenvs/CableRobot-v1", {"pulley_radii": (1e-12,) * 3}),
    ("vsenvs/CableRobot-v1", {"pulley_radii": (10.0,) * 3}),
    ("vsenvs/CableRobot-v1", {"slack_tolerance": 1e308}),
    ("vsenvs/CableRobot-v1", {"region_penalty": 1e308}),
    ("vsenvs/CableRobot-v1", {"ball_damping": 1e308}),
    ("vsenvs/IBVS3D-v1", {"joint_speed_limit": 1e308}),
    ("vsenvs/CableRobotTracking-v1", {"path_radius": 1e308}),
    ("vsenvs/CableRobotTracking-v1", {"path_period": 1e308}),
]


@pytest.mark.parametrize("env_id, kwargs", ISSUE_CASES)
def test_the_issue_cases_are_refused_at_construction_naming_the_kwarg(env_id, kwargs):
    (name,) = kwargs
    with pytest.raises(ValueError, match=name):
        gym.make(env_id, **kwargs)


def _kwarg_of(feature: str) -> tuple[str, int | None]:
    """The kwarg (and component) a context feature replaces."""
    if feature in RADIUS_FEATURES:
        return "pulley_radii", None
    if feature in HAND_EYE_FEATURES:
        return "hand_eye", HAND_EYE_FEATURES.index(feature)
    return feature, None


#: The widest prior of 000 Table 1: the hand-eye features' ranges are ``hand_eye_bounds``.
WIDEST = {"hand_eye_bounds": (RPY_BOUNDS["RPY-c"], XYZ_BOUNDS["XYZ-b"])}


@pytest.mark.parametrize("env_id", list(DECLARATIONS))
def test_every_context_range_lies_inside_the_bound_of_its_kwarg(env_id):
    cls = _class(env_id)
    widest = WIDEST if _takes(cls, "hand_eye_bounds") else {}
    for kwargs in ({}, widest):
        env = gym.make(env_id, **kwargs).unwrapped
        for feature in env.context_space.features:
            name, index = _kwarg_of(feature.name)
            bound = cls.KWARG_BOUNDS[name]
            part = bound if index is None else bound[index]
            for x in (feature.low, feature.high):
                assert part.contains(x), (env_id, feature.name, x, str(part))
        env.close()
