"""Training through rl-baselines3-zoo (benchmarks/train.py) and the shipped agents."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import yaml
from scipy.stats import fisher_exact

import vsenvs
from benchmarks import train
from benchmarks.agents import MODELS
from vsenvs import agents
from vsenvs.catalog import DECLARATIONS

#: The agents shipped in benchmarks/models/ (env id, algo): every zip its manifest lists.
SHIPPED = sorted(
    (env_id, algo) for env_id in vsenvs.ENV_IDS for algo in agents.shipped_zips(MODELS, env_id)
)
#: (env id, algo) of every agent shipped as trained on the "train" set.
SHIPPED_ON_SET = sorted(
    (env_id, algo)
    for env_id in vsenvs.ENV_IDS
    for algo in agents.shipped_zips(MODELS, env_id, "train")
)
#: Episodes of a shipped agent replayed (the record's first seeds): a chaotic trajectory may
#: end differently on another CPU, so the replay is compared with the record as a success
#: count (:func:`same_success_rate`), not episode by episode.
REPLAYS = 8
#: Level of that comparison: an agent with its recorded success rate fails it with probability
#: at most 1e-4.
SAME_RATE_LEVEL = 1e-4
PPO_SMOKE = ["n_envs:1", "n_steps:128", "batch_size:64"]
#: Few-hundred-step runs: two small rollouts (PPO); SAC + HER and TQC update after 200 steps
#: (HER samples goals from finished episodes, 100 steps in training).
SMOKE = [
    ("vsenvs/CableRobot-v1", "ppo", 256, PPO_SMOKE),
    ("vsenvs/PBVSArmTracking-v1", "ppo", 256, PPO_SMOKE),
    ("vsenvs/IBVS3DTracking-v1", "ppo", 256, PPO_SMOKE),
    ("vsenvs/IBVS3D-v1", "ppo", 256, PPO_SMOKE),
    ("vsenvs/PBVSArm-v1", "ppo", 256, PPO_SMOKE),
    ("vsenvs/IBVS3DGoal-v1", "sac", 300, ["learning_starts:200", "batch_size:32"]),
    ("vsenvs/CableRobot-v1", "tqc", 300, ["learning_starts:200", "batch_size:32"]),
]


@pytest.mark.slow
@pytest.mark.parametrize(("env_id", "algo", "steps", "overrides"), SMOKE)
def test_short_training_run_saves_a_model_that_reloads_and_acts(
    tmp_path, env_id, algo, steps, overrides
):
    argv = ["--env", env_id, "--algo", algo, "--steps", str(steps), "--out", str(tmp_path)]
    argv += ["--evals", "1", "--eval-episodes", "1", "--final-episodes", "1"]
    keep = "best" if algo == "ppo" else "final"  # both ways of choosing the shipped model
    assert train.main([*argv, "--keep", keep, "--hyperparams", *overrides]) == 0
    folder = train.model_dir(env_id, algo, tmp_path)
    record = json.loads((folder / "record.json").read_text())
    assert record["algo"] == algo and record["env_id"] == env_id
    assert record["kept"]["model"] == keep
    # The recorded command reproduces the agent: without where its logs and model went.
    assert "--out" not in record["command"] and f"--keep {keep}" in record["command"]
    assert record["training_steps"] == steps and record["final"]["episodes"] == 1
    assert record["learning_curve"] and len(record["learning_curve"][0]) == 3
    assert (folder / "learning_curve.png").stat().st_size > 0
    assert (folder / agents.zoo_name(env_id) / "config.yml").is_file()
    model = train.load_agent(env_id, algo, tmp_path)  # checked against tmp_path's manifest
    env = gym.make(env_id, **train.EVAL_KWARGS[env_id])
    observation, _ = env.reset(seed=0)
    action, _ = model.predict(observation, deterministic=True)
    assert env.action_space.contains(action)


def test_train_rejects_an_env_without_hyperparameters(capsys):
    with pytest.raises(SystemExit) as exit_:
        train.main(["--env", "vsenvs/IBVS3DGoal-v1", "--algo", "ppo"])
    assert exit_.value.code == 2 and "--env: no ppo hyperparameters" in capsys.readouterr().err


class _Trained(Exception):
    """Raised in place of the training subprocess: the run got past its checks."""


def _no_training(*args, **kwargs):
    raise _Trained


@pytest.mark.slow
def test_training_seeds_run_as_ray_tasks_and_come_back_here(tmp_path, capsys):
    """``--seeds 0-1 --ray local``: two rl_zoo3 runs as Ray tasks, each seed's model and
    record written here, each record's command reproducing that seed alone."""
    argv = ["--env", "vsenvs/CableRobot-v1", "--algo", "ppo", "--steps", "256", "--seeds", "0-1"]
    argv += ["--out", str(tmp_path), "--evals", "1", "--eval-episodes", "1"]
    argv += ["--final-episodes", "1", "--ray", "local", "--hyperparams", *PPO_SMOKE]
    assert train.main(argv) == 0
    zips = {}
    for seed in (0, 1):
        folder = train.model_dir("vsenvs/CableRobot-v1", "ppo", tmp_path / f"seed{seed}")
        record = json.loads((folder / "record.json").read_text())
        assert record["seed"] == seed and f"--seed {seed}" in record["command"]
        assert "--ray" not in record["command"] and "--seeds" not in record["command"]
        zip_path = next(folder.glob("*.zip"))
        zips[seed] = agents.verified_bytes(tmp_path / f"seed{seed}", zip_path)
    assert zips[0] != zips[1]  # two trainings, not one copied
    assert capsys.readouterr().out.count("wrote ") == 2


