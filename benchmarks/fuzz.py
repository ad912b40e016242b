"""Property-based fuzzing of every user input with a new seed: a table of outcomes.

``python -m benchmarks fuzz [--examples N] [--seed S]`` draws ``N`` cases of each suite of
``tests/test_fuzz.py`` (issue 12): every ID's constructor kwargs (``construct``), ``step``
actions (``step``), ``reset`` options (``reset``) and every controller's ``predict``
(``predict``). A case must end in a valid result (finite observations inside their space,
finite rewards, finite actions in [-1, 1]) or in a ``ValueError`` / ``TypeError`` whose message
names the offending input (for kwargs: at construction, or at the first reset where only a
start draw can tell); anything else, or a case slower than :data:`HANG`, is a failure. So are
two accepted constructions (issue 22): a kwarg value outside its physical bound (the class's
``KWARG_BOUNDS``, read here, not restated), and a regulation or goal task that succeeds at
its first reset although no start kwarg (:data:`START_KWARGS`) put the start at the goal. The
table counts the cases by suite and outcome; the failures' messages follow, and the exit
status is 1 if there is any. The test suite runs the same strategies and checks
derandomized (the same cases on every run, so a commit passes or fails for good); this
command draws new ones from ``--seed`` (default: a random seed, printed, so a run can be
repeated). Needs hypothesis (the ``test`` extra).
"""

from __future__ import annotations

import inspect
import math
import secrets
import time
import warnings
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import load_env_creator
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import controllers
import vsenvs
from benchmarks import command_parser
from controllers import validate
from vsenvs.catalog import DECLARATIONS

#: Longest a case may take (s) before this command counts it as a hang (the tests time nothing).
HANG = 5.0
#: Cases of each suite in ``tests/test_fuzz.py``: 12,000 in all.
TEST_EXAMPLES = {"construct": 2500, "step": 5000, "reset": 1500, "predict": 3000}
#: Template parameters the tasks fill in themselves (not user kwargs).
_INTERNAL = {"sim", "plant", "frame_ok", "servo_site"}
#: Kwargs that place the start: with one of them given, success at the reset may be asked for.
START_KWARGS = {
    "start_translation",
    "start_rotation",
    "initial_rotation_deg",
    "initial_translation",
    "p_start",
    "p_ref",
}
#: Kwargs whose stated bound holds at another kwarg's default: the cable's fixed points keep
#: the ball below the paper's motors, other ``motors`` move that band.
_BOUND_AT_DEFAULT = {"p_start": "motors", "p_ref": "motors"}
#: Choice strings of the analytic sensors and the other kwargs (rendered sensors left out: slow).
_WORDS = ["CAM-a", "CAM-b", "random", "ideal", "iiwa7", "svd", "nominal", "box", "keypoints"]
_WORDS += ["points", "position", "rgb_array", "depth_array", "paper", "x", ""]


def hypothesis_settings(n: int, *, derandomize: bool) -> settings:
    """``n`` cases, no deadline and no example database; ``derandomize``: the same every run."""
    return settings(
        max_examples=n,
        deadline=None,
        database=None,
        derandomize=derandomize,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


def user_kwargs(env_id: str) -> dict[str, Any]:
    """The constructor kwargs of ``env_id`` and their defaults, through the class hierarchy."""
    cls = load_env_creator(gym.spec(env_id).entry_point)
    kwargs: dict[str, Any] = {}
    for klass in reversed(cls.__mro__):
        init = klass.__dict__.get("__init__")
        if init is None or not klass.__module__.startswith("vsenvs"):
            continue
        for p in inspect.signature(init).parameters.values():
            named = p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and p.name != "self"
            if named and p.default is not p.empty and p.name not in _INTERNAL:
                kwargs[p.name] = p.default
    return kwargs


KWARGS = {env_id: user_kwargs(env_id) for env_id in vsenvs.ENV_IDS}

# -- strategies --------------------------------------------------------------------------------
numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**12), 10**12),
    st.sampled_from([0, 1, -1, 1e-12, 1e12, 1e300, -1e300, math.nan, math.inf, 2.5]),
)
junk = st.one_of(
    st.none(),
    st.booleans(),
    numbers,
    st.text(max_size=6),
    st.sampled_from(_WORDS),
    st.lists(numbers, max_size=7).map(tuple),
    st.lists(st.lists(numbers, min_size=2, max_size=3), min_size=1, max_size=3).map(tuple),
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=2, max_side=4)),
)
seeds = st.integers(0, 2**31 - 1)
env_ids = st.sampled_from(vsenvs.ENV_IDS)
#: Arrays of any shape and of any dtype, numeric or not.
arrays = hnp.arrays(
    dtype=st.sampled_from(
        [np.float64, np.float32, np.float16, np.int64, np.int8, np.bool_, np.complex128, "U3"]
    ),
    shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=7),
)
reset_options = st.one_of(
    st.none(),
    st.just({}),
    st.dictionaries(st.one_of(st.text(max_size=8), numbers), junk, min_size=1, max_size=3),
    junk,
)
_floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


