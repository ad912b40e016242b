"""``python -m benchmarks robust``: the worst-case search keeps its budget, its worst context
replays, its record is valid JSON, and bad arguments are argparse errors."""

from __future__ import annotations

import ast
import json
import re

import gymnasium as gym
import numpy as np
import pytest

from benchmarks import robust, worst_case
from vsenvs.catalog import DECLARATIONS

ENV_ID = "vsenvs/IBVS3D-v1"
POLICY = "Lyapunov gain (Prop. 3)"
#: Two cheap searches: IBVS3D's worst case fails (an intrinsics error), the cable's succeeds late.
CASES = [(ENV_ID, POLICY, 6, 3), ("vsenvs/CableRobot-v1", "CableMFPT", 5, 0)]


@pytest.mark.parametrize("budget", [5, 6, 7, 12, 13, 40, 41, 97, 200])
@pytest.mark.parametrize("dims", [1, 2, 4, 8])
def test_the_population_plan_never_exceeds_the_budget(budget, dims):
    size, generations = worst_case.population_plan(budget, dims)
    assert size >= 5 and generations >= 0
    assert size * (generations + 1) <= budget


def test_a_context_is_rounded_to_its_resolution_inside_its_box():
    features = worst_case.free_features(gym.make("vsenvs/PBVSArm-v1").unwrapped.context_space)
    low, high = (np.array([getattr(f, end) for f in features]) for end in ("low", "high"))
    for x in np.random.default_rng(0).uniform(-1.0, 1.0, size=(50, len(features))):
        values = np.array(list(worst_case.context_of(x, features).values()))
        exact = low + (x + 1.0) * (high - low) / 2.0
        assert np.all((low <= values) & (values <= high))
        assert np.all(np.abs(values - exact) <= worst_case.RESOLUTION * (high - low))
    corners = worst_case.context_of(np.array([-1.0, 1.0] * (len(features) // 2)), features)
    assert list(corners.values()) == [[f.low, f.high][k % 2] for k, f in enumerate(features)]


def _replay(env_id: str, policy: str, context: dict[str, float], seed: int) -> float | None:
    """Time to tolerance (s) of the episode, or ``None`` without success: an independent loop."""
    env = gym.make(env_id, context=context, **worst_case.env_kwargs(env_id))
    policy = DECLARATIONS[env_id].policies[policy].build(env)
    obs, info = env.reset(seed=seed)
    assert info["context"] == pytest.approx(context)
    for k in range(1, env.spec.max_episode_steps + 1):
        obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        if info["is_success"]:
            return k * env.unwrapped.control_period
        if terminated or truncated:
            return None
    return None


@pytest.mark.parametrize(("env_id", "policy", "budget", "seed"), CASES)
def test_a_tiny_search_keeps_its_budget_and_its_worst_context_replays(
    env_id, policy, budget, seed, tmp_path, capsys
):
    argv = ["--env", env_id, "--policy", policy, "--budget", str(budget), "--seed", str(seed)]
    assert robust.main([*argv, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    name = env_id.removeprefix("vsenvs/")
    (row,) = [line for line in out.splitlines() if line.startswith(f"| {name} |")]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == policy and 1 <= int(cells[2]) <= budget
    context = ast.literal_eval(re.fullmatch(r"`(.*)`", cells[5]).group(1))
    space = gym.make(env_id).unwrapped.context_space
    assert set(context) == set(space.names)

    replayed = _replay(env_id, policy, context, seed)
    if cells[4].startswith("FAIL"):
        assert replayed is None
    else:
        period = gym.make(env_id).unwrapped.control_period
        assert replayed is not None and abs(replayed - float(cells[4])) <= period

    record = json.loads((tmp_path / "robust.json").read_text())
    (found,) = record["searches"]
    assert found["env_id"] == env_id and found["policy"] == policy
    assert found["episodes"] == len(found["played"]) <= budget
    assert found["worst"]["context"] == context
    assert found["worst"]["objective"] == max(e["objective"] for e in found["played"])
    assert found["played"][0]["context"] == space.nominal()
    assert {"theorem", "inside", "max_increase"} <= set(found["worst"]["envelope"])
    assert (tmp_path / "robust.md").read_text() in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--budget", "4"], "--budget: must be an integer >= 5"),
        (["--budget", "many"], "--budget: must be an integer >= 5"),
        (["--seed", "-1"], "--seed: must be an integer >= 0"),
        (["--env", "vsenvs/Nope-v1"], "--env: invalid choice"),
        (["--env", "vsenvs/PBVSArmGoal-v1"], "--env: invalid choice"),
        (["--env", ENV_ID, "--policy", "CableMFPT"], "--policy: ['CableMFPT'] is no policy"),
    ],
)
def test_bad_arguments_are_argparse_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        robust.main(argv)
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


def test_a_budget_below_the_smallest_population_is_a_value_error():
    law = DECLARATIONS[ENV_ID].policies[POLICY].build
    with pytest.raises(ValueError, match="budget"):
        worst_case.search(ENV_ID, POLICY, law, 4, 0)


def test_the_counter_stops_a_search_planned_beyond_its_budget(monkeypatch):
    """Even if the plan asked for more generations, no episode beyond the budget is played."""
    monkeypatch.setattr(worst_case, "population_plan", lambda budget, dims: (5, 10))
    law = DECLARATIONS["vsenvs/CableRobot-v1"].policies["CableMFPT"].build
    found = worst_case.search("vsenvs/CableRobot-v1", "CableMFPT", law, 7, 0)
    assert len(found.episodes) == 7 and found.quiet is not None


def test_by_default_every_classical_law_and_shipped_agent_is_searched():
    from benchmarks.agents import shipped_agents

    for env_id in robust.SEARCHABLE:
        plan = robust.policies_of(env_id, None)
        laws, agents = list(DECLARATIONS[env_id].policies), list(shipped_agents(env_id))
        assert list(plan) == laws + agents
    assert "SB3 PPO (trained on set)" in robust.policies_of("vsenvs/IBVS3D-v1", None)
    chosen = robust.policies_of("vsenvs/IBVS3D-v1", ["SB3 PPO", "Lyapunov gain (Prop. 3)"])
    assert list(chosen) == ["SB3 PPO", "Lyapunov gain (Prop. 3)"]


class _Scripted(gym.Wrapper):
    """The wrapped env with ``info["is_success"]`` scripted, its episode cut at the script's
    end: the search judges what the script says, whatever the plant does."""

    def __init__(self, env: gym.Env, hits: list[bool]):
        super().__init__(env)
        self.hits, self.k = hits, 0

    def reset(self, **kwargs):
        self.k = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, _, _, info = self.env.step(action)
        info = {**info, "is_success": self.hits[self.k]}
        self.k += 1
        return obs, reward, False, self.k == len(self.hits), info


@pytest.mark.parametrize(
    ("env_id", "hits", "outcome", "steps_to_tolerance"),
    [
        ("vsenvs/CableRobot-v1", [False, True, False], "success", 2),
        ("vsenvs/CableRobot-v1", [True, False, True, True], "success", 1),
        ("vsenvs/CableRobotTracking-v1", [False, True, False], "off target at the end", None),
        ("vsenvs/CableRobotTracking-v1", [True, False, True, True], "success", 3),
        ("vsenvs/CableRobotTracking-v1", [True, True, True], "success", 1),
        ("vsenvs/CableRobotTracking-v1", [False, False, False], "time limit", None),
    ],
)
def test_an_episode_is_judged_by_its_tasks_success_rule(
    env_id, hits, outcome, steps_to_tolerance, monkeypatch
):
    """A regulation task needs one step on target, its time the first; a tracking task that
    holds its target must still be on it at the last step (the rule compare judges by), its
    time the one from which it stayed on target."""
    make = gym.make
    monkeypatch.setattr(worst_case.gym, "make", lambda *a, **k: _Scripted(make(*a, **k), hits))
    env = make(env_id)
    law = DECLARATIONS[env_id].policies["CableMFPT"].build(env)
    period = env.unwrapped.control_period
    episode = worst_case.play(env_id, env.unwrapped.context_space.nominal(), law, 0)
    assert episode.outcome == outcome and episode.steps == len(hits)
    if steps_to_tolerance is not None:
        assert episode.time_to_tolerance == pytest.approx(steps_to_tolerance * period)
        assert episode.objective == episode.time_to_tolerance
    else:
        assert episode.time_to_tolerance is None
        limit = env.spec.max_episode_steps * period
        assert episode.objective == pytest.approx(limit * (1 + worst_case.FAIL_PENALTY))


def test_no_law_has_an_envelope_where_the_target_keeps_moving():
    """The theorems are about a fixed target: the tracking tasks that hold a moving one get no
    envelope, the regulation tasks and the PBVS tracking task (its board still until reached)
    keep theirs."""
    from benchmarks.envelopes import envelope_for

    for env_id in robust.SEARCHABLE:
        env = gym.make(env_id, **worst_case.env_kwargs(env_id))
        laws = [spec.build(env) for spec in DECLARATIONS[env_id].policies.values()]
        envelopes = [envelope_for(law, env) for law in laws]
        if DECLARATIONS[env_id].success == "held":
            assert envelopes == [None] * len(laws)
        elif env_id != "vsenvs/IBVS2DArm-v1":  # the classical 2-D law has no theorem here
            assert any(e is not None for e in envelopes)


def test_the_certified_curve_is_checked_up_to_the_first_step_on_target():
    """Remark 1's curve bounds |y| until the tolerance is reached; the noise floor after it
    crosses any decaying curve and is not a crossing. A crossing before it is reported."""
    from benchmarks.envelopes import CertifiedTime

    rate, tolerance, period = 1.0, 0.01, 0.1

    def ratio(errors: list[float]) -> float:
        check = CertifiedTime(rate, tolerance, period)
        check.start({"error_true": np.array([1.0])})
        for e in errors:
            check.step({"error_true": np.array([e]), "is_success": e <= tolerance})
        return check.result(True, None)["max_ratio_to_curve"]

    curve = np.exp(-rate * period * np.arange(1, 200))
    below = [float(c) for c in 0.5 * curve if c > tolerance]
    assert ratio(below + [0.009] + [0.005] * 100) == pytest.approx(1.0)  # never above it
    assert ratio([2.0 * float(curve[0])] + below + [0.009]) == pytest.approx(2.0)