@pytest.mark.slow
def test_training_on_a_context_set_is_judged_on_held_out_plants(tmp_path):
    argv = ["--env", "vsenvs/CableRobot-v1", "--algo", "ppo", "--steps", "256", "--out"]
    argv += [str(tmp_path), "--evals", "1", "--eval-episodes", "1", "--final-episodes", "2"]
    assert train.main([*argv, "--context", "train", "--hyperparams", *PPO_SMOKE]) == 0
    folder = train.model_dir("vsenvs/CableRobot-v1", "ppo", tmp_path, "train")
    assert folder.is_relative_to(tmp_path / "context-train")
    record = json.loads((folder / "record.json").read_text())
    assert record["context"] == {"trained_on": "train", "final_on": "test"}
    assert record["env_kwargs"]["context"] == "train"  # what rl_zoo3 trained with
    assert record["env_kwargs"]["sensor"] == "position"  # the yml's other kwargs kept
    assert record["eval_env_kwargs"]["context"] == "test"
    assert "--context train" in record["command"]


def test_several_seeds_are_not_shipped_and_a_seed_is_one_or_the_other(capsys):
    with pytest.raises(SystemExit) as exit_:
        train.main(["--env", "vsenvs/CableRobot-v1", "--algo", "ppo", "--seeds", "0-4", "--ship"])
    assert exit_.value.code == 2 and "--ship takes one seed" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train._parser().parse_args(["--seed", "1", "--seeds", "0-4"])
    for bad in ("4-0", "1,1", "-1", "a"):
        with pytest.raises(SystemExit):
            train._parser().parse_args(["--seeds", bad])
    kept = train._reproducible(["--env", "E", "--seeds", "0-4", "--ray", "local", "--seed=3"])
    assert kept == ["--env", "E"]