@st.composite
def mutated(draw: st.DrawFn, default: Any) -> Any:
    """A value near ``default``: scaled, negated or perturbed entries of the same shape."""
    if isinstance(default, bool) or default is None or isinstance(default, str):
        return draw(junk)
    factor = draw(st.sampled_from([0.0, -1.0, 1e-3, 0.5, 2.0, 10.0, 1e3, math.nan, math.inf]))
    try:
        array = np.asarray(default, dtype=float) * factor
    except (TypeError, ValueError):
        return draw(junk)
    if isinstance(default, int | float):
        return type(default)(array) if np.isfinite(array) else float(array)
    return tuple(map(tuple, array)) if array.ndim == 2 else tuple(array.tolist())


@st.composite
def construction(draw: st.DrawFn) -> tuple[str, dict[str, Any]]:
    """An ID and one or two of its kwargs, junk or mutated defaults (sometimes an unknown one)."""
    env_id = draw(env_ids)
    defaults = KWARGS[env_id]
    names = draw(st.lists(st.sampled_from(sorted(defaults)), min_size=1, max_size=2, unique=True))
    kwargs = {
        n: draw(junk if draw(st.integers(0, 2)) == 0 else mutated(defaults[n])) for n in names
    }
    if draw(st.integers(0, 9)) == 0:  # sometimes a kwarg the environment does not have
        kwargs[draw(st.sampled_from(["colour", "seed", "tolerence"]))] = draw(junk)
    return env_id, kwargs


def shaped(shape: tuple[int, ...]) -> st.SearchStrategy:
    """Arrays of the action's shape: in range, beyond it, huge, NaN or inf, of any float type."""
    elements = st.one_of(st.floats(-1.0, 1.0), _floats)
    dtype = st.sampled_from([np.float64, np.float32, np.float16])
    return st.tuples(hnp.arrays(np.float64, shape, elements=elements), dtype).map(
        lambda array_dtype: array_dtype[0].astype(array_dtype[1])
    )


def action_for(env: gym.Env) -> st.SearchStrategy:
    """An action for ``env``: of its shape (any values, any float type), any array, or junk."""
    return st.one_of(shaped(env.action_space.shape), arrays, junk)


def _samples(draw: st.DrawFn, space: gym.spaces.Box, n: int | None = None) -> np.ndarray:
    """``space.sample()`` (``n`` stacked ones if given), the space seeded from the draw: the
    case is a function of hypothesis's choices alone."""
    space.seed(draw(st.integers(0, 2**32 - 1)))
    if n is None:
        return space.sample().astype(np.float64)
    return np.stack([space.sample() for _ in range(n)])


