"""The command line: ``python -m benchmarks`` and the arguments of ``compare``."""

from __future__ import annotations

import base64
import importlib.util
import json
import os
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from benchmarks import __main__ as cli
from benchmarks import compare, speed, train
from benchmarks.protocol import make_jobs, protocol_of

ROOT = Path(__file__).resolve().parent.parent


def test_help_lists_every_command_on_one_line_and_exits_0():
    run = subprocess.run(
        [sys.executable, "-m", "benchmarks", "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    expected = {p.stem for p in (ROOT / "benchmarks").glob("*.py") if "def main(" in p.read_text()}
    commands = cli.commands()
    assert set(commands) == expected - {"__main__"} and "compare" in commands
    lines = run.stdout.splitlines()
    for name, summary in commands.items():
        assert any(line.split()[:1] == [name] for line in lines), name
        assert summary and "\n" not in summary and "``" not in summary
    assert "``" not in run.stdout


@pytest.mark.parametrize("argv", [["bogus"], []])
def test_a_bad_or_missing_command_is_an_argparse_error(argv, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    assert exit_.value.code == 2
    assert "COMMAND" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["compare", "pbvs", "cable", "ibvs", "qp", "robust"])
def test_command_help_is_plain_text(command, capsys):
    module = __import__(f"benchmarks.{command}", fromlist=["main"])
    with pytest.raises(SystemExit) as exit_:
        module.main(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert f"python -m benchmarks {command}" in text
    for markup in ("``", ":class:", ":func:", ":data:", "SPEC", "DESIGN"):
        assert markup not in text, markup


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--workers", "0"], "--workers: must be an integer >= 1"),
        (["--workers", "-1"], "--workers: must be an integer >= 1"),
        (["--workers", "1.5"], "--workers: must be an integer >= 1"),
        (["--env", "vsenvs/Nope-v0"], "--env: invalid choice"),
        (["--policy", "mine"], "--policy: expected NAME=VALUE"),
        (["--policy", "mine=no_such_module_xyz:make"], "cannot import"),
        (
            ["--policy", "zero action=controllers:CableMFPT", "--env", "vsenvs/CableRobot-v1"],
            "taken",
        ),
        (["--agent", "a=/no/such.zip"], "not an SB3 zip"),
        (["--seeds", "5-2"], "--seeds: expected"),
        (["--seeds", "0,0"], "--seeds: expected"),
        (["--seeds", "0", "--episodes", "3"], "not allowed with"),
        (["--episodes", "0"], "--episodes: must be an integer >= 1"),
        (["--plants", "0"], "--plants: must be an integer >= 1"),
        (["--resume", "--overwrite"], "not allowed with"),
    ],
)
def test_bad_compare_arguments_are_argparse_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        compare.main(argv)
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    ("flag", "module", "extra"), [("--ray=local", "ray", "ray"), ("--video", "moviepy", "video")]
)
def test_a_missing_optional_extra_is_an_argparse_error_naming_it(
    flag, module, extra, monkeypatch, tmp_path, capsys
):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == module else real(name, *a)
    )
    with pytest.raises(SystemExit) as exit_:
        compare.main([flag, "--out", str(tmp_path)])
    assert exit_.value.code == 2
    assert f'pip install "vsenvs[{extra}]"' in capsys.readouterr().err
    assert not list(tmp_path.iterdir()), "no episode may run before the check"


def _protocol(argv: list[str]) -> dict:
    """The protocol ``compare argv`` runs (as its checks select it)."""
    args = compare._parser().parse_args(argv)
    return protocol_of(args.quick, args.full, args.env, args.seeds or args.episodes, args.plants)


def test_seeds_and_episodes_override_the_protocol_and_env_restricts_it():
    protocol = _protocol(["--quick", "--seeds", "3-5", "--env", "vsenvs/CableRobot-v1"])
    assert protocol["envs"] == ("vsenvs/CableRobot-v1",)
    assert protocol["nominal"] == protocol["condition"] == (3, 4, 5)
    assert _protocol(["--episodes", "3", "--full"])["condition"] == (0, 1, 2)
    assert _protocol(["--episodes", "3"])["held_out"] == (0, 1, 2)
    plants = _protocol(["--quick", "--seeds", "3-5", "--plants", "7"])
    assert plants["held_out"] == tuple(range(7)) and plants["nominal"] == (3, 4, 5)
    with pytest.raises(ValueError, match="quick or full"):
        protocol_of(quick=True, full=True)
    jobs = make_jobs(
        _protocol(["--env", "vsenvs/CableRobot-v1"]),
        {"mine": {"factory": "controllers:CableMFPT"}},
    )
    mine = [j for j in jobs if j.policy == "mine"]
    builtin = [j for j in jobs if j.policy == "CableMFPT"]
    assert [(j.condition, j.seeds, j.env_kwargs, j.wrappers) for j in mine] == [
        (j.condition, j.seeds, j.env_kwargs, j.wrappers) for j in builtin
    ]


def _zip(path: Path, policy_class: object, **data: object) -> Path:
    serialized = base64.b64encode(pickle.dumps(policy_class)).decode()
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", json.dumps({"policy_class": {":serialized:": serialized}, **data}))
    return path