def test_train_writes_to_a_scratch_folder_unless_shipping(monkeypatch, tmp_path, capsys):
    out = train._parser().parse_args(["--env", "vsenvs/CableRobot-v1", "--algo", "ppo"]).out
    assert out == train.SCRATCH and MODELS.resolve() not in out.resolve().parents
    with pytest.raises(SystemExit):  # --out and --ship exclude each other
        train._parser().parse_args(["--ship", "--out", str(tmp_path)])
    # Shipping refuses to replace a shipped agent, before training; --force goes on to train.
    monkeypatch.setattr(train.subprocess, "run", _no_training)
    ship = ["--env", "vsenvs/CableRobot-v1", "--algo", "ppo", "--ship"]
    with pytest.raises(SystemExit) as exit_:  # an argparse error, not a traceback
        train.main(ship)
    assert exit_.value.code == 2 and "pass --force" in capsys.readouterr().err
    with pytest.raises(_Trained):
        train.main([*ship, "--force"])
    with pytest.raises(_Trained):  # an agent not shipped yet
        train.main(["--env", "vsenvs/CableRobot-v1", "--algo", "tqc", "--ship"])
    # The agent trained on the 'train' set is another shipped agent, refused the same way.
    with pytest.raises(SystemExit) as exit_:
        train.main([*ship, "--context", "train"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "context-train" in err and "pass --force" in err
    # Only one plant or the 'train' set ship: the 'test' plants are the held-out ones.
    for context in ("test", "nominal", "extrapolate"):
        with pytest.raises(SystemExit) as exit_:
            train.main([*ship, "--context", context, "--force"])
        assert exit_.value.code == 2 and f"not on {context!r}" in capsys.readouterr().err
    assert "--ship" not in train._reproducible([*ship, "--force", "--out", "x"])


def test_train_refuses_observation_normalization_outside_the_policy(capsys):
    argv = ["--env", "vsenvs/CableRobot-v1", "--algo", "ppo", "--hyperparams", "normalize:True"]
    with pytest.raises(SystemExit) as exit_:
        train.main(argv)
    assert exit_.value.code == 2 and "norm_obs=False" in capsys.readouterr().err


def test_rl_zoo3_config_loads_safely():
    config = "!!python/object/apply:collections.OrderedDict\n- - - a\n    - 1\n  - - b\n    - [x]\n"
    assert yaml.load(config, Loader=train._ZooLoader) == {"a": 1, "b": ["x"]}
    with pytest.raises(yaml.constructor.ConstructorError):
        yaml.load("!!python/object/apply:os.getcwd []", Loader=train._ZooLoader)


def test_write_manifest_option_rewrites_the_manifest(monkeypatch, tmp_path, capsys):
    models = tmp_path / "models"
    (models / "ppo").mkdir(parents=True)
    (models / "ppo" / "a.zip").write_bytes(b"zip")
    monkeypatch.setattr(train, "MODELS", models)
    assert train.main(["--write-manifest"]) == 0
    assert list(agents.read_manifest(models)) == ["ppo/a.zip"]
    with pytest.raises(SystemExit):
        train.main([])  # --env and --algo are required otherwise


def test_failure_penalty_charges_failures_only():
    env = train.FailurePenalty(gym.make("vsenvs/CableRobot-v1"), penalty=7.0)
    env.reset(seed=0)
    # Winding every cable at full speed asks for lengths that need a slack cable.
    for _ in range(20):
        _, reward, terminated, truncated, info = env.step(-np.ones(3, dtype=np.float32))
        if terminated or truncated:
            break
    assert terminated and not info["is_success"]
    assert reward == pytest.approx(-np.linalg.norm(info["error_true"]) - 1.0 - 7.0)
    with pytest.raises(ValueError, match="penalty"):
        train.FailurePenalty(gym.make("vsenvs/CableRobot-v1"), penalty=-1.0)


class _Scripted(gym.Env):
    """Reward -1 per step; ``is_success`` from a script (to test the reward wrappers)."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self, successes: list[bool]) -> None:
        self.successes = iter(successes)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action):
        success = next(self.successes)
        return np.zeros(1, np.float32), -1.0, False, False, {"is_success": success}


def test_success_bonus_pays_steps_within_tolerance_only():
    env = train.SuccessBonus(_Scripted([False, True, False]), bonus=2.5)
    env.reset(seed=0)
    rewards = [env.step(np.zeros(1, np.float32))[1] for _ in range(3)]
    assert rewards == [-1.0, 1.5, -1.0]
    with pytest.raises(ValueError, match="bonus"):
        train.SuccessBonus(_Scripted([]), bonus=float("nan"))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("env_id", "algo", "context"),
    [(*agent, None) for agent in SHIPPED] + [(*agent, "train") for agent in SHIPPED_ON_SET],
)
def test_shipped_agent_loads_with_the_pinned_sb3_and_reproduces_its_record(env_id, algo, context):
    folder = train.model_dir(env_id, algo, context=context)
    record = json.loads((folder / "record.json").read_text())
    assert record["env_id"] == env_id and record["algo"] == algo
    final = record["final"]
    assert final["episodes"] == len(final["seeds"]) == len(final["successes"]) >= 20
    assert final["success_rate"] == pytest.approx(np.mean(final["successes"]))
    assert agents.model_path(MODELS, env_id, algo, context).stat().st_size < 5_000_000
    model = train.load_agent(env_id, algo, context=context)
    judged_on = record["eval_env_kwargs"].get("context")  # the held-out plants, if on a set
    assert judged_on == ("test" if context else None)
    replay = train.final_evaluation(model, env_id, final["seeds"][:REPLAYS], judged_on)
    record_count, replay_count = sum(final["successes"]), sum(replay["successes"])
    assert same_success_rate(record_count, final["episodes"], replay_count, REPLAYS), (
        f"{record_count}/{final['episodes']} recorded, {replay_count}/{REPLAYS} replayed"
    )


def same_success_rate(k1: int, n1: int, k2: int, n2: int) -> bool:
    """Whether ``k1`` of ``n1`` and ``k2`` of ``n2`` successes can be one success rate:
    Fisher's exact test (two-sided) does not reject at :data:`SAME_RATE_LEVEL`."""
    table = [[k1, n1 - k1], [k2, n2 - k2]]
    return bool(fisher_exact(table).pvalue >= SAME_RATE_LEVEL)


def test_same_success_rate_passes_one_rate_and_fails_a_broken_agent():
    assert same_success_rate(50, 50, 8, 8) and same_success_rate(50, 50, 5, 8)
    assert same_success_rate(45, 50, 5, 8) and same_success_rate(2, 20, 3, 8)
    assert not same_success_rate(50, 50, 3, 8)  # a 100 % agent that fails most replays
    assert not same_success_rate(0, 20, 6, 8)  # or a 0 % one that mostly succeeds


def test_every_task_ships_a_ppo_and_the_regulation_tasks_a_sac_agent():
    # IBVS2DArm-v1 demonstrates the composable core: its classical law is the reference.
    tasks = {d.id for d in DECLARATIONS.values() if d.kind != "goal" and d.train_kwargs}
    assert {env for env, algo in SHIPPED if algo == "ppo"} == tasks
    assert {env for env, algo in SHIPPED if algo == "sac"} >= {
        "vsenvs/CableRobot-v1",
        "vsenvs/PBVSArm-v1",
    }
    # Trained on the set: PPO, beside the PPO trained on one plant.
    assert {algo for _, algo in SHIPPED_ON_SET} == {"ppo"}
    assert {"vsenvs/CableRobot-v1"} <= {env for env, _ in SHIPPED_ON_SET} <= tasks