@st.composite
def observation(draw: st.DrawFn, space: gym.Space) -> Any:
    """An observation of ``space`` that is valid, extreme, NaN, reshaped, batched or partial."""
    if isinstance(space, gym.spaces.Dict):
        keys = draw(st.lists(st.sampled_from(list(space)), unique=True, max_size=len(space)))
        keys = keys if draw(st.booleans()) else list(space)
        return {key: draw(observation(space[key])) for key in keys}
    kind = draw(st.sampled_from(["sample", "scaled", "values", "shape", "batch", "junk"]))
    if kind == "sample":
        return _samples(draw, space)
    if kind == "scaled":
        factor = draw(st.sampled_from([0.0, -1.0, 1e-300, 1e3, 1e150, 1e300]))
        return _samples(draw, space) * factor
    if kind == "values":
        return draw(hnp.arrays(np.float64, space.shape, elements=_floats))
    if kind == "batch":
        n = draw(st.integers(1, 3))
        return _samples(draw, space, n) * draw(st.sampled_from([1.0, 1e200]))
    if kind == "shape":
        return draw(hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=3, max_side=30)))
    return draw(junk)


# -- oracles -----------------------------------------------------------------------------------
def finite_in_space(space: gym.Space, value: Any) -> bool:
    """``value`` lies in ``space`` and every entry is finite."""
    parts = value.values() if isinstance(value, dict) else [value]
    return space.contains(value) and all(np.all(np.isfinite(p)) for p in parts)


def named_error(suite: str, error: Exception, names: list[str]) -> str:
    """The outcome of a ValueError/TypeError naming one of ``names``; anything else fails."""
    if not isinstance(error, ValueError | TypeError):
        raise error
    message = str(error)
    named = any(name in message or name.replace("_", " ") in message for name in names)
    assert named, f"{suite}: {message!r} names none of {names}"
    return type(error).__name__


def outside_bound(bound: Any, value: Any) -> bool:
    """Whether ``value`` is numeric and has an entry outside ``bound``, a
    :class:`~controllers.validate.Interval` (every entry) or a tuple of them (entry ``i`` of
    the value's first axis in ``bound[i]``, None: any); a value of another shape, or not a
    number, is judged by the validation alone (False)."""
    if isinstance(value, str | bytes | bool | None):
        return False
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    if isinstance(bound, validate.Interval):
        return not all(map(bound.contains, array.ravel()))
    if array.ndim == 0 or len(array) != len(bound):
        return False
    return any(
        part is not None and not all(map(part.contains, np.ravel(row)))
        for part, row in zip(bound, array, strict=True)
    )


def check_accepted(env_id: str, cls: type, kwargs: dict[str, Any], info: dict[str, Any]) -> None:
    """The accepted construction ``kwargs`` of ``env_id`` (reset: ``info``) keep every value
    inside its physical bound and, for a regulation or goal task, do not succeed at the reset
    unless a start kwarg was given."""
    bounds = getattr(cls, "KWARG_BOUNDS", {})
    for name, value in kwargs.items():
        if _BOUND_AT_DEFAULT.get(name) in kwargs:
            continue
        assert not (name in bounds and outside_bound(bounds[name], value)), (
            f"construct: {env_id} accepted {name}={value!r} outside its bound"
        )
    kind = DECLARATIONS[env_id].kind
    if kind != "tracking" and not START_KWARGS & set(kwargs):
        assert not info.get("is_success"), f"construct: {env_id} succeeds at reset with {kwargs}"


def _check_steps(env: gym.Env, steps: int, seed: int) -> None:
    observation_, _ = env.reset(seed=seed)
    assert finite_in_space(env.observation_space, observation_), observation_
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
        observation_, reward, terminated, truncated, _ = env.step(action)
        assert finite_in_space(env.observation_space, observation_), observation_
        assert math.isfinite(reward), reward
        if terminated or truncated:
            env.reset(seed=seed)


def check_construction(env_id: str, kwargs: dict[str, Any], seed: int) -> str:
    """Build ``env_id`` with ``kwargs``, reset at ``seed`` and take two random steps."""
    cls = load_env_creator(gym.spec(env_id).entry_point)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            env = cls(**kwargs)
        except Exception as error:  # noqa: BLE001 -- the kind is the property under test
            return named_error("construct", error, list(kwargs))
        try:
            try:
                _, info = env.reset(seed=seed)
            except Exception as error:  # noqa: BLE001 -- a start the kwargs make impossible
                return named_error("construct", error, list(kwargs))
            check_accepted(env_id, cls, kwargs, info)
            _check_steps(env, 2, seed)
        finally:
            env.close()
    return "ok"