class _Payload:
    """Unpickling this runs ``touch <path>``."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __reduce__(self):
        return (os.system, (f"touch {self.path}",))


def test_zip_algorithm_reads_the_policy_class_without_unpickling(tmp_path):
    from stable_baselines3.common.policies import ActorCriticPolicy
    from stable_baselines3.sac.policies import SACPolicy

    assert compare.zip_algorithm(_zip(tmp_path / "a.zip", SACPolicy)) == "sac"
    ppo = _zip(tmp_path / "b.zip", ActorCriticPolicy, clip_range={":serialized:": ""})
    assert compare.zip_algorithm(ppo) == "ppo"
    assert compare.zip_algorithm(_zip(tmp_path / "c.zip", ActorCriticPolicy)) == "a2c"
    sentinel = tmp_path / "ran"
    with pytest.raises(ValueError, match="cannot tell which SB3 algorithm"):
        compare.zip_algorithm(_zip(tmp_path / "d.zip", _Payload(sentinel)))
    assert not sentinel.exists()
    for zip_path in sorted((ROOT / "benchmarks" / "models").rglob("*.zip")):
        algo = compare.zip_algorithm(zip_path)
        assert algo in str(zip_path.relative_to(ROOT / "benchmarks" / "models")), zip_path


_WITHOUT = """
import importlib.abc, sys
blocked = set(sys.argv[1].split(","))

class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.partition(".")[0] in blocked:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)

sys.meta_path.insert(0, Block())
from benchmarks.__main__ import main
sys.exit(main(sys.argv[2:]))
"""


def _benchmarks_without(blocked: list[str], *argv: str) -> subprocess.CompletedProcess:
    """``python -m benchmarks argv`` with the modules ``blocked`` not installed."""
    return subprocess.run(
        [sys.executable, "-c", _WITHOUT, ",".join(blocked), *argv],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )


@pytest.mark.parametrize(
    ("blocked", "argv", "extra"),
    [
        (["stable_baselines3", "sb3_contrib", "rl_zoo3", "torch"], ["compare", "--help"], "bench"),
        (["rliable", "matplotlib", "yaml", "tqdm"], ["seeds"], "bench"),
        (["moviepy"], ["cable", "--help"], None),  # cable needs no moviepy: it runs
    ],
)
def test_a_command_without_its_extra_says_what_to_install(blocked, argv, extra):
    """A core-only install: the command ends in an argparse error naming the pip install."""
    run = _benchmarks_without(blocked, *argv)
    if extra is None:
        assert run.returncode == 0, run.stderr[-2000:]
        return
    assert run.returncode == 2, run.stderr[-2000:]
    assert f'pip install "vsenvs[{extra}]"' in run.stderr and "Traceback" not in run.stderr


def test_seeds_help_imports_neither_torch_nor_sb3():
    code = (
        "import sys, contextlib\n"
        "from benchmarks.__main__ import main\n"
        "with contextlib.suppress(SystemExit):\n"
        "    main(['seeds', '--help'])\n"
        "print(sorted({'torch', 'stable_baselines3'} & set(sys.modules)))\n"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines()[-1] == "[]"


@pytest.mark.parametrize(
    ("module", "argv", "message"),
    [
        (speed, ["--steps", "-5"], "argument --steps: must be an integer >= 1, got -5"),
        (speed, ["--repeats", "x"], "argument --repeats: must be an integer >= 1, got x"),
        (speed, ["--ppo-steps", "-1"], "argument --ppo-steps: must be an integer >= 0"),
        (speed, ["--physics-seconds", "0"], "argument --physics-seconds: must be a number > 0"),
        (train, ["--steps", "-5"], "argument --steps: must be an integer >= 1, got -5"),
        (train, ["--seed", "-1"], "argument --seed: must be an integer >= 0"),
        (train, ["--final-episodes", "0"], "argument --final-episodes: must be an integer >= 1"),
        (
            train,
            ["--env", "vsenvs/IBVS2DArm-v1", "--algo", "ppo"],
            "--env: no ppo hyperparameters for 'vsenvs/IBVS2DArm-v1'",
        ),
        (
            train,
            ["--env", "vsenvs/CableRobot-v1", "--algo", "ppo", "--hyperparams", "n_steps"],
            "--hyperparams: expected KEY:VALUE",
        ),
    ],
)
def test_bad_speed_and_train_arguments_are_argparse_errors(module, argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        module.main(argv)
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


def test_train_records_the_steps_the_zip_holds(tmp_path):
    """PPO trains whole rollouts: the record's steps are the model's num_timesteps."""
    path = _zip(tmp_path / "m.zip", object, num_timesteps=2048)
    assert train.trained_steps(path) == 2048


def test_loading_an_agent_prints_nothing(capsys):
    """SB3's "Wrapping the env in a DummyVecEnv." would land in compare's stdout (the table)."""
    import gymnasium as gym

    from benchmarks.agents import MODELS
    from vsenvs import agents

    env = gym.make("vsenvs/CableRobot-v1", sensor="position")
    model = agents.load_shipped(MODELS, "vsenvs/CableRobot-v1", "ppo", env)
    assert model.verbose == 0
    assert capsys.readouterr().out == ""
