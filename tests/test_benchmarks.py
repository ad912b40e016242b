"""The comparison harness (benchmarks/compare.py, protocol.py, report.py)."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import vsenvs
from benchmarks import compare, protocol, report
from benchmarks._evaluation import Job, wilson_interval
from benchmarks.agents import MODELS, SHIPPED_CONTEXTS
from vsenvs import agents
from vsenvs.catalog import DECLARATIONS, resolve

CABLE = "vsenvs/CableRobot-v1"


def test_wilson_interval_brackets_the_rate_and_stays_in_unit_interval():
    assert wilson_interval(0, 5)[0] == 0.0
    assert wilson_interval(5, 5)[1] == 1.0
    lo, hi = wilson_interval(7, 10)
    assert lo < 0.7 < hi
    # Reference value of the Wilson interval for 7/10 at z = 1.96.
    np.testing.assert_allclose((lo, hi), (0.3968, 0.8922), atol=1e-4)


def test_every_compared_env_is_declared_and_registered():
    assert set(protocol.POLICIES) <= set(vsenvs.ENV_IDS) == set(DECLARATIONS)
    for declaration in DECLARATIONS.values():
        assert (declaration.kind == "goal") == (declaration.task_of is not None)
        assert declaration.task.kind != "goal"
        if declaration.kind != "goal":
            assert set(declaration.policies) < set(protocol.POLICIES[declaration.id])
        for spec in declaration.policies.values():
            assert callable(resolve(spec.target))
        for condition in declaration.conditions.values():
            assert all(callable(resolve(wrapper)) for wrapper in condition.wrappers)


def _context(env_id: str, seed: int, **kwargs) -> dict[str, float]:
    env = gym.make(env_id, **kwargs)
    with contextlib.closing(env):
        return env.reset(seed=seed)[1]["context"]


def test_goal_variant_agents_run_under_their_task_conditions_and_plants():
    goals = [goal for goal in protocol.POLICIES if DECLARATIONS[goal].kind == "goal"]
    assert goals, "no goal-variant agent shipped"
    jobs = protocol.make_jobs(protocol.PROTOCOLS["quick"])
    for goal in goals:
        task = DECLARATIONS[goal].task
        conditions = {j.condition: j for j in jobs if j.env_id == goal}
        assert set(conditions) == {"nominal", *task.conditions, protocol.HELD_OUT}
        assert conditions["nominal"].env_kwargs == dict(task.nominal)
        assert conditions["nominal"].error_key == task.error_key
        held_out = conditions[protocol.HELD_OUT]
        assert held_out.env_kwargs == {**task.nominal, "context": "test"}
        assert held_out.error_key == task.error_key
        assert all(name.endswith("+ HER") for name in protocol.POLICIES[goal])
        # The same seed draws the same held-out plant on the variant as on its task.
        for seed in held_out.seeds[:2]:
            kwargs = held_out.env_kwargs
            assert _context(goal, seed, **kwargs) == _context(task.id, seed, **kwargs)


def test_every_protocol_has_a_held_out_row_per_env_and_policy_on_its_own_seeds():
    sizes = {name: len(p["held_out"]) for name, p in protocol.PROTOCOLS.items()}
    assert sizes["quick"] < 20 <= sizes["default"] < 100 <= sizes["full"]
    for name in protocol.PROTOCOLS:
        jobs = protocol.make_jobs(protocol.PROTOCOLS[name])
        rows = {(j.env_id, j.policy) for j in jobs if j.policy != "zero action"}
        held_out = [j for j in jobs if j.condition == protocol.HELD_OUT]
        assert {(j.env_id, j.policy) for j in held_out} == rows and len(held_out) == len(rows)
        for job in held_out:
            assert job.seeds == tuple(range(sizes[name])) and not job.wrappers
            nominal = DECLARATIONS[job.env_id].task.nominal
            assert job.env_kwargs == {**nominal, "context": "test"}
    # --seeds / --episodes set the plants too (one per seed).
    assert protocol.protocol_of(seeds=3)["held_out"] == (0, 1, 2)


def test_an_agent_trained_on_the_set_meets_the_one_trained_on_one_plant_on_the_same_plants():
    on_set = [
        (env_id, name)
        for env_id, policies in protocol.POLICIES.items()
        for name in policies
        if name.endswith(SHIPPED_CONTEXTS["train"])
    ]
    assert ("vsenvs/CableRobot-v1", "SB3 PPO (trained on set)") in on_set
    jobs = protocol.make_jobs(protocol.PROTOCOLS["default"])
    held_out = {(j.env_id, j.policy): j for j in jobs if j.condition == protocol.HELD_OUT}
    for env_id, name in on_set:
        one_plant = name.removesuffix(SHIPPED_CONTEXTS["train"])
        assert one_plant in protocol.POLICIES[env_id]
        mine, theirs = held_out[env_id, name], held_out[env_id, one_plant]
        assert (mine.seeds, mine.env_kwargs) == (theirs.seeds, theirs.env_kwargs)


def test_held_out_row_plays_one_test_plant_per_seed_and_logs_each_plant(tmp_path):
    """One policy's held-out job on the cable robot, run and logged as ``compare`` does: each
    logged context is the plant gym.make draws with context="test" for that seed, a fixed
    context replays it, and the table has the row."""
    jobs = protocol.make_jobs(protocol.protocol_of(quick=True, envs=[CABLE]))
    job = next(j for j in jobs if j.condition == protocol.HELD_OUT and j.policy == "CableMFPT")
    with report.EpisodeLog(tmp_path / report.LOG, resume=False) as log:
        finished, failure = report.run_logged([job], log, workers=1, ray_address=None)
    assert failure is None
    logged = report.read_log(tmp_path / report.LOG)
    assert list(logged) == [(CABLE, "CableMFPT", protocol.HELD_OUT, s) for s in job.seeds]
    assert [e.context for e in logged.values()] == [e.context for e in finished[0]]
    nominal = _context(CABLE, 0, **DECLARATIONS[CABLE].nominal)
    contexts = []
    for (*_, seed), episode in logged.items():
        drawn = _context(CABLE, seed, **job.env_kwargs)
        assert episode.context.keys() == drawn.keys() == nominal.keys()
        assert episode.context == pytest.approx(drawn, rel=1e-12, abs=1e-15)
        replayed = _context(CABLE, seed, **DECLARATIONS[CABLE].nominal, context=episode.context)
        assert replayed == pytest.approx(episode.context, rel=1e-12, abs=1e-15)
        contexts.append(tuple(episode.context.values()))
    assert len(set(contexts)) == len(job.seeds) and tuple(nominal.values()) not in contexts
    k = sum(e.success for e in logged.values())
    row = f"| CableRobot-v1 | CableMFPT | {protocol.HELD_OUT} | {k}/{len(job.seeds)} ("
    assert row in report.markdown_table(list(logged.values()))


@pytest.mark.slow
def test_quick_comparison_has_a_row_for_every_policy_and_environment(tmp_path, capsys):
    assert compare.main(["--quick", "--workers", "2", "--out", str(tmp_path)]) == 0
    table = (tmp_path / "compare.md").read_text()
    for env_id in protocol.PROTOCOLS["quick"]["envs"]:
        for policy in protocol.POLICIES[env_id]:
            for condition in ("nominal", protocol.HELD_OUT):
                row = f"| {env_id.removeprefix('vsenvs/')} | {policy} | {condition} |"
                expected = not (policy == "zero action" and condition == protocol.HELD_OUT)
                assert (row in table) == expected, row
    payload = json.loads((tmp_path / "compare.json").read_text())
    assert payload["provenance"]["git_commit"]
    episodes = payload["episodes"]
    assert all(e["steps"] > 0 for e in episodes)
    held_out = [e for e in episodes if e["condition"] == protocol.HELD_OUT]
    assert len(held_out) == len(protocol.PROTOCOLS["quick"]["held_out"]) * sum(
        len(set(protocol.POLICIES[env_id]) - {"zero action"})
        for env_id in protocol.PROTOCOLS["quick"]["envs"]
    )
    # The classical laws reach the tolerance on the nominal quick protocol; zero action does not.
    nominal = [e for e in episodes if e["condition"] == "nominal"]
    assert not any(e["success"] for e in nominal if e["policy"] == "zero action")
    assert all(
        e["success"]
        for e in nominal
        if e["policy"].startswith(("MFPT", "CableMFPT", "Lyapunov", "IBVS 2-D"))
    )
    assert sorted(tmp_path.glob("compare_*.png"))


@pytest.mark.slow
def test_ray_tasks_give_the_same_episodes_as_local_processes():
    from benchmarks._evaluation import run_jobs

    policy = "Lyapunov gain (Prop. 3)"
    jobs = [Job("vsenvs/IBVS3D-v1", policy, (0, 1), env_kwargs={"robot": "ideal"})]
    local = run_jobs(jobs, workers=1)
    on_ray = run_jobs(jobs, ray_address="local")
    assert [r.__dict__ for r in on_ray] == [r.__dict__ for r in local]


@pytest.mark.slow
def test_users_policy_and_agent_run_under_the_builtin_protocol_and_stdout_is_the_table(tmp_path):
    root = Path(__file__).resolve().parent.parent
    (tmp_path / "mymodule.py").write_text(
        "import controllers\n\n\ndef make(env):\n    return controllers.CableMFPT.from_env(env)\n"
    )
    zip_path = agents.model_path(MODELS, "vsenvs/CableRobot-v1", "ppo")  # trained on one plant
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "benchmarks", "compare", "--env", "vsenvs/CableRobot-v1"]
        + ["--policy", "mine=mymodule:make", "--agent", f"theirs={zip_path}"]
        + ["--quick", "--seeds", "0", "--workers", "2", "--out", str(out)],
        cwd=root,
        env={**os.environ, "PYTHONPATH": str(tmp_path)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    table = (out / "compare.md").read_text()
    assert "| CableRobot-v1 | mine | nominal |" in table
    assert "| CableRobot-v1 | theirs | nominal |" in table
    # stdout: the table, its legend and the files written, nothing else (no SB3 chatter).
    assert run.stdout.startswith(table)
    rest = run.stdout[len(table) :].split()
    assert rest[::2] == ["wrote"] * (len(rest) // 2) and len(rest) >= 8
    # Same protocol, seeds, conditions and plants: the user's copy of a law and of a shipped
    # agent give the built-in episodes exactly.
    episodes = json.loads((out / "compare.json").read_text())["episodes"]

    def of(policy):
        return [{**e, "policy": None} for e in episodes if e["policy"] == policy]

    assert of("mine") == of("CableMFPT") and len(of("mine")) == 5  # 3 conditions, held-out
    assert of("theirs") == of("SB3 PPO")
    assert any("mine" in line for line in (out / "compare_episodes.jsonl").read_text().splitlines())


@pytest.mark.slow
def test_speed_reports_every_row_the_split_against_its_floors_and_each_target(tmp_path, capsys):
    """A tiny ``speed`` run: every environment row, the PBVS split with its floors, and a verdict
    ("met" or the shortfall) for each target; the file equals stdout."""
    from benchmarks import speed

    argv = ["--steps", "5", "--rendered-steps", "2", "--repeats", "1", "--split-steps", "5"]
    argv += ["--ppo-steps", "0", "--physics-seconds", "0.01", "--out", str(tmp_path)]
    argv += ["--vector-sizes", "1", "4"]
    assert speed.main(argv) == 0
    out = capsys.readouterr().out
    assert out == (tmp_path / "speed.md").read_text()
    for env_id, kwargs, _ in speed.ROWS:
        assert speed._row_label(env_id, kwargs) in out
    targets = out.split("## Targets")[1].split("```")[0]
    cells = [
        [cell.strip() for cell in line.split("|")[4:6]]
        for line in targets.splitlines()
        if "| >=" in line or "| <=" in line
    ]
    vectored = sum(ppo or speed.batchable(i, kw) for i, kw, ppo in speed.ROWS)
    assert len(cells) == 11 + vectored  # + batched / sync of each vector row
    for verdict, why in cells:
        assert (verdict, why) == ("met", "") or (verdict.startswith("short by ") and why)
    assert "its floor (ms)" in out
    assert "N = 1 |" in out and "N = 4 |" in out
    assert "| IBVS3D-v1 (ideal, points) | batched (x sync) |" in out


@pytest.mark.parametrize(
    "kwargs",
    [{"sensor": "image", "image_size": (160, 128)}, {"sensor": "keypoints", "obs_type": "pixels"}],
)
def test_a_rendered_step_is_timed_over_the_renders_inside_it(kwargs):
    """The renders of the frames the steps made (the sensor's, a pixel observation's) are part
    of the steps: the step takes longer than they do, and not without bound."""
    from benchmarks import speed

    env = gym.make("vsenvs/PBVSArm-v1", **kwargs)
    rate, over = speed.step_over_render(env, 6)
    assert rate > 0 and 1.0 < over < 1e3


def test_speed_times_ppo_on_a_batch_beside_a_trivial_batch_and_single_envs():
    """The PPO rates of ``speed`` for an ID with a native batch; None for one without."""
    from benchmarks import speed

    row = speed.ppo_vector_row("vsenvs/IBVS3D-v1", {"robot": "ideal", "sensor": "points"}, 64)
    assert row is not None and set(row) == {"batched", "trivial", "singles"}
    assert all(rate > 0 for rate in row.values())
    assert speed.ppo_vector_row("vsenvs/CableRobot-v1", {"sensor": "position"}, 64) is None


@pytest.mark.parametrize(
    "on_target, ends, reached, held",
    [
        ([False, True], "terminated", True, True),  # regulation: the episode ends at its success
        ([False, True, False], "truncated", True, False),  # acquired, off target at the limit
        ([False, True, True], "truncated", True, True),  # acquired and kept to the time limit
        ([True, False, True], "truncated", True, True),  # lost on the way, on target at the end
        ([False, True, True], "terminated", True, True),  # ended on target (success ends it)
        ([False, True, False], "terminated", False, False),  # acquired, then lost: a failure
        ([False, False], "truncated", False, False),  # never within tolerance
        ([], "truncated", False, False),  # no step
    ],
)
def test_an_episode_is_a_success_under_its_task_rule(on_target, ends, reached, held):
    """A success counts from the first step on target, or where the target keeps moving
    (``"held"``) from the step after the last one off target."""
    from vsenvs.catalog import episode_success

    first = next((k for k, hit in enumerate(on_target) if hit), None)
    kept = max((k + 1 for k, hit in enumerate(on_target) if not hit), default=0)
    for rule, success, since in (("reached", reached, first), ("held", held, kept)):
        step = episode_success(rule, on_target, ends == "terminated")
        assert step == (since if success else None), rule
    with pytest.raises(ValueError, match="rule must be one of"):
        episode_success("once", on_target, False)


@pytest.mark.parametrize(
    "env_id, on_target, success",
    [
        ("vsenvs/CableRobotTracking-v1", [True, True, False], False),  # "held": kept, then lost
        ("vsenvs/CableRobotTracking-v1", [False, True, True], True),
        ("vsenvs/PBVSArmTracking-v1", [True, True, False], True),  # "reached": the board moves
    ],
)
def test_the_comparison_judges_an_episode_by_its_task_rule(env_id, on_target, success):
    from benchmarks._evaluation import Job, _Recorder, _summarise

    recorder = _Recorder("e")
    for k, target in enumerate(on_target):
        done = k == len(on_target) - 1
        info = {"e": 0.1, "is_success": target, "context": {}, "TimeLimit.truncated": done}
        recorder({"info": info, "actions": [np.zeros(2)], "i": 0, "done": done}, {})
    episode = _summarise(Job(env_id, "p", (0,), error_key="e"), 0, 0.1, recorder)
    assert episode.success is success
    assert (episode.time_to_tolerance is not None) is success


def test_a_declaration_with_an_unknown_success_rule_is_refused():
    from vsenvs.catalog import DECLARATIONS, declare

    fields = {
        "entry_point": "m:f",
        "max_episode_steps": 1,
        "paper": "",
        "summary": "",
        "noise_off": {},
    }
    with pytest.raises(ValueError, match="success must be one of"):
        declare(id="vsenvs/Nowhere-v1", kind="tracking", success="once", **fields)
    assert "vsenvs/Nowhere-v1" not in DECLARATIONS


def test_speed_times_every_configuration_a_native_batch_takes():
    """The vector rows of ``speed``: a batched ID's configurations its batch takes, not those
    it refuses (a rendered sensor), nor an ID without a batch."""
    from benchmarks import speed

    assert speed.batchable("vsenvs/IBVS2DArm-v1", {"sensor": "keypoints"})
    assert not speed.batchable("vsenvs/IBVS2DArm-v1", {"sensor": "image"})
    assert not speed.batchable("vsenvs/CableRobot-v1", {"sensor": "position"})