def check_step(env: gym.Env, action: Any) -> str:
    """One ``step`` of ``action`` (a reset if the episode ends)."""
    try:
        observation_, reward, terminated, truncated, _ = env.step(action)
    except Exception as error:  # noqa: BLE001
        return named_error("step", error, ["action"])
    assert finite_in_space(env.observation_space, observation_), observation_
    assert math.isfinite(reward), reward
    if terminated or truncated:
        env.reset()
    return "ok"


def check_reset(env: gym.Env, options: Any) -> str:
    """One ``reset`` with ``options``."""
    try:
        observation_, _ = env.reset(options=options)
    except Exception as error:  # noqa: BLE001
        return named_error("reset", error, ["options"])
    assert finite_in_space(env.observation_space, observation_), observation_
    return "ok"


def check_predict(policy: Any, env: gym.Env, observation_: Any) -> str:
    """One ``predict`` of ``policy`` (made for ``env``) on ``observation_``."""
    names = ["observation", *getattr(env.observation_space, "keys", list)()]
    try:
        action, _ = policy.predict(observation_)
    except Exception as error:  # noqa: BLE001
        return named_error("predict", error, names)
    action = np.asarray(action)
    assert action.shape[-1:] == env.action_space.shape, action.shape
    assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0), action
    return "ok"


# -- the environments and policies the suites share ---------------------------------------------
POLICIES = {
    "PBVSMFPT": ("vsenvs/PBVSArm-v1", controllers.PBVSMFPT.from_env),
    "PBVSGradient": ("vsenvs/PBVSArm-v1", controllers.PBVSGradient.from_env),
    "CableMFPT": ("vsenvs/CableRobot-v1", controllers.CableMFPT.from_env),
    "IBVSLyapunovGain": ("vsenvs/IBVS3D-v1", controllers.IBVSLyapunovGain.from_env),
    "IBVSClassic": ("vsenvs/IBVS3D-v1", controllers.IBVSClassic.from_env),
    "IBVS2DClassic": ("vsenvs/IBVS2DArm-v1", controllers.IBVS2DClassic.from_env),
}


@dataclass
class Fixtures:
    """One environment per ID (default kwargs, reset at ``seed``) and a policy per
    :data:`POLICIES` entry, built on them: the step, reset and predict suites reuse them."""

    envs: dict[str, gym.Env]
    policies: dict[str, tuple[Any, gym.Env]]

    @classmethod
    def make(cls, seed: int = 0) -> Fixtures:
        envs = {env_id: gym.make(env_id, disable_env_checker=True) for env_id in vsenvs.ENV_IDS}
        for env in envs.values():
            env.reset(seed=seed)
        policies = {name: (make(envs[i]), envs[i]) for name, (i, make) in POLICIES.items()}
        return cls(envs, policies)

    def close(self) -> None:
        for env in self.envs.values():
            env.close()


def construct_case(data: st.DataObject, fixtures: Fixtures) -> str:
    """A ``construct`` case: :func:`construction` and a seed, :func:`check_construction`."""
    del fixtures
    env_id, kwargs = data.draw(construction(), label="case")
    return check_construction(env_id, kwargs, data.draw(seeds, label="seed"))


def step_case(data: st.DataObject, fixtures: Fixtures) -> str:
    """A ``step`` case: an ID and :func:`action_for` its env, :func:`check_step`."""
    env = fixtures.envs[data.draw(env_ids, label="env_id")]
    return check_step(env, data.draw(action_for(env), label="action"))


def reset_case(data: st.DataObject, fixtures: Fixtures) -> str:
    """A ``reset`` case: an ID and :data:`reset_options`, :func:`check_reset`."""
    env = fixtures.envs[data.draw(env_ids, label="env_id")]
    return check_reset(env, data.draw(reset_options, label="options"))


