"""Property-based fuzzing of everything a user hands in (issue 12): every ID's constructor
kwargs, ``step`` actions, ``reset`` options and every controller's ``predict``.

The strategies and the checks are :mod:`benchmarks.fuzz`'s (its docstring states the
property). Here they run derandomized: the same 12,000 cases on every run (2,500 + 5,000 +
1,500 + 3,000, :data:`benchmarks.fuzz.TEST_EXAMPLES`), so a commit passes or fails for good;
``python -m benchmarks fuzz`` draws new cases from a seed and also reports slow cases (nothing
here is timed). :data:`OUTCOMES` counts the cases by outcome (run with ``-s`` to see the
table). Environments are built once per ID wherever the kwargs do not matter, all with the
analytic (fast) sensors. The two oracle tests at the end check that an accepted value outside
its physical bound and a success at the first reset fail a case (issue 22).
"""

from __future__ import annotations

from collections import Counter

import gymnasium as gym
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from benchmarks import fuzz
from controllers.validate import Interval
from vsenvs.envs import cable_robot
from vsenvs.envs.cable_robot import CableRobotEnv

#: Outcomes of every generated case: ``(suite, "ok" | error type)``.
OUTCOMES: Counter[tuple[str, str]] = Counter()


def _settings(suite: str):
    return fuzz.hypothesis_settings(fuzz.TEST_EXAMPLES[suite], derandomize=True)


@pytest.mark.slow
@_settings("construct")
@given(case=fuzz.construction(), seed=fuzz.seeds)
# Found by a random run: a ZeroDivisionError in the servo's path search at the first step.
@example(case=("vsenvs/IBVS3D-v1", {"joint_speed_limit": 1e-12}), seed=0)
def test_any_constructor_kwargs_build_a_valid_env_or_are_named(case, seed):
    env_id, kwargs = case
    OUTCOMES["construct", fuzz.check_construction(env_id, kwargs, seed)] += 1


@pytest.fixture(scope="module")
def fixtures() -> fuzz.Fixtures:
    made = fuzz.Fixtures.make()
    yield made
    made.close()


@_settings("step")
@given(data=st.data())
def test_any_action_steps_to_a_valid_state_or_is_named(fixtures, data):
    OUTCOMES["step", fuzz.step_case(data, fixtures)] += 1


@_settings("reset")
@given(data=st.data())
def test_any_reset_options_reset_or_are_named(fixtures, data):
    OUTCOMES["reset", fuzz.reset_case(data, fixtures)] += 1


@_settings("predict")
@given(data=st.data())
def test_any_observation_gives_a_valid_action_or_is_named(fixtures, data):
    OUTCOMES["predict", fuzz.predict_case(data, fixtures)] += 1


def test_the_oracle_fails_a_value_accepted_outside_its_bound(monkeypatch):
    """The bound read is the class's ``KWARG_BOUNDS``: narrowed there (the validation still
    accepts 0.04 m), an accepted value outside it is a failure, not an outcome."""
    narrow = {**CableRobotEnv.KWARG_BOUNDS, "success_tolerance": Interval(0.0, 0.02)}
    monkeypatch.setattr(CableRobotEnv, "KWARG_BOUNDS", narrow)
    with pytest.raises(AssertionError, match="success_tolerance=0.04 outside its bound"):
        fuzz.check_construction("vsenvs/CableRobot-v1", {"success_tolerance": 0.04}, 0)
    assert fuzz.check_construction("vsenvs/CableRobot-v1", {"success_tolerance": 0.02}, 0) == "ok"


def test_the_oracle_fails_a_success_at_reset_unless_a_start_kwarg_asks_for_it(monkeypatch):
    """A tolerance the validation let through (widened here) that the default start meets
    is a failure; a start put at the goal by the kwargs is not."""
    wide = Interval(0.0, 1e308, low_open=True)
    monkeypatch.setitem(cable_robot.KWARG_BOUNDS, "success_tolerance", wide)
    with pytest.raises(AssertionError, match="succeeds at reset"):
        fuzz.check_construction("vsenvs/CableRobot-v1", {"success_tolerance": 1e308}, 0)
    at_goal = {"p_start": cable_robot.PT}
    env = gym.make("vsenvs/CableRobot-v1", **at_goal)
    assert env.reset(seed=0)[1]["is_success"]  # the ball starts at p_ref
    env.close()
    assert fuzz.check_construction("vsenvs/CableRobot-v1", at_goal, 0) == "ok"


def teardown_module() -> None:
    """The counts of this run (shown with ``pytest -s``)."""
    print("\n" + fuzz.table(OUTCOMES))