def predict_case(data: st.DataObject, fixtures: Fixtures) -> str:
    """A ``predict`` case: a policy and an :func:`observation` of its env, :func:`check_predict`."""
    policy, env = fixtures.policies[data.draw(st.sampled_from(sorted(POLICIES)), label="policy")]
    return check_predict(policy, env, data.draw(observation(env.observation_space)))


SUITES: dict[str, Callable[[st.DataObject, Fixtures], str]] = {
    "construct": construct_case,
    "step": step_case,
    "reset": reset_case,
    "predict": predict_case,
}


def table(outcomes: Counter[tuple[str, str]]) -> str:
    """Markdown: cases by suite and outcome, and the total."""
    rows = [f"| {suite} | {outcome} | {n} |" for (suite, outcome), n in sorted(outcomes.items())]
    header = ["| suite | outcome | cases |", "| --- | --- | ---: |"]
    return "\n".join([*header, *rows, f"| all | | {sum(outcomes.values())} |"])


def run_suite(
    suite: str, examples: int, seed: int, fixtures: Fixtures
) -> tuple[Counter[tuple[str, str]], list[str]]:
    """``examples`` random cases of ``suite`` from ``seed``: their outcomes and the failures'
    messages (a failure is counted, not shrunk, and the run goes on)."""
    outcomes: Counter[tuple[str, str]] = Counter()
    failures: list[str] = []

    @hypothesis_seed(seed)
    @settings(hypothesis_settings(examples, derandomize=False), phases=[Phase.generate])
    @given(data=st.data())
    def cases(data: st.DataObject) -> None:
        start = time.perf_counter()
        try:
            outcome = SUITES[suite](data, fixtures)
        except Exception as error:  # noqa: BLE001 -- every failure is counted and reported
            outcome = f"FAIL {type(error).__name__}"
            failures.append(f"{suite}: {type(error).__name__}: {error}")
        elapsed = time.perf_counter() - start
        if elapsed > HANG:
            outcome = "FAIL hang"
            failures.append(f"{suite}: a case took {elapsed:.1f} s (> {HANG} s)")
        outcomes[suite, outcome] += 1

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "overflow encountered in cast", RuntimeWarning)  # float16
        warnings.filterwarnings("error", category=RuntimeWarning, module="controllers")  # as pytest
        cases()
    return outcomes, failures


def main(argv: list[str]) -> int:
    parser = command_parser("fuzz", __doc__)
    parser.add_argument("--examples", type=int, default=500, help="cases of each suite")
    parser.add_argument("--seed", type=int, default=None, help="seed (default: a random one)")
    parser.add_argument(
        "--suite", choices=sorted(SUITES), action="append", help="only this suite (repeatable)"
    )
    args = parser.parse_args(argv)
    if args.examples < 1:
        parser.error(f"--examples must be a positive integer, got {args.examples}")
    if args.seed is not None and not 0 <= args.seed < 2**32:
        parser.error(f"--seed must be in [0, 2**32), got {args.seed}")
    seed = secrets.randbits(32) if args.seed is None else args.seed
    fixtures = Fixtures.make(seed)
    outcomes: Counter[tuple[str, str]] = Counter()
    failures: list[str] = []
    try:
        for suite in args.suite or list(SUITES):
            counts, failed = run_suite(suite, args.examples, seed, fixtures)
            outcomes.update(counts)
            failures += failed
    finally:
        fixtures.close()
    print(f"## Fuzz: {args.examples} cases of each suite, seed {seed}\n")
    print(table(outcomes))
    if failures:
        repeat = f"python -m benchmarks fuzz --examples {args.examples} --seed {seed}"
        repeat += "".join(f" --suite {suite}" for suite in args.suite or [])
        print(f"\nfailed cases: {len(failures)} (repeat: {repeat})")
        print("\n".join(f"- {line}" for line in dict.fromkeys(failures)))
    return 1 if failures else 0
